//! Magnetic rotor (Balsara & Spicer 1999): a dense disc spinning in a
//! uniform field launches torsional Alfvén waves and is braked by them. A
//! robustness test of strong magnetic forces and rotation; no closed form,
//! so no error measure beyond the run's health and conservation.

use crate::error::ScenarioError;
use crate::plugin::BuildContext;
use crate::plugins::problem::{
    FluidState, InitialField, Observation, Problem, ProblemRuntime, UniformField,
};
use crate::register_plugin;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

use crate::plugins::problem::measures::require_positive;

/// `{"type": "rotor", "b_x": 1.4105, "omega": 20, "rho_disc": 10, "pressure": 1}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rotor {
    /// Uniform field `B_x` (default `5/√(4π)`).
    #[serde(default = "d_bx")]
    pub b_x: f64,
    /// Angular velocity of the disc (`v_φ = ω r` inside `r₀`).
    #[serde(default = "d_omega")]
    pub omega: f64,
    /// Disc density (ambient 1).
    #[serde(default = "d_rho")]
    pub rho_disc: f64,
    /// Uniform pressure.
    #[serde(default = "d_p")]
    pub pressure: f64,
    /// Disc radius `r₀` and taper radius `r₁`.
    #[serde(default = "d_radii")]
    pub radii: [f64; 2],
}

fn d_bx() -> f64 {
    5.0 / (4.0 * std::f64::consts::PI).sqrt()
}
fn d_omega() -> f64 {
    20.0
}
fn d_rho() -> f64 {
    10.0
}
fn d_p() -> f64 {
    1.0
}
fn d_radii() -> [f64; 2] {
    [0.1, 0.115]
}

#[typetag::serde(name = "rotor")]
impl Problem for Rotor {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn ProblemRuntime>, ScenarioError> {
        require_positive(&[
            ("problem.rho_disc", self.rho_disc),
            ("problem.pressure", self.pressure),
            ("problem.radii[0]", self.radii[0]),
        ])?;
        for (f, v) in [("problem.b_x", self.b_x), ("problem.omega", self.omega)] {
            if !v.is_finite() {
                return Err(ScenarioError::invalid(
                    f,
                    format!("is {v}: must be finite"),
                    "use e.g. b_x 1.4105, omega 20",
                ));
            }
        }
        if self.radii[1].is_nan() || self.radii[1] <= self.radii[0] {
            return Err(ScenarioError::invalid(
                "problem.radii",
                format!(
                    "is {:?}: the taper radius must exceed the disc radius",
                    self.radii
                ),
                "use [0.1, 0.115]",
            ));
        }
        let g = ctx.grid;
        let centre = [0.5 * (g.x.lo + g.x.hi()), 0.5 * (g.y.lo + g.y.hi())];
        if self.radii[1] >= 0.5 * g.x.length().min(g.y.length()) {
            return Err(ScenarioError::invalid(
                "problem.radii",
                "put the disc beyond the box",
                "use radii well inside the box (default [0.1, 0.115] on a unit box)",
            ));
        }
        Ok(Box::new(RotorRuntime {
            cfg: self.clone(),
            centre,
            field: UniformField([self.b_x, 0.0]),
        }))
    }
}

register_plugin!(
    Problem,
    "rotor",
    "magnetic rotor (Balsara & Spicer): dense spinning disc in a uniform field; robustness test",
    r#"{"type": "rotor", "b_x": 1.4104739588693906, "omega": 20.0, "rho_disc": 10.0, "pressure": 1.0}"#
);

#[derive(Debug)]
struct RotorRuntime {
    cfg: Rotor,
    centre: [f64; 2],
    field: UniformField,
}

impl ProblemRuntime for RotorRuntime {
    fn initial_state(&self, x: f64, y: f64) -> FluidState {
        let (dx, dy) = (x - self.centre[0], y - self.centre[1]);
        let r = dx.hypot(dy);
        let [r0, r1] = self.cfg.radii;
        let w = self.cfg.omega;
        let (rho, u, v) = if r < r0 {
            (self.cfg.rho_disc, -w * dy, w * dx)
        } else if r < r1 {
            // Taper: density and speed fall linearly to the ambient values.
            let f = (r1 - r) / (r1 - r0);
            let s = f * w * r0 / r;
            (1.0 + (self.cfg.rho_disc - 1.0) * f, -s * dy, s * dx)
        } else {
            (1.0, 0.0, 0.0)
        };
        FluidState {
            rho,
            u,
            v,
            p: self.cfg.pressure,
        }
    }

    fn magnetic(&self) -> Option<&dyn InitialField> {
        Some(&self.field)
    }

    fn errors(&self, _obs: &Observation) -> BTreeMap<String, f64> {
        BTreeMap::new()
    }
}
