//! How to run, and how to resume.

use crate::checkpoint::Interval;
use crate::scenario::Scenario;
use std::path::PathBuf;

/// How to run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Output directory (created if missing).
    pub out_dir: PathBuf,
    /// Worker threads (`None`: rayon's default, one per core).
    pub threads: Option<usize>,
    /// Show a progress bar when stderr is a terminal.
    pub progress: bool,
    /// Write the snapshot files (VTK, PNG); summary and history are always written.
    pub snapshots: bool,
    /// Replace a run already in `out_dir` (its files are removed first);
    /// without it such a directory is refused.
    pub overwrite: bool,
    /// Write a checkpoint at this interval (`--checkpoint-every`).
    pub checkpoint_every: Option<Interval>,
    /// Stop, with a checkpoint, after this many steps or wall seconds of
    /// this invocation, or on reaching this simulated time (`--stop-after`):
    /// for batch jobs with a time limit.
    pub stop_after: Option<Interval>,
}

impl RunOptions {
    /// Default options for a scenario: `runs/<name>/`, all cores, progress bar, snapshots.
    pub fn for_scenario(scn: &Scenario) -> Self {
        RunOptions {
            out_dir: PathBuf::from("runs").join(&scn.name),
            threads: None,
            progress: true,
            snapshots: true,
            overwrite: false,
            checkpoint_every: None,
            stop_after: None,
        }
    }
}

/// How to resume.
#[derive(Debug, Clone, Default)]
pub struct ResumeOptions {
    /// Worker threads (`None`: one per core).
    pub threads: Option<usize>,
    /// Show a progress bar when stderr is a terminal.
    pub progress: bool,
    /// Checkpoint cadence from now on (`None`: the interrupted run's).
    pub checkpoint_every: Option<Interval>,
    /// Stop again, with a checkpoint (see [`RunOptions::stop_after`]: steps
    /// and wall seconds count from this invocation, a time is absolute).
    pub stop_after: Option<Interval>,
    /// Resume even where the directory's summary says the run completed
    /// (its outputs after the checkpoint are then replaced).
    pub overwrite: bool,
    /// Accept a checkpoint written by another build of this version.
    pub allow_other_build: bool,
}
