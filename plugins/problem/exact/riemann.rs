//! Exact Riemann solver for the one-dimensional Euler equations of an ideal
//! (γ-law) gas.
//!
//! The construction follows E. F. Toro, *Riemann Solvers and Numerical
//! Methods for Fluid Dynamics* (3rd ed., Springer 2009), chapter 4:
//!
//! * the star pressure `p*` is the root of the pressure function
//!   `f(p) = f_L(p) + f_R(p) + (u_R − u_L)` (Toro eq. 4.5), found with a
//!   safeguarded Newton iteration started from Toro's adaptive initial guess
//!   (PVRS / two-rarefaction / two-shock, §4.3.2 and §9.5);
//! * the solution is sampled along rays `s = (x − x0)/t` (Toro §4.5);
//! * the three vacuum cases of Toro §4.6 are handled: vacuum initial state on
//!   the right, vacuum initial state on the left, and vacuum generated in the
//!   middle when the pressure positivity condition
//!   `Δu_crit = 2(c_L + c_R)/(γ − 1) <= u_R − u_L` fails (Toro eq. 4.40).
//!
//! A vacuum initial state is written as `Primitive { rho: 0.0, u: _, p: 0.0 }`
//! (its velocity is irrelevant). Sampled vacuum is returned as
//! [`Primitive::VACUUM`] (all components zero; the velocity of vacuum is
//! undefined, zero is Toro's convention).
//!
//! [`RiemannProblem::mean_density`] and [`RiemannProblem::mean_conserved`]
//! return exact interval averages (up to round-off) by Gauss–Legendre
//! quadrature on sub-intervals split at every wave, so they can be compared
//! directly with the cell averages of a finite-volume or particle code.

use thiserror::Error;

/// Primitive state of an ideal gas: density, velocity and pressure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Primitive {
    /// Mass density ρ.
    pub rho: f64,
    /// Velocity u.
    pub u: f64,
    /// Pressure p.
    pub p: f64,
}

impl Primitive {
    /// The vacuum state (ρ = 0, u = 0, p = 0).
    pub const VACUUM: Primitive = Primitive {
        rho: 0.0,
        u: 0.0,
        p: 0.0,
    };

    /// Creates a state from density, velocity and pressure.
    pub const fn new(rho: f64, u: f64, p: f64) -> Self {
        Self { rho, u, p }
    }

    /// True when this state is vacuum (ρ = 0 and p = 0).
    pub fn is_vacuum(&self) -> bool {
        self.rho == 0.0 && self.p == 0.0
    }

    /// Sound speed `sqrt(γ p / ρ)`; zero for vacuum.
    pub fn sound_speed(&self, gamma: f64) -> f64 {
        if self.is_vacuum() {
            0.0
        } else {
            (gamma * self.p / self.rho).sqrt()
        }
    }

    /// Conserved variables `[ρ, ρu, E]` with `E = p/(γ−1) + ρu²/2`.
    pub fn conserved(&self, gamma: f64) -> [f64; 3] {
        [
            self.rho,
            self.rho * self.u,
            self.p / (gamma - 1.0) + 0.5 * self.rho * self.u * self.u,
        ]
    }

    /// Physical flux `[ρu, ρu² + p, u(E + p)]`.
    pub fn flux(&self, gamma: f64) -> [f64; 3] {
        let e = self.p / (gamma - 1.0) + 0.5 * self.rho * self.u * self.u;
        [
            self.rho * self.u,
            self.rho * self.u * self.u + self.p,
            self.u * (e + self.p),
        ]
    }
}

/// Errors returned by [`RiemannProblem::new`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RiemannError {
    /// The adiabatic index is not finite or not greater than one.
    #[error("adiabatic index gamma must be finite and > 1, got {0}")]
    InvalidGamma(f64),
    /// One of the initial states is not admissible.
    #[error("invalid {side} state {state:?}: {reason}")]
    InvalidState {
        /// `"left"` or `"right"`.
        side: &'static str,
        /// The offending state.
        state: Primitive,
        /// Why it was rejected.
        reason: &'static str,
    },
    /// Both initial states are vacuum, so there is nothing to solve.
    #[error("both initial states are vacuum")]
    BothVacuum,
    /// The Newton iteration for the star pressure did not converge.
    #[error("star-pressure iteration did not converge after {iterations} iterations")]
    NoConvergence {
        /// Number of iterations performed.
        iterations: usize,
    },
}

/// Wave structure of the solution.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Structure {
    /// Regular solution with a star region between the left and right waves.
    Star {
        p: f64,
        u: f64,
        rho_l: f64,
        rho_r: f64,
    },
    /// Right initial state is vacuum: left rarefaction into vacuum.
    RightVacuum,
    /// Left initial state is vacuum: right rarefaction into vacuum.
    LeftVacuum,
    /// Two rarefactions with vacuum generated between them.
    GeneratedVacuum,
}

/// An exact Riemann problem for the 1D Euler equations, solved on
/// construction. The initial discontinuity is at `x0` at `t = 0`; the solution
/// depends only on `s = (x − x0)/t`.
#[derive(Debug, Clone)]
pub struct RiemannProblem {
    left: Primitive,
    right: Primitive,
    gamma: f64,
    cl: f64,
    cr: f64,
    structure: Structure,
}

/// Maximum number of Newton iterations for the star pressure.
const MAX_ITER: usize = 200;

