//! `A_z` carried by the particles (`dA_z/dt = 0`), projected to the nodes as
//! a mass-weighted average, curl taken there: the seed paper's "ultimate
//! goal", which needs no second grid. `∇·B` is round-off (a curl); the price
//! is the projection's smoothing and the particles' sampling noise in `A_z`,
//! renewed every step but never accumulated (the particle values never
//! change).
//!
//! Option `affine` (default `true`): each particle also carries the gradient
//! `g = ∇Ā_z` (columns `a_gx`, `a_gy`; `∇A_z = (−B_y, B_x)`), transported as
//! a covector, `dg/dt = −(∇u)ᵀ ∇A_z`, and the projection is the first-order
//! Taylor expansion from each particle,
//! `Ā_n = Σ m W (Ā_p + g_p·(x_n − x_p)) / Σ m W`, which reproduces a linear
//! `A_z` exactly whatever the particle arrangement (APIC-like). Without it,
//! `Ā_n = Σ m W Ā_p / Σ m W`: where the particles cluster or open voids the
//! projected potential, and so `B`, is sampling noise, which in Orszag–Tang
//! at 256² feeds back on the particles until the run fails (docs/mhd.md).
//!
//! The particles keep the periodic part `Ā_z` (column `a_z`); with a mean
//! field it changes as a particle moves, `dĀ_z/dt = −B̄_x v + B̄_y u`, with
//! the velocity the push uses (a second gather, only when `B̄ ≠ 0`).

use crate::error::{ScenarioError, SimulationError};
use crate::grid::Stagger;
use crate::particles::{Column, Particles, Share};
use crate::plugin::BuildContext;
use crate::plugins::magnetic::field_setup;
use crate::plugins::magnetic::{MagneticContext, MagneticRuntime, MagneticStrategy};
use crate::plugins::problem::ProblemRuntime;
use crate::register_plugin;
use crate::scenario::Integration;
use crate::state::GridState;
use crate::transfer::{DepositWorkspace, Source};
use serde::{Deserialize, Serialize};

/// `{"type": "particle_vector_potential", "affine": true}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticlePotential {
    /// Carry `∇Ā_z` too and project the particles' Taylor expansions.
    #[serde(default = "default_affine")]
    pub affine: bool,
}

fn default_affine() -> bool {
    true
}

#[typetag::serde(name = "particle_vector_potential")]
impl MagneticStrategy for ParticlePotential {
    fn build(
        &self,
        ctx: &BuildContext,
        problem: &dyn ProblemRuntime,
        particles: &mut Particles,
        _initial_volume: &[f64],
    ) -> Result<Option<Box<dyn MagneticRuntime>>, ScenarioError> {
        let field = field_setup::initial_field(problem, "particle_vector_potential")?;
        let mean = field.mean_field();
        let col = particles.add_column("a_z", 0.0);
        let (x, y) = (particles.x.clone(), particles.y.clone());
        for (a, (&x, &y)) in particles.column_mut(col).iter_mut().zip(x.iter().zip(&y)) {
            *a = field.vector_potential(x, y);
        }
        let grad = if self.affine {
            let gx = particles.add_column("a_gx", 0.0);
            let gy = particles.add_column("a_gy", 0.0);
            let (mut vx, mut vy) = (vec![0.0; x.len()], vec![0.0; x.len()]);
            for p in 0..x.len() {
                // ∇Ā = ∇A − ∇(B̄_x y − B̄_y x) = (−B_y + B̄_y, B_x − B̄_x).
                let b = field.field(x[p], y[p]);
                vx[p] = -b[1] + mean[1];
                vy[p] = b[0] - mean[0];
            }
            particles.column_mut(gx).copy_from_slice(&vx);
            particles.column_mut(gy).copy_from_slice(&vy);
            // A split child takes the potential's Taylor expansion at its place.
            particles.set_share(col, Share::Linear { gradient: [gx, gy] });
            Some([gx, gy])
        } else {
            None
        };
        let g = ctx.grid;
        Ok(Some(Box::new(ParticleRuntime {
            mean,
            col,
            grad,
            abar: g.field(Stagger::Node),
            sx: g.field(Stagger::Node),
            sy: g.field(Stagger::Node),
            ws: DepositWorkspace::default(),
            scratch: Default::default(),
            integration: ctx.integration,
        })))
    }
}

