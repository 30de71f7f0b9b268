//! Cardinal B-splines of order 1 (linear, cloud-in-cell: the seed paper's
//! choice), 2 (quadratic) and 3 (cubic) as tensor-product kernels.

use crate::error::ScenarioError;
use crate::plugins::kernel::Kernel;
use crate::register_plugin;
use crate::simd::{floor_split, KernelLanes};
use crate::transfer::{Spline1D, SplineTransfers, Transfers};
use serde::{Deserialize, Serialize};

/// `{"type": "bspline", "order": 2}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BSpline {
    /// Polynomial degree: 1, 2 or 3 (support of order + 1 cells).
    pub order: u32,
}

#[typetag::serde(name = "bspline")]
impl Kernel for BSpline {
    fn build(&self) -> Result<Box<dyn Transfers>, ScenarioError> {
        Ok(match self.order {
            1 => Box::new(SplineTransfers::<Linear>::default()),
            2 => Box::new(SplineTransfers::<Quadratic>::default()),
            3 => Box::new(SplineTransfers::<Cubic>::default()),
            o => {
                return Err(ScenarioError::invalid(
                    "kernel.order",
                    format!("is {o}: B-splines of order 1, 2 and 3 are implemented"),
                    "use 1 (linear), 2 (quadratic) or 3 (cubic)",
                ))
            }
        })
    }
}

register_plugin!(
    Kernel,
    "bspline",
    "tensor-product B-spline of order 1 (linear), 2 (quadratic) or 3 (cubic)",
    r#"{"type": "bspline", "order": 2}"#
);

/// Linear B-spline (support 2).
#[derive(Debug)]
pub struct Linear;
/// Quadratic B-spline (support 3).
#[derive(Debug)]
pub struct Quadratic;
/// Cubic B-spline (support 4).
#[derive(Debug)]
pub struct Cubic;

/// The scalar [`Spline1D::eval`] of a kernel whose `eval_lanes` returns
/// the base `floor - shift`: the weights of `eval_lanes`, and the base as
/// the integer of [`floor_split`] (saturated at ±`FLOOR_INDEX_LIMIT`, NaN
/// giving 0) less `shift`, so that a caller may add to it without overflow.
#[inline(always)]
fn scalar<S: Spline1D>(xi: f64, shift: f64) -> (isize, [f64; 4], [f64; 4]) {
    let (b, w, dw) = S::eval_lanes(xi);
    (floor_split(b + shift).0 - shift as isize, w, dw)
}

impl Spline1D for Linear {
    const SUPPORT: usize = 2;
    #[inline(always)]
    fn eval(xi: f64) -> (isize, [f64; 4], [f64; 4]) {
        scalar::<Self>(xi, 0.0)
    }
    #[inline(always)]
    fn eval_lanes<V: KernelLanes>(xi: V) -> (V, [V; 4], [V; 4]) {
        let f = xi.floor_lanes();
        let t = xi - f;
        let (zero, one) = (xi.splat(0.0), xi.splat(1.0));
        (
            f,
            [one - t, t, zero, zero],
            [xi.splat(-1.0), one, zero, zero],
        )
    }
}

impl Spline1D for Quadratic {
    const SUPPORT: usize = 3;
    const SECOND_MOMENT: Option<f64> = Some(0.25);
    #[inline(always)]
    fn eval(xi: f64) -> (isize, [f64; 4], [f64; 4]) {
        scalar::<Self>(xi, 1.0)
    }
    #[inline(always)]
    fn eval_lanes<V: KernelLanes>(xi: V) -> (V, [V; 4], [V; 4]) {
        let half = xi.splat(0.5);
        let c = (xi + half).floor_lanes();
        let d = xi - c; // in [-1/2, 1/2)
        let a = half - d;
        let b = half + d;
        let zero = xi.splat(0.0);
        (
            c - xi.splat(1.0),
            [half * a * a, xi.splat(0.75) - d * d, half * b * b, zero],
            [-a, xi.splat(-2.0) * d, b, zero],
        )
    }
}

