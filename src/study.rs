//! Studies: which combination of plugins gives the smallest error for the
//! computing time spent.
//!
//! `flipmhd study STUDY.json` runs every *variant* (a named set of scenario
//! overrides: a plugin choice, a parameter) of every *case* (a base scenario
//! with a resolution ladder) at every rung of the chosen ladder, and writes
//! `results.csv`, `results.json`, `report.md` and, per case, two PNG plots:
//! error against wall seconds and error against resolution. The error
//! measures come from the problem plugins (their `errors`, and the one named
//! by their `primary_error` unless the case names another), so a new problem
//! joins studies with no change here.
//!
//! Each run writes `result.json` into its own directory as soon as it ends;
//! running the same study again into the same directory reuses every run
//! whose effective scenario is unchanged (the fingerprint in `result.json`),
//! so an interrupted study resumes where it stopped.

use crate::error::ScenarioError;
use crate::output::atomic::write_atomic;
use crate::output::plot::{line_png_labelled, PointLabel, Series, SeriesStyle};
use crate::run::{run_to_summary, RunOptions, Summary};
use crate::scenario::{LoadedScenario, Scenario};
use anyhow::{anyhow, bail, Context};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// A study file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudySpec {
    /// Name (default output directory `runs/study_<name>/`).
    pub name: String,
    /// What the study asks, written at the top of the report.
    #[serde(default)]
    pub description: String,
    /// Overrides applied to every run (dotted path → JSON value).
    #[serde(default)]
    pub set: BTreeMap<String, serde_json::Value>,
    /// The variants compared in every case.
    pub variants: Vec<VariantSpec>,
    /// The problems.
    pub cases: Vec<CaseSpec>,
}

/// One variant: a name and its overrides.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariantSpec {
    /// Name in tables and legends.
    pub name: String,
    /// Overrides (dotted path → JSON value; an object replaces the whole
    /// entry, e.g. `"magnetic": {"type": "uncleaned"}`).
    #[serde(default)]
    pub set: BTreeMap<String, serde_json::Value>,
}

/// One case: a base scenario and its resolution ladders.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseSpec {
    /// Name (default: the scenario's name).
    #[serde(default)]
    pub name: Option<String>,
    /// Scenario file, relative to the study file.
    pub scenario: PathBuf,
    /// The error measure plotted and fitted (default: the problem's
    /// `primary_error`).
    #[serde(default)]
    pub error: Option<String>,
    /// Overrides for every run of this case (after the study's, before the
    /// variant's).
    #[serde(default)]
    pub set: BTreeMap<String, serde_json::Value>,
    /// How a rung given as a number of cells sets the grid: `xy` (default)
    /// sets `grid.nx` and scales `grid.ny` by the same factor; `x` sets
    /// `grid.nx` only; `strip` sets `grid.nx`, keeps `grid.ny` and scales
    /// the domain's y extent so that the cells keep their shape
    /// (quasi-one-dimensional strips, periodic in y: the time step then
    /// follows Δx as it would in one dimension).
    #[serde(default)]
    pub scale: Scale,
    /// Named ladders (`default` is run unless `--ladder` names another).
    pub ladders: BTreeMap<String, Vec<Rung>>,
    /// Target errors for "which variant reaches it fastest" (default: round
    /// values spread over the errors reached).
    #[serde(default)]
    pub targets: Vec<f64>,
    /// Variants of the study this case runs (default: all).
    #[serde(default)]
    pub variants: Option<Vec<String>>,
    /// Published or measured figures of other codes on the same problem
    /// and measure, drawn beside the variants and competing in the
    /// fastest-to-target table.
    #[serde(default)]
    pub peers: Vec<Peer>,
}

/// Another code's errors on a case (for comparison, not run here).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Peer {
    /// Name in tables and legends, e.g. `Athena++`.
    pub name: String,
    /// Where the figures come from.
    pub source: String,
    /// Cells along x of each point.
    pub resolution: Vec<usize>,
    /// The case's error measure at each point.
    pub error: Vec<f64>,
    /// Wall seconds of each point (empty: not known; the point is then
    /// drawn against resolution only).
    #[serde(default)]
    pub wall_seconds: Vec<f64>,
}

/// How a numeric rung scales the grid.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Scale {
    /// `grid.nx = n`, `grid.ny` scaled with it.
    #[default]
    Xy,
    /// `grid.nx = n` only.
    X,
    /// `grid.nx = n`, `grid.ny` kept, the y extent scaled with `1/n`.
    Strip,
}

/// One rung of a ladder: cells along x, or explicit overrides.
#[derive(Debug, Clone)]
pub enum Rung {
    /// Cells along x.
    Cells(usize),
    /// Overrides (dotted path → JSON value).
    Set(BTreeMap<String, serde_json::Value>),
}

impl<'de> Deserialize<'de> for Rung {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        match serde_json::Value::deserialize(d)? {
            serde_json::Value::Number(n) if n.as_u64().is_some() => {
                Ok(Rung::Cells(n.as_u64().unwrap_or(0) as usize))
            }
            serde_json::Value::Object(m) => Ok(Rung::Set(m.into_iter().collect())),
            other => Err(D::Error::custom(format!(
                "a rung is a number of cells along x (a positive integer) or an object of overrides such as {{\"grid.nx\": 64}}, not {other}"
            ))),
        }
    }
}

