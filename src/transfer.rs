//! Particle ↔ grid transfers, generic over a one-dimensional interpolation
//! function and monomorphised per kernel.
//!
//! A kernel plugin hands the cycle a `Box<dyn Transfers>`: one virtual call
//! per step with whole arrays, forwarding to [`SplineTransfers<S>`], whose
//! per-particle loops are generic over the static [`Spline1D`] and inlined.
//! A user kernel implements [`Spline1D`] and returns
//! `Box::new(SplineTransfers::<MyKernel>::default())`.
//!
//! Stencils (bases and weights) are computed a block of particles at a
//! time before any field is touched, four particles at once on a processor
//! with AVX2 for a kernel that writes [`Spline1D::eval_lanes`] with the
//! operators of [`KernelLanes`]; each lane rounds as the scalar code does,
//! so every width gives the same bits.
//!
//! Determinism: deposits run over fixed chunks of [`CHUNK`] particles (a
//! number that depends on the particle count only, never on the thread
//! count); each chunk writes its own buffer covering the band of grid rows its
//! particles touch, and the buffers are summed into the output in chunk order.
//! Results are therefore bit-identical for any number of threads.

use crate::buffers::{cache_aligned, chunked, line_offset, recycle, with_reusable};
use crate::grid::{Grid, Stagger};
use rayon::prelude::*;
use std::fmt::Debug;
use std::marker::PhantomData;
use std::ops::Range;

/// Particles per deposit chunk.
pub const CHUNK: usize = 8192;
/// Particles per piece of a gather: smaller than a deposit chunk, since a
/// gather's result does not depend on it, so that two threads share a small
/// problem evenly.
const GATHER_CHUNK: usize = 2048;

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

    /// [`Self::eval`] of several grid coordinates at once (the lanes of a
    /// vector register), the base index as a whole number held as a float.
    /// The transfers call this one. By default it calls `eval` lane by
    /// lane; a kernel written with the operators of [`KernelLanes`] (and
    /// [`KernelLanes::floor_lanes`] for the floor) serves every width with
    /// one formula and the same bits on each, and its `eval` can then be
    /// `eval_lanes::<f64>`, as the B-splines do.
    #[inline(always)]
    fn eval_lanes<V: KernelLanes>(xi: V) -> (V, [V; 4], [V; 4]) {
        xi.per_lane(Self::eval)
    }
}

/// Arithmetic on one value (`f64`) or on the lanes of a vector register at
/// once: what a [`Spline1D`] and a grid coordinate need. Every operation
/// rounds each lane exactly as the scalar `f64` operation does (no fused
/// multiply-add), so a kernel gives the same bits on every width.
pub trait KernelLanes:
    Copy
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + std::ops::Neg<Output = Self>
{
    /// Every lane `v`.
    fn splat(v: f64) -> Self;
    /// The floor of every lane, exact for every value, -0 giving +0 (as
    /// [`floor_split`]; no library call).
    fn floor_lanes(self) -> Self;
    /// A scalar [`Spline1D::eval`] applied to each lane.
    fn per_lane<F: Fn(f64) -> (isize, [f64; 4], [f64; 4])>(
        self,
        f: F,
    ) -> (Self, [Self; 4], [Self; 4]);
}

impl KernelLanes for f64 {
    #[inline(always)]
    fn splat(v: f64) -> f64 {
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

/// Values that stencil code gets wrong first (zeros of both signs,
/// infinities, NaN, far outside any grid), for the tests of kernels.
#[cfg(test)]
pub(crate) fn awkward_values() -> Vec<f64> {
    let mut xs = vec![0.0, -0.0, f64::INFINITY, f64::NEG_INFINITY, f64::NAN];
    xs.extend([1e300, -1e300, 4.0e15, -4.0e15, 1e9, -1e9]);
    xs
}

/// The largest magnitude of [`floor_split`]'s integer.
pub const FLOOR_INDEX_LIMIT: f64 = 1.0e9;

/// A source term of a deposit: `values[p] * scale[p]` (scale optional).
#[derive(Debug, Clone, Copy)]
pub struct Source<'a> {
    /// The particle values.
    pub values: &'a [f64],
    /// Optional per-particle factor (e.g. mass for a specific quantity).
    pub scale: Option<&'a [f64]>,
}

impl<'a> Source<'a> {
    /// `Σ_p values[p] W_pg`.
    pub fn plain(values: &'a [f64]) -> Self {
        Source {
            values,
            scale: None,
        }
    }
    /// `Σ_p scale[p] values[p] W_pg`.
    pub fn scaled(values: &'a [f64], scale: &'a [f64]) -> Self {
        Source {
            values,
            scale: Some(scale),
        }
    }
}

/// Reusable per-chunk buffers of deposits.
#[derive(Debug, Default)]
pub struct DepositWorkspace {
    bufs: Vec<Vec<f64>>,
    bands: Vec<(usize, usize)>,
    /// The merge's list of output rows, kept empty between calls (see
    /// [`recycle`]).
    rows: Vec<&'static mut [f64]>,
    /// The merge's chunk rows grouped by output row and the groups (lists
    /// kept empty between calls), and where each group starts
    /// ([`band_rows`]).
    chunk_rows: Vec<&'static mut [f64]>,
    row_lists: Vec<&'static mut [&'static mut [f64]]>,
    row_fill: Vec<usize>,
    /// Whether a deposit began and its merge has not ended: the buffers
    /// may then hold values (they are all zero otherwise).
    dirty: bool,
}

/// The rows (`row_len` values each) of every chunk buffer's band, grouped
/// by the output row they add to, for `nys` output rows: `per_row[j]`
/// holds the rows of the chunks whose band covers row `j`, in chunk order
/// (`flat` holds them all; `fill` is a work array).
fn band_rows<'a, 'b>(
    bufs: &'a mut [Vec<f64>],
    bands: &[(usize, usize)],
    (row_len, nys): (usize, usize),
    fill: &mut Vec<usize>,
    flat: &'b mut Vec<&'a mut [f64]>,
    per_row: &mut Vec<&'b mut [&'a mut [f64]]>,
) {
    // Where each output row's group starts in `flat`.
    fill.clear();
    fill.resize(nys + 1, 0);
    for &(j0, rows) in bands {
        for f in &mut fill[j0 + 1..j0 + rows + 1] {
            *f += 1;
        }
    }
    for j in 0..nys {
        fill[j + 1] += fill[j];
    }
    flat.clear();
    flat.resize_with(fill[nys], Default::default);
    // Each chunk's rows into their groups, chunk by chunk; `fill[j]` then
    // ends as the start of group `j + 1`.
    for (buf, &(j0, rows)) in bufs.iter_mut().zip(bands) {
        let at = line_offset(buf);
        let band = &mut buf[at..at + rows * row_len];
        for (r, row) in band.chunks_exact_mut(row_len).enumerate() {
            flat[fill[j0 + r]] = row;
            fill[j0 + r] += 1;
        }
    }
    per_row.clear();
    let mut rest = &mut flat[..];
    let mut start = 0;
    for &end in &fill[..nys] {
        let (group, tail) = std::mem::take(&mut rest).split_at_mut(end - start);
        per_row.push(group);
        (rest, start) = (tail, end);
    }
}

/// Whole-array transfer operations of a kernel (object safe).
pub trait Transfers: Send + Sync + Debug {
    /// Points per axis in the stencil.
    fn support(&self) -> usize;
    /// Deposits: `out[k][g] = Σ_p source_k[p] W(x_p - x_g)` over storage points `g`
    /// (ghost layers included; the caller folds them). Overwrites `out`.
    ///
    /// # Panics
    /// Unless there is one output per source, each with one value per
    /// point of the lattice (`grid.len(stagger)`).
    fn deposit(
        &self,
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        sources: &[Source],
        out: &mut [&mut [f64]],
        ws: &mut DepositWorkspace,
    );
    /// Interpolates: `out[k][p] = Σ_g field_k[g] W(x_p - x_g)`. Ghosts must be filled.
    fn gather(
        &self,
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        fields: &[&[f64]],
        out: &mut [&mut [f64]],
    );
    /// Values of the first `out.len()` fields (an empty output is a value
    /// not asked for) and gradients of the `out_x.len()` fields from
    /// `grad_from` on, in one pass over the particles (the default calls
    /// [`Transfers::gather`] and [`Transfers::gather_gradient`]). The values
    /// and gradients equal those of the separate calls.
    #[allow(clippy::too_many_arguments)]
    fn gather_with_gradient(
        &self,
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        fields: &[&[f64]],
        out: &mut [&mut [f64]],
        grad_from: usize,
        out_x: &mut [&mut [f64]],
        out_y: &mut [&mut [f64]],
    ) {
        for (f, o) in fields.iter().zip(out.iter_mut()) {
            if !o.is_empty() {
                self.gather(grid, stagger, pos, &[f], &mut [&mut **o]);
            }
        }
        let g = &fields[grad_from..grad_from + out_x.len()];
        self.gather_gradient(grid, stagger, pos, g, out_x, out_y);
    }
    /// Gradient: `out_x[k][p] = Σ_g field_k[g] ∂W/∂x`, `out_y` likewise.
    fn gather_gradient(
        &self,
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        fields: &[&[f64]],
        out_x: &mut [&mut [f64]],
        out_y: &mut [&mut [f64]],
    );
    /// Makes `fields` ready for [`Transfers::gather_prepared`], which a
    /// caller then runs on pieces of the particles from its own parallel
    /// loop (so that it can use each piece's values while they are in
    /// cache). The default keeps plain copies.
    fn prepare(&self, grid: &Grid, stagger: Stagger, fields: &[&[f64]], out: &mut PreparedFields) {
        let _ = grid;
        out.keep_copies(stagger, fields);
    }
    /// [`Transfers::gather_with_gradient`] of prepared fields for the
    /// particles at `pos` (a piece of them, typically), on this thread.
    /// The default calls `gather_with_gradient` on the copies.
    #[allow(clippy::too_many_arguments)]
    fn gather_prepared(
        &self,
        grid: &Grid,
        fields: &PreparedFields,
        pos: (&[f64], &[f64]),
        out: &mut [&mut [f64]],
        grad_from: usize,
        out_x: &mut [&mut [f64]],
        out_y: &mut [&mut [f64]],
    ) {
        let copies = fields.copies();
        let st = fields.stagger();
        self.gather_with_gradient(grid, st, pos, &copies, out, grad_from, out_x, out_y);
    }
}

