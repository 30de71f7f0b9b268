//! Linear growth rate of the compressible Kelvin–Helmholtz instability of a
//! plane vortex sheet (Landau 1944; Miles 1958; see also Landau & Lifshitz,
//! *Fluid Mechanics*, §84).
//!
//! Two uniform half-spaces of inviscid ideal gas are separated by the plane
//! `y = 0`: region 1 (`y < 0`) has density `ρ1`, velocity `U1 x̂` and sound
//! speed `c1`; region 2 (`y > 0`) has `ρ2`, `U2 x̂`, `c2`. Perturbations are
//! two-dimensional, `∝ exp(i(kx − ωt))`, and decay away from the sheet as
//! `exp(m1 y)` for `y < 0` and `exp(−m2 y)` for `y > 0`. Continuity of the
//! normal displacement and of the pressure gives the dispersion relation
//!
//! ```text
//! ρ1 (ω − kU1)² / m1 + ρ2 (ω − kU2)² / m2 = 0,
//! m_j² = k² − (ω − kU_j)² / c_j²,   Re m_j > 0.
//! ```
//!
//! In the incompressible limit `m_j = k` and the unstable root is
//! `ω0 = k (ρ1U1 + ρ2U2)/(ρ1 + ρ2) + i k |U2 − U1| √(ρ1ρ2)/(ρ1 + ρ2)`.
//!
//! **Method.** The compressible root is followed from `ω0` by numerical
//! continuation in the compressibility: with `m_j² = k² − λ (ω − kU_j)²/c_j²`
//! the parameter `λ` goes from 0 (incompressible, root `ω0` exactly) to 1, with
//! a complex Newton iteration (analytic derivative) at each step. Scaling `λ`
//! is the same as scaling both sound speeds by `1/√λ`, so the convective Mach
//! number grows monotonically along the path. If the continuation fails, the
//! squared dispersion relation — a real polynomial of degree ≤ 6 in ω — is
//! solved through its companion matrix to decide whether any root with
//! `Im ω > 0` on the physical sheet `Re m_j > 0` exists at all: if none does
//! the sheet is stable and [`VortexSheetError::Stable`] is returned.
//!
//! **Closed form for equal densities and sound speeds** (`ρ1 = ρ2`,
//! `c1 = c2 = c`, `U2 − U1 = 2V`). In the frame of the mean velocity the root
//! is purely imaginary, `ω = iσ`. Writing `Ω± = ω ∓ kV`, squaring the
//! dispersion relation and dividing out the spurious factor `Ω+² − Ω−²` gives
//! `2k²c²(ω² + k²V²) = (ω² − k²V²)²`, i.e.
//!
//! ```text
//! ω² = k² [ c² + V² − c √(c² + 4V²) ],
//! σ  = k √( c √(c² + 4V²) − c² − V² ),
//! ```
//!
//! which is negative (unstable) exactly when `V < √2 c`, i.e.
//! `|ΔU| < 2√2 c`, and tends to the incompressible `σ = kV` as `c → ∞`. It is
//! implemented in [`equal_density_growth_rate`] and used as a test.

use nalgebra::{Complex, DMatrix, Schur};
use thiserror::Error;

/// A plane vortex sheet between two uniform compressible half-spaces.
///
/// Region 1 lies below the sheet (`y < 0`), region 2 above (`y > 0`);
/// `k` is the (positive) wavenumber of the perturbation along the flow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VortexSheet {
    /// Wavenumber `k > 0` along the flow direction.
    pub k: f64,
    /// Density of region 1.
    pub rho1: f64,
    /// Flow velocity of region 1 (along x).
    pub u1: f64,
    /// Sound speed of region 1.
    pub c1: f64,
    /// Density of region 2.
    pub rho2: f64,
    /// Flow velocity of region 2 (along x).
    pub u2: f64,
    /// Sound speed of region 2.
    pub c2: f64,
}

