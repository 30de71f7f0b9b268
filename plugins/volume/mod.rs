//! Volume updates: how particle volumes evolve with the flow.

pub mod deformation_gradient;
pub mod none;
pub mod trace_only;

pub use deformation_gradient::DeformationGradient;
pub use none::FixedVolume;
pub use trace_only::TraceOnly;
