//! The simulation and its time step: the four-step particle-in-cell cycle.
//!
//! 1. particles → grid (mass, momentum, energy, volume);
//! 2. magnetic field on the grid (the magnetic strategy);
//! 0. time step from the projected state;
//! 3. Lagrangian phase on the fixed grid (the grid solver);
//! 4. grid → particles (FLIP increments, optional PIC blend);
//! 5. volume update;
//! 6. magnetic advance;
//! 7. particle push with the grid velocity, and particle boundaries.
//!
//! Steps 4, 5 (for a volume update with a per-piece form) and 7's moves (when
//! no magnetic advance or energy floor comes between) run together on each
//! piece of particles, while the piece is in cache; the results are the
//! same bits as the steps one after the other.

use crate::buffers::{chunked, pieces_of, recycle, with_reusable};
use crate::checkpoint::{StateError, StateSection};
use crate::error::{ScenarioError, SimulationError};
use crate::grid::{Boundary, Grid, Stagger};
use crate::particles::Particles;
use crate::plugin::{
    BuildContext, GradientVelocity, GridSolverRuntime, MagneticContext, MagneticRuntime,
    Observation, ProblemRuntime, VolumeContext, VolumePieces, VolumeRuntime,
};
use crate::scenario::{EnergyShare, Scenario};
use crate::state::{derive_primitives, FloorCounts, Floors, GridState};
use crate::transfer::{DepositWorkspace, PreparedFields, Source, Transfers};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// Seconds spent in each phase of the cycle.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct PhaseTimes {
    /// Particles → grid, including the derivation of primitives.
    pub p2g: f64,
    /// Magnetic projection and advance.
    pub magnetic: f64,
    /// Time-step estimate and grid solve.
    pub grid_solve: f64,
    /// Grid → particles.
    pub g2p: f64,
    /// Volume update. For an update done piece by piece inside the grid →
    /// particle pass, its share of that pass's wall time (by the summed
    /// per-piece times).
    pub volume: f64,
    /// Particle push and boundaries. When the push runs inside the grid →
    /// particle pass, its share of that pass's wall time (as for `volume`)
    /// plus the removals after it.
    pub push: f64,
    /// Reordering the particles by cell (`particles.sort_every`).
    pub sort: f64,
    /// What a run computes after each step outside the cycle: totals,
    /// minima, the problem's observation, the history row (filled by the
    /// run loop).
    pub diagnostics: f64,
    /// Writing the snapshots and history of the output times and the
    /// periodic checkpoints (filled by the run loop; the final writes of a
    /// run that stops or fails are not counted).
    pub output: f64,
}

impl PhaseTimes {
    /// The phases in declaration order (for checkpoints).
    pub fn to_array(&self) -> [f64; 9] {
        [
            self.p2g,
            self.magnetic,
            self.grid_solve,
            self.g2p,
            self.volume,
            self.push,
            self.sort,
            self.diagnostics,
            self.output,
        ]
    }

    /// The inverse of [`to_array`](Self::to_array).
    pub fn from_array(t: &[f64; 9]) -> PhaseTimes {
        let [p2g, magnetic, grid_solve, g2p, volume, push, sort, diagnostics, output] = *t;
        PhaseTimes {
            p2g,
            magnetic,
            grid_solve,
            g2p,
            volume,
            push,
            sort,
            diagnostics,
            output,
        }
    }
}

/// Totals removed through outflow boundaries.
#[derive(Debug, Clone, Copy, Default)]
pub struct Outflowed {
    /// Mass.
    pub mass: f64,
    /// Momentum x.
    pub momentum_x: f64,
    /// Momentum y.
    pub momentum_y: f64,
    /// Kinetic plus internal energy.
    pub energy: f64,
    /// Work done on the gas by the pressure outside open (outflow) sides,
    /// measured on the grid as the step's total energy change there.
    pub boundary_work: f64,
}

#[derive(Debug, Default)]
struct Scratch {
    /// The end-of-step node velocity at the particles (for the push).
    ul: Vec<f64>,
    vl: Vec<f64>,
    /// Cell fields of work per unit energy or mass, and viscous work per
    /// unit mass.
    work: Vec<f64>,
    visc: Vec<f64>,
    /// Node field of heat owed to particles.
    heat_nodes: Vec<f64>,
    /// The node and cell fields of the grid → particle step, prepared.
    node_fields: PreparedFields,
    cell_fields: PreparedFields,
    /// The velocity gradient at the particles, for a volume update that
    /// asks for it: ∂u/∂x, ∂u/∂y, ∂v/∂x, ∂v/∂y; and the time-centred node
    /// velocity when that is the one differentiated.
    grad: [Vec<f64>; 4],
    centred: [Vec<f64>; 2],
    keep: Vec<bool>,
    /// Counting sort by cell: each particle's cell, the cells' offsets, the
    /// new order, and a column buffer.
    sort_cell: Vec<u32>,
    sort_offsets: Vec<usize>,
    sort_order: Vec<u32>,
    sort_column: crate::particles::ColumnBuf,
    /// The pool size and piece needs (heat, gradient, push) every worker's
    /// piece buffers were last sized for (see
    /// [`Simulation::interpolate_to_particles`]).
    pieces_sized: Option<(usize, (bool, bool, bool))>,
    /// The grid → particle pass's lists of column pieces, kept empty
    /// between steps so that the pass allocates nothing (see
    /// [`crate::buffers::recycle`]): the volume update's columns, the
    /// pieces, and the volume columns of every piece.
    volume_columns: Vec<&'static mut [f64]>,
    pieces: Vec<Piece<'static>>,
    piece_columns: Vec<&'static mut [f64]>,
}

