//! Starting a run from its scenario: the output directory checked and
//! prepared, the first snapshot, then the time loop.

use super::drive::drive;
use super::error::RunError;
use super::options::RunOptions;
use super::output_dir::{check_output_dir, clear_earlier_run, mark_running, prepare_output_dir};
use super::pool::with_threads;
use super::records::Records;
use super::signals::Signals;
use super::summary::Summary;
use crate::cycle::Simulation;
use crate::scenario::LoadedScenario;
use std::time::Instant;

/// Runs a loaded scenario to its end time and writes its outputs.
pub fn run(loaded: &LoadedScenario, opts: &RunOptions) -> Result<Summary, RunError> {
    with_threads(opts.threads, || start(loaded, opts))
}

/// [`run`], with a failed simulation returned as its summary (status
/// `failed`, already written): only errors that leave no summary (scenario,
/// output, threads) are `Err`.
pub fn run_to_summary(loaded: &LoadedScenario, opts: &RunOptions) -> Result<Summary, RunError> {
    match run(loaded, opts) {
        Err(RunError::Simulation { summary, .. }) => Ok(*summary),
        other => other,
    }
}

/// [`run`] on its worker pool.
fn start(loaded: &LoadedScenario, opts: &RunOptions) -> Result<Summary, RunError> {
    let scn = &loaded.scenario;
    // Refused before any work, and before anything is written.
    check_output_dir(&opts.out_dir, opts.overwrite)?;
    let mut sim = Simulation::new(scn)?;
    // Caught before the first file is written: a signal from someone who
    // saw the run start is never lost (nor does it kill the run half way
    // through its first snapshot).
    let signals = Signals::catch();
    prepare_output_dir(&opts.out_dir)?;
    mark_running(&opts.out_dir, &scn.name)?;
    if opts.overwrite {
        clear_earlier_run(&opts.out_dir)?;
    }
    let mut rec = Records::fresh(&sim, scn, &opts.out_dir);
    let started = Instant::now();
    sim.observe();
    if opts.snapshots {
        rec.snaps.write(&sim, scn)?;
    }
    drive(loaded, opts, sim, rec, started, signals)
}
