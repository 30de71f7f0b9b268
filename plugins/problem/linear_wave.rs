//! Linear in-plane magnetosonic waves (fast or slow) travelling along the
//! diagonal `k = 2π (1/L_x, 1/L_y)` of a periodic box, oblique to the mean
//! field. In the wave frame (`∥` along `k`) the background has
//! `B∥`, `B⊥` in the plane, sound speed `a`, and the right eigenvector for
//! phase speed `c` (`c⁴ − c²(a² + b²) + a² b∥² = 0`, `b² = B²/ρ`), scaled to
//! `δρ = 1`, is `δu∥ = c/ρ`, `δB⊥ = B⊥ c²/(ρc² − B∥²)`,
//! `δu⊥ = −B∥ δB⊥/(ρc)`, `δp = a² δρ`; every perturbation is
//! `amplitude × δ × cos(k·x − ω t)` (`δA_z = −amplitude δB⊥ sin(…)/|k|` on top
//! of the explicit mean field).
//!
//! Error at the end, Athena's definition: `rms_l1 = sqrt(Σ_k L1_k²)` over
//! the conserved variables `(ρ, ρu, ρv, E, B_x, B_y)` of the cells against
//! the exact travelling wave at the run's time (cell velocity: the mean of
//! its four nodes), and `rms_l1_rel = rms_l1 / amplitude`. The stored grid
//! state is the kernel projection of the particles, so its smoothing (second
//! order) is part of the error.
//!
//! The wave itself is measured from the cell density: `phase_speed` from
//! the phase it has reached (against `phase_speed_theory`, the dispersion
//! relation's, and `phase_speed_rel_error`), and `amplitude_ratio`, the
//! amplitude left over the initial one (the damping).

use crate::error::ScenarioError;
use crate::grid::Stagger;
use crate::plugin::BuildContext;
use crate::plugins::problem::{FluidState, InitialField, Observation, Problem, ProblemRuntime};
use crate::register_plugin;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::f64::consts::PI;

use crate::plugins::problem::measures::{for_each_cell, require_periodic, require_positive};

/// Which wave.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Wave {
    /// Fast magnetosonic.
    Fast,
    /// Slow magnetosonic.
    Slow,
}

/// `{"type": "linear_wave", "wave": "fast", "amplitude": 1e-6}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearWave {
    /// Fast or slow.
    pub wave: Wave,
    /// Amplitude (of the density perturbation).
    #[serde(default = "d_amp")]
    pub amplitude: f64,
    /// Background density.
    #[serde(default = "d_one")]
    pub rho: f64,
    /// Background pressure (absent: `1/γ`, unit sound speed).
    #[serde(default)]
    pub pressure: Option<f64>,
    /// Field along the wave vector.
    #[serde(default = "d_one")]
    pub b_parallel: f64,
    /// In-plane field across the wave vector (≠ 0, else the wave degenerates).
    #[serde(default = "d_bperp")]
    pub b_perp: f64,
}

fn d_amp() -> f64 {
    1e-6
}
fn d_one() -> f64 {
    1.0
}
fn d_bperp() -> f64 {
    std::f64::consts::SQRT_2
}

/// The wave's geometry and eigenvector.
#[derive(Debug, Clone, Copy)]
struct Mode {
    k: [f64; 2],
    omega: f64,
    /// Unit vectors along and across `k`.
    par: [f64; 2],
    perp: [f64; 2],
    speed: f64,
    du_par: f64,
    du_perp: f64,
    db_perp: f64,
    dp: f64,
}

#[typetag::serde(name = "linear_wave")]
impl Problem for LinearWave {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn ProblemRuntime>, ScenarioError> {
        Ok(Box::new(self.runtime(ctx)?))
    }
}

impl LinearWave {
    /// The wave's mode and background on the context's grid.
    fn runtime(&self, ctx: &BuildContext) -> Result<WaveRuntime, ScenarioError> {
        require_periodic(ctx.grid, "the wave crosses the box")?;
        let p = self.pressure.unwrap_or(1.0 / ctx.gamma);
        require_positive(&[
            ("problem.amplitude", self.amplitude),
            ("problem.rho", self.rho),
            ("problem.pressure", p),
        ])?;
        if !self.b_parallel.is_finite() || (self.wave == Wave::Slow && self.b_parallel == 0.0) {
            return Err(ScenarioError::invalid(
                "problem.b_parallel",
                format!("is {}: the slow wave needs a finite field along k (it does not propagate without one)", self.b_parallel),
                "use e.g. b_parallel 1",
            ));
        }
        if !(self.b_perp.is_finite() && self.b_perp != 0.0) {
            return Err(ScenarioError::invalid(
                "problem.b_perp",
                format!(
                    "is {}: the fast and slow waves degenerate without a perpendicular field",
                    self.b_perp
                ),
                "use e.g. b_parallel 1, b_perp √2",
            ));
        }
        let g = ctx.grid;
        let k = [2.0 * PI / g.x.length(), 2.0 * PI / g.y.length()];
        let kn = k[0].hypot(k[1]);
        let par = [k[0] / kn, k[1] / kn];
        let perp = [-par[1], par[0]];
        let rho = self.rho;
        let a2 = ctx.gamma * p / rho;
        let b2 = (self.b_parallel.powi(2) + self.b_perp.powi(2)) / rho;
        let bp2 = self.b_parallel.powi(2) / rho;
        let disc = ((a2 + b2).powi(2) - 4.0 * a2 * bp2).max(0.0).sqrt();
        let c2 = match self.wave {
            Wave::Fast => 0.5 * (a2 + b2 + disc),
            Wave::Slow => 0.5 * (a2 + b2 - disc),
        };
        let c = c2.sqrt();
        let db_perp = self.b_perp * c2 / (rho * c2 - self.b_parallel.powi(2));
        let mode = Mode {
            k,
            omega: c * kn,
            par,
            perp,
            speed: c,
            du_par: c / rho,
            du_perp: -self.b_parallel * db_perp / (rho * c),
            db_perp,
            dp: a2,
        };
        Ok(WaveRuntime {
            cfg: self.clone(),
            p,
            gamma: ctx.gamma,
            mode,
            lo: [g.x.lo, g.y.lo],
        })
    }
}

