//! Lane arithmetic, below the grid and the transfers that use it.
//!
//! [`KernelLanes`] is what an interpolation kernel
//! ([`crate::transfer::Spline1D`]) and a grid coordinate are written with:
//! one formula serves one value (`f64`) and the four lanes of a vector
//! register, each lane rounding exactly as the scalar operation does (no
//! fused multiply-add), so every width gives the same bits. [`floor_split`]
//! is the floor those kernels take their base index from.
//!
//! The transfers' loops compute with the internal `Lane` trait: one lane
//! (`f64`), two (`F2`: SSE2, part of every x86_64 processor) or four (`F4`:
//! AVX2). A four-lane value can be made only from an [`Avx2`], the proof
//! that [`Avx2::detect`] found the instructions, and holds that proof, so
//! safe code cannot run the instructions where they are missing.

mod cpu;
mod lanes;
mod vectors;

pub use cpu::Avx2;
pub(crate) use lanes::Lane;
pub use lanes::{awkward_values, floor_split, KernelLanes, FLOOR_INDEX_LIMIT};
pub(crate) use vectors::F2;
#[cfg(target_arch = "x86_64")]
pub(crate) use vectors::F4;
