//! MPM-style volume evolution (the seed paper's equation 2):
//! `∇u_p = Σ_g u_g ⊗ ∇W_pg`, `J_p ← (I + Δt ∇u_p) J_p`,
//! `V_p = V_p⁰ |det J_p|` (det J carried as the product of the step factors
//! `det(I + Δt ∇u_p)`, which stays accurate when J itself stretches
//! exponentially in a mixing layer); the grid density is normalised by the projected
//! volume, `ρ_g = Σ m_p W / Σ V_p W`.
//!
//! The grid velocity in `∇u_p` is an option. The paper uses the end-of-step
//! velocity `u^{n+1}`; the default is the time-centred `(uⁿ + u^{n+1})/2`,
//! the velocity whose divergence the grid solver's `p dV` work uses, so a
//! particle's volume changes with its share of the work. With classic FLIP
//! energy handling (work shared per unit mass, no kinetic-deficit heat)
//! `u^{n+1}` makes Sod at 512 and 1024 cells grow a post-shock oscillation
//! that drives a particle's energy negative, where the time-centred
//! velocity completes (docs/findings.md, section 3, with the command;
//! 2026-12-14).
use crate::error::{ScenarioError, SimulationError};
use crate::grid::Stagger;
use crate::particles::{Column, Particles, Share};
use crate::plugin::BuildContext;
use crate::plugins::volume::{VolumeContext, VolumePieces, VolumeRuntime, VolumeUpdate};
use crate::register_plugin;
use crate::scenario::Integration;
use nalgebra::Matrix2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// `{"type": "deformation_gradient", "velocity": "time_centred"}`: stores `V⁰`,
/// `V` and the 2×2 `J` per particle.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeformationGradient {
    /// Which grid velocity the gradient is taken of.
    #[serde(default)]
    pub velocity: GradientVelocity,
}

/// The grid velocity of the volume update's gradient (defined with the
/// plugin traits, since the cycle computes the gradient for the update).
pub use crate::plugins::volume::GradientVelocity;

#[typetag::serde(name = "deformation_gradient")]
impl VolumeUpdate for DeformationGradient {
    fn build(
        &self,
        ctx: &BuildContext,
        particles: &mut Particles,
        initial_volume: &[f64],
    ) -> Result<Option<Box<dyn VolumeRuntime>>, ScenarioError> {
        let v0 = particles.add_column("volume0", 0.0);
        let vol = particles.add_column("volume", 0.0);
        particles.column_mut(v0).copy_from_slice(initial_volume);
        particles.column_mut(vol).copy_from_slice(initial_volume);
        let j = [
            particles.add_column("J_xx", 1.0),
            particles.add_column("J_xy", 0.0),
            particles.add_column("J_yx", 0.0),
            particles.add_column("J_yy", 1.0),
        ];
        let det = particles.add_column("J_det", 1.0);
        for c in [v0, vol, j[0], j[1], j[2], j[3], det] {
            particles.set_share(c, Share::Owned);
        }
        Ok(Some(Box::new(DeformationRuntime {
            columns: [j[0], j[1], j[2], j[3], det, vol, v0],
            aspect: ctx.grid.x.d / ctx.grid.y.d,
            velocity: self.velocity,
            integration: ctx.integration,
            centred: [Vec::new(), Vec::new()],
            grad: Default::default(),
        })))
    }
}

register_plugin!(
    Volume,
    "deformation_gradient",
    "MPM-style volume evolution V = V0 |det J|, J <- (I + dt grad u) J (seed eq. 2), density from projected volume",
    r#"{"type": "deformation_gradient", "velocity": "time_centred"}"#
);

#[derive(Debug)]
struct DeformationRuntime {
    /// The particle columns, in the order of [`VolumePieces::update_piece`]:
    /// J (xx, xy, yx, yy); `det J`, accumulated as the product of the step
    /// factors `det(I + Δt ∇u)`; V ([`Self::VOLUME`]); V⁰.
    columns: [Column; 7],
    /// `Δx/Δy`: the shape of the particles' lattice cells at the start.
    aspect: f64,
    velocity: GradientVelocity,
    /// The step form of the update (explicit, or Cayley under the midpoint
    /// integration).
    integration: Integration,
    /// Time-centred node velocity (x, y).
    centred: [Vec<f64>; 2],
    /// Velocity gradient per particle: ∂u/∂x, ∂u/∂y, ∂v/∂x, ∂v/∂y.
    grad: [Vec<f64>; 4],
}

