//! Grid solvers: the Lagrangian phase on the fixed grid, which advances the
//! node velocities and the cells' work over a step from the projected
//! state (pressure, artificial viscosity, Lorentz force).

pub mod explicit_lagrangian;

pub use explicit_lagrangian::{ExplicitLagrangian, PressureFrom, Viscosity};

use crate::checkpoint::{StateError, StateSection};
use crate::error::ScenarioError;
use crate::grid::Grid;
use crate::plugin::BuildContext;
use crate::state::GridState;
use std::collections::BTreeMap;
use std::fmt::Debug;

/// The Lagrangian phase on the fixed grid (step 3 of the cycle).
#[typetag::serde(tag = "type")]
pub trait GridSolver: Send + Sync + Debug {
    /// Validates the options and allocates the solver's work arrays.
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn GridSolverRuntime>, ScenarioError>;
}

/// A built grid solver.
pub trait GridSolverRuntime: Send + Sync + Debug {
    /// Largest stable time step for the projected state (reads node velocities,
    /// the cells' density and pressure, or mass and energy, and the magnetic
    /// field when present). Returns
    /// the step and the storage index of the cell that limits it. The cycle
    /// calls it before every [`GridSolverRuntime::advance`], for the same
    /// state, so a solver may keep work for the advance that does not
    /// depend on the step (the explicit solver keeps `∇·uⁿ` and the viscous
    /// pressure).
    fn stable_dt(&mut self, grid: &Grid, state: &GridState, gamma: f64, cfl: f64) -> (f64, usize);
    /// Advances the grid over `dt`: reads `node_u/v`, `node_mass`, `cell_*`
    /// (and `magnetic`, and `rho`, `p` unless kept from `stable_dt`), writes the Lagrangian velocities
    /// `node_ul/vl`, their increments `node_du/dv`, the cell work
    /// `cell_work_p` (pressure) and `cell_work_q` (viscosity) and the
    /// divergence `cell_div` they used, all with ghost layers filled.
    fn advance(&mut self, grid: &Grid, state: &mut GridState, dt: f64);
    /// Energy gained in the last Lagrangian phase through the domain's open
    /// sides: the work of the grid forces plus the cells' work, which cancel
    /// exactly where force and work are adjoint.
    fn boundary_work(&self, grid: &Grid, state: &GridState) -> f64;
    /// How often a limiter the scenario asked for acted (0 when there is none).
    fn limiter_uses(&self) -> u64 {
        0
    }
    /// Counts of the solver's own safeguards, reported under
    /// `health.solver` in `summary.json`.
    fn counters(&self) -> BTreeMap<String, f64> {
        BTreeMap::new()
    }
    /// Saves what this runtime changes as the run goes (counters,
    /// markers, time series, warm starts) into its checkpoint section, so
    /// that [`load_state`](Self::load_state) on a runtime freshly built from
    /// the same scenario continues bit for bit. What `build` recreates need
    /// not be saved, nor work arrays that every step overwrites before reading.
    /// The default saves nothing: right only for a runtime with no such state.
    fn save_state(&self, _out: &mut StateSection) {}
    /// Restores what [`save_state`](Self::save_state) saved.
    fn load_state(&mut self, _saved: &StateSection) -> Result<(), StateError> {
        Ok(())
    }
}
