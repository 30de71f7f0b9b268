//! Brio–Wu MHD shock tube along x (a strip periodic in y): a Riemann
//! problem whose solution holds a compound wave, so no closed form; the
//! errors of density, pressure, both velocities and `B_y` are measured
//! against Athena++ at 4096 cells (see [`crate::plugins::problem::reference`])
//! when the run ends at its time (t = 0.1) with the default states on the
//! unit tube (Athena++'s `[-0.5, 0.5]` shifted by +0.5).
//! The uniform `B_x` is the explicit mean field; `B_y` jumps at `x₀`, so
//! `Ā_z = −B_y (x − x₀)` on each side (continuous, a kink at `x₀`).

use crate::error::ScenarioError;
use crate::grid::Boundary;
use crate::plugin::BuildContext;
use crate::plugins::problem::{FluidState, InitialField, Observation, Problem, ProblemRuntime};
use crate::register_plugin;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

use crate::plugins::problem::measures::require_positive;
use crate::plugins::problem::reference::{
    brio_wu_athena, errors_against, references_of, Reference,
};

/// One side: `[ρ, p, B_y]`.
type Side = [f64; 3];

/// `{"type": "brio_wu", "left": [1, 1, 1], "right": [0.125, 0.1, -1], "b_x": 0.75, "x0": 0.5}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BrioWu {
    /// Left state `[ρ, p, B_y]`.
    #[serde(default = "d_left")]
    pub left: Side,
    /// Right state `[ρ, p, B_y]`.
    #[serde(default = "d_right")]
    pub right: Side,
    /// Uniform `B_x`.
    #[serde(default = "d_bx")]
    pub b_x: f64,
    /// Position of the initial discontinuity.
    #[serde(default = "d_x0")]
    pub x0: f64,
}

fn d_left() -> Side {
    [1.0, 1.0, 1.0]
}
fn d_right() -> Side {
    [0.125, 0.1, -1.0]
}
fn d_bx() -> f64 {
    0.75
}
fn d_x0() -> f64 {
    0.5
}

#[typetag::serde(name = "brio_wu")]
impl Problem for BrioWu {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn ProblemRuntime>, ScenarioError> {
        require_positive(&[
            ("problem.left[0] (density)", self.left[0]),
            ("problem.left[1] (pressure)", self.left[1]),
            ("problem.right[0] (density)", self.right[0]),
            ("problem.right[1] (pressure)", self.right[1]),
        ])?;
        let g = ctx.grid;
        if g.x.lower != Boundary::Outflow || g.x.upper != Boundary::Outflow || !g.y.periodic() {
            return Err(ScenarioError::invalid(
                "boundaries",
                "must be outflow at the ends of the tube (B_x crosses them) and periodic along y",
                "set left/right to \"outflow\" and bottom/top to \"periodic\"",
            ));
        }
        if !(self.x0 > g.x.lo && self.x0 < g.x.hi()) {
            return Err(ScenarioError::invalid(
                "problem.x0",
                format!("is {}: outside the tube", self.x0),
                "put the discontinuity inside the domain",
            ));
        }
        // The fastest waves (fast magnetosonic, each side) must not reach
        // the ends: their conditions are not part of the problem.
        let gamma = ctx.gamma;
        let fast = |s: &Side| ((gamma * s[1] + s[2] * s[2] + self.b_x * self.b_x) / s[0]).sqrt();
        let reach = 1.1 * ctx.t_end * fast(&self.left).max(fast(&self.right));
        if self.x0 - reach < g.x.lo || self.x0 + reach > g.x.hi() {
            return Err(ScenarioError::invalid(
                "time.t_end",
                format!(
                    "is {}: the fast waves reach the ends of the tube",
                    ctx.t_end
                ),
                "end the run earlier or lengthen the tube",
            ));
        }
        Ok(Box::new(BrioWuRuntime {
            cfg: self.clone(),
            reference: (self.is_athenas() && gamma == 2.0).then(brio_wu_athena),
        }))
    }
}

register_plugin!(
    Problem,
    "brio_wu",
    "Brio–Wu MHD shock tube along x; errors: L1 of density, pressure, velocity and B_y against Athena++ at 4096 cells",
    r#"{"type": "brio_wu", "left": [1.0, 1.0, 1.0], "right": [0.125, 0.1, -1.0], "b_x": 0.75, "x0": 0.5}"#
);

#[derive(Debug)]
struct BrioWuRuntime {
    cfg: BrioWu,
    reference: Option<&'static Reference>,
}

impl BrioWu {
    /// Whether these are the states of Athena++'s `athinput.bw` (whose
    /// γ = 2 the build checks too).
    fn is_athenas(&self) -> bool {
        self.left == d_left() && self.right == d_right() && self.b_x == d_bx() && self.x0 == d_x0()
    }
}

impl InitialField for BrioWuRuntime {
    fn mean_field(&self) -> [f64; 2] {
        [self.cfg.b_x, 0.0]
    }
    fn vector_potential(&self, x: f64, _y: f64) -> f64 {
        let by = if x < self.cfg.x0 {
            self.cfg.left[2]
        } else {
            self.cfg.right[2]
        };
        -by * (x - self.cfg.x0)
    }
    fn field(&self, x: f64, _y: f64) -> [f64; 2] {
        let by = if x < self.cfg.x0 {
            self.cfg.left[2]
        } else {
            self.cfg.right[2]
        };
        [self.cfg.b_x, by]
    }
}

impl ProblemRuntime for BrioWuRuntime {
    fn primary_error(&self) -> Option<&'static str> {
        Some("density_l1")
    }

    fn initial_state(&self, x: f64, _y: f64) -> FluidState {
        let s = if x < self.cfg.x0 {
            self.cfg.left
        } else {
            self.cfg.right
        };
        FluidState {
            rho: s[0],
            u: 0.0,
            v: 0.0,
            p: s[1],
        }
    }

    fn magnetic(&self) -> Option<&dyn InitialField> {
        Some(self)
    }

    fn errors(&self, obs: &Observation) -> BTreeMap<String, f64> {
        errors_against(self.reference, obs)
    }

    fn error_references(
        &self,
        obs: &Observation,
        errors: &BTreeMap<String, f64>,
    ) -> BTreeMap<String, String> {
        references_of(self.reference, obs, errors)
    }
}
