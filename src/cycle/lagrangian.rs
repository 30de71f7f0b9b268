//! The Lagrangian phase on the fixed grid: the grid solver advances the
//! node velocities and the cells' work over the step.

use super::Simulation;

impl Simulation {
    /// Runs the grid solver over `dt` and, with open sides, books the work
    /// done on the gas through them.
    pub(super) fn lagrangian_phase(&mut self, dt: f64) {
        self.solver.advance(&self.grid, &mut self.state, dt);
        if self.open_boundaries {
            self.outflowed.boundary_work += self.solver.boundary_work(&self.grid, &self.state);
        }
    }
}
