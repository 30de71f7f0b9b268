//! Riemann problems in x (Sod, Einfeldt 1-2-0-3, …): two uniform states
//! separated at `x0`, uniform in y, compared with the exact Riemann solution.

use crate::error::ScenarioError;
use crate::grid::Boundary;
use crate::plugin::BuildContext;
use crate::plugins::problem::exact::riemann::{Primitive, RiemannProblem};
use crate::plugins::problem::measures::density_l1;
use crate::plugins::problem::{FluidState, Observation, Problem, ProblemRuntime};
use crate::register_plugin;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A state of the shock tube.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TubeState {
    /// Density.
    pub rho: f64,
    /// Velocity along x.
    pub u: f64,
    /// Pressure.
    pub p: f64,
}

/// `{"type": "shock_tube", "x0": 0.5, "left": {...}, "right": {...}}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShockTube {
    /// Position of the initial discontinuity.
    pub x0: f64,
    /// State for x < x0.
    pub left: TubeState,
    /// State for x > x0.
    pub right: TubeState,
}

#[typetag::serde(name = "shock_tube")]
impl Problem for ShockTube {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn ProblemRuntime>, ScenarioError> {
        let g = ctx.grid;
        if !(self.x0 > g.x.lo && self.x0 < g.x.hi()) {
            return Err(ScenarioError::invalid(
                "problem.x0",
                format!(
                    "is {}: outside the domain [{}, {}]",
                    self.x0,
                    g.x.lo,
                    g.x.hi()
                ),
                "put the discontinuity inside the domain",
            ));
        }
        if g.x.periodic() {
            return Err(ScenarioError::invalid(
                "boundaries.left/right",
                "are periodic, which adds a second discontinuity at the seam",
                "use outflow (or wall) boundaries in x for a shock tube",
            ));
        }
        let prim = |s: TubeState| Primitive {
            rho: s.rho,
            u: s.u,
            p: s.p,
        };
        let exact =
            RiemannProblem::new(prim(self.left), prim(self.right), ctx.gamma).map_err(|e| {
                ScenarioError::invalid(
                    "problem.left/right",
                    format!("has no exact Riemann solution: {e}"),
                    "give positive, finite densities and pressures",
                )
            })?;
        // Walls reflect the waves: the exact solution of the open tube holds
        // only until the fastest wave reaches one.
        let speeds = exact.wave_speeds();
        let slowest = speeds.iter().copied().fold(0.0, f64::min);
        let fastest = speeds.iter().copied().fold(0.0, f64::max);
        let sides = [
            (
                "left",
                g.x.lower == Boundary::Wall,
                self.left.u != 0.0,
                self.x0 + slowest * ctx.t_end <= g.x.lo,
            ),
            (
                "right",
                g.x.upper == Boundary::Wall,
                self.right.u != 0.0,
                self.x0 + fastest * ctx.t_end >= g.x.hi(),
            ),
        ];
        for (side, wall, moving, reached) in sides {
            if wall && (moving || reached) {
                let problem = if moving {
                    "is a wall that the gas beside it moves against or away from, which starts a wave of its own at t = 0"
                } else {
                    "is a wall that the waves reach before t_end, after which the exact solution no longer applies"
                };
                return Err(ScenarioError::invalid(
                    format!("boundaries.{side}"),
                    problem,
                    "use outflow boundaries in x, a longer tube, or an earlier t_end",
                ));
            }
        }
        Ok(Box::new(ShockTubeRuntime {
            cfg: self.clone(),
            exact,
        }))
    }
}

register_plugin!(
    Problem,
    "shock_tube",
    "Riemann problem in x (Sod, Einfeldt) with the exact solution; error: density_l1",
    r#"{"type": "shock_tube", "x0": 0.5, "left": {"rho": 1.0, "u": 0.0, "p": 1.0}, "right": {"rho": 0.125, "u": 0.0, "p": 0.1}}"#
);

#[derive(Debug)]
struct ShockTubeRuntime {
    cfg: ShockTube,
    exact: RiemannProblem,
}

impl ProblemRuntime for ShockTubeRuntime {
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
            rho: s.rho,
            u: s.u,
            v: 0.0,
            p: s.p,
        }
    }

    fn errors(&self, obs: &Observation) -> BTreeMap<String, f64> {
        let t = obs.time;
        let dx = obs.grid.x.d;
        let x0 = self.cfg.x0;
        // Cell averages of the exact density, so cells holding a wave compare fairly.
        let l1 = density_l1(obs.grid, obs.state, |x, _| {
            self.exact
                .mean_density((x - 0.5 * dx - x0) / t, (x + 0.5 * dx - x0) / t)
        });
        BTreeMap::from([("density_l1".to_string(), l1)])
    }
}