register_plugin!(
    Problem,
    "linear_wave",
    "linear fast or slow magnetosonic wave across a periodic box; error: Athena's RMS L1 of the conserved variables",
    r#"{"type": "linear_wave", "wave": "fast", "amplitude": 1e-6}"#
);

#[derive(Debug)]
struct WaveRuntime {
    cfg: LinearWave,
    p: f64,
    gamma: f64,
    mode: Mode,
    lo: [f64; 2],
}

/// Primitive state and field at a point.
struct Exact {
    rho: f64,
    u: [f64; 2],
    p: f64,
    b: [f64; 2],
}

impl WaveRuntime {
    fn phase(&self, x: f64, y: f64, t: f64) -> f64 {
        let m = &self.mode;
        m.k[0] * (x - self.lo[0]) + m.k[1] * (y - self.lo[1]) - m.omega * t
    }

    fn background_field(&self) -> [f64; 2] {
        let m = &self.mode;
        let (bp, bn) = (self.cfg.b_parallel, self.cfg.b_perp);
        [
            bp * m.par[0] + bn * m.perp[0],
            bp * m.par[1] + bn * m.perp[1],
        ]
    }

    fn exact(&self, x: f64, y: f64, t: f64) -> Exact {
        let m = &self.mode;
        let s = self.cfg.amplitude * self.phase(x, y, t).cos();
        let b0 = self.background_field();
        Exact {
            rho: self.cfg.rho + s,
            u: [
                s * (m.du_par * m.par[0] + m.du_perp * m.perp[0]),
                s * (m.du_par * m.par[1] + m.du_perp * m.perp[1]),
            ],
            p: self.p + s * m.dp,
            b: [
                b0[0] + s * m.db_perp * m.perp[0],
                b0[1] + s * m.db_perp * m.perp[1],
            ],
        }
    }

    fn conserved(&self, rho: f64, u: [f64; 2], p: f64, b: [f64; 2]) -> [f64; 6] {
        let e = p / (self.gamma - 1.0)
            + 0.5 * rho * (u[0] * u[0] + u[1] * u[1])
            + 0.5 * (b[0] * b[0] + b[1] * b[1]);
        [rho, rho * u[0], rho * u[1], e, b[0], b[1]]
    }
}

impl InitialField for WaveRuntime {
    fn mean_field(&self) -> [f64; 2] {
        self.background_field()
    }
    fn vector_potential(&self, x: f64, y: f64) -> f64 {
        let m = &self.mode;
        let kn = m.k[0].hypot(m.k[1]);
        -self.cfg.amplitude * m.db_perp * self.phase(x, y, 0.0).sin() / kn
    }
    fn field(&self, x: f64, y: f64) -> [f64; 2] {
        self.exact(x, y, 0.0).b
    }
}

