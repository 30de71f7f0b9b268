//! How the loops lay fields in lanes: up to [`BATCH`] fields per pass, in
//! groups of two or four lanes, and which compiled loops ([`Loops`]) a pass
//! runs.

use crate::simd::Avx2;

/// Fields of one pass; more are done in several passes.
pub(super) const BATCH: usize = 8;
// `interleave` has copies for 2, 4, 6 and 8 lanes.
const _: () = assert!(BATCH == 8);

/// The compiled loops of a pass. Each lane does exactly the arithmetic of
/// a one-field loop, in the same order, so every choice gives the same
/// bits.
#[derive(Debug, Clone, Copy, Default)]
pub(super) enum Loops {
    /// Compiled for AVX2: four field lanes, four-lane stencils.
    Avx2Quads(Avx2),
    /// Compiled for AVX2: two field lanes, four-lane stencils.
    Avx2Pairs(Avx2),
    /// Portable: two field lanes, one-lane stencils.
    #[default]
    Pairs,
}

impl Loops {
    /// The loops for a pass of `nq` fields: four field lanes for more
    /// than two fields where `avx2` is there, two otherwise.
    #[inline]
    pub(super) fn choose(nq: usize, avx2: Option<Avx2>) -> Loops {
        match avx2 {
            Some(avx2) if nq > 2 => Loops::Avx2Quads(avx2),
            Some(avx2) => Loops::Avx2Pairs(avx2),
            None => Loops::Pairs,
        }
    }

    /// Field lanes per group: 4 or 2.
    #[inline]
    pub(super) fn field_lanes(self) -> usize {
        match self {
            Loops::Avx2Quads(_) => 4,
            Loops::Avx2Pairs(_) | Loops::Pairs => 2,
        }
    }
}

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
pub(super) use with_groups;