/// 8-point Gauss–Legendre nodes on [−1, 1] (positive half).
const GL_X: [f64; 4] = [
    0.183_434_642_495_649_8,
    0.525_532_409_916_329,
    0.796_666_477_413_626_7,
    0.960_289_856_497_536_3,
];
/// 8-point Gauss–Legendre weights matching [`GL_X`].
const GL_W: [f64; 4] = [
    0.362_683_783_378_362,
    0.313_706_645_877_887_3,
    0.222_381_034_453_374_5,
    0.101_228_536_290_376_3,
];
/// Number of equal sub-intervals per smooth piece in the quadrature.
const GL_SUBDIV: usize = 4;

fn check_state(side: &'static str, state: Primitive) -> Result<(), RiemannError> {
    let err = |reason| {
        Err(RiemannError::InvalidState {
            side,
            state,
            reason,
        })
    };
    if !(state.rho.is_finite() && state.u.is_finite() && state.p.is_finite()) {
        return err("components must be finite");
    }
    if state.is_vacuum() {
        return Ok(());
    }
    if state.rho <= 0.0 {
        return err("density must be positive (or the state must be vacuum: rho = p = 0)");
    }
    if state.p <= 0.0 {
        return err("pressure must be positive (or the state must be vacuum: rho = p = 0)");
    }
    Ok(())
}

impl RiemannProblem {
    /// Solves the Riemann problem for the star region.
    ///
    /// Both states must have finite components and either positive density
    /// and pressure or be vacuum (`rho == 0 && p == 0`). `gamma` must be finite
    /// and `> 1`. Returns an error for inadmissible input, for two vacuum
    /// states, or if the star-pressure iteration fails to converge.
    pub fn new(left: Primitive, right: Primitive, gamma: f64) -> Result<Self, RiemannError> {
        if !(gamma.is_finite() && gamma > 1.0) {
            return Err(RiemannError::InvalidGamma(gamma));
        }
        check_state("left", left)?;
        check_state("right", right)?;
        let cl = left.sound_speed(gamma);
        let cr = right.sound_speed(gamma);
        let mut problem = Self {
            left,
            right,
            gamma,
            cl,
            cr,
            structure: Structure::GeneratedVacuum,
        };
        problem.structure = match (left.is_vacuum(), right.is_vacuum()) {
            (true, true) => return Err(RiemannError::BothVacuum),
            (false, true) => Structure::RightVacuum,
            (true, false) => Structure::LeftVacuum,
            (false, false) => {
                let du_crit = 2.0 * (cl + cr) / (gamma - 1.0);
                if du_crit <= right.u - left.u {
                    Structure::GeneratedVacuum
                } else {
                    problem.solve_star()?
                }
            }
        };
        Ok(problem)
    }

    /// The left initial state.
    pub fn left(&self) -> Primitive {
        self.left
    }

    /// The right initial state.
    pub fn right(&self) -> Primitive {
        self.right
    }

    /// The adiabatic index γ.
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// Star pressure and velocity `(p*, u*)`, or `None` when the solution
    /// contains vacuum (vacuum initial state or vacuum generated in the
    /// middle), in which case there is no star region.
    pub fn star(&self) -> Option<(f64, f64)> {
        match self.structure {
            Structure::Star { p, u, .. } => Some((p, u)),
            _ => None,
        }
    }

    /// Star-region densities `(ρ*_L, ρ*_R)` either side of the contact, or
    /// `None` when the solution contains vacuum.
    pub fn star_densities(&self) -> Option<(f64, f64)> {
        match self.structure {
            Structure::Star { rho_l, rho_r, .. } => Some((rho_l, rho_r)),
            _ => None,
        }
    }

    /// Pressure function `f_K(p)` and its derivative for state `K`
    /// (Toro eqs. 4.6–4.7 and 4.37).
    fn pressure_function(&self, p: f64, state: Primitive, c: f64) -> (f64, f64) {
        let g = self.gamma;
        if p > state.p {
            let a = 2.0 / ((g + 1.0) * state.rho);
            let b = (g - 1.0) / (g + 1.0) * state.p;
            let q = (a / (p + b)).sqrt();
            let f = (p - state.p) * q;
            let df = q * (1.0 - 0.5 * (p - state.p) / (b + p));
            (f, df)
        } else {
            let ratio = p / state.p;
            let f = 2.0 * c / (g - 1.0) * (ratio.powf((g - 1.0) / (2.0 * g)) - 1.0);
            let df = ratio.powf(-(g + 1.0) / (2.0 * g)) / (state.rho * c);
            (f, df)
        }
    }

    /// Total pressure function `f(p)` and its derivative.
    fn total_pressure_function(&self, p: f64) -> (f64, f64) {
        let (fl, dfl) = self.pressure_function(p, self.left, self.cl);
        let (fr, dfr) = self.pressure_function(p, self.right, self.cr);
        (fl + fr + (self.right.u - self.left.u), dfl + dfr)
    }