/// Errors returned when computing the unstable root of a vortex sheet.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum VortexSheetError {
    /// A parameter is not finite or out of range.
    #[error("invalid vortex-sheet parameter {name} = {value}: {reason}")]
    InvalidParameter {
        /// Name of the offending field.
        name: &'static str,
        /// Its value.
        value: f64,
        /// Why it was rejected.
        reason: &'static str,
    },
    /// No root with `Im ω > 0` exists: the sheet is linearly stable to
    /// two-dimensional perturbations of this wavenumber (no shear, or a
    /// velocity jump so large compared with the sound speeds that the
    /// instability is suppressed, e.g. `|ΔU| >= 2√2 c` for equal densities
    /// and sound speeds).
    #[error(
        "vortex sheet is stable: no root with Im(omega) > 0 exists \
         (|dU| = {delta_u}, |dU|/c1 = {mach1}, |dU|/c2 = {mach2})"
    )]
    Stable {
        /// `|U2 − U1|`.
        delta_u: f64,
        /// `|U2 − U1| / c1`.
        mach1: f64,
        /// `|U2 − U1| / c2`.
        mach2: f64,
    },
    /// The Newton continuation failed although an unstable root appears to
    /// exist (typically extremely close to the stability boundary).
    #[error("Newton iteration for the vortex-sheet dispersion relation did not converge: {0}")]
    NoConvergence(&'static str),
}

/// Relative tolerance on Newton steps.
const NEWTON_TOL: f64 = 1e-14;
/// Maximum Newton iterations per continuation step.
const NEWTON_MAX_ITER: usize = 60;
/// Growth rates below this fraction of `k |ΔU|` are treated as zero.
const MIN_GROWTH: f64 = 1e-9;

/// Principal square root with `Re >= 0` enforced (the physical branch).
fn physical_sqrt(z: Complex<f64>) -> Complex<f64> {
    let s = z.sqrt();
    if s.re < 0.0 {
        -s
    } else {
        s
    }
}

/// Closed-form growth rate for equal densities and sound speeds:
/// `σ = k √(c √(c² + 4V²) − c² − V²)` with `V = |ΔU|/2` (see the module
/// docs for the derivation). Returns `0` when `|ΔU| >= 2√2 c` (stable).
pub fn equal_density_growth_rate(k: f64, delta_u: f64, c: f64) -> f64 {
    let v = 0.5 * delta_u.abs();
    let s2 = c * (c * c + 4.0 * v * v).sqrt() - c * c - v * v;
    k.abs() * s2.max(0.0).sqrt()
}

/// Dimensionless form of the problem: `ω = k (Ū + |ΔU| z)` with
/// `Ū = (U1 + U2)/2`; region velocities `w_j = (U_j − Ū)/|ΔU| = ±1/2`,
/// densities normalised by `ρ1 + ρ2`, sound speeds by `|ΔU|`.
#[derive(Debug, Clone, Copy)]
struct Scaled {
    rho: [f64; 2],
    w: [f64; 2],
    c: [f64; 2],
}

impl Scaled {
    /// `D(z)`, `D'(z)` and the magnitude scale `Σ|term_j|` at compressibility
    /// parameter `lambda` (1 = physical).
    fn eval(&self, z: Complex<f64>, lambda: f64) -> (Complex<f64>, Complex<f64>, f64) {
        let mut d = Complex::new(0.0, 0.0);
        let mut dd = Complex::new(0.0, 0.0);
        let mut scale = 0.0;
        for j in 0..2 {
            let a = z - self.w[j];
            let inv_c2 = lambda / (self.c[j] * self.c[j]);
            let n = physical_sqrt(Complex::new(1.0, 0.0) - a * a * inv_c2);
            let term = a * a * self.rho[j] / n;
            d += term;
            scale += term.norm();
            dd += (a * 2.0 / n + a * a * a * inv_c2 / (n * n * n)) * self.rho[j];
        }
        (d, dd, scale)
    }

