//! PNG pictures of simulation results.
//!
//! * [`field_png`]: a cell field as a colour image (viridis-like map, grey
//!   for NaN) with axes in physical units and a labelled colour bar,
//! * [`field_panels_png`]: several fields on the same grid side by side with
//!   one shared colour range and colour bar (comparisons),
//! * [`line_png`]: line / point plots with a legend and optional logarithmic
//!   axes (profiles against exact solutions, time histories, convergence).
//!
//! Pictures are rendered with plotters' `BitMapBackend` into an in-memory RGB
//! buffer and encoded as PNG with the `image` crate; the functions return the
//! PNG bytes (write them with [`crate::output::atomic::write_atomic`]). The
//! text font (Ubuntu Light, from `epaint_default_fonts`) is compiled in and
//! registered with plotters on first use, so nothing is needed from the
//! system. The functions never panic on bad input: they return a
//! [`PlotError`] or draw what can be drawn.
//!
//! Inside: `field` and `line` draw the pictures; `ticks` chooses axis
//! ranges and ticks, `text` the font and text sizes, `colour` the colour
//! map and palette; `canvas` is the pixel buffer; `error` the errors.

mod canvas;
mod colour;
mod error;
mod field;
mod line;
#[cfg(test)]
mod testing;
mod text;
mod ticks;

pub use error::PlotError;
pub use field::{field_panels_png, field_png, FieldPicture};
pub use line::{line_png, line_png_labelled, PointLabel, Series, SeriesStyle};
