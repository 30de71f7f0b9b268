//! A sound wave of small amplitude `ε` travelling in +x through a uniform
//! gas, periodic in x. Linear theory gives the exact solution, with
//! `s = sin(k (x − x₀ − c t))`, `k = 2π / L_x` and `c = √(γ p₀ / ρ₀)`:
//! `ρ = ρ₀ (1 + ε s)`, `u = ε c s`, `v = 0`, `p = p₀ (1 + γ ε s)`.
//!
//! Its errors measure the wave the particles carry at the end: the speed
//! it travelled at against `c`, its amplitude against `ε c`, and the whole
//! velocity profile against the exact one.

use flipmhd::error::ScenarioError;
use flipmhd::plugin::BuildContext;
use flipmhd::plugins::problem::{FluidState, Observation, Problem, ProblemRuntime};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::f64::consts::{PI, TAU};

/// `{"type": "acoustic_wave", "rho": 1.0, "p": 1.0, "amplitude": 1e-3}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AcousticWave {
    /// Mean density `ρ₀`.
    pub rho: f64,
    /// Mean pressure `p₀`.
    pub p: f64,
    /// Relative density amplitude `ε` (small: the solution is linear theory).
    pub amplitude: f64,
}

/// Above this amplitude the wave steepens visibly within a crossing, and
/// linear theory is no longer its exact solution.
const MAX_AMPLITUDE: f64 = 0.01;

#[typetag::serde(name = "acoustic_wave")]
impl Problem for AcousticWave {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn ProblemRuntime>, ScenarioError> {
        if !ctx.grid.x.periodic() {
            return Err(ScenarioError::invalid(
                "boundaries",
                "are not periodic in x; the wave would leave the box",
                "use periodic left and right boundaries",
            ));
        }
        for (field, v) in [("problem.rho", self.rho), ("problem.p", self.p)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ScenarioError::invalid(
                    field,
                    format!("is {v}: must be positive"),
                    "use e.g. 1.0",
                ));
            }
        }
        if !(self.amplitude.is_finite() && self.amplitude > 0.0 && self.amplitude <= MAX_AMPLITUDE)
        {
            return Err(ScenarioError::invalid(
                "problem.amplitude",
                format!(
                    "is {}: needs 0 < amplitude ≤ {MAX_AMPLITUDE} (linear theory)",
                    self.amplitude
                ),
                "use e.g. 1e-3",
            ));
        }
        Ok(Box::new(WaveRuntime {
            cfg: self.clone(),
            gamma: ctx.gamma,
            sound: (ctx.gamma * self.p / self.rho).sqrt(),
            k: TAU / ctx.grid.x.length(),
            x0: ctx.grid.x.lo,
        }))
    }
}

flipmhd::register_plugin!(
    Problem,
    "acoustic_wave",
    "a small sound wave, periodic in x (from a crate of its own); errors: sound speed, amplitude, velocity L1",
    r#"{"type": "acoustic_wave", "rho": 1.0, "p": 1.0, "amplitude": 1e-3}"#
);

#[derive(Debug)]
struct WaveRuntime {
    cfg: AcousticWave,
    gamma: f64,
    /// Sound speed `c`.
    sound: f64,
    /// Wave number `k`.
    k: f64,
    /// Left edge of the domain, where the wave's phase is zero at t = 0.
    x0: f64,
}

impl ProblemRuntime for WaveRuntime {
    fn initial_state(&self, x: f64, _y: f64) -> FluidState {
        let s = (self.k * (x - self.x0)).sin();
        let eps = self.cfg.amplitude;
        FluidState {
            rho: self.cfg.rho * (1.0 + eps * s),
            u: eps * self.sound * s,
            v: 0.0,
            p: self.cfg.p * (1.0 + self.gamma * eps * s),
        }
    }

    /// With `u_p = A sin(k (x_p − x₀ − d))`, the mass-weighted moments
    /// `S = Σ m u sin(k (x − x₀))` and `C = Σ m u cos(k (x − x₀))` are
    /// `M A cos(k d) / 2` and `−M A sin(k d) / 2`: they give the distance `d`
    /// the wave travelled and its amplitude `A`.
    fn errors(&self, obs: &Observation) -> BTreeMap<String, f64> {
        let p = obs.particles;
        let peak = self.cfg.amplitude * self.sound;
        let travelled = self.k * self.sound * obs.time;
        let (mut mass, mut s, mut c, mut l1) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..p.len() {
            let phase = self.k * (p.x[i] - self.x0);
            let (sin, cos) = phase.sin_cos();
            let mu = p.m[i] * p.u[i];
            mass += p.m[i];
            s += mu * sin;
            c += mu * cos;
            l1 += p.m[i] * (p.u[i] - peak * (phase - travelled).sin()).abs();
        }
        let mut errors = BTreeMap::from([
            (
                "amplitude_ratio".to_string(),
                2.0 * s.hypot(c) / (mass * peak),
            ),
            ("velocity_l1_rel".to_string(), l1 / (mass * peak)),
        ]);
        if travelled > 0.0 {
            // The phase the wave lags behind `k c t` by, within half a turn.
            let lag = ((-c).atan2(s) - travelled + PI).rem_euclid(TAU) - PI;
            errors.insert("sound_speed_rel".to_string(), lag / travelled);
        }
        errors
    }

    fn primary_error(&self) -> Option<&'static str> {
        Some("velocity_l1_rel")
    }
}
