//! Poisson solvers for the projection strategy: `L φ = f` with `L = G·D`
//! the node Laplacian of [`crate::mhd`] (so the projected field's measured
//! `∇·B` falls to the solver's tolerance), `φ = 0` on wall and outflow sides.

pub mod cg;
pub mod fft;
pub mod laplacian;

pub use cg::ConjugateGradient;
pub use fft::Fft;

use crate::error::ScenarioError;
use crate::grid::Grid;
use std::fmt::Debug;

/// A solver of the node Poisson problem `L φ = f` used by the projection
/// strategy, with `L = D G` the composition of the cell gradient of a node
/// field and the node divergence of a cell field (the operators of
/// [`crate::mhd`]): the projection then leaves exactly the `∇·B` that the
/// run measures at the solver's tolerance.
#[typetag::serde(tag = "type")]
pub trait PoissonSolver: Send + Sync + Debug {
    /// Checks the solver against the grid's boundaries and builds it.
    fn build(&self, grid: &Grid) -> Result<Box<dyn PoissonRuntime>, ScenarioError>;
}

/// What one Poisson solve did.
#[derive(Debug, Clone, Copy, Default)]
pub struct PoissonReport {
    /// Iterations (1 for a direct solver).
    pub iterations: usize,
    /// Final residual `‖f − Lφ‖₂ / ‖f‖₂` (0 when `f` is zero).
    pub residual: f64,
    /// Whether the residual reached the solver's tolerance.
    pub converged: bool,
}

/// A built Poisson solver.
pub trait PoissonRuntime: Send + Sync + Debug {
    /// Solves `L φ = f` on the nodes where `∇·B` is measured
    /// ([`crate::mhd::is_measured_node`]), with `φ = 0` on the nodes of wall
    /// and outflow sides; `phi` holds the initial guess on entry (the last
    /// solution: a warm start) and the solution, ghosts filled, on exit.
    /// On a periodic grid `f` must lie in the range of `L` (it does when it
    /// is a node divergence `G·B`). `floor` is an absolute residual norm
    /// `‖f − Lφ‖₂` that counts as converged whatever `‖f‖` (the round-off of
    /// a right side that is already nearly zero).
    fn solve(&mut self, grid: &Grid, rhs: &[f64], phi: &mut [f64], floor: f64) -> PoissonReport;
}