    /// Toro's adaptive initial guess for the star pressure (§9.5.1).
    fn initial_guess(&self) -> f64 {
        let g = self.gamma;
        let (l, r, cl, cr) = (self.left, self.right, self.cl, self.cr);
        let du = r.u - l.u;
        let ppv = (0.5 * (l.p + r.p) - 0.125 * du * (l.rho + r.rho) * (cl + cr)).max(0.0);
        let pmin = l.p.min(r.p);
        let pmax = l.p.max(r.p);
        let guess = if pmax / pmin <= 2.0 && pmin <= ppv && ppv <= pmax {
            ppv
        } else if ppv < pmin {
            // Two-rarefaction approximation (exact if both waves are rarefactions).
            let z = (g - 1.0) / (2.0 * g);
            let pq = (l.p / r.p).powf(z);
            let um =
                (pq * l.u / cl + r.u / cr + 2.0 * (pq - 1.0) / (g - 1.0)) / (pq / cl + 1.0 / cr);
            let ptl = 1.0 + 0.5 * (g - 1.0) / cl * (l.u - um);
            let ptr = 1.0 + 0.5 * (g - 1.0) / cr * (um - r.u);
            0.5 * (l.p * ptl.max(0.0).powf(1.0 / z) + r.p * ptr.max(0.0).powf(1.0 / z))
        } else {
            // Two-shock approximation.
            let gel = (2.0 / ((g + 1.0) * l.rho) / ((g - 1.0) / (g + 1.0) * l.p + ppv)).sqrt();
            let ger = (2.0 / ((g + 1.0) * r.rho) / ((g - 1.0) / (g + 1.0) * r.p + ppv)).sqrt();
            (gel * l.p + ger * r.p - du) / (gel + ger)
        };
        if guess.is_finite() && guess > 0.0 {
            guess
        } else {
            0.5 * pmin
        }
    }

    /// Finds the star state (non-vacuum case). The pressure function is
    /// monotonically increasing with `f(0) < 0` here, so the root is bracketed
    /// by `[lo, hi]` and Newton steps leaving the bracket are replaced by
    /// bisection.
    fn solve_star(&self) -> Result<Structure, RiemannError> {
        let mut p = self.initial_guess();
        let mut lo = 0.0_f64;
        let mut hi = f64::INFINITY;
        let scale = self.cl + self.cr + (self.right.u - self.left.u).abs();
        let mut converged = false;
        for _ in 0..MAX_ITER {
            let (f, df) = self.total_pressure_function(p);
            if !f.is_finite() {
                break;
            }
            if f.abs() <= 4.0 * f64::EPSILON * scale {
                converged = true;
                break;
            }
            if f < 0.0 {
                lo = lo.max(p);
            } else {
                hi = hi.min(p);
            }
            let mut next = p - f / df;
            if !(next.is_finite() && next > lo && next < hi) {
                next = if hi.is_finite() {
                    if lo > 0.0 {
                        (lo * hi).sqrt()
                    } else {
                        0.5 * hi
                    }
                } else {
                    2.0 * p
                };
            }
            let change = 2.0 * (next - p).abs() / (next + p);
            p = next;
            if change <= 1e-15 || (hi.is_finite() && hi - lo <= 1e-15 * hi) {
                converged = true;
                break;
            }
        }
        if !(converged && p.is_finite() && p > 0.0) {
            return Err(RiemannError::NoConvergence {
                iterations: MAX_ITER,
            });
        }
        let (fl, _) = self.pressure_function(p, self.left, self.cl);
        let (fr, _) = self.pressure_function(p, self.right, self.cr);
        let u = 0.5 * (self.left.u + self.right.u) + 0.5 * (fr - fl);
        let rho_l = self.star_density(p, self.left);
        let rho_r = self.star_density(p, self.right);
        Ok(Structure::Star { p, u, rho_l, rho_r })
    }

    /// Density behind the left/right wave (Toro eqs. 4.50, 4.53, 4.57, 4.60).
    fn star_density(&self, p_star: f64, state: Primitive) -> f64 {
        let g = self.gamma;
        let ratio = p_star / state.p;
        if p_star > state.p {
            let gm = (g - 1.0) / (g + 1.0);
            state.rho * (ratio + gm) / (gm * ratio + 1.0)
        } else {
            state.rho * ratio.powf(1.0 / g)
        }
    }

    /// Shock speed of the left (`sign = -1`) or right (`sign = +1`) shock.
    fn shock_speed(&self, p_star: f64, state: Primitive, c: f64, sign: f64) -> f64 {
        let g = self.gamma;
        let ratio = p_star / state.p;
        state.u + sign * c * ((g + 1.0) / (2.0 * g) * ratio + (g - 1.0) / (2.0 * g)).sqrt()
    }

    /// State inside the left rarefaction fan (Toro eq. 4.56).
    fn left_fan(&self, s: f64) -> Primitive {
        let g = self.gamma;
        let (l, cl) = (self.left, self.cl);
        let c = (2.0 / (g + 1.0) * (cl + 0.5 * (g - 1.0) * (l.u - s))).max(0.0);
        let u = 2.0 / (g + 1.0) * (cl + 0.5 * (g - 1.0) * l.u + s);
        let ratio = c / cl;
        Primitive {
            rho: l.rho * ratio.powf(2.0 / (g - 1.0)),
            u,
            p: l.p * ratio.powf(2.0 * g / (g - 1.0)),
        }
    }

