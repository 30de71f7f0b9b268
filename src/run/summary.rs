//! `summary.json`: the machine-readable result of a run.

use crate::cycle::PhaseTimes;
use crate::diagnostics::Conservation;
use crate::scenario::Scenario;
use crate::state::FloorCounts;
use serde::Serialize;
use std::collections::BTreeMap;

/// The machine-readable result of a run (`summary.json`).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// `completed` or `failed`.
    pub status: String,
    /// The failure, when there was one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
    /// The `--set` overrides applied.
    pub overrides: Vec<String>,
    /// The plugin configuration of each family.
    pub plugins: BTreeMap<String, serde_json::Value>,
    /// Steps taken.
    pub steps: u64,
    /// Requested end time.
    pub t_end: f64,
    /// Simulated time reached.
    pub time: f64,
    /// Wall time of the time loop (outputs included).
    pub wall_seconds: f64,
    /// Wall time of the steps alone.
    pub step_seconds: f64,
    /// Particles at the end.
    pub particles: usize,
    /// Particles at the start.
    pub particles_initial: usize,
    /// Interior cells.
    pub cells: usize,
    /// Worker threads.
    pub threads: usize,
    /// Particle updates per second of step time (Σ particles over steps / step seconds).
    pub particle_steps_per_second: f64,
    /// Cell updates per second of step time.
    pub cell_steps_per_second: f64,
    /// Conservation errors at the end.
    pub conservation: Conservation,
    /// Health.
    pub health: Health,
    /// The problem's own error measures against its exact or reference solution.
    pub errors: BTreeMap<String, f64>,
    /// Which of `errors` is the problem's principal measure (what studies plot).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub primary_error: Option<String>,
    /// What each error measured against a stored solution is measured
    /// against (the reference's provenance); errors against an exact
    /// solution are not listed.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub error_references: BTreeMap<String, String>,
    /// Things to know about this result (e.g. an error measure that could
    /// not be computed).
    pub warnings: Vec<String>,
    /// Wall seconds per phase of the cycle.
    pub phases: PhaseTimes,
    /// Energies at the end (particles and grid field), before any outflow accounting.
    pub energy: EnergySplit,
    /// The magnetic field's record (magnetic scenes only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub magnetic: Option<MagneticSummary>,
    /// The last checkpoint written, or the one this leg resumed from if it
    /// wrote none (`flipmhd resume` continues from it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoint: Option<CheckpointNote>,
    /// The checkpoints this run was resumed from, in order.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub resumed_from: Vec<CheckpointNote>,
}

/// Health of the run.
#[derive(Debug, Clone, Serialize)]
pub struct Health {
    /// Smallest cell density seen (over cells holding mass, every step).
    pub min_density: f64,
    /// Smallest cell pressure seen.
    pub min_pressure: f64,
    /// Smallest `Σ V_p W / ΔV` of a cell holding mass (with a volume update):
    /// how far the particles opened a void.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_cell_fill: Option<f64>,
    /// Total floor uses.
    pub floors_used: u64,
    /// Floor uses by kind.
    pub floors: FloorCounts,
    /// Limiter uses (grid solver), counted like floors.
    pub limiters_used: u64,
    /// Particles split (each into four) where cells held fewer than
    /// `particles.split.min_per_cell` (scenes that split only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub particles_split: Option<u64>,
    /// Pairs of particles merged where cells held more than
    /// `particles.merge.max_per_cell` (scenes that merge only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub particles_merged: Option<u64>,
    /// The grid solver's own safeguards (`explicit_lagrangian`:
    /// `viscosity_dropped_cell_steps`, cells whose viscosity was dropped for
    /// a step because the flow turned from compression within it).
    pub solver: BTreeMap<String, f64>,
}

/// Energy by kind.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct EnergySplit {
    /// Kinetic energy of the particles.
    pub kinetic: f64,
    /// Internal (thermal) energy of the particles.
    pub thermal: f64,
    /// Magnetic energy of the grid field, `Σ ΔV B²/2` (magnetic scenes only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub magnetic: Option<f64>,
    /// Their sum.
    pub total: f64,
}

/// `∇·B` and magnetic energy over a magnetic run.
#[derive(Debug, Clone, Serialize)]
pub struct MagneticSummary {
    /// Largest `max |∇·B| Δ / max |B|` over every field of the run.
    pub div_b_max_rel: f64,
    /// Largest `rms(∇·B) Δ / rms |B|` over the run.
    pub div_b_l2_rel: f64,
    /// `max |∇·B| Δ / max |B|` of the final field.
    pub div_b_final_max_rel: f64,
    /// Magnetic energy of the first field.
    pub magnetic_energy_initial: f64,
    /// Magnetic energy of the final field.
    pub magnetic_energy_final: f64,
    /// Final over initial.
    pub magnetic_energy_ratio: f64,
    /// The strategy's own counters (remaps, Poisson iterations, ...).
    pub counters: BTreeMap<String, f64>,
}

/// A checkpoint a run wrote or resumed from (in `summary.json`).
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct CheckpointNote {
    /// The file (resume with `flipmhd resume FILE`).
    pub file: String,
    /// Steps completed at the checkpoint.
    pub step: u64,
    /// Simulated time at the checkpoint.
    pub time: f64,
    /// Why it was written (`every 100 steps`, `SIGINT`, ...).
    pub reason: String,
}

pub(super) fn plugin_configs(scn: &Scenario) -> BTreeMap<String, serde_json::Value> {
    let mut m = BTreeMap::new();
    let mut put = |k: &str, v: serde_json::Result<serde_json::Value>| {
        if let Ok(v) = v {
            m.insert(k.to_string(), v);
        }
    };
    put("problem", serde_json::to_value(&scn.problem));
    put("kernel", serde_json::to_value(&scn.kernel));
    put("grid_solver", serde_json::to_value(&scn.grid_solver));
    if let Some(v) = &scn.volume {
        put("volume", serde_json::to_value(v));
    }
    if let Some(v) = &scn.magnetic {
        put("magnetic", serde_json::to_value(v));
    }
    m
}