/// How to run a study.
#[derive(Debug, Clone)]
pub struct StudyOptions {
    /// Output directory (tables, report, plots; runs under `runs/`).
    pub out_dir: PathBuf,
    /// Which ladder of each case.
    pub ladder: String,
    /// Runs at the same time.
    pub jobs: usize,
    /// Worker threads per run (`None`: all cores divided among the jobs).
    pub threads: Option<usize>,
    /// The command line, written at the top of the report.
    pub command: String,
    /// Show a progress bar (when stderr is a terminal).
    pub progress: bool,
}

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
    fn without_summary(place: &RowPlace, failure: String) -> StudyRow {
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
    fn place(&mut self, place: &RowPlace) {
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

/// One planned run.
#[derive(Debug)]
struct Plan {
    /// Where its row belongs (`concurrent_runs` is set when it runs).
    place: RowPlace,
    loaded: LoadedScenario,
    fingerprint: String,
    /// Relative cost estimate (particles × cells along the longer side).
    weight: u64,
    /// Particles at the start.
    particles: usize,
}

impl Plan {
    fn place(&self, concurrent_runs: usize) -> RowPlace {
        RowPlace {
            concurrent_runs,
            ..self.place.clone()
        }
    }
}

/// What a run leaves for resumption.
#[derive(Debug, Serialize, Deserialize)]
struct Kept {
    fingerprint: String,
    /// The executable that made it (see [`crate::provenance::build_id`]).
    build: String,
    row: StudyRow,
}

/// A case as run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CaseInfo {
    /// Name.
    pub name: String,
    /// Scenario file as the study names it.
    pub scenario: String,
    /// The error measure named by the study (`None`: the problem's primary).
    pub error: Option<String>,
    /// Target errors named by the study (empty: chosen from the results).
    pub targets: Vec<f64>,
    /// Other codes' figures.
    #[serde(default)]
    pub peers: Vec<Peer>,
}

/// The results file.
#[derive(Debug, Serialize, Deserialize)]
pub struct StudyResults {
    /// Study name.
    pub study: String,
    /// The ladder run.
    pub ladder: String,
    /// The command that made it.
    pub command: String,
    /// flipmhd version.
    pub version: String,
    /// The cases.
    pub cases: Vec<CaseInfo>,
    /// One row per run, in plan order.
    pub rows: Vec<StudyRow>,
}

/// What a study did.
#[derive(Debug)]
pub struct StudyOutcome {
    /// The results.
    pub results: StudyResults,
    /// Runs reused from an earlier, interrupted or finished, invocation.
    pub reused: usize,
    /// Runs made now.
    pub ran: usize,
}

/// A name safe as a directory name (ASCII letters, digits, `.` and `-`; the
/// rest become `_`; empty: `base`).
pub(crate) fn slug(s: &str) -> String {
    let out: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if out.is_empty() {
        "base".into()
    } else {
        out
    }
}

fn override_spec(path: &str, value: &serde_json::Value) -> String {
    format!("{path}={value}")
}

impl StudySpec {
    /// Reads and checks a study file.
    pub fn load(path: &Path) -> Result<StudySpec, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|cause| ScenarioError::Read {
            path: path.display().to_string(),
            cause,
        })?;
        let spec: StudySpec =
            serde_json::from_str(&text).map_err(|e| ScenarioError::Parse {
                origin: path.display().to_string(),
                line: e.line(),
                column: e.column(),
                message: {
                    let m = crate::scenario::serde_message(&e);
                    format!("{m}\n  fix: a study has `name`, `variants` [{{name, set}}] and `cases` [{{scenario, ladders, ...}}]; see docs/studies.md")
                },
            })?;
        spec.validate()?;
        Ok(spec)
    }

    fn validate(&self) -> Result<(), ScenarioError> {
        if self.variants.is_empty() {
            return Err(ScenarioError::invalid(
                "variants",
                "is empty",
                "name at least one variant (it may have no overrides: {\"name\": \"base\"})",
            ));
        }
        if self.cases.is_empty() {
            return Err(ScenarioError::invalid("cases", "is empty", "name at least one case: {\"scenario\": \"../sod.json\", \"ladders\": {\"default\": [64, 128]}}"));
        }
        let mut names: Vec<&str> = self.variants.iter().map(|v| v.name.as_str()).collect();
        names.sort();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(ScenarioError::invalid(
                "variants",
                format!("names `{}` twice", w[0]),
                "give every variant its own name",
            ));
        }
        if names.iter().any(|n| n.trim().is_empty()) {
            return Err(ScenarioError::invalid(
                "variants",
                "has an empty name",
                "name every variant",
            ));
        }
        for (k, c) in self.cases.iter().enumerate() {
            if c.ladders.is_empty() {
                return Err(ScenarioError::invalid(
                    format!("cases[{k}].ladders"),
                    "is empty",
                    "give at least a `default` ladder, e.g. {\"default\": [32, 64]}",
                ));
            }
            for (name, rungs) in &c.ladders {
                if rungs.is_empty() {
                    return Err(ScenarioError::invalid(
                        format!("cases[{k}].ladders.{name}"),
                        "has no rungs",
                        "list at least one resolution",
                    ));
                }
                if rungs.iter().any(|r| matches!(r, Rung::Cells(0))) {
                    return Err(ScenarioError::invalid(
                        format!("cases[{k}].ladders.{name}"),
                        "has a rung of 0 cells",
                        "give cells along x as positive integers",
                    ));
                }
            }
            for t in &c.targets {
                if !(t.is_finite() && *t > 0.0) {
                    return Err(ScenarioError::invalid(
                        format!("cases[{k}].targets"),
                        format!("holds {t}"),
                        "target errors are positive numbers",
                    ));
                }
            }
            for (j, p) in c.peers.iter().enumerate() {
                let field = format!("cases[{k}].peers[{j}]");
                let n = p.resolution.len();
                if n == 0
                    || p.error.len() != n
                    || !(p.wall_seconds.is_empty() || p.wall_seconds.len() == n)
                {
                    return Err(ScenarioError::invalid(
                        field,
                        format!(
                            "has {n} resolutions, {} errors and {} wall times",
                            p.error.len(),
                            p.wall_seconds.len()
                        ),
                        "give one error (and, if known, one wall time) per resolution",
                    ));
                }
                if p.error
                    .iter()
                    .chain(&p.wall_seconds)
                    .any(|v| !(v.is_finite() && *v > 0.0))
                    || p.resolution.contains(&0)
                {
                    return Err(ScenarioError::invalid(
                        field,
                        "holds a value that is not positive",
                        "errors, wall times and resolutions of a peer are positive numbers",
                    ));
                }
            }
            if let Some(vs) = &c.variants {
                for v in vs {
                    if !self.variants.iter().any(|x| &x.name == v) {
                        return Err(ScenarioError::invalid(
                            format!("cases[{k}].variants"),
                            format!("names `{v}`, which is not a variant of the study"),
                            format!("use one of: {}", names.join(", ")),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// Every run of the study at `ladder`, loaded and checked (scenario and
    /// plugins built), before any of them runs.
    fn plans(&self, study_path: &Path, ladder: &str) -> anyhow::Result<(Vec<Plan>, Vec<CaseInfo>)> {
        let base_dir = study_path.parent().unwrap_or(Path::new("."));
        let version = env!("CARGO_PKG_VERSION");
        let mut plans = Vec::new();
        let mut case_names = Vec::new();
        let mut infos = Vec::new();
        for (k, c) in self.cases.iter().enumerate() {
            let path = base_dir.join(&c.scenario);
            let common: Vec<String> = self
                .set
                .iter()
                .chain(&c.set)
                .map(|(p, v)| override_spec(p, v))
                .collect();
            let base = Scenario::load(&path, &common)
                .with_context(|| format!("case {k} ({})", c.scenario.display()))?;
            let case = c.name.clone().unwrap_or_else(|| base.scenario.name.clone());
            if case_names.contains(&case) {
                bail!("study `{}`: two cases are named `{case}`\n  fix: give the cases distinct `name`s", self.name);
            }
            case_names.push(case.clone());
            infos.push(CaseInfo {
                name: case.clone(),
                scenario: c.scenario.display().to_string(),
                error: c.error.clone(),
                targets: c.targets.clone(),
                peers: c.peers.clone(),
            });
            let rungs = c.ladders.get(ladder).ok_or_else(|| {
                anyhow!(
                    "case `{case}` has no ladder `{ladder}`\n  fix: use one of: {}",
                    c.ladders.keys().cloned().collect::<Vec<_>>().join(", ")
                )
            })?;
            let (nx0, ny0) = (base.scenario.grid.nx, base.scenario.grid.ny);
            for v in &self.variants {
                if let Some(only) = &c.variants {
                    if !only.contains(&v.name) {
                        continue;
                    }
                }
                for rung in rungs {
                    let mut sets = common.clone();
                    sets.extend(v.set.iter().map(|(p, x)| override_spec(p, x)));
                    match rung {
                        Rung::Cells(n) => {
                            sets.push(format!("grid.nx={n}"));
                            match c.scale {
                                Scale::Xy => {
                                    let ny = ((ny0 as f64 * *n as f64 / nx0 as f64).round()
                                        as usize)
                                        .max(1);
                                    sets.push(format!("grid.ny={ny}"));
                                }
                                Scale::X => {}
                                Scale::Strip => {
                                    let [y0, y1] = base.scenario.domain.y;
                                    let y1 = y0 + (y1 - y0) * nx0 as f64 / *n as f64;
                                    sets.push(format!("domain.y={}", serde_json::json!([y0, y1])));
                                }
                            }
                        }
                        Rung::Set(map) => sets.extend(map.iter().map(|(p, x)| override_spec(p, x))),
                    }
                    let what = || format!("case `{case}`, variant `{}`, rung {rung:?}", v.name);
                    let loaded = Scenario::load(&path, &sets).with_context(what)?;
                    let sim = crate::step::Simulation::new(&loaded.scenario)
                        .map_err(|e| anyhow!("{}: {e}", what()))?;
                    let (nx, ny) = (loaded.scenario.grid.nx, loaded.scenario.grid.ny);
                    let particles = sim.particles.len();
                    let weight = particles as u64 * nx.max(ny) as u64;
                    drop(sim);
                    let rung_label = match rung {
                        Rung::Cells(_) => format!("{nx}x{ny}"),
                        Rung::Set(map) => map
                            .iter()
                            .map(|(p, x)| format!("{p}={x}"))
                            .collect::<Vec<_>>()
                            .join(","),
                    };
                    let fingerprint = format!(
                        "{:016x}",
                        crate::provenance::fnv1a(format!("{version}\n{}", loaded.json).as_bytes())
                    );
                    plans.push(Plan {
                        place: RowPlace {
                            run_dir: format!(
                                "runs/{}/{}/{}",
                                slug(&case),
                                slug(&v.name),
                                slug(&rung_label)
                            ),
                            case: case.clone(),
                            variant: v.name.clone(),
                            rung: rung_label,
                            resolution: nx,
                            error: c.error.clone(),
                            concurrent_runs: 0,
                        },
                        loaded,
                        fingerprint,
                        weight,
                        particles,
                    });
                }
            }
        }
        for (k, a) in plans.iter().enumerate() {
            if let Some(b) = plans[..k]
                .iter()
                .find(|b| b.place.run_dir == a.place.run_dir)
            {
                bail!(
                    "two runs of the study would share the directory {}: `{} / {} / {}` and `{} / {} / {}`\n  fix: {}",
                    a.place.run_dir, b.place.case, b.place.variant, b.place.rung, a.place.case, a.place.variant, a.place.rung,
                    if a.place.case == b.place.case && a.place.variant == b.place.variant {
                        "list each rung of a ladder once"
                    } else {
                        "give cases and variants names that differ in ASCII letters or digits (others become `_` in directory names)"
                    }
                );
            }
        }
        Ok((plans, infos))
    }
}

/// One run as planned (for `flipmhd study --plan`).
#[derive(Debug, Clone)]
pub struct PlannedRun {
    /// Case, variant, rung and directory (under the study's output directory).
    pub place: RowPlace,
    /// Particles at the start.
    pub particles: usize,
}

/// Every run of a study at `ladder`, checked (scenarios loaded, plugins
/// built) but not run.
pub fn plan(study_path: &Path, ladder: &str) -> anyhow::Result<Vec<PlannedRun>> {
    let spec = StudySpec::load(study_path)?;
    let (plans, _) = spec.plans(study_path, ladder)?;
    Ok(plans
        .into_iter()
        .map(|p| PlannedRun {
            place: p.place,
            particles: p.particles,
        })
        .collect())
}

fn read_kept(path: &Path) -> Option<Kept> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

/// Runs a study (resuming from the runs already in `opts.out_dir`) and
/// writes its tables, report and plots.
pub fn study(study_path: &Path, opts: &StudyOptions) -> anyhow::Result<StudyOutcome> {
    let spec = StudySpec::load(study_path)?;
    if opts.jobs == 0 {
        bail!("--jobs 0: run at least one job");
    }
    if opts.threads == Some(0) {
        bail!("--threads 0: give at least one thread");
    }
    let (plans, cases) = spec.plans(study_path, &opts.ladder)?;
    crate::run::prepare_output_dir(&opts.out_dir)?;
    // Reuse what an earlier invocation of the same build finished.
    let build = crate::provenance::build_id();
    let mut rows: Vec<Option<StudyRow>> = plans
        .iter()
        .map(|p| {
            read_kept(&opts.out_dir.join(&p.place.run_dir).join("result.json"))
                .filter(|k| k.fingerprint == p.fingerprint && k.build == build)
                .map(|k| {
                    let mut row = k.row;
                    row.place(&p.place(opts.jobs));
                    row
                })
        })
        .collect();
    let reused = rows.iter().filter(|r| r.is_some()).count();
    let todo: Vec<usize> = (0..plans.len()).filter(|&k| rows[k].is_none()).collect();
    let workers = opts.jobs.min(todo.len()).max(1);
    let threads = opts.threads.unwrap_or_else(|| {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        (cores / workers).max(1)
    });
    let total_weight: u64 = plans.iter().map(|p| p.weight).sum();
    let done_weight: u64 = plans
        .iter()
        .zip(&rows)
        .filter(|(_, r)| r.is_some())
        .map(|(p, _)| p.weight)
        .sum();
    let bar = if opts.progress && std::io::stderr().is_terminal() {
        let b = indicatif::ProgressBar::new(total_weight.max(1));
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:40} {percent:>3}% ETA {eta} {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b.set_position(done_weight);
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let say = |line: String| {
        if bar.is_hidden() {
            eprintln!("{line}");
        } else {
            bar.println(line);
        }
    };
    if reused > 0 {
        say(format!(
            "study {}: reusing {reused} finished run(s) of {}, {} to run",
            spec.name,
            plans.len(),
            todo.len()
        ));
    }

    let slots: Mutex<&mut Vec<Option<StudyRow>>> = Mutex::new(&mut rows);
    let next = AtomicUsize::new(0);
    let finished = AtomicUsize::new(reused);
    let fatal: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    let ran = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| loop {
                if fatal.lock().map_or(true, |f| f.is_some()) {
                    return;
                }
                let Some(&k) = todo.get(next.fetch_add(1, Ordering::SeqCst)) else {
                    return;
                };
                let plan = &plans[k];
                bar.set_message(format!(
                    "{} / {} / {}",
                    plan.place.case, plan.place.variant, plan.place.rung
                ));
                let dir = opts.out_dir.join(&plan.place.run_dir);
                let run_opts = RunOptions {
                    out_dir: dir.clone(),
                    threads: Some(threads),
                    progress: false,
                    snapshots: false,
                    // A run the study runs (again) is the study's own.
                    overwrite: true,
                    checkpoint_every: None,
                    stop_after: None,
                };
                let place = plan.place(workers);
                // A panic inside one run (a bug) is that run's failure, not
                // the end of the study.
                let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    run_to_summary(&plan.loaded, &run_opts)
                }));
                let row = match outcome {
                    Ok(Ok(s)) => StudyRow::from_summary(&place, &s),
                    Err(panic) => {
                        let what = panic
                            .downcast_ref::<String>()
                            .cloned()
                            .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                            .unwrap_or_else(|| "unknown panic".into());
                        StudyRow::without_summary(
                            &place,
                            format!("the run panicked (a bug in flipmhd or a plugin): {what}"),
                        )
                    }
                    Ok(Err(e)) => {
                        if let Ok(mut f) = fatal.lock() {
                            f.get_or_insert(anyhow!(
                                "{} / {} / {}: {e}",
                                plan.place.case,
                                plan.place.variant,
                                plan.place.rung
                            ));
                        }
                        return;
                    }
                };
                let kept = Kept {
                    fingerprint: plan.fingerprint.clone(),
                    build: build.clone(),
                    row: row.clone(),
                };
                let path = dir.join("result.json");
                let text = serde_json::to_string_pretty(&kept).expect("row serialises");
                if let Err(e) = write_atomic(&path, text.as_bytes()) {
                    if let Ok(mut f) = fatal.lock() {
                        f.get_or_insert(anyhow!("cannot write {}: {e}", path.display()));
                    }
                    return;
                }
                ran.fetch_add(1, Ordering::SeqCst);
                let n = finished.fetch_add(1, Ordering::SeqCst) + 1;
                bar.inc(plan.weight);
                let err = match (&row.error_measure, row.error) {
                    (Some(m), Some(v)) => format!(", {m} = {v:.3e}"),
                    _ => String::new(),
                };
                say(format!(
                    "[{n}/{}] {} / {} / {}: {} in {:.2} s{err}",
                    plans.len(),
                    plan.place.case,
                    plan.place.variant,
                    plan.place.rung,
                    row.status,
                    row.wall_seconds
                ));
                if let Ok(mut s) = slots.lock() {
                    s[k] = Some(row);
                }
            });
        }
    });
    bar.finish_and_clear();
    if let Some(e) = fatal.into_inner().ok().flatten() {
        return Err(e.context(format!(
            "study {} stopped; the runs that finished are kept, run the same command again to resume",
            spec.name
        )));
    }
    let results = StudyResults {
        study: spec.name.clone(),
        ladder: opts.ladder.clone(),
        command: opts.command.clone(),
        version: env!("CARGO_PKG_VERSION").into(),
        cases,
        rows: rows.into_iter().flatten().collect(),
    };
    write_outputs(&spec, &results, &opts.out_dir)?;
    Ok(StudyOutcome {
        results,
        reused,
        ran: ran.into_inner(),
    })
}

