//! The initial particles of a scene: a lattice of particles in every cell,
//! each with the problem's state where it sits.

use super::Particles;
use crate::error::ScenarioError;
use crate::grid::Grid;
use crate::plugins::problem::ProblemRuntime;
use crate::scenario::Scenario;
use rand::{Rng, SeedableRng};

/// Places `per_cell` particles per cell on an `n × n` sub-lattice (with the
/// scenario's jitter), with mass `ρ ΔV / per_cell` and the problem's state;
/// none where the problem's density is zero (vacuum). Returns the particles
/// and their initial volumes.
pub fn seed(
    scn: &Scenario,
    grid: &Grid,
    problem: &dyn ProblemRuntime,
) -> Result<(Particles, Vec<f64>), ScenarioError> {
    let per_axis = (scn.particles.per_cell as f64).sqrt().round() as usize;
    let vol = grid.cell_area() / scn.particles.per_cell as f64;
    let (hx, hy) = (grid.x.d / per_axis as f64, grid.y.d / per_axis as f64);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(scn.particles.seed);
    let jitter = scn.particles.jitter;
    let gamma = scn.eos.gamma;
    let mut particles = Particles::default();
    let mut v0 = Vec::new();
    for j in 0..grid.y.n {
        for b in 0..per_axis {
            for i in 0..grid.x.n {
                for a in 0..per_axis {
                    let mut x = grid.x.lo + i as f64 * grid.x.d + (a as f64 + 0.5) * hx;
                    let mut y = grid.y.lo + j as f64 * grid.y.d + (b as f64 + 0.5) * hy;
                    if jitter > 0.0 {
                        x += jitter * hx * (rng.gen::<f64>() - 0.5);
                        y += jitter * hy * (rng.gen::<f64>() - 0.5);
                    }
                    let st = problem.initial_state(x, y);
                    let bad = |q: &str, v: f64| {
                        ScenarioError::invalid(
                            "problem",
                            format!("gives {q} = {v} at ({x:.4}, {y:.4})"),
                            "check the problem's parameters: density must be ≥ 0 (0 is vacuum), pressure > 0 where there is gas, all finite",
                        )
                    };
                    if !(st.rho.is_finite() && st.rho >= 0.0) {
                        return Err(bad("density", st.rho));
                    }
                    if st.rho == 0.0 {
                        continue;
                    }
                    if !(st.p.is_finite() && st.p > 0.0) {
                        return Err(bad("pressure", st.p));
                    }
                    if !(st.u.is_finite() && st.v.is_finite()) {
                        return Err(bad("velocity", st.u.hypot(st.v)));
                    }
                    particles.push(
                        x,
                        y,
                        st.u,
                        st.v,
                        st.rho * vol,
                        st.p / ((gamma - 1.0) * st.rho),
                    );
                    v0.push(vol);
                }
            }
        }
    }
    if particles.is_empty() {
        return Err(ScenarioError::invalid(
            "problem",
            "places no particle (vacuum everywhere)",
            "give the problem a positive density somewhere",
        ));
    }
    Ok((particles, v0))
}
