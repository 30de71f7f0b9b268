//! The end of a run: the checkpoint of a run stopped between two steps,
//! the last good state of a failed one, the last snapshot, then
//! `history.csv`, `summary.json` and the outcome.

use super::checkpoints::write_checkpoint;
use super::error::RunError;
use super::history::write_history;
use super::options::RunOptions;
use super::output_dir::io_err;
use super::records::Records;
use super::snapshots::snapshot_name;
use super::summary::{
    plugin_configs, CheckpointNote, EnergySplit, Health, MagneticSummary, Summary,
};
use crate::checkpoint::Interval;
use crate::cycle::Simulation;
use crate::diagnostics::{conservation, grid_minima, totals};
use crate::error::{OutputError, SimulationError};
use crate::output::atomic::write_atomic;
use crate::particles::Particles;
use crate::scenario::{LoadedScenario, Scenario};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

/// Why the time loop ended.
pub(super) enum LoopEnd {
    /// The end time was reached.
    Done,
    /// A step failed, or `time.max_steps` were taken.
    Failed(SimulationError),
    /// Stopped between two steps.
    Halted(Halt),
}

/// Why the loop stopped before the end time.
pub(super) enum Halt {
    /// A signal (`SIGINT`, `SIGTERM`).
    Signal(&'static str),
    /// `--stop-after`.
    Asked(Interval),
}

/// The particles before the step under way, with its step and time: the
/// last good state a failed run ends with.
pub(super) struct LastGood {
    particles: Particles,
    step: u64,
    time: f64,
}

impl LastGood {
    /// The state of `sim` now.
    pub(super) fn of(sim: &Simulation) -> LastGood {
        LastGood {
            particles: sim.particles.clone(),
            step: sim.step,
            time: sim.time,
        }
    }

    /// Takes the state of `sim` now (outside the step's timing), in the
    /// buffers already held.
    pub(super) fn remember(&mut self, sim: &Simulation) {
        self.particles.clone_from(&sim.particles);
        (self.step, self.time) = (sim.step, sim.time);
    }
}

/// How a run ended, as its summary and outcome tell it.
struct Ending {
    failure: Option<SimulationError>,
    halt: Option<Halt>,
    /// Whether the state a halted run reached was checkpointed.
    checkpointed: bool,
}

impl Ending {
    /// The summary's status.
    fn status(&self) -> &'static str {
        match (&self.failure, &self.halt) {
            (Some(_), _) => "failed",
            (None, Some(Halt::Signal(_))) => "interrupted",
            (None, Some(Halt::Asked(_))) => "stopped",
            (None, None) => "completed",
        }
    }
}

/// Ends a run whose time loop ended with `end`: its last files, and its
/// summary or the error that says why it did not complete.
pub(super) fn finish(
    loaded: &LoadedScenario,
    opts: &RunOptions,
    mut sim: Simulation,
    mut rec: Records,
    started: Instant,
    end: LoopEnd,
    good: Option<LastGood>,
) -> Result<Summary, RunError> {
    let scn = &loaded.scenario;
    let (failure, halt) = match end {
        LoopEnd::Done => (None, None),
        LoopEnd::Failed(e) => (Some(e), None),
        LoopEnd::Halted(h) => (None, Some(h)),
    };
    let mut ending = Ending {
        failure,
        halt,
        checkpointed: false,
    };
    // A run stopped between two steps (a signal, --stop-after) ends with a
    // checkpoint of the state reached, so `flipmhd resume` continues it.
    if let (Some(h), None) = (&ending.halt, &ending.failure) {
        ending.checkpointed = checkpoint_the_stop(loaded, opts, &mut sim, &mut rec, started, h);
    }
    // A failed run ends with the last good state: the particles from before
    // the failing step, projected again, as its final snapshot.
    let last_good = match (&ending.failure, good) {
        (Some(_), Some(g)) => write_last_good(&mut sim, &mut rec, scn, g)?,
        _ => None,
    };
    if ending.failure.is_none() {
        match sim.refresh_grid() {
            Ok(()) => rec.minima = rec.minima.min(grid_minima(&sim)),
            Err(e) => ending.failure = Some(e),
        }
    }
    // A stopped run ends on a complete step: its state is written as the
    // last snapshot (unless that time was just written). The checkpoint
    // above was taken first, so a resumed run numbers its snapshots as an
    // uninterrupted one would (and overwrites this one).
    if ending.halt.is_some()
        && ending.failure.is_none()
        && opts.snapshots
        && rec.snaps.last_time.is_none_or(|t| t < sim.time)
    {
        rec.snaps.write(&sim, scn)?;
    }
    let summary = summarise(loaded, &sim, &rec, started, &ending, last_good);
    write_history(&opts.out_dir, &rec.rows)?;
    let path = opts.out_dir.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).expect("summary serialises");
    write_atomic(&path, text.as_bytes()).map_err(io_err(&path))?;
    outcome(ending, summary, &sim, &rec, &path)
}

