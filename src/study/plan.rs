//! The plan of a study: every run at the chosen ladder, each scenario
//! loaded and its plugins built before any runs, each with its own
//! directory and fingerprint.

use super::results::CaseInfo;
use super::rows::RowPlace;
use super::spec::{CaseSpec, Rung, Scale, StudySpec, VariantSpec};
use crate::scenario::{LoadedScenario, Scenario};
use anyhow::{anyhow, bail, Context};
use std::path::{Path, PathBuf};

/// One planned run.
#[derive(Debug)]
pub(super) struct Plan {
    /// Where its row belongs (`concurrent_runs` is set when it runs).
    pub(super) place: RowPlace,
    pub(super) loaded: LoadedScenario,
    pub(super) fingerprint: String,
    /// Relative cost estimate (particles × cells along the longer side).
    pub(super) weight: u64,
    /// Particles at the start.
    pub(super) particles: usize,
}

impl Plan {
    /// Where its row belongs, with `concurrent_runs` runs at a time.
    pub(super) fn place(&self, concurrent_runs: usize) -> RowPlace {
        RowPlace {
            concurrent_runs,
            ..self.place.clone()
        }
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
    let (plans, _) = plan_runs(&spec, study_path, ladder)?;
    Ok(plans
        .into_iter()
        .map(|p| PlannedRun {
            place: p.place,
            particles: p.particles,
        })
        .collect())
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

/// A case as planned: its scenario file and name, the overrides of the
/// study and the case, and its base scenario with them.
struct PlannedCase<'a> {
    spec: &'a CaseSpec,
    path: PathBuf,
    name: String,
    common: Vec<String>,
    base: LoadedScenario,
}

/// Every run of the study at `ladder`, loaded and checked (scenario and
/// plugins built), before any of them runs; and the study's cases.
pub(super) fn plan_runs(
    spec: &StudySpec,
    study_path: &Path,
    ladder: &str,
) -> anyhow::Result<(Vec<Plan>, Vec<CaseInfo>)> {
    let base_dir = study_path.parent().unwrap_or(Path::new("."));
    let mut plans = Vec::new();
    let mut case_names = Vec::new();
    let mut infos = Vec::new();
    for (k, c) in spec.cases.iter().enumerate() {
        let path = base_dir.join(&c.scenario);
        let common: Vec<String> = spec
            .set
            .iter()
            .chain(&c.set)
            .map(|(p, v)| override_spec(p, v))
            .collect();
        let base = Scenario::load(&path, &common)
            .with_context(|| format!("case {k} ({})", c.scenario.display()))?;
        let case = c.name.clone().unwrap_or_else(|| base.scenario.name.clone());
        if case_names.contains(&case) {
            bail!(
                "study `{}`: two cases are named `{case}`\n  fix: give the cases distinct `name`s",
                spec.name
            );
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
        let planned = PlannedCase {
            spec: c,
            path,
            name: case,
            common,
            base,
        };
        for v in &spec.variants {
            if let Some(only) = &c.variants {
                if !only.contains(&v.name) {
                    continue;
                }
            }
            for rung in rungs {
                plans.push(plan_run(&planned, v, rung)?);
            }
        }
    }
    check_run_dirs(&plans)?;
    Ok((plans, infos))
}

/// The overrides of one run: the study's and the case's, the variant's,
/// then the rung's.
fn run_overrides(case: &PlannedCase, v: &VariantSpec, rung: &Rung) -> Vec<String> {
    let (nx0, ny0) = (case.base.scenario.grid.nx, case.base.scenario.grid.ny);
    let mut sets = case.common.clone();
    sets.extend(v.set.iter().map(|(p, x)| override_spec(p, x)));
    match rung {
        Rung::Cells(n) => {
            sets.push(format!("grid.nx={n}"));
            match case.spec.scale {
                Scale::Xy => {
                    let ny = ((ny0 as f64 * *n as f64 / nx0 as f64).round() as usize).max(1);
                    sets.push(format!("grid.ny={ny}"));
                }
                Scale::X => {}
                Scale::Strip => {
                    let [y0, y1] = case.base.scenario.domain.y;
                    let y1 = y0 + (y1 - y0) * nx0 as f64 / *n as f64;
                    sets.push(format!("domain.y={}", serde_json::json!([y0, y1])));
                }
            }
        }
        Rung::Set(map) => sets.extend(map.iter().map(|(p, x)| override_spec(p, x))),
    }
    sets
}

/// A rung's label: `<nx>x<ny>` of a number of cells, else its overrides.
fn rung_label(rung: &Rung, nx: usize, ny: usize) -> String {
    match rung {
        Rung::Cells(_) => format!("{nx}x{ny}"),
        Rung::Set(map) => map
            .iter()
            .map(|(p, x)| format!("{p}={x}"))
            .collect::<Vec<_>>()
            .join(","),
    }
}

/// The run of variant `v` of a case at `rung`: its scenario loaded and its
/// plugins built (then dropped) to count its particles.
fn plan_run(case: &PlannedCase, v: &VariantSpec, rung: &Rung) -> anyhow::Result<Plan> {
    let version = env!("CARGO_PKG_VERSION");
    let sets = run_overrides(case, v, rung);
    let what = || format!("case `{}`, variant `{}`, rung {rung:?}", case.name, v.name);
    let loaded = Scenario::load(&case.path, &sets).with_context(what)?;
    let sim =
        crate::cycle::Simulation::new(&loaded.scenario).map_err(|e| anyhow!("{}: {e}", what()))?;
    let (nx, ny) = (loaded.scenario.grid.nx, loaded.scenario.grid.ny);
    let particles = sim.particles.len();
    let weight = particles as u64 * nx.max(ny) as u64;
    drop(sim);
    let rung_label = rung_label(rung, nx, ny);
    let fingerprint = format!(
        "{:016x}",
        crate::provenance::fnv1a(format!("{version}\n{}", loaded.json).as_bytes())
    );
    Ok(Plan {
        place: RowPlace {
            run_dir: format!(
                "runs/{}/{}/{}",
                slug(&case.name),
                slug(&v.name),
                slug(&rung_label)
            ),
            case: case.name.clone(),
            variant: v.name.clone(),
            rung: rung_label,
            resolution: nx,
            error: case.spec.error.clone(),
            concurrent_runs: 0,
        },
        loaded,
        fingerprint,
        weight,
        particles,
    })
}

/// Refuses two runs that would share a directory.
fn check_run_dirs(plans: &[Plan]) -> anyhow::Result<()> {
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
    Ok(())
}
