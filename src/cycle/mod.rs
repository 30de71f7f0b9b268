//! The simulation and its time step: the particle-in-cell cycle.
//!
//! [`Simulation::step`] runs the phases of the cycle in order, one module
//! each:
//!
//! 1. [`particles_to_grid`]: mass, momentum, internal energy and volume
//!    deposited on the grid, and the primitive fields;
//! 2. [`magnetic`]: the magnetic strategy puts the field on the grid;
//! 3. [`time_step`]: the step from the projected state;
//! 4. [`lagrangian`]: the grid solver advances the grid over the step;
//! 5. [`grid_to_particles`]: FLIP increments of velocity and energy;
//! 6. [`volume`]: the particle volumes follow the flow;
//! 7. [`magnetic`] again: the strategy carries its field with the flow;
//! 8. [`push`]: particles move with the grid velocity; boundaries;
//! 9. [`split`]: particles of cells the flow has emptied are split (when
//!    the scene asks for it).
//!
//! Grid → particles works on pieces of particles small enough to stay in
//! cache, and the volume update and the push's moves can run on each piece
//! inside that pass: whether they do is decided once when the scene is
//! built ([`plan`]), with the same bits either way. Every phase is timed
//! into [`PhaseTimes`] through one helper ([`timing`]).

pub(crate) mod affine;
pub mod grid_to_particles;
pub mod lagrangian;
pub mod magnetic;
pub mod particles_to_grid;
pub mod plan;
pub mod push;
pub mod simulation;
pub mod split;
pub mod time_step;
pub mod timing;
pub mod volume;

pub use magnetic::MagneticRecord;
pub use plan::StepPlan;
pub use push::Outflowed;
pub use simulation::Simulation;
pub use timing::PhaseTimes;
