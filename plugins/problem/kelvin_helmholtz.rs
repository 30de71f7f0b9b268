//! Kelvin–Helmholtz instability of a dense band moving through a lighter gas
//! in a periodic box (two slip surfaces), seeded with one mode. Error: the
//! measured linear growth rate against the compressible vortex-sheet
//! dispersion relation (Landau 1944, Miles 1958), solved for the problem's
//! own parameters.
//!
//! Measurement: after every step the mass-weighted Fourier amplitude of `v_y`
//! at the seeded wavenumber is taken over the particles of each half of the
//! box (one interface each); their rms, `A(t)`, is fitted as `ln A = a + σ t`
//! by least squares over the linear phase: the part of `fit_window` where `A`
//! has grown from `fit_growth[0]` to `fit_growth[1]` times its initial value
//! (default 2 to 6: after the seed, which is not the eigenmode, has relaxed;
//! before saturation, whose onset at 128² is near 6×, where the local rate
//! starts to fall: docs/findings.md, section 5, with its command,
//! 2026-12-14).

use crate::checkpoint::{StateError, StateSection};
use crate::diagnostics::{sin_cos_block, sum_in_chunks};
use crate::error::ScenarioError;
use crate::plugin::BuildContext;
use crate::plugins::problem::exact::vortex_sheet::VortexSheet;
use crate::plugins::problem::{
    FluidState, InitialField, Observation, Problem, ProblemRuntime, UniformField,
};
use crate::register_plugin;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::f64::consts::PI;

/// The Kelvin–Helmholtz set-up (defaults: ρ 1 / 2, ΔU = 1, p = 2.5, mode 2 in a unit box).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KelvinHelmholtz {
    /// Density outside the band.
    #[serde(default = "d_rho_out")]
    pub rho_outer: f64,
    /// Density inside the band.
    #[serde(default = "d_rho_in")]
    pub rho_inner: f64,
    /// x velocity outside the band.
    #[serde(default = "d_u_out")]
    pub u_outer: f64,
    /// x velocity inside the band.
    #[serde(default = "d_u_in")]
    pub u_inner: f64,
    /// Uniform pressure.
    #[serde(default = "d_p")]
    pub pressure: f64,
    /// Band `[y_lo, y_hi]` as fractions of the box height.
    #[serde(default = "d_band")]
    pub band: [f64; 2],
    /// Seed amplitude of `v_y = A sin(k x)`.
    #[serde(default = "d_amp")]
    pub amplitude: f64,
    /// Seeded mode number: `k = 2π mode / L_x`.
    #[serde(default = "d_mode")]
    pub mode: u32,
    /// Gaussian half-width of the seed around each interface (box-height fraction).
    #[serde(default = "d_width")]
    pub seed_width: f64,
    /// Time window `[t0, t1]` within which the growth rate is fitted.
    #[serde(default = "d_window")]
    pub fit_window: [f64; 2],
    /// Growth factors `[g0, g1]` of `A(t)/A(0)` that bound the fit.
    #[serde(default = "d_growth")]
    pub fit_growth: [f64; 2],
    /// Uniform magnetic field along the flow (0: hydrodynamics). A field
    /// makes this the MHD Kelvin–Helmholtz problem: tension stabilises the
    /// sheet, completely when `ρ₁ρ₂ΔU²/(ρ₁+ρ₂)² < 2B²/(ρ₁+ρ₂)` (Chandrasekhar;
    /// `ΔU < 2 v_A` for equal densities).
    #[serde(default)]
    pub b_x: f64,
}

fn d_growth() -> [f64; 2] {
    [2.0, 6.0]
}

fn d_rho_out() -> f64 {
    1.0
}
fn d_rho_in() -> f64 {
    2.0
}
fn d_u_out() -> f64 {
    -0.5
}
fn d_u_in() -> f64 {
    0.5
}
fn d_p() -> f64 {
    2.5
}
fn d_band() -> [f64; 2] {
    [0.25, 0.75]
}
fn d_amp() -> f64 {
    0.01
}
fn d_mode() -> u32 {
    2
}
fn d_width() -> f64 {
    0.05
}
fn d_window() -> [f64; 2] {
    [0.0, 0.8]
}

