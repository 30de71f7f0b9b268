//! Output of simulation results.
//!
//! * [`atomic`]: crash-safe file writing (temporary file + fsync + rename), so a
//!   reader never sees a half-written file.
//! * [`vtk`]: VTK XML files (`.vti` uniform grids, `.vtp` particles, `.pvd`
//!   time collections) readable by ParaView and VisIt.
//! * [`plot`]: PNG pictures (field maps with colour bars, side-by-side panels,
//!   line/point plots) rendered without any system fonts or libraries.
//!
//! All writers produce `Vec<u8>`; the caller decides where the bytes go,
//! normally through [`atomic::write_atomic`].

pub mod atomic;
pub mod plot;
pub mod vtk;
