//! Fixed particle volumes (classic FLIP): the grid density is `m_g / ΔV`.

use crate::error::ScenarioError;
use crate::particles::Particles;
use crate::plugin::BuildContext;
use crate::plugins::volume::{VolumeRuntime, VolumeUpdate};
use crate::register_plugin;
use serde::{Deserialize, Serialize};

/// `{"type": "none"}`: stores nothing on particles.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FixedVolume {}

#[typetag::serde(name = "none")]
impl VolumeUpdate for FixedVolume {
    fn build(
        &self,
        _ctx: &BuildContext,
        _particles: &mut Particles,
        _initial_volume: &[f64],
    ) -> Result<Option<Box<dyn VolumeRuntime>>, ScenarioError> {
        Ok(None)
    }
}

register_plugin!(
    Volume,
    "none",
    "fixed particle volumes; grid density is projected mass over cell area (classic FLIP)",
    r#"{"type": "none"}"#
);
