//! The lane traits, [`KernelLanes`] (public: what kernels are written
//! with) and `Lane` (the transfers' loops), with their one-lane (`f64`)
//! implementations, and the floor the kernels take their base from.

/// Arithmetic on one value (`f64`) or on the lanes of a vector register at
/// once: what a [`Spline1D`](crate::transfer::Spline1D) and a grid
/// coordinate need. Every operation rounds each lane exactly as the scalar
/// `f64` operation does (no fused multiply-add), so a kernel gives the same
/// bits on every width.
pub trait KernelLanes:
    Copy
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + std::ops::Neg<Output = Self>
{
    /// Every lane `v`, at the width of `self` (whose lanes are not read):
    /// how a kernel writes a constant, `xi.splat(0.5)`.
    fn splat(self, v: f64) -> Self;
    /// The floor of every lane, exact for every value, -0 giving +0 (as
    /// [`floor_split`]; no library call).
    fn floor_lanes(self) -> Self;
    /// A scalar [`Spline1D::eval`](crate::transfer::Spline1D::eval) applied
    /// to each lane.
    fn per_lane<F: Fn(f64) -> (isize, [f64; 4], [f64; 4])>(
        self,
        f: F,
    ) -> (Self, [Self; 4], [Self; 4]);
}

impl KernelLanes for f64 {
    #[inline(always)]
    fn splat(self, v: f64) -> f64 {
        v
    }
    #[inline(always)]
    fn floor_lanes(self) -> f64 {
        floor_split(self).1
    }
    #[inline(always)]
    fn per_lane<F: Fn(f64) -> (isize, [f64; 4], [f64; 4])>(
        self,
        f: F,
    ) -> (f64, [f64; 4], [f64; 4]) {
        let (b, w, dw) = f(self);
        (b as f64, w, dw)
    }
}

/// `x.floor()` and its integer, without the library call. The floor is
/// exact for every input (-0 gives +0).
/// The integer saturates at ±[`FLOOR_INDEX_LIMIT`] (NaN gives 0): far
/// outside any grid, where bases are clamped anyway, and small enough that a
/// kernel can subtract from it without overflow, on 32-bit targets too.
#[inline(always)]
pub fn floor_split(x: f64) -> (isize, f64) {
    if x.abs() < FLOOR_INDEX_LIMIT {
        // SAFETY: |x| < 1e9 < 2^31: the truncation is representable.
        let t = unsafe { x.to_int_unchecked::<i64>() };
        let tf = t as f64; // exact
        let below = tf > x; // truncation went up (negative non-integers)
        (
            (t - i64::from(below)) as isize,
            tf - f64::from(u8::from(below)),
        )
    } else {
        let f = x.floor();
        (f.clamp(-FLOOR_INDEX_LIMIT, FLOOR_INDEX_LIMIT) as isize, f)
    }
}

/// The largest magnitude of [`floor_split`]'s integer.
pub const FLOOR_INDEX_LIMIT: f64 = 1.0e9;

/// Values that stencil code gets wrong first (zeros of both signs,
/// infinities, NaN, far outside any grid), for the tests of kernels: a
/// kernel's `eval_lanes` should give the bits of its scalar formulas at
/// each of them.
pub fn awkward_values() -> Vec<f64> {
    let mut xs = vec![0.0, -0.0, f64::INFINITY, f64::NEG_INFINITY, f64::NAN];
    xs.extend([1e300, -1e300, 4.0e15, -4.0e15, 1e9, -1e9]);
    xs
}