/// Transfers for any [`Spline1D`].
///
/// The loops work on the fields interleaved point by point (up to
/// eight fields per pass, padded to a whole number of lane groups), so
/// one stencil point of every field is one contiguous load, and the kernel
/// weights are computed once per particle for all the fields of a pass.
/// The lane groups are four wide where the processor has AVX2 and a pass
/// has more than two fields, two wide otherwise. Each lane does exactly the
/// arithmetic of a one-field loop, in the same order, so the results do not
/// depend on how many fields share a pass, nor on the width.
#[derive(Debug)]
pub struct SplineTransfers<S>(PhantomData<S>);

impl<S> Default for SplineTransfers<S> {
    fn default() -> Self {
        SplineTransfers(PhantomData)
    }
}

/// The storage index of a kernel's base (a whole number as a float, see
/// [`Spline1D::eval_lanes`]) clamped so that the stencil lies in `0..len`:
/// negative and NaN bases give 0, large and infinite ones `len - support`
/// (the cast saturates).
#[inline(always)]
fn clamp_base(b: f64, len: usize, support: usize) -> usize {
    (b as usize).min(len - support)
}

/// Fields of one pass; more are done in several passes.
const BATCH: usize = 8;
// `interleave` has copies for 2, 4, 6 and 8 lanes.
const _: () = assert!(BATCH == 8);

/// The loops over a piece of a gather: grid, lattice, the piece's
/// positions, interleaved fields, first differentiated lane group, outputs.
///
/// Unsafe to call: a four-lane loop needs AVX2 (see [`wide_lanes`]).
type GatherChunk = unsafe fn(&Grid, Stagger, (&[f64], &[f64]), &[f64], usize, &mut Pieces);
/// The loops over one chunk of a deposit: grid, lattice, positions,
/// sources, chunk index, the chunk's buffer and band of rows. Unsafe to
/// call, as [`GatherChunk`].
type DepositChunk = unsafe fn(
    &Grid,
    Stagger,
    (&[f64], &[f64]),
    &[Source],
    usize,
    &mut Vec<f64>,
    &mut (usize, usize),
);

/// Runs `$body` with the constant `$np`, the number of lane groups of
/// width `$w` that hold `$nq` fields (1 to [`BATCH`]). `$w` is 2 (up to four
/// groups) or 4 (up to two).
macro_rules! with_groups {
    (2, $nq:expr, $np:ident, $body:expr) => {
        match $nq.div_ceil(2) {
            1 => {
                const $np: usize = 1;
                $body
            }
            2 => {
                const $np: usize = 2;
                $body
            }
            3 => {
                const $np: usize = 3;
                $body
            }
            _ => {
                const $np: usize = 4;
                $body
            }
        }
    };
    (4, $nq:expr, $np:ident, $body:expr) => {
        match $nq.div_ceil(4) {
            1 => {
                const $np: usize = 1;
                $body
            }
            _ => {
                const $np: usize = 2;
                $body
            }
        }
    };
}

