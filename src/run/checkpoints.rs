//! Writing a run's checkpoint: the simulation's state, the run's records
//! and the header that says what they are.

use super::options::RunOptions;
use super::records::Records;
use super::summary::CheckpointNote;
use crate::checkpoint::{self, Checkpoint};
use crate::cycle::Simulation;
use crate::scenario::LoadedScenario;

/// Writes a checkpoint of the current state; returns its note, or a
/// warning when it could not be written (the run goes on: a checkpoint is
/// insurance, not a result).
pub(super) fn write_checkpoint(
    loaded: &LoadedScenario,
    opts: &RunOptions,
    sim: &mut Simulation,
    rec: &Records,
    wall: f64,
    reason: String,
) -> Result<CheckpointNote, String> {
    let path = checkpoint::path_in(&opts.out_dir);
    let scn = &loaded.scenario;
    let (step, time) = (sim.step, sim.time);
    let fail = |why: String| {
        format!(
            "the checkpoint at step {step}, t = {time:.6e} ({reason}) could not be written to {}: {why}",
            path.display()
        )
    };
    let mut sections = sim.save_state().map_err(|e| fail(e.to_string()))?;
    sections.insert("run".into(), rec.save(wall));
    let ck = Checkpoint {
        header: checkpoint::Header {
            format: checkpoint::FORMAT,
            flipmhd_version: env!("CARGO_PKG_VERSION").into(),
            build: crate::provenance::build_id(),
            scenario_name: scn.name.clone(),
            scenario: loaded.json.clone(),
            overrides: loaded.overrides.clone(),
            snapshots: opts.snapshots,
            checkpoint_every: opts.checkpoint_every.map(|c| c.spec()),
            step: sim.step,
            time: sim.time,
            t_end: scn.time.t_end,
            reason: reason.clone(),
        },
        sections,
    };
    ck.write(&path).map_err(|e| fail(e.to_string()))?;
    Ok(CheckpointNote {
        file: path.display().to_string(),
        step: sim.step,
        time: sim.time,
        reason,
    })
}