/// A group of `f64` lanes, what the transfers' loops compute with. Each
/// operation rounds each lane exactly as the scalar operation does (no
/// fused multiply-add), so results equal scalar code bit for bit whatever
/// the width.
pub(crate) trait Lane: Copy {
    /// Lanes per group.
    const W: usize;
    /// What making a group from nothing takes: `()` for the widths every
    /// processor has, [`Avx2`](super::Avx2) for four lanes. A group made
    /// from another (a sum, a product) keeps its proof.
    type Proof: Copy;
    /// Every lane `v`.
    fn splat(proof: Self::Proof, v: f64) -> Self;
    /// Every lane zero.
    fn zero(proof: Self::Proof) -> Self;
    /// Lanes `s[i..i + W]`, unchecked.
    ///
    /// # Safety
    /// `i + W <= s.len()`.
    unsafe fn load_unchecked(proof: Self::Proof, s: &[f64], i: usize) -> Self;
    /// Writes the lanes to `s[i..i + W]`, unchecked.
    ///
    /// # Safety
    /// `i + W <= s.len()`.
    unsafe fn store_unchecked(self, s: &mut [f64], i: usize);
    /// Lanes `s[i..i + W]`.
    #[inline(always)]
    fn load(proof: Self::Proof, s: &[f64], i: usize) -> Self {
        assert!(i + Self::W <= s.len());
        // SAFETY: checked above.
        unsafe { Self::load_unchecked(proof, s, i) }
    }
    /// Writes the lanes to `s[i..i + W]`.
    #[inline(always)]
    fn store(self, s: &mut [f64], i: usize) {
        assert!(i + Self::W <= s.len());
        // SAFETY: checked above.
        unsafe { self.store_unchecked(s, i) }
    }
    /// Lane by lane `self + o`.
    fn add(self, o: Self) -> Self;
    /// Lane by lane `self * o`.
    fn mul(self, o: Self) -> Self;
    /// The stencil bases of the lanes (whole numbers held as floats, see
    /// [`Spline1D::eval_lanes`](crate::transfer::Spline1D::eval_lanes)) as
    /// storage indices: `self - lo` clamped into `0..=hi` (NaN giving 0),
    /// written to `out[k..k + W]`. Equal to the transfers' `clamp_base`
    /// less `lo` where `lo` is itself a clamped base.
    #[inline(always)]
    fn bases(self, lo: f64, hi: f64, out: &mut [u32], k: usize) {
        let mut b = [0.0; 4];
        self.store(&mut b[..Self::W], 0);
        for (o, b) in out[k..k + Self::W].iter_mut().zip(b) {
            *o = (b - lo).max(0.0).min(hi) as u32;
        }
    }
}

/// One lane: the stencils of the loops for processors without AVX2.
impl Lane for f64 {
    const W: usize = 1;
    type Proof = ();
    #[inline(always)]
    fn splat((): (), v: f64) -> f64 {
        v
    }
    #[inline(always)]
    fn zero((): ()) -> f64 {
        0.0
    }
    #[inline(always)]
    unsafe fn load_unchecked((): (), s: &[f64], i: usize) -> f64 {
        // SAFETY: the caller keeps `i` inside `s`.
        unsafe { *s.get_unchecked(i) }
    }
    #[inline(always)]
    unsafe fn store_unchecked(self, s: &mut [f64], i: usize) {
        // SAFETY: the caller keeps `i` inside `s`.
        unsafe { *s.get_unchecked_mut(i) = self }
    }
    #[inline(always)]
    fn add(self, o: f64) -> f64 {
        self + o
    }
    #[inline(always)]
    fn mul(self, o: f64) -> f64 {
        self * o
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `floor_split` agrees with `floor` (and `floor as isize`) everywhere:
    /// integers, values just beside them, negatives, the fast path's edge,
    /// huge values, infinities and NaN.
    #[test]
    fn floor_split_equals_floor() {
        let mut xs = awkward_values();
        for k in -50..50 {
            let v = k as f64 * 0.5;
            xs.extend([v, v.next_up(), v.next_down(), v + 1e-9, v - 1e-9]);
        }
        for e in [1e3, 1e9, 3.9e15, 4.1e15, 9.1e18, 9.3e18] {
            xs.extend([e, -e, e + 0.5, -e - 0.5]);
        }
        xs.extend([1e9 - 0.5, -1e9 + 0.5, 1e9, -1e9, 1e9 + 0.5, -1e9 - 0.5]);
        for x in xs {
            let (i, f) = floor_split(x);
            let want = x.floor();
            assert!(
                f == want || (f.is_nan() && want.is_nan()),
                "{x}: {f} against {want}"
            );
            let limit = FLOOR_INDEX_LIMIT;
            assert_eq!(i, want.clamp(-limit, limit) as isize, "{x}");
            // A kernel's `i - 1` cannot overflow.
            assert!(i.checked_sub(2).is_some() && i.checked_add(2).is_some());
        }
    }
}