#[typetag::serde(name = "kelvin_helmholtz")]
impl Problem for KelvinHelmholtz {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn ProblemRuntime>, ScenarioError> {
        if !(ctx.grid.x.periodic() && ctx.grid.y.periodic()) {
            return Err(ScenarioError::invalid(
                "boundaries",
                "are not periodic on every side",
                "the band set-up needs a periodic box",
            ));
        }
        for (f, v) in [
            ("problem.rho_outer", self.rho_outer),
            ("problem.rho_inner", self.rho_inner),
            ("problem.pressure", self.pressure),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ScenarioError::invalid(
                    f,
                    format!("is {v}: must be positive"),
                    "use a positive value",
                ));
            }
        }
        let [b0, b1] = self.band;
        if !(0.0 < b0 && b0 < 0.5 && 0.5 < b1 && b1 < 1.0) {
            return Err(ScenarioError::invalid(
                "problem.band",
                format!("is [{b0}, {b1}]"),
                "give 0 < y_lo < 0.5 < y_hi < 1 (fractions of the height; one interface in each half, where the growth is measured)",
            ));
        }
        if self.mode == 0 {
            return Err(ScenarioError::invalid(
                "problem.mode",
                "is 0",
                "seed mode 1 or higher",
            ));
        }
        if !(self.seed_width.is_finite() && self.seed_width > 0.0) {
            return Err(ScenarioError::invalid(
                "problem.seed_width",
                format!("is {}", self.seed_width),
                "use a positive width such as 0.05",
            ));
        }
        if !self.amplitude.is_finite() {
            return Err(ScenarioError::invalid(
                "problem.amplitude",
                format!("is {}", self.amplitude),
                "use a small seed amplitude such as 0.01",
            ));
        }
        let [t0, t1] = self.fit_window;
        if !(0.0 <= t0 && t0 < t1 && t1 <= ctx.t_end) {
            return Err(ScenarioError::invalid(
                "problem.fit_window",
                format!("is [{t0}, {t1}] with t_end = {}", ctx.t_end),
                "give 0 ≤ t0 < t1 ≤ time.t_end",
            ));
        }
        let [g0, g1] = self.fit_growth;
        if !(g0.is_finite() && g1.is_finite() && 1.0 <= g0 && g0 < g1) {
            return Err(ScenarioError::invalid(
                "problem.fit_growth",
                format!("is [{g0}, {g1}]"),
                "give growth factors 1 ≤ g0 < g1, e.g. [2, 6]",
            ));
        }
        let k = 2.0 * PI * self.mode as f64 / ctx.grid.x.length();
        let sheet = VortexSheet {
            k,
            rho1: self.rho_outer,
            u1: self.u_outer,
            c1: (ctx.gamma * self.pressure / self.rho_outer).sqrt(),
            rho2: self.rho_inner,
            u2: self.u_inner,
            c2: (ctx.gamma * self.pressure / self.rho_inner).sqrt(),
        };
        let theory = sheet.growth_rate().map_err(|e| {
            ScenarioError::invalid(
                "problem",
                format!("has no unstable vortex-sheet mode: {e}"),
                "lower the shear or raise the sound speed",
            )
        })?;
        if !self.b_x.is_finite() {
            return Err(ScenarioError::invalid(
                "problem.b_x",
                format!("is {}", self.b_x),
                "use a finite field, or 0 for hydrodynamics",
            ));
        }
        let (y0, h) = (ctx.grid.y.lo, ctx.grid.y.length());
        Ok(Box::new(KhRuntime {
            cfg: self.clone(),
            k,
            x0: ctx.grid.x.lo,
            y0,
            h,
            theory,
            series: Vec::new(),
            field: UniformField([self.b_x, 0.0]),
        }))
    }
}

register_plugin!(
    Problem,
    "kelvin_helmholtz",
    "shear band with a seeded mode; errors: linear growth rate vs the compressible vortex sheet (Landau-Miles)",
    r#"{"type": "kelvin_helmholtz", "amplitude": 0.01, "mode": 2, "fit_window": [0.0, 0.8], "fit_growth": [2.0, 6.0]}"#
);