    /// Newton iteration at fixed `lambda`; returns the root if it converged
    /// to a point with a small relative residual.
    fn newton(&self, mut z: Complex<f64>, lambda: f64) -> Option<Complex<f64>> {
        for _ in 0..NEWTON_MAX_ITER {
            let (d, dd, _) = self.eval(z, lambda);
            let step = d / dd;
            if !(step.re.is_finite() && step.im.is_finite()) {
                return None;
            }
            z -= step;
            if step.norm() <= NEWTON_TOL * (1.0 + z.norm()) {
                let (d, _, scale) = self.eval(z, lambda);
                return (d.norm() <= 1e-11 * scale).then_some(z);
            }
        }
        None
    }

    /// Follows the incompressible root to `lambda = 1`.
    fn continuation(&self) -> Option<Complex<f64>> {
        let z0 = Complex::new(
            self.rho[0] * self.w[0] + self.rho[1] * self.w[1],
            (self.rho[0] * self.rho[1]).sqrt(),
        );
        let mut lambda = 0.0_f64;
        let mut z = z0;
        let mut prev: Option<(f64, Complex<f64>)> = None;
        let mut step = 1.0 / 32.0;
        for _ in 0..100_000 {
            if lambda >= 1.0 {
                return Some(z);
            }
            let target = (lambda + step).min(1.0);
            let guess = match prev {
                Some((lp, zp)) => z + (z - zp) * ((target - lambda) / (lambda - lp)),
                None => z,
            };
            match self.newton(guess, target) {
                Some(zn) if zn.im > MIN_GROWTH && (zn - guess).norm() <= 0.25 * (zn.im + step) => {
                    prev = Some((lambda, z));
                    z = zn;
                    lambda = target;
                    step = (2.0 * step).min(0.25);
                }
                _ => {
                    step *= 0.5;
                    if step < 1e-10 {
                        return None;
                    }
                }
            }
        }
        None
    }

    /// Coefficients (lowest order first) of the squared dispersion relation
    /// `ρ1² a1⁴ (1 − a2²/c2²) − ρ2² a2⁴ (1 − a1²/c1²)`, `a_j = z − w_j`.
    fn squared_polynomial(&self) -> Vec<f64> {
        fn mul(p: &[f64], q: &[f64]) -> Vec<f64> {
            let mut r = vec![0.0; p.len() + q.len() - 1];
            for (i, a) in p.iter().enumerate() {
                for (j, b) in q.iter().enumerate() {
                    r[i + j] += a * b;
                }
            }
            r
        }
        let a: [Vec<f64>; 2] = [vec![-self.w[0], 1.0], vec![-self.w[1], 1.0]];
        let a2 = [mul(&a[0], &a[0]), mul(&a[1], &a[1])];
        let a4 = [mul(&a2[0], &a2[0]), mul(&a2[1], &a2[1])];
        // n_j² = 1 − a_j²/c_j²
        let n2: Vec<Vec<f64>> = (0..2)
            .map(|j| {
                let inv = 1.0 / (self.c[j] * self.c[j]);
                let mut v: Vec<f64> = a2[j].iter().map(|x| -x * inv).collect();
                v[0] += 1.0;
                v
            })
            .collect();
        let t1 = mul(&a4[0], &n2[1]);
        let t2 = mul(&a4[1], &n2[0]);
        let (r1, r2) = (self.rho[0] * self.rho[0], self.rho[1] * self.rho[1]);
        t1.iter().zip(&t2).map(|(x, y)| r1 * x - r2 * y).collect()
    }

