//! Uniform drift (ringing test): a uniform gas flowing along the diagonal of
//! a periodic box. The exact solution is the initial state, so any velocity
//! or density fluctuation is numerical noise: the direct check of the claim
//! that volume evolution suppresses the finite-grid (ringing) instability.

use crate::error::ScenarioError;
use crate::plugin::{BuildContext, FluidState, Observation, Problem, ProblemRuntime};
use crate::register_plugin;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

use super::for_each_cell;

/// `{"type": "uniform_drift", "rho": 1, "p": 1, "mach": 0.5}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UniformDrift {
    /// Density.
    pub rho: f64,
    /// Pressure.
    pub p: f64,
    /// Mach number of the drift, along the diagonal (1, 1)/√2.
    pub mach: f64,
}

#[typetag::serde(name = "uniform_drift")]
impl Problem for UniformDrift {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn ProblemRuntime>, ScenarioError> {
        if !(ctx.grid.x.periodic() && ctx.grid.y.periodic()) {
            return Err(ScenarioError::invalid(
                "boundaries",
                "are not periodic on every side; the drift leaves the box",
                "use periodic boundaries on all four sides",
            ));
        }
        for (f, v) in [("problem.rho", self.rho), ("problem.p", self.p)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ScenarioError::invalid(
                    f,
                    format!("is {v}: must be positive"),
                    "use e.g. 1.0",
                ));
            }
        }
        if !(self.mach.is_finite() && self.mach >= 0.0) {
            return Err(ScenarioError::invalid(
                "problem.mach",
                format!("is {}", self.mach),
                "use a Mach number ≥ 0",
            ));
        }
        let speed = self.mach * (ctx.gamma * self.p / self.rho).sqrt();
        let u = speed / std::f64::consts::SQRT_2;
        Ok(Box::new(DriftRuntime {
            cfg: self.clone(),
            u,
            sound: (ctx.gamma * self.p / self.rho).sqrt(),
            peak_velocity_noise: 0.0,
        }))
    }
}

register_plugin!(
    Problem,
    "uniform_drift",
    "uniform diagonal drift in a periodic box (ringing test); errors: velocity and density noise",
    r#"{"type": "uniform_drift", "rho": 1.0, "p": 1.0, "mach": 0.5}"#
);

#[derive(Debug)]
struct DriftRuntime {
    cfg: UniformDrift,
    u: f64,
    sound: f64,
    peak_velocity_noise: f64,
}

impl DriftRuntime {
    /// Mass-weighted rms of the particle velocity error.
    fn velocity_noise(&self, obs: &Observation) -> f64 {
        let p = obs.particles;
        let (mut s, mut m) = (0.0, 0.0);
        for k in 0..p.len() {
            let (du, dv) = (p.u[k] - self.u, p.v[k] - self.u);
            s += p.m[k] * (du * du + dv * dv);
            m += p.m[k];
        }
        (s / m).sqrt()
    }
}

impl ProblemRuntime for DriftRuntime {
    fn primary_error(&self) -> Option<&'static str> {
        Some("velocity_noise_rms")
    }

    fn initial_state(&self, _x: f64, _y: f64) -> FluidState {
        FluidState {
            rho: self.cfg.rho,
            u: self.u,
            v: self.u,
            p: self.cfg.p,
        }
    }

    fn observe(&mut self, obs: &Observation) {
        self.peak_velocity_noise = self.peak_velocity_noise.max(self.velocity_noise(obs));
    }

    fn errors(&self, obs: &Observation) -> BTreeMap<String, f64> {
        let mut sq = 0.0;
        for_each_cell(obs.grid, |_, _, k| {
            let d = obs.state.rho[k] / self.cfg.rho - 1.0;
            sq += d * d;
        });
        let v = self.velocity_noise(obs);
        BTreeMap::from([
            // Relative to the drift's sound speed, so Mach numbers compare.
            ("velocity_noise_rms".to_string(), v / self.sound),
            (
                "velocity_noise_peak".to_string(),
                self.peak_velocity_noise.max(v) / self.sound,
            ),
            (
                "density_noise_rms".to_string(),
                (sq / obs.grid.cells() as f64).sqrt(),
            ),
        ])
    }
}
