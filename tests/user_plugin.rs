//! A plugin written outside the library, as a user would in their own
//! crate (here: the test crate), registers itself and runs in a scenario
//! that names it, with no edit to `src/` or `plugins/`.

use flipmhd::error::ScenarioError;
use flipmhd::plugin::{BuildContext, Family};
use flipmhd::plugins::kernel::Kernel;
use flipmhd::plugins::problem::{FluidState, Observation, Problem, ProblemRuntime};
use flipmhd::register_plugin;
use flipmhd::scenario::Scenario;
use flipmhd::transfer::{Spline1D, SplineTransfers, Transfers};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A user problem: a resting uniform gas with a pressure step in a wall box;
/// its "error" is the total momentum, which walls keep at zero by symmetry.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PressureStep {
    ratio: f64,
}

#[typetag::serde(name = "user_pressure_step")]
impl Problem for PressureStep {
    fn build(&self, _ctx: &BuildContext) -> Result<Box<dyn ProblemRuntime>, ScenarioError> {
        Ok(Box::new(StepRuntime { ratio: self.ratio }))
    }
}

#[derive(Debug)]
struct StepRuntime {
    ratio: f64,
}

impl ProblemRuntime for StepRuntime {
    fn initial_state(&self, x: f64, _y: f64) -> FluidState {
        let p = if (x - 0.5).abs() < 0.25 {
            self.ratio
        } else {
            1.0
        };
        FluidState {
            rho: 1.0,
            u: 0.0,
            v: 0.0,
            p,
        }
    }
    fn errors(&self, obs: &Observation) -> BTreeMap<String, f64> {
        let p = obs.particles;
        let mx: f64 = (0..p.len()).map(|k| p.m[k] * p.u[k]).sum();
        BTreeMap::from([("momentum_x".to_string(), mx)])
    }
    fn primary_error(&self) -> Option<&'static str> {
        Some("momentum_x")
    }
}

register_plugin!(
    Problem,
    "user_pressure_step",
    "a user-defined problem registered from outside the library",
    r#"{"type": "user_pressure_step", "ratio": 2.0}"#
);

/// A user kernel: the linear hat, written again by the user through the
/// generic `Spline1D` path (monomorphised like the built-in ones).
#[derive(Debug)]
struct Tent;

impl Spline1D for Tent {
    const SUPPORT: usize = 2;
    fn eval(xi: f64) -> (isize, [f64; 4], [f64; 4]) {
        let f = xi.floor();
        let t = xi - f;
        (f as isize, [1.0 - t, t, 0.0, 0.0], [-1.0, 1.0, 0.0, 0.0])
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct UserTent {}

#[typetag::serde(name = "user_tent")]
impl Kernel for UserTent {
    fn build(&self) -> Result<Box<dyn Transfers>, ScenarioError> {
        Ok(Box::new(SplineTransfers::<Tent>::default()))
    }
}

register_plugin!(
    Kernel,
    "user_tent",
    "linear hat written by a user",
    r#"{"type": "user_tent"}"#
);

const SCENARIO: &str = r#"{
  "name": "user_plugins",
  "domain": {"x": [0.0, 1.0], "y": [0.0, 0.125]},
  "grid": {"nx": 32, "ny": 4},
  "boundaries": {"left": "wall", "right": "wall", "bottom": "periodic", "top": "periodic"},
  "particles": {"per_cell": 4},
  "eos": {"gamma": 1.4},
  "time": {"t_end": 0.05, "cfl": 0.4},
  "problem": {"type": "user_pressure_step", "ratio": 2.0},
  "kernel": {"type": "user_tent"},
  "grid_solver": {"type": "explicit_lagrangian"}
}"#;

#[test]
fn user_plugins_are_registered_and_run() {
    let names: Vec<_> = flipmhd::plugin::registered()
        .iter()
        .map(|p| (p.family, p.name))
        .collect();
    assert!(names.contains(&(Family::Problem, "user_pressure_step")));
    assert!(names.contains(&(Family::Kernel, "user_tent")));
    let loaded =
        Scenario::from_text(SCENARIO, "user.json", &[]).expect("scenario with user plugins loads");
    let dir = tempfile::tempdir().unwrap();
    let mut opts = flipmhd::run::RunOptions::for_scenario(&loaded.scenario);
    opts.out_dir = dir.path().to_path_buf();
    opts.progress = false;
    opts.snapshots = false;
    let s = flipmhd::run::run(&loaded, &opts).expect("runs");
    assert!(s.steps > 0);
    // The pressure step is symmetric about x = 0.5 between two walls: the
    // total x momentum stays zero to round-off (1e-12 of the mass × sound speed).
    assert!(s.errors["momentum_x"].abs() < 1e-12, "{:?}", s.errors);
    assert_eq!(s.plugins["kernel"]["type"], "user_tent");
}

/// The user's problem joins a study with no change to the study code: its
/// own error measure (named by `primary_error`) is what the study tabulates.
#[test]
fn user_problem_joins_a_study() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("user.json"), SCENARIO).unwrap();
    let study = dir.path().join("study.json");
    std::fs::write(
        &study,
        r#"{"name": "user", "variants": [
             {"name": "user tent", "set": {}},
             {"name": "quadratic", "set": {"kernel": {"type": "bspline", "order": 2}}}],
           "cases": [{"scenario": "user.json", "scale": "strip", "ladders": {"default": [16, 32]}}]}"#,
    )
    .unwrap();
    let opts = flipmhd::study::StudyOptions {
        out_dir: dir.path().join("out"),
        ladder: "default".into(),
        jobs: 1,
        threads: Some(1),
        command: "flipmhd study study.json".into(),
        progress: false,
    };
    let outcome = flipmhd::study::study(&study, &opts).expect("the study runs");
    let rows = &outcome.results.rows;
    assert_eq!(rows.len(), 4);
    for r in rows {
        assert_eq!(r.status, "completed");
        assert_eq!(r.error_measure.as_deref(), Some("momentum_x"));
        // Exact symmetry: zero momentum to round-off (as above); the
        // absolute value is what the study keeps.
        assert!(r.error.is_some_and(|e| e < 1e-12), "{r:?}");
    }
    let report = std::fs::read_to_string(dir.path().join("out/report.md")).unwrap();
    assert!(report.contains("momentum_x"));
}
