//! The time loop: from wherever the simulation and its records stand until
//! the end time, a reason to stop, or a failure. Each pass takes one step,
//! its diagnostics, the outputs at an output time and a checkpoint when
//! one is due.

use super::checkpoints::write_checkpoint;
use super::error::RunError;
use super::finish::{finish, Halt, LastGood, LoopEnd};
use super::history::{write_history, HistoryRow};
use super::options::RunOptions;
use super::progress::progress_bar;
use super::records::Records;
use super::signals::Signals;
use super::summary::Summary;
use crate::checkpoint::Interval;
use crate::cycle::Simulation;
use crate::diagnostics::{grid_minima, totals};
use crate::error::{OutputError, SimulationError};
use crate::scenario::LoadedScenario;
use std::time::Instant;

/// The time loop, from wherever `sim` and `rec` stand, and the final outputs.
pub(super) fn drive(
    loaded: &LoadedScenario,
    opts: &RunOptions,
    mut sim: Simulation,
    mut rec: Records,
    started: Instant,
    signals: Signals,
) -> Result<Summary, RunError> {
    let t_end = loaded.scenario.time.t_end;
    let mut leg = Leg {
        loaded,
        opts,
        bar: progress_bar(1000, opts.progress),
        t_end,
        eps: 1e-12 * t_end,
        started,
        first_step: sim.step,
        last_checkpoint: Instant::now(),
    };
    let mut good =
        (loaded.scenario.output.last_good_state && opts.snapshots).then(|| LastGood::of(&sim));
    let end = leg.time_loop(&mut sim, &mut rec, &signals, good.as_mut())?;
    leg.bar.finish_and_clear();
    drop(signals);
    finish(loaded, opts, sim, rec, started, end, good)
}

/// One invocation's pass through the time loop (a resumed run has several
/// legs): what it reads, its progress bar and its clocks.
struct Leg<'a> {
    loaded: &'a LoadedScenario,
    opts: &'a RunOptions,
    bar: indicatif::ProgressBar,
    t_end: f64,
    /// How close to `t_end` (or an output time) counts as there.
    eps: f64,
    /// When this invocation started.
    started: Instant,
    /// The step it started from (`--stop-after` counts steps from here).
    first_step: u64,
    /// When the last checkpoint was written (or the leg started).
    last_checkpoint: Instant,
}