    /// All roots of the squared polynomial that are genuine roots of the
    /// dispersion relation on the physical sheet with `Im z > MIN_GROWTH`,
    /// polished by Newton.
    fn unstable_roots_from_polynomial(&self) -> Result<Vec<Complex<f64>>, &'static str> {
        let mut coeffs = self.squared_polynomial();
        let max = coeffs.iter().fold(0.0_f64, |m, c| m.max(c.abs()));
        if !(max.is_finite() && max > 0.0) {
            return Err("degenerate dispersion polynomial");
        }
        while coeffs.len() > 1 && coeffs.last().is_some_and(|c| c.abs() <= 1e-13 * max) {
            coeffs.pop();
        }
        let deg = coeffs.len() - 1;
        if deg == 0 {
            return Ok(Vec::new());
        }
        let lead = coeffs[deg];
        let mut companion = DMatrix::<f64>::zeros(deg, deg);
        for i in 1..deg {
            companion[(i, i - 1)] = 1.0;
        }
        for i in 0..deg {
            companion[(i, deg - 1)] = -coeffs[i] / lead;
        }
        let schur = Schur::try_new(companion, f64::EPSILON, 10_000)
            .ok_or("eigenvalue iteration for the dispersion polynomial failed")?;
        let mut roots: Vec<Complex<f64>> = schur
            .complex_eigenvalues()
            .iter()
            .filter(|z| z.im > MIN_GROWTH)
            .filter_map(|&z| self.newton(z, 1.0))
            .filter(|z| z.im > MIN_GROWTH)
            .collect();
        roots.sort_by(|a, b| b.im.total_cmp(&a.im));
        roots.dedup_by(|a, b| (*a - *b).norm() <= 1e-9 * (1.0 + a.norm()));
        Ok(roots)
    }
}

