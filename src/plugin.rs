//! The plugin registry, and what every family's `build` may look at.
//!
//! A plugin family is a configuration trait deserialised by `typetag` from
//! a JSON object whose `"type"` names the implementation, and (where the
//! component has state) a runtime trait built from it; each family's traits
//! live beside its implementations, in [`crate::plugins`]. Runtime methods
//! take whole arrays: one virtual call per step, never per particle.
//!
//! Every implementation also submits a [`PluginInfo`] to the `inventory`
//! registry (use [`register_plugin!`](crate::register_plugin)), so
//! `flipmhd plugins` can list it and a test can check its example.

use crate::grid::Grid;
use crate::plugins::grid_solver::GridSolver;
use crate::plugins::kernel::Kernel;
use crate::plugins::magnetic::MagneticStrategy;
use crate::plugins::poisson::PoissonSolver;
use crate::plugins::problem::Problem;
use crate::plugins::volume::VolumeUpdate;

/// What a plugin's `build` may look at.
#[derive(Debug, Clone, Copy)]
pub struct BuildContext<'a> {
    /// The grid geometry and boundaries.
    pub grid: &'a Grid,
    /// Adiabatic index of the ideal-gas equation of state.
    pub gamma: f64,
    /// Particles per cell.
    pub particles_per_cell: usize,
    /// End time of the run.
    pub t_end: f64,
    /// How the step advances the flow in time.
    pub integration: crate::scenario::Integration,
}

/// The plugin families.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// [`Kernel`].
    Kernel,
    /// [`GridSolver`].
    GridSolver,
    /// [`VolumeUpdate`].
    Volume,
    /// [`MagneticStrategy`].
    Magnetic,
    /// [`Problem`].
    Problem,
    /// [`PoissonSolver`].
    Poisson,
}

impl Family {
    /// The scenario key of the family.
    pub fn key(self) -> &'static str {
        match self {
            Family::Kernel => "kernel",
            Family::GridSolver => "grid_solver",
            Family::Volume => "volume",
            Family::Magnetic => "magnetic",
            Family::Problem => "problem",
            Family::Poisson => "poisson",
        }
    }

    /// Deserialises `json` as a config of this family and serialises it back
    /// (the round trip every registered example must pass).
    pub fn round_trip(self, json: &str) -> Result<serde_json::Value, serde_json::Error> {
        fn rt<T: serde::Serialize + serde::de::DeserializeOwned>(
            json: &str,
        ) -> Result<serde_json::Value, serde_json::Error> {
            serde_json::to_value(serde_json::from_str::<T>(json)?)
        }
        match self {
            Family::Kernel => rt::<Box<dyn Kernel>>(json),
            Family::GridSolver => rt::<Box<dyn GridSolver>>(json),
            Family::Volume => rt::<Box<dyn VolumeUpdate>>(json),
            Family::Magnetic => rt::<Box<dyn MagneticStrategy>>(json),
            Family::Problem => rt::<Box<dyn Problem>>(json),
            Family::Poisson => rt::<Box<dyn PoissonSolver>>(json),
        }
    }
}

/// One registered implementation.
#[derive(Debug)]
pub struct PluginInfo {
    /// Its family.
    pub family: Family,
    /// Its `type` tag.
    pub name: &'static str,
    /// One line on what it is.
    pub summary: &'static str,
    /// A valid configuration (JSON).
    pub example: &'static str,
}

inventory::collect!(PluginInfo);

/// Every registered implementation, sorted by family and name.
pub fn registered() -> Vec<&'static PluginInfo> {
    let mut all: Vec<_> = inventory::iter::<PluginInfo>.into_iter().collect();
    all.sort_by(|a, b| (a.family, a.name).cmp(&(b.family, b.name)));
    all
}

/// Registers an implementation: `register_plugin!(Kernel, "bspline", "summary", r#"{...}"#);`
#[macro_export]
macro_rules! register_plugin {
    ($family:ident, $name:expr, $summary:expr, $example:expr $(,)?) => {
        $crate::inventory::submit! {
            $crate::plugin::PluginInfo {
                family: $crate::plugin::Family::$family,
                name: $name,
                summary: $summary,
                example: $example,
            }
        }
    };
}
