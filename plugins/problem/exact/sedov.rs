//! Sedov–Taylor point-blast constant from the self-similar ODEs.
//!
//! An energy `E` released instantaneously at the origin of a uniform, cold
//! (`p = 0`) ideal gas of density `ρ0` and adiabatic index `γ` drives a strong
//! shock at radius
//!
//! ```text
//! R(t) = ξ0 (E t² / ρ0)^(1/(ν+2)),      E = α ρ0 R^(ν+2) / t²,   ξ0 = α^(−1/(ν+2)),
//! ```
//!
//! with `ν = 1` (planar), `2` (cylindrical) or `3` (spherical).
//!
//! **Energy convention** (the blast energy is the *total* energy of the
//! symmetric flow):
//!
//! * `ν = 3`: `E` is the total energy, `E = ∫ (ρu²/2 + p/(γ−1)) 4π r² dr`.
//! * `ν = 2`: `E` is the energy per unit length of the line source, i.e. the
//!   total energy deposited in a 2D plane, `E = ∫ (…) 2π r dr`.
//! * `ν = 1`: `E` is the energy per unit area of the slab, counting **both**
//!   sides `x < 0` and `x > 0`: `E = ∫_{−R}^{R} (…) dx = 2 ∫_0^R (…) dx`. Some
//!   references (e.g. Kamm & Timmes, ExactPack) quote α for one half-space
//!   only (`dV = dr`); their α is half of the value returned here.
//!
//! **Method.** With `λ = r/R`, `D = dR/dt = (2/(ν+2)) R/t` and the ansatz
//! `u = D f(λ)`, `ρ = ρ0 g(λ)`, `p = ρ0 D² h(λ)`, the Euler equations reduce
//! to (primes are `d/dλ`, `w = f − λ`)
//!
//! ```text
//! g f' + w g' = −(ν−1) f g / λ             (mass)
//! w f' + h'/g = (ν/2) f                     (momentum)
//! w (h'/h − γ g'/g) = ν                     (entropy)
//! ```
//!
//! with the strong-shock (Rankine–Hugoniot) values `f = h = 2/(γ+1)`,
//! `g = (γ+1)/(γ−1)` at `λ = 1`. Writing `V = f/λ` and `Z = γh/(gλ²)`
//! (Landau & Lifshitz §106 notation: `u = (2/(ν+2)) (r/t) V`,
//! `c² = (2/(ν+2))² (r/t)² Z`), energy conservation inside every comoving
//! similarity sphere gives the algebraic first integral (valid for all ν)
//!
//! ```text
//! Z = γ(γ−1) V² (1−V) / (2(γV − 1)).
//! ```
//!
//! Integrating the raw system inwards in `λ` is numerically unstable (the
//! centre `V → 1/γ` is a saddle: errors grow like `λ^−ν`). Instead `V` is used
//! as the independent variable through `q = ln(γV − 1)`, running from the
//! shock `q = ln((γ−1)/(γ+1))` to `−∞` (the centre). With `Z` from the first
//! integral, `x = ln λ`, `ln g`, `ln h` and the energy integral
//! `I = ∫_0^1 (g f²/2 + h/(γ−1)) λ^(ν−1) dλ` obey smooth, cancellation-free
//! ODEs in `q` (`dx/dq → (γ−1)/(ν + 2(γ−1))` at the centre), integrated with
//! classical RK4 down to `λ ≲ 1e−12`. Then `α = σ_ν (2/(ν+2))² I` with
//! `σ_ν = 2, 2π, 4π`. The step count is doubled until two successive values
//! of α agree to 1e−11 relative, and the result is Richardson-extrapolated.
//! The unit tests check the reduction against a direct integration of the
//! raw system over the outer part of the blast.
//!
//! Spherical blasts with `γ >= 7` (where the standard solution breaks down)
//! are rejected with [`SedovError::UnsupportedGamma`].

use std::f64::consts::PI;
use thiserror::Error;