    /// State inside the right rarefaction fan (Toro eq. 4.63).
    fn right_fan(&self, s: f64) -> Primitive {
        let g = self.gamma;
        let (r, cr) = (self.right, self.cr);
        let c = (2.0 / (g + 1.0) * (cr - 0.5 * (g - 1.0) * (r.u - s))).max(0.0);
        let u = 2.0 / (g + 1.0) * (-cr + 0.5 * (g - 1.0) * r.u + s);
        let ratio = c / cr;
        Primitive {
            rho: r.rho * ratio.powf(2.0 / (g - 1.0)),
            u,
            p: r.p * ratio.powf(2.0 * g / (g - 1.0)),
        }
    }

    /// Speed of the vacuum front of a left rarefaction, `u_L + 2c_L/(γ−1)`.
    fn left_vacuum_front(&self) -> f64 {
        self.left.u + 2.0 * self.cl / (self.gamma - 1.0)
    }

    /// Speed of the vacuum front of a right rarefaction, `u_R − 2c_R/(γ−1)`.
    fn right_vacuum_front(&self) -> f64 {
        self.right.u - 2.0 * self.cr / (self.gamma - 1.0)
    }

    /// Exact state at similarity coordinate `s = (x − x0)/t`.
    ///
    /// A ray exactly on a discontinuity gets the state on its left (on the
    /// contact: the left star state). Vacuum regions return
    /// [`Primitive::VACUUM`]. A NaN `s` returns a NaN state.
    pub fn sample(&self, s: f64) -> Primitive {
        if s.is_nan() {
            return Primitive::new(f64::NAN, f64::NAN, f64::NAN);
        }
        let (l, r, cl, cr) = (self.left, self.right, self.cl, self.cr);
        match self.structure {
            Structure::Star { p, u, rho_l, rho_r } => {
                let g = self.gamma;
                if s <= u {
                    if p > l.p {
                        if s <= self.shock_speed(p, l, cl, -1.0) {
                            l
                        } else {
                            Primitive::new(rho_l, u, p)
                        }
                    } else if s <= l.u - cl {
                        l
                    } else {
                        let c_star = cl * (p / l.p).powf((g - 1.0) / (2.0 * g));
                        if s > u - c_star {
                            Primitive::new(rho_l, u, p)
                        } else {
                            self.left_fan(s)
                        }
                    }
                } else if p > r.p {
                    if s > self.shock_speed(p, r, cr, 1.0) {
                        r
                    } else {
                        Primitive::new(rho_r, u, p)
                    }
                } else if s > r.u + cr {
                    r
                } else {
                    let c_star = cr * (p / r.p).powf((g - 1.0) / (2.0 * g));
                    if s <= u + c_star {
                        Primitive::new(rho_r, u, p)
                    } else {
                        self.right_fan(s)
                    }
                }
            }
            Structure::RightVacuum => {
                if s <= l.u - cl {
                    l
                } else if s < self.left_vacuum_front() {
                    self.left_fan(s)
                } else {
                    Primitive::VACUUM
                }
            }
            Structure::LeftVacuum => {
                if s > r.u + cr {
                    r
                } else if s > self.right_vacuum_front() {
                    self.right_fan(s)
                } else {
                    Primitive::VACUUM
                }
            }
            Structure::GeneratedVacuum => {
                if s <= l.u - cl {
                    l
                } else if s < self.left_vacuum_front() {
                    self.left_fan(s)
                } else if s <= self.right_vacuum_front() {
                    Primitive::VACUUM
                } else if s <= r.u + cr {
                    self.right_fan(s)
                } else {
                    r
                }
            }
        }
    }

    /// The characteristic speeds of the solution, sorted ascending: shock
    /// speeds, heads and tails of rarefaction fans, the contact speed `u*`, and
    /// vacuum fronts. Waves of zero strength are still listed (e.g. equal
    /// states give a degenerate rarefaction with head = tail on each side).
    pub fn wave_speeds(&self) -> Vec<f64> {
        let g = self.gamma;
        let (l, r, cl, cr) = (self.left, self.right, self.cl, self.cr);
        let mut speeds = match self.structure {
            Structure::Star { p, u, .. } => {
                let mut v = Vec::with_capacity(5);
                if p > l.p {
                    v.push(self.shock_speed(p, l, cl, -1.0));
                } else {
                    v.push(l.u - cl);
                    v.push(u - cl * (p / l.p).powf((g - 1.0) / (2.0 * g)));
                }
                v.push(u);
                if p > r.p {
                    v.push(self.shock_speed(p, r, cr, 1.0));
                } else {
                    v.push(u + cr * (p / r.p).powf((g - 1.0) / (2.0 * g)));
                    v.push(r.u + cr);
                }
                v
            }
            Structure::RightVacuum => vec![l.u - cl, self.left_vacuum_front()],
            Structure::LeftVacuum => vec![self.right_vacuum_front(), r.u + cr],
            Structure::GeneratedVacuum => vec![
                l.u - cl,
                self.left_vacuum_front(),
                self.right_vacuum_front(),
                r.u + cr,
            ],
        };
        speeds.sort_by(f64::total_cmp);
        speeds
    }