// ---------------------------------------------------------------------------
// Analysis
// ---------------------------------------------------------------------------

/// Least-squares fit `log y = a + s log x`; `None` with fewer than two
/// distinct positive points. Returns the slope `s` and `a`.
pub fn fit_loglog(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    let n = pts.len() as f64;
    if pts.len() < 2 {
        return None;
    }
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx <= 1e-24 {
        return None;
    }
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let s = sxy / sxx;
    Some((s, my - s * mx))
}

/// The wall seconds at which a ladder first reaches `target`, interpolated
/// log–log between the rung above the target and the first rung at or
/// below it (`points` in ladder order: (wall, error)). `None` if no rung
/// reaches it; the bool is true when the coarsest rung already does (the
/// time is then an upper bound).
pub fn time_to_target(points: &[(f64, f64)], target: f64) -> Option<(f64, bool)> {
    let k = points.iter().position(|&(_, e)| e <= target)?;
    if k == 0 {
        return Some((points[0].0, true));
    }
    let ((t0, e0), (t1, e1)) = (points[k - 1], points[k]);
    if !(t0 > 0.0 && t1 > 0.0 && e0 > 0.0 && e1 > 0.0) || e0 == e1 {
        return Some((t1, false));
    }
    let f = (target.ln() - e0.ln()) / (e1.ln() - e0.ln());
    Some(((t0.ln() + f * (t1.ln() - t0.ln())).exp(), false))
}