/// A group of `f64` lanes. Each operation rounds each lane exactly as the
/// scalar operation does (no fused multiply-add), so results equal scalar
/// code bit for bit whatever the width.
trait Lane: Copy {
    /// Lanes per group.
    const W: usize;
    fn splat(v: f64) -> Self;
    fn zero() -> Self;
    /// Lanes `s[i..i + W]`, unchecked.
    ///
    /// # Safety
    /// `i + W <= s.len()`.
    unsafe fn load_unchecked(s: &[f64], i: usize) -> Self;
    /// Writes the lanes to `s[i..i + W]`, unchecked.
    ///
    /// # Safety
    /// `i + W <= s.len()`.
    unsafe fn store_unchecked(self, s: &mut [f64], i: usize);
    /// Lanes `s[i..i + W]`.
    #[inline(always)]
    fn load(s: &[f64], i: usize) -> Self {
        assert!(i + Self::W <= s.len());
        // SAFETY: checked above.
        unsafe { Self::load_unchecked(s, i) }
    }
    /// Writes the lanes to `s[i..i + W]`.
    #[inline(always)]
    fn store(self, s: &mut [f64], i: usize) {
        assert!(i + Self::W <= s.len());
        // SAFETY: checked above.
        unsafe { self.store_unchecked(s, i) }
    }
    fn add(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    /// The stencil bases of the lanes (whole numbers held as floats, see
    /// [`Spline1D::eval_lanes`]) as storage indices: `self - lo` clamped
    /// into `0..=hi` (NaN giving 0), written to `out[k..k + W]`. Equal to
    /// [`clamp_base`] less `lo` where `lo` is itself a clamped base.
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
    #[inline(always)]
    fn splat(v: f64) -> f64 {
        v
    }
    #[inline(always)]
    fn zero() -> f64 {
        0.0
    }
    #[inline(always)]
    unsafe fn load_unchecked(s: &[f64], i: usize) -> f64 {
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

/// Two lanes: SSE2 on x86_64 (part of every x86_64 processor), a plain
/// pair elsewhere.
#[derive(Clone, Copy)]
struct F2(Pair);

#[cfg(target_arch = "x86_64")]
type Pair = std::arch::x86_64::__m128d;
#[cfg(not(target_arch = "x86_64"))]
type Pair = [f64; 2];

/// `Lane` for an x86_64 vector type from its intrinsics; `$why` says why
/// its instruction set is there wherever a value of the type exists. Any
/// tokens after the intrinsics' names join the impl.
#[cfg(target_arch = "x86_64")]
macro_rules! x86_lane {
    ($t:ident, $w:expr, $why:literal, $set1:ident, $zero:ident, $load:ident, $store:ident, $add:ident, $mul:ident $(, $($more:tt)*)?) => {
        impl Lane for $t {
            $($($more)*)?
            const W: usize = $w;
            #[inline(always)]
            fn splat(v: f64) -> $t {
                // SAFETY: the instruction set is there (`$why`).
                $t(unsafe { std::arch::x86_64::$set1(v) })
            }
            #[inline(always)]
            fn zero() -> $t {
                // SAFETY: the instruction set is there (`$why`).
                $t(unsafe { std::arch::x86_64::$zero() })
            }
            #[inline(always)]
            unsafe fn load_unchecked(s: &[f64], i: usize) -> $t {
                debug_assert!(i + $w <= s.len());
                // SAFETY: the caller keeps `i..i + W` inside `s`; the
                // instruction set is there (`$why`).
                $t(unsafe { std::arch::x86_64::$load(s.as_ptr().add(i)) })
            }
            #[inline(always)]
            unsafe fn store_unchecked(self, s: &mut [f64], i: usize) {
                debug_assert!(i + $w <= s.len());
                // SAFETY: the caller keeps `i..i + W` inside `s`; the
                // instruction set is there (`$why`).
                unsafe { std::arch::x86_64::$store(s.as_mut_ptr().add(i), self.0) }
            }
            #[inline(always)]
            fn add(self, o: $t) -> $t {
                // SAFETY: the instruction set is there (`$why`).
                $t(unsafe { std::arch::x86_64::$add(self.0, o.0) })
            }
            #[inline(always)]
            fn mul(self, o: $t) -> $t {
                // SAFETY: the instruction set is there (`$why`).
                $t(unsafe { std::arch::x86_64::$mul(self.0, o.0) })
            }
        }
    };
}

#[cfg(target_arch = "x86_64")]
x86_lane!(
    F2,
    2,
    "SSE2 is part of every x86_64 processor",
    _mm_set1_pd,
    _mm_setzero_pd,
    _mm_loadu_pd,
    _mm_storeu_pd,
    _mm_add_pd,
    _mm_mul_pd
);

#[cfg(not(target_arch = "x86_64"))]
impl Lane for F2 {
    const W: usize = 2;
    #[inline(always)]
    fn splat(v: f64) -> F2 {
        F2([v, v])
    }
    #[inline(always)]
    fn zero() -> F2 {
        F2([0.0, 0.0])
    }
    #[inline(always)]
    unsafe fn load_unchecked(s: &[f64], i: usize) -> F2 {
        F2([s[i], s[i + 1]])
    }
    #[inline(always)]
    unsafe fn store_unchecked(self, s: &mut [f64], i: usize) {
        s[i] = self.0[0];
        s[i + 1] = self.0[1];
    }
    #[inline(always)]
    fn add(self, o: F2) -> F2 {
        F2([self.0[0] + o.0[0], self.0[1] + o.0[1]])
    }
    #[inline(always)]
    fn mul(self, o: F2) -> F2 {
        F2([self.0[0] * o.0[0], self.0[1] * o.0[1]])
    }
}

/// Four lanes (AVX). Values of this type exist only inside the
/// `#[target_feature(enable = "avx2")]` functions of this module, which run
/// only after [`wide_lanes`] found AVX2 on the processor: that is what makes
/// the intrinsic calls below sound.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct F4(std::arch::x86_64::__m256d);

#[cfg(target_arch = "x86_64")]
x86_lane!(
    F4,
    4,
    "F4 exists only where AVX2 was found",
    _mm256_set1_pd,
    _mm256_setzero_pd,
    _mm256_loadu_pd,
    _mm256_storeu_pd,
    _mm256_add_pd,
    _mm256_mul_pd,
    #[inline(always)]
    fn bases(self, lo: f64, hi: f64, out: &mut [u32], k: usize) {
        assert!(k + 4 <= out.len());
        // SAFETY: F4 exists only where AVX2 was found; `k..k + 4` is in
        // `out` (checked above). `max(v, 0)` gives its second operand, 0,
        // where `v` is NaN; the clamped values convert exactly.
        unsafe {
            use std::arch::x86_64::*;
            let v = _mm256_sub_pd(self.0, _mm256_set1_pd(lo));
            let v = _mm256_min_pd(_mm256_max_pd(v, _mm256_setzero_pd()), _mm256_set1_pd(hi));
            let i = _mm256_cvttpd_epi32(v);
            _mm_storeu_si128(out.as_mut_ptr().add(k).cast::<__m128i>(), i);
        }
    }
);

/// The operators of [`KernelLanes`] for [`F4`], sound for the reason given
/// there.
#[cfg(target_arch = "x86_64")]
macro_rules! f4_op {
    ($tr:ident, $f:ident, $op:ident) => {
        impl std::ops::$tr for F4 {
            type Output = F4;
            #[inline(always)]
            fn $f(self, o: F4) -> F4 {
                // SAFETY: F4 exists only where AVX2 was found.
                F4(unsafe { std::arch::x86_64::$op(self.0, o.0) })
            }
        }
    };
}
#[cfg(target_arch = "x86_64")]
f4_op!(Add, add, _mm256_add_pd);
#[cfg(target_arch = "x86_64")]
f4_op!(Sub, sub, _mm256_sub_pd);
#[cfg(target_arch = "x86_64")]
f4_op!(Mul, mul, _mm256_mul_pd);
#[cfg(target_arch = "x86_64")]
f4_op!(Div, div, _mm256_div_pd);

#[cfg(target_arch = "x86_64")]
impl std::ops::Neg for F4 {
    type Output = F4;
    #[inline(always)]
    fn neg(self) -> F4 {
        // SAFETY: F4 exists only where AVX2 was found. Flipping the sign
        // bit is what scalar negation does, zeros and NaN included.
        F4(unsafe {
            use std::arch::x86_64::*;
            _mm256_xor_pd(self.0, _mm256_set1_pd(-0.0))
        })
    }
}

#[cfg(target_arch = "x86_64")]
impl KernelLanes for F4 {
    #[inline(always)]
    fn splat(v: f64) -> F4 {
        <F4 as Lane>::splat(v)
    }
    #[inline(always)]
    fn floor_lanes(self) -> F4 {
        // SAFETY: F4 exists only where AVX2 was found. Adding +0 turns a
        // -0 floor into +0 and leaves every other value as it is.
        F4(unsafe {
            use std::arch::x86_64::*;
            _mm256_add_pd(_mm256_floor_pd(self.0), _mm256_setzero_pd())
        })
    }
    #[inline(always)]
    fn per_lane<F: Fn(f64) -> (isize, [f64; 4], [f64; 4])>(self, f: F) -> (F4, [F4; 4], [F4; 4]) {
        let mut x = [0.0; 4];
        self.store(&mut x, 0);
        let (mut b, mut w, mut dw) = ([0.0; 4], [[0.0; 4]; 4], [[0.0; 4]; 4]);
        for (m, &x) in x.iter().enumerate() {
            let (bm, wm, dwm) = f(x);
            b[m] = bm as f64;
            for p in 0..4 {
                (w[p][m], dw[p][m]) = (wm[p], dwm[p]);
            }
        }
        let load = |v: &[f64; 4]| <F4 as Lane>::load(v, 0);
        (load(&b), w.each_ref().map(load), dw.each_ref().map(load))
    }
}

/// Set by the unit tests to run the two-lane loops on a processor with AVX.
#[cfg(test)]
static NARROW_ONLY: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether the loops compiled for AVX2 are to run: the processor has it
/// ([`avx2_found`]) and the unit tests have not asked for the portable
/// loops. Four-lane stencils then always, four field lanes where
/// [`wide_lanes`] says so. The results are the same bits either way.
#[inline]
fn avx2() -> bool {
    #[cfg(test)]
    if NARROW_ONLY.load(std::sync::atomic::Ordering::Relaxed) {
        return false;
    }
    avx2_found()
}

/// Whether the processor has AVX2 (asked once; the answer is cached).
#[inline]
pub(crate) fn avx2_found() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether a pass of `nq` fields runs four field lanes at a time: more
/// than two fields, and [`avx2`].
#[inline]
fn wide_lanes(nq: usize) -> bool {
    nq > 2 && avx2()
}

thread_local! {
    /// This thread's reusable copy of the interleaved fields of a gather.
    static PREPARED: std::cell::RefCell<PreparedFields> = std::cell::RefCell::new(PreparedFields::default());
    /// This thread's lists of a gather's output pieces (values, x and y
    /// derivatives), kept empty between calls (see [`recycle`]).
    static OUTPUT_PIECES: std::cell::RefCell<[Vec<&'static mut [f64]>; 3]> =
        std::cell::RefCell::new(Default::default());
}

/// Grid fields made ready once for many gathers by
/// [`Transfers::prepare`], then read by [`Transfers::gather_prepared`]
/// from the caller's own loop over pieces of the particles. Reused from
/// step to step, it allocates only when the fields grow.
#[derive(Debug, Default)]
pub struct PreparedFields {
    stagger: Option<Stagger>,
    fields: usize,
    layout: Layout,
    /// The fields interleaved, [`BATCH`] per buffer ([`SplineTransfers`]).
    batches: Vec<Interleaved>,
    /// Plain copies (the trait's default implementation).
    copies: Vec<Vec<f64>>,
}

/// What a [`PreparedFields`] holds.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
enum Layout {
    /// Nothing prepared yet.
    #[default]
    None,
    /// Interleaved batches ([`SplineTransfers::prepare`]).
    Interleaved,
    /// Plain copies ([`PreparedFields::keep_copies`]).
    Copies,
}

/// One batch of interleaved fields.
#[derive(Debug, Default)]
struct Interleaved {
    buf: Vec<f64>,
    /// Values in use, `buf[at..at + len]` (`at` the first cache line).
    at: usize,
    len: usize,
    /// Fields, lanes per group, groups.
    nq: usize,
    w: usize,
    np: usize,
}

impl PreparedFields {
    /// The lattice of the prepared fields (panics before any preparation).
    pub fn stagger(&self) -> Stagger {
        self.stagger
            .expect("gathering prepared fields needs Transfers::prepare first")
    }

    /// How many fields are prepared.
    pub fn len(&self) -> usize {
        self.fields
    }

    /// Whether no field is prepared.
    pub fn is_empty(&self) -> bool {
        self.fields == 0
    }

    /// Keeps plain copies of `fields`: what [`Transfers::prepare`] does by
    /// default, for a kernel with only the required methods (see
    /// [`PreparedFields::copies`]).
    pub fn keep_copies(&mut self, stagger: Stagger, fields: &[&[f64]]) {
        self.stagger = Some(stagger);
        self.fields = fields.len();
        self.layout = Layout::Copies;
        self.batches.clear();
        self.copies.resize_with(fields.len(), Vec::new);
        for (c, f) in self.copies.iter_mut().zip(fields) {
            c.clear();
            c.extend_from_slice(f);
        }
    }

    /// The copies kept by [`PreparedFields::keep_copies`] (panics on
    /// fields prepared otherwise: interleaved by [`SplineTransfers`], read by
    /// a kernel that does not know that layout).
    pub fn copies(&self) -> Vec<&[f64]> {
        match self.layout {
            Layout::Copies => {}
            Layout::None => panic!("gathering prepared fields needs Transfers::prepare first"),
            Layout::Interleaved => panic!(
                "fields interleaved by SplineTransfers::prepare are gathered by SplineTransfers::gather_prepared, not by a kernel with the default gather_prepared"
            ),
        }
        self.copies.iter().map(|c| c.as_slice()).collect()
    }
}

/// Grid points per block of the interleaving loop.
const POINTS: usize = 4096;

/// Copies `fields` (at most [`BATCH`], all of one length) into `il`, `l`
/// values per grid point; lanes past the fields are zero.
/// Returns the copy, which starts on a cache line.
fn interleave<'a>(fields: &[&[f64]], l: usize, il: &'a mut Vec<f64>) -> &'a [f64] {
    let len = fields[0].len();
    // Every value of the window is written below.
    let il = cache_aligned(il, len * l);
    il.par_chunks_mut(l * POINTS)
        .enumerate()
        .for_each(|(c, block)| {
            let points = c * POINTS..c * POINTS + block.len() / l;
            match l {
                2 => interleave_block::<2>(fields, points, block),
                4 => interleave_block::<4>(fields, points, block),
                6 => interleave_block::<6>(fields, points, block),
                8 => interleave_block::<8>(fields, points, block),
                _ => unreachable!("lane groups of two or four, at most BATCH (8) lanes"),
            }
        });
    il
}

/// One block of [`interleave`]: point by point, so that each cache line
/// of the copy is written whole, at once (a field at a time, every line
/// was visited once per field, from the second level of cache).
#[inline(always)]
fn interleave_block<const L: usize>(fields: &[&[f64]], points: Range<usize>, block: &mut [f64]) {
    debug_assert!(fields.len() <= L, "at most one field per lane");
    let mut cols = [&[][..]; L];
    for (c, f) in cols.iter_mut().zip(fields) {
        *c = &f[points.clone()];
    }
    let nq = fields.len();
    for (p, point) in block.chunks_exact_mut(L).enumerate() {
        for q in 0..L {
            point[q] = if q < nq { cols[q][p] } else { 0.0 };
        }
    }
}

/// The outputs of one batch for a piece of the particles: values of the
/// first `vals.len()` fields of the batch, x and y derivatives of the
/// `gx.len()` from field `g0` on.
struct Pieces<'a, 'v, 'x, 'y> {
    len: usize,
    vals: &'a mut [&'v mut [f64]],
    g0: usize,
    gx: &'a mut [&'x mut [f64]],
    gy: &'a mut [&'y mut [f64]],
}