    /// Average of `f(state)` over `[s0, s1]`, integrating with 8-point
    /// Gauss–Legendre on [`GL_SUBDIV`] sub-intervals of every piece between
    /// consecutive waves (so discontinuities are never inside a quadrature
    /// panel, and the smooth fan profiles are integrated to round-off).
    fn mean_of<F: Fn(&Primitive) -> f64>(&self, s0: f64, s1: f64, f: F) -> f64 {
        if !(s0.is_finite() && s1.is_finite()) {
            return f64::NAN;
        }
        let (a, b) = if s0 <= s1 { (s0, s1) } else { (s1, s0) };
        if a == b {
            return f(&self.sample(a));
        }
        let mut breaks = Vec::with_capacity(8);
        breaks.push(a);
        breaks.extend(self.wave_speeds().into_iter().filter(|&w| w > a && w < b));
        breaks.push(b);
        let mut total = 0.0;
        for piece in breaks.windows(2) {
            let (pa, pb) = (piece[0], piece[1]);
            if pb <= pa {
                continue;
            }
            let h = (pb - pa) / GL_SUBDIV as f64;
            for k in 0..GL_SUBDIV {
                let lo = pa + k as f64 * h;
                let mid = lo + 0.5 * h;
                let half = 0.5 * h;
                let mut sum = 0.0;
                for (x, w) in GL_X.iter().zip(GL_W.iter()) {
                    sum += w * (f(&self.sample(mid - half * x)) + f(&self.sample(mid + half * x)));
                }
                total += half * sum;
            }
        }
        total / (b - a)
    }

    /// Average of the exact density over the similarity interval `[s0, s1]`
    /// (order of the endpoints does not matter). With `s = (x − x0)/t` this is
    /// the exact cell average of a cell `[x0 + s0 t, x0 + s1 t]`, including
    /// cells that contain a discontinuity. A degenerate interval returns the
    /// point value; non-finite endpoints return NaN.
    pub fn mean_density(&self, s0: f64, s1: f64) -> f64 {
        self.mean_of(s0, s1, |w| w.rho)
    }

