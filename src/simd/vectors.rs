//! The lane groups in vector registers: two lanes ([`F2`]) and four
//! ([`F4`]), each holding the proof that its instructions are there.

use super::lanes::Lane;
#[cfg(target_arch = "x86_64")]
use super::{cpu::Avx2, lanes::KernelLanes};

/// Two lanes: SSE2 on x86_64 (part of every x86_64 processor, so its
/// proof is `()`), a plain pair elsewhere.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub(crate) struct F2 {
    v: std::arch::x86_64::__m128d,
    proof: (),
}

/// Two lanes: SSE2 on x86_64, a plain pair elsewhere.
#[cfg(not(target_arch = "x86_64"))]
#[derive(Clone, Copy)]
pub(crate) struct F2 {
    v: [f64; 2],
}

/// Four lanes (AVX2). Every value holds the proof that the processor has
/// AVX2 (an [`Avx2`], which has no bytes: the type is laid out as the
/// register), and every way to make one from nothing takes that proof, so
/// no safe code can make one on a processor without AVX2: that is what
/// makes the intrinsic calls below sound. The loops that compute with it
/// are compiled for AVX2, so that the intrinsics are inlined.
#[cfg(target_arch = "x86_64")]
#[repr(transparent)]
#[derive(Clone, Copy)]
pub(crate) struct F4 {
    v: std::arch::x86_64::__m256d,
    proof: Avx2,
}

/// `Lane` for an x86_64 register type `$t { v, proof }` from its
/// intrinsics, its proof of type `$proof`; `$why` says why the instruction
/// set is there wherever a proof exists. Any tokens after the intrinsics'
/// names join the impl.
#[cfg(target_arch = "x86_64")]
macro_rules! x86_lane {
    ($t:ident, $proof:ty, $w:expr, $why:literal, $set1:ident, $zero:ident, $load:ident, $store:ident, $add:ident, $mul:ident $(, $($more:tt)*)?) => {
        impl Lane for $t {
            $($($more)*)?
            const W: usize = $w;
            type Proof = $proof;
            #[inline(always)]
            fn splat(proof: $proof, v: f64) -> $t {
                // SAFETY: the instruction set is there (`proof`; see the
                // invocation's `$why`).
                let v = unsafe { std::arch::x86_64::$set1(v) };
                $t { v, proof }
            }
            #[inline(always)]
            fn zero(proof: $proof) -> $t {
                // SAFETY: as in `splat`.
                let v = unsafe { std::arch::x86_64::$zero() };
                $t { v, proof }
            }
            #[inline(always)]
            unsafe fn load_unchecked(proof: $proof, s: &[f64], i: usize) -> $t {
                debug_assert!(i + $w <= s.len());
                // SAFETY: the caller keeps `i..i + W` inside `s`; the
                // instruction set is there (`proof`).
                let v = unsafe { std::arch::x86_64::$load(s.as_ptr().add(i)) };
                $t { v, proof }
            }
            #[inline(always)]
            unsafe fn store_unchecked(self, s: &mut [f64], i: usize) {
                debug_assert!(i + $w <= s.len());
                // SAFETY: the caller keeps `i..i + W` inside `s`; the
                // instruction set is there (`self.proof`).
                unsafe { std::arch::x86_64::$store(s.as_mut_ptr().add(i), self.v) }
            }
            #[inline(always)]
            fn add(self, o: $t) -> $t {
                // SAFETY: the instruction set is there (`self.proof`).
                let v = unsafe { std::arch::x86_64::$add(self.v, o.v) };
                $t { v, proof: self.proof }
            }
            #[inline(always)]
            fn mul(self, o: $t) -> $t {
                // SAFETY: the instruction set is there (`self.proof`).
                let v = unsafe { std::arch::x86_64::$mul(self.v, o.v) };
                $t { v, proof: self.proof }
            }
        }
    };
}

