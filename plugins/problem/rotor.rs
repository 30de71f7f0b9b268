//! Magnetic rotor (Balsara & Spicer 1999): a dense disc spinning in a
//! uniform field launches torsional Alfvén waves and is braked by them. A
//! test of strong magnetic forces and rotation with no closed form: with
//! Athena++'s set-up (its taper, its initial pressure, the default
//! parameters, γ = 1.4, the unit box) the errors of density, pressure,
//! velocity and B at t = 0.15 are measured against Athena++ at 512²
//! averaged to 256² (see
//! [`crate::plugins::problem::reference`]); otherwise the run reports its
//! health and conservation only.

use crate::error::ScenarioError;
use crate::plugin::BuildContext;
use crate::plugins::problem::{
    FluidState, InitialField, Observation, Problem, ProblemRuntime, UniformField,
};
use crate::register_plugin;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

use crate::plugins::problem::measures::{density_point_symmetry, require_positive};
use crate::plugins::problem::reference::{errors_against, references_of, rotor_athena, Reference};

/// `{"type": "rotor", "b_x": 1.4105, "omega": 20, "rho_disc": 10, "pressure": 1}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rotor {
    /// Uniform field `B_x` (default `5/√(4π)`).
    #[serde(default = "d_bx")]
    pub b_x: f64,
    /// Angular velocity of the disc (`v_φ = ω r` inside `r₀`).
    #[serde(default = "d_omega")]
    pub omega: f64,
    /// Disc density (ambient 1).
    #[serde(default = "d_rho")]
    pub rho_disc: f64,
    /// Ambient pressure: everywhere with `initial_pressure: uniform`; the
    /// disc adds `(γ − 1) ρv²/2` to it with `athena`.
    #[serde(default = "d_p")]
    pub pressure: f64,
    /// Disc radius `r₀` and taper radius `r₁`.
    #[serde(default = "d_radii")]
    pub radii: [f64; 2],
    /// How the disc's edge falls to the ambient state between `r₀` and `r₁`,
    /// with `f = (r₁ − r)/(r₁ − r₀)` and `ρ = 1 + (ρ_disc − 1) f` either way.
    #[serde(default)]
    pub taper: Taper,
    /// The gas pressure the disc starts with.
    #[serde(default)]
    pub initial_pressure: InitialPressure,
}

/// The rotor's initial gas pressure.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialPressure {
    /// `p` everywhere (Balsara & Spicer 1999, Tóth 2000).
    #[default]
    Uniform,
    /// Athena++'s `rotor.cpp`, which sets the total energy to `p/(γ − 1) +
    /// B²/2 + ρv²`: the kinetic energy without its ½, so the gas holds
    /// `ρv²/2` more internal energy and starts at `p + (γ − 1) ρv²/2` (9 at
    /// the disc's rim with the default parameters, 1 outside).
    Athena,
}

/// The rotor's taper between the disc and the ambient gas.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Taper {
    /// Balsara & Spicer (1999): the speed falls linearly, `|v| = f ω r₀`.
    #[default]
    Velocity,
    /// Athena++'s `rotor.cpp`: the momentum falls linearly, `ρ v = f ρ_disc
    /// ω (−y, x)` about the centre, so `|v| = f ρ_disc ω r / ρ`.
    Momentum,
}

fn d_bx() -> f64 {
    5.0 / (4.0 * std::f64::consts::PI).sqrt()
}
fn d_omega() -> f64 {
    20.0
}
fn d_rho() -> f64 {
    10.0
}
fn d_p() -> f64 {
    1.0
}
fn d_radii() -> [f64; 2] {
    [0.1, 0.115]
}

#[typetag::serde(name = "rotor")]
impl Problem for Rotor {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn ProblemRuntime>, ScenarioError> {
        require_positive(&[
            ("problem.rho_disc", self.rho_disc),
            ("problem.pressure", self.pressure),
            ("problem.radii[0]", self.radii[0]),
        ])?;
        for (f, v) in [("problem.b_x", self.b_x), ("problem.omega", self.omega)] {
            if !v.is_finite() {
                return Err(ScenarioError::invalid(
                    f,
                    format!("is {v}: must be finite"),
                    "use e.g. b_x 1.4105, omega 20",
                ));
            }
        }
        if self.radii[1].is_nan() || self.radii[1] <= self.radii[0] {
            return Err(ScenarioError::invalid(
                "problem.radii",
                format!(
                    "is {:?}: the taper radius must exceed the disc radius",
                    self.radii
                ),
                "use [0.1, 0.115]",
            ));
        }
        let g = ctx.grid;
        let centre = [0.5 * (g.x.lo + g.x.hi()), 0.5 * (g.y.lo + g.y.hi())];
        if self.radii[1] >= 0.5 * g.x.length().min(g.y.length()) {
            return Err(ScenarioError::invalid(
                "problem.radii",
                "put the disc beyond the box",
                "use radii well inside the box (default [0.1, 0.115] on a unit box)",
            ));
        }
        // Athena++'s set-up, to the digits a scenario file writes.
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
        let athenas = self.taper == Taper::Momentum
            && self.initial_pressure == InitialPressure::Athena
            && close(self.b_x, d_bx())
            && close(self.omega, d_omega())
            && close(self.rho_disc, d_rho())
            && close(self.pressure, d_p())
            && close(self.radii[0], d_radii()[0])
            && close(self.radii[1], d_radii()[1])
            && close(ctx.gamma, 1.4);
        Ok(Box::new(RotorRuntime {
            cfg: self.clone(),
            centre,
            field: UniformField([self.b_x, 0.0]),
            gamma: ctx.gamma,
            reference: athenas.then(rotor_athena),
        }))
    }
}