/// Round targets (1, 2, 5 × 10^k) spread over `[lo, hi]`, at most `n`.
fn auto_targets(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !(lo > 0.0 && hi > lo && lo.is_finite() && hi.is_finite()) {
        return Vec::new();
    }
    let mut all = Vec::new();
    for d in (lo.log10().floor() as i32 - 1)..=(hi.log10().ceil() as i32 + 1) {
        for m in [1.0, 2.0, 5.0] {
            let v = m * 10f64.powi(d);
            // Strictly inside: a target every variant reaches at once, or
            // none reaches, says nothing.
            if v > lo * 1.0001 && v < hi / 1.0001 {
                all.push(v);
            }
        }
    }
    if all.len() <= n {
        return all;
    }
    (0..n)
        .map(|k| all[(k * (all.len() - 1) + (n - 1) / 2) / (n - 1).max(1)])
        .collect()
}

/// The rows of one case and variant, in ladder order.
fn ladder_points<'a>(rows: &'a [StudyRow], case: &str, variant: &str) -> Vec<&'a StudyRow> {
    rows.iter()
        .filter(|r| r.case == case && r.variant == variant)
        .collect()
}

/// A ladder's completed points: (cells along x, wall seconds, error).
type Points = Vec<(usize, f64, f64)>;

/// The completed rows with a positive error, by increasing resolution
/// (whatever the order of the ladder).
fn completed(rs: &[&StudyRow]) -> Points {
    let mut pts: Points = rs
        .iter()
        .filter(|r| r.status == "completed")
        .filter_map(|r| r.error.map(|e| (r.resolution, r.wall_seconds, e)))
        .filter(|(_, _, e)| *e > 0.0)
        .collect();
    pts.sort_by_key(|q| q.0);
    pts
}