/// One piece of the grid → particle pass: positions, push flags, velocity
/// and energy, the node velocity at the particles, the velocity gradient.
type Piece<'a> = (
    [&'a mut [f64]; 2],
    &'a mut [bool],
    [&'a mut [f64]; 3],
    [&'a mut [f64]; 2],
    [&'a mut [f64]; 4],
);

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
    /// Steps between reorderings of the particles by cell (0: never). The
    /// sort's work arrays are sized when the simulation is built, if this
    /// is not 0 then; set later, the first sort sizes them.
    pub sort_every: u64,
    /// How a cell's pressure work is shared among its particles.
    pub energy_share: EnergyShare,
    /// Whether any side is an outflow (open) boundary.
    pub open_boundaries: bool,
    /// Whether `state` describes the particles as they are now.
    grid_current: bool,
    /// Whether the kinetic energy the grid gains but the particles do not is
    /// given to the particles as heat (exact total-energy conservation).
    pub heat_kinetic_deficit: bool,
    /// Simulated time.
    pub time: f64,
    /// Completed steps.
    pub step: u64,
    /// Last step size before any cut to an output time (the growth cap's reference).
    pub last_dt: Option<f64>,
    /// Floors, if the scenario asks for them.
    pub floors: Option<Floors>,
    /// Floor uses so far.
    pub floor_counts: FloorCounts,
    /// Totals that left through outflow boundaries.
    pub outflowed: Outflowed,
    /// Wall time per phase.
    pub phases: PhaseTimes,
    /// The problem (initial state, observation, errors).
    pub problem: Box<dyn ProblemRuntime>,
    transfers: Box<dyn Transfers>,
    solver: Box<dyn GridSolverRuntime>,
    volume: Option<Box<dyn VolumeRuntime>>,
    magnetic: Option<Box<dyn MagneticRuntime>>,
    /// `∇·B` and magnetic energy over the run (magnetic scenes only).
    pub magnetic_record: Option<MagneticRecord>,
    deposit_ws: DepositWorkspace,
    scratch: Scratch,
    /// Whether the push may run inside the grid → particle pieces (false
    /// only in tests that compare it with the push after the pass).
    push_in_pass: bool,
}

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
    /// Assembles a simulation from a validated scenario: builds every plugin and
    /// loads the particles on an `n × n` lattice per cell.
    pub fn new(scn: &Scenario) -> Result<Self, ScenarioError> {
        let grid = scn.build_grid();
        let ctx = BuildContext {
            grid: &grid,
            gamma: scn.eos.gamma,
            particles_per_cell: scn.particles.per_cell,
            t_end: scn.time.t_end,
        };
        let transfers = scn.kernel.build()?;
        let problem = scn.problem.build(&ctx)?;
        let solver = scn.grid_solver.build(&ctx)?;
        let (particles, v0) = load_particles(scn, &grid, problem.as_ref())?;
        let mut particles = particles;
        let volume = match &scn.volume {
            Some(v) => v.build(&mut particles, &v0)?,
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
        let state = GridState::new(&grid, volume.is_some(), magnetic.is_some());
        let mut sim = Simulation {
            grid,
            particles,
            state,
            gamma: scn.eos.gamma,
            cfl: scn.time.cfl,
            dt_growth: scn.time.dt_growth,
            dt_min: scn.time.dt_min,
            pic_fraction: scn.particles.pic_fraction,
            sort_every: scn.particles.sort_every,
            energy_share: scn.particles.energy_share,
            heat_kinetic_deficit: scn.particles.heat_kinetic_deficit,
            open_boundaries: [
                scn.boundaries.left,
                scn.boundaries.right,
                scn.boundaries.bottom,
                scn.boundaries.top,
            ]
            .contains(&Boundary::Outflow),
            grid_current: false,
            time: 0.0,
            step: 0,
            last_dt: None,
            floors: scn.floors,
            floor_counts: FloorCounts::default(),
            outflowed: Outflowed::default(),
            phases: PhaseTimes::default(),
            problem,
            transfers,
            solver,
            volume,
            magnetic_record: magnetic.is_some().then(MagneticRecord::default),
            magnetic,
            deposit_ws: DepositWorkspace::default(),
            scratch: Scratch::default(),
            push_in_pass: true,
        };
        sim.size_sort_buffers();
        sim.refresh_grid().map_err(|e| {
            ScenarioError::invalid("magnetic", e.to_string(), "check the initial field")
        })?;
        Ok(sim)
    }

    /// The kernel transfers (for diagnostics and plugins).
    pub fn transfers(&self) -> &dyn Transfers {
        self.transfers.as_ref()
    }

    /// How often the grid solver's limiters acted.
    pub fn limiter_uses(&self) -> u64 {
        self.solver.limiter_uses()
    }

    /// The grid solver's safeguard counts.
    pub fn solver_counters(&self) -> std::collections::BTreeMap<String, f64> {
        self.solver.counters()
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
    pub fn problem_errors(&self) -> std::collections::BTreeMap<String, f64> {
        self.problem.errors(&self.observation())
    }

    /// The problem's principal error measure (a key of [`Self::problem_errors`]).
    pub fn primary_error(&self) -> Option<&'static str> {
        self.problem.primary_error()
    }

    /// Replaces the particles (e.g. by a copy of an earlier state) and
    /// marks the grid projection stale, so the next `refresh_grid` projects
    /// them. The plugins' own state (moving-grid markers) is not rolled back.
    pub fn replace_particles(&mut self, particles: crate::particles::Particles) {
        self.particles = particles;
        self.grid_current = false;
        self.size_sort_buffers();
    }

    /// Everything a checkpoint needs to continue this simulation bit for
    /// bit, as named sections: `simulation` (time, step, counters),
    /// `particles`, `grid` (every field of the current projection, which
    /// is made first if stale) and one per plugin runtime.
    pub fn save_state(&mut self) -> Result<BTreeMap<String, StateSection>, SimulationError> {
        self.refresh_grid()?;
        let mut sim = StateSection::new();
        sim.put_f64("time", self.time);
        sim.put_u64("step", self.step);
        sim.put_f64s("last_dt", self.last_dt.as_slice());
        sim.put_u64("floor_uses", self.floor_counts.specific_energy);
        sim.put_f64("floor_energy_added", self.floor_counts.energy_added);
        let o = &self.outflowed;
        sim.put_f64s(
            "outflowed",
            &[
                o.mass,
                o.momentum_x,
                o.momentum_y,
                o.energy,
                o.boundary_work,
            ],
        );
        sim.put_f64s("phases", &self.phases.to_array());
        if let Some(r) = &self.magnetic_record {
            sim.put_u64("magnetic_projections", r.projections);
            sim.put_f64s(
                "magnetic_record",
                &[
                    r.latest.max_rel,
                    r.latest.l2_rel,
                    r.max_rel,
                    r.l2_rel,
                    r.energy_initial,
                    r.energy,
                ],
            );
        }
        let mut particles = StateSection::new();
        self.particles.save(&mut particles);
        let mut grid = StateSection::new();
        self.state.save(&mut grid);
        let mut solver = StateSection::new();
        self.solver.save_state(&mut solver);
        let mut problem = StateSection::new();
        self.problem.save_state(&mut problem);
        let mut out = BTreeMap::from([
            ("simulation".to_string(), sim),
            ("particles".to_string(), particles),
            ("grid".to_string(), grid),
            ("grid_solver".to_string(), solver),
            ("problem".to_string(), problem),
        ]);
        if let Some(v) = &self.volume {
            let mut s = StateSection::new();
            v.save_state(&mut s);
            out.insert("volume".into(), s);
        }
        if let Some(m) = &self.magnetic {
            let mut s = StateSection::new();
            m.save_state(&mut s);
            out.insert("magnetic".into(), s);
        }
        Ok(out)
    }

    /// The names of the sections [`save_state`](Self::save_state) writes
    /// for this scene.
    pub fn state_sections(&self) -> Vec<&'static str> {
        let mut names = vec!["simulation", "particles", "grid", "grid_solver", "problem"];
        if self.volume.is_some() {
            names.push("volume");
        }
        if self.magnetic.is_some() {
            names.push("magnetic");
        }
        names
    }

    /// Restores what [`save_state`](Self::save_state) saved into a
    /// simulation freshly built from the same scenario. On error, names the
    /// section that did not fit.
    pub fn load_state(
        &mut self,
        saved: &BTreeMap<String, StateSection>,
    ) -> Result<(), (String, StateError)> {
        let section = |name: &str| {
            saved
                .get(name)
                .ok_or_else(|| (name.to_string(), StateError::new("(section)", "is missing")))
        };
        let named = |name: &'static str| move |e: StateError| (name.to_string(), e);
        let s = section("simulation")?;
        let sim_err = named("simulation");
        self.time = s.f64("time").map_err(sim_err)?;
        self.step = s.u64("step").map_err(sim_err)?;
        self.last_dt = s.f64s("last_dt").map_err(sim_err)?.first().copied();
        self.floor_counts = FloorCounts {
            specific_energy: s.u64("floor_uses").map_err(sim_err)?,
            energy_added: s.f64("floor_energy_added").map_err(sim_err)?,
        };
        let [mass, momentum_x, momentum_y, energy, boundary_work] = s
            .f64s_of_len("outflowed", 5)
            .map_err(sim_err)?
            .try_into()
            .expect("five values");
        self.outflowed = Outflowed {
            mass,
            momentum_x,
            momentum_y,
            energy,
            boundary_work,
        };
        self.phases = PhaseTimes::from_array(
            s.f64s_of_len("phases", 9)
                .map_err(sim_err)?
                .try_into()
                .expect("nine values"),
        );
        if let Some(r) = self.magnetic_record.as_mut() {
            let [max_now, l2_now, max_rel, l2_rel, energy_initial, energy] = s
                .f64s_of_len("magnetic_record", 6)
                .map_err(sim_err)?
                .try_into()
                .expect("six values");
            *r = MagneticRecord {
                projections: s.u64("magnetic_projections").map_err(sim_err)?,
                latest: crate::mhd::DivergenceMeasure {
                    max_rel: max_now,
                    l2_rel: l2_now,
                },
                max_rel,
                l2_rel,
                energy_initial,
                energy,
            };
        }
        self.particles
            .load(section("particles")?)
            .map_err(named("particles"))?;
        // (A checkpoint may hold another number of particles than were built.)
        self.size_sort_buffers();
        self.state.load(section("grid")?).map_err(named("grid"))?;
        self.solver
            .load_state(section("grid_solver")?)
            .map_err(named("grid_solver"))?;
        self.problem
            .load_state(section("problem")?)
            .map_err(named("problem"))?;
        if let Some(v) = self.volume.as_mut() {
            v.load_state(section("volume")?).map_err(named("volume"))?;
        }
        if let Some(m) = self.magnetic.as_mut() {
            m.load_state(section("magnetic")?)
                .map_err(named("magnetic"))?;
        }
        // The saved grid is the projection of the saved particles.
        self.grid_current = true;
        Ok(())
    }

    /// Re-projects the particles to the grid (steps 1 and 2 only), so that the
    /// grid state describes the particles at the current time.
    pub fn refresh_grid(&mut self) -> Result<(), SimulationError> {
        if !self.grid_current {
            self.project_to_grid();
            self.project_magnetic()?;
            self.grid_current = true;
        }
        Ok(())
    }

    /// Step 1: particles → grid.
    fn project_to_grid(&mut self) {
        let t0 = Instant::now();
        let p = &self.particles;
        let s = &mut self.state;
        let pos = (p.x.as_slice(), p.y.as_slice());
        self.transfers.deposit(
            &self.grid,
            Stagger::Node,
            pos,
            &[
                Source::plain(&p.m),
                Source::scaled(&p.u, &p.m),
                Source::scaled(&p.v, &p.m),
            ],
            &mut [&mut s.node_mass, &mut s.node_u, &mut s.node_v],
            &mut self.deposit_ws,
        );
        // Cells: mass and internal energy, and the particle volume when a
        // volume update keeps one.
        let (volume, nc) = match (self.volume.as_ref(), s.cell_volume.as_mut()) {
            (Some(v), Some(cv)) => (Some((p.column(v.volume_column()), cv)), 3),
            _ => (None, 2),
        };
        let (volume_source, volume_out) = volume.unzip();
        let sources = [
            Source::plain(&p.m),
            Source::scaled(&p.e, &p.m),
            Source::plain(volume_source.unwrap_or_default()),
        ];
        let mut outs: [&mut [f64]; 3] = [
            &mut s.cell_mass,
            &mut s.cell_energy,
            volume_out.map_or(&mut [], |v| &mut v[..]),
        ];
        self.transfers.deposit(
            &self.grid,
            Stagger::Cell,
            pos,
            &sources[..nc],
            &mut outs[..nc],
            &mut self.deposit_ws,
        );
        let g = &self.grid;
        g.fold(Stagger::Node, &mut s.node_mass, None);
        g.fold(Stagger::Node, &mut s.node_u, Some(0));
        g.fold(Stagger::Node, &mut s.node_v, Some(1));
        g.fold(Stagger::Cell, &mut s.cell_mass, None);
        g.fold(Stagger::Cell, &mut s.cell_energy, None);
        if let Some(cv) = s.cell_volume.as_mut() {
            g.fold(Stagger::Cell, cv, None);
        }
        derive_primitives(g, s, self.gamma);
        self.phases.p2g += t0.elapsed().as_secs_f64();
    }

    /// Step 2: the magnetic field on the grid.
    fn project_magnetic(&mut self) -> Result<(), SimulationError> {
        if let Some(m) = self.magnetic.as_mut() {
            let t0 = Instant::now();
            let ctx = MagneticContext {
                grid: &self.grid,
                transfers: self.transfers.as_ref(),
                dt: 0.0,
                time: self.time,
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
            self.phases.magnetic += t0.elapsed().as_secs_f64();
        }
        Ok(())
    }

    /// The magnetic strategy's counters (empty for a hydrodynamic scene).
    pub fn magnetic_counters(&self) -> std::collections::BTreeMap<String, f64> {
        self.magnetic
            .as_ref()
            .map(|m| m.counters())
            .unwrap_or_default()
    }

    fn fail(&self, place: String, quantity: &str, value: f64, hint: &str) -> SimulationError {
        SimulationError {
            step: self.step,
            time: self.time,
            place,
            quantity: quantity.to_string(),
            value,
            hint: hint.to_string(),
        }
    }

    fn cell_name(&self, k: usize) -> String {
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

    /// Step 0: the time step, capped by growth and by `t_limit - time`.
    fn time_step(&mut self, t_limit: f64) -> Result<f64, SimulationError> {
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

    /// Steps until `t` (to within 1e-12 of it, relative).
    pub fn advance_to(&mut self, t: f64) -> Result<(), SimulationError> {
        while t - self.time > 1e-12 * t.abs().max(1e-300) {
            self.step(t)?;
        }
        Ok(())
    }

    /// Advances one step, not past `t_limit`. Returns the step size.
    pub fn step(&mut self, t_limit: f64) -> Result<f64, SimulationError> {
        if self.particles.is_empty() {
            return Err(self.fail(
                "the whole domain".into(),
                "particles",
                0.0,
                "every particle left through the outflow sides: end the run earlier or close the boundaries",
            ));
        }
        self.refresh_grid()?; // 1, 2 (unless already current)
        self.grid_current = false;
        let t0 = Instant::now();
        let dt = self.time_step(t_limit)?; // 0
        self.solver.advance(&self.grid, &mut self.state, dt); // 3
        if self.open_boundaries {
            self.outflowed.boundary_work += self.solver.boundary_work(&self.grid, &self.state);
        }
        self.phases.grid_solve += t0.elapsed().as_secs_f64();
        let push_in_pieces = self.push_in_pieces();
        // 4 (and 5 for a volume update done in pieces, 7's moves when
        // nothing between needs the old positions)
        let pushed = self.interpolate_to_particles(dt, push_in_pieces)?;
        let in_pieces = self.volume_in_pieces();
        if let Some(vol) = self.volume.as_mut().filter(|_| !in_pieces) {
            let t0 = Instant::now();
            let ctx = VolumeContext {
                grid: &self.grid,
                transfers: self.transfers.as_ref(),
                state: &self.state,
                dt,
                step: self.step,
                time: self.time,
                velocity_gradient: vol.wants_velocity_gradient().map(|_| {
                    let [a, b, c, d] = &self.scratch.grad;
                    [a.as_slice(), b, c, d]
                }),
            };
            vol.update(&ctx, &mut self.particles)?; // 5
            self.phases.volume += t0.elapsed().as_secs_f64();
        }
        if let Some(m) = self.magnetic.as_mut() {
            let t0 = Instant::now();
            let ctx = MagneticContext {
                grid: &self.grid,
                transfers: self.transfers.as_ref(),
                dt,
                time: self.time,
            };
            m.advance(&ctx, &mut self.particles, &self.state)
                .map_err(|mut e| {
                    e.step = self.step;
                    e
                })?; // 6
            self.phases.magnetic += t0.elapsed().as_secs_f64();
        }
        match pushed {
            Some((removed, non_finite)) => self.finish_push(removed, non_finite)?,
            None => self.push_particles(dt)?, // 7
        }
        self.time += dt;
        self.step += 1;
        if self.sort_every > 0 && self.step.is_multiple_of(self.sort_every) {
            self.sort_particles();
        }
        Ok(dt)
    }

    /// Gives the sort's work arrays their size (and their memory pages)
    /// before the first step: the first sort, else, pays for them inside
    /// a step, twice the time of a later one at 256² × 4.
    fn size_sort_buffers(&mut self) {
        if self.sort_every == 0 {
            return;
        }
        let (n, sc) = (self.particles.len(), &mut self.scratch);
        sc.sort_cell.resize(n, 0);
        sc.sort_offsets.resize(self.grid.x.n * self.grid.y.n + 1, 0);
        sc.sort_order.resize(n, 0);
        self.particles.fit_scratch(&mut sc.sort_column);
    }

    /// Reorders the particles by the cell that holds them (row by row; a
    /// stable counting sort, so particles of one cell keep their order and
    /// the result depends on the positions only, never on the thread count).
    fn sort_particles(&mut self) {
        let t0 = Instant::now();
        let sc = &mut self.scratch;
        order_by_cell(
            &self.grid,
            (&self.particles.x, &self.particles.y),
            &mut sc.sort_cell,
            &mut sc.sort_offsets,
            &mut sc.sort_order,
        );
        self.particles.permute(&sc.sort_order, &mut sc.sort_column);
        self.phases.sort += t0.elapsed().as_secs_f64();
    }

    /// Step 4: FLIP increments of velocity and energy, with the PIC blend;
    /// step 5 too for a volume update with a per-piece form, and step 7's
    /// moves when `push` (see [`Self::push_in_pieces`]).
    ///
    /// The node and cell fields are prepared once; then each piece of
    /// [`G2P_PIECE`] particles is gathered and updated while its increments
    /// are in cache (they never make a whole-particle array). A volume
    /// update with [`VolumeRuntime::pieces`] updates the piece right after,
    /// with the piece's velocity gradient, and with `push` the piece is then
    /// moved. Returns, with `push`, how many particles leave and whether a
    /// position is not finite, for [`Self::finish_push`].
    ///
    /// On an error the state is a partial step, as before but further on:
    /// the volume columns of every piece have been advanced, and with `push`
    /// every piece without a failed particle has moved (the error itself,
    /// and the failed particle's position in it, are those of the steps one
    /// after the other).
    fn interpolate_to_particles(
        &mut self,
        dt: f64,
        push: bool,
    ) -> Result<Option<(usize, bool)>, SimulationError> {
        let t0 = Instant::now();
        let n = self.particles.len();
        let sc = &mut self.scratch;
        // The node velocity at the particles, for the push: in each piece's
        // own buffer when the push is in the pieces, else whole arrays.
        for a in [&mut sc.ul, &mut sc.vl] {
            a.resize(if push { 0 } else { n }, 0.0);
        }
        let p = &mut self.particles;
        let s = &self.state;
        let (grid, transfers) = (&self.grid, self.transfers.as_ref());
        // The velocity gradient of a volume update comes with the node
        // gather, same stencils: of its first two fields (the end-of-step
        // velocity), or of two more (the time-centred velocity).
        let want = self
            .volume
            .as_ref()
            .and_then(|v| v.wants_velocity_gradient());
        // A volume update with a per-piece form runs inside the pass below,
        // with each piece's gradient; otherwise the gradient is kept for
        // the whole update after the pass.
        let volume_pieces = volume_pieces(&self.volume);
        let in_pieces = volume_pieces.is_some();
        let volume_columns = volume_pieces.map_or(&[][..], |v| v.columns());
        for g in &mut sc.grad {
            g.resize(if want.is_some() && !in_pieces { n } else { 0 }, 0.0);
        }
        let ng = if want.is_some() { 2 } else { 0 };
        // Heat per unit mass owed to the particles, as one node field:
        // ½|Δu_n|² for the kinetic deficit (the particle's own part is added
        // below) plus the grid solver's limiter heat h_n. Interpolated with
        // the node weights, Σ_p m_p Σ_n W f_n = Σ_n m_n f_n: exact totals.
        let heat = self.heat_kinetic_deficit;
        let limiter_heat = s.node_heat_active;
        let extra_heat = heat || limiter_heat;
        if extra_heat {
            sc.heat_nodes.clear();
            sc.heat_nodes
                .par_extend((0..s.node_du.len()).into_par_iter().map(|k| {
                    let kinetic = if heat {
                        0.5 * (s.node_du[k] * s.node_du[k] + s.node_dv[k] * s.node_dv[k])
                    } else {
                        0.0
                    };
                    kinetic + if limiter_heat { s.node_heat[k] } else { 0.0 }
                }));
        }
        // The node fields: velocity and increments, the time-centred
        // velocity (differentiated, its values not asked for: a lane group of
        // its own or shared with the heat, as the kernel lays them out) and
        // the heat, as present.
        let mut fields: [&[f64]; 7] = [
            &s.node_ul,
            &s.node_vl,
            &s.node_du,
            &s.node_dv,
            &[],
            &[],
            &[],
        ];
        let mut nf = 4;
        let grad_from = match want {
            Some(v @ GradientVelocity::TimeCentred) => {
                [fields[4], fields[5]] = v.node_velocity(s, &mut sc.centred);
                nf = 6;
                4
            }
            _ => 0,
        };
        let heat_at = nf;
        if extra_heat {
            fields[nf] = &sc.heat_nodes;
            nf += 1;
        }
        transfers.prepare(grid, Stagger::Node, &fields[..nf], &mut sc.node_fields);
        // The cell's work goes to its particles: the pressure part either in
        // proportion to each particle's internal energy (`adiabatic`: every
        // particle of a cell changes e by the same factor, as in an adiabatic
        // change, so cold particles beside hot ones never go negative), or
        // per unit mass (`mass`: classic FLIP); the viscous part per unit mass.
        // Both conserve the total exactly.
        sc.work.clear();
        match self.energy_share {
            EnergyShare::Adiabatic => {
                sc.work
                    .par_extend(s.cell_work_p.par_iter().zip(&s.cell_energy).map(|(w, e)| {
                        if *e > 0.0 {
                            w / e
                        } else {
                            0.0
                        }
                    }))
            }
            EnergyShare::Mass => {
                sc.work
                    .par_extend(s.cell_work_p.par_iter().zip(&s.cell_mass).map(|(w, m)| {
                        if *m > 0.0 {
                            w / m
                        } else {
                            0.0
                        }
                    }))
            }
        }
        sc.visc.clear();
        sc.visc
            .par_extend(s.cell_work_q.par_iter().zip(&s.cell_mass).map(|(w, m)| {
                if *m > 0.0 {
                    w / m
                } else {
                    0.0
                }
            }));
        transfers.prepare(
            grid,
            Stagger::Cell,
            &[&sc.work, &sc.visc],
            &mut sc.cell_fields,
        );
        let a = self.pic_fraction;
        let adiabatic = self.energy_share == EnergyShare::Adiabatic;
        let floor = self.floors.and_then(|f| f.specific_energy).unwrap_or(0.0);
        let healthy = |e: f64, u: f64, v: f64| healthy(e, u, v, floor);
        // The pieces: the particles' velocity and energy, the node velocity
        // the push needs, the velocity gradient a whole volume update needs,
        // the columns of a volume update done piece by piece.
        let count = n.div_ceil(G2P_PIECE);
        // Every worker's piece buffers sized once for these needs, on every
        // thread of the pool, so that no step later allocates for them
        // whichever threads its pieces happen to run on.
        let needs = (extra_heat, in_pieces, push);
        let pool = (rayon::current_num_threads(), needs);
        if sc.pieces_sized != Some(pool) {
            rayon::broadcast(|_| {
                with_reusable(&INCREMENTS, |inc| inc.resize(G2P_PIECE, needs));
            });
            sc.pieces_sized = Some(pool);
        }
        // The lists of pieces (recycled: no allocation once grown).
        let mut vcols = recycle(std::mem::take(&mut sc.volume_columns));
        let mut pieces: Vec<Piece> = recycle(std::mem::take(&mut sc.pieces));
        let mut piece_columns = recycle(std::mem::take(&mut sc.piece_columns));
        let crate::particles::FlowMut {
            position: [px, py],
            flow: [pu, pv, pe],
        } = p.flow_and_columns_mut(volume_columns, &mut vcols);
        sc.keep.clear();
        sc.keep.resize(if push { n } else { 0 }, true);
        {
            // (`pieces_of` gives empty pieces past a column's end: every
            // column holds a value per particle, or none.)
            debug_assert!([&px, &py, &pu, &pv, &pe].iter().all(|c| c.len() == n));
            debug_assert!([&sc.ul, &sc.vl]
                .into_iter()
                .chain(&sc.grad)
                .all(|c| c.is_empty() || c.len() == n));
            debug_assert!(sc.keep.is_empty() || sc.keep.len() == n);
            let mut keep = pieces_of(&mut sc.keep, G2P_PIECE);
            let [mut x, mut y, mut u, mut v, mut e] =
                [px, py, pu, pv, pe].map(|c| pieces_of(c, G2P_PIECE));
            let [mut ul, mut vl] = [&mut sc.ul, &mut sc.vl].map(|c| pieces_of(c, G2P_PIECE));
            let [gux, guy, gvx, gvy] = &mut sc.grad;
            let mut g = [gux, guy, gvx, gvy].map(|g| pieces_of(g, G2P_PIECE));
            pieces.extend((0..count).map(|_| {
                fn next<'a, T: 'a>(i: &mut impl Iterator<Item = &'a mut [T]>) -> &'a mut [T] {
                    i.next().expect("pieces for ever")
                }
                let [ux, uy, vx, vy] = &mut g;
                (
                    [next(&mut x), next(&mut y)],
                    next(&mut keep),
                    [next(&mut u), next(&mut v), next(&mut e)],
                    [next(&mut ul), next(&mut vl)],
                    [next(ux), next(uy), next(vx), next(vy)],
                )
            }));
        }
        let ncols = vcols.len();
        let stride = chunked(&mut vcols, n, G2P_PIECE, &mut piece_columns);
        let (node_fields, cell_fields) = (&sc.node_fields, &sc.cell_fields);
        // Time in the piece loop, and in the volume update and the push
        // within it, summed over the threads (to split the pass's wall time
        // between the phases).
        let [cpu_all, cpu_volume, cpu_push] = [(); 3].map(|_| AtomicU64::new(0));
        // The update and the health check in one pass: the first particle
        // that fails, if any (and the first the volume update failed), and
        // what the push found.
        let (mut bad, volume_bad, pushed) = pieces
            .par_drain(..)
            .zip(piece_columns.par_chunks_mut(stride))
            .enumerate()
            .map(|(c, (([x, y], keep, [u, v, e], [ul, vl], grad), vcols))| {
                let vcols = &mut vcols[..ncols];
                // (Fresh ones when this thread is already inside a
                // piece: one run while it waited inside a user kernel's
                // parallel gather.)
                with_reusable(&INCREMENTS, |inc| {
                    let t_piece = Instant::now();
                    let start = c * G2P_PIECE;
                    let pos = (&*x, &*y);
                    inc.resize(u.len(), needs);
                    let PieceIncrements {
                        du,
                        dv,
                        de,
                        dq,
                        heat: heat_p,
                        grad: local_grad,
                        ul: ul_p,
                        vl: vl_p,
                    } = inc;
                    let (ul, vl) = if push {
                        (&mut ul_p[..], &mut vl_p[..])
                    } else {
                        (ul, vl)
                    };
                    {
                        let mut vals: [&mut [f64]; 7] = [ul, vl, du, dv, &mut [], &mut [], &mut []];
                        if extra_heat {
                            vals[heat_at] = heat_p;
                        }
                        // The gradient into this piece's buffers for a volume
                        // update done here, else into the whole arrays.
                        let [ux, uy, vx, vy] = if in_pieces {
                            let [a, b, c, d] = local_grad;
                            [&mut a[..], b, c, d]
                        } else {
                            grad
                        };
                        let (mut gx, mut gy) = ([ux, vx], [uy, vy]);
                        transfers.gather_prepared(
                            grid,
                            node_fields,
                            pos,
                            &mut vals[..nf],
                            grad_from,
                            &mut gx[..ng],
                            &mut gy[..ng],
                        );
                    }
                    transfers.gather_prepared(
                        grid,
                        cell_fields,
                        pos,
                        &mut [de, dq],
                        0,
                        &mut [],
                        &mut [],
                    );
                    let flow = [&mut *u, &mut *v, &mut *e];
                    let node = [&*ul, &*vl];
                    let inc = [&du[..], dv, de, dq];
                    // (The heat buffer is empty where there is no heat.)
                    let first_bad = match (adiabatic, heat) {
                        (true, true) => flip_piece::<true, true>(a, floor, flow, node, inc, heat_p),
                        (true, false) => {
                            flip_piece::<true, false>(a, floor, flow, node, inc, heat_p)
                        }
                        (false, true) => {
                            flip_piece::<false, true>(a, floor, flow, node, inc, heat_p)
                        }
                        (false, false) => {
                            flip_piece::<false, false>(a, floor, flow, node, inc, heat_p)
                        }
                    }
                    .map(|i| start + i);
                    let mut volume_bad = None;
                    if let Some(vp) = volume_pieces {
                        let t_volume = Instant::now();
                        let [a, b, c, d] = &*local_grad;
                        volume_bad = vp.update_piece(dt, start, [a, b, c, d], vcols);
                        cpu_volume
                            .fetch_add(t_volume.elapsed().as_nanos() as u64, Ordering::Relaxed);
                    }
                    // The push, unless the piece failed (the step stops, and
                    // the error names the particle where it was).
                    let mut pushed = (0, false);
                    if push && first_bad.is_none() && volume_bad.is_none() {
                        let t_push = Instant::now();
                        pushed = push_piece(dt, grid, [x, y], [u, v], [ul, vl], keep);
                        cpu_push.fetch_add(t_push.elapsed().as_nanos() as u64, Ordering::Relaxed);
                    }
                    cpu_all.fetch_add(t_piece.elapsed().as_nanos() as u64, Ordering::Relaxed);
                    (first_bad, volume_bad, pushed)
                })
            })
            .reduce(
                || (None, None, (0, false)),
                |a, b| {
                    // The first particle of each kind (None when none).
                    let first = |p: Option<usize>, q: Option<usize>| p.into_iter().chain(q).min();
                    let volume =
                        a.1.into_iter()
                            .chain(b.1)
                            .min_by_key(|f: &(usize, f64)| f.0);
                    let pushed = (a.2 .0 + b.2 .0, a.2 .1 || b.2 .1);
                    (first(a.0, b.0), volume, pushed)
                },
            );
        sc.pieces = recycle(pieces);
        sc.piece_columns = recycle(piece_columns);
        sc.volume_columns = recycle(vcols);
        if bad.is_some() && floor > 0.0 {
            // The scenario asked for an energy floor: raise every finite
            // particle below it (counted, with the energy added); anything
            // non-finite still fails.
            bad = None;
            for k in 0..n {
                if healthy(p.e[k], p.u[k], p.v[k]) {
                    continue;
                }
                if p.e[k].is_finite() && p.u[k].is_finite() && p.v[k].is_finite() {
                    self.floor_counts.energy_added += p.m[k] * (floor - p.e[k]);
                    p.e[k] = floor;
                    self.floor_counts.specific_energy += 1;
                } else {
                    bad = Some(k);
                    break;
                }
            }
        }
        // The pass's wall time, split between the phases in proportion to
        // the summed per-piece times (serial set-up included).
        let wall = t0.elapsed().as_secs_f64();
        let [all, volume, push_time] =
            [cpu_all, cpu_volume, cpu_push].map(|t| t.into_inner() as f64);
        let share = |t: f64| if all > 0.0 { t / all } else { 0.0 };
        self.phases.g2p += wall * (1.0 - share(volume) - share(push_time));
        self.phases.volume += wall * share(volume);
        self.phases.push += wall * share(push_time);
        if let Some(k) = bad {
            let p = &self.particles;
            let (q, v) = if !p.e[k].is_finite() || p.e[k] <= 0.0 {
                ("specific internal energy", p.e[k])
            } else {
                ("velocity", p.u[k].hypot(p.v[k]))
            };
            return Err(self.fail(
                format!("particle {k} at ({:.4}, {:.4})", p.x[k], p.y[k]),
                q,
                v,
                "an explicit step too large for the flow, or a near-vacuum region: lower the CFL number, raise the artificial viscosity, or set floors.specific_energy",
            ));
        }
        if let (Some((k, value)), Some(vp)) = (volume_bad, volume_pieces) {
            return Err(vp.failure(self.step, self.time, &self.particles, k, value));
        }
        Ok(push.then_some(pushed))
    }

    /// Whether the push runs in the grid → particle pieces: nothing between
    /// them needs the old positions (no magnetic advance, a volume update
    /// done in the pieces or none), and no energy floor may repair a
    /// particle after its piece.
    fn push_in_pieces(&self) -> bool {
        self.push_in_pass
            && self.magnetic.is_none()
            && self.floors.and_then(|f| f.specific_energy).is_none()
            && (self.volume.is_none() || self.volume_in_pieces())
    }

    /// Whether the volume update runs piece by piece inside the grid →
    /// particle pass (it has a per-piece form and asks for a gradient).
    fn volume_in_pieces(&self) -> bool {
        volume_pieces(&self.volume).is_some()
    }

    /// Step 7: `x_p += Δt u^L(x_p)`, then the particle boundaries.
    fn push_particles(&mut self, dt: f64) -> Result<(), SimulationError> {
        let t0 = Instant::now();
        let p = &mut self.particles;
        let sc = &mut self.scratch;
        sc.keep.clear();
        sc.keep.resize(p.len(), true);
        let grid = &self.grid;
        let (x, y, u, v) = (&mut p.x, &mut p.y, &mut p.u, &mut p.v);
        let (removed, non_finite) = x
            .par_chunks_mut(G2P_PIECE)
            .zip(y.par_chunks_mut(G2P_PIECE))
            .zip(u.par_chunks_mut(G2P_PIECE).zip(v.par_chunks_mut(G2P_PIECE)))
            .zip(sc.ul.par_chunks(G2P_PIECE).zip(sc.vl.par_chunks(G2P_PIECE)))
            .zip(sc.keep.par_chunks_mut(G2P_PIECE))
            .map(|((((x, y), (u, v)), (ul, vl)), keep)| {
                push_piece(dt, grid, [x, y], [u, v], [ul, vl], keep)
            })
            .reduce(|| (0, false), |a, b| (a.0 + b.0, a.1 || b.1));
        self.phases.push += t0.elapsed().as_secs_f64();
        self.finish_push(removed, non_finite)
    }

    /// The rest of step 7 after the moves: the particles that left (counted
    /// in `keep`) are accounted for and removed, and a position that is not
    /// finite stops the step.
    fn finish_push(&mut self, removed: usize, non_finite: bool) -> Result<(), SimulationError> {
        let t0 = Instant::now();
        let p = &mut self.particles;
        let sc = &self.scratch;
        if removed > 0 {
            for k in 0..p.len() {
                if !sc.keep[k] {
                    let (m, u, v) = (p.m[k], p.u[k], p.v[k]);
                    self.outflowed.mass += m;
                    self.outflowed.momentum_x += m * u;
                    self.outflowed.momentum_y += m * v;
                    self.outflowed.energy += m * (0.5 * (u * u + v * v) + p.e[k]);
                }
            }
            p.retain(&sc.keep);
        }
        self.phases.push += t0.elapsed().as_secs_f64();
        let p = &self.particles;
        // The first such particle, numbered after the removals.
        let first = || (0..p.len()).find(|&k| !(p.x[k].is_finite() && p.y[k].is_finite()));
        if let Some(k) = non_finite.then(first).flatten() {
            return Err(self.fail(
                format!("particle {k}"),
                "position",
                p.x[k],
                "the velocity diverged: lower the CFL number",
            ));
        }
        Ok(())
    }
}

/// Moves one piece of particles by `dt` with their node velocity and
/// applies the boundaries (`keep` false for those that leave): returns how
/// many leave and whether any position is not finite.
fn push_piece(
    dt: f64,
    grid: &Grid,
    [x, y]: [&mut [f64]; 2],
    [u, v]: [&mut [f64]; 2],
    [ul, vl]: [&[f64]; 2],
    keep: &mut [bool],
) -> (usize, bool) {
    let (ax, ay) = (&grid.x, &grid.y);
    let (xhi, yhi) = (ax.hi(), ay.hi());
    // Every slice cut to the piece's length once: no bounds checks below.
    let n = x.len();
    let (y, u, v, keep) = (&mut y[..n], &mut u[..n], &mut v[..n], &mut keep[..n]);
    let (ul, vl) = (&ul[..n], &vl[..n]);
    let (mut removed, mut non_finite) = (0, false);
    for i in 0..n {
        let (nx, ny) = (x[i] + dt * ul[i], y[i] + dt * vl[i]);
        if (nx >= ax.lo) & (nx < xhi) & (ny >= ay.lo) & (ny < yhi) {
            // Inside the domain (so finite): what `apply_boundary` leaves.
            (x[i], y[i], keep[i]) = (nx, ny, true);
            continue;
        }
        let (nx, keep_x) = apply_boundary(nx, &mut u[i], ax.lo, xhi, ax.lower, ax.upper);
        let (ny, keep_y) = apply_boundary(ny, &mut v[i], ay.lo, yhi, ay.lower, ay.upper);
        x[i] = nx;
        y[i] = ny;
        keep[i] = keep_x && keep_y;
        removed += usize::from(!keep[i]);
        non_finite |= !(nx.is_finite() && ny.is_finite());
    }
    (removed, non_finite)
}

/// Whether a particle's state may go on: a positive specific energy, at
/// least `floor`, and finite values.
#[inline(always)]
fn healthy(e: f64, u: f64, v: f64, floor: f64) -> bool {
    // `&`, not `&&`: every test is cheap, and a branch per test costs more.
    (e > 0.0) & (e >= floor) & e.is_finite() & u.is_finite() & v.is_finite()
}

/// Step 4's update of one piece: the FLIP increments `du`, `dv` with the PIC
/// blend `a` toward the node velocity `ul`, `vl`; the cell work `de` (per
/// unit of internal energy when `ADIABATIC`, else per unit mass) and the
/// viscous work `dq`; the node `heat` (empty when there is none); and, when
/// `HEAT`, the kinetic deficit. Returns the first particle of the piece that
/// is not [`healthy`]. Every slice is cut to the piece's length once, so
/// the loop runs without bounds checks, and the first failure is kept by a
/// branch-free minimum.
#[inline(always)]
fn flip_piece<const ADIABATIC: bool, const HEAT: bool>(
    a: f64,
    floor: f64,
    [u, v, e]: [&mut [f64]; 3],
    [ul, vl]: [&[f64]; 2],
    [du, dv, de, dq]: [&[f64]; 4],
    heat: &[f64],
) -> Option<usize> {
    let n = u.len();
    let (v, e, ul, vl) = (&mut v[..n], &mut e[..n], &ul[..n], &vl[..n]);
    let (du, dv, de, dq) = (&du[..n], &dv[..n], &de[..n], &dq[..n]);
    let heat = (!heat.is_empty()).then(|| &heat[..n]);
    let mut first_bad = usize::MAX;
    for i in 0..n {
        let (u0, v0) = (u[i], v[i]);
        u[i] = (1.0 - a) * (u0 + du[i]) + a * ul[i];
        v[i] = (1.0 - a) * (v0 + dv[i]) + a * vl[i];
        let mut gain = if ADIABATIC { de[i] * e[i] } else { de[i] } + dq[i];
        if let Some(h) = heat {
            gain += h[i];
        }
        if HEAT {
            // Kinetic deficit: the grid's gain ½ Σ W |Δu_n|² + u·Δu minus
            // the particle's own, never negative for pure FLIP (Jensen),
            // summing to the grid's exactly.
            let own_gain = 0.5 * (u[i] * u[i] + v[i] * v[i] - u0 * u0 - v0 * v0);
            gain += u0 * du[i] + v0 * dv[i] - own_gain;
        }
        e[i] += gain;
        let ok = healthy(e[i], u[i], v[i], floor);
        first_bad = first_bad.min(if ok { usize::MAX } else { i });
    }
    (first_bad < n).then_some(first_bad)
}

/// Particles per piece of the grid → particle step: small enough that a
/// piece's increments stay in cache, large enough to share two threads'
/// work evenly.
const G2P_PIECE: usize = 2048;

thread_local! {
    /// This thread's increments of the grid → particle step, kept from step
    /// to step (no allocation once they have grown).
    static INCREMENTS: std::cell::RefCell<PieceIncrements> =
        std::cell::RefCell::new(PieceIncrements::default());
}

/// The per-piece form of a volume update that has one and asks for a
/// velocity gradient (the one [`Simulation::volume_in_pieces`] runs).
fn volume_pieces(volume: &Option<Box<dyn VolumeRuntime>>) -> Option<&dyn VolumePieces> {
    volume
        .as_deref()
        .filter(|v| v.wants_velocity_gradient().is_some())
        .and_then(|v| v.pieces())
}

/// One thread's increments of a piece of particles: node velocity change,
/// cell work, viscous work, heat, the velocity gradient of a volume update
/// done piece by piece, and the node velocity of a push done there.
#[derive(Debug, Default)]
struct PieceIncrements {
    du: Vec<f64>,
    dv: Vec<f64>,
    de: Vec<f64>,
    dq: Vec<f64>,
    heat: Vec<f64>,
    grad: [Vec<f64>; 4],
    ul: Vec<f64>,
    vl: Vec<f64>,
}

impl PieceIncrements {
    /// Sized for a piece of `len` particles and the pass's needs (heat,
    /// gradient, push). Sized once for a whole piece on every thread (see
    /// [`Simulation::interpolate_to_particles`]), the buffers never grow
    /// again.
    fn resize(&mut self, len: usize, (heat, grad, push): (bool, bool, bool)) {
        for a in [&mut self.du, &mut self.dv, &mut self.de, &mut self.dq] {
            a.resize(len, 0.0);
        }
        self.heat.resize(if heat { len } else { 0 }, 0.0);
        for g in &mut self.grad {
            g.resize(if grad { len } else { 0 }, 0.0);
        }
        for a in [&mut self.ul, &mut self.vl] {
            a.resize(if push { len } else { 0 }, 0.0);
        }
    }
}

// A cell index and a particle index fit the sort's u32 numbers.
const _: () = assert!(crate::scenario::MAX_CELLS <= u32::MAX as usize);
const _: () = assert!(crate::scenario::MAX_PARTICLES <= u32::MAX as usize);

/// The stable counting sort of [`Simulation::sort_particles`]: fills
/// `order` so that `order[k]` is the old index of the particle that goes
/// to place `k`, cells row by row, particles of a cell in their old order.
/// `cell` and `offsets` are work arrays.
fn order_by_cell(
    g: &Grid,
    (x, y): (&[f64], &[f64]),
    cell: &mut Vec<u32>,
    offsets: &mut Vec<usize>,
    order: &mut Vec<u32>,
) {
    let (nx, ny) = (g.x.n, g.y.n);
    // (Scenarios stay far below; these guard a grid or particles set by
    // hand, and the conversion in `cell_of`.)
    assert!(
        x.len() <= u32::MAX as usize,
        "particles numbered in 32 bits"
    );
    let cells = 1..=i32::MAX as usize;
    assert!(cells.contains(&nx) && cells.contains(&ny) && nx * ny <= u32::MAX as usize);
    // Positions are inside the domain after the push; the clamp guards the
    // upper edge of a wall (and maps anything else to a valid cell).
    // Clamped as a float first, then truncated without `as`'s own checks,
    // so that the loop runs in vector lanes: the same cells as
    // `(((v - lo) / d) as usize).min(n - 1)` (NaN and below `lo` give 0).
    let cell_of = |v: f64, lo: f64, d: f64, n: usize| {
        let c = ((v - lo) / d).max(0.0).min((n - 1) as f64);
        // SAFETY: `c` lies in 0..=n - 1 (`max` turns NaN into 0), and
        // 1 <= n <= i32::MAX (asserted above).
        unsafe { c.to_int_unchecked::<i32>() as usize }
    };
    cell.resize(x.len(), 0);
    cell.par_iter_mut()
        .zip(x.par_iter().zip(y.par_iter()))
        .for_each(|(c, (&x, &y))| {
            *c = (cell_of(y, g.y.lo, g.y.d, ny) * nx + cell_of(x, g.x.lo, g.x.d, nx)) as u32;
        });
    offsets.clear();
    offsets.resize(nx * ny + 1, 0);
    order.resize(x.len(), 0);
    counting_sort(cell, offsets, order, rayon::current_num_threads());
}

/// The most parts [`counting_sort`] splits the cells into.
const SORT_PARTS: usize = 8;

/// The stable counting sort of particles by `cell`: `order` lists the
/// particles of cell 0 in index order, then those of cell 1, and so on.
/// `offsets` comes in zeroed (one more entry than cells) and leaves holding
/// each cell's end in `order`, then the particle count (as the serial sort
/// leaves it).
///
/// The cells are cut into `parts` ranges (at least 1, at most
/// [`SORT_PARTS`], at most one per cell) worked on
/// in parallel: each part scans every particle in index order and counts,
/// then places, only those of its own cells, into its own stretch of
/// `order`. So the result is the one serial order whatever `parts` is, and
/// nothing is allocated. The price is that every part reads every key
/// (twice): the passes' reads grow with the number of parts, while only
/// the counting and the scattered writes are shared out. With two threads
/// that beats the serial pass (docs/performance.md, the eleventh session);
/// per-part counts of particle chunks would scale further, at the cost of
/// a count array per part.
fn counting_sort(cell: &[u32], offsets: &mut [usize], order: &mut [u32], parts: usize) {
    debug_assert!(offsets.iter().all(|&o| o == 0), "offsets come in zeroed");
    debug_assert_eq!(order.len(), cell.len());
    let ncell = offsets.len() - 1;
    let parts = parts.clamp(1, SORT_PARTS).min(ncell.max(1));
    // Part p owns cells bounds[p]..bounds[p + 1].
    let bounds: [usize; SORT_PARTS + 1] = std::array::from_fn(|p| p.min(parts) * ncell / parts);
    let (counts, _) = offsets.split_at_mut(ncell);
    // Counts: offsets[c] counts cell c (shifted down by one from the
    // serial layout, so that each part's counts are its own slice).
    let mut own: [&mut [usize]; SORT_PARTS] = Default::default();
    split_at_bounds(counts, &bounds[..=parts], &mut own);
    let mut totals = [0usize; SORT_PARTS];
    own[..parts]
        .par_iter_mut()
        .zip(totals[..parts].par_iter_mut())
        .enumerate()
        .for_each(|(p, (counts, total))| {
            let (lo, hi) = (bounds[p], bounds[p + 1]);
            for &c in cell {
                let c = c as usize;
                if (lo..hi).contains(&c) {
                    counts[c - lo] += 1;
                }
            }
            // Turned into each cell's first slot within the part.
            let mut run = 0;
            for n in counts.iter_mut() {
                (*n, run) = (run, run + *n);
            }
            *total = run;
        });
    // Each part's stretch of `order`, and the places.
    let mut starts = [0usize; SORT_PARTS + 1];
    for p in 0..parts {
        starts[p + 1] = starts[p] + totals[p];
    }
    // (A key past the last cell would be counted by no part and leave the
    // end of `order` unwritten; the serial sort's indexing panicked.)
    assert_eq!(
        starts[parts],
        cell.len(),
        "every cell key below the cell count"
    );
    let mut stretches: [&mut [u32]; SORT_PARTS] = Default::default();
    split_at_bounds(order, &starts[..=parts], &mut stretches);
    own[..parts]
        .par_iter_mut()
        .zip(stretches[..parts].par_iter_mut())
        .enumerate()
        .for_each(|(p, (slots, out))| {
            let (lo, hi) = (bounds[p], bounds[p + 1]);
            for (k, &c) in cell.iter().enumerate() {
                let c = c as usize;
                if (lo..hi).contains(&c) {
                    let slot = &mut slots[c - lo];
                    out[*slot] = k as u32;
                    *slot += 1;
                }
            }
            // Each slot now ends its cell within the part: made global.
            for s in slots.iter_mut() {
                *s += starts[p];
            }
        });
    offsets[ncell] = cell.len();
}

/// Cuts `s` at `bounds` (rising, the first 0 and the last `s.len()`) into
/// `out[..bounds.len() - 1]`.
fn split_at_bounds<'a, T>(mut s: &'a mut [T], bounds: &[usize], out: &mut [&'a mut [T]]) {
    debug_assert_eq!(bounds.last(), Some(&s.len()));
    for (p, w) in bounds.windows(2).enumerate() {
        let (head, tail) = std::mem::take(&mut s).split_at_mut(w[1] - w[0]);
        out[p] = head;
        s = tail;
    }
}

/// Applies one axis' boundaries to a pushed coordinate; returns the new
/// coordinate and whether the particle stays. Walls reflect the position and
/// the normal velocity; periodic sides wrap; outflow removes.
fn apply_boundary(
    x: f64,
    vel: &mut f64,
    lo: f64,
    hi: f64,
    lower: Boundary,
    upper: Boundary,
) -> (f64, bool) {
    if (x >= lo && x < hi) || !x.is_finite() {
        // A non-finite coordinate is left for the caller's check to report.
        return (x, true);
    }
    let len = hi - lo;
    match (x < lo, lower, upper) {
        (_, Boundary::Periodic, _) => {
            let mut w = lo + (x - lo).rem_euclid(len);
            if w >= hi {
                w = lo;
            }
            (w, true)
        }
        (true, Boundary::Wall, _) => {
            *vel = -*vel;
            ((2.0 * lo - x).min(hi), true)
        }
        (false, _, Boundary::Wall) => {
            if x == hi {
                return (x, true);
            }
            *vel = -*vel;
            ((2.0 * hi - x).max(lo), true)
        }
        _ => (x, false),
    }
}

/// Places `per_cell` particles per cell on an `n × n` sub-lattice (with the
/// scenario's jitter), with mass `ρ ΔV / per_cell` and the problem's state.
/// Returns the particles and their initial volumes.
fn load_particles(
    scn: &Scenario,
    grid: &Grid,
    problem: &dyn ProblemRuntime,
) -> Result<(Particles, Vec<f64>), ScenarioError> {
    let per_axis = (scn.particles.per_cell as f64).sqrt().round() as usize;
    let vol = grid.cell_area() / scn.particles.per_cell as f64;
    let (hx, hy) = (grid.x.d / per_axis as f64, grid.y.d / per_axis as f64);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(scn.particles.seed);
    let jitter = scn.particles.jitter;
    let gamma = scn.eos.gamma;
    let mut particles = Particles::default();
    let mut v0 = Vec::new();
    for j in 0..grid.y.n {
        for b in 0..per_axis {
            for i in 0..grid.x.n {
                for a in 0..per_axis {
                    let mut x = grid.x.lo + i as f64 * grid.x.d + (a as f64 + 0.5) * hx;
                    let mut y = grid.y.lo + j as f64 * grid.y.d + (b as f64 + 0.5) * hy;
                    if jitter > 0.0 {
                        x += jitter * hx * (rng.gen::<f64>() - 0.5);
                        y += jitter * hy * (rng.gen::<f64>() - 0.5);
                    }
                    let st = problem.initial_state(x, y);
                    let bad = |q: &str, v: f64| {
                        ScenarioError::invalid(
                            "problem",
                            format!("gives {q} = {v} at ({x:.4}, {y:.4})"),
                            "check the problem's parameters: density must be ≥ 0 (0 is vacuum), pressure > 0 where there is gas, all finite",
                        )
                    };
                    if !(st.rho.is_finite() && st.rho >= 0.0) {
                        return Err(bad("density", st.rho));
                    }
                    if st.rho == 0.0 {
                        continue;
                    }
                    if !(st.p.is_finite() && st.p > 0.0) {
                        return Err(bad("pressure", st.p));
                    }
                    if !(st.u.is_finite() && st.v.is_finite()) {
                        return Err(bad("velocity", st.u.hypot(st.v)));
                    }
                    particles.push(
                        x,
                        y,
                        st.u,
                        st.v,
                        st.rho * vol,
                        st.p / ((gamma - 1.0) * st.rho),
                    );
                    v0.push(vol);
                }
            }
        }
    }
    if particles.is_empty() {
        return Err(ScenarioError::invalid(
            "problem",
            "places no particle (vacuum everywhere)",
            "give the problem a positive density somewhere",
        ));
    }
    Ok((particles, v0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counting_sort_is_the_stable_order_for_any_number_of_parts() {
        // Keys clustered as a sorted run's are (most particles near their
        // place), plus strays, over grids of 1, 3 and 97 cells; then with
        // empty cells and empty parts, and with no particles at all.
        for (ncell, n, gaps) in [
            (1usize, 5000, false),
            (3, 5000, false),
            (97, 5000, false),
            (97, 5000, true),
            (97, 0, false),
        ] {
            let mut s: u64 = 12345;
            let cell: Vec<u32> = (0..n)
                .map(|k| {
                    s ^= s << 13;
                    s ^= s >> 7;
                    s ^= s << 17;
                    let near = k * ncell / n + (s % 3) as usize;
                    let key = if s.is_multiple_of(17) {
                        s as usize
                    } else {
                        near
                    };
                    // Gaps: only the even cells below 30, so the odd cells
                    // and, with 4 or more parts, whole parts are empty.
                    let c = key % ncell;
                    (if gaps { c % 30 / 2 * 2 } else { c }) as u32
                })
                .collect();
            let mut want: Vec<u32> = (0..n as u32).collect();
            want.sort_by_key(|&k| cell[k as usize]);
            let mut ends = vec![0usize; ncell + 1];
            for &c in &cell {
                ends[c as usize] += 1;
            }
            for c in 1..ncell {
                ends[c] += ends[c - 1];
            }
            ends[ncell] = n;
            for parts in 1..=SORT_PARTS + 2 {
                let (mut offsets, mut order) = (vec![0; ncell + 1], vec![0; n]);
                counting_sort(&cell, &mut offsets, &mut order, parts);
                assert_eq!(order, want, "{ncell} cells, {parts} parts");
                assert_eq!(offsets, ends, "{ncell} cells, {parts} parts");
            }
        }
    }

    #[test]
    fn particles_are_ordered_by_cell_stably() {
        use crate::grid::Axis;
        let g = Grid::new(
            Axis::new(4, 0.0, 1.0, Boundary::Wall, Boundary::Wall),
            Axis::new(2, 0.0, 1.0, Boundary::Wall, Boundary::Wall),
        );
        // Cells (i, j) of width 0.25 × 0.5; the particle at (1, 1) sits on
        // the upper walls, which belong to the last cell.
        let x = [0.9, 0.1, 0.6, 0.12, 0.3, 1.0, 0.11];
        let y = [0.2, 0.7, 0.1, 0.2, 0.9, 1.0, 0.1];
        let (mut c, mut o, mut order) = (Vec::new(), Vec::new(), Vec::new());
        order_by_cell(&g, (&x, &y), &mut c, &mut o, &mut order);
        // Row j = 0: cell 0 holds 3 then 6 (old order kept), cell 2 holds 2,
        // cell 3 holds 0; row j = 1: cell 4 holds 1, cell 5 holds 4, cell 7
        // holds 5.
        assert_eq!(order, vec![3, 6, 2, 0, 1, 4, 5]);
        let mut seen = order.clone();
        seen.sort_unstable();
        assert_eq!(
            seen,
            (0..x.len() as u32).collect::<Vec<_>>(),
            "a permutation"
        );
        order_by_cell(&g, (&[], &[]), &mut c, &mut o, &mut order);
        assert!(order.is_empty());
        // Off the grid (the push keeps particles on it; the sort maps
        // anything to a cell), as `(((v - lo) / d) as usize).min(n - 1)`.
        let odd = [
            f64::NAN,
            -0.0,
            -1.0,
            f64::NEG_INFINITY,
            f64::INFINITY,
            1e300,
            1.0,
            0.999_999,
        ];
        let old = |v: f64, n: usize| (((v - 0.0) / (1.0 / n as f64)) as usize).min(n - 1);
        for &vx in &odd {
            for &vy in &odd {
                order_by_cell(&g, (&[vx], &[vy]), &mut c, &mut o, &mut order);
                assert_eq!(c[0] as usize, old(vy, 2) * 4 + old(vx, 4), "({vx}, {vy})");
            }
        }
    }

    /// The grid → particle pass gives, bit for bit as plain gathers and the
    /// plain FLIP update would: the node velocity, the particles' velocity
    /// and energy, and the volume update's columns (done in the pass's
    /// pieces, and, for an update without a per-piece form, after the pass
    /// from the whole gradient arrays, which are checked too). Both
    /// velocities, with and without the heat field (the four field layouts
    /// of `interpolate_to_particles`).
    #[test]
    fn the_node_gather_gives_the_volume_update_its_velocity_gradient() {
        use crate::scenario::Scenario;
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/scenarios/kelvin_helmholtz.json"
        );
        let text = std::fs::read_to_string(path).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for (velocity, heat, whole) in [
            ("time_centred", true, false),
            ("time_centred", false, false),
            ("end_of_step", true, false),
            ("end_of_step", false, false),
            ("time_centred", false, true),
            ("end_of_step", true, true),
        ] {
            {
                let sets = [
                    // 4096 particles: two pieces of the grid → particle step.
                    "grid.nx=32".to_string(),
                    "grid.ny=32".to_string(),
                    format!("volume.velocity=\"{velocity}\""),
                    format!("particles.heat_kinetic_deficit={heat}"),
                ];
                let loaded = Scenario::from_text(&text, "kh", &sets).unwrap();
                let mut sim = Simulation::new(&loaded.scenario).unwrap();
                if whole {
                    // An update without a per-piece form.
                    let v = sim.volume.take().unwrap();
                    sim.volume = Some(Box::new(Whole(v)));
                }
                sim.step(1.0).unwrap(); // so that u^n and u^{n+1} differ
                                        // The first half of the next step, by hand.
                sim.refresh_grid().unwrap();
                sim.grid_current = false;
                let dt = sim.time_step(1.0).unwrap();
                sim.solver.advance(&sim.grid, &mut sim.state, dt);
                let before = sim.particles.clone();
                sim.interpolate_to_particles(dt, false).unwrap();
                assert_eq!(sim.volume_in_pieces(), !whole);
                if whole {
                    // As the step does after the pass.
                    let [a, b, c, d] = &sim.scratch.grad;
                    let ctx = VolumeContext {
                        grid: &sim.grid,
                        transfers: sim.transfers.as_ref(),
                        state: &sim.state,
                        dt,
                        step: sim.step,
                        time: sim.time,
                        velocity_gradient: Some([a, b, c, d]),
                    };
                    sim.volume
                        .as_mut()
                        .unwrap()
                        .update(&ctx, &mut sim.particles)
                        .unwrap();
                }
                let (s, p, t) = (&sim.state, &sim.particles, sim.transfers.as_ref());
                let n = p.len();
                let pos = (p.x.as_slice(), p.y.as_slice());
                let (fu, fv): (Vec<f64>, Vec<f64>) = if velocity == "time_centred" {
                    (
                        s.node_u
                            .iter()
                            .zip(&s.node_ul)
                            .map(|(a, b)| 0.5 * (a + b))
                            .collect(),
                        s.node_v
                            .iter()
                            .zip(&s.node_vl)
                            .map(|(a, b)| 0.5 * (a + b))
                            .collect(),
                    )
                } else {
                    (s.node_ul.clone(), s.node_vl.clone())
                };
                let mut g: Vec<Vec<f64>> = vec![vec![0.0; n]; 4];
                let [ux, uy, vx, vy] = &mut g[..] else {
                    unreachable!()
                };
                t.gather_gradient(
                    &sim.grid,
                    Stagger::Node,
                    pos,
                    &[&fu, &fv],
                    &mut [ux, vx],
                    &mut [uy, vy],
                );
                // The whole gradient arrays: filled for an update without a
                // per-piece form, else not kept.
                for (k, g) in g.iter().enumerate() {
                    let want = if whole { bits(g) } else { Vec::new() };
                    assert_eq!(
                        bits(&sim.scratch.grad[k]),
                        want,
                        "{velocity}, heat {heat}: gradient {k}"
                    );
                }
                // The deformation gradient's columns (updated in the pass's
                // pieces, or after it) equal the whole update's given the
                // plain gradient.
                let mut expect = before.clone();
                let ctx = VolumeContext {
                    grid: &sim.grid,
                    transfers: t,
                    state: s,
                    dt,
                    step: sim.step,
                    time: sim.time,
                    velocity_gradient: Some([&g[0], &g[1], &g[2], &g[3]]),
                };
                sim.volume
                    .as_mut()
                    .unwrap()
                    .update(&ctx, &mut expect)
                    .unwrap();
                let p = &sim.particles;
                let mut columns = 0;
                for ((name, got), (_, want)) in p.columns().zip(expect.columns()) {
                    let differs = bits(got).iter().zip(bits(want)).position(|(a, b)| *a != b);
                    assert_eq!(
                        differs, None,
                        "{velocity}, heat {heat}, whole {whole}: column {name}, first particle that differs"
                    );
                    columns += 1;
                }
                assert!(columns >= 7, "the deformation gradient's columns");
                // The node and cell values, and the FLIP update done plainly.
                let sc = &sim.scratch;
                let mut v: Vec<Vec<f64>> = vec![vec![0.0; n]; 7];
                let [a, b, c, d, de, dq, h] = &mut v[..] else {
                    unreachable!()
                };
                let fields: [&[f64]; 5] = [
                    &s.node_ul,
                    &s.node_vl,
                    &s.node_du,
                    &s.node_dv,
                    &sc.heat_nodes,
                ];
                // The heat field: the kinetic deficit, the limiter's heat.
                let extra = heat || s.node_heat_active;
                let nf = if extra { 5 } else { 4 };
                let mut outs: [&mut [f64]; 5] = [a, b, c, d, h];
                t.gather(
                    &sim.grid,
                    Stagger::Node,
                    pos,
                    &fields[..nf],
                    &mut outs[..nf],
                );
                let cells: [&[f64]; 2] = [&sc.work, &sc.visc];
                t.gather(
                    &sim.grid,
                    Stagger::Cell,
                    pos,
                    &cells,
                    &mut [&mut de[..], &mut dq[..]],
                );
                for (k, got) in [&sc.ul, &sc.vl].iter().enumerate() {
                    assert_eq!(
                        bits(got),
                        bits(&v[k]),
                        "{velocity}, heat {heat}: node value {k}"
                    );
                }
                assert_eq!(sim.pic_fraction, 0.0, "pure FLIP in this scene");
                assert_eq!(sim.energy_share, EnergyShare::Adiabatic);
                #[allow(clippy::needless_range_loop)]
                for k in 0..n {
                    let (u0, v0, e0) = (before.u[k], before.v[k], before.e[k]);
                    let (u, w) = (u0 + v[2][k], v0 + v[3][k]);
                    let mut gain = v[4][k] * e0 + v[5][k];
                    if extra {
                        gain += v[6][k];
                    }
                    if heat {
                        gain +=
                            u0 * v[2][k] + v0 * v[3][k] - 0.5 * (u * u + w * w - u0 * u0 - v0 * v0);
                    }
                    let got = [p.u[k], p.v[k], p.e[k]].map(f64::to_bits);
                    assert_eq!(
                        got,
                        [u, w, e0 + gain].map(f64::to_bits),
                        "{velocity}, heat {heat}: particle {k}"
                    );
                }
            }
        }
    }

    /// A volume update without a per-piece form (the default `pieces`).
    #[derive(Debug)]
    struct Whole(Box<dyn VolumeRuntime>);

    impl VolumeRuntime for Whole {
        fn volume_column(&self) -> crate::particles::Column {
            self.0.volume_column()
        }
        fn wants_velocity_gradient(&self) -> Option<GradientVelocity> {
            self.0.wants_velocity_gradient()
        }
        fn update(
            &mut self,
            ctx: &VolumeContext,
            p: &mut Particles,
        ) -> Result<(), SimulationError> {
            self.0.update(ctx, p)
        }
    }

    /// The push inside the grid → particle pieces gives the bits of the
    /// push after the pass, with particles leaving through an outflow side
    /// and several pieces.
    #[test]
    fn the_push_in_the_pieces_equals_the_push_after_them() {
        use crate::scenario::Scenario;
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/sod.json");
        let text = std::fs::read_to_string(path).unwrap();
        // The gas streams out through the right side: 4096 particles, two
        // pieces.
        let sets = [
            "problem.left.u=3.0".to_string(),
            "problem.right.u=3.0".to_string(),
        ];
        let loaded = Scenario::from_text(&text, "sod", &sets).unwrap();
        let mut fused = Simulation::new(&loaded.scenario).unwrap();
        let mut after = Simulation::new(&loaded.scenario).unwrap();
        after.push_in_pass = false;
        assert!(fused.push_in_pieces() && !after.push_in_pieces());
        assert!(fused.particles.len() > G2P_PIECE);
        for _ in 0..40 {
            fused.step(1.0).unwrap();
            after.step(1.0).unwrap();
        }
        assert!(fused.outflowed.mass > 0.0, "particles left");
        assert_eq!(fused.particles.len(), after.particles.len());
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (a, b) = (&fused.particles, &after.particles);
        for (name, (x, y)) in ["x", "y", "u", "v", "m", "e"].iter().zip([
            (&a.x, &b.x),
            (&a.y, &b.y),
            (&a.u, &b.u),
            (&a.v, &b.v),
            (&a.m, &b.m),
            (&a.e, &b.e),
        ]) {
            assert_eq!(bits(x), bits(y), "column {name}");
        }
        for ((name, x), (_, y)) in a.columns().zip(b.columns()) {
            assert_eq!(bits(x), bits(y), "column {name}");
        }
        let o = |s: &Simulation| {
            let o = s.outflowed;
            [
                o.mass,
                o.momentum_x,
                o.momentum_y,
                o.energy,
                o.boundary_work,
            ]
            .map(f64::to_bits)
        };
        assert_eq!(o(&fused), o(&after), "outflow totals");
    }

    #[test]
    fn boundaries_wrap_reflect_and_remove() {
        let mut v = 1.0;
        assert_eq!(
            apply_boundary(
                1.25,
                &mut v,
                0.0,
                1.0,
                Boundary::Periodic,
                Boundary::Periodic
            ),
            (0.25, true)
        );
        let (x, keep) = apply_boundary(1.25, &mut v, 0.0, 1.0, Boundary::Wall, Boundary::Wall);
        assert!((x - 0.75).abs() < 1e-15 && keep && v == -1.0);
        let (x, keep) = apply_boundary(-0.25, &mut v, 0.0, 1.0, Boundary::Wall, Boundary::Wall);
        assert!((x - 0.25).abs() < 1e-15 && keep && v == 1.0);
        assert!(!apply_boundary(-0.1, &mut v, 0.0, 1.0, Boundary::Outflow, Boundary::Wall).1);
        assert!(apply_boundary(-0.1, &mut v, 0.0, 1.0, Boundary::Wall, Boundary::Outflow).1);
        assert!(!apply_boundary(1.1, &mut v, 0.0, 1.0, Boundary::Wall, Boundary::Outflow).1);
    }
}
