//! How a step advances the flow in time: the choice a scenario makes in
//! `time.integration`, and the step forms of the linear updates
//! (deformation gradient, volume ratio, magnetic moments) that go with it.
//!
//! Under [`Integration::SymplecticEuler`] the node velocities are kicked
//! with the forces of the state at the step's start and everything drifts
//! with the kicked velocity: first order in time. Under
//! [`Integration::Midpoint`] the grid solver takes its forces from the
//! state predicted at the half step, everything drifts with the
//! time-centred node velocity `ū = (uⁿ + u^L)/2`, and a linear update
//! `dX/dt = L X` with `L` from `ū` takes the implicit midpoint (Cayley)
//! form `X ← (I − Δt L/2)⁻¹ (I + Δt L/2) X`, second order where the
//! explicit `I + Δt L` is first: their difference is `Δt² L²/2` per step.

use nalgebra::Matrix2;
use serde::{Deserialize, Serialize};

/// How a step advances the flow in time.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integration {
    /// The node velocities are kicked with the forces of the state at the
    /// step's start, and the particles (and every strategy's carriers)
    /// drift with the kicked velocity `u^L`: symplectic Euler, first order
    /// in time (default).
    #[default]
    SymplecticEuler,
    /// The forces come from the state predicted at the half step (the
    /// cells' pressure and field advanced over `Δt/2` with `uⁿ`), and the
    /// particles and carriers drift with the time-centred velocity
    /// `(uⁿ + u^L)/2`; the volume and moment updates take the implicit
    /// midpoint (Cayley) form of their linear update: second order in time.
    Midpoint,
}

impl Integration {
    /// The step matrix of `dX/dt = L X` over `dt`, `L` given as
    /// `[∂u/∂x, ∂u/∂y, ∂v/∂x, ∂v/∂y]`: `I + Δt L`, or the Cayley form
    /// under [`Integration::Midpoint`] (whose determinant is
    /// `det(I + Δt L/2) / det(I − Δt L/2)`, 1 for a trace-free `L`; a
    /// step that makes `I − Δt L/2` singular or inverting, its
    /// eigenvalues not both positive, gives a matrix whose determinant is
    /// not positive, which the caller reports).
    #[inline(always)]
    pub fn step_matrix(self, dt: f64, [gxx, gxy, gyx, gyy]: [f64; 4]) -> Matrix2<f64> {
        match self {
            Integration::SymplecticEuler => {
                Matrix2::new(1.0 + dt * gxx, dt * gxy, dt * gyx, 1.0 + dt * gyy)
            }
            Integration::Midpoint => {
                let a = 0.5 * dt;
                let fwd = Matrix2::new(1.0 + a * gxx, a * gxy, a * gyx, 1.0 + a * gyy);
                let (bxx, bxy, byx, byy) = (1.0 - a * gxx, -a * gxy, -a * gyx, 1.0 - a * gyy);
                let det = bxx * byy - bxy * byx;
                let inv = Matrix2::new(byy, -bxy, -byx, bxx) / det;
                let m = inv * fwd;
                // I − Δt L/2 keeps its orientation when its eigenvalues are
                // positive: determinant and trace positive.
                if det > 0.0 && bxx + byy > 0.0 {
                    m
                } else {
                    // An inverting step: a matrix with determinant ≤ 0
                    // (or NaN), which the caller reports as such.
                    m * 0.0
                }
            }
        }
    }

    /// The change of a vector `x` over `dt` under `dX/dt = L X` (`L` as in
    /// [`step_matrix`](Self::step_matrix)): `Δt L x`, or `(M − I) x` with
    /// `M` the Cayley step under [`Integration::Midpoint`].
    #[inline(always)]
    pub fn step_increment(self, dt: f64, g: [f64; 4], [x, y]: [f64; 2]) -> [f64; 2] {
        match self {
            Integration::SymplecticEuler => {
                let [gxx, gxy, gyx, gyy] = g;
                [dt * (gxx * x + gxy * y), dt * (gyx * x + gyy * y)]
            }
            Integration::Midpoint => {
                let m = self.step_matrix(dt, g);
                [
                    m[(0, 0)] * x + m[(0, 1)] * y - x,
                    m[(1, 0)] * x + m[(1, 1)] * y - y,
                ]
            }
        }
    }

