//! Interpolation kernels: how particles and grid points weigh each other
//! in both transfers (particles → grid and grid → particles).
//!
//! A kernel's configuration implements [`Kernel`] and builds the
//! whole-array [`Transfers`]; a tensor-product kernel writes its
//! one-dimensional weights as a [`crate::transfer::Spline1D`] and returns
//! [`crate::transfer::SplineTransfers`] of it, which supplies every
//! transfer loop.

pub mod bspline;

pub use bspline::{BSpline, Cubic, Linear, Quadratic};

use crate::error::ScenarioError;
use crate::transfer::Transfers;
use std::fmt::Debug;

/// Interpolation kernel between particles and the grid.
#[typetag::serde(tag = "type")]
pub trait Kernel: Send + Sync + Debug {
    /// Builds the whole-array transfer operations (validates the options).
    fn build(&self) -> Result<Box<dyn Transfers>, ScenarioError>;
}
