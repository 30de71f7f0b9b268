//! Exact and semi-analytic reference solutions used to validate the solver.
//!
//! These modules are pure mathematics: they depend on nothing else in the
//! crate and never panic on bad input (errors are returned instead).
//!
//! * [`riemann`] — exact Riemann solver for the 1D Euler equations with an
//!   ideal gas (Toro, ch. 4), including vacuum states, with exact cell
//!   averages for L1 error norms.
//! * [`vortex_sheet`] — linear growth rate of the compressible
//!   Kelvin–Helmholtz instability of a plane vortex sheet (Landau 1944,
//!   Miles 1958).
//! * [`sedov`] — the Sedov–Taylor point-blast constant ξ₀ for planar,
//!   cylindrical and spherical geometry, from the self-similar ODEs.

pub mod riemann;
pub mod sedov;
pub mod vortex_sheet;