impl DeformationRuntime {
    /// Where V is among [`Self::columns`].
    const VOLUME: usize = 5;

    /// Fills `grad` with the particle velocity gradient of the chosen grid
    /// velocity: only when the context does not bring it (a cycle of a
    /// user's making, or a test).
    fn velocity_gradient(&mut self, ctx: &VolumeContext, p: &Particles) {
        let n = p.len();
        for g in self.grad.iter_mut() {
            g.resize(n, 0.0);
        }
        let [fu, fv] = self.velocity.node_velocity(ctx.state, &mut self.centred);
        let [uxx, uxy, vxx, vxy] = &mut self.grad;
        ctx.transfers.gather_gradient(
            ctx.grid,
            Stagger::Node,
            (&p.x, &p.y),
            &[fu, fv],
            &mut [uxx.as_mut_slice(), vxx.as_mut_slice()],
            &mut [uxy.as_mut_slice(), vxy.as_mut_slice()],
        );
    }
}

impl VolumeRuntime for DeformationRuntime {
    fn volume_column(&self) -> Column {
        self.columns[Self::VOLUME]
    }

    /// `J_k` applied to a rectangle of area `V⁰_k` shaped as a grid cell
    /// (the particle's cell of the seeding lattice): the half-axes are the
    /// columns of `J_k` times the rectangle's half-sides.
    fn domain_axes(&self, particles: &Particles, k: usize) -> Option<[[f64; 2]; 2]> {
        let [jxx, jxy, jyx, jyy, _, _, v0] = self.columns.map(|c| particles.column(c)[k]);
        let (hx, hy) = (
            0.5 * (v0 * self.aspect).sqrt(),
            0.5 * (v0 / self.aspect).sqrt(),
        );
        Some([[hx * jxx, hx * jyx], [hy * jxy, hy * jyy]])
    }

    /// `J ← s J`, so the child's domain is `s` applied to its parent's;
    /// `det J` and `V` scale by `det s` (`V⁰` is kept: `V = V⁰ det J`
    /// still holds).
    fn split_child(&self, particles: &mut Particles, k: usize, s: [[f64; 2]; 2]) {
        let det = s[0][0] * s[1][1] - s[0][1] * s[1][0];
        let (_, [jxx, jxy, jyx, jyy, jdet, vol]) =
            particles.split_columns_mut(std::array::from_fn(|i| self.columns[i]));
        let (a, b, c, d) = (jxx[k], jxy[k], jyx[k], jyy[k]);
        jxx[k] = s[0][0] * a + s[0][1] * c;
        jxy[k] = s[0][0] * b + s[0][1] * d;
        jyx[k] = s[1][0] * a + s[1][1] * c;
        jyy[k] = s[1][0] * b + s[1][1] * d;
        jdet[k] *= det;
        vol[k] *= det;
    }

    /// `V` and `V⁰` sum, `det J = V/V⁰`, and `J` is the `V⁰`-weighted mean
    /// of the two (the union's shape is not a parallelogram; this keeps its
    /// orientation and stretch on average).
    fn merge_into(&self, particles: &mut Particles, i: usize, j: usize) {
        let (_, [jxx, jxy, jyx, jyy, jdet, vol, v0]) = particles.split_columns_mut(self.columns);
        let (wi, wj) = (v0[i] / (v0[i] + v0[j]), v0[j] / (v0[i] + v0[j]));
        for c in [jxx, jxy, jyx, jyy] {
            c[i] = wi * c[i] + wj * c[j];
        }
        vol[i] += vol[j];
        v0[i] += v0[j];
        jdet[i] = vol[i] / v0[i];
    }

    fn wants_velocity_gradient(&self) -> Option<GradientVelocity> {
        Some(self.velocity)
    }

