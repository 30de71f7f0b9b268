//! Magnetic moments on particles (Brackbill 1991 style): each particle
//! carries the specific field `b = B/ρ`, advanced like a line element,
//! `db/dt = (b·∇)u`, with the velocity gradient of the fixed grid's
//! Lagrangian velocity at the particle. Step 2 projects `B* = Σ m b W / V`
//! to the cells (`V` the projected particle volume when a volume update
//! keeps one, else the cell area, so a uniform `b` gives a uniform `B`).
//!
//! - `projection_poisson` cleans it: `L φ = G·B*`, `B = B* − Dφ`, with the
//!   Poisson solver of the `poisson` object (`fft` for periodic boxes, `cg`
//!   for any boundaries), so the measured `∇·B` falls to the solver's
//!   tolerance. The particles keep their own `b` (the correction is not fed
//!   back), so each step cleans afresh.
//! - `uncleaned` uses `B*` as it is: the baseline that shows what cleaning
//!   buys.

use crate::checkpoint::{StateError, StateSection};
use crate::error::{ScenarioError, SimulationError};
use crate::grid::{Grid, Stagger};
use crate::mhd::{cell_gradient, node_divergence};
use crate::particles::{Column, Particles};
use crate::plugin::BuildContext;
use crate::plugins::magnetic::field_setup;
use crate::plugins::magnetic::{MagneticContext, MagneticRuntime, MagneticStrategy};
use crate::plugins::poisson::{PoissonRuntime, PoissonSolver};
use crate::plugins::problem::ProblemRuntime;
use crate::register_plugin;
use crate::scenario::Integration;
use crate::state::GridState;
use crate::transfer::{DepositWorkspace, Source};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// `{"type": "projection_poisson", "poisson": {"type": "fft"}}`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProjectionPoisson {
    /// The Poisson solver (`fft`: periodic only; `cg`: any boundaries).
    /// Absent: `fft` in a periodic box, else `cg` with its defaults.
    #[serde(default)]
    pub poisson: Option<Box<dyn PoissonSolver>>,
}

/// `{"type": "uncleaned"}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Uncleaned {}

#[typetag::serde(name = "projection_poisson")]
impl MagneticStrategy for ProjectionPoisson {
    fn build(
        &self,
        ctx: &BuildContext,
        problem: &dyn ProblemRuntime,
        particles: &mut Particles,
        initial_volume: &[f64],
    ) -> Result<Option<Box<dyn MagneticRuntime>>, ScenarioError> {
        let solver = match &self.poisson {
            Some(p) => p.build(ctx.grid)?,
            None if ctx.grid.x.periodic() && ctx.grid.y.periodic() => {
                crate::plugins::poisson::Fft {}.build(ctx.grid)?
            }
            None => serde_json::from_str::<crate::plugins::poisson::ConjugateGradient>("{}")
                .expect("cg defaults")
                .build(ctx.grid)?,
        };
        build(
            ctx,
            problem,
            particles,
            initial_volume,
            Some(solver),
            "projection_poisson",
        )
    }
}

#[typetag::serde(name = "uncleaned")]
impl MagneticStrategy for Uncleaned {
    fn build(
        &self,
        ctx: &BuildContext,
        problem: &dyn ProblemRuntime,
        particles: &mut Particles,
        initial_volume: &[f64],
    ) -> Result<Option<Box<dyn MagneticRuntime>>, ScenarioError> {
        build(ctx, problem, particles, initial_volume, None, "uncleaned")
    }
}

register_plugin!(
    Magnetic,
    "projection_poisson",
    "B/ρ carried by particles, projected and cleaned by a Poisson solve (∇·B at the solver's tolerance)",
    r#"{"type": "projection_poisson", "poisson": {"type": "fft"}}"#
);

register_plugin!(
    Magnetic,
    "uncleaned",
    "B/ρ carried by particles and projected with no cleaning: the baseline for ∇·B growth",
    r#"{"type": "uncleaned"}"#
);

fn build(
    ctx: &BuildContext,
    problem: &dyn ProblemRuntime,
    particles: &mut Particles,
    initial_volume: &[f64],
    solver: Option<Box<dyn PoissonRuntime>>,
    name: &str,
) -> Result<Option<Box<dyn MagneticRuntime>>, ScenarioError> {
    let field = field_setup::initial_field(problem, name)?;
    let cx = particles.add_column("b_x", 0.0);
    let cy = particles.add_column("b_y", 0.0);
    let n = particles.len();
    let mut bx = vec![0.0; n];
    let mut by = vec![0.0; n];
    for p in 0..n {
        let rho = particles.m[p] / initial_volume[p];
        let b = field.field(particles.x[p], particles.y[p]);
        bx[p] = b[0] / rho;
        by[p] = b[1] / rho;
    }
    particles.column_mut(cx).copy_from_slice(&bx);
    particles.column_mut(cy).copy_from_slice(&by);
    let g = ctx.grid;
    Ok(Some(Box::new(MomentRuntime {
        cols: [cx, cy],
        solver,
        phi: g.field(Stagger::Node),
        rhs: g.field(Stagger::Node),
        gx: g.field(Stagger::Cell),
        gy: g.field(Stagger::Cell),
        ws: DepositWorkspace::default(),
        grad: Default::default(),
        integration: ctx.integration,
        solves: 0,
        iterations: 0,
        worst_residual: 0.0,
    })))
}

