//! Stencils (base indices, weights and derivatives) of a block of
//! particles, computed before any field is touched.

use super::spline::Spline1D;
use crate::grid::{Grid, Stagger};
use crate::simd::{KernelLanes, Lane};

/// The storage index of a kernel's base (a whole number as a float, see
/// [`Spline1D::eval_lanes`]) clamped so that the stencil lies in `0..len`:
/// negative and NaN bases give 0, large and infinite ones `len - support`
/// (the cast saturates).
#[inline(always)]
pub(super) fn clamp_base(b: f64, len: usize, support: usize) -> usize {
    (b as usize).min(len - support)
}

/// Particles whose stencils are computed together, before any field is
/// touched: the weights of a block are independent of each other, so the
/// processor overlaps their computation, and the field loops that follow
/// start from weights already in the first-level cache.
pub(super) const BLOCK: usize = 64;

/// The stencils of up to [`BLOCK`] particles: base storage index per axis,
/// weights and derivatives, point by point (`wx[a][k]` is particle `k`'s
/// weight of its point `a`), so that [`Self::fill`] stores a vector of
/// particles at once.
pub(super) struct Stencils {
    pub(super) i0: [u32; BLOCK],
    pub(super) j0: [u32; BLOCK],
    pub(super) wx: [[f64; BLOCK]; 4],
    pub(super) wy: [[f64; BLOCK]; 4],
    pub(super) dwx: [[f64; BLOCK]; 4],
    pub(super) dwy: [[f64; BLOCK]; 4],
}

impl Stencils {
    /// On the stack (about 9 kB): no allocation per chunk.
    pub(super) fn new() -> Stencils {
        Stencils {
            i0: [0; BLOCK],
            j0: [0; BLOCK],
            wx: [[0.0; BLOCK]; 4],
            wy: [[0.0; BLOCK]; 4],
            dwx: [[0.0; BLOCK]; 4],
            dwy: [[0.0; BLOCK]; 4],
        }
    }

    /// Fills the stencils of particles `start..start + len` (`len <= BLOCK`),
    /// `V::W` particles at a time (`proof` makes their lanes), the
    /// derivatives only when `DERIV`; row bases relative to `jmin` and at
    /// most `jspan`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn fill<S: Spline1D, V: Lane + KernelLanes, const DERIV: bool>(
        &mut self,
        proof: V::Proof,
        grid: &Grid,
        stagger: Stagger,
        (x, y): (&[f64], &[f64]),
        start: usize,
        len: usize,
        (nxs, _): (usize, usize),
        (jmin, jspan): (usize, usize),
    ) {
        const { assert!(BLOCK.is_multiple_of(4)) };
        let (ax, ay) = (&grid.x, &grid.y);
        let len = len.min(BLOCK);
        let (xs, ys) = (&x[start..start + len], &y[start..start + len]);
        let w = V::W;
        // `k` is a multiple of `w`, which divides BLOCK: every store below
        // fits in the block's arrays.
        for k in (0..len).step_by(w) {
            let (px, py) = if k + w <= len {
                (V::load(proof, xs, k), V::load(proof, ys, k))
            } else {
                // The block's last few particles; the lanes past them hold
                // zeros, whose stencils are not read.
                let (mut tx, mut ty) = ([0.0; 4], [0.0; 4]);
                tx[..len - k].copy_from_slice(&xs[k..]);
                ty[..len - k].copy_from_slice(&ys[k..]);
                (V::load(proof, &tx, 0), V::load(proof, &ty, 0))
            };
            let (bx, wx, dwx) = S::eval_lanes(ax.coord(px, stagger));
            let (by, wy, dwy) = S::eval_lanes(ay.coord(py, stagger));
            for a in 0..S::SUPPORT {
                wx[a].store(&mut self.wx[a], k);
                wy[a].store(&mut self.wy[a], k);
                if DERIV {
                    dwx[a].store(&mut self.dwx[a], k);
                    dwy[a].store(&mut self.dwy[a], k);
                }
            }
            bx.bases(0.0, (nxs - S::SUPPORT) as f64, &mut self.i0, k);
            // Inside the band `jmin..=jmax` of a deposit (see there), or
            // clamped into it: either way inside its buffer.
            by.bases(jmin as f64, jspan as f64, &mut self.j0, k);
        }
    }
}

