//! Field-loop advection (Gardiner & Stone 2005): a weak magnetic loop,
//! `A_z = A₀ (R − r)` for `r < R`, carried by a uniform flow across a
//! periodic box. In ideal MHD the loop is advected unchanged (it is far too
//! weak, β ≈ 10⁶, to act on the flow), so every change is numerical.
//!
//! Errors at the end, against the loop translated by `v t` (wrapped):
//! `magnetic_energy_ratio` `Σ B²(t) / Σ B²(0)` of the grid field (its
//! initial projection as the reference); `b_l1`, the mean over cells of
//! `|B − B_exact|` relative to the mean `|B_exact|`; and, for the strategies
//! that keep a potential, `az_l1`, the mean over nodes of `|A_z − A_exact|`
//! relative to `A₀ R`.

use crate::checkpoint::{StateError, StateSection};
use crate::error::ScenarioError;
use crate::grid::Stagger;
use crate::mhd::magnetic_energy;
use crate::plugin::BuildContext;
use crate::plugins::problem::{FluidState, InitialField, Observation, Problem, ProblemRuntime};
use crate::register_plugin;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

use crate::plugins::problem::measures::{
    field_l1, for_each_cell, require_periodic, require_positive,
};

/// `{"type": "field_loop", "amplitude": 1e-3, "radius": 0.3, "velocity": [2, 1]}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldLoop {
    /// `A₀` (the field inside the loop has magnitude `A₀`).
    #[serde(default = "d_amp")]
    pub amplitude: f64,
    /// Loop radius `R`.
    #[serde(default = "d_radius")]
    pub radius: f64,
    /// Centre at `t = 0`.
    #[serde(default)]
    pub centre: [f64; 2],
    /// Uniform flow velocity.
    #[serde(default = "d_velocity")]
    pub velocity: [f64; 2],
    /// Density.
    #[serde(default = "d_one")]
    pub rho: f64,
    /// Pressure.
    #[serde(default = "d_one")]
    pub p: f64,
}

fn d_amp() -> f64 {
    1e-3
}
fn d_radius() -> f64 {
    0.3
}
fn d_velocity() -> [f64; 2] {
    [2.0, 1.0]
}
fn d_one() -> f64 {
    1.0
}

#[typetag::serde(name = "field_loop")]
impl Problem for FieldLoop {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn ProblemRuntime>, ScenarioError> {
        require_periodic(ctx.grid, "the loop is advected across the box")?;
        require_positive(&[
            ("problem.amplitude", self.amplitude),
            ("problem.radius", self.radius),
            ("problem.rho", self.rho),
            ("problem.p", self.p),
        ])?;
        let g = ctx.grid;
        if 2.0 * self.radius >= g.x.length().min(g.y.length()) {
            return Err(ScenarioError::invalid(
                "problem.radius",
                format!("is {}: the loop does not fit in the box", self.radius),
                "use a radius below half the shorter side",
            ));
        }
        Ok(Box::new(LoopRuntime {
            cfg: self.clone(),
            lengths: [g.x.length(), g.y.length()],
            energy0: None,
        }))
    }
}

register_plugin!(
    Problem,
    "field_loop",
    "weak magnetic loop advected across a periodic box; errors: magnetic energy kept, B and A_z L1",
    r#"{"type": "field_loop", "amplitude": 1e-3, "radius": 0.3, "velocity": [2.0, 1.0]}"#
);

#[derive(Debug)]
struct LoopRuntime {
    cfg: FieldLoop,
    lengths: [f64; 2],
    energy0: Option<f64>,
}

impl LoopRuntime {
    /// Offset from the loop centre at time `t`, to the nearest periodic image.
    fn offset(&self, x: f64, y: f64, t: f64) -> (f64, f64) {
        let wrap = |d: f64, l: f64| d - l * (d / l).round();
        let cx = self.cfg.centre[0] + self.cfg.velocity[0] * t;
        let cy = self.cfg.centre[1] + self.cfg.velocity[1] * t;
        (wrap(x - cx, self.lengths[0]), wrap(y - cy, self.lengths[1]))
    }

    fn potential_at(&self, x: f64, y: f64, t: f64) -> f64 {
        let (dx, dy) = self.offset(x, y, t);
        let r = dx.hypot(dy);
        if r < self.cfg.radius {
            self.cfg.amplitude * (self.cfg.radius - r)
        } else {
            0.0
        }
    }

    fn field_at(&self, x: f64, y: f64, t: f64) -> [f64; 2] {
        let (dx, dy) = self.offset(x, y, t);
        let r = dx.hypot(dy);
        if r < self.cfg.radius && r > 0.0 {
            let a = self.cfg.amplitude;
            [-a * dy / r, a * dx / r]
        } else {
            [0.0, 0.0]
        }
    }
}

impl InitialField for LoopRuntime {
    fn mean_field(&self) -> [f64; 2] {
        [0.0, 0.0]
    }
    fn vector_potential(&self, x: f64, y: f64) -> f64 {
        self.potential_at(x, y, 0.0)
    }
    fn field(&self, x: f64, y: f64) -> [f64; 2] {
        self.field_at(x, y, 0.0)
    }
}

impl ProblemRuntime for LoopRuntime {
    fn primary_error(&self) -> Option<&'static str> {
        Some("b_l1")
    }

    fn initial_state(&self, _x: f64, _y: f64) -> FluidState {
        FluidState {
            rho: self.cfg.rho,
            u: self.cfg.velocity[0],
            v: self.cfg.velocity[1],
            p: self.cfg.p,
        }
    }

    fn magnetic(&self) -> Option<&dyn InitialField> {
        Some(self)
    }

    fn observe(&mut self, obs: &Observation) {
        if self.energy0.is_none() {
            if let Some(b) = &obs.state.magnetic {
                self.energy0 = Some(magnetic_energy(obs.grid, b));
            }
        }
    }

    fn save_state(&self, out: &mut StateSection) {
        out.put_f64s("energy0", self.energy0.as_slice());
    }

    fn load_state(&mut self, saved: &StateSection) -> Result<(), StateError> {
        self.energy0 = saved.f64s("energy0")?.first().copied();
        Ok(())
    }

    fn errors(&self, obs: &Observation) -> BTreeMap<String, f64> {
        let mut out = BTreeMap::new();
        let (g, s, t) = (obs.grid, obs.state, obs.time);
        let Some(b) = &s.magnetic else {
            return out;
        };
        if let Some(e0) = self.energy0 {
            out.insert("magnetic_energy_ratio".into(), magnetic_energy(g, b) / e0);
        }
        let mut mean_exact = 0.0;
        for_each_cell(g, |x, y, _| {
            let e = self.field_at(x, y, t);
            mean_exact += e[0].abs() + e[1].abs();
        });
        mean_exact /= g.cells() as f64;
        out.insert(
            "b_l1".into(),
            field_l1(g, s, |x, y| self.field_at(x, y, t)) / mean_exact,
        );
        if let Some(a) = &s.vector_potential {
            let mut sum = 0.0;
            let mut n = 0usize;
            for j in g.y.canonical(Stagger::Node) {
                for i in g.x.canonical(Stagger::Node) {
                    let (x, y) = (
                        g.x.position(i, Stagger::Node),
                        g.y.position(j, Stagger::Node),
                    );
                    sum += (a[g.index(Stagger::Node, i, j)] - self.potential_at(x, y, t)).abs();
                    n += 1;
                }
            }
            out.insert(
                "az_l1".into(),
                sum / n as f64 / (self.cfg.amplitude * self.cfg.radius),
            );
        }
        out
    }
}