/// Splits off and returns the first `k` outputs (or all there are).
fn take_front<'a, 'b>(o: &mut &'a mut [&'b mut [f64]], k: usize) -> &'a mut [&'b mut [f64]] {
    let k = k.min(o.len());
    let (head, tail) = std::mem::take(o).split_at_mut(k);
    *o = tail;
    head
}

/// Particles whose stencils are computed together, before any field is
/// touched: the weights of a block are independent of each other, so the
/// processor overlaps their computation, and the field loops that follow
/// start from weights already in the first-level cache.
const BLOCK: usize = 64;

/// The stencils of up to [`BLOCK`] particles: base storage index per axis,
/// weights and derivatives, point by point (`wx[a][k]` is particle `k`'s
/// weight of its point `a`), so that [`Self::fill`] stores a vector of
/// particles at once.
struct Stencils {
    i0: [u32; BLOCK],
    j0: [u32; BLOCK],
    wx: [[f64; BLOCK]; 4],
    wy: [[f64; BLOCK]; 4],
    dwx: [[f64; BLOCK]; 4],
    dwy: [[f64; BLOCK]; 4],
}

impl Stencils {
    /// On the stack (about 9 kB): no allocation per chunk.
    fn new() -> Stencils {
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
    /// `V::W` particles at a time, the derivatives only when `DERIV`; row
    /// bases relative to `jmin` and at most `jspan`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn fill<S: Spline1D, V: Lane + KernelLanes, const DERIV: bool>(
        &mut self,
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
                (V::load(xs, k), V::load(ys, k))
            } else {
                // The block's last few particles; the lanes past them hold
                // zeros, whose stencils are not read.
                let (mut tx, mut ty) = ([0.0; 4], [0.0; 4]);
                tx[..len - k].copy_from_slice(&xs[k..]);
                ty[..len - k].copy_from_slice(&ys[k..]);
                (V::load(&tx, 0), V::load(&ty, 0))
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

// The stencil loops index several arrays by the same constant-bound
// counter; the compiler unrolls them.
#[allow(clippy::needless_range_loop)]
impl<S: Spline1D> SplineTransfers<S> {
    /// [`Self::gather_chunk`] compiled for AVX2, with four-lane stencils
    /// and field lanes `L`.
    ///
    /// # Safety
    /// The processor has AVX2 ([`avx2`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn gather_chunk_avx<L: Lane, const NP: usize, const GP: usize>(
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        il: &[f64],
        gq: usize,
        out: &mut Pieces,
    ) {
        Self::gather_chunk::<L, F4, NP, GP>(grid, stagger, pos, il, gq, out)
    }

    /// The chunk loops of a gather of `NP` groups of `w` field lanes: the
    /// values only, with the derivatives of one group, or of all. Four
    /// field lanes (interleaved by [`Transfers::prepare`] only where
    /// [`wide_lanes`] said so) and two on a processor with AVX2 run the
    /// loops compiled for it; two elsewhere, the portable ones.
    fn gather_chunks<const NP: usize>(w: usize) -> [GatherChunk; 3] {
        #[cfg(target_arch = "x86_64")]
        {
            fn avx<S: Spline1D, L: Lane, const NP: usize>() -> [GatherChunk; 3] {
                [
                    SplineTransfers::<S>::gather_chunk_avx::<L, NP, 0>,
                    SplineTransfers::<S>::gather_chunk_avx::<L, NP, 1>,
                    SplineTransfers::<S>::gather_chunk_avx::<L, NP, NP>,
                ]
            }
            if w == 4 {
                // Four-lane batches exist only where AVX2 was found (the
                // test switch `NARROW_ONLY` may have been set since).
                assert!(avx2_found(), "four-lane fields on a processor without AVX2");
                return avx::<S, F4, NP>();
            }
            if avx2() {
                return avx::<S, F2, NP>();
            }
        }
        assert_eq!(w, 2, "two or four field lanes");
        [
            Self::gather_chunk::<F2, f64, NP, 0>,
            Self::gather_chunk::<F2, f64, NP, 1>,
            Self::gather_chunk::<F2, f64, NP, NP>,
        ]
    }

    /// One batch of [`Transfers::gather_prepared`] for the particles at
    /// `pos`: values of every lane group, and derivatives of the `GP` groups
    /// from group `gq` on, with stencils `V::W` particles at a time. The
    /// caller has checked that `il` covers the grid.
    #[inline(always)]
    fn gather_chunk<L: Lane, V: Lane + KernelLanes, const NP: usize, const GP: usize>(
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        il: &[f64],
        gq: usize,
        out: &mut Pieces,
    ) {
        let dims = grid.dims(stagger);
        let (nxs, nys) = dims;
        let (idx, idy) = (1.0 / grid.x.d, 1.0 / grid.y.d);
        let (w, l) = (L::W, L::W * NP);
        debug_assert!(gq + GP <= NP);
        let gq = gq.min(NP - GP);
        let mut st = Stencils::new();
        // A block's results, interleaved as the fields are, written out
        // field by field after the block (one plain copy loop per output
        // instead of a walk over every output per particle).
        let mut vb = [0.0; BLOCK * BATCH];
        let mut xb = [0.0; BLOCK * BATCH];
        let mut yb = [0.0; BLOCK * BATCH];
        for block in (0..out.len).step_by(BLOCK) {
            let bl = BLOCK.min(out.len - block);
            if GP > 0 {
                st.fill::<S, V, true>(grid, stagger, pos, block, bl, dims, (0, nys - S::SUPPORT));
            } else {
                st.fill::<S, V, false>(grid, stagger, pos, block, bl, dims, (0, nys - S::SUPPORT));
            }
            for k in 0..bl {
                let at0 = (st.j0[k] as usize * nxs + st.i0[k] as usize) * l;
                // Values: Σ_b wy (Σ_a wx f); derivatives: Σ_b wy (Σ_a dwx f)
                // and Σ_b dwy (Σ_a wx f).
                let mut acc = [L::zero(); NP];
                let mut sx = [L::zero(); GP];
                let mut sy = [L::zero(); GP];
                for b in 0..S::SUPPORT {
                    let at = at0 + b * nxs * l;
                    let mut r = [L::zero(); NP];
                    let mut rx = [L::zero(); GP];
                    for a in 0..S::SUPPORT {
                        let wa = L::splat(st.wx[a][k]);
                        for q in 0..NP {
                            // SAFETY: in the grid (checked by the caller).
                            let f = unsafe { L::load_unchecked(il, at + a * l + w * q) };
                            r[q] = r[q].add(wa.mul(f));
                        }
                        let dw = L::splat(st.dwx[a][k]);
                        for t in 0..GP {
                            // SAFETY: as above; gq + t < NP.
                            let f = unsafe { L::load_unchecked(il, at + a * l + w * (gq + t)) };
                            rx[t] = rx[t].add(dw.mul(f));
                        }
                    }
                    let wb = L::splat(st.wy[b][k]);
                    for q in 0..NP {
                        acc[q] = acc[q].add(wb.mul(r[q]));
                    }
                    let dw = L::splat(st.dwy[b][k]);
                    for t in 0..GP {
                        sx[t] = sx[t].add(wb.mul(rx[t]));
                        sy[t] = sy[t].add(dw.mul(r[gq + t]));
                    }
                }
                for q in 0..NP {
                    acc[q].store(&mut vb, k * l + w * q);
                }
                for t in 0..GP {
                    sx[t].store(&mut xb, (k * GP + t) * w);
                    sy[t].store(&mut yb, (k * GP + t) * w);
                }
            }
            for (q, o) in out.vals.iter_mut().enumerate() {
                // An empty output is a value not asked for.
                if let Some(o) = o.get_mut(block..block + bl) {
                    for (k, o) in o.iter_mut().enumerate() {
                        *o = vb[k * l + q];
                    }
                }
            }
            if GP > 0 {
                let g0 = out.g0;
                for (q, (ox, oy)) in out.gx.iter_mut().zip(out.gy.iter_mut()).enumerate() {
                    // The lane of field g0 + q among the GP differentiated groups.
                    let lane = g0 + q - w * gq;
                    let (ox, oy) = (&mut ox[block..block + bl], &mut oy[block..block + bl]);
                    for (k, (ox, oy)) in ox.iter_mut().zip(oy.iter_mut()).enumerate() {
                        *ox = xb[k * w * GP + lane] * idx;
                        *oy = yb[k * w * GP + lane] * idy;
                    }
                }
            }
        }
    }

    /// Deposits at most [`BATCH`] sources into per-chunk interleaved
    /// buffers (`l` values per grid point) over the band of rows each chunk
    /// touches, each chunk with `run`.
    fn deposit_batch(
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        sources: &[Source],
        ws: &mut DepositWorkspace,
        run: DepositChunk,
    ) {
        let n = pos.0.len();
        let (nxs, nys) = grid.dims(stagger);
        let nchunks = n.div_ceil(CHUNK);
        // (Bases are stored as 32-bit indices; see `Lane::bases`.)
        assert!(nxs >= S::SUPPORT && nys >= S::SUPPORT && nxs.max(nys) <= i32::MAX as usize);
        ws.bufs[..nchunks]
            .par_iter_mut()
            .zip(ws.bands[..nchunks].par_iter_mut())
            .enumerate()
            .for_each(|(c, (buf, band))| {
                // SAFETY: the caller hands a loop compiled for AVX2 only
                // where `avx2` found it.
                unsafe { run(grid, stagger, pos, sources, c, buf, band) }
            });
    }

    /// One chunk of [`Self::deposit_batch`], `L::W · NP` lanes per grid
    /// point, with stencils `V::W` particles at a time.
    #[inline(always)]
    fn deposit_chunk<L: Lane, V: Lane + KernelLanes, const NP: usize>(
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        sources: &[Source],
        c: usize,
        buf: &mut Vec<f64>,
        band: &mut (usize, usize),
    ) {
        let n = pos.0.len();
        let dims = grid.dims(stagger);
        let (nxs, nys) = dims;
        let l = L::W * NP;
        let ay = &grid.y;
        let range = c * CHUNK..n.min((c + 1) * CHUNK);
        // The band of rows: a clamped base never decreases with y,
        // so the lowest and highest y give the first and last row
        // (NaN positions are left out here and clamped into the band
        // by `fill`).
        let (ylo, yhi) = pos.1[range.clone()]
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        let base = |v: f64| clamp_base(S::eval_lanes(ay.coord(v, stagger)).0, nys, S::SUPPORT);
        let jmin = base(ylo);
        let jmax = base(yhi).max(jmin);
        let rows = jmax + S::SUPPORT - jmin;
        let len = rows.checked_mul(nxs).and_then(|r| r.checked_mul(l));
        // A slice, so that its address is not reloaded after every store.
        // (All zero: see `DepositWorkspace::dirty`.)
        let buf = cache_aligned(buf, len.expect("a deposit band that fits in memory"));
        let mut st = Stencils::new();
        // The block's source values, interleaved (lanes past the
        // sources stay zero).
        let mut vals = [0.0; BLOCK * BATCH];
        for start in range.clone().step_by(BLOCK) {
            let bl = BLOCK.min(range.end - start);
            st.fill::<S, V, false>(grid, stagger, pos, start, bl, dims, (jmin, jmax - jmin));
            let block = start..start + bl;
            for (q, src) in sources.iter().enumerate() {
                let v = &src.values[block.clone()];
                match src.scale {
                    Some(s) => {
                        for (k, (v, s)) in v.iter().zip(&s[block.clone()]).enumerate() {
                            vals[k * l + q] = v * s;
                        }
                    }
                    None => {
                        for (k, v) in v.iter().enumerate() {
                            vals[k * l + q] = *v;
                        }
                    }
                }
            }
            for k in 0..bl {
                let at0 = (st.j0[k] as usize * nxs + st.i0[k] as usize) * l;
                let val: [L; NP] = std::array::from_fn(|q| L::load(&vals, k * l + L::W * q));
                for b in 0..S::SUPPORT {
                    let wyb = L::splat(st.wy[b][k]);
                    let wv: [L; NP] = std::array::from_fn(|q| wyb.mul(val[q]));
                    let at = at0 + b * nxs * l;
                    for a in 0..S::SUPPORT {
                        let w = L::splat(st.wx[a][k]);
                        for q in 0..NP {
                            let i = at + a * l + L::W * q;
                            // SAFETY: rows j0..j0 + SUPPORT and columns
                            // i0..i0 + SUPPORT lie in the band's buffer.
                            unsafe {
                                let sum = L::load_unchecked(buf, i).add(w.mul(wv[q]));
                                sum.store_unchecked(buf, i);
                            }
                        }
                    }
                }
            }
        }
        *band = (jmin, rows);
    }

    /// [`Self::deposit_chunk`] compiled for AVX2, with four-lane stencils
    /// and field lanes `L`.
    ///
    /// # Safety
    /// The processor has AVX2 ([`avx2`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn deposit_chunk_avx<L: Lane, const NP: usize>(
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        sources: &[Source],
        c: usize,
        buf: &mut Vec<f64>,
        band: &mut (usize, usize),
    ) {
        Self::deposit_chunk::<L, F4, NP>(grid, stagger, pos, sources, c, buf, band)
    }
}

