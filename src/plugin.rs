//! The plugin families and their registry.
//!
//! Each family is a configuration trait deserialised by `typetag` from a JSON
//! object whose `"type"` names the implementation, and (where the component
//! has state) a runtime trait built from it. Runtime methods take whole arrays:
//! one virtual call per step, never per particle.
//!
//! Every implementation also submits a [`PluginInfo`] to the `inventory`
//! registry (use [`register_plugin!`](crate::register_plugin)), so
//! `flipmhd plugins` can list it and a test can check its example.

use crate::checkpoint::{StateError, StateSection};
use crate::error::{ScenarioError, SimulationError};
use crate::grid::Grid;
use crate::particles::{Column, Particles};
use crate::state::GridState;
use crate::transfer::Transfers;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Debug;

/// What a plugin's `build` may look at.
#[derive(Debug, Clone, Copy)]
pub struct BuildContext<'a> {
    /// The grid geometry and boundaries.
    pub grid: &'a Grid,
    /// Adiabatic index of the ideal-gas equation of state.
    pub gamma: f64,
    /// Particles per cell.
    pub particles_per_cell: usize,
    /// End time of the run.
    pub t_end: f64,
}

// ---------------------------------------------------------------- kernel

/// Interpolation kernel between particles and the grid.
#[typetag::serde(tag = "type")]
pub trait Kernel: Send + Sync + Debug {
    /// Builds the whole-array transfer operations (validates the options).
    fn build(&self) -> Result<Box<dyn Transfers>, ScenarioError>;
}

// ---------------------------------------------------------------- grid solver

/// The Lagrangian phase on the fixed grid (step 3 of the cycle).
#[typetag::serde(tag = "type")]
pub trait GridSolver: Send + Sync + Debug {
    /// Validates the options and allocates the solver's work arrays.
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn GridSolverRuntime>, ScenarioError>;
}

/// A built grid solver.
pub trait GridSolverRuntime: Send + Sync + Debug {
    /// Largest stable time step for the projected state (reads node velocities,
    /// the cells' density and pressure, or mass and energy, and the magnetic
    /// field when present). Returns
    /// the step and the storage index of the cell that limits it. The cycle
    /// calls it before every [`GridSolverRuntime::advance`], for the same
    /// state, so a solver may keep work for the advance that does not
    /// depend on the step (the explicit solver keeps `∇·uⁿ` and the viscous
    /// pressure).
    fn stable_dt(&mut self, grid: &Grid, state: &GridState, gamma: f64, cfl: f64) -> (f64, usize);
    /// Advances the grid over `dt`: reads `node_u/v`, `node_mass`, `cell_*`
    /// (and `magnetic`, and `rho`, `p` unless kept from `stable_dt`), writes the Lagrangian velocities
    /// `node_ul/vl`, their increments `node_du/dv`, the cell work
    /// `cell_work_p` (pressure) and `cell_work_q` (viscosity) and the
    /// divergence `cell_div` they used, all with ghost layers filled.
    fn advance(&mut self, grid: &Grid, state: &mut GridState, dt: f64);
    /// Energy gained in the last Lagrangian phase through the domain's open
    /// sides: the work of the grid forces plus the cells' work, which cancel
    /// exactly where force and work are adjoint.
    fn boundary_work(&self, grid: &Grid, state: &GridState) -> f64;
    /// How often a limiter the scenario asked for acted (0 when there is none).
    fn limiter_uses(&self) -> u64 {
        0
    }
    /// Counts of the solver's own safeguards, reported under
    /// `health.solver` in `summary.json`.
    fn counters(&self) -> BTreeMap<String, f64> {
        BTreeMap::new()
    }
    /// Saves what this runtime changes as the run goes (counters,
    /// markers, time series, warm starts) into its checkpoint section, so
    /// that [`load_state`](Self::load_state) on a runtime freshly built from
    /// the same scenario continues bit for bit. What `build` recreates need
    /// not be saved, nor work arrays that every step overwrites before reading.
    /// The default saves nothing: right only for a runtime with no such state.
    fn save_state(&self, _out: &mut StateSection) {}
    /// Restores what [`save_state`](Self::save_state) saved.
    fn load_state(&mut self, _saved: &StateSection) -> Result<(), StateError> {
        Ok(())
    }
}

