//! Grid solvers: the Lagrangian phase on the fixed grid.

pub mod explicit_lagrangian;

pub use explicit_lagrangian::{ExplicitLagrangian, PressureFrom, Viscosity};
