//! flipmhd: particle-supported Lagrangian MHD (fluid particle-in-cell,
//! FLIP-MHD) as a plugin framework.
//!
//! Particles carry the fluid; a fixed staggered grid computes the forces.
//! Every numerical choice (interpolation kernel, grid solver, volume update,
//! magnetic strategy, problem) is a plugin family in [`plugin`], with
//! implementations in [`plugins`], assembled from a JSON [`scenario`].
//! [`step::Simulation`] runs the cycle; [`run`] drives a whole run and
//! writes its outputs.
#![warn(missing_docs)]

pub mod buffers;
pub mod build;
pub mod checkpoint;
pub mod compare;
pub mod diagnostics;
pub mod error;
pub mod exact;
pub mod grid;
pub mod mhd;
pub mod output;
pub mod particles;
pub mod plugin;
pub mod run;
pub mod scenario;
pub mod simd;
pub mod state;
pub mod step;
pub mod study;
pub mod transfer;

/// The plugin implementations (compiled into the crate, so every
/// registration is always linked).
#[path = "../plugins/mod.rs"]
pub mod plugins;

#[doc(hidden)]
pub use inventory;