impl Leg<'_> {
    /// Steps until the end time, a reason to stop, or a failure.
    fn time_loop(
        &mut self,
        sim: &mut Simulation,
        rec: &mut Records,
        signals: &Signals,
        mut good: Option<&mut LastGood>,
    ) -> Result<LoopEnd, RunError> {
        while self.t_end - sim.time > self.eps {
            if let Some(end) = self.before_step(sim, signals) {
                return Ok(end);
            }
            if let Some(g) = good.as_deref_mut() {
                g.remember(sim);
            }
            let time_before = sim.time;
            let dt = match step(sim, rec) {
                Ok(dt) => dt,
                Err(e) => return Ok(LoopEnd::Failed(e)),
            };
            let done = self.diagnose(sim, rec, dt);
            if rec.next_out - sim.time <= self.eps {
                if let Err(e) = sim.refresh_grid() {
                    return Ok(LoopEnd::Failed(e));
                }
                self.write_outputs(sim, rec)?;
            }
            self.bar
                .set_position((1000.0 * sim.time / self.t_end) as u64);
            self.bar
                .set_message(format!("step {} t = {:.4e}", sim.step, sim.time));
            if done {
                return Ok(LoopEnd::Done);
            }
            if let Some(stop) = self.stop_asked(sim) {
                // The stop writes its own checkpoint of this state.
                return Ok(LoopEnd::Halted(Halt::Asked(stop)));
            }
            self.checkpoint_if_due(sim, rec, time_before);
        }
        Ok(LoopEnd::Done)
    }

    /// A reason not to take the next step: a signal caught, or
    /// `time.max_steps` taken (a failure).
    fn before_step(&self, sim: &Simulation, signals: &Signals) -> Option<LoopEnd> {
        if let Some(s) = signals.caught() {
            return Some(LoopEnd::Halted(Halt::Signal(s)));
        }
        if sim.step >= self.loaded.scenario.time.max_steps {
            return Some(LoopEnd::Failed(SimulationError {
                step: sim.step,
                time: sim.time,
                place: "the whole run".into(),
                quantity: "steps".into(),
                value: sim.step as f64,
                hint: "the run needs more than time.max_steps steps: raise it, or check why the time step is so small".into(),
            }));
        }
        None
    }

    /// The diagnostics after a step (timed as their phase): the grid
    /// minima, the problem's observation, and a history row every
    /// `output.history_every` steps and at the end. Returns whether the end
    /// time is reached.
    fn diagnose(&self, sim: &mut Simulation, rec: &mut Records, dt: f64) -> bool {
        let t_diagnostics = Instant::now();
        let now = grid_minima(sim);
        rec.minima = rec.minima.min(now);
        sim.observe();
        let done = self.t_end - sim.time <= self.eps;
        if sim
            .step
            .is_multiple_of(self.loaded.scenario.output.history_every)
            || done
        {
            let t = totals(sim);
            let initial = rec.initial;
            rec.rows.push(HistoryRow {
                step: sim.step,
                time: sim.time,
                dt,
                totals: t,
                energy_rel: (t.energy() + sim.outflowed.energy
                    - sim.outflowed.boundary_work
                    - initial.energy())
                    / initial.energy(),
                min_density: now.density,
                min_pressure: now.pressure,
                wall: rec.wall(self.started),
                div_b: sim.magnetic_record.map(|r| r.latest),
            });
        }
        sim.phases.diagnostics += t_diagnostics.elapsed().as_secs_f64();
        done
    }

    /// The outputs at an output time, once the grid is projected again
    /// from the particles the step moved: its minima, a snapshot (unless
    /// `--no-snapshots`) and the history so far, timed as the output phase;
    /// then the next output time.
    fn write_outputs(&self, sim: &mut Simulation, rec: &mut Records) -> Result<(), OutputError> {
        let scn = &self.loaded.scenario;
        rec.minima = rec.minima.min(grid_minima(sim));
        let t_output = Instant::now();
        if self.opts.snapshots {
            rec.snaps.write(sim, scn)?;
        }
        write_history(&self.opts.out_dir, &rec.rows)?;
        sim.phases.output += t_output.elapsed().as_secs_f64();
        rec.next_out = if scn.output.every > 0.0 {
            (rec.next_out + scn.output.every).min(self.t_end)
        } else {
            self.t_end
        };
        Ok(())
    }

    /// Where `--stop-after` asks the loop to stop after this step.
    fn stop_asked(&self, sim: &Simulation) -> Option<Interval> {
        self.opts.stop_after.filter(|s| {
            s.reached(
                sim.step - self.first_step,
                sim.time,
                self.started.elapsed().as_secs_f64(),
            )
        })
    }

    /// A checkpoint where `--checkpoint-every` says one is due after the
    /// step from `time_before` (timed as output); one that cannot be
    /// written becomes a warning.
    fn checkpoint_if_due(&mut self, sim: &mut Simulation, rec: &mut Records, time_before: f64) {
        let Some(every) = self.opts.checkpoint_every else {
            return;
        };
        let since = self.last_checkpoint.elapsed().as_secs_f64();
        if every.due(sim.step, time_before, sim.time, since) {
            let t_output = Instant::now();
            let w = rec.wall(self.started);
            match write_checkpoint(self.loaded, self.opts, sim, rec, w, every.reason()) {
                Ok(note) => rec.checkpoint = Some(note),
                Err(w) => rec.warnings.push(w),
            }
            sim.phases.output += t_output.elapsed().as_secs_f64();
            self.last_checkpoint = Instant::now();
        }
    }
}

/// One step of the cycle, then the next step's projection (steps 1, 2),
/// done now so that the observation, the minima and the history see the
/// current state; the next step reuses it. Timed as step time; returns the
/// step's `dt`.
fn step(sim: &mut Simulation, rec: &mut Records) -> Result<f64, SimulationError> {
    let n = sim.particles.len() as f64;
    let t0 = Instant::now();
    let result = sim
        .step(rec.next_out)
        .and_then(|dt| sim.refresh_grid().map(|()| dt));
    rec.step_seconds += t0.elapsed().as_secs_f64();
    let dt = result?;
    rec.particle_steps += n;
    Ok(dt)
}
