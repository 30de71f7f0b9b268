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

pub mod field_setup;
pub mod moments;
pub mod none;
pub mod particle_vector_potential;
pub mod vector_potential_moving_grid;

pub use moments::{ProjectionPoisson, Uncleaned};
pub use none::NoField;
pub use particle_vector_potential::ParticlePotential;
pub use vector_potential_moving_grid::MovingGridPotential;

use crate::checkpoint::{StateError, StateSection};
use crate::error::{ScenarioError, SimulationError};
use crate::grid::Grid;
use crate::particles::Particles;
use crate::plugin::BuildContext;
use crate::plugins::problem::ProblemRuntime;
#[cfg(doc)]
use crate::scenario::Integration;
use crate::state::GridState;
use crate::transfer::Transfers;
use std::collections::BTreeMap;
use std::fmt::Debug;

/// How the magnetic field is represented and kept solenoidal (steps 2 and 6).
#[typetag::serde(tag = "type")]
pub trait MagneticStrategy: Send + Sync + Debug {
    /// Builds the runtime, or `None` for a field-free scene (then nothing
    /// magnetic is stored or computed). The initial field comes from the
    /// problem ([`ProblemRuntime::magnetic`]); `initial_volume[p]` is `V_p^0`
    /// (so `m_p / V_p^0` is a particle's initial density).
    fn build(
        &self,
        ctx: &BuildContext,
        problem: &dyn ProblemRuntime,
        particles: &mut Particles,
        initial_volume: &[f64],
    ) -> Result<Option<Box<dyn MagneticRuntime>>, ScenarioError>;
}

/// Inputs of the magnetic steps.
pub struct MagneticContext<'a> {
    /// Grid geometry.
    pub grid: &'a Grid,
    /// Kernel transfers.
    pub transfers: &'a dyn Transfers,
    /// Time step (zero in the projection step).
    pub dt: f64,
    /// Time at the start of the step.
    pub time: f64,
    /// The node velocity `(u, v)` the strategy's carriers drift with over
    /// the step, the particles' push velocity: `u^L` (`state.node_ul/vl`),
    /// or `(uⁿ + u^L)/2` under [`Integration::Midpoint`]; empty in the
    /// projection step.
    pub drift: [&'a [f64]; 2],
}

/// A built magnetic strategy.
pub trait MagneticRuntime: Send + Sync + Debug {
    /// Step 2: writes the cell-centred field into `state.magnetic`.
    fn project(
        &mut self,
        ctx: &MagneticContext,
        particles: &Particles,
        state: &mut GridState,
    ) -> Result<(), SimulationError>;
    /// Step 6: advances the strategy's own representation with the flow
    /// (`ctx.drift` is the node velocity the particles' push uses).
    fn advance(
        &mut self,
        ctx: &MagneticContext,
        particles: &mut Particles,
        state: &GridState,
    ) -> Result<(), SimulationError>;
    /// Counters the run reports under `magnetic` in `summary.json` (remaps of
    /// a moving grid, Poisson iterations, ...).
    fn counters(&self) -> BTreeMap<String, f64> {
        BTreeMap::new()
    }
    /// Saves the strategy's state beyond its particle columns (markers, a
    /// Poisson warm start, counters); see
    /// [`GridSolverRuntime::save_state`](crate::plugins::grid_solver::GridSolverRuntime::save_state).
    /// The default saves nothing.
    fn save_state(&self, _out: &mut StateSection) {}
    /// Restores what [`save_state`](Self::save_state) saved.
    fn load_state(&mut self, _saved: &StateSection) -> Result<(), StateError> {
        Ok(())
    }
}
