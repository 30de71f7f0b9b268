//! Trace-only volume evolution: `j_p ← (1 + Δt ∇·u_p) j_p`, `V_p = V_p⁰ j_p`,
//! the isotropic part of the deformation gradient (one number per particle).
//!
//! `∇·u_p` is the grid solver's own cell divergence of the time-centred
//! velocity, interpolated to the particle: the very divergence its `p dV`
//! work used (rather than the kernel gradient of the node velocity, which
//! filters short waves differently).

use crate::error::{ScenarioError, SimulationError};
use crate::particles::{Column, Particles, Share};
use crate::plugin::BuildContext;
use crate::plugins::volume::{VolumeContext, VolumeRuntime, VolumeUpdate};
use crate::register_plugin;
use crate::scenario::Integration;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::grid::Stagger;

/// `{"type": "trace_only"}`: stores `V⁰`, `V` and the scalar `j` per particle.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TraceOnly {}

#[typetag::serde(name = "trace_only")]
impl VolumeUpdate for TraceOnly {
    fn build(
        &self,
        ctx: &BuildContext,
        particles: &mut Particles,
        initial_volume: &[f64],
    ) -> Result<Option<Box<dyn VolumeRuntime>>, ScenarioError> {
        let v0 = particles.add_column("volume0", 0.0);
        let vol = particles.add_column("volume", 0.0);
        particles.column_mut(v0).copy_from_slice(initial_volume);
        particles.column_mut(vol).copy_from_slice(initial_volume);
        let j = particles.add_column("J", 1.0);
        for c in [v0, vol, j] {
            particles.set_share(c, Share::Owned);
        }
        Ok(Some(Box::new(TraceRuntime {
            aspect: ctx.grid.x.d / ctx.grid.y.d,
            v0,
            vol,
            j,
            integration: ctx.integration,
            div: Vec::new(),
        })))
    }
}

register_plugin!(
    Volume,
    "trace_only",
    "isotropic volume evolution j <- (1 + dt div u) j, V = V0 j; density from projected volume",
    r#"{"type": "trace_only"}"#
);

#[derive(Debug)]
struct TraceRuntime {
    /// `Δx/Δy`: the shape of the particles' lattice cells at the start.
    aspect: f64,
    v0: Column,
    vol: Column,
    j: Column,
    /// The step form of the update (explicit, or Cayley under the midpoint
    /// integration).
    integration: Integration,
    div: Vec<f64>,
}

impl VolumeRuntime for TraceRuntime {
    fn volume_column(&self) -> Column {
        self.vol
    }

    /// A rectangle of area `V_k` shaped as a grid cell (the update keeps
    /// no shape: a split child's is the cell's again).
    fn domain_axes(&self, particles: &Particles, k: usize) -> Option<[[f64; 2]; 2]> {
        let v = particles.column(self.vol)[k];
        let (hx, hy) = (
            0.5 * (v * self.aspect).sqrt(),
            0.5 * (v / self.aspect).sqrt(),
        );
        Some([[hx, 0.0], [0.0, hy]])
    }

    /// `V` and `j` scale by `det s` (`V⁰` is kept: `V = V⁰ j` still holds).
    fn split_child(&self, particles: &mut Particles, k: usize, s: [[f64; 2]; 2]) {
        let det = s[0][0] * s[1][1] - s[0][1] * s[1][0];
        particles.column_mut(self.vol)[k] *= det;
        particles.column_mut(self.j)[k] *= det;
    }

    /// `V` and `V⁰` sum, and `j = V/V⁰`.
    fn merge_into(&self, particles: &mut Particles, i: usize, j: usize) {
        let (_, [vol, v0, jc]) = particles.split_columns_mut([self.vol, self.v0, self.j]);
        vol[i] += vol[j];
        v0[i] += v0[j];
        jc[i] = vol[i] / v0[i];
    }

    fn update(
        &mut self,
        ctx: &VolumeContext,
        particles: &mut Particles,
    ) -> Result<(), SimulationError> {
        let n = particles.len();
        self.div.resize(n, 0.0);
        ctx.transfers.gather(
            ctx.grid,
            Stagger::Cell,
            (&particles.x, &particles.y),
            &[&ctx.state.cell_div],
            &mut [&mut self.div],
        );
        let (dt, form) = (ctx.dt, self.integration);
        let (_, [j, vol, v0]) = particles.split_columns_mut([self.j, self.vol, self.v0]);
        let div = &self.div;
        let bad = j
            .par_iter_mut()
            .zip(vol.par_iter_mut().zip(v0.par_iter()))
            .enumerate()
            .map(|(k, (j, (vol, v0)))| {
                *j *= form.step_factor(dt, div[k]);
                *vol = *v0 * *j;
                (!(*j > 0.0 && j.is_finite())).then_some((k, *j))
            })
            .find_first(|r| r.is_some())
            .flatten();
        if let Some((k, jv)) = bad {
            return Err(SimulationError {
                step: ctx.step,
                time: ctx.time,
                place: format!("particle {k} at ({:.4}, {:.4})", particles.x[k], particles.y[k]),
                quantity: "volume ratio j".into(),
                value: jv,
                hint: "the particle volume collapsed in a step too large for the local compression: lower the CFL number".into(),
            });
        }
        Ok(())
    }
}
