//! What a run keeps between steps besides the simulation, and its save in a
//! checkpoint's `run` section.

use super::history::HistoryRow;
use super::snapshots::Snapshots;
use super::summary::CheckpointNote;
use crate::checkpoint::{StateError, StateSection};
use crate::cycle::Simulation;
use crate::diagnostics::{grid_minima, totals, GridMinima, Totals};
use crate::scenario::Scenario;
use std::path::Path;
use std::time::Instant;

/// What the run loop keeps between steps besides the simulation: the
/// records that end in `history.csv`, the snapshot series and
/// `summary.json`. A checkpoint saves them in its `run` section.
pub(super) struct Records {
    /// The totals at the start (the reference of the conservation errors).
    pub(super) initial: Totals,
    pub(super) particles_initial: usize,
    /// The grid minima seen so far.
    pub(super) minima: GridMinima,
    /// The rows of `history.csv`.
    pub(super) rows: Vec<HistoryRow>,
    pub(super) snaps: Snapshots,
    /// Wall seconds of the steps alone.
    pub(super) step_seconds: f64,
    /// Σ particles over the steps taken.
    pub(super) particle_steps: f64,
    /// The next output time.
    pub(super) next_out: f64,
    /// Wall seconds of the earlier legs of a resumed run.
    pub(super) wall_before: f64,
    pub(super) resumed_from: Vec<CheckpointNote>,
    /// The last checkpoint written (or resumed from).
    pub(super) checkpoint: Option<CheckpointNote>,
    /// Warnings raised while the run went (a checkpoint that could not be
    /// written); the summary adds those of the end.
    pub(super) warnings: Vec<String>,
}

/// The floats of one history row in a checkpoint: time, dt, the six
/// totals, the energy error, the two minima and the wall time.
const HISTORY_FLOATS: usize = 12;

impl Records {
    /// The records of a run that starts now.
    pub(super) fn fresh(sim: &Simulation, scn: &Scenario, dir: &Path) -> Records {
        let out = &scn.output;
        Records {
            initial: totals(sim),
            particles_initial: sim.particles.len(),
            minima: grid_minima(sim),
            rows: Vec::new(),
            snaps: Snapshots::new(dir),
            step_seconds: 0.0,
            particle_steps: 0.0,
            next_out: if out.every > 0.0 {
                out.every.min(scn.time.t_end)
            } else {
                scn.time.t_end
            },
            wall_before: 0.0,
            resumed_from: Vec::new(),
            checkpoint: None,
            warnings: Vec::new(),
        }
    }

    /// The records as a checkpoint's `run` section, with `wall` the wall
    /// seconds of the run so far.
    pub(super) fn save(&self, wall: f64) -> StateSection {
        let mut s = StateSection::new();
        s.put_f64s("initial_totals", &self.initial.to_array());
        s.put_u64("particles_initial", self.particles_initial as u64);
        let m = &self.minima;
        s.put_f64s("minima", &[m.density, m.pressure]);
        s.put_f64s("min_cell_fill", m.cell_fill.as_slice());
        s.put_u64s(
            "history_step",
            &self.rows.iter().map(|r| r.step).collect::<Vec<_>>(),
        );
        let mut h = Vec::with_capacity(HISTORY_FLOATS * self.rows.len());
        let mut div = Vec::new();
        for r in &self.rows {
            h.extend([r.time, r.dt]);
            h.extend(r.totals.to_array());
            h.extend([r.energy_rel, r.min_density, r.min_pressure, r.wall]);
            if let Some(d) = r.div_b {
                div.extend([d.max_rel, d.l2_rel]);
            }
        }
        s.put_f64s("history", &h);
        s.put_f64s("history_div_b", &div);
        s.put_u64("snapshots", self.snaps.count as u64);
        s.put_f64s("snapshot_last_time", self.snaps.last_time.as_slice());
        for (name, pvd) in [
            ("fields", &self.snaps.fields),
            ("particles", &self.snaps.particles),
        ] {
            let (mut times, mut files, mut parts) = (Vec::new(), Vec::new(), Vec::new());
            for (t, f, p) in pvd.entries() {
                times.push(t);
                files.push(f);
                parts.push(p as u64);
            }
            s.put_f64s(&format!("pvd_{name}_time"), &times);
            s.put_text(&format!("pvd_{name}_file"), &files.join("\n"));
            s.put_u64s(&format!("pvd_{name}_part"), &parts);
        }
        s.put_f64("step_seconds", self.step_seconds);
        s.put_f64("particle_steps", self.particle_steps);
        s.put_f64("next_out", self.next_out);
        s.put_f64("wall_seconds", wall);
        s.put_json("resumed_from", &self.resumed_from);
        s.put_json("warnings", &self.warnings);
        s
    }