    /// The step factor of `dj/dt = d j` over `dt`: `1 + Δt d`, or
    /// `(1 + Δt d/2)/(1 − Δt d/2)` under [`Integration::Midpoint`] (not
    /// positive where the step is too large for the compression, as the
    /// explicit factor).
    #[inline(always)]
    pub fn step_factor(self, dt: f64, d: f64) -> f64 {
        match self {
            Integration::SymplecticEuler => 1.0 + dt * d,
            Integration::Midpoint => {
                let (f, b) = (1.0 + 0.5 * dt * d, 1.0 - 0.5 * dt * d);
                if b > 0.0 {
                    f / b
                } else {
                    0.0
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Over one step of a constant `L` the exact update is `exp(Δt L)`:
    /// the explicit step misses it by `Δt² L²/2`, the Cayley step by
    /// `Δt³ L³/12`; halving `Δt` cuts their errors by 4 and by 8. A
    /// trace-free `L` keeps the Cayley step's determinant at 1.
    #[test]
    fn cayley_step_is_second_order_and_keeps_area() {
        let g = [0.3, -0.7, 0.4, 0.2];
        let l = Matrix2::new(g[0], g[1], g[2], g[3]);
        let exact = |dt: f64| (l * dt).exp();
        let err = |i: Integration, dt: f64| (i.step_matrix(dt, g) - exact(dt)).norm();
        for (i, ratio) in [
            (Integration::SymplecticEuler, 4.0),
            (Integration::Midpoint, 8.0),
        ] {
            let r = err(i, 0.02) / err(i, 0.01);
            assert!((r / ratio - 1.0).abs() < 0.05, "{i:?}: error ratio {r}");
        }
        // The increment is the step matrix's change of a vector.
        let x = [0.8, -1.1];
        for i in [Integration::SymplecticEuler, Integration::Midpoint] {
            let m = i.step_matrix(0.1, g);
            let [dx, dy] = i.step_increment(0.1, g, x);
            let want = [
                m[(0, 0)] * x[0] + m[(0, 1)] * x[1] - x[0],
                m[(1, 0)] * x[0] + m[(1, 1)] * x[1] - x[1],
            ];
            assert!(
                (dx - want[0]).abs() < 1e-15 && (dy - want[1]).abs() < 1e-15,
                "{i:?}"
            );
        }
        let free = [0.3, -0.7, 0.4, -0.3];
        let det = Integration::Midpoint.step_matrix(0.1, free).determinant();
        assert!((det - 1.0).abs() < 1e-15, "{det}");
        // The scalar factor: (1 + x/2)/(1 − x/2) against e^x, x = Δt d.
        let d = -1.3;
        let e = |i: Integration, dt: f64| (i.step_factor(dt, d) - (d * dt).exp()).abs();
        assert!(
            (e(Integration::SymplecticEuler, 0.02) / e(Integration::SymplecticEuler, 0.01) / 4.0
                - 1.0)
                .abs()
                < 0.05
        );
        assert!(
            (e(Integration::Midpoint, 0.02) / e(Integration::Midpoint, 0.01) / 8.0 - 1.0).abs()
                < 0.05
        );
        // A step that inverts gives a factor and determinant ≤ 0.
        assert!(Integration::Midpoint.step_factor(3.0, -1.0) <= 0.0);
        assert!(
            Integration::Midpoint
                .step_matrix(3.0, [1.0, 0.0, 0.0, 1.0])
                .determinant()
                <= 0.0
        );
    }
}