impl Spline1D for Cubic {
    const SUPPORT: usize = 4;
    const SECOND_MOMENT: Option<f64> = Some(1.0 / 3.0);
    #[inline(always)]
    fn eval(xi: f64) -> (isize, [f64; 4], [f64; 4]) {
        scalar::<Self>(xi, 1.0)
    }
    #[inline(always)]
    fn eval_lanes<V: KernelLanes>(xi: V) -> (V, [V; 4], [V; 4]) {
        let c = |v| xi.splat(v);
        let f = xi.floor_lanes();
        let t = xi - f; // in [0, 1)
        let s = c(1.0) - t;
        let t2 = t * t;
        let t3 = t2 * t;
        let sixth = c(1.0 / 6.0);
        (
            f - c(1.0),
            [
                s * s * s * sixth,
                (c(3.0) * t3 - c(6.0) * t2 + c(4.0)) * sixth,
                (c(-3.0) * t3 + c(3.0) * t2 + c(3.0) * t + c(1.0)) * sixth,
                t3 * sixth,
            ],
            [
                c(-0.5) * s * s,
                c(1.5) * t2 - c(2.0) * t,
                c(-1.5) * t2 + t + c(0.5),
                c(0.5) * t2,
            ],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Axis, Boundary, Grid, Stagger};
    use crate::transfer::{DepositWorkspace, Source};

    fn samples() -> Vec<f64> {
        (0..1000).map(|k| 3.0 + k as f64 * 0.001_37).collect()
    }

    fn check_partition<S: Spline1D>() {
        for xi in samples() {
            let (base, w, dw) = S::eval(xi);
            let sum: f64 = w.iter().sum();
            let dsum: f64 = dw.iter().sum();
            // Partition of unity and zero gradient sum hold to round-off.
            assert!((sum - 1.0).abs() < 1e-14, "{xi}: sum {sum}");
            assert!(dsum.abs() < 1e-14, "{xi}: grad sum {dsum}");
            // First moment: Σ w_i x_i = xi (linear reproduction); Σ dw_i x_i = 1.
            let m1: f64 = (0..S::SUPPORT)
                .map(|a| w[a] * (base + a as isize) as f64)
                .sum();
            let d1: f64 = (0..S::SUPPORT)
                .map(|a| dw[a] * (base + a as isize) as f64)
                .sum();
            assert!((m1 - xi).abs() < 1e-12, "{xi}: first moment {m1}");
            assert!((d1 - 1.0).abs() < 1e-12, "{xi}: gradient moment {d1}");
            assert!(w.iter().all(|&v| v >= 0.0));
            // Each weight is the spline evaluated at its own distance.
            for a in 0..S::SUPPORT {
                let r = xi - (base + a as isize) as f64;
                let limit = S::SUPPORT as f64 / 2.0;
                assert!(r.abs() <= limit + 1e-12, "{xi}: point {a} at distance {r}");
            }
        }
    }

    /// The kernels, written once for every width, give the bits of the
    /// plain scalar formulas kept here as the reference:
    /// bases, weights and derivatives, at integers and beside them,
    /// half-integers, far away, at infinities and NaN.
    #[test]
    fn kernels_equal_their_scalar_formulas_bit_for_bit() {
        type Eval = (isize, [f64; 4], [f64; 4]);
        fn linear(xi: f64) -> Eval {
            let (i, f) = floor_split(xi);
            let t = xi - f;
            (i, [1.0 - t, t, 0.0, 0.0], [-1.0, 1.0, 0.0, 0.0])
        }
        fn quadratic(xi: f64) -> Eval {
            let (i, c) = floor_split(xi + 0.5);
            let d = xi - c;
            let (a, b) = (0.5 - d, 0.5 + d);
            let w = [0.5 * a * a, 0.75 - d * d, 0.5 * b * b, 0.0];
            (i - 1, w, [-a, -2.0 * d, b, 0.0])
        }
        fn cubic(xi: f64) -> Eval {
            let (i, f) = floor_split(xi);
            let t = xi - f;
            let s = 1.0 - t;
            let (t2, t3) = (t * t, t * t * t);
            const SIXTH: f64 = 1.0 / 6.0;
            let w = [
                s * s * s * SIXTH,
                (3.0 * t3 - 6.0 * t2 + 4.0) * SIXTH,
                (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) * SIXTH,
                t3 * SIXTH,
            ];
            let dw = [
                -0.5 * s * s,
                1.5 * t2 - 2.0 * t,
                -1.5 * t2 + t + 0.5,
                0.5 * t2,
            ];
            (i - 1, w, dw)
        }
        let mut xs = crate::simd::awkward_values();
        xs.extend([1e9 - 0.5, -1e9 + 0.5, 1e9 + 0.5, 4.5e15, -4.5e15]);
        // Where `c - 1 + 1` need not be `c` (both saturate).
        xs.extend([2f64.powi(53) + 2.0, -(2f64.powi(53) + 2.0), 9.1e18]);
        for k in -60..60 {
            let v = k as f64 * 0.25;
            xs.extend([v, v.next_up(), v.next_down(), v + 0.123_456_789]);
        }
        // Every NaN as one (Rust leaves NaN payloads unspecified).
        let one = |v: f64| if v.is_nan() { u64::MAX } else { v.to_bits() };
        let bits = |e: Eval| (e.0, e.1.map(one), e.2.map(one));
        for x in xs {
            for (name, got, want) in [
                ("linear", Linear::eval(x), linear(x)),
                ("quadratic", Quadratic::eval(x), quadratic(x)),
                ("cubic", Cubic::eval(x), cubic(x)),
            ] {
                assert_eq!(bits(got), bits(want), "{name} at {x}");
            }
        }
    }

    #[test]
    fn partition_of_unity_and_gradient_sums() {
        check_partition::<Linear>();
        check_partition::<Quadratic>();
        check_partition::<Cubic>();
    }

    #[test]
    fn derivatives_match_finite_differences() {
        fn fd<S: Spline1D>() {
            let h = 1e-6;
            for xi in samples() {
                let (b, _, dw) = S::eval(xi);
                let (bp, wp, _) = S::eval(xi + h);
                let (bm, wm, _) = S::eval(xi - h);
                if bp != b || bm != b {
                    continue;
                }
                for a in 0..S::SUPPORT {
                    let num = (wp[a] - wm[a]) / (2.0 * h);
                    assert!(
                        (num - dw[a]).abs() < 1e-6,
                        "{xi} point {a}: {num} vs {}",
                        dw[a]
                    );
                }
            }
        }
        fd::<Linear>();
        fd::<Quadratic>();
        fd::<Cubic>();
    }

    /// The second moment each kernel declares is `Σ_i W(ξ − i) (i − ξ)²` at
    /// every position (to round-off), and the linear B-spline, whose moment
    /// `t(1 − t)` varies, declares none. The first moment is zero for all.
    #[test]
    fn declared_second_moments_are_the_weights_moments() {
        fn moments<S: Spline1D>(xi: f64) -> (f64, f64) {
            let (base, w, _) = S::eval(xi);
            (0..S::SUPPORT).fold((0.0, 0.0), |(m1, m2), a| {
                let r = (base + a as isize) as f64 - xi;
                (m1 + w[a] * r, m2 + w[a] * r * r)
            })
        }
        fn check<S: Spline1D>() -> Vec<f64> {
            (0..200)
                .map(|k| {
                    let xi = 3.0 + k as f64 * 0.013_7;
                    let (m1, m2) = moments::<S>(xi);
                    assert!(
                        m1.abs() < 1e-14,
                        "support {} at {xi}: first moment {m1}",
                        S::SUPPORT
                    );
                    m2
                })
                .collect()
        }
        for (m2, declared) in [
            (check::<Quadratic>(), Quadratic::SECOND_MOMENT),
            (check::<Cubic>(), Cubic::SECOND_MOMENT),
        ] {
            let d = declared.expect("declared");
            assert!(m2.iter().all(|m| (m - d).abs() < 1e-14), "{d}: {m2:?}");
        }
        let linear = check::<Linear>();
        assert_eq!(Linear::SECOND_MOMENT, None);
        let spread =
            linear.iter().cloned().fold(0.0, f64::max) - linear.iter().cloned().fold(1.0, f64::min);
        assert!(spread > 0.2, "the linear moment t(1 - t) varies: {spread}");
        assert_eq!(
            BSpline { order: 2 }.build().unwrap().second_moment(),
            Some(0.25)
        );
    }

    /// P2G then G2P of a field that is constant or linear in x and y is exact,
    /// for every order, on both lattices (periodic grid, particles anywhere).
    #[test]
    fn linear_fields_transfer_exactly() {
        let grid = Grid::new(
            Axis::new(8, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
            Axis::new(6, -0.5, 0.25, Boundary::Periodic, Boundary::Periodic),
        );
        let n = 500;
        let xs: Vec<f64> = (0..n)
            .map(|k| ((k as f64 * 0.618_034) % 1.0) * 0.999)
            .collect();
        let ys: Vec<f64> = (0..n)
            .map(|k| -0.5 + ((k as f64 * 0.414_214) % 1.0) * 0.749)
            .collect();
        for order in 1..=3 {
            let t = BSpline { order }.build().unwrap();
            for st in [Stagger::Cell, Stagger::Node] {
                // Linear field on the grid (away from the periodic seam, which a
                // linear function cannot respect, so use a constant there and
                // test linearity via gradients below).
                let (nxs, nys) = grid.dims(st);
                let mut f = vec![0.0; nxs * nys];
                for j in 0..nys {
                    for i in 0..nxs {
                        let x = grid.x.position(i, st);
                        let y = grid.y.position(j, st);
                        f[j * nxs + i] = 2.0 + 3.0 * x - 5.0 * y;
                    }
                }
                let mut val = vec![0.0; n];
                let mut gx = vec![0.0; n];
                let mut gy = vec![0.0; n];
                t.gather(&grid, st, (&xs, &ys), &[&f], &mut [&mut val]);
                t.gather_gradient(&grid, st, (&xs, &ys), &[&f], &mut [&mut gx], &mut [&mut gy]);
                for k in 0..n {
                    let exact = 2.0 + 3.0 * xs[k] - 5.0 * ys[k];
                    assert!(
                        (val[k] - exact).abs() < 1e-12,
                        "order {order} {st:?}: {} vs {exact}",
                        val[k]
                    );
                    assert!((gx[k] - 3.0).abs() < 1e-10 && (gy[k] + 5.0).abs() < 1e-10);
                }
                // Deposit of a constant-density set of masses then gather gives
                // back a constant ratio: P2G → G2P of a constant is exact.
                let ones = vec![1.0; n];
                let vals = vec![7.5; n];
                let mut mass = grid.field(st);
                let mut mom = grid.field(st);
                let mut ws = DepositWorkspace::default();
                t.deposit(
                    &grid,
                    st,
                    (&xs, &ys),
                    &[Source::plain(&ones), Source::scaled(&vals, &ones)],
                    &mut [&mut mass, &mut mom],
                    &mut ws,
                );
                let total: f64 = mass.iter().sum();
                assert!(
                    (total - n as f64).abs() < 1e-9,
                    "deposit conserves the total"
                );
                grid.fold(st, &mut mass, None);
                grid.fold(st, &mut mom, None);
                let mut ratio: Vec<f64> = mass
                    .iter()
                    .zip(&mom)
                    .map(|(m, p)| if *m > 0.0 { p / m } else { 0.0 })
                    .collect();
                grid.fill(st, &mut ratio, None);
                let mut back = vec![0.0; n];
                t.gather(&grid, st, (&xs, &ys), &[&ratio], &mut [&mut back]);
                for b in back {
                    assert!((b - 7.5).abs() < 1e-12);
                }
            }
        }
    }

    /// A linear velocity field carried by particles survives P2G (mass-weighted)
    /// then G2P exactly where every grid point in the stencils has full support
    /// (interior of a wide cloud): the reproduction property FLIP relies on.
    #[test]
    fn mass_weighted_p2g_g2p_reproduces_linear_velocity() {
        let grid = Grid::new(
            Axis::new(16, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
            Axis::new(16, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
        );
        for order in 1..=3u32 {
            let t = BSpline { order }.build().unwrap();
            // A regular lattice, 3×3 per cell: uniform mass per node in the interior.
            let (mut xs, mut ys) = (Vec::new(), Vec::new());
            for j in 0..48 {
                for i in 0..48 {
                    xs.push((i as f64 + 0.5) / 48.0);
                    ys.push((j as f64 + 0.5) / 48.0);
                }
            }
            let n = xs.len();
            let m = vec![1.0; n];
            // Velocity linear in x, evaluated inside [0.3, 0.7]² only after the
            // round trip; the periodic seam does not reach that region.
            let u: Vec<f64> = xs
                .iter()
                .zip(&ys)
                .map(|(x, y)| 1.0 + 2.0 * x + 0.5 * y)
                .collect();
            let mut mass = grid.field(Stagger::Node);
            let mut mom = grid.field(Stagger::Node);
            let mut ws = DepositWorkspace::default();
            t.deposit(
                &grid,
                Stagger::Node,
                (&xs, &ys),
                &[Source::plain(&m), Source::scaled(&u, &m)],
                &mut [&mut mass, &mut mom],
                &mut ws,
            );
            grid.fold(Stagger::Node, &mut mass, None);
            grid.fold(Stagger::Node, &mut mom, None);
            let mut vel: Vec<f64> = mass
                .iter()
                .zip(&mom)
                .map(|(m, p)| if *m > 0.0 { p / m } else { 0.0 })
                .collect();
            grid.fill(Stagger::Node, &mut vel, None);
            let mut back = vec![0.0; n];
            t.gather(&grid, Stagger::Node, (&xs, &ys), &[&vel], &mut [&mut back]);
            for k in 0..n {
                if (0.3..0.7).contains(&xs[k]) && (0.3..0.7).contains(&ys[k]) {
                    assert!(
                        (back[k] - u[k]).abs() < 1e-12,
                        "order {order}: {} vs {}",
                        back[k],
                        u[k]
                    );
                }
            }
        }
    }
}