// ---------------------------------------------------------------- volume update

/// How particle volumes evolve (step 5 of the cycle).
#[typetag::serde(tag = "type")]
pub trait VolumeUpdate: Send + Sync + Debug {
    /// Adds the columns the update keeps on particles and returns its runtime,
    /// or `None` when volumes are fixed (then no column is added and the grid
    /// density is `m_g / ΔV`). `initial_volume[p]` is `V_p^0`.
    fn build(
        &self,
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
    /// [`GridSolverRuntime::save_state`]. The default saves nothing.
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

// ---------------------------------------------------------------- magnetic strategy

/// How the magnetic field is represented and kept solenoidal (steps 2 and 6).
#[typetag::serde(tag = "type")]
pub trait MagneticStrategy: Send + Sync + Debug {
    /// Builds the runtime, or `None` for a field-free scene (then nothing
    /// magnetic is stored or computed). The initial field comes from the
    /// problem ([`ProblemRuntime::magnetic`]); `initial_volume[p]` is `V_p^0`
    /// (so `m_p / V_p^0` is a particle's initial density).
    fn build(
        &self,
        ctx: &BuildContext,
        problem: &dyn ProblemRuntime,
        particles: &mut Particles,
        initial_volume: &[f64],
    ) -> Result<Option<Box<dyn MagneticRuntime>>, ScenarioError>;
}

/// Inputs of the magnetic steps.
pub struct MagneticContext<'a> {
    /// Grid geometry.
    pub grid: &'a Grid,
    /// Kernel transfers.
    pub transfers: &'a dyn Transfers,
    /// Time step (zero in the projection step).
    pub dt: f64,
    /// Time at the start of the step.
    pub time: f64,
}

/// A built magnetic strategy.
pub trait MagneticRuntime: Send + Sync + Debug {
    /// Step 2: writes the cell-centred field into `state.magnetic`.
    fn project(
        &mut self,
        ctx: &MagneticContext,
        particles: &Particles,
        state: &mut GridState,
    ) -> Result<(), SimulationError>;
    /// Step 6: advances the strategy's own representation with the flow
    /// (`state.node_ul/vl` hold the Lagrangian velocity the push will use).
    fn advance(
        &mut self,
        ctx: &MagneticContext,
        particles: &mut Particles,
        state: &GridState,
    ) -> Result<(), SimulationError>;
    /// Counters the run reports under `magnetic` in `summary.json` (remaps of
    /// a moving grid, Poisson iterations, ...).
    fn counters(&self) -> BTreeMap<String, f64> {
        BTreeMap::new()
    }
    /// Saves the strategy's state beyond its particle columns (markers, a
    /// Poisson warm start, counters); see [`GridSolverRuntime::save_state`].
    /// The default saves nothing.
    fn save_state(&self, _out: &mut StateSection) {}
    /// Restores what [`save_state`](Self::save_state) saved.
    fn load_state(&mut self, _saved: &StateSection) -> Result<(), StateError> {
        Ok(())
    }
}

// ---------------------------------------------------------------- Poisson solver

/// A solver of the node Poisson problem `L φ = f` used by the projection
/// strategy, with `L = D G` the composition of the cell gradient of a node
/// field and the node divergence of a cell field (the operators of
/// [`crate::mhd`]): the projection then leaves exactly the `∇·B` that the
/// run measures at the solver's tolerance.
#[typetag::serde(tag = "type")]
pub trait PoissonSolver: Send + Sync + Debug {
    /// Checks the solver against the grid's boundaries and builds it.
    fn build(&self, grid: &Grid) -> Result<Box<dyn PoissonRuntime>, ScenarioError>;
}

/// What one Poisson solve did.
#[derive(Debug, Clone, Copy, Default)]
pub struct PoissonReport {
    /// Iterations (1 for a direct solver).
    pub iterations: usize,
    /// Final residual `‖f − Lφ‖₂ / ‖f‖₂` (0 when `f` is zero).
    pub residual: f64,
    /// Whether the residual reached the solver's tolerance.
    pub converged: bool,
}

/// A built Poisson solver.
pub trait PoissonRuntime: Send + Sync + Debug {
    /// Solves `L φ = f` on the nodes where `∇·B` is measured
    /// ([`crate::mhd::is_measured_node`]), with `φ = 0` on the nodes of wall
    /// and outflow sides; `phi` holds the initial guess on entry (the last
    /// solution: a warm start) and the solution, ghosts filled, on exit.
    /// On a periodic grid `f` must lie in the range of `L` (it does when it
    /// is a node divergence `G·B`). `floor` is an absolute residual norm
    /// `‖f − Lφ‖₂` that counts as converged whatever `‖f‖` (the round-off of
    /// a right side that is already nearly zero).
    fn solve(&mut self, grid: &Grid, rhs: &[f64], phi: &mut [f64], floor: f64) -> PoissonReport;
}

// ---------------------------------------------------------------- problem

/// Primitive fluid state at a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FluidState {
    /// Density (zero: vacuum, no particle is placed).
    pub rho: f64,
    /// Velocity x.
    pub u: f64,
    /// Velocity y.
    pub v: f64,
    /// Pressure.
    pub p: f64,
}