/// The fitted convergence of one case and variant.
#[derive(Debug, Clone, Serialize)]
pub struct Convergence {
    /// Order in resolution: `error ∝ N^-order`.
    pub order: Option<f64>,
    /// Order between successive rungs.
    pub local_orders: Vec<f64>,
    /// Exponent in wall time: `error ∝ wall^slope`.
    pub wall_slope: Option<f64>,
}

/// Fits one variant's ladder.
pub fn convergence(rows: &[&StudyRow]) -> Convergence {
    fit_points(&completed(rows))
}

fn fit_points(pts: &Points) -> Convergence {
    let order = fit_loglog(
        &pts.iter()
            .map(|&(n, _, e)| (n as f64, e))
            .collect::<Vec<_>>(),
    )
    .map(|(s, _)| -s);
    let wall_slope =
        fit_loglog(&pts.iter().map(|&(_, t, e)| (t, e)).collect::<Vec<_>>()).map(|(s, _)| s);
    let local_orders = pts
        .windows(2)
        .filter(|w| w[1].0 != w[0].0)
        .map(|w| -(w[1].2 / w[0].2).ln() / (w[1].0 as f64 / w[0].0 as f64).ln())
        .collect();
    Convergence {
        order,
        local_orders,
        wall_slope,
    }
}

// ---------------------------------------------------------------------------
// Outputs
// ---------------------------------------------------------------------------

/// Seconds with three significant digits for short runs.
fn secs(x: f64) -> String {
    if x < 1.0 {
        format!("{x:.3}")
    } else {
        format!("{x:.2}")
    }
}

fn sci(v: Option<f64>) -> String {
    v.map_or("–".into(), |x| format!("{x:.3e}"))
}

fn cases_in(rows: &[StudyRow]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for r in rows {
        if !out.contains(&r.case) {
            out.push(r.case.clone());
        }
    }
    out
}

fn variants_in(rows: &[StudyRow], case: &str) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for r in rows.iter().filter(|r| r.case == case) {
        if !out.contains(&r.variant) {
            out.push(r.variant.clone());
        }
    }
    out
}

/// Every error measure the rows report, sorted (the columns of a table).
pub(crate) fn error_keys<'a>(rows: impl Iterator<Item = &'a StudyRow>) -> Vec<String> {
    let mut keys: Vec<String> = rows.flat_map(|r| r.errors.keys().cloned()).collect();
    keys.sort();
    keys.dedup();
    keys
}

/// `results.csv`: one row per run, every error measure a column.
pub fn results_csv(rows: &[StudyRow]) -> String {
    let keys = error_keys(rows.iter());
    let mut s = String::from("case,variant,rung,resolution,cells,status,error_measure,error");
    for k in &keys {
        s.push_str(&format!(",{k}"));
    }
    s.push_str(",mass_rel,energy_rel,momentum_abs,div_b_max_rel,div_b_l2_rel,magnetic_energy_ratio,min_density,min_pressure,floors_used,limiters_used,safety,steps,time,wall_seconds,step_seconds,particles,threads,concurrent_runs,particle_steps_per_second,cell_steps_per_second,failure\n");
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x:e}"));
    let quote = |t: &str| format!("\"{}\"", t.replace('"', "'").replace('\n', " "));
    for r in rows {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{}",
            quote(&r.case),
            quote(&r.variant),
            quote(&r.rung),
            r.resolution,
            r.cells,
            r.status,
            r.error_measure.as_deref().unwrap_or(""),
            opt(r.error)
        ));
        for k in &keys {
            s.push_str(&format!(",{}", opt(r.errors.get(k).copied())));
        }
        s.push_str(&format!(
            ",{},{},{},{},{},{},{},{},{},{},{},{},{:e},{:e},{:e},{},{},{},{:e},{:e},{}\n",
            opt(r.mass_rel),
            opt(r.energy_rel),
            opt(r.momentum_abs),
            opt(r.div_b_max_rel),
            opt(r.div_b_l2_rel),
            opt(r.magnetic_energy_ratio),
            opt(r.min_density),
            opt(r.min_pressure),
            r.floors_used,
            r.limiters_used,
            quote(
                &r.safety
                    .iter()
                    .map(|(k, v)| format!("{k}={v}"))
                    .collect::<Vec<_>>()
                    .join(";")
            ),
            r.steps,
            r.time,
            r.wall_seconds,
            r.step_seconds,
            r.particles,
            r.threads,
            r.concurrent_runs,
            r.particle_steps_per_second,
            r.cell_steps_per_second,
            r.failure.as_deref().map(quote).unwrap_or_default()
        ));
    }
    s
}