    /// Averages of the conserved variables `[ρ, ρu, E]` over `[s0, s1]`, with
    /// the same quadrature as [`RiemannProblem::mean_density`].
    pub fn mean_conserved(&self, s0: f64, s1: f64) -> [f64; 3] {
        let g = self.gamma;
        [
            self.mean_of(s0, s1, |w| w.rho),
            self.mean_of(s0, s1, |w| w.rho * w.u),
            self.mean_of(s0, s1, |w| w.conserved(g)[2]),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: f64 = 1.4;

    fn assert_close(actual: f64, expected: f64, tol: f64, what: &str) {
        let err = (actual - expected).abs();
        assert!(
            err <= tol,
            "{what}: got {actual}, expected {expected} (error {err:e} > tol {tol:e})"
        );
    }

    fn assert_rel(actual: f64, expected: f64, rel: f64, what: &str) {
        assert_close(actual, expected, rel * expected.abs(), what);
    }

    fn solve(l: (f64, f64, f64), r: (f64, f64, f64)) -> RiemannProblem {
        RiemannProblem::new(
            Primitive::new(l.0, l.1, l.2),
            Primitive::new(r.0, r.1, r.2),
            G,
        )
        .expect("admissible problem")
    }

    /// Toro (2009) Table 4.1 initial data, γ = 1.4.
    fn toro_test(n: usize) -> RiemannProblem {
        match n {
            1 => solve((1.0, 0.0, 1.0), (0.125, 0.0, 0.1)),
            2 => solve((1.0, -2.0, 0.4), (1.0, 2.0, 0.4)),
            3 => solve((1.0, 0.0, 1000.0), (1.0, 0.0, 0.01)),
            4 => solve((1.0, 0.0, 0.01), (1.0, 0.0, 100.0)),
            5 => solve((5.99924, 19.5975, 460.894), (5.99242, -6.19633, 46.0950)),
            _ => unreachable!(),
        }
    }

    /// Star values of Toro (2009) Table 4.2: (p*, u*, ρ*L, ρ*R), with the
    /// absolute tolerance implied by the printed digits where they are fewer
    /// than needed for a 1e-4 relative check.
    #[test]
    fn toro_table_4_2_star_values() {
        // (test, p*, u*, rho*L, rho*R)
        let table = [
            (1, 0.30313, 0.92745, 0.42632, 0.26557),
            (2, 0.00189, 0.0, 0.02185, 0.02185),
            (3, 460.894, 19.5975, 0.57506, 5.99924),
            (4, 46.0950, -6.19633, 5.99242, 0.57511),
            (5, 1691.64, 8.68975, 14.2823, 31.0426),
        ];
        for (n, p, u, rl, rr) in table {
            let prob = toro_test(n);
            let (ps, us) = prob.star().expect("star region");
            let (rls, rrs) = prob.star_densities().expect("star region");
            // Printed values are rounded: tolerance = max(1e-4 relative,
            // half a unit in the last printed digit).
            let tol = |v: f64, half_ulp: f64| (1e-4 * v.abs()).max(half_ulp);
            let half_ulp = if n == 2 { 5e-6 } else { 0.0 };
            assert_close(ps, p, tol(p, half_ulp), &format!("test {n} p*"));
            assert_close(us, u, tol(u, 1e-12), &format!("test {n} u*"));
            assert_close(rls, rl, tol(rl, half_ulp), &format!("test {n} rho*L"));
            assert_close(rrs, rr, tol(rr, half_ulp), &format!("test {n} rho*R"));
        }
    }

    #[test]
    fn sod_star_state_and_waves() {
        let prob = toro_test(1);
        let (p, u) = prob.star().unwrap();
        assert_rel(p, 0.30313, 1e-4, "p*");
        assert_rel(u, 0.92745, 1e-4, "u*");
        let waves = prob.wave_speeds();
        assert_eq!(waves.len(), 4);
        // Rarefaction head -sqrt(1.4), tail u* - c*L, contact u*, shock.
        assert_rel(waves[0], -(1.4_f64).sqrt(), 1e-12, "rarefaction head");
        assert_rel(waves[1], -0.07027, 1e-3, "rarefaction tail");
        assert_rel(waves[2], 0.92745, 1e-4, "contact");
        assert_rel(waves[3], 1.75216, 1e-4, "shock speed");
        // Sampled regions.
        assert_eq!(prob.sample(-2.0), Primitive::new(1.0, 0.0, 1.0));
        assert_eq!(prob.sample(2.0), Primitive::new(0.125, 0.0, 0.1));
        let star_l = prob.sample(0.5);
        assert_rel(star_l.rho, 0.42632, 1e-4, "rho*L");
        assert_rel(star_l.p, 0.30313, 1e-4, "p in left star");
        let star_r = prob.sample(1.5);
        assert_rel(star_r.rho, 0.26557, 1e-4, "post-shock density");
        assert_rel(star_r.u, 0.92745, 1e-4, "post-shock velocity");
        // Inside the fan the solution is between the bounding states and the
        // Riemann invariant u + 2c/(γ-1) is constant.
        let fan = prob.sample(-0.6);
        assert!(fan.rho < 1.0 && fan.rho > 0.42632);
        let c = (G * fan.p / fan.rho).sqrt();
        let inv = fan.u + 2.0 * c / (G - 1.0);
        assert_rel(
            inv,
            2.0 * (1.4_f64).sqrt() / 0.4,
            1e-12,
            "Riemann invariant",
        );
        // The fan is continuous at its head and tail.
        let head = waves[0];
        let tail = waves[1];
        assert_rel(prob.sample(head + 1e-12).rho, 1.0, 1e-9, "fan head");
        assert_rel(prob.sample(tail - 1e-12).rho, star_l.rho, 1e-9, "fan tail");
    }

    #[test]
    fn rankine_hugoniot_across_shocks() {
        for n in [1, 3, 4, 5] {
            let prob = toro_test(n);
            let waves = prob.wave_speeds();
            let g = prob.gamma();
            // Check every discontinuity (jump in the sampled density).
            for &w in &waves {
                let a = prob.sample(w - 1e-9 * (1.0 + w.abs()));
                let b = prob.sample(w + 1e-9 * (1.0 + w.abs()));
                if (a.rho - b.rho).abs() < 1e-6 * a.rho.max(b.rho) {
                    continue;
                }
                // S [U] = [F] for each component.
                let (ua, ub) = (a.conserved(g), b.conserved(g));
                let (fa, fb) = (a.flux(g), b.flux(g));
                for k in 0..3 {
                    let lhs = w * (ub[k] - ua[k]);
                    let rhs = fb[k] - fa[k];
                    let scale = fa[k].abs() + fb[k].abs() + (w * ua[k]).abs() + 1e-300;
                    assert!(
                        (lhs - rhs).abs() <= 1e-7 * scale,
                        "test {n}, wave {w}, component {k}: {lhs} vs {rhs}"
                    );
                }
            }
        }
    }

    /// Integral conservation of the self-similar solution: for S beyond all
    /// waves, ∫_{-S}^{S} U(s) ds = S (U_L + U_R) + F_L − F_R.
    #[test]
    fn integral_conservation_of_sampled_solution() {
        let vacuum_cases = [
            solve((1.0, 0.0, 1.0), (0.0, 0.0, 0.0)),
            solve((0.0, 0.0, 0.0), (1.0, 0.3, 2.0)),
            solve((1.0, -4.0, 0.4), (1.0, 4.0, 0.4)),
        ];
        let all = (1..=5).map(toro_test).chain(vacuum_cases);
        for (i, prob) in all.enumerate() {
            let g = prob.gamma();
            let waves = prob.wave_speeds();
            let smax = waves.iter().fold(0.0_f64, |m, w| m.max(w.abs()));
            let s = 1.5 * smax + 1.0;
            let mean = prob.mean_conserved(-s, s);
            let (ul, ur) = (prob.left().conserved(g), prob.right().conserved(g));
            let (fl, fr) = (prob.left().flux(g), prob.right().flux(g));
            for k in 0..3 {
                let expected = s * (ul[k] + ur[k]) + fl[k] - fr[k];
                let actual = 2.0 * s * mean[k];
                let scale = s * (ul[k].abs() + ur[k].abs()) + fl[k].abs() + fr[k].abs();
                assert!(
                    (actual - expected).abs() <= 1e-10 * scale,
                    "case {i}, component {k}: {actual} vs {expected}"
                );
            }
        }
    }

    #[test]
    fn mirror_symmetry() {
        for n in 1..=5 {
            let prob = toro_test(n);
            let (l, r) = (prob.left(), prob.right());
            let mirrored = RiemannProblem::new(
                Primitive::new(r.rho, -r.u, r.p),
                Primitive::new(l.rho, -l.u, l.p),
                G,
            )
            .unwrap();
            let (p, u) = prob.star().unwrap();
            let (pm, um) = mirrored.star().unwrap();
            assert_rel(pm, p, 1e-12, "mirrored p*");
            assert_close(um, -u, 1e-12 * (1.0 + u.abs()), "mirrored u*");
            let smax = prob
                .wave_speeds()
                .iter()
                .fold(0.0_f64, |m, w| m.max(w.abs()));
            for i in 0..=200 {
                // Avoid rays exactly on a wave, where the left/right convention
                // breaks the mirror symmetry.
                let s = -1.2 * smax + 2.4 * smax * (i as f64 + 0.37) / 200.0;
                let a = prob.sample(s);
                let b = mirrored.sample(-s);
                assert_close(b.rho, a.rho, 1e-9 * (1.0 + a.rho), "mirrored rho");
                assert_close(b.u, -a.u, 1e-9 * (1.0 + a.u.abs()), "mirrored u");
                assert_close(b.p, a.p, 1e-9 * (1.0 + a.p), "mirrored p");
            }
        }
        // A symmetric problem has u* = 0 exactly (up to round-off).
        let sym = solve((1.0, 1.0, 1.0), (1.0, -1.0, 1.0));
        let (_, u) = sym.star().unwrap();
        assert!(u.abs() < 1e-14);
    }

    #[test]
    fn galilean_invariance() {
        let w = 3.7;
        for n in 1..=5 {
            let prob = toro_test(n);
            let (l, r) = (prob.left(), prob.right());
            let boosted = RiemannProblem::new(
                Primitive::new(l.rho, l.u + w, l.p),
                Primitive::new(r.rho, r.u + w, r.p),
                G,
            )
            .unwrap();
            let (p, u) = prob.star().unwrap();
            let (pb, ub) = boosted.star().unwrap();
            assert_rel(pb, p, 1e-10, "boosted p*");
            assert_close(ub, u + w, 1e-10 * (1.0 + u.abs()), "boosted u*");
            for (a, b) in prob.wave_speeds().iter().zip(boosted.wave_speeds()) {
                assert_close(b, a + w, 1e-9 * (1.0 + a.abs()), "boosted wave");
            }
        }
    }

    #[test]
    fn equal_states_are_uniform() {
        let prob = solve((0.7, 0.3, 1.2), (0.7, 0.3, 1.2));
        let (p, u) = prob.star().unwrap();
        assert_rel(p, 1.2, 1e-14, "p*");
        assert_rel(u, 0.3, 1e-14, "u*");
        for s in [-10.0, -0.5, 0.0, 0.3, 1.0, 10.0] {
            let w = prob.sample(s);
            assert_rel(w.rho, 0.7, 1e-14, "rho");
            assert_rel(w.u, 0.3, 1e-14, "u");
            assert_rel(w.p, 1.2, 1e-14, "p");
        }
    }

    #[test]
    fn mean_density_of_uniform_state_is_exact() {
        let prob = solve((0.7, 0.3, 1.2), (0.7, 0.3, 1.2));
        for (a, b) in [(-3.0, 2.0), (0.1, 0.2), (5.0, -5.0), (-1e-3, 1e-3)] {
            assert_rel(prob.mean_density(a, b), 0.7, 1e-14, "uniform mean");
        }
        assert_eq!(prob.mean_density(0.25, 0.25), 0.7);
        assert!(prob.mean_density(f64::NAN, 1.0).is_nan());
        assert!(prob.mean_density(0.0, f64::INFINITY).is_nan());
    }

    #[test]
    fn mean_density_of_cells_containing_discontinuities() {
        let prob = toro_test(1);
        let waves = prob.wave_speeds();
        let (rho_l, rho_r) = prob.star_densities().unwrap();
        // Cell straddling the shock.
        let shock = waves[3];
        let (a, b) = (shock - 0.03, shock + 0.07);
        let exact = (rho_r * (shock - a) + 0.125 * (b - shock)) / (b - a);
        assert_rel(prob.mean_density(a, b), exact, 1e-13, "shock cell");
        // Endpoint order does not matter.
        assert_rel(prob.mean_density(b, a), exact, 1e-13, "reversed shock cell");
        // Cell straddling the contact.
        let contact = waves[2];
        let (a, b) = (contact - 0.05, contact + 0.01);
        let exact = (rho_l * (contact - a) + rho_r * (b - contact)) / (b - a);
        assert_rel(prob.mean_density(a, b), exact, 1e-13, "contact cell");
        // Cell covering the fan: compare with a brute-force midpoint sum.
        let (a, b) = (waves[0] - 0.1, waves[1] + 0.1);
        let n = 200_000;
        let h = (b - a) / n as f64;
        let brute: f64 = (0..n)
            .map(|i| prob.sample(a + (i as f64 + 0.5) * h).rho)
            .sum::<f64>()
            / n as f64;
        assert_rel(prob.mean_density(a, b), brute, 1e-8, "fan cell");
    }

    #[test]
    fn vacuum_generation() {
        let prob = solve((1.0, -4.0, 0.4), (1.0, 4.0, 0.4));
        assert!(prob.star().is_none());
        assert!(prob.star_densities().is_none());
        let v = prob.sample(0.0);
        assert_eq!(v.rho, 0.0);
        assert_eq!(v.p, 0.0);
        assert_eq!(v, Primitive::VACUUM);
        let c = (1.4_f64 * 0.4).sqrt();
        let waves = prob.wave_speeds();
        assert_eq!(waves.len(), 4);
        assert_rel(waves[0], -4.0 - c, 1e-14, "left head");
        assert_rel(waves[1], -4.0 + 2.0 * c / 0.4, 1e-14, "left vacuum front");
        assert_rel(waves[2], 4.0 - 2.0 * c / 0.4, 1e-14, "right vacuum front");
        assert_rel(waves[3], 4.0 + c, 1e-14, "right head");
        // Density vanishes continuously at the vacuum fronts.
        assert!(prob.sample(waves[1] - 1e-9).rho < 1e-9);
        assert!(prob.sample(waves[2] + 1e-9).rho < 1e-9);
        // The whole gap is vacuum and the cell average over it is zero.
        assert_eq!(prob.mean_density(waves[1], waves[2]), 0.0);
        // Exactly at the critical velocity jump there is vacuum too.
        let du_half = 2.0 * c / 0.4;
        let crit = solve(
            (1.0, -du_half * (1.0 + 1e-12), 0.4),
            (1.0, du_half * (1.0 + 1e-12), 0.4),
        );
        assert!(crit.star().is_none());
        // Just below it there is a (very low pressure) star state.
        let near = solve((1.0, -0.99 * du_half, 0.4), (1.0, 0.99 * du_half, 0.4));
        let (p, u) = near.star().unwrap();
        assert!(p > 0.0 && p < 1e-6, "p* = {p}");
        assert!(u.abs() < 1e-12);
    }

    #[test]
    fn vacuum_initial_states() {
        let c = (1.4_f64).sqrt();
        // Right vacuum.
        let prob = solve((1.0, 0.0, 1.0), (0.0, 0.0, 0.0));
        assert!(prob.star().is_none());
        let waves = prob.wave_speeds();
        assert_eq!(waves.len(), 2);
        assert_rel(waves[0], -c, 1e-14, "head");
        assert_rel(waves[1], 2.0 * c / 0.4, 1e-14, "vacuum front");
        assert_eq!(prob.sample(waves[1] + 1e-6), Primitive::VACUUM);
        assert_eq!(prob.sample(-2.0), Primitive::new(1.0, 0.0, 1.0));
        let fan = prob.sample(0.0);
        // At s = 0 the fan is sonic: u = c.
        assert_rel(fan.u, (G * fan.p / fan.rho).sqrt(), 1e-12, "sonic point");
        // Left vacuum: mirror image.
        let mirror = solve((0.0, 0.0, 0.0), (1.0, 0.0, 1.0));
        for s in [-5.0, -1.0, -0.3, 0.0, 0.4, 1.0, 3.0] {
            let a = prob.sample(s);
            let b = mirror.sample(-s);
            assert_close(b.rho, a.rho, 1e-12, "mirror rho");
            assert_close(b.u, -a.u, 1e-12, "mirror u");
            assert_close(b.p, a.p, 1e-12, "mirror p");
        }
        // Velocity of the vacuum state on input is irrelevant.
        let other = solve((1.0, 0.0, 1.0), (0.0, 17.0, 0.0));
        assert_eq!(other.wave_speeds(), waves);
    }

    #[test]
    fn invalid_input_is_rejected() {
        let ok = Primitive::new(1.0, 0.0, 1.0);
        for g in [1.0, 0.5, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                RiemannProblem::new(ok, ok, g),
                Err(RiemannError::InvalidGamma(_))
            ));
        }
        let bad = [
            Primitive::new(-1.0, 0.0, 1.0),
            Primitive::new(1.0, 0.0, -1.0),
            Primitive::new(1.0, 0.0, 0.0),
            Primitive::new(0.0, 0.0, 1.0),
            Primitive::new(f64::NAN, 0.0, 1.0),
            Primitive::new(1.0, f64::INFINITY, 1.0),
        ];
        for b in bad {
            assert!(matches!(
                RiemannProblem::new(b, ok, G),
                Err(RiemannError::InvalidState { side: "left", .. })
            ));
            assert!(matches!(
                RiemannProblem::new(ok, b, G),
                Err(RiemannError::InvalidState { side: "right", .. })
            ));
        }
        assert_eq!(
            RiemannProblem::new(Primitive::VACUUM, Primitive::VACUUM, G).unwrap_err(),
            RiemannError::BothVacuum
        );
        // Sampling never panics, NaN in gives NaN out.
        assert!(toro_test(1).sample(f64::NAN).rho.is_nan());
        assert_eq!(toro_test(1).sample(f64::INFINITY).rho, 0.125);
        assert_eq!(toro_test(1).sample(f64::NEG_INFINITY).rho, 1.0);
    }

    #[test]
    fn extreme_pressure_ratios_converge() {
        for (pl, pr) in [(1e10, 1e-10), (1e-10, 1e10), (1.0, 1e-14)] {
            let prob = solve((1.0, 0.0, pl), (1.0, 0.0, pr));
            let (p, _) = prob.star().unwrap();
            assert!(p > pl.min(pr) && p < pl.max(pr));
            let (f, _) = prob.total_pressure_function(p);
            assert!(f.abs() < 1e-10 * (prob.cl + prob.cr));
        }
        // Strong collision (two shocks).
        let prob = solve((1.0, 100.0, 1.0), (1.0, -100.0, 1.0));
        let (p, u) = prob.star().unwrap();
        assert!(p > 1e3 && u.abs() < 1e-9);
    }
}
