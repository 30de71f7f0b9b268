//! The simulation: its state, how it is assembled from a scenario, and the
//! step that runs the cycle's phases in order.

use super::affine::Affine;
use super::grid_to_particles::G2pWorkspace;
use super::magnetic::MagneticRecord;
use super::plan::{StepPlan, VolumePlacement};
use super::push::Outflowed;
use super::split::Splitter;
use super::timing::{Phase, PhaseTimes};
use crate::error::{ScenarioError, SimulationError};
use crate::grid::{Boundary, Grid, Stagger};
use crate::particles::{seeding, Particles, SortWorkspace};
use crate::plugin::BuildContext;
use crate::plugins::grid_solver::GridSolverRuntime;
use crate::plugins::magnetic::MagneticRuntime;
use crate::plugins::problem::{Observation, ProblemRuntime};
use crate::plugins::volume::VolumeRuntime;
use crate::scenario::{EnergyShare, Integration, Scenario};
use crate::state::{FloorCounts, Floors, GridState};
use crate::transfer::{DepositWorkspace, Transfers};
use std::collections::BTreeMap;
use std::time::Instant;

/// A running simulation.
#[derive(Debug)]
pub struct Simulation {
    /// Grid geometry.
    pub grid: Grid,
    /// The particles.
    pub particles: Particles,
    /// Grid fields of the latest projection.
    pub state: GridState,
    /// Adiabatic index.
    pub gamma: f64,
    /// Courant number.
    pub cfl: f64,
    /// Step growth cap.
    pub dt_growth: f64,
    /// Smallest acceptable step.
    pub dt_min: f64,
    /// PIC fraction of the velocity update.
    pub pic_fraction: f64,
    /// The affine velocity transfer, when the particles carry one
    /// (`particles.affine`; fixed at build: it owns particle columns).
    pub(crate) affine: Option<Affine>,
    /// How the step advances the flow in time.
    pub integration: Integration,
    /// Steps between reorderings of the particles by cell (0: never). The
    /// sort's work arrays are sized when the simulation is built, if this
    /// is not 0 then; set later, the first sort sizes them.
    pub sort_every: u64,
    /// Particle splitting and merging, when the scene asks for either
    /// (`particles.split`, `particles.merge`).
    pub(crate) split: Option<Splitter>,
    /// How a cell's pressure work is shared among its particles.
    pub energy_share: EnergyShare,
    /// Whether any side is an outflow (open) boundary.
    pub open_boundaries: bool,
    /// Whether the kinetic energy the grid gains but the particles do not is
    /// given to the particles as heat (exact total-energy conservation).
    pub heat_kinetic_deficit: bool,
    /// Simulated time.
    pub time: f64,
    /// Completed steps.
    pub step: u64,
    /// Last step size before any cut to an output time (the growth cap's reference).
    pub last_dt: Option<f64>,
    /// Floor uses so far.
    pub floor_counts: FloorCounts,
    /// Totals that left through outflow boundaries.
    pub outflowed: Outflowed,
    /// Wall time per phase.
    pub phases: PhaseTimes,
    /// `∇·B` and magnetic energy over the run (magnetic scenes only).
    pub magnetic_record: Option<MagneticRecord>,
    /// The problem (initial state, observation, errors).
    pub problem: Box<dyn ProblemRuntime>,
    /// Floors, if the scenario asks for them (fixed at build: the plan
    /// depends on them).
    pub(super) floors: Option<Floors>,
    /// Whether `state` describes the particles as they are now.
    pub(crate) grid_current: bool,
    pub(crate) transfers: Box<dyn Transfers>,
    pub(crate) solver: Box<dyn GridSolverRuntime>,
    pub(crate) volume: Option<Box<dyn VolumeRuntime>>,
    pub(crate) magnetic: Option<Box<dyn MagneticRuntime>>,
    /// Which phases run fused into the grid → particle pass.
    pub(super) plan: StepPlan,
    pub(super) deposit_ws: DepositWorkspace,
    pub(super) g2p: G2pWorkspace,
    pub(crate) sort: SortWorkspace,
    /// The time-centred node velocity the magnetic carriers drift with
    /// under [`Integration::Midpoint`] (empty otherwise).
    pub(super) drift: [Vec<f64>; 2],
}

