//! The plugin families, one folder each: the family's contract (its
//! configuration and runtime traits, in the folder's `mod.rs`) beside every
//! implementation of it, one file per method. An implementation here uses
//! only the crate's public API, as one in an outside crate would.

pub mod grid_solver;
pub mod kernel;
pub mod magnetic;
pub mod poisson;
pub mod problem;
pub mod volume;
