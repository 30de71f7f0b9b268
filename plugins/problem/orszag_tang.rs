//! Orszag–Tang vortex: a periodic box of supersonic vortices and a
//! field of two scales, turning into interacting MHD shocks. No closed-form
//! solution: at t = 0.25 the errors of density, pressure, velocity and B
//! are measured against Athena++ (512² averaged to 256²), at t = 0.5 the
//! density's against a converged run of ours (no independent reference is
//! stored for that time); see [`crate::plugins::problem::reference`]. The
//! initial state is Athena++'s `orszag_tang.cpp` on its `[-0.5, 0.5]²`
//! shifted by +0.5 to the unit box, cell for cell (its stored cells are
//! this grid's cells at the same index).

use crate::error::ScenarioError;
use crate::plugin::BuildContext;
use crate::plugins::problem::{FluidState, InitialField, Observation, Problem, ProblemRuntime};
use crate::register_plugin;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::f64::consts::PI;

use crate::plugins::problem::measures::{density_point_symmetry, require_periodic};
use crate::plugins::problem::reference::{
    errors_against, orszag_tang_athena, orszag_tang_own, references_of, Reference,
};

/// `{"type": "orszag_tang"}` on the unit box (γ = 5/3).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrszagTang {}

#[typetag::serde(name = "orszag_tang")]
impl Problem for OrszagTang {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn ProblemRuntime>, ScenarioError> {
        require_periodic(ctx.grid, "the vortex fills a periodic box")?;
        let g = ctx.grid;
        if (g.x.length() - 1.0).abs() > 1e-12 || (g.y.length() - 1.0).abs() > 1e-12 {
            return Err(ScenarioError::invalid(
                "domain",
                format!(
                    "is {} × {}: the vortex is defined on a unit box",
                    g.x.length(),
                    g.y.length()
                ),
                "use x and y ranges of length 1, e.g. [0, 1]",
            ));
        }
        Ok(Box::new(OtRuntime {
            lo: [g.x.lo, g.y.lo],
        }))
    }
}

register_plugin!(
    Problem,
    "orszag_tang",
    "Orszag–Tang vortex on the periodic unit box; errors: L1 of every field against Athena++ at t = 0.25, density L1 against our converged run at t = 0.5",
    r#"{"type": "orszag_tang"}"#
);

#[derive(Debug)]
struct OtRuntime {
    lo: [f64; 2],
}

impl OtRuntime {
    /// The stored solution at the observation's time and domain: Athena++
    /// where it has one, else our own.
    fn reference(&self, obs: &Observation) -> Option<&'static Reference> {
        [orszag_tang_athena(), orszag_tang_own()]
            .into_iter()
            .find(|r| r.applies(obs))
    }
}

const B0: f64 = 0.282_094_791_773_878_14; // 1/√(4π)

impl InitialField for OtRuntime {
    fn mean_field(&self) -> [f64; 2] {
        [0.0, 0.0]
    }
    fn vector_potential(&self, x: f64, y: f64) -> f64 {
        let (x, y) = (x - self.lo[0], y - self.lo[1]);
        B0 * ((4.0 * PI * x).cos() / (4.0 * PI) + (2.0 * PI * y).cos() / (2.0 * PI))
    }
    fn field(&self, x: f64, y: f64) -> [f64; 2] {
        let (x, y) = (x - self.lo[0], y - self.lo[1]);
        [-B0 * (2.0 * PI * y).sin(), B0 * (4.0 * PI * x).sin()]
    }
}

impl ProblemRuntime for OtRuntime {
    fn primary_error(&self) -> Option<&'static str> {
        Some("density_l1")
    }

    fn initial_state(&self, x: f64, y: f64) -> FluidState {
        let (x, y) = (x - self.lo[0], y - self.lo[1]);
        FluidState {
            rho: 25.0 / (36.0 * PI),
            u: -(2.0 * PI * y).sin(),
            v: (2.0 * PI * x).sin(),
            p: 5.0 / (12.0 * PI),
        }
    }

    fn magnetic(&self) -> Option<&dyn InitialField> {
        Some(self)
    }

    fn errors(&self, obs: &Observation) -> BTreeMap<String, f64> {
        let mut out = errors_against(self.reference(obs), obs);
        out.insert(
            "density_point_symmetry".into(),
            density_point_symmetry(obs.grid, obs.state),
        );
        out
    }

    fn error_references(
        &self,
        obs: &Observation,
        errors: &BTreeMap<String, f64>,
    ) -> BTreeMap<String, String> {
        references_of(self.reference(obs), obs, errors)
    }
}