/// Errors returned by the Sedov functions.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SedovError {
    /// The adiabatic index is not finite or not greater than one.
    #[error("adiabatic index gamma must be finite and > 1, got {0}")]
    InvalidGamma(f64),
    /// The geometry index is not 1 (planar), 2 (cylindrical) or 3 (spherical).
    #[error("geometry nu must be 1 (planar), 2 (cylindrical) or 3 (spherical), got {0}")]
    InvalidGeometry(u32),
    /// A physical parameter of [`shock_radius`] is out of range.
    #[error("invalid parameter {name} = {value}: {reason}")]
    InvalidParameter {
        /// Name of the offending argument.
        name: &'static str,
        /// Its value.
        value: f64,
        /// Why it was rejected.
        reason: &'static str,
    },
    /// The combination of `γ` and `ν` has no standard Sedov solution handled
    /// here (spherical blasts with `γ >= 7`, where the similarity solution
    /// develops a singular/hollow centre).
    #[error("Sedov solution for gamma = {gamma}, nu = {nu} is not supported (spherical requires gamma < 7)")]
    UnsupportedGamma {
        /// The adiabatic index.
        gamma: f64,
        /// The geometry index.
        nu: u32,
    },
    /// The ODE integration produced non-finite values or did not converge.
    #[error("integration of the Sedov ODEs failed: {0}")]
    IntegrationFailed(&'static str),
}

/// Inner end point of the integration in `x = ln λ`: `λ_min` ≈ 1e−12, so the
/// neglected central energy is a fraction ~1e−12 of the total.
const X_MIN: f64 = -27.631_021_115_928_547;
/// Length in `q` of the first (structured) integration segment; beyond it
/// all corrections are `O(e^q) ≈ e^−40` and the solution is a pure power law.
const Q_SEGMENT: f64 = 40.0;
/// Initial number of RK4 steps per segment; doubled until converged.
const INITIAL_STEPS: usize = 2048;
/// Upper limit on the number of RK4 steps per segment.
const MAX_STEPS: usize = 1 << 20;
/// Relative agreement required between successive step doublings.
const CONVERGENCE_TOL: f64 = 1e-11;

/// Integration state as a function of `q = ln(γV − 1)`:
/// `[x = ln λ, ln g, ln h, J]`, with `J` the accumulated energy integral
/// (integrated downwards in `q`, so `I = −J(end)`).
type State = [f64; 4];

fn check_inputs(gamma: f64, nu: u32) -> Result<(), SedovError> {
    if !(gamma.is_finite() && gamma > 1.0) {
        return Err(SedovError::InvalidGamma(gamma));
    }
    if !(1..=3).contains(&nu) {
        return Err(SedovError::InvalidGeometry(nu));
    }
    if nu == 3 && gamma >= 7.0 {
        return Err(SedovError::UnsupportedGamma { gamma, nu });
    }
    Ok(())
}

/// `V(q)`, `1/Z(q)` from the energy integral, and `dx/dq`.
fn reduced(gamma: f64, nu: f64, q: f64) -> (f64, f64, f64) {
    let eq = q.exp();
    let v = (1.0 + eq) / gamma;
    // 1/Z from Z = γ(γ−1) V² (1−V) / (2(γV − 1)).
    let inv_z = 2.0 * eq / (gamma * (gamma - 1.0) * v * v * (1.0 - v));
    let den = (v - 1.0) * (v - 1.0) * inv_z - 1.0;
    let b = nu - (nu + 2.0 - 2.0 * v) / ((gamma - 1.0) * v);
    (v, inv_z, den / b)
}

/// Right-hand side `dY/dq` of the self-similar system.
fn rhs(gamma: f64, nu: f64, q: f64, y: &State) -> State {
    let [x, lg, lh, _] = *y;
    let eq = q.exp();
    let (v, _, dxdq) = reduced(gamma, nu, q);
    let dlg = (-nu * v * dxdq - eq / gamma) / (v - 1.0);
    let dlh = -eq * (nu * dxdq + 1.0) / (v - 1.0);
    let kinetic = 0.5 * (lg + 2.0 * x).exp() * v * v;
    let thermal = lh.exp() / (gamma - 1.0);
    let dj = (kinetic + thermal) * (nu * x).exp() * dxdq;
    [dxdq, dlg, dlh, dj]
}

/// Start value of `q` (the shock, `V = 2/(γ+1)`).
fn q_shock(gamma: f64) -> f64 {
    ((gamma - 1.0) / (gamma + 1.0)).ln()
}

/// Strong-shock state at `λ = 1`.
fn shock_state(gamma: f64) -> State {
    [
        0.0,
        ((gamma + 1.0) / (gamma - 1.0)).ln(),
        (2.0 / (gamma + 1.0)).ln(),
        0.0,
    ]
}