impl ProblemRuntime for WaveRuntime {
    fn primary_error(&self) -> Option<&'static str> {
        Some("rms_l1")
    }

    fn initial_state(&self, x: f64, y: f64) -> FluidState {
        let e = self.exact(x, y, 0.0);
        FluidState {
            rho: e.rho,
            u: e.u[0],
            v: e.u[1],
            p: e.p,
        }
    }

    fn magnetic(&self) -> Option<&dyn InitialField> {
        Some(self)
    }

    fn errors(&self, obs: &Observation) -> BTreeMap<String, f64> {
        let (g, s) = (obs.grid, obs.state);
        let Some(b) = &s.magnetic else {
            return BTreeMap::new();
        };
        let nxn = g.x.len(Stagger::Node);
        let nxc = g.x.len(Stagger::Cell);
        let mut l1 = [0.0; 6];
        for_each_cell(g, |x, y, k| {
            let (i, j) = (k % nxc, k / nxc);
            let n00 = j * nxn + i;
            let nodes = [n00, n00 + 1, n00 + nxn, n00 + nxn + 1];
            let u = [
                0.25 * nodes.iter().map(|&n| s.node_u[n]).sum::<f64>(),
                0.25 * nodes.iter().map(|&n| s.node_v[n]).sum::<f64>(),
            ];
            let got = self.conserved(s.rho[k], u, s.p[k], [b.x[k], b.y[k]]);
            let e = self.exact(x, y, obs.time);
            let want = self.conserved(e.rho, e.u, e.p, e.b);
            for c in 0..6 {
                l1[c] += (got[c] - want[c]).abs();
            }
        });
        let n = g.cells() as f64;
        let rms = l1.iter().map(|v| (v / n).powi(2)).sum::<f64>().sqrt();
        let mut out = BTreeMap::from([
            ("rms_l1".to_string(), rms),
            ("rms_l1_rel".to_string(), rms / self.cfg.amplitude),
            ("phase_speed_theory".to_string(), self.mode.speed),
        ]);
        let (speed, amplitude) = self.measured_wave(obs);
        out.insert("amplitude_ratio".to_string(), amplitude);
        if let Some(c) = speed {
            out.insert("phase_speed".to_string(), c);
            out.insert(
                "phase_speed_rel_error".to_string(),
                c / self.mode.speed - 1.0,
            );
        }
        out
    }
}

impl WaveRuntime {
    /// The wave the grid holds, measured from its density: the perturbation
    /// `ρ − ρ̄` projected on `cos θ` and `sin θ` (`θ = k·(x − x₀)`, whose
    /// cell sums are orthogonal on the periodic grid), `a cos θ + b sin θ =
    /// A cos(θ − φ)`. Returns the phase speed `(ωt + δ)/(|k| t)`, with `δ`
    /// the phase `φ` has run ahead of the exact `ωt` (wrapped into
    /// `[−π, π)`, so it is the speed only while the wave is less than half a
    /// wavelength off; none at t = 0), and the amplitude `A` over the
    /// initial one.
    fn measured_wave(&self, obs: &Observation) -> (Option<f64>, f64) {
        let (g, s, t) = (obs.grid, obs.state, obs.time);
        let n = g.cells() as f64;
        let mut mean = 0.0;
        for_each_cell(g, |_, _, k| mean += s.rho[k]);
        mean /= n;
        let (mut a, mut b) = (0.0, 0.0);
        for_each_cell(g, |x, y, k| {
            let theta = self.phase(x, y, 0.0);
            a += (s.rho[k] - mean) * theta.cos();
            b += (s.rho[k] - mean) * theta.sin();
        });
        let (a, b) = (2.0 * a / n, 2.0 * b / n);
        let amplitude = a.hypot(b) / self.cfg.amplitude;
        let m = &self.mode;
        let speed = (t > 0.0).then(|| {
            let exact = m.omega * t;
            let ahead = (b.atan2(a) - exact + PI).rem_euclid(2.0 * PI) - PI;
            (exact + ahead) / (m.k[0].hypot(m.k[1]) * t)
        });
        (speed, amplitude)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Axis, Boundary, Grid};
    use crate::particles::Particles;
    use crate::state::GridState;

    /// The measured wave is the one the grid holds: a density set to the
    /// exact fast wave at time `t + τ` (the wave a run at its speed would
    /// reach later, and at `0.9` of its amplitude) gives, read at `t`, the
    /// phase speed `c (t + τ)/t` and the amplitude 0.9, to round-off.
    #[test]
    fn phase_speed_and_amplitude_come_from_the_density() {
        let p = Boundary::Periodic;
        let grid = Grid::new(Axis::new(32, 0.0, 2.0, p, p), Axis::new(16, 0.0, 1.0, p, p));
        let ctx = BuildContext {
            grid: &grid,
            gamma: 5.0 / 3.0,
            particles_per_cell: 4,
            t_end: 1.0,
            integration: Default::default(),
        };
        let wave: LinearWave =
            serde_json::from_str(r#"{"wave": "fast", "amplitude": 1e-6}"#).unwrap();
        let rt = wave.runtime(&ctx).unwrap();
        let (t, tau) = (0.4, 0.03);
        let mut state = GridState::new(&grid, false, true);
        for_each_cell(&grid, |x, y, k| {
            let e = rt.exact(x, y, t + tau);
            state.rho[k] = 1.0 + 0.9 * (e.rho - 1.0);
        });
        let particles = Particles::default();
        let obs = Observation {
            time: t,
            step: 1,
            grid: &grid,
            state: &state,
            particles: &particles,
            gamma: 5.0 / 3.0,
        };
        let (speed, amplitude) = rt.measured_wave(&obs);
        let want = rt.mode.speed * (t + tau) / t;
        assert!(
            (speed.unwrap() / want - 1.0).abs() < 1e-12,
            "{speed:?} {want}"
        );
        assert!((amplitude - 0.9).abs() < 1e-9, "{amplitude}");
    }
}
