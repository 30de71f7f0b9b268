//! One row per run: what a study measures of a run and where the row
//! belongs; and the questions the tables ask of a set of rows.

use crate::run::Summary;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One run of a study: everything measured.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct StudyRow {
    /// Case name.
    pub case: String,
    /// Variant name.
    pub variant: String,
    /// Rung label (`64x32`, or the rung's overrides).
    pub rung: String,
    /// Cells along x (the resolution of the fits).
    pub resolution: usize,
    /// Interior cells.
    pub cells: usize,
    /// `completed` or `failed`.
    pub status: String,
    /// The failure, when there was one.
    pub failure: Option<String>,
    /// The case's error measure (the one the study names, else the
    /// problem's `primary_error`; `None`: neither).
    pub error_measure: Option<String>,
    /// The problem's own principal measure.
    pub primary_error: Option<String>,
    /// Its value (absolute value; `None` if not computed).
    pub error: Option<f64>,
    /// Every finite error measure of the problem.
    pub errors: BTreeMap<String, f64>,
    /// Error measures the problem could not compute (non-finite).
    pub errors_not_computed: Vec<String>,
    /// Relative mass error.
    pub mass_rel: Option<f64>,
    /// Relative total-energy error.
    pub energy_rel: Option<f64>,
    /// Absolute momentum error.
    pub momentum_abs: Option<f64>,
    /// Largest relative max `∇·B` over the run (magnetic scenes).
    pub div_b_max_rel: Option<f64>,
    /// Largest relative rms `∇·B` over the run (magnetic scenes).
    pub div_b_l2_rel: Option<f64>,
    /// Final over initial magnetic energy of the grid field (magnetic scenes).
    pub magnetic_energy_ratio: Option<f64>,
    /// The safety mechanisms that acted, with their counts (only those
    /// that did): `floor_specific_energy` (particle-steps), `limiter`
    /// (the grid solver's limiter uses), the grid solver's own safeguards
    /// (`viscosity_dropped_cell_steps`), and the moving grid's
    /// `remaps_from_last_field`.
    #[serde(default)]
    pub safety: BTreeMap<String, f64>,
    /// Smallest cell density seen over the run.
    pub min_density: Option<f64>,
    /// Smallest cell pressure seen over the run.
    pub min_pressure: Option<f64>,
    /// Floor uses.
    pub floors_used: u64,
    /// Limiter uses.
    pub limiters_used: u64,
    /// Steps.
    pub steps: u64,
    /// Simulated time reached.
    pub time: f64,
    /// Wall seconds of the run.
    pub wall_seconds: f64,
    /// Wall seconds of the steps alone.
    pub step_seconds: f64,
    /// Particles at the start.
    pub particles: usize,
    /// Worker threads.
    pub threads: usize,
    /// Runs that were allowed to run at the same time (`--jobs`).
    pub concurrent_runs: usize,
    /// Particle-steps per second.
    pub particle_steps_per_second: f64,
    /// Cell-steps per second.
    pub cell_steps_per_second: f64,
    /// The run's directory, relative to the study's.
    pub run_dir: String,
}

/// `x` if finite.
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// Where a row belongs: everything about a run that is not measured.
#[derive(Debug, Clone)]
pub struct RowPlace {
    /// Case name.
    pub case: String,
    /// Variant name.
    pub variant: String,
    /// Rung label.
    pub rung: String,
    /// Cells along x.
    pub resolution: usize,
    /// The run's directory.
    pub run_dir: String,
    /// The error measure the study names (`None`: the problem's primary).
    pub error: Option<String>,
    /// Runs allowed at the same time.
    pub concurrent_runs: usize,
}

