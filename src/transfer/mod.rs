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
//!
//! The files, each importing (outside its tests) only those listed before
//! it: `spline.rs`
//! (what a kernel implements), `stencils.rs` (a block's stencils),
//! `lanes.rs` (how fields lie in lanes, and which compiled loops run),
//! `deposit.rs`, `prepared.rs` (fields interleaved for gathers),
//! `gather.rs`, `transfers.rs` (the object-safe trait) and
//! `spline_transfers.rs` (which picks the loops and calls them).
//!
//! [`KernelLanes`]: crate::simd::KernelLanes

mod deposit;
mod gather;
mod lanes;
mod prepared;
mod spline;
mod spline_transfers;
mod stencils;
mod transfers;

pub use deposit::{DepositWorkspace, Source, CHUNK};
pub use prepared::PreparedFields;
pub use spline::Spline1D;
pub use spline_transfers::SplineTransfers;
pub use transfers::Transfers;
