//! Magnetic-field strategies. Only `none` exists so far; the strategies that
//! carry a field (vector potential on a moving grid, projection with a
//! Poisson solve, …) implement [`MagneticStrategy`](crate::plugin::MagneticStrategy)
//! and plug into steps 2 and 6 of the cycle without changes to it.

pub mod none;

pub use none::NoField;
