//! The time step: the grid solver's stable step, capped by growth and by
//! the time left to the next stop.

use super::Simulation;
use crate::error::SimulationError;

impl Simulation {
    /// The step from the projected state, capped by growth and by
    /// `t_limit - time` (a remainder below two steps is split evenly). A
    /// stable step that is not finite or below `dt_min` stops the run,
    /// naming the cell that limits it.
    pub(super) fn time_step(&mut self, t_limit: f64) -> Result<f64, SimulationError> {
        let (stable, at) = self
            .solver
            .stable_dt(&self.grid, &self.state, self.gamma, self.cfl);
        let mut dt = stable;
        if let Some(last) = self.last_dt {
            dt = dt.min(last * self.dt_growth);
        }
        // The growth cap refers to the step the physics allowed, not to one
        // cut short to land on an output time.
        self.last_dt = Some(dt);
        let remaining = t_limit - self.time;
        if dt >= remaining {
            dt = remaining;
        } else if dt > 0.5 * remaining {
            // Split the remainder evenly rather than leave a sliver.
            dt = 0.5 * remaining;
        }
        if !(stable.is_finite() && stable >= self.dt_min) {
            return Err(self.fail(
                self.cell_name(at),
                "stable time step",
                stable,
                "the signal speed diverged: check the initial state, lower the CFL number, or (near vacuum) set grid_solver.node_mass_floor",
            ));
        }
        Ok(dt)
    }
}
