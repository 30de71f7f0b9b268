//! Volume updates: how particle volumes evolve with the flow (and so how
//! the grid density is normalised: `ρ_g = Σ m W / Σ V W` with a volume
//! update, `m_g / ΔV` without).

pub mod deformation_gradient;
pub mod none;
pub mod trace_only;

pub use deformation_gradient::DeformationGradient;
pub use none::FixedVolume;
pub use trace_only::TraceOnly;

use crate::checkpoint::{StateError, StateSection};
use crate::error::{ScenarioError, SimulationError};
use crate::grid::Grid;
use crate::particles::{Column, Particles};
use crate::plugin::BuildContext;
use crate::state::GridState;
use crate::transfer::Transfers;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::fmt::Debug;

/// How particle volumes evolve (step 5 of the cycle).
#[typetag::serde(tag = "type")]
pub trait VolumeUpdate: Send + Sync + Debug {
    /// Adds the columns the update keeps on particles and returns its runtime,
    /// or `None` when volumes are fixed (then no column is added and the grid
    /// density is `m_g / ΔV`). `initial_volume[p]` is `V_p^0`.
    fn build(
        &self,
        ctx: &BuildContext,
        particles: &mut Particles,
        initial_volume: &[f64],
    ) -> Result<Option<Box<dyn VolumeRuntime>>, ScenarioError>;
}

/// Inputs of the volume update.
pub struct VolumeContext<'a> {
    /// Grid geometry.
    pub grid: &'a Grid,
    /// Kernel transfers.
    pub transfers: &'a dyn Transfers,
    /// Grid state after the Lagrangian phase (`node_ul/vl` are `u^{n+1}`).
    pub state: &'a GridState,
    /// Time step.
    pub dt: f64,
    /// Completed steps so far.
    pub step: u64,
    /// Time at the start of the step.
    pub time: f64,
    /// The gradient at the particles of the node velocity the update asked
    /// for ([`VolumeRuntime::wants_velocity_gradient`]),
    /// `[∂u/∂x, ∂u/∂y, ∂v/∂x, ∂v/∂y]`: the cycle computes it in its
    /// grid → particle pass, with the same stencils.
    pub velocity_gradient: Option<[&'a [f64]; 4]>,
}

/// Which node velocity a volume update differentiates.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GradientVelocity {
    /// `(uⁿ + u^{n+1})/2` (`0.5 * (node_u + node_ul)`), consistent with the
    /// grid solver's work (default).
    #[default]
    TimeCentred,
    /// `u^{n+1}` (`node_ul`), as written in the seed paper's equation 2.
    EndOfStep,
}

impl GradientVelocity {
    /// The node velocity `(u, v)` this names, from the grid state after the
    /// Lagrangian phase; the time-centred one is formed in `centred`.
    pub fn node_velocity<'a>(
        self,
        state: &'a GridState,
        centred: &'a mut [Vec<f64>; 2],
    ) -> [&'a [f64]; 2] {
        match self {
            GradientVelocity::EndOfStep => [&state.node_ul, &state.node_vl],
            GradientVelocity::TimeCentred => {
                let [cu, cv] = centred;
                for (c, (n, l)) in [
                    (&mut *cu, (&state.node_u, &state.node_ul)),
                    (&mut *cv, (&state.node_v, &state.node_vl)),
                ] {
                    debug_assert_eq!(n.len(), l.len(), "node fields of one lattice");
                    const CHUNK: usize = 4096;
                    c.resize(n.len(), 0.0);
                    c.par_chunks_mut(CHUNK)
                        .zip(n.par_chunks(CHUNK).zip(l.par_chunks(CHUNK)))
                        .for_each(|(c, (n, l))| {
                            for (c, (a, b)) in c.iter_mut().zip(n.iter().zip(l)) {
                                *c = 0.5 * (a + b);
                            }
                        });
                }
                [cu, cv]
            }
        }
    }
}