impl<S: Spline1D> Transfers for SplineTransfers<S> {
    fn support(&self) -> usize {
        S::SUPPORT
    }

    fn deposit(
        &self,
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        sources: &[Source],
        out: &mut [&mut [f64]],
        ws: &mut DepositWorkspace,
    ) {
        let n = pos.0.len();
        let nxs = grid.dims(stagger).0;
        let nchunks = n.div_ceil(CHUNK);
        if ws.bufs.len() < nchunks {
            ws.bufs.resize_with(nchunks, Vec::new);
            ws.bands.resize(nchunks, (0, 0));
        }
        assert_eq!(sources.len(), out.len(), "one output per deposit source");
        assert!(
            out.iter().all(|o| o.len() == grid.len(stagger)),
            "every output holds one value per {stagger:?} point of the grid"
        );
        // The chunk buffers are all zero between deposits (the merge zeroes
        // what it reads); after a deposit that stopped half way, they are
        // zeroed here.
        if ws.dirty {
            for b in &mut ws.bufs {
                b.fill(0.0);
            }
        }
        ws.dirty = true;
        for (sources, out) in sources.chunks(BATCH).zip(out.chunks_mut(BATCH)) {
            let nq = sources.len();
            // Four field lanes and four-lane stencils on a processor with
            // AVX2 (two field lanes for two fields or one), two and one
            // elsewhere.
            let l = match (wide_lanes(nq), avx2()) {
                #[cfg(target_arch = "x86_64")]
                (true, _) => with_groups!(4, nq, NP, {
                    let run = Self::deposit_chunk_avx::<F4, NP>;
                    Self::deposit_batch(grid, stagger, pos, sources, ws, run);
                    4 * NP
                }),
                (_, avx) => with_groups!(2, nq, NP, {
                    #[cfg(target_arch = "x86_64")]
                    let run: DepositChunk = if avx {
                        Self::deposit_chunk_avx::<F2, NP>
                    } else {
                        Self::deposit_chunk::<F2, f64, NP>
                    };
                    #[cfg(not(target_arch = "x86_64"))]
                    let run: DepositChunk = {
                        let _ = avx;
                        Self::deposit_chunk::<F2, f64, NP>
                    };
                    Self::deposit_batch(grid, stagger, pos, sources, ws, run);
                    2 * NP
                }),
            };
            // Each output point sums the chunk buffers in chunk order, row
            // by row, every output of the batch in one pass over the
            // buffers (the rows of all outputs, row-major: `nq` per row).
            // Each output row's task owns the chunk rows it adds (in chunk
            // order) and zeroes them once added, while they are in cache.
            let nys = grid.dims(stagger).1;
            let mut out_rows: Vec<&mut [f64]> = recycle(std::mem::take(&mut ws.rows));
            out_rows.resize_with(nq * nys, Default::default);
            for (q, o) in out.iter_mut().enumerate() {
                for (j, row) in o.chunks_mut(nxs).enumerate() {
                    out_rows[j * nq + q] = row;
                }
            }
            let (mut flat, mut per_row) = (
                recycle(std::mem::take(&mut ws.chunk_rows)),
                recycle(std::mem::take(&mut ws.row_lists)),
            );
            band_rows(
                &mut ws.bufs[..nchunks],
                &ws.bands[..nchunks],
                (nxs * l, nys),
                &mut ws.row_fill,
                &mut flat,
                &mut per_row,
            );
            out_rows
                .par_chunks_mut(nq)
                .zip(per_row.par_iter_mut())
                .for_each(|(out, srcs)| {
                    for o in out.iter_mut() {
                        o.fill(0.0);
                    }
                    for src in srcs.iter_mut() {
                        for (q, o) in out.iter_mut().enumerate() {
                            for (d, s) in o.iter_mut().zip(src.chunks_exact(l)) {
                                *d += s[q];
                            }
                        }
                        src.fill(0.0);
                    }
                });
            ws.row_lists = recycle(per_row);
            ws.chunk_rows = recycle(flat);
            ws.rows = recycle(out_rows);
        }
        ws.dirty = false;
    }

