//! Interpolation kernels.

pub mod bspline;

pub use bspline::{BSpline, Cubic, Linear, Quadratic};
