//! Why a run did not complete, and the exit code that says so.

use super::summary::Summary;
use crate::checkpoint::CheckpointError;
use crate::error::{OutputError, ScenarioError, SimulationError};
use thiserror::Error;

/// Why a run did not complete.
#[derive(Debug, Error)]
pub enum RunError {
    /// The scenario could not be assembled.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The simulation failed; the summary (status `failed`) was written.
    #[error("{error}\n  the summary of the failed run is in {summary_path}")]
    Simulation {
        /// What failed.
        error: Box<SimulationError>,
        /// Where the summary went.
        summary_path: String,
        /// The summary of the failed run, as written.
        summary: Box<Summary>,
    },
    /// An output could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The thread pool could not be built.
    #[error("cannot start {0} worker threads: {1}")]
    Threads(usize, String),
    /// A checkpoint could not be resumed.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// A signal (SIGINT, SIGTERM) stopped the run between two steps; a
    /// checkpoint, the summary (status `interrupted`), the history and a
    /// final snapshot of that state were written.
    #[error("interrupted by {signal} at step {step}, t = {time:.6e}\n  the summary of the interrupted run is in {summary_path}\n  continue it with: {resume}")]
    Interrupted {
        /// How to continue.
        resume: String,
        /// `SIGINT` or `SIGTERM`.
        signal: String,
        /// Steps completed.
        step: u64,
        /// Simulated time reached.
        time: f64,
        /// Where the summary went.
        summary_path: String,
    },
    /// The run stopped where `--stop-after` asked, with a checkpoint: not
    /// a failure, but not the end either (exit code 75, "try again").
    #[error("stopped as asked (--stop-after) at step {step}, t = {time:.6e}\n  the summary of the stopped run is in {summary_path}\n  continue it with: {resume}")]
    Stopped {
        /// Whether the state reached was checkpointed (else the exit code
        /// is 1: trying again would not continue from here).
        checkpointed: bool,
        /// How to continue.
        resume: String,
        /// Steps completed.
        step: u64,
        /// Simulated time reached.
        time: f64,
        /// Where the summary went.
        summary_path: String,
    },
}

impl RunError {
    /// The exit code a command line should end with: 128 + the signal
    /// number for an interrupted run (130 for SIGINT, 143 for SIGTERM), 75
    /// (EX_TEMPFAIL) for a run stopped by `--stop-after` with its
    /// checkpoint written, 1 otherwise.
    pub fn exit_code(&self) -> u8 {
        match self {
            RunError::Interrupted { signal, .. } if signal == "SIGTERM" => 143,
            RunError::Interrupted { .. } => 130,
            RunError::Stopped {
                checkpointed: true, ..
            } => 75,
            _ => 1,
        }
    }
}