/// Writes the checkpoint of the state a run stopped at (`h` says why);
/// returns whether it was written (if not, its warning is in `rec`).
fn checkpoint_the_stop(
    loaded: &LoadedScenario,
    opts: &RunOptions,
    sim: &mut Simulation,
    rec: &mut Records,
    started: Instant,
    h: &Halt,
) -> bool {
    let reason = match h {
        Halt::Signal(s) => s.to_string(),
        Halt::Asked(i) => format!("--stop-after {}", i.spec()),
    };
    let w = rec.wall(started);
    match write_checkpoint(loaded, opts, sim, rec, w, reason) {
        Ok(note) => {
            rec.checkpoint = Some(note);
            true
        }
        Err(w) => {
            rec.warnings.push(w);
            false
        }
    }
}

/// Puts the last good state `g` into `sim`, projects it again and writes
/// it as the last snapshot; returns the warning that says where it is
/// (none when it cannot be projected, and then nothing is written).
fn write_last_good(
    sim: &mut Simulation,
    rec: &mut Records,
    scn: &Scenario,
    g: LastGood,
) -> Result<Option<String>, OutputError> {
    sim.replace_particles(g.particles);
    (sim.step, sim.time) = (g.step, g.time);
    if sim.refresh_grid().is_err() {
        return Ok(None);
    }
    rec.snaps.write(sim, scn)?;
    let k = rec.snaps.count - 1;
    Ok(Some(format!(
        "the last good state (step {}, t = {:.6e}, before the failing step) is the last snapshot, number {k} ({}, {}){}",
        g.step,
        g.time,
        snapshot_name("fields", k, "vti"),
        snapshot_name("particles", k, "vtp"),
        if sim.magnetic_record.is_some() {
            "; its particles are exact, its magnetic field is projected from the strategy's state, which may be one step further"
        } else {
            ""
        }
    )))
}

/// The warnings of the summary: those of every leg (the earlier legs' come
/// with the checkpoint), error measures the problem could not compute,
/// remaps of the moving grid that fell back, the last good state, and an
/// energy error that is no conservation check.
fn end_warnings(
    sim: &Simulation,
    rec: &Records,
    errors: &BTreeMap<String, f64>,
    last_good: Option<String>,
) -> Vec<String> {
    let mut warnings = rec.warnings.clone();
    warnings.extend(
        errors
            .iter()
            .filter(|(_, v)| !v.is_finite())
            .map(|(k, v)| format!("error measure `{k}` is {v}: the problem could not compute it (for a fitted rate, check that its fit_window and fit_growth are reached within the run)")),
    );
    let counters = sim.magnetic_counters();
    if let Some(&n) = counters.get("remaps_from_last_field") {
        if n > 0.0 {
            warnings.push(format!("the moving grid could not be inverted {n} times when it was remapped: those remaps restarted from the previous step's field (one step of advection of A_z lost each time); lower the CFL number or remap earlier (magnetic.remap)"));
        }
    }
    warnings.extend(last_good);
    if sim.magnetic_record.is_some() && sim.open_boundaries {
        warnings.push("energy_rel does not account the Poynting flux through outflow sides (nor the Lorentz force's work there): in this magnetic scene it is not a conservation check".into());
    }
    warnings
}

