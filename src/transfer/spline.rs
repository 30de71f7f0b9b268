//! What a kernel implements: a one-dimensional interpolation function.

use crate::simd::KernelLanes;
use std::fmt::Debug;

/// A tensor-product interpolation function in one dimension.
pub trait Spline1D: Send + Sync + Debug + 'static {
    /// Number of grid points a particle touches per axis (at most 4).
    const SUPPORT: usize;
    /// Base index, weights `W(xi - i)` and derivatives `dW/dxi` for the
    /// `SUPPORT` points. Entries past `SUPPORT` are zero. Bases outside the
    /// grid are clamped into it. The base index must never decrease as `xi`
    /// grows (true of any kernel centred on `xi`): a deposit takes its band
    /// of rows from the lowest and highest particle.
    fn eval(xi: f64) -> (isize, [f64; 4], [f64; 4]);

    /// The weights' second moment about the particle, `Σ_i W(ξ − i) (i − ξ)²`
    /// in cells², where it is the same for every `ξ` (a B-spline of degree
    /// two or more: `(degree + 1)/12`); `None` otherwise. The affine
    /// velocity transfer (`particles.affine`) divides by it.
    const SECOND_MOMENT: Option<f64> = None;

    /// [`Self::eval`] of several grid coordinates at once (the lanes of a
    /// vector register), the base index as a whole number held as a float.
    /// The transfers call this one. By default it calls `eval` lane by
    /// lane; a kernel written with the operators of [`KernelLanes`] (and
    /// [`KernelLanes::floor_lanes`] for the floor, `xi.splat(c)` for a
    /// constant) serves every width with one formula and the same bits on
    /// each, and its `eval` can then be `eval_lanes::<f64>`, as the
    /// B-splines do.
    #[inline(always)]
    fn eval_lanes<V: KernelLanes>(xi: V) -> (V, [V; 4], [V; 4]) {
        xi.per_lane(Self::eval)
    }
}