#[cfg(test)]
mod tests {
    /// The four-lane stencils equal the scalar ones bit for bit (bases,
    /// weights, derivatives, through the grid coordinate of either lattice),
    /// for every kernel, at integers, beside them, at -0, far outside the
    /// grid, infinite and NaN; and their bases clamp alike.
    #[test]
    fn four_lane_stencils_equal_scalar_ones_bit_for_bit() {
        #[cfg(target_arch = "x86_64")]
        {
            use super::clamp_base;
            use crate::grid::{Axis, Boundary, Stagger};
            use crate::simd::{awkward_values, Avx2, KernelLanes, Lane, F4};
            use crate::transfer::Spline1D;

            let Some(avx2) = Avx2::detect() else {
                return;
            };
            type Stencil = ([f64; 4], [[f64; 4]; 4], [[f64; 4]; 4], [f64; 4], [u32; 8]);
            /// Base, weights and derivatives of four positions, lane by
            /// lane, the floors of the positions themselves, and the
            /// storage indices of the bases in the grid and in a band.
            #[target_feature(enable = "avx2")]
            fn lanes<S: Spline1D>(avx2: Avx2, a: &Axis, st: Stagger, x: &[f64]) -> Stencil {
                let x = F4::load(avx2, x, 0);
                let (b, w, dw) = S::eval_lanes(a.coord(x, st));
                let mut out = ([0.0; 4], [[0.0; 4]; 4], [[0.0; 4]; 4], [0.0; 4], [0; 8]);
                b.store(&mut out.0, 0);
                x.floor_lanes().store(&mut out.3, 0);
                b.bases(0.0, 13.0, &mut out.4, 0);
                b.bases(2.0, 5.0, &mut out.4, 4);
                for p in 0..4 {
                    w[p].store(&mut out.1[p], 0);
                    dw[p].store(&mut out.2[p], 0);
                }
                out
            }
            fn same(a: f64, b: f64) -> bool {
                a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
            }
            fn check<S: Spline1D>(avx2: Avx2, xs: &[f64]) {
                let a = Axis::new(12, -0.5, 0.5, Boundary::Wall, Boundary::Periodic);
                for st in [Stagger::Cell, Stagger::Node] {
                    for x in xs.chunks_exact(4) {
                        // SAFETY: `avx2` proves that the processor has AVX2.
                        let (b, w, dw, fl, idx) = unsafe { lanes::<S>(avx2, &a, st, x) };
                        for m in 0..4 {
                            let f = x[m].floor_lanes();
                            assert!(same(fl[m], f), "floor of {}: {} against {f}", x[m], fl[m]);
                            let (sb, sw, sdw) = S::eval_lanes(a.coord(x[m], st));
                            let at = format!("{} at {} ({st:?})", std::any::type_name::<S>(), x[m]);
                            assert!(same(b[m], sb), "{at}: base {} against {sb}", b[m]);
                            // Clamped into a grid of 16 points and into the
                            // band of rows 2..=7 of it, each width.
                            let whole = clamp_base(sb, 16, 3);
                            let band = whole.saturating_sub(2).min(5);
                            let mut one = [0; 2];
                            sb.bases(0.0, 13.0, &mut one, 0);
                            sb.bases(2.0, 5.0, &mut one, 1);
                            let got = [idx[m], idx[4 + m], one[0], one[1]].map(|i| i as usize);
                            assert_eq!(got, [whole, band, whole, band], "{at}: indices");
                            for p in 0..4 {
                                assert!(same(w[p][m], sw[p]), "{at}: weight {p}");
                                assert!(same(dw[p][m], sdw[p]), "{at}: derivative {p}");
                            }
                        }
                    }
                }
            }
            let h = 1.0 / 12.0;
            let mut xs = awkward_values();
            for k in -40..40 {
                // Nodes, cell centres and the points beside them.
                let v = -0.5 + k as f64 * 0.5 * h;
                xs.extend([v, v.next_up(), v.next_down(), v + 1e-9 * h]);
            }
            xs.extend((0..203).map(|k| -0.7 + k as f64 * 0.0071));
            xs.truncate(xs.len() / 4 * 4);
            check::<crate::plugins::kernel::Linear>(avx2, &xs);
            check::<crate::plugins::kernel::Quadratic>(avx2, &xs);
            check::<crate::plugins::kernel::Cubic>(avx2, &xs);
            // A kernel with a scalar `eval` only: the default lane by lane.
            #[derive(Debug)]
            struct LaneByLane;
            impl Spline1D for LaneByLane {
                const SUPPORT: usize = 4;
                fn eval(xi: f64) -> (isize, [f64; 4], [f64; 4]) {
                    crate::plugins::kernel::Cubic::eval(xi)
                }
            }
            check::<LaneByLane>(avx2, &xs);
        }
    }
}