impl VortexSheet {
    fn validate(&self) -> Result<(), VortexSheetError> {
        let positive = [
            ("k", self.k),
            ("rho1", self.rho1),
            ("c1", self.c1),
            ("rho2", self.rho2),
            ("c2", self.c2),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(VortexSheetError::InvalidParameter {
                    name,
                    value,
                    reason: "must be finite and positive",
                });
            }
        }
        for (name, value) in [("u1", self.u1), ("u2", self.u2)] {
            if !value.is_finite() {
                return Err(VortexSheetError::InvalidParameter {
                    name,
                    value,
                    reason: "must be finite",
                });
            }
        }
        Ok(())
    }

    fn stable_error(&self) -> VortexSheetError {
        let du = (self.u2 - self.u1).abs();
        VortexSheetError::Stable {
            delta_u: du,
            mach1: du / self.c1,
            mach2: du / self.c2,
        }
    }

    fn scaled(&self) -> Scaled {
        let du = (self.u2 - self.u1).abs();
        let mean = 0.5 * (self.u1 + self.u2);
        let rsum = self.rho1 + self.rho2;
        Scaled {
            rho: [self.rho1 / rsum, self.rho2 / rsum],
            w: [(self.u1 - mean) / du, (self.u2 - mean) / du],
            c: [self.c1 / du, self.c2 / du],
        }
    }

    /// Left-hand side of the dispersion relation,
    /// `ρ1 (ω − kU1)²/m1 + ρ2 (ω − kU2)²/m2` with `Re m_j >= 0`, together
    /// with `|term1| + |term2|` (for a relative residual).
    pub fn dispersion(&self, omega: Complex<f64>) -> (Complex<f64>, f64) {
        let mut d = Complex::new(0.0, 0.0);
        let mut scale = 0.0;
        for (rho, u, c) in [(self.rho1, self.u1, self.c1), (self.rho2, self.u2, self.c2)] {
            let om = omega - self.k * u;
            let m = physical_sqrt(Complex::new(self.k * self.k, 0.0) - om * om / (c * c));
            let term = om * om * rho / m;
            d += term;
            scale += term.norm();
        }
        (d, scale)
    }

    /// The unstable root `ω` (with `Im ω > 0`) of the dispersion relation
    /// connected to the incompressible root `ω0`.
    ///
    /// Errors: [`VortexSheetError::InvalidParameter`] for non-finite or
    /// non-positive `k`, densities or sound speeds;
    /// [`VortexSheetError::Stable`] when no root with `Im ω > 0` exists (no
    /// shear, or a supersonic velocity jump beyond the stability boundary;
    /// growth rates below `1e-9 k |ΔU|` count as zero);
    /// [`VortexSheetError::NoConvergence`] if the iteration fails although an
    /// unstable root appears to exist.
    pub fn unstable_root(&self) -> Result<Complex<f64>, VortexSheetError> {
        self.validate()?;
        let du = (self.u2 - self.u1).abs();
        if du == 0.0 {
            return Err(self.stable_error());
        }
        let scaled = self.scaled();
        let z = match scaled.continuation() {
            Some(z) => z,
            None => {
                let roots = scaled
                    .unstable_roots_from_polynomial()
                    .map_err(VortexSheetError::NoConvergence)?;
                match roots.first() {
                    Some(&z) => z,
                    None => return Err(self.stable_error()),
                }
            }
        };
        let mean = 0.5 * (self.u1 + self.u2);
        Ok((Complex::new(mean, 0.0) + z * du) * self.k)
    }

    /// Linear growth rate `σ = Im ω` of the unstable root.
    pub fn growth_rate(&self) -> Result<f64, VortexSheetError> {
        self.unstable_root().map(|w| w.im)
    }

    /// Incompressible growth rate `k |U2 − U1| √(ρ1ρ2)/(ρ1 + ρ2)`. This is a
    /// plain formula: it does not validate the parameters (NaN in, NaN out).
    pub fn incompressible_growth_rate(&self) -> f64 {
        self.k * (self.u2 - self.u1).abs() * (self.rho1 * self.rho2).sqrt()
            / (self.rho1 + self.rho2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn sheet(k: f64, rho1: f64, u1: f64, c1: f64, rho2: f64, u2: f64, c2: f64) -> VortexSheet {
        VortexSheet {
            k,
            rho1,
            u1,
            c1,
            rho2,
            u2,
            c2,
        }
    }

    /// The project's Kelvin–Helmholtz set-up: k = 4π, ρ1 = 1, U1 = −0.5,
    /// ρ2 = 2, U2 = +0.5, uniform p = 2.5, γ = 5/3, c_j = √(γ p/ρ_j).
    fn project_case() -> VortexSheet {
        let gamma = 5.0 / 3.0;
        let p = 2.5;
        sheet(
            4.0 * PI,
            1.0,
            -0.5,
            (gamma * p / 1.0_f64).sqrt(),
            2.0,
            0.5,
            (gamma * p / 2.0_f64).sqrt(),
        )
    }

    fn relative_residual(s: &VortexSheet, omega: Complex<f64>) -> f64 {
        let (d, scale) = s.dispersion(omega);
        d.norm() / scale
    }

    #[test]
    fn incompressible_limit() {
        for (rho1, u1, rho2, u2) in [
            (1.0, -0.5, 2.0, 0.5),
            (1.0, 0.0, 1.0, 1.0),
            (3.0, 2.0, 0.1, -1.0),
        ] {
            let s = sheet(2.0, rho1, u1, 1e8, rho2, u2, 1e8);
            let omega = s.unstable_root().unwrap();
            let rate = s.incompressible_growth_rate();
            assert!(
                ((omega.im - rate) / rate).abs() < 1e-8,
                "{} vs {rate}",
                omega.im
            );
            let re0 = s.k * (rho1 * u1 + rho2 * u2) / (rho1 + rho2);
            assert!((omega.re - re0).abs() < 1e-8 * (1.0 + re0.abs()));
        }
    }

    #[test]
    fn residual_at_root_is_tiny() {
        let cases = [
            project_case(),
            sheet(1.0, 1.0, -0.5, 1.0, 1.0, 0.5, 1.0),
            sheet(3.0, 1.0, 0.0, 0.7, 5.0, 1.2, 0.3),
            sheet(0.5, 0.2, 10.0, 2.0, 1.0, 11.0, 1.0),
        ];
        for s in cases {
            let omega = s.unstable_root().unwrap();
            assert!(omega.im > 0.0);
            let r = relative_residual(&s, omega);
            assert!(r < 1e-10, "residual {r} for {s:?}");
        }
    }

    #[test]
    fn equal_density_closed_form() {
        // ρ1 = ρ2 = 1, U = ±V, c = 1, over a range of Mach numbers below the
        // stability boundary |ΔU| = 2√2 c.
        for &du in &[0.1, 0.5, 1.0, 1.5, 2.0, 2.5, 2.7, 2.8] {
            let s = sheet(1.3, 1.0, -0.5 * du, 1.0, 1.0, 0.5 * du, 1.0);
            let omega = s.unstable_root().unwrap();
            let exact = equal_density_growth_rate(1.3, du, 1.0);
            assert!(
                ((omega.im - exact) / exact).abs() < 1e-10,
                "du = {du}: {} vs {exact}",
                omega.im
            );
            // Mean frame at rest: the root is purely imaginary.
            assert!(omega.re.abs() < 1e-10 * exact);
            // Compressibility reduces the growth rate.
            assert!(omega.im < s.incompressible_growth_rate());
        }
        // The brief's case ρ = 1, U = ±0.5, c = 1: σ/k = √(√2 − 1.25).
        let s = sheet(1.0, 1.0, -0.5, 1.0, 1.0, 0.5, 1.0);
        let expected = (2.0_f64.sqrt() - 1.25).sqrt();
        assert!((s.growth_rate().unwrap() - expected).abs() < 1e-12);
        // The closed form tends to kV for c → ∞.
        let kv = equal_density_growth_rate(2.0, 1.0, 1e6);
        assert!((kv - 1.0).abs() < 1e-6);
    }

    #[test]
    fn growth_rate_independent_of_galilean_frame() {
        let base = sheet(2.0, 1.0, -0.5, 1.2, 3.0, 0.5, 0.8);
        let boosted = VortexSheet {
            u1: base.u1 + 7.0,
            u2: base.u2 + 7.0,
            ..base
        };
        let a = base.unstable_root().unwrap();
        let b = boosted.unstable_root().unwrap();
        assert!((a.im - b.im).abs() < 1e-10 * a.im);
        assert!((b.re - a.re - 7.0 * base.k).abs() < 1e-9 * (1.0 + b.re.abs()));
        // Swapping the two regions (and reflecting y) gives the same root.
        let swapped = sheet(2.0, 3.0, 0.5, 0.8, 1.0, -0.5, 1.2);
        let c = swapped.unstable_root().unwrap();
        assert!((a - c).norm() < 1e-10 * a.norm());
        // σ is proportional to k.
        let k2 = VortexSheet { k: 5.0, ..base };
        assert!((k2.growth_rate().unwrap() / 5.0 - a.im / 2.0).abs() < 1e-10 * a.im);
    }

    #[test]
    fn compressibility_reduces_growth_monotonically() {
        // Same densities and velocities, decreasing sound speed.
        let mut last = f64::INFINITY;
        for c in [100.0, 10.0, 3.0, 1.0, 0.8, 0.6] {
            let s = sheet(1.0, 1.0, -0.5, c, 2.0, 0.5, c / 2.0_f64.sqrt());
            let rate = s.growth_rate().unwrap();
            assert!(rate > 0.0 && rate < s.incompressible_growth_rate());
            assert!(rate < last, "c = {c}: {rate} >= {last}");
            last = rate;
        }
    }

    #[test]
    fn project_case_growth_rate() {
        let s = project_case();
        let omega = s.unstable_root().unwrap();
        let sigma = s.growth_rate().unwrap();
        let incompressible = 4.0 * PI * 2.0_f64.sqrt() / 3.0;
        assert!((s.incompressible_growth_rate() - incompressible).abs() < 1e-12);
        println!(
            "project KH case: omega = {} + {} i, sigma = {sigma}, incompressible = {incompressible}, \
             ratio = {}",
            omega.re,
            omega.im,
            sigma / incompressible
        );
        assert!(sigma > 0.0);
        assert!(sigma < incompressible);
        // Subsonic shear (|ΔU|/c ≈ 0.5–0.7): only a few per cent reduction.
        assert!(sigma > 0.9 * incompressible);
        assert!(relative_residual(&s, omega) < 1e-10);
        // The polynomial (companion-matrix) route finds the same root.
        let roots = s.scaled().unstable_roots_from_polynomial().unwrap();
        let du = (s.u2 - s.u1).abs();
        let from_poly = (Complex::new(0.5 * (s.u1 + s.u2), 0.0) + roots[0] * du) * s.k;
        assert!((from_poly - omega).norm() < 1e-9 * omega.norm());
    }

    #[test]
    fn supersonic_sheet_is_stable() {
        // Equal densities and sound speeds: stable for |ΔU| >= 2√2 c.
        let crit = 2.0 * 2.0_f64.sqrt();
        let below = sheet(1.0, 1.0, -0.49 * crit, 1.0, 1.0, 0.49 * crit, 1.0);
        assert!(below.growth_rate().unwrap() > 0.0);
        for du in [1.01 * crit, 4.0, 10.0] {
            let s = sheet(1.0, 1.0, -0.5 * du, 1.0, 1.0, 0.5 * du, 1.0);
            assert!(
                matches!(s.unstable_root(), Err(VortexSheetError::Stable { .. })),
                "du = {du}: {:?}",
                s.unstable_root()
            );
        }
        // Pressure-balanced gases with the same γ (ρ1 c1² = ρ2 c2²): Landau &
        // Lifshitz §84 give the boundary |ΔU| = (c1^(2/3) + c2^(2/3))^(3/2).
        let (c1, c2) = (1.0_f64, 0.5_f64);
        let (rho1, rho2) = (1.0, 4.0);
        let crit = (c1.powf(2.0 / 3.0) + c2.powf(2.0 / 3.0)).powf(1.5);
        let below = sheet(1.0, rho1, 0.0, c1, rho2, 0.98 * crit, c2);
        assert!(below.growth_rate().unwrap() > 0.0);
        let above = sheet(1.0, rho1, 0.0, c1, rho2, 1.02 * crit, c2);
        assert!(matches!(
            above.unstable_root(),
            Err(VortexSheetError::Stable { .. })
        ));
        // No shear: stable.
        let still = sheet(1.0, 1.0, 0.3, 1.0, 2.0, 0.3, 1.0);
        assert!(matches!(
            still.growth_rate(),
            Err(VortexSheetError::Stable { .. })
        ));
        assert_eq!(still.incompressible_growth_rate(), 0.0);
    }

    #[test]
    fn continuation_root_is_a_polynomial_root() {
        // The continued root must be the most unstable genuine root found by
        // the independent companion-matrix route.
        for &rho2 in &[0.1, 0.5, 1.0, 3.0] {
            for &c2 in &[0.3, 1.0, 4.0] {
                for &du in &[0.2, 1.0, 2.0, 3.5] {
                    let s = sheet(1.0, 1.0, 0.0, 1.0, rho2, du, c2);
                    let scaled = s.scaled();
                    let poly = scaled.unstable_roots_from_polynomial().unwrap();
                    match scaled.continuation() {
                        Some(z) => {
                            assert!(!poly.is_empty(), "{s:?}");
                            assert!(
                                (poly[0] - z).norm() < 1e-8 * (1.0 + z.norm()),
                                "{s:?}: continuation {z}, polynomial {:?}",
                                poly
                            );
                        }
                        None => assert!(poly.is_empty(), "{s:?}: {poly:?}"),
                    }
                }
            }
        }
    }

    #[test]
    fn invalid_parameters_are_rejected() {
        let good = project_case();
        let bad = [
            VortexSheet { k: 0.0, ..good },
            VortexSheet { k: -1.0, ..good },
            VortexSheet { rho1: 0.0, ..good },
            VortexSheet {
                rho2: f64::NAN,
                ..good
            },
            VortexSheet { c1: -1.0, ..good },
            VortexSheet {
                c2: f64::INFINITY,
                ..good
            },
            VortexSheet {
                u1: f64::NAN,
                ..good
            },
        ];
        for s in bad {
            assert!(matches!(
                s.unstable_root(),
                Err(VortexSheetError::InvalidParameter { .. })
            ));
        }
    }
}