impl Simulation {
    /// Assembles a simulation from a validated scenario: builds every plugin and
    /// loads the particles on an `n × n` lattice per cell.
    pub fn new(scn: &Scenario) -> Result<Self, ScenarioError> {
        let grid = scn.build_grid();
        let ctx = BuildContext {
            grid: &grid,
            gamma: scn.eos.gamma,
            particles_per_cell: scn.particles.per_cell,
            t_end: scn.time.t_end,
            integration: scn.time.integration,
        };
        let transfers = scn.kernel.build()?;
        let problem = scn.problem.build(&ctx)?;
        let solver = scn.grid_solver.build(&ctx)?;
        let (particles, v0) = seeding::seed(scn, &grid, problem.as_ref())?;
        let mut particles = particles;
        let volume = match &scn.volume {
            Some(v) => v.build(&ctx, &mut particles, &v0)?,
            None => None,
        };
        let magnetic = match &scn.magnetic {
            Some(m) => m.build(&ctx, problem.as_ref(), &mut particles, &v0)?,
            None => None,
        };
        if magnetic.is_none() && problem.magnetic().is_some() {
            return Err(ScenarioError::invalid(
                "magnetic",
                "is missing or \"none\", but the problem has a magnetic field",
                "add a magnetic strategy, e.g. \"magnetic\": {\"type\": \"vector_potential_moving_grid\"}",
            ));
        }
        if scn.particles.split.is_some() && volume.is_none() {
            return Err(ScenarioError::invalid(
                "particles.split",
                "needs a volume update: a split divides the particle's domain, which only a volume update keeps",
                "add \"volume\": {\"type\": \"deformation_gradient\"} (or \"trace_only\"), or remove \"split\"",
            ));
        }
        let affine = scn
            .particles
            .affine
            .then(|| Affine::build(&grid, transfers.as_ref(), &mut particles))
            .transpose()?;
        let state = GridState::new(&grid, volume.is_some(), magnetic.is_some());
        let plan = StepPlan::for_scene(
            volume.as_deref(),
            magnetic.is_some(),
            scn.floors.and_then(|f| f.specific_energy).is_some(),
        );
        let mut sim = Simulation {
            grid,
            particles,
            state,
            gamma: scn.eos.gamma,
            cfl: scn.time.cfl,
            dt_growth: scn.time.dt_growth,
            dt_min: scn.time.dt_min,
            pic_fraction: scn.particles.pic_fraction,
            affine,
            integration: scn.time.integration,
            sort_every: scn.particles.sort_every,
            split: Splitter::new(scn.particles.split, scn.particles.merge),
            energy_share: scn.particles.energy_share,
            heat_kinetic_deficit: scn.particles.heat_kinetic_deficit,
            open_boundaries: [
                scn.boundaries.left,
                scn.boundaries.right,
                scn.boundaries.bottom,
                scn.boundaries.top,
            ]
            .contains(&Boundary::Outflow),
            time: 0.0,
            step: 0,
            last_dt: None,
            floor_counts: FloorCounts::default(),
            outflowed: Outflowed::default(),
            phases: PhaseTimes::default(),
            magnetic_record: magnetic.is_some().then(MagneticRecord::default),
            problem,
            floors: scn.floors,
            grid_current: false,
            transfers,
            solver,
            volume,
            magnetic,
            plan,
            deposit_ws: DepositWorkspace::default(),
            g2p: G2pWorkspace::default(),
            sort: SortWorkspace::default(),
            drift: [Vec::new(), Vec::new()],
        };
        sim.size_sort_buffers();
        sim.refresh_grid().map_err(|e| {
            ScenarioError::invalid("magnetic", e.to_string(), "check the initial field")
        })?;
        Ok(sim)
    }

    /// Advances one step, not past `t_limit`. Returns the step size.
    pub fn step(&mut self, t_limit: f64) -> Result<f64, SimulationError> {
        self.require_particles()?;
        // Particles → grid and the magnetic field on it (unless current).
        self.refresh_grid()?;
        self.grid_current = false;
        let dt = self.timed(Phase::GridSolve, |s| s.time_step(t_limit))?;
        self.timed(Phase::GridSolve, |s| s.lagrangian_phase(dt));
        // Grid → particles, with the volume update and the push's moves
        // where the plan fuses them into the pass.
        let moved = self.grid_to_particles(dt)?;
        if self.plan.volume == VolumePlacement::AfterPass {
            self.timed(Phase::Volume, |s| s.update_volumes(dt))?;
        }
        if self.magnetic.is_some() {
            self.timed(Phase::Magnetic, |s| s.advance_magnetic(dt))?;
        }
        match moved {
            Some(moved) => self.finish_push(moved)?,
            None => self.push_particles(dt)?,
        }
        if self.split.is_some() {
            self.timed(Phase::Sort, |s| s.split_particles())?;
        }
        self.time += dt;
        self.step += 1;
        if self.sort_every > 0 && self.step.is_multiple_of(self.sort_every) {
            self.timed(Phase::Sort, |s| s.sort_particles());
        }
        Ok(dt)
    }

    /// Steps until `t` (to within 1e-12 of it, relative).
    pub fn advance_to(&mut self, t: f64) -> Result<(), SimulationError> {
        while t - self.time > 1e-12 * t.abs().max(1e-300) {
            self.step(t)?;
        }
        Ok(())
    }

    /// Re-projects the particles to the grid (particles → grid and the
    /// magnetic field), so that the grid state describes the particles at
    /// the current time.
    pub fn refresh_grid(&mut self) -> Result<(), SimulationError> {
        if !self.grid_current {
            self.timed(Phase::ParticlesToGrid, |s| s.particles_to_grid());
            if self.magnetic.is_some() {
                self.timed(Phase::Magnetic, |s| s.project_magnetic())?;
            }
            self.grid_current = true;
        }
        Ok(())
    }