register_plugin!(
    Magnetic,
    "particle_vector_potential",
    "A_z (and its gradient) carried by the particles, projected to the nodes, B = curl A (∇·B round-off, no second grid)",
    r#"{"type": "particle_vector_potential", "affine": true}"#
);

#[derive(Debug)]
struct ParticleRuntime {
    mean: [f64; 2],
    col: Column,
    /// `∇Ā` columns when `affine`.
    grad: Option<[Column; 2]>,
    abar: Vec<f64>,
    sx: Vec<f64>,
    sy: Vec<f64>,
    ws: DepositWorkspace,
    /// Per particle: `Ā − g·x`, and the velocity and its gradient.
    scratch: [Vec<f64>; 7],
    /// The step form of the gradient's update (explicit, or Cayley under
    /// the midpoint integration).
    integration: Integration,
}

impl MagneticRuntime for ParticleRuntime {
    fn project(
        &mut self,
        ctx: &MagneticContext,
        particles: &Particles,
        state: &mut GridState,
    ) -> Result<(), SimulationError> {
        let grid = ctx.grid;
        let pos = (particles.x.as_slice(), particles.y.as_slice());
        let a = particles.column(self.col);
        match self.grad {
            None => {
                ctx.transfers.deposit(
                    grid,
                    Stagger::Node,
                    pos,
                    &[Source::scaled(a, &particles.m)],
                    &mut [&mut self.abar],
                    &mut self.ws,
                );
            }
            Some([cx, cy]) => {
                let (gx, gy) = (particles.column(cx), particles.column(cy));
                let c = &mut self.scratch[0];
                c.clear();
                c.extend((0..a.len()).map(|p| a[p] - gx[p] * pos.0[p] - gy[p] * pos.1[p]));
                ctx.transfers.deposit(
                    grid,
                    Stagger::Node,
                    pos,
                    &[
                        Source::scaled(&self.scratch[0], &particles.m),
                        Source::scaled(gx, &particles.m),
                        Source::scaled(gy, &particles.m),
                    ],
                    &mut [&mut self.abar, &mut self.sx, &mut self.sy],
                    &mut self.ws,
                );
                // Σ m W (Ā − g·x_p) + x_n Σ m W g_x + y_n Σ m W g_y, each
                // storage node with its own (ghost) coordinate, then folded.
                let nxn = grid.x.len(Stagger::Node);
                for (k, v) in self.abar.iter_mut().enumerate() {
                    let (i, j) = (k % nxn, k / nxn);
                    let (x, y) = (
                        grid.x.position(i, Stagger::Node),
                        grid.y.position(j, Stagger::Node),
                    );
                    *v += x * self.sx[k] + y * self.sy[k];
                }
            }
        }
        grid.fold(Stagger::Node, &mut self.abar, None);
        // node_mass is the folded Σ m W of step 1 (ghosts filled).
        for (a, &m) in self.abar.iter_mut().zip(&state.node_mass) {
            *a = if m > 0.0 { *a / m } else { 0.0 };
        }
        grid.fill(Stagger::Node, &mut self.abar, None);
        field_setup::publish_potential(grid, &self.abar, self.mean, state);
        Ok(())
    }