/// What a problem sees when it observes the run or measures its errors.
pub struct Observation<'a> {
    /// Simulated time.
    pub time: f64,
    /// Completed steps.
    pub step: u64,
    /// Grid geometry.
    pub grid: &'a Grid,
    /// Grid state projected from the particles.
    pub state: &'a GridState,
    /// The particles.
    pub particles: &'a Particles,
    /// Adiabatic index.
    pub gamma: f64,
}

/// Initial conditions of a test or scene, and its exact or reference solution.
#[typetag::serde(tag = "type")]
pub trait Problem: Send + Sync + Debug {
    /// Checks the problem against the scenario (domain, boundaries, γ) and builds it.
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn ProblemRuntime>, ScenarioError>;
}

/// A built problem.
pub trait ProblemRuntime: Send + Sync + Debug {
    /// Initial state at `(x, y)`.
    fn initial_state(&self, x: f64, y: f64) -> FluidState;
    /// Called once before the first step and after every step (for time
    /// series such as a growth rate). The particles and time are current;
    /// `obs.state` is the grid projection the step started from (a fresh one
    /// costs a deposit: project it yourself from the particles if you need it).
    fn observe(&mut self, _obs: &Observation) {}
    /// The problem's own error measures at the end of the run, against its
    /// exact or reference solution (empty when it has none).
    fn errors(&self, obs: &Observation) -> BTreeMap<String, f64>;
    /// The measure of [`errors`](Self::errors) that best says how far the run
    /// is from the solution: what a study plots and fits when the study does
    /// not name one (`None`: the problem has no such measure).
    fn primary_error(&self) -> Option<&'static str> {
        None
    }
    /// The initial magnetic field, for magnetic problems (`None`: a
    /// hydrodynamic problem, which needs no magnetic strategy).
    fn magnetic(&self) -> Option<&dyn InitialField> {
        None
    }
    /// Saves what [`observe`](Self::observe) has gathered (a time series, a
    /// peak); see [`GridSolverRuntime::save_state`]. The default saves
    /// nothing.
    fn save_state(&self, _out: &mut StateSection) {}
    /// Restores what [`save_state`](Self::save_state) saved.
    fn load_state(&mut self, _saved: &StateSection) -> Result<(), StateError> {
        Ok(())
    }
}