    fn gather(
        &self,
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        fields: &[&[f64]],
        out: &mut [&mut [f64]],
    ) {
        self.gather_with_gradient(grid, stagger, pos, fields, out, 0, &mut [], &mut []);
    }

    fn gather_gradient(
        &self,
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        fields: &[&[f64]],
        out_x: &mut [&mut [f64]],
        out_y: &mut [&mut [f64]],
    ) {
        self.gather_with_gradient(grid, stagger, pos, fields, &mut [], 0, out_x, out_y);
    }

    fn gather_with_gradient(
        &self,
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        fields: &[&[f64]],
        out: &mut [&mut [f64]],
        grad_from: usize,
        out_x: &mut [&mut [f64]],
        out_y: &mut [&mut [f64]],
    ) {
        let n = pos.0.len();
        assert!(out.len() <= fields.len() && grad_from + out_x.len() <= fields.len());
        assert_eq!(
            out_x.len(),
            out_y.len(),
            "one y derivative per x derivative"
        );
        if n == 0 {
            return;
        }
        let (nv, ng) = (out.len(), out_x.len());
        with_reusable(&PREPARED, |prep| {
            with_reusable(&OUTPUT_PIECES, |lists| {
                self.prepare(grid, stagger, fields, prep);
                // Pieces of the particles in parallel, each with its pieces
                // of the outputs.
                let [mut v, mut x, mut y] = std::mem::take(lists).map(recycle);
                let sv = chunked(out, n, GATHER_CHUNK, &mut v);
                let sg = chunked(out_x, n, GATHER_CHUNK, &mut x);
                chunked(out_y, n, GATHER_CHUNK, &mut y);
                v.par_chunks_mut(sv)
                    .zip(x.par_chunks_mut(sg))
                    .zip(y.par_chunks_mut(sg))
                    .enumerate()
                    .for_each(|(c, ((v, x), y))| {
                        let r = c * GATHER_CHUNK..n.min((c + 1) * GATHER_CHUNK);
                        let pos = (&pos.0[r.clone()], &pos.1[r]);
                        let (v, x, y) = (&mut v[..nv], &mut x[..ng], &mut y[..ng]);
                        self.gather_prepared(grid, prep, pos, v, grad_from, x, y);
                    });
                *lists = [v, x, y].map(recycle);
            })
        });
    }

    fn prepare(&self, grid: &Grid, stagger: Stagger, fields: &[&[f64]], out: &mut PreparedFields) {
        let len = grid.len(stagger);
        assert!(
            fields.iter().all(|f| f.len() == len),
            "every field holds one value per {stagger:?} point of the grid"
        );
        out.stagger = Some(stagger);
        out.fields = fields.len();
        out.layout = Layout::Interleaved;
        out.copies.clear();
        let nb = fields.len().div_ceil(BATCH);
        out.batches.resize_with(nb, Interleaved::default);
        for (batch, fields) in out.batches.iter_mut().zip(fields.chunks(BATCH)) {
            let nq = fields.len();
            let w = if wide_lanes(nq) { 4 } else { 2 };
            let np = nq.div_ceil(w);
            batch.len = interleave(fields, w * np, &mut batch.buf).len();
            batch.at = line_offset(&batch.buf);
            (batch.nq, batch.w, batch.np) = (nq, w, np);
        }
    }