    fn advance(
        &mut self,
        ctx: &MagneticContext,
        particles: &mut Particles,
        _state: &GridState,
    ) -> Result<(), SimulationError> {
        let n = particles.len();
        let pos = (particles.x.as_slice(), particles.y.as_slice());
        let [_, u, v, ux, vx, uy, vy] = &mut self.scratch;
        if self.mean != [0.0, 0.0] {
            u.resize(n, 0.0);
            v.resize(n, 0.0);
            ctx.transfers
                .gather(ctx.grid, Stagger::Node, pos, &ctx.drift, &mut [u, v]);
        }
        if self.grad.is_some() {
            for g in [&mut *ux, &mut *vx, &mut *uy, &mut *vy] {
                g.resize(n, 0.0);
            }
            ctx.transfers.gather_gradient(
                ctx.grid,
                Stagger::Node,
                pos,
                &ctx.drift,
                &mut [ux, vx],
                &mut [uy, vy],
            );
        }
        let [bx, by] = self.mean;
        let dt = ctx.dt;
        if self.mean != [0.0, 0.0] {
            for (p, a) in particles.column_mut(self.col).iter_mut().enumerate() {
                *a += dt * (by * u[p] - bx * v[p]);
            }
        }
        if let Some(cols) = self.grad {
            // g = ∇Ā, ∇A = g + (−B̄_y, B̄_x); dg/dt = −(∇u)ᵀ ∇A.
            let (_, [gx, gy]) = particles.split_columns_mut(cols);
            let form = self.integration;
            for p in 0..n {
                let (ax, ay) = (gx[p] - by, gy[p] + bx);
                let l = [-ux[p], -vx[p], -uy[p], -vy[p]];
                let [dx, dy] = form.step_increment(dt, l, [ax, ay]);
                gx[p] += dx;
                gy[p] += dy;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Axis, Boundary, Grid};
    use crate::plugins::kernel::Kernel;

    /// The affine projection reproduces a linear `Ā_z` exactly on the nodes
    /// whatever the particle arrangement (here random, clumped positions);
    /// the plain average does not.
    #[test]
    fn affine_projection_reproduces_linear_potential_from_random_particles() {
        let grid = Grid::new(
            Axis::new(8, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
            Axis::new(8, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
        );
        let kernel: Box<dyn Kernel> =
            serde_json::from_str(r#"{"type": "bspline", "order": 2}"#).unwrap();
        let transfers = kernel.build().unwrap();
        let mut particles = Particles::default();
        let mut s = 12345u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        // A linear periodic part is impossible on a torus except a constant
        // plus a linear function within one period: use a constant plus a
        // tilt measured from the nodes' own coordinates, inside the box.
        let (c0, cx, cy) = (0.2, 0.3, -0.5);
        for _ in 0..600 {
            let (x, y) = (0.3 + 0.4 * rnd(), 0.3 + 0.4 * rnd().powi(2));
            particles.push(x, y, 0.0, 0.0, 0.5 + rnd(), 1.0);
        }
        let col = particles.add_column("a_z", 0.0);
        let gxc = particles.add_column("a_gx", cx);
        let gyc = particles.add_column("a_gy", cy);
        let (xs, ys) = (particles.x.clone(), particles.y.clone());
        for (p, a) in particles.column_mut(col).iter_mut().enumerate() {
            *a = c0 + cx * xs[p] + cy * ys[p];
        }
        let mut state = GridState::new(&grid, false, true);
        let mut ws = DepositWorkspace::default();
        transfers.deposit(
            &grid,
            Stagger::Node,
            (&particles.x, &particles.y),
            &[Source::plain(&particles.m)],
            &mut [&mut state.node_mass],
            &mut ws,
        );
        grid.fold(Stagger::Node, &mut state.node_mass, None);
        grid.fill(Stagger::Node, &mut state.node_mass, None);
        let ctx = MagneticContext {
            grid: &grid,
            transfers: transfers.as_ref(),
            dt: 0.0,
            time: 0.0,
            drift: [&[], &[]],
        };
        for affine in [true, false] {
            let mut rt = ParticleRuntime {
                mean: [0.0, 0.0],
                col,
                grad: affine.then_some([gxc, gyc]),
                abar: grid.field(Stagger::Node),
                sx: grid.field(Stagger::Node),
                sy: grid.field(Stagger::Node),
                ws: DepositWorkspace::default(),
                scratch: Default::default(),
                integration: Default::default(),
            };
            rt.project(&ctx, &particles, &mut state).unwrap();
            let a = state.vector_potential.as_ref().unwrap();
            let mut worst = 0.0f64;
            for j in grid.y.canonical(Stagger::Node) {
                for i in grid.x.canonical(Stagger::Node) {
                    let k = grid.index(Stagger::Node, i, j);
                    if state.node_mass[k] > 0.0 {
                        let (x, y) = (
                            grid.x.position(i, Stagger::Node),
                            grid.y.position(j, Stagger::Node),
                        );
                        worst = worst.max((a[k] - (c0 + cx * x + cy * y)).abs());
                    }
                }
            }
            if affine {
                assert!(worst < 1e-13, "affine: {worst}");
            } else {
                assert!(worst > 1e-3, "plain average should be off: {worst}");
            }
        }
    }
}
