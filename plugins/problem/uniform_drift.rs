//! Uniform drift (ringing test): a uniform gas flowing along the diagonal of
//! a periodic box. The exact solution is the initial state, so any velocity
//! or density fluctuation is numerical noise: the direct check of the claim
//! that volume evolution suppresses the finite-grid (ringing) instability.
//!
//! With a `bump` the density carries a Gaussian bump at uniform pressure (a
//! contact), advected by the drift: the exact solution is the bump moved by
//! `U t` (periodically), so the density noise is measured against it. At
//! high Mach number (the extreme case `scenarios/extreme/mach50_bump.json`)
//! the internal energy is a tiny part of the total, which is hard for FLIP's
//! energy increments.

use crate::checkpoint::{StateError, StateSection};
use crate::error::ScenarioError;
use crate::plugin::BuildContext;
use crate::plugins::problem::{FluidState, Observation, Problem, ProblemRuntime};
use crate::register_plugin;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

use crate::plugins::problem::measures::for_each_cell;

/// `{"type": "uniform_drift", "rho": 1, "p": 1, "mach": 0.5}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UniformDrift {
    /// Density (outside the bump).
    pub rho: f64,
    /// Pressure.
    pub p: f64,
    /// Mach number of the drift, along the diagonal (1, 1)/√2 (relative to
    /// the sound speed outside the bump).
    pub mach: f64,
    /// A density bump carried by the drift (absent: uniform density).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bump: Option<Bump>,
}

/// `ρ = ρ₀ (1 + amplitude · exp(−r²/width²))` about the domain's centre.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bump {
    /// Relative height (> −1).
    pub amplitude: f64,
    /// Gaussian width.
    pub width: f64,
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
        if let Some(b) = &self.bump {
            if !(b.amplitude.is_finite() && b.amplitude > -1.0) {
                return Err(ScenarioError::invalid(
                    "problem.bump.amplitude",
                    format!("is {}: the density would not stay positive", b.amplitude),
                    "use an amplitude > -1, e.g. 1.0",
                ));
            }
            let short = ctx.grid.x.length().min(ctx.grid.y.length());
            if !(b.width.is_finite() && b.width > 0.0 && b.width < 0.25 * short) {
                return Err(ScenarioError::invalid(
                    "problem.bump.width",
                    format!(
                        "is {}: needs 0 < width < a quarter of the box ({})",
                        b.width,
                        0.25 * short
                    ),
                    "use e.g. 0.1 in a unit box",
                ));
            }
        }
        let speed = self.mach * (ctx.gamma * self.p / self.rho).sqrt();
        let u = speed / std::f64::consts::SQRT_2;
        let (gx, gy) = (&ctx.grid.x, &ctx.grid.y);
        Ok(Box::new(DriftRuntime {
            cfg: self.clone(),
            centre: [gx.lo + 0.5 * gx.length(), gy.lo + 0.5 * gy.length()],
            box_size: [gx.length(), gy.length()],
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
    centre: [f64; 2],
    box_size: [f64; 2],
    u: f64,
    sound: f64,
    peak_velocity_noise: f64,
}

impl DriftRuntime {
    /// The exact density at `(x, y)` and time `t`.
    fn rho_exact(&self, x: f64, y: f64, t: f64) -> f64 {
        let Some(b) = &self.cfg.bump else {
            return self.cfg.rho;
        };
        // Periodic distance to the advected centre.
        let wrap = |d: f64, l: f64| d - l * (d / l).round();
        let dx = wrap(x - self.centre[0] - self.u * t, self.box_size[0]);
        let dy = wrap(y - self.centre[1] - self.u * t, self.box_size[1]);
        self.cfg.rho * (1.0 + b.amplitude * (-(dx * dx + dy * dy) / (b.width * b.width)).exp())
    }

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
        // With a bump the density is where the error shows; the velocity
        // is exactly uniform once the pressure stays uniform.
        Some(if self.cfg.bump.is_some() {
            "density_noise_rms"
        } else {
            "velocity_noise_rms"
        })
    }

    fn initial_state(&self, x: f64, y: f64) -> FluidState {
        FluidState {
            rho: self.rho_exact(x, y, 0.0),
            u: self.u,
            v: self.u,
            p: self.cfg.p,
        }
    }

    fn observe(&mut self, obs: &Observation) {
        self.peak_velocity_noise = self.peak_velocity_noise.max(self.velocity_noise(obs));
    }

    fn save_state(&self, out: &mut StateSection) {
        out.put_f64("peak_velocity_noise", self.peak_velocity_noise);
    }

    fn load_state(&mut self, saved: &StateSection) -> Result<(), StateError> {
        self.peak_velocity_noise = saved.f64("peak_velocity_noise")?;
        Ok(())
    }

    fn errors(&self, obs: &Observation) -> BTreeMap<String, f64> {
        let mut sq = 0.0;
        for_each_cell(obs.grid, |x, y, k| {
            let d = (obs.state.rho[k] - self.rho_exact(x, y, obs.time)) / self.cfg.rho;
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