    /// Runs `f` and adds its wall time to `phase`: the one place the
    /// cycle's phases are timed (the grid → particle pass shares its time
    /// among the phases it fuses, see [`PhaseTimes::add_pass`]).
    pub(super) fn timed<R>(&mut self, phase: Phase, f: impl FnOnce(&mut Self) -> R) -> R {
        let start = Instant::now();
        let r = f(self);
        self.phases.add_since(phase, start);
        r
    }

    /// The kernel transfers (for diagnostics and plugins).
    pub fn transfers(&self) -> &dyn Transfers {
        self.transfers.as_ref()
    }

    /// The floors the scenario asked for.
    pub fn floors(&self) -> Option<Floors> {
        self.floors
    }

    /// Particles split so far (each into four), when the scene splits.
    pub fn particles_split(&self) -> Option<u64> {
        self.split
            .as_ref()
            .and_then(|s| s.min_per_cell.map(|_| s.splits))
    }

    /// Pairs of particles merged so far, when the scene merges.
    pub fn particles_merged(&self) -> Option<u64> {
        self.split
            .as_ref()
            .and_then(|s| s.max_per_cell.map(|_| s.merges))
    }

    /// How often the grid solver's limiters acted.
    pub fn limiter_uses(&self) -> u64 {
        self.solver.limiter_uses()
    }

    /// The grid solver's safeguard counts.
    pub fn solver_counters(&self) -> BTreeMap<String, f64> {
        self.solver.counters()
    }

    /// The magnetic strategy's counters (empty for a hydrodynamic scene).
    pub fn magnetic_counters(&self) -> BTreeMap<String, f64> {
        self.magnetic
            .as_ref()
            .map(|m| m.counters())
            .unwrap_or_default()
    }

    fn observation(&self) -> Observation<'_> {
        Observation {
            time: self.time,
            step: self.step,
            grid: &self.grid,
            state: &self.state,
            particles: &self.particles,
            gamma: self.gamma,
        }
    }

    /// Lets the problem observe the current state (after every step).
    pub fn observe(&mut self) {
        let obs = Observation {
            time: self.time,
            step: self.step,
            grid: &self.grid,
            state: &self.state,
            particles: &self.particles,
            gamma: self.gamma,
        };
        self.problem.observe(&obs);
    }

    /// The problem's error measures for the current state (call after [`Simulation::refresh_grid`]).
    pub fn problem_errors(&self) -> BTreeMap<String, f64> {
        self.problem.errors(&self.observation())
    }

    /// What each of `errors` (those of [`Self::problem_errors`]) measured
    /// against a stored solution is measured against.
    pub fn problem_error_references(
        &self,
        errors: &BTreeMap<String, f64>,
    ) -> BTreeMap<String, String> {
        self.problem.error_references(&self.observation(), errors)
    }

    /// The problem's principal error measure (a key of [`Self::problem_errors`]).
    pub fn primary_error(&self) -> Option<&'static str> {
        self.problem.primary_error()
    }

    /// Replaces the particles (e.g. by a copy of an earlier state) and
    /// marks the grid projection stale, so the next `refresh_grid` projects
    /// them. The plugins' own state (moving-grid markers) is not rolled back.
    pub fn replace_particles(&mut self, particles: Particles) {
        self.particles = particles;
        self.grid_current = false;
        self.size_sort_buffers();
    }

    /// Gives the sort's work arrays their size (and their memory pages)
    /// for the particles there are now, when the scene sorts: the first
    /// sort, else, pays for them inside a step.
    pub(crate) fn size_sort_buffers(&mut self) {
        if self.sort_every > 0 {
            self.sort.size_for(&self.particles, &self.grid);
        }
    }

    /// Reorders the particles by the cell that holds them (see
    /// [`SortWorkspace::sort`]).
    fn sort_particles(&mut self) {
        self.sort.sort(&self.grid, &mut self.particles);
    }

    /// Every particle left through the outflow sides: nothing to step.
    fn require_particles(&self) -> Result<(), SimulationError> {
        if self.particles.is_empty() {
            return Err(self.fail(
                "the whole domain".into(),
                "particles",
                0.0,
                "every particle left through the outflow sides: end the run earlier or close the boundaries",
            ));
        }
        Ok(())
    }

    /// The error of a failed step at `place`.
    pub(super) fn fail(
        &self,
        place: String,
        quantity: &str,
        value: f64,
        hint: &str,
    ) -> SimulationError {
        SimulationError {
            step: self.step,
            time: self.time,
            place,
            quantity: quantity.to_string(),
            value,
            hint: hint.to_string(),
        }
    }

    /// A cell named by its logical indices and centre (storage index `k`).
    pub(super) fn cell_name(&self, k: usize) -> String {
        let nxs = self.grid.x.len(Stagger::Cell);
        let (i, j) = (k % nxs, k / nxs);
        format!(
            "cell ({}, {}) at ({:.4}, {:.4})",
            i as isize - crate::grid::GHOST as isize,
            j as isize - crate::grid::GHOST as isize,
            self.grid.x.position(i, Stagger::Cell),
            self.grid.y.position(j, Stagger::Cell)
        )
    }
}
