//! The volume update as a whole-array pass after grid → particles (for an
//! update without a per-piece form; see [`super::plan`]).

use super::Simulation;
use crate::error::SimulationError;
use crate::plugins::volume::VolumeContext;

impl Simulation {
    /// Updates the particle volumes over `dt`, with the velocity gradient
    /// the grid → particle pass kept if the update asked for one.
    pub(super) fn update_volumes(&mut self, dt: f64) -> Result<(), SimulationError> {
        let Some(vol) = self.volume.as_mut() else {
            return Ok(());
        };
        let ctx = VolumeContext {
            grid: &self.grid,
            transfers: self.transfers.as_ref(),
            state: &self.state,
            dt,
            step: self.step,
            time: self.time,
            velocity_gradient: vol.wants_velocity_gradient().map(|_| self.g2p.gradient()),
        };
        vol.update(&ctx, &mut self.particles)
    }
}