    /// The records a checkpoint's `run` section saved; `dir` is the run's
    /// directory, `magnetic` whether the scene has a magnetic field.
    pub(super) fn load(
        s: &StateSection,
        dir: &Path,
        magnetic: bool,
    ) -> Result<Records, StateError> {
        let lines = |name: &str, n: usize| -> Result<Vec<String>, StateError> {
            let text = s.text(name)?;
            let v: Vec<String> = if n == 0 {
                Vec::new()
            } else {
                text.split('\n').map(String::from).collect()
            };
            if v.len() != n {
                return Err(StateError::new(
                    name,
                    format!("has {} lines where {n} are listed", v.len()),
                ));
            }
            Ok(v)
        };
        let initial = Totals::from_array(
            s.f64s_of_len("initial_totals", 6)?
                .try_into()
                .expect("six values"),
        );
        let m = s.f64s_of_len("minima", 2)?;
        let minima = GridMinima {
            density: m[0],
            pressure: m[1],
            cell_fill: s.f64s("min_cell_fill")?.first().copied(),
        };
        let steps = s.u64s("history_step")?;
        let h = s.f64s_of_len("history", HISTORY_FLOATS * steps.len())?;
        let div = s.f64s_of_len("history_div_b", if magnetic { 2 * steps.len() } else { 0 })?;
        let rows = steps
            .iter()
            .zip(h.chunks_exact(HISTORY_FLOATS))
            .enumerate()
            .map(|(k, (&step, r))| HistoryRow {
                step,
                time: r[0],
                dt: r[1],
                totals: Totals::from_array(r[2..8].try_into().expect("six values")),
                energy_rel: r[8],
                min_density: r[9],
                min_pressure: r[10],
                wall: r[11],
                div_b: magnetic.then(|| crate::mhd::DivergenceMeasure {
                    max_rel: div[2 * k],
                    l2_rel: div[2 * k + 1],
                }),
            })
            .collect();
        let mut snaps = Snapshots::new(dir);
        snaps.count = s.u64("snapshots")? as usize;
        snaps.last_time = s.f64s("snapshot_last_time")?.first().copied();
        for (name, pvd) in [
            ("fields", &mut snaps.fields),
            ("particles", &mut snaps.particles),
        ] {
            let times = s.f64s(&format!("pvd_{name}_time"))?;
            let files = lines(&format!("pvd_{name}_file"), times.len())?;
            let parts = s.u64s(&format!("pvd_{name}_part"))?;
            if parts.len() != times.len() {
                return Err(StateError::new(
                    format!("pvd_{name}_part"),
                    format!(
                        "has {} values where {} are listed",
                        parts.len(),
                        times.len()
                    ),
                ));
            }
            for ((t, f), p) in times.iter().zip(&files).zip(parts) {
                pvd.push(*t, f, *p as usize);
            }
        }
        Ok(Records {
            initial,
            particles_initial: s.u64("particles_initial")? as usize,
            minima,
            rows,
            snaps,
            step_seconds: s.f64("step_seconds")?,
            particle_steps: s.f64("particle_steps")?,
            next_out: s.f64("next_out")?,
            wall_before: s.f64("wall_seconds")?,
            resumed_from: s.json("resumed_from")?,
            checkpoint: None,
            warnings: s.json("warnings")?,
        })
    }

    /// Wall seconds of the whole run: the earlier legs', and this one's
    /// since `started`.
    pub(super) fn wall(&self, started: Instant) -> f64 {
        self.wall_before + started.elapsed().as_secs_f64()
    }
}