    fn update(
        &mut self,
        ctx: &VolumeContext,
        particles: &mut Particles,
    ) -> Result<(), SimulationError> {
        // The cycle computes the gradient asked for; without it (a cycle of
        // a user's making, or a test) the update computes its own.
        let given = ctx.velocity_gradient;
        if given.is_none() {
            self.velocity_gradient(ctx, particles);
        }
        let dt = ctx.dt;
        let (_, [jxx, jxy, jyx, jyy, jdet, vol, v0]) = particles.split_columns_mut(self.columns);
        let [gxx, gxy, gyx, gyy] = match given {
            Some(g) => g,
            None => {
                let [a, b, c, d] = &self.grad;
                [a.as_slice(), b, c, d]
            }
        };
        // Fixed chunks in parallel, each updated as a piece of the cycle's
        // pass would be.
        const C: usize = 4096;
        let n = jxx.len();
        let mut columns: [&mut [f64]; 7] = [jxx, jxy, jyx, jyy, jdet, vol, v0];
        let mut pieces = Vec::new();
        let stride = crate::buffers::chunked(&mut columns, n, C, &mut pieces);
        let bad = pieces
            .par_chunks_mut(stride)
            .enumerate()
            .filter_map(|(c, columns)| {
                let r = c * C..n.min((c + 1) * C);
                let g = [&gxx[r.clone()], &gxy[r.clone()], &gyx[r.clone()], &gyy[r]];
                self.update_piece(dt, c * C, g, columns)
            })
            .min_by_key(|(k, _)| *k);
        if let Some((k, det)) = bad {
            return Err(self.failure(ctx.step, ctx.time, particles, k, det));
        }
        Ok(())
    }

    fn pieces(&self) -> Option<&dyn VolumePieces> {
        Some(self)
    }
}

impl VolumePieces for DeformationRuntime {
    fn columns(&self) -> &[Column] {
        &self.columns
    }

    fn update_piece(
        &self,
        dt: f64,
        first: usize,
        [gxx, gxy, gyx, gyy]: [&[f64]; 4],
        columns: &mut [&mut [f64]],
    ) -> Option<(usize, f64)> {
        let [jxx, jxy, jyx, jyy, jdet, vol, v0] = columns else {
            panic!("the seven columns of DeformationRuntime::columns");
        };
        // Every slice cut to the piece's length once, so that the loop
        // below runs without bounds checks; the first failed particle is
        // kept by a branch-free minimum.
        let n = jxx.len();
        let (jxy, jyx, jyy) = (&mut jxy[..n], &mut jyx[..n], &mut jyy[..n]);
        let (jdet, vol, v0) = (&mut jdet[..n], &mut vol[..n], &v0[..n]);
        let (gxx, gxy, gyx, gyy) = (&gxx[..n], &gxy[..n], &gyx[..n], &gyy[..n]);
        let mut first_bad = usize::MAX;
        // The step form chosen once per piece: each loop has its own
        // (inlined) matrix.
        macro_rules! pass {
            ($form:expr) => {
                for i in 0..n {
                    let healthy = update_one(
                        $form.step_matrix(dt, [gxx[i], gxy[i], gyx[i], gyy[i]]),
                        [&mut jxx[i], &mut jxy[i], &mut jyx[i], &mut jyy[i]],
                        &mut jdet[i],
                        &mut vol[i],
                        v0[i],
                    );
                    first_bad = first_bad.min(if healthy { usize::MAX } else { i });
                }
            };
        }
        match self.integration {
            Integration::SymplecticEuler => pass!(Integration::SymplecticEuler),
            Integration::Midpoint => pass!(Integration::Midpoint),
        }
        (first_bad < n).then(|| (first + first_bad, jdet[first_bad]))
    }

    fn failure(
        &self,
        step: u64,
        time: f64,
        particles: &Particles,
        k: usize,
        det: f64,
    ) -> SimulationError {
        SimulationError {
            step,
            time,
            place: format!("particle {k} at ({:.4}, {:.4})", particles.x[k], particles.y[k]),
            quantity: "det J (deformation gradient)".into(),
            value: det,
            hint: "the particle was inverted by a step too large for the local compression: lower the CFL number".into(),
        }
    }
}