#[derive(Debug)]
struct KhRuntime {
    cfg: KelvinHelmholtz,
    k: f64,
    x0: f64,
    y0: f64,
    h: f64,
    theory: f64,
    /// (t, A(t)).
    series: Vec<(f64, f64)>,
    /// The uniform field along the flow (used when `b_x ≠ 0`).
    field: UniformField,
}

impl KhRuntime {
    /// Chandrasekhar's incompressible growth rate with the field along the
    /// flow: `σ² = k² [ρ₁ρ₂ΔU²/(ρ₁+ρ₂)² − 2B²/(ρ₁+ρ₂)]`, 0 where stable.
    fn incompressible_rate(&self) -> f64 {
        self.incompressible_rate_with(self.cfg.b_x)
    }

    fn incompressible_rate_with(&self, b: f64) -> f64 {
        let c = &self.cfg;
        let (r1, r2) = (c.rho_outer, c.rho_inner);
        let du = c.u_inner - c.u_outer;
        let s2 = r1 * r2 * du * du / (r1 + r2).powi(2) - 2.0 * b * b / (r1 + r2);
        self.k * s2.max(0.0).sqrt()
    }
}

impl KhRuntime {
    fn amplitude(&self, obs: &Observation) -> f64 {
        let p = obs.particles;
        // Per half: Σ m v cos, Σ m v sin, Σ m; over fixed chunks of
        // particles in parallel, the chunks' sums added in order (the same
        // bits for any thread count).
        // The sines and cosines are taken a block at a time, in vector
        // lanes; the sums stay in particle order.
        const CHUNK: usize = 4096;
        const BLOCK: usize = 256;
        // acc[3 h + q]: sum q of half h.
        let (x, y, m, v) = (
            p.x.as_slice(),
            p.y.as_slice(),
            p.m.as_slice(),
            p.v.as_slice(),
        );
        let acc = sum_in_chunks(p.len(), CHUNK, |chunk| {
            let mut acc = [0.0f64; 6];
            let (mut theta, mut sin, mut cos) = ([0.0; BLOCK], [0.0; BLOCK], [0.0; BLOCK]);
            let end = chunk.end;
            for start in chunk.step_by(BLOCK) {
                let ks = start..end.min(start + BLOCK);
                let n = ks.len();
                for (t, &x) in theta.iter_mut().zip(&x[ks.clone()]) {
                    *t = self.k * (x - self.x0);
                }
                sin_cos_block(&theta[..n], &mut sin[..n], &mut cos[..n]);
                let (y, m, v) = (&y[ks.clone()], &m[ks.clone()], &v[ks]);
                for i in 0..n {
                    let half = usize::from((y[i] - self.y0) / self.h >= 0.5);
                    let a = &mut acc[3 * half..3 * half + 3];
                    a[0] += m[i] * v[i] * cos[i];
                    a[1] += m[i] * v[i] * sin[i];
                    a[2] += m[i];
                }
            }
            acc
        });
        let amp = |a: &[f64]| 2.0 * a[0].hypot(a[1]) / a[2].max(f64::MIN_POSITIVE);
        ((amp(&acc[..3]).powi(2) + amp(&acc[3..]).powi(2)) / 2.0).sqrt()
    }

    /// The fit's time span: inside `fit_window`, from the first time `A`
    /// reaches `g0 A(0)` to the first time it reaches `g1 A(0)`.
    fn fit_span(&self) -> (f64, f64) {
        let [t0, t1] = self.cfg.fit_window;
        let [g0, g1] = self.cfg.fit_growth;
        let a0 = self.series.first().map_or(0.0, |s| s.1);
        let first = |g: f64| {
            self.series
                .iter()
                .find(|(t, a)| *t >= t0 && *a >= g * a0)
                .map_or(t1, |s| s.0)
        };
        (first(g0).max(t0), first(g1).min(t1))
    }