fn plot_name(case: &str, what: &str) -> String {
    format!("{}_{what}.png", slug(case))
}

/// One line of a case's plots and tables: a variant's completed points or
/// a peer's figures, by increasing resolution.
#[derive(Debug, Clone)]
struct Line {
    name: String,
    points: Points,
    peer: bool,
}

/// Each variant's completed points, then each peer's (named `<peer>
/// (peer)`; wall seconds NaN where the peer gives none).
fn case_lines(results: &StudyResults, case: &str) -> Vec<Line> {
    let mut out: Vec<Line> = variants_in(&results.rows, case)
        .into_iter()
        .map(|v| Line {
            points: completed(&ladder_points(&results.rows, case, &v)),
            name: v,
            peer: false,
        })
        .collect();
    if let Some(info) = results.cases.iter().find(|c| c.name == case) {
        for p in &info.peers {
            let mut points: Points = p
                .resolution
                .iter()
                .zip(&p.error)
                .enumerate()
                .map(|(k, (&n, &e))| (n, p.wall_seconds.get(k).copied().unwrap_or(f64::NAN), e))
                .collect();
            points.sort_by_key(|q| q.0);
            out.push(Line {
                name: format!("{} (peer)", p.name),
                points,
                peer: true,
            });
        }
    }
    out
}

/// The case's two plots as (file name, PNG bytes); none when no variant
/// has a completed run with a positive error.
fn case_plots(results: &StudyResults, case: &str) -> anyhow::Result<Vec<(String, Vec<u8>)>> {
    let lines: Vec<Line> = case_lines(results, case)
        .into_iter()
        .filter(|l| !l.points.is_empty())
        .collect();
    if lines.iter().all(|l| l.peer) {
        return Ok(Vec::new());
    }
    let measure = case_measure(&results.rows, case).unwrap_or_else(|| "error".into());
    let column = |l: &Line, k: usize| -> Vec<f64> {
        l.points
            .iter()
            .map(|q| match k {
                0 => q.0 as f64,
                1 => q.1,
                _ => q.2,
            })
            .collect()
    };
    let mut out = Vec::new();

    // Error against wall seconds, points labelled by resolution; only lines
    // whose every wall time is known.
    let timed: Vec<&Line> = lines
        .iter()
        .filter(|l| l.points.iter().all(|q| q.1.is_finite()))
        .collect();
    let cols: Vec<(Vec<f64>, Vec<f64>)> =
        timed.iter().map(|l| (column(l, 1), column(l, 2))).collect();
    let series: Vec<Series> = timed
        .iter()
        .zip(&cols)
        .map(|(l, (t, e))| Series {
            name: &l.name,
            x: t,
            y: e,
            style: SeriesStyle::LinePoints,
        })
        .collect();
    let labels: Vec<PointLabel> = timed
        .iter()
        .flat_map(|l| {
            l.points.iter().map(|&(n, t, e)| PointLabel {
                x: t,
                y: e,
                text: n.to_string(),
            })
        })
        .collect();
    let png = line_png_labelled(
        &format!("{case}: {measure} against wall time"),
        "wall seconds",
        &measure,
        &series,
        true,
        true,
        &labels,
    )?;
    out.push((plot_name(case, "error_vs_wall"), png));

    // Error against resolution, with reference slopes N^-1 and N^-2 through
    // the geometric mean of the variants' errors at their coarsest common
    // resolution.
    let cols: Vec<(Vec<f64>, Vec<f64>)> =
        lines.iter().map(|l| (column(l, 0), column(l, 2))).collect();
    let ours = || {
        lines
            .iter()
            .filter(|l| !l.peer)
            .flat_map(|l| l.points.iter())
    };
    let nmin = ours().map(|q| q.0).min().unwrap_or(0) as f64;
    let nmax = ours().map(|q| q.0).max().unwrap_or(0) as f64;
    let coarse: Vec<f64> = ours().filter(|q| q.0 as f64 == nmin).map(|q| q.2).collect();
    let anchor = (coarse.iter().map(|e| e.ln()).sum::<f64>() / coarse.len().max(1) as f64).exp();
    let ref_x = vec![nmin, nmax];
    let ref1 = vec![anchor, anchor * nmin / nmax];
    let ref2 = vec![anchor, anchor * (nmin / nmax).powi(2)];
    let mut series: Vec<Series> = lines
        .iter()
        .zip(&cols)
        .map(|(l, (n, e))| Series {
            name: &l.name,
            x: n,
            y: e,
            style: SeriesStyle::LinePoints,
        })
        .collect();
    if nmax > nmin && !coarse.is_empty() && anchor.is_finite() && anchor > 0.0 {
        series.push(Series {
            name: "N^-1 (reference)",
            x: &ref_x,
            y: &ref1,
            style: SeriesStyle::Dashed,
        });
        series.push(Series {
            name: "N^-2 (reference)",
            x: &ref_x,
            y: &ref2,
            style: SeriesStyle::Dotted,
        });
    }
    let png = line_png_labelled(
        &format!("{case}: {measure} against resolution"),
        "cells along x",
        &measure,
        &series,
        true,
        true,
        &[],
    )?;
    out.push((plot_name(case, "error_vs_resolution"), png));
    Ok(out)
}

/// The error measure of a case (the first row's that has one).
fn case_measure(rows: &[StudyRow], case: &str) -> Option<String> {
    rows.iter()
        .filter(|r| r.case == case)
        .find_map(|r| r.error_measure.clone())
}