impl StudyRow {
    /// The row of a run (completed or failed) from its summary. A failed
    /// run's conservation errors and error measure describe a broken state:
    /// they are left out (`None`).
    pub fn from_summary(place: &RowPlace, s: &Summary) -> StudyRow {
        let ok = s.status == "completed";
        let mut row = StudyRow {
            cells: s.cells,
            status: s.status.clone(),
            failure: s.failure.clone(),
            error: None,
            error_measure: None,
            primary_error: s.primary_error.clone(),
            errors: s
                .errors
                .iter()
                .filter(|(_, v)| v.is_finite())
                .map(|(k, v)| (k.clone(), *v))
                .collect(),
            errors_not_computed: s
                .errors
                .iter()
                .filter(|(_, v)| !v.is_finite())
                .map(|(k, _)| k.clone())
                .collect(),
            mass_rel: finite(s.conservation.mass_rel).filter(|_| ok),
            energy_rel: finite(s.conservation.energy_rel).filter(|_| ok),
            momentum_abs: finite(s.conservation.momentum_abs).filter(|_| ok),
            div_b_max_rel: s.magnetic.as_ref().and_then(|m| finite(m.div_b_max_rel)),
            div_b_l2_rel: s.magnetic.as_ref().and_then(|m| finite(m.div_b_l2_rel)),
            magnetic_energy_ratio: s
                .magnetic
                .as_ref()
                .and_then(|m| finite(m.magnetic_energy_ratio)),
            safety: {
                let mut m = BTreeMap::new();
                m.insert(
                    "floor_specific_energy".to_string(),
                    s.health.floors.specific_energy as f64,
                );
                m.insert("limiter".to_string(), s.health.limiters_used as f64);
                m.extend(s.health.solver.iter().map(|(k, v)| (k.clone(), *v)));
                if let Some(mg) = &s.magnetic {
                    if let Some(&n) = mg.counters.get("remaps_from_last_field") {
                        m.insert("remaps_from_last_field".to_string(), n);
                    }
                }
                m.retain(|_, v| *v != 0.0);
                m
            },
            min_density: finite(s.health.min_density),
            min_pressure: finite(s.health.min_pressure),
            floors_used: s.health.floors_used,
            limiters_used: s.health.limiters_used,
            steps: s.steps,
            time: s.time,
            wall_seconds: s.wall_seconds,
            step_seconds: s.step_seconds,
            particles: s.particles_initial,
            threads: s.threads,
            particle_steps_per_second: s.particle_steps_per_second,
            cell_steps_per_second: s.cell_steps_per_second,
            ..StudyRow::default()
        };
        row.place(place);
        row
    }

    /// The row of a run that ended without a summary (a panic inside it).
    pub(super) fn without_summary(place: &RowPlace, failure: String) -> StudyRow {
        let mut row = StudyRow {
            status: "failed".into(),
            failure: Some(failure),
            ..StudyRow::default()
        };
        row.place(place);
        row
    }

    /// Puts the row in its place (also a reused one: names and the
    /// measure follow the study as it is now, the measurements stay).
    pub(super) fn place(&mut self, place: &RowPlace) {
        self.case = place.case.clone();
        self.variant = place.variant.clone();
        self.rung = place.rung.clone();
        self.resolution = place.resolution;
        self.run_dir = place.run_dir.clone();
        if self.concurrent_runs == 0 {
            self.concurrent_runs = place.concurrent_runs;
        }
        self.error_measure = place.error.clone().or_else(|| self.primary_error.clone());
        self.error = if self.status == "completed" {
            self.error_measure
                .as_ref()
                .and_then(|m| self.errors.get(m))
                .and_then(|v| finite(v.abs()))
        } else {
            None
        };
    }
}

/// The cases of the rows, in the order they first appear.
pub(super) fn cases_in(rows: &[StudyRow]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for r in rows {
        if !out.contains(&r.case) {
            out.push(r.case.clone());
        }
    }
    out
}

/// The variants of a case, in the order they first appear.
pub(super) fn variants_in(rows: &[StudyRow], case: &str) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for r in rows.iter().filter(|r| r.case == case) {
        if !out.contains(&r.variant) {
            out.push(r.variant.clone());
        }
    }
    out
}

/// The rows of one case and variant, in ladder order.
pub(super) fn ladder_points<'a>(
    rows: &'a [StudyRow],
    case: &str,
    variant: &str,
) -> Vec<&'a StudyRow> {
    rows.iter()
        .filter(|r| r.case == case && r.variant == variant)
        .collect()
}

/// The error measure of a case (the first row's that has one).
pub(super) fn case_measure(rows: &[StudyRow], case: &str) -> Option<String> {
    rows.iter()
        .filter(|r| r.case == case)
        .find_map(|r| r.error_measure.clone())
}

/// Every error measure the rows report, sorted (the columns of a table).
pub(crate) fn error_keys<'a>(rows: impl Iterator<Item = &'a StudyRow>) -> Vec<String> {
    let mut keys: Vec<String> = rows.flat_map(|r| r.errors.keys().cloned()).collect();
    keys.sort();
    keys.dedup();
    keys
}