    fn gather_prepared(
        &self,
        grid: &Grid,
        fields: &PreparedFields,
        pos: (&[f64], &[f64]),
        out: &mut [&mut [f64]],
        grad_from: usize,
        out_x: &mut [&mut [f64]],
        out_y: &mut [&mut [f64]],
    ) {
        let n = pos.0.len();
        let (nv, ng) = (out.len(), out_x.len());
        assert!(
            nv <= fields.len() && grad_from + ng <= fields.len(),
            "outputs for prepared fields that exist"
        );
        assert_eq!(ng, out_y.len(), "one y derivative per x derivative");
        if fields.layout != Layout::Interleaved {
            // Plain copies (prepared by the trait's default).
            let copies = fields.copies();
            let st = fields.stagger();
            return self.gather_with_gradient(grid, st, pos, &copies, out, grad_from, out_x, out_y);
        }
        let stagger = fields.stagger();
        let (nxs, nys) = grid.dims(stagger);
        // Batches of fields; each takes the outputs that fall in it.
        let mut rest = (out, out_x, out_y);
        for (b, batch) in fields.batches.iter().enumerate() {
            let (lo, hi) = (b * BATCH, b * BATCH + batch.nq);
            let vals = take_front(&mut rest.0, nv.min(hi).saturating_sub(lo));
            let (g_lo, g_hi) = (grad_from.max(lo), (grad_from + ng).min(hi));
            let k = g_hi.saturating_sub(g_lo);
            let (gx, gy) = (take_front(&mut rest.1, k), take_front(&mut rest.2, k));
            if vals.is_empty() && gx.is_empty() {
                continue;
            }
            let (w, np) = (batch.w, batch.np);
            debug_assert!(batch.nq <= BATCH && batch.np == batch.nq.div_ceil(w));
            let il = &batch.buf[batch.at..batch.at + batch.len];
            // Every stencil point of a clamped base lies inside the grid, so
            // the unchecked loads of `gather_chunk` stay in `il`.
            let points = nxs.checked_mul(nys).and_then(|p| p.checked_mul(w * np));
            assert!(
                points.is_some_and(|p| il.len() >= p)
                    && nxs >= S::SUPPORT
                    && nys >= S::SUPPORT
                    && nxs.max(nys) <= i32::MAX as usize,
                "fields prepared on this grid"
            );
            assert!(
                vals.iter().all(|o| o.is_empty() || o.len() >= n),
                "a value output (or an empty one) per particle"
            );
            assert!(
                gx.iter().chain(gy.iter()).all(|o| o.len() >= n),
                "a derivative output per particle"
            );
            let g0 = g_lo.saturating_sub(lo);
            let mut out = Pieces {
                len: n,
                vals,
                g0,
                gx,
                gy,
            };
            let run = match w {
                4 => with_groups!(4, batch.nq, NP, Self::gather_chunks::<NP>(w)),
                _ => with_groups!(2, batch.nq, NP, Self::gather_chunks::<NP>(w)),
            };
            // Derivatives for the lane groups that hold the gradient fields
            // only: none, one group (a velocity), or all.
            let (first, last) = (g0 / w, (g0 + k.max(1) - 1) / w);
            // SAFETY: `gather_chunks` hands loops compiled for AVX2 only
            // where `avx2` found it (four-lane batches come from `prepare`
            // only where `wide_lanes` did).
            unsafe {
                match (k, last - first) {
                    (0, _) => run[0](grid, stagger, pos, il, 0, &mut out),
                    (_, 0) => run[1](grid, stagger, pos, il, first, &mut out),
                    _ => run[2](grid, stagger, pos, il, 0, &mut out),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Axis, Boundary};
    use crate::plugins::kernel::{Cubic, Linear, Quadratic};

    /// The transfers written plainly, one field and one particle at a time,
    /// with the arithmetic in the order the fast loops promise.
    struct Plain<'a, S: Spline1D>(&'a Grid, Stagger, PhantomData<S>);

    impl<S: Spline1D> Plain<'_, S> {
        fn stencil(&self, x: f64, y: f64) -> (usize, usize, [[f64; 4]; 4]) {
            let (nxs, nys) = self.0.dims(self.1);
            let (bx, wx, dwx) = S::eval(self.0.x.coord(x, self.1));
            let (by, wy, dwy) = S::eval(self.0.y.coord(y, self.1));
            let i0 = clamp_base(bx as f64, nxs, S::SUPPORT);
            let j0 = clamp_base(by as f64, nys, S::SUPPORT);
            (i0, j0, [wx, wy, dwx, dwy])
        }
        fn deposit(&self, x: &[f64], y: &[f64], vals: &[f64]) -> Vec<f64> {
            let (nxs, nys) = self.0.dims(self.1);
            let mut chunks = Vec::new();
            for c in 0..x.len().div_ceil(CHUNK) {
                let mut buf = vec![0.0; nxs * nys];
                for p in c * CHUNK..x.len().min((c + 1) * CHUNK) {
                    let (i0, j0, [wx, wy, ..]) = self.stencil(x[p], y[p]);
                    for b in 0..S::SUPPORT {
                        let wyv = wy[b] * vals[p];
                        for a in 0..S::SUPPORT {
                            buf[(j0 + b) * nxs + i0 + a] += wx[a] * wyv;
                        }
                    }
                }
                chunks.push(buf);
            }
            (0..nxs * nys)
                .map(|g| chunks.iter().fold(0.0, |acc, c| acc + c[g]))
                .collect()
        }
        fn gather(&self, x: f64, y: f64, f: &[f64]) -> [f64; 3] {
            let nxs = self.0.dims(self.1).0;
            let (i0, j0, [wx, wy, dwx, dwy]) = self.stencil(x, y);
            let (mut v, mut sx, mut sy) = (0.0, 0.0, 0.0);
            for b in 0..S::SUPPORT {
                let (mut r, mut rx) = (0.0, 0.0);
                for a in 0..S::SUPPORT {
                    let g = f[(j0 + b) * nxs + i0 + a];
                    r += wx[a] * g;
                    rx += dwx[a] * g;
                }
                v += wy[b] * r;
                sx += wy[b] * rx;
                sy += dwy[b] * r;
            }
            [v, sx * (1.0 / self.0.x.d), sy * (1.0 / self.0.y.d)]
        }
    }

    /// The four-lane stencils equal the scalar ones bit for bit (bases,
    /// weights, derivatives, through the grid coordinate of either lattice),
    /// for every kernel, at integers, beside them, at -0, far outside the
    /// grid, infinite and NaN; and their bases clamp alike.
    #[test]
    fn four_lane_stencils_equal_scalar_ones_bit_for_bit() {
        #[cfg(target_arch = "x86_64")]
        {
            if !std::arch::is_x86_feature_detected!("avx2") {
                return;
            }
            type Stencil = ([f64; 4], [[f64; 4]; 4], [[f64; 4]; 4], [f64; 4], [u32; 8]);
            /// Base, weights and derivatives of four positions, lane by
            /// lane, the floors of the positions themselves, and the
            /// storage indices of the bases in the grid and in a band.
            #[target_feature(enable = "avx2")]
            unsafe fn lanes<S: Spline1D>(a: &Axis, st: Stagger, x: &[f64]) -> Stencil {
                let x = <F4 as Lane>::load(x, 0);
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
            fn check<S: Spline1D>(xs: &[f64]) {
                let a = Axis::new(12, -0.5, 0.5, Boundary::Wall, Boundary::Periodic);
                for st in [Stagger::Cell, Stagger::Node] {
                    for x in xs.chunks_exact(4) {
                        // SAFETY: AVX2 was found above.
                        let (b, w, dw, fl, idx) = unsafe { lanes::<S>(&a, st, x) };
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
            check::<crate::plugins::kernel::Linear>(&xs);
            check::<crate::plugins::kernel::Quadratic>(&xs);
            check::<crate::plugins::kernel::Cubic>(&xs);
            // A kernel with a scalar `eval` only: the default lane by lane.
            #[derive(Debug)]
            struct LaneByLane;
            impl Spline1D for LaneByLane {
                const SUPPORT: usize = 4;
                fn eval(xi: f64) -> (isize, [f64; 4], [f64; 4]) {
                    crate::plugins::kernel::Cubic::eval(xi)
                }
            }
            check::<LaneByLane>(&xs);
        }
    }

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

    /// Every field of a many-field transfer equals the plain one-field
    /// transfer bit for bit: for each order, both lattices, periodic and
    /// wall axes, 1 to 11 fields (odd counts, and more than one pass), and
    /// several deposit chunks, with particles outside the grid clamped.
    #[test]
    fn many_fields_equal_plain_transfers_bit_for_bit() {
        fn check<S: Spline1D>() {
            let t = SplineTransfers::<S>::default();
            let grid = Grid::new(
                Axis::new(12, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
                Axis::new(9, -0.5, 0.4, Boundary::Wall, Boundary::Outflow),
            );
            let n = 5 * CHUNK + 123;
            let mut seed = 0x2545_f491_4f6c_dd1du64;
            let mut rnd = move || {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                (seed >> 11) as f64 / (1u64 << 53) as f64
            };
            // The first chunks in random order (each covers the whole grid,
            // so a point sums several chunks), the rest sorted in y (each
            // chunk covers a band of rows); a few outside the domain.
            let mut y: Vec<f64> = (0..n).map(|_| -0.6 + 1.1 * rnd()).collect();
            y[3 * CHUNK..].sort_by(f64::total_cmp);
            let x: Vec<f64> = (0..n).map(|_| -0.1 + 1.2 * rnd()).collect();
            // One workspace for every deposit below (lattices, lane counts
            // and bands change between them): its buffers are zero again
            // after each merge.
            let mut ws = DepositWorkspace::default();
            for st in [Stagger::Node, Stagger::Cell] {
                let plain = Plain::<S>(&grid, st, PhantomData);
                let len = grid.field(st).len();
                for nq in [1usize, 2, 3, 4, 5, 8, 9, 11] {
                    let vals: Vec<Vec<f64>> = (0..nq)
                        .map(|_| (0..n).map(|_| rnd() - 0.3).collect())
                        .collect();
                    let scale: Vec<f64> = (0..n).map(|_| 0.5 + rnd()).collect();
                    let sources: Vec<Source> = vals
                        .iter()
                        .enumerate()
                        .map(|(q, v)| {
                            if q % 2 == 1 {
                                Source::scaled(v, &scale)
                            } else {
                                Source::plain(v)
                            }
                        })
                        .collect();
                    let mut outs: Vec<Vec<f64>> = (0..nq).map(|_| vec![7.0; len]).collect();
                    let mut refs: Vec<&mut [f64]> =
                        outs.iter_mut().map(|o| o.as_mut_slice()).collect();
                    t.deposit(&grid, st, (&x, &y), &sources, &mut refs, &mut ws);
                    assert!(!ws.dirty && ws.bufs.iter().flatten().all(|v| v.to_bits() == 0));
                    for (q, o) in outs.iter().enumerate() {
                        let v: Vec<f64> = if q % 2 == 1 {
                            vals[q].iter().zip(&scale).map(|(a, b)| a * b).collect()
                        } else {
                            vals[q].clone()
                        };
                        let want = plain.deposit(&x, &y, &v);
                        assert!(
                            o.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()),
                            "deposit, {st:?}, field {q} of {nq}"
                        );
                    }
                    // Gather and differentiate the deposited fields.
                    let fields: Vec<&[f64]> = outs.iter().map(|o| o.as_slice()).collect();
                    let mut v: Vec<Vec<f64>> = (0..nq).map(|_| vec![0.0; n]).collect();
                    let mut gx = v.clone();
                    let mut gy = v.clone();
                    {
                        let mut vr: Vec<&mut [f64]> = v.iter_mut().map(|o| &mut o[..]).collect();
                        t.gather(&grid, st, (&x, &y), &fields, &mut vr);
                        let mut xr: Vec<&mut [f64]> = gx.iter_mut().map(|o| &mut o[..]).collect();
                        let mut yr: Vec<&mut [f64]> = gy.iter_mut().map(|o| &mut o[..]).collect();
                        t.gather_gradient(&grid, st, (&x, &y), &fields, &mut xr, &mut yr);
                    }
                    // One pass for values of the first fields and gradients
                    // of some from `g0` on gives the same bits: the last
                    // half (across a batch boundary when there are more than
                    // 8, or lane groups), and the last group of four (one
                    // group of four lanes, or one or two pairs).
                    let halves = (nq - nq.div_ceil(2), nq.div_ceil(2));
                    let quad = (4 * ((nq - 1) / 4), nq - 4 * ((nq - 1) / 4));
                    for (g0, ng) in [halves, quad] {
                        let nv = (nq - 1).max(1);
                        let mut v2: Vec<Vec<f64>> = (0..nv).map(|_| vec![0.0; n]).collect();
                        let (mut gx2, mut gy2) = (vec![vec![0.0; n]; ng], vec![vec![0.0; n]; ng]);
                        // The second value is not asked for (an empty output).
                        if nv > 2 {
                            v2[1] = Vec::new();
                        }
                        {
                            let mut vr: Vec<&mut [f64]> =
                                v2.iter_mut().map(|o| &mut o[..]).collect();
                            let mut xr: Vec<&mut [f64]> =
                                gx2.iter_mut().map(|o| &mut o[..]).collect();
                            let mut yr: Vec<&mut [f64]> =
                                gy2.iter_mut().map(|o| &mut o[..]).collect();
                            t.gather_with_gradient(
                                &grid,
                                st,
                                (&x, &y),
                                &fields,
                                &mut vr,
                                g0,
                                &mut xr,
                                &mut yr,
                            );
                        }
                        let bits = |a: &[Vec<f64>]| -> Vec<u64> {
                            a.iter().flatten().map(|v| v.to_bits()).collect()
                        };
                        let mut want: Vec<Vec<f64>> = v[..nv].to_vec();
                        if nv > 2 {
                            want[1] = Vec::new();
                        }
                        assert_eq!(bits(&v2), bits(&want), "fused values, {st:?}, {nq} fields");
                        assert_eq!(
                            bits(&gx2),
                            bits(&gx[g0..]),
                            "fused x derivatives, {st:?}, {nq} fields"
                        );
                        assert_eq!(
                            bits(&gy2),
                            bits(&gy[g0..]),
                            "fused y derivatives, {st:?}, {nq} fields"
                        );
                    }
                    for q in 0..nq {
                        for p in 0..n {
                            let want = plain.gather(x[p], y[p], fields[q]);
                            let got = [v[q][p], gx[q][p], gy[q][p]];
                            assert!(
                                got.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()),
                                "gather, {st:?}, field {q} of {nq}, particle {p}: {got:?} against {want:?}"
                            );
                        }
                    }
                }
            }
        }
        // Four lanes where the processor has AVX2, then two lanes.
        // (`gather_with_gradient` itself runs `prepare` and, piece by piece,
        // `gather_prepared`.)
        for narrow in [false, true] {
            NARROW_ONLY.store(narrow, std::sync::atomic::Ordering::Relaxed);
            check::<Linear>();
            check::<Quadratic>();
            check::<Cubic>();
        }
        NARROW_ONLY.store(false, std::sync::atomic::Ordering::Relaxed);
    }

    /// A kernel with only the required methods, as a user's might be.
    #[derive(Debug)]
    struct Bare(SplineTransfers<Quadratic>);

    impl Transfers for Bare {
        fn support(&self) -> usize {
            self.0.support()
        }
        fn deposit(
            &self,
            grid: &Grid,
            stagger: Stagger,
            pos: (&[f64], &[f64]),
            sources: &[Source],
            out: &mut [&mut [f64]],
            ws: &mut DepositWorkspace,
        ) {
            self.0.deposit(grid, stagger, pos, sources, out, ws)
        }
        fn gather(
            &self,
            grid: &Grid,
            stagger: Stagger,
            pos: (&[f64], &[f64]),
            fields: &[&[f64]],
            out: &mut [&mut [f64]],
        ) {
            self.0.gather(grid, stagger, pos, fields, out)
        }
        fn gather_gradient(
            &self,
            grid: &Grid,
            stagger: Stagger,
            pos: (&[f64], &[f64]),
            fields: &[&[f64]],
            out_x: &mut [&mut [f64]],
            out_y: &mut [&mut [f64]],
        ) {
            self.0
                .gather_gradient(grid, stagger, pos, fields, out_x, out_y)
        }
    }

    /// The chunk buffers are zeroed by the merge that reads them; a
    /// deposit that stopped before its merge (a panic) leaves its
    /// workspace marked, and the next deposit zeroes it first.
    #[test]
    fn a_deposit_after_one_that_stopped_half_way_is_right() {
        let t = SplineTransfers::<Quadratic>::default();
        let grid = Grid::new(
            Axis::new(16, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
            Axis::new(16, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
        );
        let n = 2 * CHUNK + 5;
        let x: Vec<f64> = (0..n).map(|p| (p as f64 * 0.618_034) % 1.0).collect();
        let y: Vec<f64> = (0..n).map(|p| p as f64 / n as f64).collect();
        let m: Vec<f64> = (0..n).map(|p| 1.0 + (p % 7) as f64).collect();
        let deposit_of = |m: &[f64], ws: &mut DepositWorkspace| {
            let mut out = grid.field(Stagger::Node);
            let sources = [Source::plain(m)];
            t.deposit(
                &grid,
                Stagger::Node,
                (&x, &y),
                &sources,
                &mut [&mut out],
                ws,
            );
            out
        };
        let deposit = |ws: &mut DepositWorkspace| deposit_of(&m, ws);
        let zero = |ws: &DepositWorkspace| ws.bufs.iter().flatten().all(|v| v.to_bits() == 0);
        let want = deposit(&mut DepositWorkspace::default());
        let mut ws = DepositWorkspace::default();
        assert_eq!(deposit(&mut ws), want);
        assert!(!ws.dirty && zero(&ws));
        // A deposit that panics half way (a source shorter than the
        // positions: its last block is out of range) leaves values in the
        // buffers, marked.
        let stopped = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            deposit_of(&m[..n - 3], &mut ws)
        }));
        assert!(stopped.is_err());
        assert!(ws.dirty && !zero(&ws));
        assert_eq!(deposit(&mut ws), want);
        assert!(!ws.dirty && zero(&ws));
        // Unmarked, values left in the buffers would count.
        for b in &mut ws.bufs {
            b.fill(1.0);
        }
        assert_ne!(deposit(&mut ws), want);
    }

    /// No fields is nothing to do, not an endless fallback.
    #[test]
    fn a_gather_of_no_fields_does_nothing() {
        let grid = Grid::new(
            Axis::new(4, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
            Axis::new(4, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
        );
        let t = SplineTransfers::<Quadratic>::default();
        let (x, y) = (vec![0.3; 5], vec![0.6; 5]);
        t.gather_with_gradient(
            &grid,
            Stagger::Node,
            (&x, &y),
            &[],
            &mut [],
            0,
            &mut [],
            &mut [],
        );
        let mut prep = PreparedFields::default();
        t.prepare(&grid, Stagger::Cell, &[], &mut prep);
        assert!(prep.is_empty());
        t.gather_prepared(&grid, &prep, (&x, &y), &mut [], 0, &mut [], &mut []);
    }

    /// Fields interleaved by one kernel and read by a kernel that only has
    /// the default `gather_prepared` stop with a message, not wrong values.
    #[test]
    #[should_panic(expected = "fields interleaved by SplineTransfers::prepare")]
    fn interleaved_fields_read_by_a_default_kernel_are_refused() {
        let grid = Grid::new(
            Axis::new(4, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
            Axis::new(4, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
        );
        let f = grid.field(Stagger::Node);
        let mut prep = PreparedFields::default();
        SplineTransfers::<Quadratic>::default().prepare(&grid, Stagger::Node, &[&f], &mut prep);
        let (x, y) = (vec![0.3; 5], vec![0.6; 5]);
        let mut out = vec![0.0; 5];
        Bare(SplineTransfers::default()).gather_prepared(
            &grid,
            &prep,
            (&x, &y),
            &mut [&mut out],
            0,
            &mut [],
            &mut [],
        );
    }

    /// Prepared fields gathered piece by piece give the bits of one whole
    /// gather, with the interleaved preparation and with the trait's
    /// default (plain copies), on both lattices.
    #[test]
    fn prepared_gathers_by_pieces_equal_one_whole_gather() {
        let grid = Grid::new(
            Axis::new(12, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
            Axis::new(9, -0.5, 0.4, Boundary::Wall, Boundary::Outflow),
        );
        let n = 3001;
        let wave = |k: usize, a: f64| (a * k as f64).sin();
        let x: Vec<f64> = (0..n).map(|k| 0.5 + 0.55 * wave(k, 0.37)).collect();
        let y: Vec<f64> = (0..n).map(|k| -0.05 + 0.5 * wave(k, 0.61)).collect();
        let kernels: [&dyn Transfers; 2] = [
            &SplineTransfers::<Quadratic>::default(),
            &Bare(SplineTransfers::default()),
        ];
        for st in [Stagger::Node, Stagger::Cell] {
            let len = grid.field(st).len();
            let fields: Vec<Vec<f64>> = (0..5)
                .map(|q| (0..len).map(|g| wave(g + 7 * q, 0.23)).collect())
                .collect();
            let fields: Vec<&[f64]> = fields.iter().map(|f| f.as_slice()).collect();
            // Values of the first three, gradients of the last two.
            let gather = |t: &dyn Transfers, piece: Option<usize>| -> Vec<Vec<f64>> {
                let mut o: Vec<Vec<f64>> = vec![vec![0.0; n]; 7];
                let mut prep = PreparedFields::default();
                t.prepare(&grid, st, &fields, &mut prep);
                let step = piece.unwrap_or(n);
                for start in (0..n).step_by(step) {
                    let r = start..n.min(start + step);
                    let mut parts: Vec<&mut [f64]> =
                        o.iter_mut().map(|o| &mut o[r.clone()]).collect();
                    let (vals, grads) = parts.split_at_mut(3);
                    let (gx, gy) = grads.split_at_mut(2);
                    let pos = (&x[r.clone()], &y[r]);
                    match piece {
                        Some(_) => t.gather_prepared(&grid, &prep, pos, vals, 3, gx, gy),
                        None => t.gather_with_gradient(&grid, st, pos, &fields, vals, 3, gx, gy),
                    }
                }
                o
            };
            let bits =
                |a: &[Vec<f64>]| -> Vec<u64> { a.iter().flatten().map(|v| v.to_bits()).collect() };
            let whole = bits(&gather(kernels[0], None));
            for t in kernels {
                for piece in [64, 700, n] {
                    assert_eq!(
                        bits(&gather(t, Some(piece))),
                        whole,
                        "{st:?}, {t:?}, pieces of {piece}"
                    );
                }
            }
        }
    }
}