    /// Least-squares slope of ln A over the fit span.
    fn growth_rate(&self) -> f64 {
        let (t0, t1) = self.fit_span();
        let pts: Vec<(f64, f64)> = self
            .series
            .iter()
            .filter(|(t, a)| *t >= t0 && *t <= t1 && *a > 0.0)
            .map(|&(t, a)| (t, a.ln()))
            .collect();
        if pts.len() < 3 {
            return f64::NAN;
        }
        let n = pts.len() as f64;
        let (mt, ml) = pts
            .iter()
            .fold((0.0, 0.0), |(a, b), (t, l)| (a + t / n, b + l / n));
        let (mut stl, mut stt) = (0.0, 0.0);
        for (t, l) in &pts {
            stl += (t - mt) * (l - ml);
            stt += (t - mt) * (t - mt);
        }
        stl / stt
    }
}

impl ProblemRuntime for KhRuntime {
    fn primary_error(&self) -> Option<&'static str> {
        // The MHD set-up has no compressible theory to be wrong against.
        (self.cfg.b_x == 0.0).then_some("growth_rate_rel_error")
    }

    fn initial_state(&self, x: f64, y: f64) -> FluidState {
        let c = &self.cfg;
        let eta = (y - self.y0) / self.h;
        let inside = eta > c.band[0] && eta < c.band[1];
        let w = c.seed_width;
        let g = |b: f64| (-(eta - b).powi(2) / (2.0 * w * w)).exp();
        FluidState {
            rho: if inside { c.rho_inner } else { c.rho_outer },
            u: if inside { c.u_inner } else { c.u_outer },
            v: c.amplitude * (self.k * (x - self.x0)).sin() * (g(c.band[0]) + g(c.band[1])),
            p: c.pressure,
        }
    }

    fn observe(&mut self, obs: &Observation) {
        let a = self.amplitude(obs);
        self.series.push((obs.time, a));
    }

    fn save_state(&self, out: &mut StateSection) {
        let (t, a): (Vec<f64>, Vec<f64>) = self.series.iter().copied().unzip();
        out.put_f64s("series_time", &t);
        out.put_f64s("series_amplitude", &a);
    }

    fn load_state(&mut self, saved: &StateSection) -> Result<(), StateError> {
        let t = saved.f64s("series_time")?;
        let a = saved.f64s_of_len("series_amplitude", t.len())?;
        self.series = t.iter().copied().zip(a.iter().copied()).collect();
        Ok(())
    }

    fn magnetic(&self) -> Option<&dyn InitialField> {
        (self.cfg.b_x != 0.0).then_some(&self.field as &dyn InitialField)
    }

    fn errors(&self, _obs: &Observation) -> BTreeMap<String, f64> {
        let rate = self.growth_rate();
        let (t0, t1) = self.fit_span();
        let a0 = self.series.first().map_or(f64::NAN, |s| s.1);
        let a1 = self.series.last().map_or(f64::NAN, |s| s.1);
        if self.cfg.b_x != 0.0 {
            // MHD: the compressible theory above is hydrodynamic; compare
            // with the incompressible one (about 6% above the compressible
            // rate for the default hydro set-up) and report the growth.
            let inc = self.incompressible_rate();
            return BTreeMap::from([
                ("growth_rate_fit_start".to_string(), t0),
                ("growth_rate_fit_end".to_string(), t1),
                ("growth_rate".to_string(), rate),
                ("growth_rate_theory_incompressible".to_string(), inc),
                ("growth_rate_hydro_theory".to_string(), self.theory),
                (
                    "growth_rate_theory_incompressible_no_field".to_string(),
                    self.incompressible_rate_with(0.0),
                ),
                ("amplitude_growth".to_string(), a1 / a0),
            ]);
        }
        BTreeMap::from([
            ("growth_rate_fit_start".to_string(), t0),
            ("growth_rate_fit_end".to_string(), t1),
            ("growth_rate".to_string(), rate),
            ("growth_rate_theory".to_string(), self.theory),
            (
                "growth_rate_rel_error".to_string(),
                (rate - self.theory).abs() / self.theory,
            ),
        ])
    }
}