/// The summary of a run that ended as `ending` says; the problem's error
/// measures only of a completed run.
fn summarise(
    loaded: &LoadedScenario,
    sim: &Simulation,
    rec: &Records,
    started: Instant,
    ending: &Ending,
    last_good: Option<String>,
) -> Summary {
    let scn = &loaded.scenario;
    let complete = ending.failure.is_none() && ending.halt.is_none();
    let errors = if complete {
        sim.problem_errors()
    } else {
        BTreeMap::new()
    };
    let error_references = sim.problem_error_references(&errors);
    let warnings = end_warnings(sim, rec, &errors, last_good);
    let step_seconds = rec.step_seconds;
    Summary {
        warnings,
        scenario: scn.name.clone(),
        status: ending.status().into(),
        failure: ending.failure.as_ref().map(|e| e.to_string()),
        overrides: loaded.overrides.clone(),
        plugins: plugin_configs(scn),
        steps: sim.step,
        t_end: scn.time.t_end,
        time: sim.time,
        wall_seconds: rec.wall(started),
        step_seconds,
        particles: sim.particles.len(),
        particles_initial: rec.particles_initial,
        cells: sim.grid.cells(),
        threads: rayon::current_num_threads(),
        particle_steps_per_second: rec.particle_steps / step_seconds.max(1e-12),
        cell_steps_per_second: sim.step as f64 * sim.grid.cells() as f64 / step_seconds.max(1e-12),
        conservation: conservation(sim, &rec.initial),
        health: Health {
            min_density: rec.minima.density,
            min_pressure: rec.minima.pressure,
            min_cell_fill: rec.minima.cell_fill,
            floors_used: sim.floor_counts.total(),
            floors: sim.floor_counts,
            limiters_used: sim.limiter_uses(),
            particles_split: sim.particles_split(),
            particles_merged: sim.particles_merged(),
            solver: sim.solver_counters(),
        },
        errors,
        primary_error: sim.primary_error().map(String::from),
        error_references,
        phases: sim.phases,
        energy: {
            let t = totals(sim);
            EnergySplit {
                kinetic: t.kinetic,
                thermal: t.internal,
                magnetic: sim.state.magnetic.is_some().then_some(t.magnetic),
                total: t.energy(),
            }
        },
        magnetic: sim.magnetic_record.map(|r| MagneticSummary {
            div_b_max_rel: r.max_rel,
            div_b_l2_rel: r.l2_rel,
            div_b_final_max_rel: r.latest.max_rel,
            magnetic_energy_initial: r.energy_initial,
            magnetic_energy_final: r.energy,
            magnetic_energy_ratio: if r.energy_initial > 0.0 {
                r.energy / r.energy_initial
            } else {
                f64::NAN
            },
            counters: sim.magnetic_counters(),
        }),
        checkpoint: rec.checkpoint.clone(),
        resumed_from: rec.resumed_from.clone(),
    }
}

/// How to continue a halted run from its last checkpoint `c`
/// (`checkpointed`: of the state it reached).
fn resume_command(c: Option<&CheckpointNote>, checkpointed: bool) -> String {
    match c {
        Some(c) if checkpointed => format!("flipmhd resume {}", c.file),
        Some(c) => format!(
            "flipmhd resume {} (the state reached could not be checkpointed, see the summary's warnings: this earlier checkpoint, of step {}, repeats the steps after it)",
            c.file, c.step
        ),
        None => "nothing: no checkpoint could be written (see the summary's warnings)".into(),
    }
}

/// The run's result: its summary (written to `path`), or the error that
/// says why it did not complete and how to continue it.
fn outcome(
    ending: Ending,
    summary: Summary,
    sim: &Simulation,
    rec: &Records,
    path: &Path,
) -> Result<Summary, RunError> {
    let checkpointed = ending.checkpointed;
    match (ending.failure, ending.halt) {
        (Some(error), _) => Err(RunError::Simulation {
            error: Box::new(error),
            summary_path: path.display().to_string(),
            summary: Box::new(summary),
        }),
        (None, Some(Halt::Signal(signal))) => Err(RunError::Interrupted {
            signal: signal.into(),
            step: sim.step,
            time: sim.time,
            summary_path: path.display().to_string(),
            resume: resume_command(rec.checkpoint.as_ref(), checkpointed),
        }),
        (None, Some(Halt::Asked(_))) => Err(RunError::Stopped {
            checkpointed,
            step: sim.step,
            time: sim.time,
            summary_path: path.display().to_string(),
            resume: resume_command(rec.checkpoint.as_ref(), checkpointed),
        }),
        (None, None) => Ok(summary),
    }
}