/// The initial in-plane magnetic field of a problem, in units where the
/// magnetic pressure is `B²/2`: `A_z = Ā_z(x, y) + B̄_x y − B̄_y x` with a
/// uniform mean field `B̄` and `Ā_z` periodic along every periodic axis.
pub trait InitialField: Send + Sync + Debug {
    /// The uniform part `(B̄_x, B̄_y)`.
    fn mean_field(&self) -> [f64; 2];
    /// The periodic part `Ā_z` of the vector potential.
    fn vector_potential(&self, x: f64, y: f64) -> f64;
    /// The whole field `B = ∇ × (A_z ẑ)` (mean included), exactly.
    fn field(&self, x: f64, y: f64) -> [f64; 2];
}

/// A uniform field `B = B̄` (`Ā_z = 0`), for problems whose only field is
/// the mean one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UniformField(pub [f64; 2]);

impl InitialField for UniformField {
    fn mean_field(&self) -> [f64; 2] {
        self.0
    }
    fn vector_potential(&self, _x: f64, _y: f64) -> f64 {
        0.0
    }
    fn field(&self, _x: f64, _y: f64) -> [f64; 2] {
        self.0
    }
}

// ---------------------------------------------------------------- registry

/// The plugin families.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// [`Kernel`].
    Kernel,
    /// [`GridSolver`].
    GridSolver,
    /// [`VolumeUpdate`].
    Volume,
    /// [`MagneticStrategy`].
    Magnetic,
    /// [`Problem`].
    Problem,
    /// [`PoissonSolver`].
    Poisson,
}

impl Family {
    /// The scenario key of the family.
    pub fn key(self) -> &'static str {
        match self {
            Family::Kernel => "kernel",
            Family::GridSolver => "grid_solver",
            Family::Volume => "volume",
            Family::Magnetic => "magnetic",
            Family::Problem => "problem",
            Family::Poisson => "poisson",
        }
    }

    /// Deserialises `json` as a config of this family and serialises it back
    /// (the round trip every registered example must pass).
    pub fn round_trip(self, json: &str) -> Result<serde_json::Value, serde_json::Error> {
        fn rt<T: serde::Serialize + serde::de::DeserializeOwned>(
            json: &str,
        ) -> Result<serde_json::Value, serde_json::Error> {
            serde_json::to_value(serde_json::from_str::<T>(json)?)
        }
        match self {
            Family::Kernel => rt::<Box<dyn Kernel>>(json),
            Family::GridSolver => rt::<Box<dyn GridSolver>>(json),
            Family::Volume => rt::<Box<dyn VolumeUpdate>>(json),
            Family::Magnetic => rt::<Box<dyn MagneticStrategy>>(json),
            Family::Problem => rt::<Box<dyn Problem>>(json),
            Family::Poisson => rt::<Box<dyn PoissonSolver>>(json),
        }
    }
}

/// One registered implementation.
#[derive(Debug)]
pub struct PluginInfo {
    /// Its family.
    pub family: Family,
    /// Its `type` tag.
    pub name: &'static str,
    /// One line on what it is.
    pub summary: &'static str,
    /// A valid configuration (JSON).
    pub example: &'static str,
}

inventory::collect!(PluginInfo);

/// Every registered implementation, sorted by family and name.
pub fn registered() -> Vec<&'static PluginInfo> {
    let mut all: Vec<_> = inventory::iter::<PluginInfo>.into_iter().collect();
    all.sort_by(|a, b| (a.family, a.name).cmp(&(b.family, b.name)));
    all
}

/// Registers an implementation: `register_plugin!(Kernel, "bspline", "summary", r#"{...}"#);`
#[macro_export]
macro_rules! register_plugin {
    ($family:ident, $name:expr, $summary:expr, $example:expr $(,)?) => {
        $crate::inventory::submit! {
            $crate::plugin::PluginInfo {
                family: $crate::plugin::Family::$family,
                name: $name,
                summary: $summary,
                example: $example,
            }
        }
    };
}