/// A built volume update.
pub trait VolumeRuntime: Send + Sync + Debug {
    /// The particle column holding the current volume `V_p`, projected to the
    /// grid to normalise the density.
    fn volume_column(&self) -> Column;
    /// The node velocity whose gradient [`update`](Self::update) wants in
    /// [`VolumeContext::velocity_gradient`], if any. The cycle then computes
    /// it within its grid → particle pass, which costs much less than a pass
    /// of its own. The default is `None`.
    fn wants_velocity_gradient(&self) -> Option<GradientVelocity> {
        None
    }
    /// The half-axes `[a, b]` of particle `k`'s domain, the parallelogram
    /// `x_k + s a + t b` (`s, t ∈ [−1, 1]`) its material fills: where a
    /// split places the children (at the centres of its four quarters).
    /// The default is `None`: the split then takes a square of the
    /// particle's share of its cell.
    fn domain_axes(&self, _particles: &Particles, _k: usize) -> Option<[[f64; 2]; 2]> {
        None
    }
    /// Makes particle `k`'s columns describe one of the children of a
    /// split, whose domain is its parent's mapped by `s` (row-major, `det s`
    /// the child's share of the parent's volume) about the child's centre:
    /// the children's volumes then sum to the parent's. The split copied
    /// the parent's columns into the child before (the update's columns
    /// should be [`Share::Owned`](crate::particles::Share::Owned)). The default does
    /// nothing (for an update that keeps no volume of its own).
    fn split_child(&self, _particles: &mut Particles, _k: usize, _s: [[f64; 2]; 2]) {}
    /// Makes particle `i`'s columns describe the union of its domain and
    /// particle `j`'s, which is merged into it (and removed after): the
    /// volumes sum. Called before the particles' own columns are merged
    /// (so the masses are still the two particles'). The default does
    /// nothing.
    fn merge_into(&self, _particles: &mut Particles, _i: usize, _j: usize) {}
    /// Updates the particle volumes from the grid velocity gradient.
    fn update(
        &mut self,
        ctx: &VolumeContext,
        particles: &mut Particles,
    ) -> Result<(), SimulationError>;
    /// The update's per-piece form, if it has one (and asks for a velocity
    /// gradient): the cycle then runs it on each piece of particles inside
    /// its grid → particle pass, while the piece's gradient is in cache,
    /// instead of calling [`update`](Self::update). The default is `None`.
    fn pieces(&self) -> Option<&dyn VolumePieces> {
        None
    }
    /// Saves the update's own state beyond its particle columns (which the
    /// checkpoint holds with the particles); see
    /// [`GridSolverRuntime::save_state`](crate::plugins::grid_solver::GridSolverRuntime::save_state).
    /// The default saves nothing.
    fn save_state(&self, _out: &mut StateSection) {}
    /// Restores what [`save_state`](Self::save_state) saved.
    fn load_state(&mut self, _saved: &StateSection) -> Result<(), StateError> {
        Ok(())
    }
}

/// A volume update that runs piece by piece ([`VolumeRuntime::pieces`]).
/// Its result must equal [`VolumeRuntime::update`]'s, bit for bit: each
/// particle's update depends on that particle only.
pub trait VolumePieces: Sync {
    /// The plugin columns [`update_piece`](Self::update_piece) is handed, in
    /// its order.
    fn columns(&self) -> &[Column];
    /// Updates particles `first..first + n` over `dt`, given their velocity
    /// gradient (∂u/∂x, ∂u/∂y, ∂v/∂x, ∂v/∂y, each of `n` values) and the
    /// pieces of [`columns`](Self::columns). Called on disjoint pieces from
    /// several threads at once. Returns the first particle of the piece that
    /// failed, with the value to report, if any.
    fn update_piece(
        &self,
        dt: f64,
        first: usize,
        gradient: [&[f64]; 4],
        columns: &mut [&mut [f64]],
    ) -> Option<(usize, f64)>;
    /// The error for a failure [`update_piece`](Self::update_piece)
    /// reported at particle `k`.
    fn failure(
        &self,
        step: u64,
        time: f64,
        particles: &Particles,
        k: usize,
        value: f64,
    ) -> SimulationError;
}
