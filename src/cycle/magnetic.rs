//! The magnetic strategy's two phases: the field on the grid before the
//! Lagrangian phase, and the strategy's own advance with the flow after
//! it; and the record of `∇·B` and magnetic energy over the run.

use super::Simulation;
use crate::error::SimulationError;
use crate::plugins::magnetic::MagneticContext;
use crate::plugins::volume::GradientVelocity;
use crate::scenario::Integration;

/// `∇·B` and magnetic energy of every projected field of a run.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct MagneticRecord {
    /// Fields projected so far.
    pub projections: u64,
    /// The last field's `∇·B`.
    pub latest: crate::mhd::DivergenceMeasure,
    /// Largest `max |∇·B| Δ / max |B|` over the run.
    pub max_rel: f64,
    /// Largest `rms(∇·B) Δ / rms |B|` over the run.
    pub l2_rel: f64,
    /// Magnetic energy `Σ ΔV B²/2` of the first field.
    pub energy_initial: f64,
    /// Magnetic energy of the last field.
    pub energy: f64,
}

impl Simulation {
    /// The strategy puts the cell-centred field on the grid; its `∇·B` and
    /// energy go into the record.
    pub(super) fn project_magnetic(&mut self) -> Result<(), SimulationError> {
        let Some(m) = self.magnetic.as_mut() else {
            return Ok(());
        };
        let ctx = MagneticContext {
            grid: &self.grid,
            transfers: self.transfers.as_ref(),
            dt: 0.0,
            time: self.time,
            drift: [&[], &[]],
        };
        m.project(&ctx, &self.particles, &mut self.state)
            .map_err(|mut e| {
                e.step = self.step;
                e
            })?;
        let b = self
            .state
            .magnetic
            .as_ref()
            .expect("a magnetic strategy writes the field");
        let d = crate::mhd::divergence_measure(&self.grid, b);
        let energy = crate::mhd::magnetic_energy(&self.grid, b);
        let rec = self
            .magnetic_record
            .get_or_insert_with(MagneticRecord::default);
        if self.step == 0 && rec.projections == 0 {
            rec.energy_initial = energy;
        }
        rec.projections += 1;
        rec.latest = d;
        rec.max_rel = rec.max_rel.max(d.max_rel);
        rec.l2_rel = rec.l2_rel.max(d.l2_rel);
        rec.energy = energy;
        Ok(())
    }

    /// The strategy carries its own representation of the field with the
    /// flow over `dt` (the particles are where the step began).
    pub(super) fn advance_magnetic(&mut self, dt: f64) -> Result<(), SimulationError> {
        let Some(m) = self.magnetic.as_mut() else {
            return Ok(());
        };
        let drift = match self.integration {
            Integration::SymplecticEuler => [&self.state.node_ul[..], &self.state.node_vl],
            Integration::Midpoint => {
                GradientVelocity::TimeCentred.node_velocity(&self.state, &mut self.drift)
            }
        };
        let ctx = MagneticContext {
            grid: &self.grid,
            transfers: self.transfers.as_ref(),
            dt,
            time: self.time,
            drift,
        };
        m.advance(&ctx, &mut self.particles, &self.state)
            .map_err(|mut e| {
                e.step = self.step;
                e
            })
    }
}
