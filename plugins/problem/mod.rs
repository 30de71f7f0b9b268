//! Problems: initial conditions of the test problems and scenes, each with
//! its exact or reference solution and its own error measures.

pub mod blast;
pub mod brio_wu;
pub mod exact;
pub mod field_loop;
pub mod kelvin_helmholtz;
pub mod linear_wave;
pub mod measures;
pub mod mhd_blast;
pub mod orszag_tang;
pub mod reference;
pub mod rotor;
pub mod shock_tube;
pub mod uniform_drift;

pub use blast::Blast;
pub use brio_wu::BrioWu;
pub use field_loop::FieldLoop;
pub use kelvin_helmholtz::KelvinHelmholtz;
pub use linear_wave::LinearWave;
pub use mhd_blast::MhdBlast;
pub use orszag_tang::OrszagTang;
pub use rotor::Rotor;
pub use shock_tube::ShockTube;
pub use uniform_drift::UniformDrift;

use crate::checkpoint::{StateError, StateSection};
use crate::error::ScenarioError;
use crate::grid::Grid;
use crate::particles::Particles;
use crate::plugin::BuildContext;
use crate::state::GridState;
use std::collections::BTreeMap;
use std::fmt::Debug;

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
    /// What each of `errors` (what [`errors`](Self::errors) returned for
    /// `obs`) is measured against where that is a stored solution rather
    /// than an exact one: the error's name and
    /// the reference's provenance (an independent code's run, or a run of
    /// ours, said as such). The run's summary holds it as
    /// `error_references`. The default names none.
    fn error_references(
        &self,
        _obs: &Observation,
        _errors: &BTreeMap<String, f64>,
    ) -> BTreeMap<String, String> {
        BTreeMap::new()
    }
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
    /// peak); see
    /// [`GridSolverRuntime::save_state`](crate::plugins::grid_solver::GridSolverRuntime::save_state).
    /// The default saves nothing.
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
