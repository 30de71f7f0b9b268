//! Magnetic-field strategies: how the in-plane field is represented, put on
//! the grid (step 2 of the cycle) and carried with the flow (step 6). All of
//! them hand the grid solver a cell field `B` and are measured with the same
//! discrete `∇·B` ([`crate::mhd`]).
//!
//! | strategy | carries | `∇·B` |
//! |---|---|---|
//! | `vector_potential_moving_grid` | `A_z` on a Lagrangian marker grid | round-off (curl) |
//! | `particle_vector_potential` | `A_z` on particles | round-off (curl) |
//! | `projection_poisson` | `B/ρ` on particles, cleaned by a Poisson solve | solver tolerance |
//! | `uncleaned` | `B/ρ` on particles | grows (the baseline) |
//!
//! A uniform mean field `B̄` is handled explicitly: `A_z = Ā_z + B̄_x y − B̄_y x`
//! with `Ā_z` periodic; the particles carry only `Ā_z`, the moving grid's
//! markers the whole `A_z` with `Ā_z` formed from their unwrapped positions,
//! and only `Ā_z` is put on the fixed nodes, `B̄` being added to its curl (in
//! a periodic box the mean field is then exactly conserved).

pub mod moments;
pub mod moving_grid;
pub mod none;
pub mod particle_potential;

pub use moments::{ProjectionPoisson, Uncleaned};
pub use moving_grid::MovingGridPotential;
pub use none::NoField;
pub use particle_potential::ParticlePotential;

use crate::error::ScenarioError;
use crate::grid::Grid;
use crate::plugin::{InitialField, ProblemRuntime};
use crate::state::GridState;

/// Writes `B = curl Ā + B̄` and the potential itself into the grid state.
pub(crate) fn publish_potential(grid: &Grid, abar: &[f64], mean: [f64; 2], state: &mut GridState) {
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
pub(crate) fn initial_field<'a>(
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
