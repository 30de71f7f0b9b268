//! Sedov-like blast wave: uniform gas with the blast energy deposited as
//! uniform pressure in a small disc. Error: the shock radius at the end
//! against the cylindrical Sedov–Taylor solution `R = ξ₀ (E t²/ρ)^{1/4}`,
//! `ξ₀(γ)` computed from the self-similar solution.
//!
//! The measured radius is where the angle-averaged density (in rings one
//! cell wide around the centre) peaks. The finite initial radius and the
//! ambient pressure (Sedov assumes a point blast into cold gas) make the
//! measured radius differ from the ideal one by a few per cent at moderate
//! times; that difference is part of what is reported.

use crate::error::ScenarioError;
use crate::plugin::BuildContext;
use crate::plugins::problem::exact::sedov::shock_radius;
use crate::plugins::problem::{FluidState, Observation, Problem, ProblemRuntime};
use crate::register_plugin;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

use crate::plugins::problem::measures::for_each_cell;

/// `{"type": "blast", "rho": 1, "p_ambient": 0.1, "energy": 1, "radius": 0.05, "centre": [0, 0]}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Blast {
    /// Ambient density.
    pub rho: f64,
    /// Ambient pressure.
    pub p_ambient: f64,
    /// Blast energy (above the ambient thermal energy of the disc), per unit length in z.
    pub energy: f64,
    /// Radius of the disc holding the energy.
    pub radius: f64,
    /// Centre of the disc.
    pub centre: [f64; 2],
}

#[typetag::serde(name = "blast")]
impl Problem for Blast {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn ProblemRuntime>, ScenarioError> {
        for (f, v) in [
            ("problem.rho", self.rho),
            ("problem.p_ambient", self.p_ambient),
            ("problem.energy", self.energy),
            ("problem.radius", self.radius),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ScenarioError::invalid(
                    f,
                    format!("is {v}: must be positive"),
                    "use a positive value",
                ));
            }
        }
        let g = ctx.grid;
        let [cx, cy] = self.centre;
        if !(cx > g.x.lo && cx < g.x.hi() && cy > g.y.lo && cy < g.y.hi()) {
            return Err(ScenarioError::invalid(
                "problem.centre",
                format!("is [{cx}, {cy}]: outside the domain"),
                "put the centre inside the domain",
            ));
        }
        if self.radius < g.x.d.max(g.y.d) {
            return Err(ScenarioError::invalid(
                "problem.radius",
                format!(
                    "is {}: smaller than a cell, so the disc holds no particle reliably",
                    self.radius
                ),
                "use a radius of at least one cell (several for a round disc)",
            ));
        }
        // The energy goes to the particles the lattice places inside the disc,
        // so normalise by their volume, not by π r² (they differ by a few per
        // cent at moderate resolution). Jitter, if any, is ignored here.
        let n = (ctx.particles_per_cell as f64).sqrt().round() as usize;
        let (hx, hy) = (g.x.d / n as f64, g.y.d / n as f64);
        let inside = (0..g.y.n * n)
            .flat_map(|j| (0..g.x.n * n).map(move |i| (i, j)))
            .filter(|&(i, j)| {
                let x = g.x.lo + (i as f64 + 0.5) * hx;
                let y = g.y.lo + (j as f64 + 0.5) * hy;
                (x - cx).hypot(y - cy) < self.radius
            })
            .count();
        if inside == 0 {
            return Err(ScenarioError::invalid(
                "problem.radius",
                format!(
                    "is {}: no particle of the lattice lies inside the disc",
                    self.radius
                ),
                "use a larger radius or more particles per cell",
            ));
        }
        let area = inside as f64 * hx * hy;
        let p_in = self.p_ambient + (ctx.gamma - 1.0) * self.energy / area;
        Ok(Box::new(BlastRuntime {
            cfg: self.clone(),
            p_in,
            gamma: ctx.gamma,
        }))
    }
}

register_plugin!(
    Problem,
    "blast",
    "Sedov-like cylindrical blast; errors: shock radius vs the Sedov-Taylor solution",
    r#"{"type": "blast", "rho": 1.0, "p_ambient": 0.1, "energy": 1.0, "radius": 0.05, "centre": [0.0, 0.0]}"#
);

#[derive(Debug)]
struct BlastRuntime {
    cfg: Blast,
    p_in: f64,
    gamma: f64,
}

impl ProblemRuntime for BlastRuntime {
    fn primary_error(&self) -> Option<&'static str> {
        Some("shock_radius_rel_error")
    }

    fn initial_state(&self, x: f64, y: f64) -> FluidState {
        let r = (x - self.cfg.centre[0]).hypot(y - self.cfg.centre[1]);
        FluidState {
            rho: self.cfg.rho,
            u: 0.0,
            v: 0.0,
            p: if r < self.cfg.radius {
                self.p_in
            } else {
                self.cfg.p_ambient
            },
        }
    }

    fn errors(&self, obs: &Observation) -> BTreeMap<String, f64> {
        let dr = obs.grid.x.d.min(obs.grid.y.d);
        let nbins = (obs.grid.x.length().hypot(obs.grid.y.length()) / dr) as usize + 2;
        let mut sum = vec![0.0; nbins];
        let mut cnt = vec![0.0; nbins];
        for_each_cell(obs.grid, |x, y, k| {
            let r = (x - self.cfg.centre[0]).hypot(y - self.cfg.centre[1]);
            let b = (r / dr) as usize;
            sum[b] += obs.state.rho[k];
            cnt[b] += 1.0;
        });
        let prof: Vec<f64> = sum
            .iter()
            .zip(&cnt)
            .map(|(s, c)| if *c > 0.0 { s / c } else { 0.0 })
            .collect();
        let (ib, _) =
            prof.iter().enumerate().fold(
                (0, f64::MIN),
                |best, (i, &v)| if v > best.1 { (i, v) } else { best },
            );
        // Parabolic refinement of the peak between neighbouring rings.
        let mut r_peak = (ib as f64 + 0.5) * dr;
        if ib > 0 && ib + 1 < prof.len() {
            let (a, b, c) = (prof[ib - 1], prof[ib], prof[ib + 1]);
            let den = a - 2.0 * b + c;
            if den < 0.0 {
                r_peak += 0.5 * (a - c) / den * dr;
            }
        }
        let theory = shock_radius(self.gamma, 2, self.cfg.energy, self.cfg.rho, obs.time)
            .unwrap_or(f64::NAN);
        BTreeMap::from([
            ("shock_radius".to_string(), r_peak),
            ("shock_radius_theory".to_string(), theory),
            (
                "shock_radius_rel_error".to_string(),
                (r_peak - theory).abs() / theory,
            ),
        ])
    }
}