/// One particle's update with the step matrix `l` (`I + Δt ∇u`, or its
/// Cayley form, [`Integration::step_matrix`]): `J ← l J`, `det J` as the
/// product of the step factors `det l`, `V = V⁰ |det J|`. Returns whether
/// the particle is healthy: false when the step inverts it.
#[inline(always)]
fn update_one(
    l: Matrix2<f64>,
    [jxx, jxy, jyx, jyy]: [&mut f64; 4],
    jdet: &mut f64,
    vol: &mut f64,
    v0: f64,
) -> bool {
    let jm = l * Matrix2::new(*jxx, *jxy, *jyx, *jyy);
    *jxx = jm[(0, 0)];
    *jxy = jm[(0, 1)];
    *jyx = jm[(1, 0)];
    *jyy = jm[(1, 1)];
    // The determinant is carried as a product of step factors: in a mixing
    // layer J stretches exponentially and det computed from its entries
    // loses every digit to cancellation.
    let step = l.determinant();
    *jdet *= step;
    *vol = v0 * jdet.abs();
    // `&`, not `&&`: the tests are cheap, and branches cost more.
    (step > 0.0) & jdet.is_finite() & (*jdet > 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Axis, Boundary, Grid};
    use crate::plugins::kernel::Kernel;
    use crate::plugins::volume::VolumeContext;
    use crate::state::GridState;

    /// Under a uniform velocity gradient the grid velocity is linear, the
    /// interpolated gradient is exact, and J after n steps is the product of
    /// the step matrices (I + Δt L, or the Cayley form under the midpoint
    /// integration): det J matches it to round-off.
    #[test]
    fn determinant_update_exact_for_uniform_deformation() {
        let grid = Grid::new(
            Axis::new(8, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
            Axis::new(8, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
        );
        let mut st = GridState::new(&grid, true, false);
        let lm = Matrix2::new(0.3, -0.2, 0.5, -0.1);
        let (nxs, nys) = grid.dims(Stagger::Node);
        for j in 0..nys {
            for i in 0..nxs {
                let (x, y) = (
                    grid.x.position(i, Stagger::Node),
                    grid.y.position(j, Stagger::Node),
                );
                st.node_ul[j * nxs + i] = lm[(0, 0)] * x + lm[(0, 1)] * y;
                st.node_vl[j * nxs + i] = lm[(1, 0)] * x + lm[(1, 1)] * y;
            }
        }
        let v0 = vec![0.01; 50];
        let forms = [Integration::SymplecticEuler, Integration::Midpoint];
        for (order, form) in (1..=3).flat_map(|o| forms.map(|f| (o, f))) {
            let transfers = crate::plugins::kernel::BSpline { order }.build().unwrap();
            let mut q = Particles::default();
            for k in 0..50 {
                q.push(
                    0.3 + 0.008 * k as f64,
                    0.35 + 0.005 * k as f64,
                    0.0,
                    0.0,
                    1.0,
                    1.0,
                );
            }
            let mut rt = DeformationGradient {
                velocity: GradientVelocity::EndOfStep,
            }
            .build(
                &BuildContext {
                    grid: &grid,
                    gamma: 1.4,
                    particles_per_cell: 4,
                    t_end: 1.0,
                    integration: form,
                },
                &mut q,
                &v0,
            )
            .unwrap()
            .unwrap();
            let dt = 0.05;
            let mut expect = Matrix2::identity();
            for step in 0..10 {
                let ctx = VolumeContext {
                    grid: &grid,
                    transfers: transfers.as_ref(),
                    state: &st,
                    dt,
                    step,
                    time: 0.0,
                    velocity_gradient: None,
                };
                rt.update(&ctx, &mut q).unwrap();
                let g = [lm[(0, 0)], lm[(0, 1)], lm[(1, 0)], lm[(1, 1)]];
                expect = form.step_matrix(dt, g) * expect;
            }
            let vol = q.column(rt.volume_column());
            for &v in vol {
                let rel = (v - 0.01 * expect.determinant()).abs() / (0.01 * expect.determinant());
                assert!(rel < 1e-12, "order {order}, {form:?}: relative error {rel}");
            }
        }
    }
}
