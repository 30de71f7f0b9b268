//! What the strategies that carry a vector potential share: the problem's
//! initial field, and the field put on the grid from the potential.

use crate::error::ScenarioError;
use crate::grid::Grid;
use crate::plugins::problem::{InitialField, ProblemRuntime};
use crate::state::GridState;

/// Writes `B = curl Ā + B̄` and the potential itself into the grid state.
pub fn publish_potential(grid: &Grid, abar: &[f64], mean: [f64; 2], state: &mut GridState) {
    let b = state
        .magnetic
        .as_mut()
        .expect("a magnetic scene allocates the field");
    crate::mhd::curl(grid, abar, mean, b);
    match state.vector_potential.as_mut() {
        Some(a) => a.copy_from_slice(abar),
        None => state.vector_potential = Some(abar.to_vec()),
    }
}

/// The problem's initial field, or an error naming the fix.
pub fn initial_field<'a>(
    problem: &'a dyn ProblemRuntime,
    strategy: &str,
) -> Result<&'a dyn InitialField, ScenarioError> {
    problem.magnetic().ok_or_else(|| {
        ScenarioError::invalid(
            "magnetic",
            format!("is \"{strategy}\", but the problem has no magnetic field"),
            "remove the magnetic object (a hydrodynamic scene needs none), choose a magnetic problem, or give the problem a field (e.g. kelvin_helmholtz's b_x)",
        )
    })
}
