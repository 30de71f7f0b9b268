//! The plugin implementations, one folder per family, one file per method.

pub mod grid_solver;
pub mod kernel;
pub mod magnetic;
pub mod poisson;
pub mod problem;
pub mod volume;