register_plugin!(
    Problem,
    "rotor",
    "magnetic rotor (Balsara & Spicer): dense spinning disc in a uniform field; errors against Athena++ at t = 0.15 with its taper and initial pressure",
    r#"{"type": "rotor", "b_x": 1.4104739588693906, "omega": 20.0, "rho_disc": 10.0, "pressure": 1.0}"#
);

#[derive(Debug)]
struct RotorRuntime {
    cfg: Rotor,
    centre: [f64; 2],
    field: UniformField,
    /// Ratio of specific heats, for Athena++'s initial pressure.
    gamma: f64,
    /// Athena++'s solution, for Athena++'s set-up.
    reference: Option<&'static Reference>,
}

impl ProblemRuntime for RotorRuntime {
    fn primary_error(&self) -> Option<&'static str> {
        self.reference.map(|_| "density_l1")
    }

    fn initial_state(&self, x: f64, y: f64) -> FluidState {
        let (dx, dy) = (x - self.centre[0], y - self.centre[1]);
        let r = dx.hypot(dy);
        let [r0, r1] = self.cfg.radii;
        let w = self.cfg.omega;
        let (rho, u, v) = if r < r0 {
            (self.cfg.rho_disc, -w * dy, w * dx)
        } else if r < r1 {
            let f = (r1 - r) / (r1 - r0);
            let rho = 1.0 + (self.cfg.rho_disc - 1.0) * f;
            // The angular velocity the taper gives at r.
            let s = match self.cfg.taper {
                Taper::Velocity => f * w * r0 / r,
                Taper::Momentum => f * self.cfg.rho_disc * w / rho,
            };
            (rho, -s * dy, s * dx)
        } else {
            (1.0, 0.0, 0.0)
        };
        let p = match self.cfg.initial_pressure {
            InitialPressure::Uniform => self.cfg.pressure,
            InitialPressure::Athena => {
                self.cfg.pressure + (self.gamma - 1.0) * 0.5 * rho * (u * u + v * v)
            }
        };
        FluidState { rho, u, v, p }
    }

    fn magnetic(&self) -> Option<&dyn InitialField> {
        Some(&self.field)
    }

    fn errors(&self, obs: &Observation) -> BTreeMap<String, f64> {
        let mut out = errors_against(self.reference, obs);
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
        references_of(self.reference, obs, errors)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn runtime_with(taper: Taper, initial_pressure: InitialPressure) -> RotorRuntime {
        let cfg = Rotor {
            b_x: d_bx(),
            omega: d_omega(),
            rho_disc: d_rho(),
            pressure: d_p(),
            radii: d_radii(),
            taper,
            initial_pressure,
        };
        RotorRuntime {
            cfg,
            centre: [0.5, 0.5],
            field: UniformField([d_bx(), 0.0]),
            gamma: 1.4,
            reference: None,
        }
    }

    fn runtime(taper: Taper) -> RotorRuntime {
        runtime_with(taper, InitialPressure::Uniform)
    }

    /// Athena++'s initial total energy, `p/(γ − 1) + B²/2 + ρv²`, is ours
    /// with its pressure: at r = 0.05 in the disc (ρ = 10, |v| = 1) the gas
    /// starts at p = 1 + 0.4 · 5 = 3, at rest outside at p = 1, and the
    /// uniform set-up has p = 1 everywhere.
    #[test]
    fn athenas_initial_pressure_holds_the_kinetic_energy_twice() {
        let rt = runtime_with(Taper::Momentum, InitialPressure::Athena);
        let s = rt.initial_state(0.5, 0.55);
        let kinetic = 0.5 * s.rho * (s.u * s.u + s.v * s.v);
        let athena_total = 1.0 / 0.4 + s.rho * (s.u * s.u + s.v * s.v);
        assert!((s.p - 3.0).abs() < 1e-12, "{s:?}");
        assert!((s.p / 0.4 + kinetic - athena_total).abs() < 1e-12);
        assert_eq!(rt.initial_state(0.5, 0.8).p, 1.0);
        assert_eq!(runtime(Taper::Momentum).initial_state(0.5, 0.55).p, 1.0);
    }

    /// In the taper (r = 0.1075, f = 1/2, ρ = 5.5) Athena++'s `rotor.cpp`
    /// sets the momentum to `f ρ_disc ω r` (5 ω r, speed 0.909 ω r) and
    /// Balsara & Spicer the speed to `f ω r₀` (0.05 ω); both agree in the
    /// disc (`ω r`) and outside (at rest).
    #[test]
    fn the_tapers_are_athenas_and_balsara_spicers() {
        let r = 0.1075;
        // Points straight above the centre, where v = (−ω_eff r, 0).
        let at = |t: Taper, r: f64| runtime(t).initial_state(0.5, 0.5 + r);
        let near = |a: f64, b: f64| (a - b).abs() < 1e-12;
        for t in [Taper::Momentum, Taper::Velocity] {
            let s = at(t, 0.05);
            assert!(
                near(s.rho, 10.0) && near(s.u, -20.0 * 0.05) && s.v == 0.0,
                "{s:?}"
            );
            let s = at(t, 0.2);
            assert!(near(s.rho, 1.0) && s.u == 0.0 && s.v == 0.0, "{s:?}");
        }
        let m = at(Taper::Momentum, r);
        assert!(
            near(m.rho, 5.5) && near(m.rho * m.u, -5.0 * 20.0 * r),
            "{m:?}"
        );
        let v = at(Taper::Velocity, r);
        assert!(near(v.rho, 5.5) && near(v.u, -0.5 * 20.0 * 0.1), "{v:?}");
    }
}