/// The overview table: every run on one line, with what a reader of an
/// extreme case asks first (did it complete, how positive did it stay,
/// which safety mechanism acted, why did it fail).
fn overview(rows: &[StudyRow]) -> String {
    let mut s = String::from(
        "## Overview\n\n| case | variant | rung | status | error | energy_rel | min density | min pressure | wall s | safety mechanisms that acted | failure |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let err = match (&r.error_measure, r.error) {
            (Some(m), Some(v)) => format!("{m} {v:.3e}"),
            _ => "–".into(),
        };
        let safety = if r.safety.is_empty() {
            "none".to_string()
        } else {
            r.safety
                .iter()
                .map(|(k, v)| format!("{k} {v}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let failure = r
            .failure
            .as_deref()
            .and_then(|f| f.lines().next())
            .unwrap_or("–")
            .replace('|', "/");
        s.push_str(&format!(
            "| {} | {} | {} | {} | {err} | {} | {} | {} | {} | {safety} | {failure} |\n",
            r.case,
            r.variant,
            r.rung,
            r.status,
            sci(r.energy_rel),
            sci(r.min_density),
            sci(r.min_pressure),
            secs(r.wall_seconds)
        ));
    }
    s.push('\n');
    s
}

/// `report.md`.
pub fn report(spec: &StudySpec, results: &StudyResults) -> String {
    let rows = &results.rows;
    let mut s = format!("# Study `{}`\n\n", results.study);
    s.push_str(&format!(
        "Regenerate with:\n\n```sh\n{}\n```\n\n",
        results.command
    ));
    if !spec.description.is_empty() {
        s.push_str(&format!("{}\n\n", spec.description));
    }
    let failed = rows.iter().filter(|r| r.status != "completed").count();
    let wall: f64 = rows.iter().map(|r| r.wall_seconds).sum();
    let distinct = |f: fn(&StudyRow) -> usize| {
        let mut t: Vec<usize> = rows.iter().filter(|r| r.steps > 0).map(f).collect();
        t.sort();
        t.dedup();
        t
    };
    let threads = distinct(|r| r.threads);
    let jobs = distinct(|r| r.concurrent_runs);
    s.push_str(&format!(
        "Ladder `{}`, {} runs ({} failed), {:.0} s of run wall time in all, {} worker thread(s) per run, flipmhd {}. \
         Wall seconds are whole runs (set-up and diagnostics included, no snapshot files). \
         Errors are absolute values of the problem's own measures.\n\n",
        results.ladder,
        rows.len(),
        failed,
        wall,
        threads.iter().map(|t| t.to_string()).collect::<Vec<_>>().join("/"),
        results.version
    ));
    if threads.len() > 1 || jobs.iter().any(|&j| j > 1) {
        s.push_str(&format!(
            "**Warning:** the runs were made with {} worker thread(s) and {} run(s) at a time: their wall times do not compare one to one.\n\n",
            threads.iter().map(|t| t.to_string()).collect::<Vec<_>>().join(" or "),
            jobs.iter().map(|t| t.to_string()).collect::<Vec<_>>().join(" or ")
        ));
    }
    s.push_str(&overview(rows));
    for case in cases_in(rows) {
        let variants = variants_in(rows, &case);
        let case_rows: Vec<&StudyRow> = rows.iter().filter(|r| r.case == case).collect();
        let measure = case_measure(rows, &case).unwrap_or_else(|| "(none)".into());
        let scenario = results
            .cases
            .iter()
            .find(|c| c.name == case)
            .map_or(String::new(), |c| format!("Scenario `{}`; e", c.scenario));
        s.push_str(&format!(
            "## {case}\n\n{}rror measure `{measure}`.\n\n",
            if scenario.is_empty() {
                "E".into()
            } else {
                scenario
            }
        ));
        let mut measures: Vec<&str> = case_rows
            .iter()
            .filter_map(|r| r.error_measure.as_deref())
            .collect();
        measures.sort();
        measures.dedup();
        if measures.len() > 1 {
            s.push_str(&format!(
                "**Warning:** the runs of this case report different principal measures ({}): the fits and targets mix them. Name one with the case's `error`.\n\n",
                measures.join(", ")
            ));
        }
        let lines = case_lines(results, &case);
        if lines.iter().any(|l| !l.peer && !l.points.is_empty()) {
            s.push_str(&format!(
                "![error against wall time]({})\n![error against resolution]({})\n\n",
                plot_name(&case, "error_vs_wall"),
                plot_name(&case, "error_vs_resolution")
            ));
        } else {
            s.push_str("No completed run has a positive error: nothing to plot or fit.\n\n");
        }

        // Fitted orders.
        s.push_str("### Convergence\n\n| variant | order in resolution (fit) | between rungs | error ∝ wall^s, s = | finest error | its wall s | failed rungs |\n|---|---|---|---|---|---|---|\n");
        for Line {
            name: v,
            points: pts,
            ..
        } in &lines
        {
            let c = fit_points(pts);
            let last = pts.last();
            let fails: Vec<&str> = ladder_points(rows, &case, v)
                .into_iter()
                .filter(|r| r.status != "completed")
                .map(|r| r.rung.as_str())
                .collect();
            s.push_str(&format!(
                "| {v} | {} | {} | {} | {} | {} | {} |\n",
                c.order.map_or("–".into(), |o| format!("{o:.2}")),
                if c.local_orders.is_empty() {
                    "–".into()
                } else {
                    c.local_orders
                        .iter()
                        .map(|o| format!("{o:.2}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                },
                c.wall_slope.map_or("–".into(), |o| format!("{o:.2}")),
                sci(last.map(|q| q.2)),
                last.filter(|q| q.1.is_finite())
                    .map_or("–".into(), |q| secs(q.1)),
                if fails.is_empty() {
                    "–".into()
                } else {
                    fails.join(", ")
                }
            ));
        }
        s.push('\n');

        // Fastest to each target.
        let targets = {
            let given = results
                .cases
                .iter()
                .find(|c| c.name == case)
                .map(|c| c.targets.clone())
                .unwrap_or_default();
            if given.is_empty() {
                let errs: Vec<f64> = case_rows
                    .iter()
                    .filter(|r| r.status == "completed")
                    .filter_map(|r| r.error)
                    .filter(|e| *e > 0.0)
                    .collect();
                let lo = errs.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = errs.iter().copied().fold(0.0, f64::max);
                auto_targets(lo, hi, 4)
            } else {
                given
            }
        };
        if !targets.is_empty() {
            s.push_str("### Fastest to each target error\n\nWall seconds interpolated log–log between the rungs that bracket the target (`≤`: the coarsest rung is already below it). Peers (other codes' figures, where their wall times are known) compete too.\n\n| target | fastest | wall s | runner-up | wall s | × | all that reach it (wall s) | not reached by |\n|---|---|---|---|---|---|---|---|\n");
            for t in &targets {
                let mut times: Vec<(String, f64, bool)> = Vec::new();
                let mut missed = Vec::new();
                for Line {
                    name: v,
                    points: pts,
                    ..
                } in &lines
                {
                    if pts.iter().any(|q| !q.1.is_finite()) {
                        continue;
                    }
                    let pts: Vec<(f64, f64)> = pts.iter().map(|q| (q.1, q.2)).collect();
                    match time_to_target(&pts, *t) {
                        Some((w, bound)) => times.push((v.clone(), w, bound)),
                        None => missed.push(v.as_str()),
                    }
                }
                times.sort_by(|a, b| a.1.total_cmp(&b.1));
                let cell = |x: Option<&(String, f64, bool)>| match x {
                    Some((v, w, b)) => (
                        v.clone(),
                        format!("{}{}", if *b { "≤ " } else { "" }, secs(*w)),
                    ),
                    None => ("–".into(), "–".into()),
                };
                let (v1, w1) = cell(times.first());
                let (v2, w2) = cell(times.get(1));
                let ratio = match (times.first(), times.get(1)) {
                    (Some(a), Some(b)) if a.1 > 0.0 => format!("{:.2}", b.1 / a.1),
                    _ => "–".into(),
                };
                let every = times
                    .iter()
                    .map(|(v, w, b)| format!("{v} {}{}", if *b { "≤ " } else { "" }, secs(*w)))
                    .collect::<Vec<_>>()
                    .join("; ");
                s.push_str(&format!(
                    "| {t:e} | {v1} | {w1} | {v2} | {w2} | {ratio} | {every} | {} |\n",
                    if missed.is_empty() {
                        "–".into()
                    } else {
                        missed.join(", ")
                    }
                ));
            }
            s.push('\n');
        }

        // One table per variant.
        let keys = error_keys(case_rows.iter().copied());
        let magnetic = case_rows.iter().any(|r| r.div_b_max_rel.is_some());
        for v in &variants {
            s.push_str(&format!("### {case}: {v}\n\n| rung | status | "));
            for k in &keys {
                s.push_str(&format!("{k} | "));
            }
            if magnetic {
                s.push_str("div_b_max_rel | ");
            }
            s.push_str("energy_rel | steps | wall s | particle-steps/s |\n|");
            for _ in 0..keys.len() + 6 + usize::from(magnetic) {
                s.push_str("---|");
            }
            s.push('\n');
            let ladder = ladder_points(rows, &case, v);
            for r in &ladder {
                s.push_str(&format!("| {} | {} | ", r.rung, r.status));
                for k in &keys {
                    let cell = match r.errors.get(k) {
                        Some(x) if k.contains("ratio") => format!("{x:.6}"),
                        Some(x) => format!("{x:.3e}"),
                        None if r.errors_not_computed.contains(k) => "not computed".into(),
                        None => "–".into(),
                    };
                    s.push_str(&format!("{cell} | "));
                }
                if magnetic {
                    s.push_str(&format!("{} | ", sci(r.div_b_max_rel)));
                }
                s.push_str(&format!(
                    "{} | {} | {} | {:.3e} |\n",
                    sci(r.energy_rel),
                    r.steps,
                    secs(r.wall_seconds),
                    r.particle_steps_per_second
                ));
            }
            for r in &ladder {
                if let Some(f) = &r.failure {
                    let first = f.lines().next().unwrap_or("");
                    s.push_str(&format!("\n{}: {first}\n", r.rung));
                }
            }
            s.push('\n');
        }
    }
    s
}

fn write_outputs(spec: &StudySpec, results: &StudyResults, dir: &Path) -> anyhow::Result<()> {
    // Everything is made before anything is written, so that a failure
    // leaves the previous set of files whole.
    let mut plots = Vec::new();
    for case in cases_in(&results.rows) {
        plots.extend(case_plots(results, &case).with_context(|| format!("plots of case {case}"))?);
        // A case with nothing to plot now keeps no plots of an earlier run.
        for what in ["error_vs_wall", "error_vs_resolution"] {
            let name = plot_name(&case, what);
            if !plots.iter().any(|(n, _)| *n == name) {
                let _ = std::fs::remove_file(dir.join(name));
            }
        }
    }
    let report = report(spec, results);
    let json = serde_json::to_string_pretty(results)?;
    write_atomic(&dir.join("results.json"), json.as_bytes())?;
    write_atomic(
        &dir.join("results.csv"),
        results_csv(&results.rows).as_bytes(),
    )?;
    for (name, png) in &plots {
        write_atomic(&dir.join(name), png)?;
    }
    write_atomic(&dir.join("report.md"), report.as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_recovers_a_power_law() {
        let pts: Vec<(f64, f64)> = [16.0, 32.0, 64.0]
            .iter()
            .map(|&n: &f64| (n, 3.0 * n.powf(-2.0)))
            .collect();
        let (s, a) = fit_loglog(&pts).unwrap();
        assert!((s + 2.0).abs() < 1e-12, "{s}");
        assert!((a - 3f64.ln()).abs() < 1e-12);
        assert!(fit_loglog(&pts[..1]).is_none());
        assert!(fit_loglog(&[(1.0, 1.0), (1.0, 2.0)]).is_none());
    }

    #[test]
    fn target_time_interpolates_log_log() {
        // error ∝ wall^-1: reaching 1e-2 from (1 s, 1e-1) and (100 s, 1e-3) takes 10 s.
        let pts = [(1.0, 1e-1), (100.0, 1e-3)];
        let (t, bound) = time_to_target(&pts, 1e-2).unwrap();
        assert!((t - 10.0).abs() < 1e-9 && !bound, "{t}");
        assert_eq!(time_to_target(&pts, 1.0), Some((1.0, true)));
        assert_eq!(time_to_target(&pts, 1e-4), None);
    }

    #[test]
    fn automatic_targets_are_round_and_inside() {
        let t = auto_targets(3e-4, 2e-2, 4);
        assert!(!t.is_empty() && t.len() <= 4, "{t:?}");
        assert!(t.iter().all(|&v| v > 3e-4 && v < 2e-2), "{t:?}");
        assert!(t.windows(2).all(|w| w[0] < w[1]));
        assert!(auto_targets(1.0, 1.0, 4).is_empty());
    }
}