/// Integrates from the shock towards the centre with `steps` RK4 steps in
/// each of two segments (the structured part, then the power-law part down
/// to `λ ≲ λ_min`), calling `observe(q, state)` after every step; returns
/// the energy integral `I`.
fn integrate<F: FnMut(f64, &State)>(
    gamma: f64,
    nu: u32,
    steps: usize,
    mut observe: F,
) -> Result<f64, SedovError> {
    let nu = f64::from(nu);
    let q0 = q_shock(gamma);
    // Near the centre dx/dq → κ = (γ−1)/(ν + 2(γ−1)); make the second segment
    // long enough to reach x ≈ 2 X_MIN.
    let kappa = (gamma - 1.0) / (nu + 2.0 * (gamma - 1.0));
    let q1 = q0 - Q_SEGMENT;
    let q2 = q1 + 2.0 * X_MIN / kappa;
    let (_, _, dxdq0) = reduced(gamma, nu, q0);
    if !(dxdq0.is_finite() && dxdq0 > 0.0) {
        return Err(SedovError::IntegrationFailed(
            "singular system at the shock",
        ));
    }
    let mut y = shock_state(gamma);
    let axpy = |y: &State, a: f64, k: &State| -> State {
        [
            y[0] + a * k[0],
            y[1] + a * k[1],
            y[2] + a * k[2],
            y[3] + a * k[3],
        ]
    };
    for (qa, qb) in [(q0, q1), (q1, q2)] {
        let h = (qb - qa) / steps as f64;
        for i in 0..steps {
            let q = qa + i as f64 * h;
            let k1 = rhs(gamma, nu, q, &y);
            let k2 = rhs(gamma, nu, q + 0.5 * h, &axpy(&y, 0.5 * h, &k1));
            let k3 = rhs(gamma, nu, q + 0.5 * h, &axpy(&y, 0.5 * h, &k2));
            let k4 = rhs(gamma, nu, q + h, &axpy(&y, h, &k3));
            for j in 0..4 {
                y[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
            }
            if !y.iter().all(|c| c.is_finite()) {
                return Err(SedovError::IntegrationFailed("non-finite state"));
            }
            observe(q + h, &y);
        }
    }
    if y[0] > X_MIN {
        return Err(SedovError::IntegrationFailed(
            "integration did not reach the centre",
        ));
    }
    let energy = -y[3];
    if energy.is_finite() && energy > 0.0 {
        Ok(energy)
    } else {
        Err(SedovError::IntegrationFailed(
            "non-positive energy integral",
        ))
    }
}

/// `α = σ_ν (2/(ν+2))² I` for a given step count.
fn alpha_with_steps(gamma: f64, nu: u32, steps: usize) -> Result<f64, SedovError> {
    let integral = integrate(gamma, nu, steps, |_, _| {})?;
    let sigma = match nu {
        1 => 2.0,
        2 => 2.0 * PI,
        _ => 4.0 * PI,
    };
    let beta = 2.0 / (f64::from(nu) + 2.0);
    Ok(sigma * beta * beta * integral)
}

/// The energy constant α in `E = α ρ0 R^(ν+2) / t²`, with the energy
/// convention of the module docs (for `ν = 1` both sides of the slab).
///
/// Errors for `γ` not finite or `<= 1`, `ν ∉ {1, 2, 3}`, or if the
/// integration fails to converge.
pub fn sedov_alpha(gamma: f64, nu: u32) -> Result<f64, SedovError> {
    check_inputs(gamma, nu)?;
    let mut steps = INITIAL_STEPS;
    let mut coarse = alpha_with_steps(gamma, nu, steps)?;
    while steps < MAX_STEPS {
        steps *= 2;
        let fine = alpha_with_steps(gamma, nu, steps)?;
        if (fine - coarse).abs() <= CONVERGENCE_TOL * fine {
            // RK4 is fourth order: Richardson extrapolation.
            return Ok(fine + (fine - coarse) / 15.0);
        }
        coarse = fine;
    }
    Err(SedovError::IntegrationFailed(
        "energy integral did not converge with step doubling",
    ))
}

/// The dimensionless shock-position constant `ξ0 = α^(−1/(ν+2))` in
/// `R(t) = ξ0 (E t²/ρ0)^(1/(ν+2))`, for geometry `ν` (1 planar, 2
/// cylindrical, 3 spherical) and adiabatic index `γ > 1`. See the module docs
/// for the energy convention.
pub fn sedov_xi0(gamma: f64, nu: u32) -> Result<f64, SedovError> {
    let alpha = sedov_alpha(gamma, nu)?;
    Ok(alpha.powf(-1.0 / (f64::from(nu) + 2.0)))
}

/// Shock radius `R(t) = ξ0 (E t²/ρ0)^(1/(ν+2))` of a Sedov–Taylor blast of
/// energy `energy` (see the module docs for the convention per geometry) in
/// a uniform medium of density `rho0`, at time `t >= 0`.
///
/// Errors for invalid `γ` or `ν`, non-positive or non-finite `energy` or
/// `rho0`, or negative or non-finite `t`.
///
/// Each call re-integrates the similarity ODEs (thousands of RK4 steps);
/// call [`sedov_xi0`] once and reuse it in hot loops.
pub fn shock_radius(
    gamma: f64,
    nu: u32,
    energy: f64,
    rho0: f64,
    t: f64,
) -> Result<f64, SedovError> {
    check_inputs(gamma, nu)?;
    for (name, value) in [("energy", energy), ("rho0", rho0)] {
        if !(value.is_finite() && value > 0.0) {
            return Err(SedovError::InvalidParameter {
                name,
                value,
                reason: "must be finite and positive",
            });
        }
    }
    if !(t.is_finite() && t >= 0.0) {
        return Err(SedovError::InvalidParameter {
            name: "t",
            value: t,
            reason: "must be finite and non-negative",
        });
    }
    let xi0 = sedov_xi0(gamma, nu)?;
    Ok(xi0 * (energy * t * t / rho0).powf(1.0 / (f64::from(nu) + 2.0)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_rel(actual: f64, expected: f64, rel: f64, what: &str) {
        let err = ((actual - expected) / expected).abs();
        assert!(
            err <= rel,
            "{what}: got {actual}, expected {expected} (relative error {err:e} > {rel:e})"
        );
    }

    /// α for (γ, ν) evaluated independently of this module, for these
    /// tests, from Sedov's closed-form solution (the formulas of Kamm 2000,
    /// "Evaluation of the Sedov–von Neumann–Taylor blast wave solution",
    /// LA-UR-00-6055, with the n-sphere volume `π^(ν/2)/Γ(ν/2+1) r^ν`, i.e.
    /// both sides of the slab for ν = 1), integrated with mpmath at 40
    /// digits on geometrically refined sub-intervals. That quadrature is only
    /// reliable to ~1e−9 for γ = 1.4 and loses accuracy as γ → 1, so γ close
    /// to 1 is not listed here.
    const CLOSED_FORM: [(f64, u32, f64, f64); 9] = [
        // (gamma, nu, alpha, relative tolerance)
        (1.4, 1, 1.077_485_584_067_3, 1e-9),
        (1.4, 2, 0.984_074_016_878_53, 1e-10),
        (1.4, 3, 0.851_071_854_758_19, 1e-10),
        (5.0 / 3.0, 1, 0.602_935_237_421_3, 1e-9),
        (5.0 / 3.0, 2, 0.564_283_436_899, 1e-10),
        (5.0 / 3.0, 3, 0.493_590_149_582_6, 1e-10),
        (3.0, 1, 0.141_923_436_041_1, 1e-10),
        (3.0, 2, 0.144_403_228_720_3, 1e-10),
        (3.0, 3, 0.132_524_083_644_4, 1e-10),
    ];

    #[test]
    fn closed_form_values() {
        for (gamma, nu, alpha, tol) in CLOSED_FORM {
            let a = sedov_alpha(gamma, nu).unwrap();
            assert_rel(a, alpha, tol, &format!("alpha(gamma={gamma}, nu={nu})"));
        }
        // Spherical γ = 6.5, close to the γ = 7 limit (closed form: 0.03181608019264).
        assert_rel(
            sedov_alpha(6.5, 3).unwrap(),
            0.031_816_080_192_64,
            1e-9,
            "gamma=6.5",
        );
    }

    /// Spherical, γ = 1.4. References: Kamm & Timmes (2007), LA-UR-07-2849,
    /// α = 0.851; LANL ExactPack (`exactpack/solvers/sedov/__init__.py`:
    /// E0 = 0.851072 puts the shock at R = 1 at t = 1 for ρ0 = 1), i.e.
    /// α = 0.851072, ξ0 = 1.0328; Landau & Lifshitz §106: ξ0 ≈ 1.033 for air.
    #[test]
    fn spherical_gamma_1_4() {
        let alpha = sedov_alpha(1.4, 3).unwrap();
        assert_rel(alpha, 0.851072, 2e-6, "alpha (ExactPack)");
        let xi0 = sedov_xi0(1.4, 3).unwrap();
        assert_rel(xi0, 0.851072_f64.powf(-0.2), 1e-6, "xi0");
        assert_rel(xi0, 1.033, 5e-4, "xi0 (Landau-Lifshitz)");
    }

    /// Cylindrical, γ = 1.4. References: Kamm & Timmes (2007) α ≈ 0.984;
    /// ExactPack: E0 = 0.311357 per unit length puts the shock at R = 0.75 at
    /// t = 1 (ρ0 = 1), i.e. α = 0.311357/0.75⁴ = 0.984041. That is 3.4e−5
    /// below both our value and the independent closed-form evaluation
    /// (0.98407402, see `CLOSED_FORM`), so it is checked to 1e−4 only.
    #[test]
    fn cylindrical_gamma_1_4() {
        let alpha = sedov_alpha(1.4, 2).unwrap();
        assert_rel(
            alpha,
            0.311357 / 0.75_f64.powi(4),
            1e-4,
            "alpha (ExactPack)",
        );
        assert_rel(alpha, 0.984, 5e-4, "alpha (Kamm & Timmes)");
        assert_rel(sedov_xi0(1.4, 2).unwrap(), 1.004, 5e-4, "xi0");
    }

    /// Planar, γ = 1.4. Reference: ExactPack E0 = 0.0673185 putting the shock
    /// at R = 0.5 at t = 1 for ONE half-space (`dV = dr`, following Kamm &
    /// Timmes 2007): α_half = 0.0673185/0.5³ = 0.538548.
    /// Our convention counts both sides of the slab, so α = 2 α_half. The
    /// ExactPack number is 3.6e−4 below our value and below the independent
    /// closed-form evaluation (α = 1.07748558, see `CLOSED_FORM`), so it is
    /// checked to 5e−4 only.
    #[test]
    fn planar_gamma_1_4() {
        let alpha = sedov_alpha(1.4, 1).unwrap();
        let alpha_half = 0.0673185 / 0.5_f64.powi(3);
        assert_rel(alpha, 2.0 * alpha_half, 5e-4, "alpha (both sides)");
        let xi0 = sedov_xi0(1.4, 1).unwrap();
        assert_rel(xi0, alpha.powf(-1.0 / 3.0), 1e-14, "xi0");
    }

    /// Spherical, γ = 5/3: ξ0 = 1.15167 (α ≈ 0.4936), the value commonly
    /// quoted for a monatomic gas (e.g. in the Sedov tests of SPH/AMR code
    /// papers). Checked to the quoted digits.
    #[test]
    fn spherical_gamma_5_3() {
        let xi0 = sedov_xi0(5.0 / 3.0, 3).unwrap();
        assert_rel(xi0, 1.15167, 5e-6, "xi0");
        assert_rel(sedov_alpha(5.0 / 3.0, 3).unwrap(), 0.4936, 1e-4, "alpha");
    }

    /// Consistency: the step-doubling result agrees with a fine fixed step
    /// count, including γ close to 1 (very thin shocked shell) and γ close to
    /// the spherical limit 7, and RK4 converges at fourth order.
    #[test]
    fn converged_with_step_count() {
        for nu in 1..=3 {
            for gamma in [1.05, 1.4, 3.0, 6.5] {
                let a = sedov_alpha(gamma, nu).unwrap();
                let fine = alpha_with_steps(gamma, nu, 1 << 17).unwrap();
                assert_rel(a, fine, 1e-9, &format!("nu={nu} gamma={gamma}"));
            }
        }
        // Fourth order: successive differences shrink by ≈ 16.
        let a: Vec<f64> = (9..=12)
            .map(|p| alpha_with_steps(1.4, 2, 1 << p).unwrap())
            .collect();
        for w in a.windows(3) {
            let ratio = (w[0] - w[1]) / (w[1] - w[2]);
            assert!((ratio - 16.0).abs() < 3.0, "convergence ratio {ratio}");
        }
        // Near γ = 1 the reference values come from an independent
        // (Python, float64) RK4 integration of the raw system of the module
        // docs to λ = e^−4 plus the constant-pressure core: 6.7861575847194
        // (γ = 1.05, ν = 3) and 4.5069459070973 (γ = 1.1, ν = 1).
        assert_rel(
            sedov_alpha(1.05, 3).unwrap(),
            6.786_157_584_719_4,
            1e-10,
            "gamma=1.05",
        );
        assert_rel(
            sedov_alpha(1.1, 1).unwrap(),
            4.506_945_907_097_3,
            1e-10,
            "gamma=1.1",
        );
        // Planar and cylindrical blasts have no upper limit on γ.
        assert!(sedov_xi0(20.0, 1).is_ok());
        assert!(sedov_xi0(20.0, 2).is_ok());
    }

    /// Right-hand side of the raw similarity system in `x = ln λ` for
    /// `[V, ln g, ln h]`, without the energy first integral.
    fn raw_rhs(gamma: f64, nu: f64, x: f64, y: &[f64; 3]) -> [f64; 3] {
        let [v, lg, lh] = *y;
        let inv_z = (lg + 2.0 * x - lh).exp() / gamma;
        let num = 0.5 * nu * v * (v - 1.0) * inv_z - (nu - gamma * (nu - 1.0) * v) / gamma;
        let den = (v - 1.0) * (v - 1.0) * inv_z - 1.0;
        let fp = num / den;
        [
            fp - v,
            (-(nu - 1.0) * v - fp) / (v - 1.0),
            (nu - gamma * (nu - 1.0) * v - gamma * fp) / (v - 1.0),
        ]
    }

    /// Classical RK4 for a small fixed-size system.
    fn rk4<const N: usize>(
        f: impl Fn(f64, &[f64; N]) -> [f64; N],
        mut y: [f64; N],
        t0: f64,
        t1: f64,
        steps: usize,
    ) -> [f64; N] {
        let h = (t1 - t0) / steps as f64;
        let add = |y: &[f64; N], a: f64, k: &[f64; N]| {
            let mut r = *y;
            for j in 0..N {
                r[j] += a * k[j];
            }
            r
        };
        for i in 0..steps {
            let t = t0 + i as f64 * h;
            let k1 = f(t, &y);
            let k2 = f(t + 0.5 * h, &add(&y, 0.5 * h, &k1));
            let k3 = f(t + 0.5 * h, &add(&y, 0.5 * h, &k2));
            let k4 = f(t + h, &add(&y, h, &k3));
            for j in 0..N {
                y[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
            }
        }
        y
    }

    /// Consistency: integrating the raw mass/momentum/entropy system (which
    /// does not use the energy first integral) from the shock to λ = e^−1/2
    /// lands on the profile of the reduced system used for α, and satisfies
    /// `Z = γ(γ−1)V²(1−V)/(2(γV−1))` there.
    #[test]
    fn reduced_system_matches_direct_integration() {
        for nu in 1..=3 {
            for gamma in [1.2, 1.4, 5.0 / 3.0, 3.0] {
                let nuf = f64::from(nu);
                let shock = shock_state(gamma);
                let raw = rk4(
                    |x, y| raw_rhs(gamma, nuf, x, y),
                    [2.0 / (gamma + 1.0), shock[1], shock[2]],
                    0.0,
                    -0.5,
                    20_000,
                );
                let [v, lg, lh] = raw;
                let z = gamma * (lh - lg + 1.0).exp();
                let z_exact = gamma * (gamma - 1.0) * v * v * (1.0 - v) / (2.0 * (gamma * v - 1.0));
                assert_rel(
                    z,
                    z_exact,
                    1e-6,
                    &format!("energy integral nu={nu} g={gamma}"),
                );
                // Reduced system from the shock to the same V.
                let q_end = (gamma * v - 1.0).ln();
                let red = rk4(
                    |q, y| rhs(gamma, nuf, q, y),
                    shock,
                    q_shock(gamma),
                    q_end,
                    20_000,
                );
                let what = format!("nu={nu} gamma={gamma}");
                assert!((red[0] + 0.5).abs() < 1e-7, "x: {} ({what})", red[0]);
                assert!(
                    (red[1] - lg).abs() < 1e-7,
                    "ln g: {} vs {lg} ({what})",
                    red[1]
                );
                assert!(
                    (red[2] - lh).abs() < 1e-7,
                    "ln h: {} vs {lh} ({what})",
                    red[2]
                );
            }
        }
    }

    /// The reduced profile is monotone: λ decreases, V decreases towards
    /// 1/γ, the density falls towards zero and the pressure tends to a finite
    /// central value; and h from its ODE agrees with h = Z g λ²/γ.
    #[test]
    fn profile_shape() {
        for nu in 1..=3 {
            let gamma = 1.4;
            let mut last_x = 0.0;
            let mut last_lh = f64::NAN;
            integrate(gamma, nu, 4096, |q, y| {
                assert!(y[0] < last_x);
                last_x = y[0];
                let (v, inv_z, _) = reduced(gamma, f64::from(nu), q);
                assert!(v >= 1.0 / gamma && v < 2.0 / (gamma + 1.0));
                if inv_z > 1e-200 {
                    let lh_from_z = y[1] + 2.0 * y[0] - inv_z.ln() - gamma.ln();
                    assert!(
                        (lh_from_z - y[2]).abs() < 1e-8,
                        "nu={nu}: {lh_from_z} vs {}",
                        y[2]
                    );
                }
                last_lh = y[2];
            })
            .unwrap();
            // Central pressure is finite and below the post-shock value.
            assert!(last_lh.is_finite() && last_lh < (2.0 / (gamma + 1.0)).ln());
        }
    }

    #[test]
    fn shock_radius_scaling() {
        let xi0 = sedov_xi0(1.4, 3).unwrap();
        let r = shock_radius(1.4, 3, 1.0, 1.0, 1.0).unwrap();
        assert_rel(r, xi0, 1e-14, "R(1)");
        // R ∝ t^(2/5), R ∝ (E/ρ0)^(1/5) in 3D; R ∝ t^(1/2) in 2D.
        let r2 = shock_radius(1.4, 3, 32.0, 1.0, 1.0).unwrap();
        assert_rel(r2, 2.0 * xi0, 1e-12, "energy scaling");
        let a = shock_radius(5.0 / 3.0, 2, 2.0, 0.5, 0.25).unwrap();
        let b = shock_radius(5.0 / 3.0, 2, 2.0, 0.5, 1.0).unwrap();
        assert_rel(b / a, 2.0, 1e-12, "time scaling");
        assert_eq!(shock_radius(1.4, 1, 1.0, 1.0, 0.0).unwrap(), 0.0);
        // Consistency with the definition E = α ρ0 R^(ν+2)/t².
        let (e, rho0, t) = (3.0, 1.7, 0.4);
        for nu in 1..=3 {
            let r = shock_radius(1.4, nu, e, rho0, t).unwrap();
            let alpha = sedov_alpha(1.4, nu).unwrap();
            assert_rel(
                alpha * rho0 * r.powi(nu as i32 + 2) / (t * t),
                e,
                1e-12,
                "E",
            );
        }
    }

    #[test]
    fn invalid_input_is_rejected() {
        for g in [1.0, 0.9, f64::NAN, f64::INFINITY] {
            assert!(matches!(sedov_xi0(g, 3), Err(SedovError::InvalidGamma(_))));
        }
        for nu in [0, 4, 100] {
            assert_eq!(sedov_xi0(1.4, nu), Err(SedovError::InvalidGeometry(nu)));
        }
        assert!(matches!(
            sedov_xi0(7.0, 3),
            Err(SedovError::UnsupportedGamma { .. })
        ));
        let bad = [
            (0.0, 1.0, 1.0),
            (-1.0, 1.0, 1.0),
            (f64::NAN, 1.0, 1.0),
            (1.0, 0.0, 1.0),
            (1.0, f64::INFINITY, 1.0),
            (1.0, 1.0, -1.0),
            (1.0, 1.0, f64::NAN),
        ];
        for (e, rho, t) in bad {
            assert!(matches!(
                shock_radius(1.4, 3, e, rho, t),
                Err(SedovError::InvalidParameter { .. })
            ));
        }
    }

    /// Prints the constants (run with `--nocapture`); also checks the known
    /// ordering ξ0(γ=5/3) > ξ0(γ=1.4) in every geometry.
    #[test]
    fn table_of_constants() {
        for nu in 1..=3 {
            let a = sedov_xi0(1.4, nu).unwrap();
            let b = sedov_xi0(5.0 / 3.0, nu).unwrap();
            println!(
                "nu={nu}: xi0(1.4) = {a:.6} (alpha {:.6}), xi0(5/3) = {b:.6} (alpha {:.6})",
                sedov_alpha(1.4, nu).unwrap(),
                sedov_alpha(5.0 / 3.0, nu).unwrap()
            );
            assert!(b > a);
        }
    }
}
