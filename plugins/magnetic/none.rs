//! No magnetic field: a hydrodynamic scene. Builds no runtime, so nothing
//! magnetic is allocated or computed (the same as leaving `magnetic` out).

use crate::error::ScenarioError;
use crate::particles::Particles;
use crate::plugin::BuildContext;
use crate::plugins::magnetic::{MagneticRuntime, MagneticStrategy};
use crate::plugins::problem::ProblemRuntime;
use crate::register_plugin;
use serde::{Deserialize, Serialize};

/// `{"type": "none"}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoField {}

#[typetag::serde(name = "none")]
impl MagneticStrategy for NoField {
    fn build(
        &self,
        _ctx: &BuildContext,
        _problem: &dyn ProblemRuntime,
        _particles: &mut Particles,
        _initial_volume: &[f64],
    ) -> Result<Option<Box<dyn MagneticRuntime>>, ScenarioError> {
        Ok(None)
    }
}

register_plugin!(
    Magnetic,
    "none",
    "no magnetic field: hydrodynamics, nothing magnetic stored or computed",
    r#"{"type": "none"}"#
);
