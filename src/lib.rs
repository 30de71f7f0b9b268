//! flipmhd: particle-supported Lagrangian MHD (fluid particle-in-cell,
//! FLIP-MHD) as a plugin framework.
//!
//! Particles carry the fluid; a fixed staggered grid computes the forces.
//! Every numerical choice (interpolation kernel, grid solver, volume update,
//! magnetic strategy, Poisson solver, problem) is a plugin family whose
//! traits and implementations live together in [`plugins`], registered in
//! [`plugin`] and assembled from a JSON [`scenario`].
//! [`cycle::Simulation`] runs the cycle; [`run`] drives a whole run and
//! writes its outputs. `docs/architecture.md` maps the modules.
#![warn(missing_docs)]

pub mod buffers;
pub mod checkpoint;
pub mod cli;
pub mod compare;
pub mod cycle;
pub mod diagnostics;
pub mod error;
pub mod grid;
pub mod integration;
pub mod mhd;
pub mod output;
pub mod particles;
pub mod plugin;
pub mod provenance;
pub mod run;
pub mod scenario;
pub mod simd;
pub mod state;
pub mod study;
pub mod transfer;

/// The plugin families: each family's traits beside its implementations
/// (compiled into the crate, so every registration is always linked).
#[path = "../plugins/mod.rs"]
pub mod plugins;

#[doc(hidden)]
pub use inventory;