#[cfg(target_arch = "x86_64")]
x86_lane!(
    F2,
    (),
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
    type Proof = ();
    #[inline(always)]
    fn splat((): (), v: f64) -> F2 {
        F2 { v: [v, v] }
    }
    #[inline(always)]
    fn zero((): ()) -> F2 {
        F2 { v: [0.0, 0.0] }
    }
    #[inline(always)]
    unsafe fn load_unchecked((): (), s: &[f64], i: usize) -> F2 {
        F2 {
            v: [s[i], s[i + 1]],
        }
    }
    #[inline(always)]
    unsafe fn store_unchecked(self, s: &mut [f64], i: usize) {
        s[i] = self.v[0];
        s[i + 1] = self.v[1];
    }
    #[inline(always)]
    fn add(self, o: F2) -> F2 {
        F2 {
            v: [self.v[0] + o.v[0], self.v[1] + o.v[1]],
        }
    }
    #[inline(always)]
    fn mul(self, o: F2) -> F2 {
        F2 {
            v: [self.v[0] * o.v[0], self.v[1] * o.v[1]],
        }
    }
}

#[cfg(target_arch = "x86_64")]
x86_lane!(
    F4,
    Avx2,
    4,
    "an `Avx2` exists only where AVX2 was found",
    _mm256_set1_pd,
    _mm256_setzero_pd,
    _mm256_loadu_pd,
    _mm256_storeu_pd,
    _mm256_add_pd,
    _mm256_mul_pd,
    #[inline(always)]
    fn bases(self, lo: f64, hi: f64, out: &mut [u32], k: usize) {
        assert!(k + 4 <= out.len());
        // SAFETY: the processor has AVX2 (`self.proof`); `k..k + 4` is in
        // `out` (checked above). `max(v, 0)` gives its second operand, 0,
        // where `v` is NaN; the clamped values convert exactly.
        unsafe {
            use std::arch::x86_64::*;
            let v = _mm256_sub_pd(self.v, _mm256_set1_pd(lo));
            let v = _mm256_min_pd(_mm256_max_pd(v, _mm256_setzero_pd()), _mm256_set1_pd(hi));
            let i = _mm256_cvttpd_epi32(v);
            _mm_storeu_si128(out.as_mut_ptr().add(k).cast::<__m128i>(), i);
        }
    }
);

/// The operators of [`KernelLanes`] for [`F4`], sound by the proof each
/// value holds.
#[cfg(target_arch = "x86_64")]
macro_rules! f4_op {
    ($tr:ident, $f:ident, $op:ident) => {
        impl std::ops::$tr for F4 {
            type Output = F4;
            #[inline(always)]
            fn $f(self, o: F4) -> F4 {
                // SAFETY: the processor has AVX2 (`self.proof`).
                let v = unsafe { std::arch::x86_64::$op(self.v, o.v) };
                F4 {
                    v,
                    proof: self.proof,
                }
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
        // SAFETY: the processor has AVX2 (`self.proof`). Flipping the sign
        // bit is what scalar negation does, zeros and NaN included.
        let v = unsafe {
            use std::arch::x86_64::*;
            _mm256_xor_pd(self.v, _mm256_set1_pd(-0.0))
        };
        F4 {
            v,
            proof: self.proof,
        }
    }
}

#[cfg(target_arch = "x86_64")]
impl KernelLanes for F4 {
    #[inline(always)]
    fn splat(self, v: f64) -> F4 {
        <F4 as Lane>::splat(self.proof, v)
    }
    #[inline(always)]
    fn floor_lanes(self) -> F4 {
        // SAFETY: the processor has AVX2 (`self.proof`). Adding +0 turns a
        // -0 floor into +0 and leaves every other value as it is.
        let v = unsafe {
            use std::arch::x86_64::*;
            _mm256_add_pd(_mm256_floor_pd(self.v), _mm256_setzero_pd())
        };
        F4 {
            v,
            proof: self.proof,
        }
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
        let load = |v: &[f64; 4]| F4::load(self.proof, v, 0);
        (load(&b), w.each_ref().map(load), dw.each_ref().map(load))
    }
}
