//! `A_z` carried by the particles (`dA_z/dt = 0`), projected to the nodes as
//! a mass-weighted average `Ā_n = Σ m_p Ā_p W / Σ m_p W`, curl taken there:
//! the seed paper's "ultimate goal", which needs no second grid. `∇·B` is
//! round-off (a curl); the price is the projection's smoothing and the
//! particles' sampling noise in `A_z`, renewed every step but never
//! accumulated (the particle values never change).
//!
//! The particles keep the periodic part `Ā_z` (column `a_z`); with a mean
//! field it changes as a particle moves, `dĀ_z/dt = −B̄_x v + B̄_y u`, with
//! the velocity the push uses (a second gather, only when `B̄ ≠ 0`).

use crate::error::{ScenarioError, SimulationError};
use crate::grid::Stagger;
use crate::particles::{Column, Particles};
use crate::plugin::{
    BuildContext, MagneticContext, MagneticRuntime, MagneticStrategy, ProblemRuntime,
};
use crate::register_plugin;
use crate::state::GridState;
use crate::transfer::{DepositWorkspace, Source};
use serde::{Deserialize, Serialize};

/// `{"type": "particle_vector_potential"}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticlePotential {}

#[typetag::serde(name = "particle_vector_potential")]
impl MagneticStrategy for ParticlePotential {
    fn build(
        &self,
        ctx: &BuildContext,
        problem: &dyn ProblemRuntime,
        particles: &mut Particles,
        _initial_volume: &[f64],
    ) -> Result<Option<Box<dyn MagneticRuntime>>, ScenarioError> {
        let field = super::initial_field(problem, "particle_vector_potential")?;
        let col = particles.add_column("a_z", 0.0);
        let (x, y) = (particles.x.clone(), particles.y.clone());
        for (a, (&x, &y)) in particles.column_mut(col).iter_mut().zip(x.iter().zip(&y)) {
            *a = field.vector_potential(x, y);
        }
        Ok(Some(Box::new(ParticleRuntime {
            mean: field.mean_field(),
            col,
            abar: ctx.grid.field(Stagger::Node),
            ws: DepositWorkspace::default(),
            vel: (Vec::new(), Vec::new()),
        })))
    }
}

register_plugin!(
    Magnetic,
    "particle_vector_potential",
    "A_z carried by the particles, projected to the nodes, B = curl A (∇·B round-off, no second grid)",
    r#"{"type": "particle_vector_potential"}"#
);

#[derive(Debug)]
struct ParticleRuntime {
    mean: [f64; 2],
    col: Column,
    abar: Vec<f64>,
    ws: DepositWorkspace,
    vel: (Vec<f64>, Vec<f64>),
}

impl MagneticRuntime for ParticleRuntime {
    fn project(
        &mut self,
        ctx: &MagneticContext,
        particles: &Particles,
        state: &mut GridState,
    ) -> Result<(), SimulationError> {
        let grid = ctx.grid;
        ctx.transfers.deposit(
            grid,
            Stagger::Node,
            (&particles.x, &particles.y),
            &[Source::scaled(particles.column(self.col), &particles.m)],
            &mut [&mut self.abar],
            &mut self.ws,
        );
        grid.fold(Stagger::Node, &mut self.abar, None);
        // node_mass is the folded Σ m W of step 1 (ghosts filled).
        for (a, &m) in self.abar.iter_mut().zip(&state.node_mass) {
            *a = if m > 0.0 { *a / m } else { 0.0 };
        }
        grid.fill(Stagger::Node, &mut self.abar, None);
        super::publish_potential(grid, &self.abar, self.mean, state);
        Ok(())
    }

    fn advance(
        &mut self,
        ctx: &MagneticContext,
        particles: &mut Particles,
        state: &GridState,
    ) -> Result<(), SimulationError> {
        if self.mean == [0.0, 0.0] {
            return Ok(());
        }
        let n = particles.len();
        let (vx, vy) = &mut self.vel;
        vx.resize(n, 0.0);
        vy.resize(n, 0.0);
        ctx.transfers.gather(
            ctx.grid,
            Stagger::Node,
            (&particles.x, &particles.y),
            &[&state.node_ul, &state.node_vl],
            &mut [vx, vy],
        );
        let [bx, by] = self.mean;
        for ((a, u), v) in particles
            .column_mut(self.col)
            .iter_mut()
            .zip(vx.iter())
            .zip(vy.iter())
        {
            *a += ctx.dt * (by * u - bx * v);
        }
        Ok(())
    }
}