#[derive(Debug)]
struct MomentRuntime {
    cols: [Column; 2],
    solver: Option<Box<dyn PoissonRuntime>>,
    phi: Vec<f64>,
    rhs: Vec<f64>,
    gx: Vec<f64>,
    gy: Vec<f64>,
    ws: DepositWorkspace,
    /// `∂u/∂x, ∂v/∂x, ∂u/∂y, ∂v/∂y` at the particles.
    grad: [Vec<f64>; 4],
    /// The step form of the moments' update (explicit, or Cayley under the
    /// midpoint integration).
    integration: Integration,
    solves: u64,
    iterations: u64,
    worst_residual: f64,
}

impl MomentRuntime {
    fn clean(
        &mut self,
        grid: &Grid,
        time: f64,
        b: &mut crate::state::CellVector,
    ) -> Result<(), SimulationError> {
        let Some(solver) = self.solver.as_mut() else {
            return Ok(());
        };
        node_divergence(grid, &b.x, &b.y, &mut self.rhs);
        // Round-off of the divergence: ~1e-14 of |B|/Δ per node.
        let nodes = (grid.x.n * grid.y.n) as f64;
        let bnorm =
            (b.x.iter().chain(&b.y).map(|v| v * v).sum::<f64>() / b.x.len() as f64 * nodes).sqrt();
        let floor = 1e-13 * bnorm / grid.x.d.min(grid.y.d);
        let rep = solver.solve(grid, &self.rhs, &mut self.phi, floor);
        self.solves += 1;
        self.iterations += rep.iterations as u64;
        self.worst_residual = self.worst_residual.max(rep.residual);
        if !rep.converged {
            return Err(SimulationError {
                step: 0,
                time,
                place: "the whole grid".into(),
                quantity: "Poisson residual".into(),
                value: rep.residual,
                hint: format!(
                    "the Poisson solve stopped after {} iterations: with cg, raise magnetic.poisson.max_iterations or loosen magnetic.poisson.tolerance; with fft (a direct solve) the right side is not a divergence, which is a bug to report",
                    rep.iterations
                ),
            });
        }
        cell_gradient(grid, &self.phi, &mut self.gx, &mut self.gy);
        for k in 0..b.x.len() {
            b.x[k] -= self.gx[k];
            b.y[k] -= self.gy[k];
        }
        crate::mhd::fill_field(grid, b);
        Ok(())
    }
}

impl MagneticRuntime for MomentRuntime {
    fn project(
        &mut self,
        ctx: &MagneticContext,
        particles: &Particles,
        state: &mut GridState,
    ) -> Result<(), SimulationError> {
        let grid = ctx.grid;
        let mut b = state
            .magnetic
            .take()
            .expect("a magnetic scene allocates the field");
        ctx.transfers.deposit(
            grid,
            Stagger::Cell,
            (&particles.x, &particles.y),
            &[
                Source::scaled(particles.column(self.cols[0]), &particles.m),
                Source::scaled(particles.column(self.cols[1]), &particles.m),
            ],
            &mut [&mut b.x, &mut b.y],
            &mut self.ws,
        );
        // Even images at walls, as the field's ghost cells (crate::mhd::fill_field).
        grid.fold(Stagger::Cell, &mut b.x, None);
        grid.fold(Stagger::Cell, &mut b.y, None);
        let area = grid.cell_area();
        for k in 0..b.x.len() {
            let v = state.cell_volume.as_ref().map_or(area, |v| v[k]);
            let v = if v > 0.0 { v } else { area };
            b.x[k] /= v;
            b.y[k] /= v;
        }
        crate::mhd::fill_field(grid, &mut b);
        let r = self.clean(grid, ctx.time, &mut b);
        state.magnetic = Some(b);
        r
    }

    fn advance(
        &mut self,
        ctx: &MagneticContext,
        particles: &mut Particles,
        _state: &GridState,
    ) -> Result<(), SimulationError> {
        let n = particles.len();
        for g in self.grad.iter_mut() {
            g.resize(n, 0.0);
        }
        let [ux, vx, uy, vy] = &mut self.grad;
        ctx.transfers.gather_gradient(
            ctx.grid,
            Stagger::Node,
            (&particles.x, &particles.y),
            &ctx.drift,
            &mut [ux, vx],
            &mut [uy, vy],
        );
        let dt = ctx.dt;
        let (_, [bx, by]) = particles.split_columns_mut(self.cols);
        let form = self.integration;
        for p in 0..n {
            let (x, y) = (bx[p], by[p]);
            let [dx, dy] = form.step_increment(dt, [ux[p], uy[p], vx[p], vy[p]], [x, y]);
            bx[p] = x + dx;
            by[p] = y + dy;
        }
        Ok(())
    }

    fn save_state(&self, out: &mut StateSection) {
        // The moments themselves are particle columns. The projection's
        // last potential is the next solve's initial guess.
        out.put_f64s("phi", &self.phi);
        out.put_u64("solves", self.solves);
        out.put_u64("iterations", self.iterations);
        out.put_f64("worst_residual", self.worst_residual);
    }

    fn load_state(&mut self, saved: &StateSection) -> Result<(), StateError> {
        saved.restore_f64s("phi", &mut self.phi)?;
        self.solves = saved.u64("solves")?;
        self.iterations = saved.u64("iterations")?;
        self.worst_residual = saved.f64("worst_residual")?;
        Ok(())
    }

    fn counters(&self) -> BTreeMap<String, f64> {
        if self.solver.is_none() {
            return BTreeMap::new();
        }
        BTreeMap::from([
            ("poisson_solves".to_string(), self.solves as f64),
            ("poisson_iterations".to_string(), self.iterations as f64),
            ("poisson_worst_residual".to_string(), self.worst_residual),
        ])
    }
}
