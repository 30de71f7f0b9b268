//! MHD blast: an over-pressured disc in a uniform oblique field. The field
//! makes the blast anisotropic; at high field (low β) and high pressure
//! ratio it is one of the stiffest standard tests. No closed form: the
//! run's health and conservation are its measure.

use crate::error::ScenarioError;
use crate::plugin::BuildContext;
use crate::plugins::problem::{
    FluidState, InitialField, Observation, Problem, ProblemRuntime, UniformField,
};
use crate::register_plugin;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

use crate::plugins::problem::measures::require_positive;

/// `{"type": "mhd_blast", "p_in": 10, "p_out": 0.1, "radius": 0.1, "b0": 1, "angle_deg": 45}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MhdBlast {
    /// Pressure inside the disc.
    #[serde(default = "d_pin")]
    pub p_in: f64,
    /// Ambient pressure.
    #[serde(default = "d_pout")]
    pub p_out: f64,
    /// Disc radius (centred in the box).
    #[serde(default = "d_radius")]
    pub radius: f64,
    /// Density.
    #[serde(default = "d_rho")]
    pub rho: f64,
    /// Field strength `|B|`.
    #[serde(default = "d_rho")]
    pub b0: f64,
    /// Field direction from the x axis, degrees.
    #[serde(default = "d_angle")]
    pub angle_deg: f64,
}

fn d_pin() -> f64 {
    10.0
}
fn d_pout() -> f64 {
    0.1
}
fn d_radius() -> f64 {
    0.1
}
fn d_rho() -> f64 {
    1.0
}
fn d_angle() -> f64 {
    45.0
}

#[typetag::serde(name = "mhd_blast")]
impl Problem for MhdBlast {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn ProblemRuntime>, ScenarioError> {
        require_positive(&[
            ("problem.p_in", self.p_in),
            ("problem.p_out", self.p_out),
            ("problem.radius", self.radius),
            ("problem.rho", self.rho),
        ])?;
        if !(self.b0.is_finite() && self.b0 >= 0.0) {
            return Err(ScenarioError::invalid(
                "problem.b0",
                format!("is {}", self.b0),
                "use a finite field strength ≥ 0",
            ));
        }
        if !self.angle_deg.is_finite() {
            return Err(ScenarioError::invalid(
                "problem.angle_deg",
                format!("is {}", self.angle_deg),
                "use a finite angle in degrees, e.g. 45",
            ));
        }
        let g = ctx.grid;
        let centre = [0.5 * (g.x.lo + g.x.hi()), 0.5 * (g.y.lo + g.y.hi())];
        if self.radius >= 0.5 * g.x.length().min(g.y.length()) {
            return Err(ScenarioError::invalid(
                "problem.radius",
                format!("is {}: the disc does not fit in the box", self.radius),
                "use a radius well inside the box",
            ));
        }
        let a = self.angle_deg.to_radians();
        Ok(Box::new(BlastRuntime {
            cfg: self.clone(),
            centre,
            field: UniformField([self.b0 * a.cos(), self.b0 * a.sin()]),
        }))
    }
}

register_plugin!(
    Problem,
    "mhd_blast",
    "over-pressured disc in a uniform oblique field (pressure ratio and β are options); robustness test",
    r#"{"type": "mhd_blast", "p_in": 10.0, "p_out": 0.1, "radius": 0.1, "b0": 1.0, "angle_deg": 45.0}"#
);

#[derive(Debug)]
struct BlastRuntime {
    cfg: MhdBlast,
    centre: [f64; 2],
    field: UniformField,
}

impl ProblemRuntime for BlastRuntime {
    fn initial_state(&self, x: f64, y: f64) -> FluidState {
        let r = (x - self.centre[0]).hypot(y - self.centre[1]);
        FluidState {
            rho: self.cfg.rho,
            u: 0.0,
            v: 0.0,
            p: if r < self.cfg.radius {
                self.cfg.p_in
            } else {
                self.cfg.p_out
            },
        }
    }

    fn magnetic(&self) -> Option<&dyn InitialField> {
        Some(&self.field)
    }

    fn errors(&self, _obs: &Observation) -> BTreeMap<String, f64> {
        BTreeMap::new()
    }
}
