//! Which phases of the cycle run fused into the grid → particle pass,
//! decided once when the scene is built.
//!
//! The grid → particle pass works on pieces of particles small enough to
//! stay in cache. Two later phases can run on each piece right after it,
//! instead of as passes of their own over every particle:
//! - the volume update, when it has a per-piece form
//!   ([`VolumeRuntime::pieces`]) and asks for the velocity gradient the
//!   pass computes;
//! - the push's moves, when nothing between the pass and the push needs
//!   the old positions or may still change a particle: no magnetic advance
//!   (it reads the particles where they were), no energy floor (it repairs
//!   particles after the whole pass), and the volume update fused or absent.
//!
//! Either way the results are the same bits as the phases one after the
//! other (the tests of [`super::grid_to_particles`] and [`super::push`]
//! compare them).

use crate::plugins::volume::{VolumePieces, VolumeRuntime};

/// Where the volume update runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VolumePlacement {
    /// No volume update (fixed volumes).
    Absent,
    /// Piece by piece inside the grid → particle pass.
    InPass,
    /// As a whole-array update after the pass (with the gradient the pass
    /// kept, if the update asks for one).
    AfterPass,
}

/// The fusions of one scene's step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepPlan {
    /// Where the volume update runs.
    pub volume: VolumePlacement,
    /// Whether the push's moves run inside the grid → particle pass.
    pub push_in_pass: bool,
}

impl StepPlan {
    /// The plan for a scene with this volume update, with or without a
    /// magnetic strategy and an energy floor.
    pub fn for_scene(
        volume: Option<&dyn VolumeRuntime>,
        magnetic: bool,
        energy_floor: bool,
    ) -> StepPlan {
        let volume = match volume {
            None => VolumePlacement::Absent,
            Some(v) if volume_pieces(v).is_some() => VolumePlacement::InPass,
            Some(_) => VolumePlacement::AfterPass,
        };
        StepPlan {
            volume,
            push_in_pass: !magnetic && !energy_floor && volume != VolumePlacement::AfterPass,
        }
    }

    /// The same plan with the push after the pass (to compare the two).
    #[cfg(test)]
    pub fn with_push_after_pass(self) -> StepPlan {
        StepPlan {
            push_in_pass: false,
            ..self
        }
    }
}

/// The per-piece form of a volume update that has one and asks for a
/// velocity gradient (the one [`VolumePlacement::InPass`] runs).
pub fn volume_pieces(volume: &dyn VolumeRuntime) -> Option<&dyn VolumePieces> {
    volume
        .wants_velocity_gradient()
        .and_then(|_| volume.pieces())
}
