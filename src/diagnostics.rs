//! Conserved totals and health of a simulation.

use crate::cycle::Simulation;
use crate::grid::Stagger;
use serde::Serialize;

/// Totals over the particles (plus what left through outflow boundaries).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Totals {
    /// Mass.
    pub mass: f64,
    /// Momentum x.
    pub momentum_x: f64,
    /// Momentum y.
    pub momentum_y: f64,
    /// Kinetic energy.
    pub kinetic: f64,
    /// Internal energy.
    pub internal: f64,
    /// Magnetic energy `Σ ΔV B²/2` of the grid field (0 in a hydrodynamic
    /// scene); the field of the last projection, so call
    /// [`Simulation::refresh_grid`] first for the current one.
    pub magnetic: f64,
}

impl Totals {
    /// Kinetic plus internal plus magnetic.
    pub fn energy(&self) -> f64 {
        self.kinetic + self.internal + self.magnetic
    }

    /// The six totals in declaration order (for checkpoints).
    pub fn to_array(&self) -> [f64; 6] {
        [
            self.mass,
            self.momentum_x,
            self.momentum_y,
            self.kinetic,
            self.internal,
            self.magnetic,
        ]
    }

    /// The inverse of [`to_array`](Self::to_array).
    pub fn from_array(t: &[f64; 6]) -> Totals {
        let [mass, momentum_x, momentum_y, kinetic, internal, magnetic] = *t;
        Totals {
            mass,
            momentum_x,
            momentum_y,
            kinetic,
            internal,
            magnetic,
        }
    }
}

/// Particles per chunk of [`totals`].
const TOTALS_CHUNK: usize = 8192;

/// Sums `N` quantities over the items `0..len`: fixed chunks of `chunk`
/// items in parallel, `f` summing one chunk's items (in index order, as a
/// caller writes it), then the chunks' sums added in chunk order. The same
/// bits on any thread count; with one chunk, `f`'s own sums.
pub fn sum_in_chunks<const N: usize>(
    len: usize,
    chunk: usize,
    f: impl Fn(std::ops::Range<usize>) -> [f64; N] + Sync,
) -> [f64; N] {
    use rayon::prelude::*;
    let parts: Vec<[f64; N]> = (0..len.div_ceil(chunk))
        .into_par_iter()
        .map(|c| f(c * chunk..len.min((c + 1) * chunk)))
        .collect();
    let mut s = [0.0f64; N];
    for part in &parts {
        for (s, v) in s.iter_mut().zip(part) {
            *s += v;
        }
    }
    s
}

/// Sums over the particles: over fixed chunks of 8192 particles in
/// parallel, each in index order, the chunks' sums added in chunk order
/// (the same bits for any thread count; up to one chunk, the plain sums
/// in index order).
pub fn totals(sim: &Simulation) -> Totals {
    let p = &sim.particles;
    let (mass, u, v, e) = (
        p.m.as_slice(),
        p.u.as_slice(),
        p.v.as_slice(),
        p.e.as_slice(),
    );
    let s = sum_in_chunks(p.len(), TOTALS_CHUNK, |chunk| {
        let mut s = [0.0f64; 5];
        let (mass, u, v, e) = (
            &mass[chunk.clone()],
            &u[chunk.clone()],
            &v[chunk.clone()],
            &e[chunk],
        );
        for (((&m, &u), &v), &e) in mass.iter().zip(u).zip(v).zip(e) {
            s[0] += m;
            s[1] += m * u;
            s[2] += m * v;
            s[3] += 0.5 * m * (u * u + v * v);
            s[4] += m * e;
        }
        s
    });
    let [mass, momentum_x, momentum_y, kinetic, internal] = s;
    let mut t = Totals {
        mass,
        momentum_x,
        momentum_y,
        kinetic,
        internal,
        magnetic: 0.0,
    };
    if let Some(b) = &sim.state.magnetic {
        t.magnetic = crate::mhd::magnetic_energy(&sim.grid, b);
    }
    t
}

/// Relative conservation errors against the initial totals, counting what
/// left through outflow boundaries as still present.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Conservation {
    /// `|M + M_out − M₀| / M₀`.
    pub mass_rel: f64,
    /// `|E + E_out − W_b − E_floor − E₀| / E₀` (kinetic + internal +
    /// magnetic; in a magnetic scene the field's energy follows the field
    /// strategy, not an adjoint of the Lorentz force, so this is a
    /// truncation-error measure there, not round-off; `E_floor`
    /// the energy an energy floor added, reported in `health.floors`). `W_b`, the work
    /// done through open sides, is measured as the grid's net energy change in
    /// each Lagrangian phase (zero to round-off wherever force and work are
    /// adjoint), so with outflow sides this checks the particle–grid transfers
    /// and limiters, not the solver's interior adjointness (which
    /// `explicit_lagrangian`'s unit test checks).
    pub energy_rel: f64,
    /// `|P + P_out − P₀|` (absolute: the initial momentum is often zero).
    /// It includes the physical push of walls and of the pressure outside
    /// open sides (Sod: `(p_L − p_R) t L_y`), so it is a conservation check
    /// only in periodic boxes.
    pub momentum_abs: f64,
}

/// Conservation errors of the current state against `initial`.
pub fn conservation(sim: &Simulation, initial: &Totals) -> Conservation {
    let t = totals(sim);
    let o = &sim.outflowed;
    Conservation {
        mass_rel: ((t.mass + o.mass) - initial.mass).abs() / initial.mass,
        energy_rel: ((t.energy() + o.energy - o.boundary_work - sim.floor_counts.energy_added)
            - initial.energy())
        .abs()
            / initial.energy().abs(),
        momentum_abs: ((t.momentum_x + o.momentum_x) - initial.momentum_x)
            .hypot((t.momentum_y + o.momentum_y) - initial.momentum_y),
    }
}

/// Extremes of the grid state over the cells that hold mass.
#[derive(Debug, Clone, Copy)]
pub struct GridMinima {
    /// Smallest density.
    pub density: f64,
    /// Smallest pressure.
    pub pressure: f64,
    /// Smallest projected particle volume over cell area, `Σ V_p W / ΔV`,
    /// among cells that hold mass (only with a volume update): how empty the
    /// emptiest occupied cell is. A value far below 1 inside the gas is a void
    /// the particles opened (see docs/findings.md on the contact).
    pub cell_fill: Option<f64>,
}

impl GridMinima {
    /// The smaller of two sets of minima.
    pub fn min(self, o: GridMinima) -> GridMinima {
        GridMinima {
            density: self.density.min(o.density),
            pressure: self.pressure.min(o.pressure),
            cell_fill: match (self.cell_fill, o.cell_fill) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            },
        }
    }
}

/// Smallest density, pressure and cell fill over the cells that hold mass.
pub fn grid_minima(sim: &Simulation) -> GridMinima {
    let (g, s) = (&sim.grid, &sim.state);
    let area = g.cell_area();
    let (mut rmin, mut pmin, mut fmin) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
    for j in g.y.canonical(Stagger::Cell) {
        for i in g.x.canonical(Stagger::Cell) {
            let k = g.index(Stagger::Cell, i, j);
            if s.cell_mass[k] > 0.0 {
                rmin = rmin.min(s.rho[k]);
                pmin = pmin.min(s.p[k]);
                if let Some(v) = &s.cell_volume {
                    fmin = fmin.min(v[k] / area);
                }
            }
        }
    }
    GridMinima {
        density: rmin,
        pressure: pmin,
        cell_fill: s.cell_volume.as_ref().map(|_| fmin),
    }
}

/// Largest `|θ|` the block sine and cosine reduce themselves; larger angles
/// go to the library's `sin_cos`. Up to it the quadrant count `n` has at
/// most 17 bits, so `n·PIO2_HI` (31 significant bits) is exact.
const SIN_COS_REDUCED: f64 = 1.0e5;

/// Writes `sin θᵢ` and `cos θᵢ` for a block of angles, within 1.2e-16
/// (absolute) of the library's `sin_cos`, as the test below bounds it: one
/// unit in the last place of values in [½, 1). Small angles keep their
/// relative accuracy; near the other zeros, at non-zero multiples of π/2,
/// the relative error grows (to about 1e-10 next to π), as any reduction
/// with a two-part π/2 does. Fine for sums like a mode amplitude.
///
/// A loop over a whole block without a call per element, which the
/// compiler puts in vector lanes, for a per-particle observation such as
/// the Kelvin–Helmholtz mode amplitude: the diagnostics of `cargo run
/// --release --example scaling -- --sizes 256 --ppc 4 --threads 1 --steps
/// 10 --scenes kh` take 20.2 ns per particle-step with a `sin_cos` per
/// particle and 10.1 with this block (best of eight alternated rounds,
/// 997838a, 2026-12-17). The angle is reduced by the nearest multiple of
/// π/2 (π/2 in two parts, Cody–Waite), the remainder `r` (|r| ≤ π/4) goes
/// through the Taylor series of sine to `r¹⁷` and of cosine to `r¹⁸` (the
/// first terms left out are below 1e-19), and the quadrant swaps and signs
/// the pair. The same bits on every x86-64 processor: a copy compiled for
/// AVX2 (four lanes, no fused multiply-add) runs where the processor has it.
pub fn sin_cos_block(theta: &[f64], sin: &mut [f64], cos: &mut [f64]) {
    assert!(sin.len() == theta.len() && cos.len() == theta.len());
    #[cfg(target_arch = "x86_64")]
    if let Some(avx2) = crate::simd::Avx2::detect() {
        // SAFETY: `avx2` proves that the processor has AVX2.
        unsafe { sin_cos_avx(avx2, theta, sin, cos) };
        return;
    }
    sin_cos_lanes(theta, sin, cos);
}

/// [`sin_cos_lanes`] compiled for AVX2, which the processor has (the
/// proof `_avx2`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn sin_cos_avx(_avx2: crate::simd::Avx2, theta: &[f64], sin: &mut [f64], cos: &mut [f64]) {
    sin_cos_lanes(theta, sin, cos);
}

#[inline(always)]
fn sin_cos_lanes(theta: &[f64], sin: &mut [f64], cos: &mut [f64]) {
    // π/2 = PIO2_HI + PIO2_LO, PIO2_HI with its low 22 bits zero (fdlibm's
    // `pio2_1`, `pio2_1t`).
    const PIO2_HI: f64 = f64::from_bits(0x3ff9_21fb_5440_0000);
    const PIO2_LO: f64 = f64::from_bits(0x3dd0_b461_1a62_6331);
    // Adding and taking away 1.5·2⁵² rounds to the nearest integer (|y| < 2⁵¹).
    const ROUND: f64 = 6_755_399_441_055_744.0;
    /// The Taylor coefficients `-1/first!, +1/(first + 2)!, …` (the
    /// factorials up to 18! are exact in f64, so each is correctly rounded).
    const fn series<const N: usize>(first: u32) -> [f64; N] {
        let mut s = [0.0; N];
        let mut i = 0;
        while i < N {
            let (mut f, mut k) = (1.0, 2);
            while k <= first + 2 * i as u32 {
                f *= k as f64;
                k += 1;
            }
            s[i] = if i % 2 == 0 { -1.0 / f } else { 1.0 / f };
            i += 1;
        }
        s
    }
    const S: [f64; 8] = series(3);
    const C: [f64; 9] = series(2);
    for ((&t, s), c) in theta.iter().zip(sin.iter_mut()).zip(cos.iter_mut()) {
        let y = t * std::f64::consts::FRAC_2_PI + ROUND;
        // y's last two bits are n mod 4 (1.5·2⁵² is a multiple of 4).
        let q = y.to_bits() & 3;
        let n = y - ROUND;
        let r = (t - n * PIO2_HI) - n * PIO2_LO;
        let r2 = r * r;
        let mut ps = S[7];
        for &k in S[..7].iter().rev() {
            ps = ps * r2 + k;
        }
        let mut pc = C[8];
        for &k in C[..8].iter().rev() {
            pc = pc * r2 + k;
        }
        let sr = r + r * r2 * ps;
        let cr = 1.0 + r2 * pc;
        let (a, b) = if q & 1 == 0 { (sr, cr) } else { (cr, sr) };
        *s = if q & 2 == 0 { a } else { -a };
        *c = if (q + 1) & 2 == 0 { b } else { -b };
    }
    for ((&t, s), c) in theta.iter().zip(sin.iter_mut()).zip(cos.iter_mut()) {
        // (Zero too, for the sign of sin(-0).)
        if t.abs() > SIN_COS_REDUCED || t == 0.0 {
            (*s, *c) = t.sin_cos();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The totals are the chunked sums in order, the same on one thread
    /// and on two; with one chunk, the plain sums in index order.
    #[test]
    fn totals_are_chunked_sums_in_order_on_any_thread_count() {
        use crate::scenario::Scenario;
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/sod.json");
        let text = std::fs::read_to_string(path).unwrap();
        // 2.5 chunks of particles, with velocities and energies that vary.
        let sets = ["grid.nx=80".to_string(), "grid.ny=64".to_string()];
        let loaded = Scenario::from_text(&text, "sod", &sets).unwrap();
        let mut sim = Simulation::new(&loaded.scenario).unwrap();
        let n = sim.particles.len();
        assert!(n > 2 * TOTALS_CHUNK && n < 3 * TOTALS_CHUNK, "{n}");
        for k in 0..n {
            let f = k as f64;
            sim.particles.u[k] = (f * 0.37).sin();
            sim.particles.v[k] = (f * 0.11).cos();
        }
        let p = &sim.particles;
        let term = |k: usize| {
            let m = p.m[k];
            let (u, v) = (p.u[k], p.v[k]);
            [m, m * u, m * v, 0.5 * m * (u * u + v * v), m * p.e[k]]
        };
        let mut want = [0.0f64; 5];
        for c in 0..n.div_ceil(TOTALS_CHUNK) {
            let mut s = [0.0f64; 5];
            for k in c * TOTALS_CHUNK..n.min((c + 1) * TOTALS_CHUNK) {
                for (s, t) in s.iter_mut().zip(term(k)) {
                    *s += t;
                }
            }
            for (w, s) in want.iter_mut().zip(s) {
                *w += s;
            }
        }
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let t = pool.install(|| totals(&sim));
            let got = [t.mass, t.momentum_x, t.momentum_y, t.kinetic, t.internal];
            assert_eq!(
                got.map(f64::to_bits),
                want.map(f64::to_bits),
                "{threads} threads"
            );
        }
        // One chunk (the default Sod, 4096 particles): the plain sums.
        let loaded = Scenario::from_text(&text, "sod", &[]).unwrap();
        let mut sim = Simulation::new(&loaded.scenario).unwrap();
        let n = sim.particles.len();
        assert!(n <= TOTALS_CHUNK, "{n}");
        for k in 0..n {
            sim.particles.u[k] = (k as f64 * 0.37).sin();
        }
        let p = &sim.particles;
        let mut plain = Totals::default();
        for k in 0..n {
            let m = p.m[k];
            plain.mass += m;
            plain.momentum_x += m * p.u[k];
            plain.momentum_y += m * p.v[k];
            plain.kinetic += 0.5 * m * (p.u[k] * p.u[k] + p.v[k] * p.v[k]);
            plain.internal += m * p.e[k];
        }
        let bits = |t: Totals| t.to_array().map(f64::to_bits);
        assert_eq!(bits(totals(&sim)), bits(plain));
    }

    #[test]
    fn block_sine_and_cosine_agree_with_the_library() {
        // Angles over the fast range (dense near the quadrant boundaries,
        // where the reduction is at its least accurate), zero, tiny ones,
        // and past the range, where the library answers.
        let mut theta = vec![
            0.0, -0.0, 1e-300, -1e-20, 3e-9, 1e5, -1e5, 2e5, 1e300, -7e17,
        ];
        for k in -400..=400 {
            let q = k as f64 * std::f64::consts::FRAC_PI_2;
            theta.extend([
                q,
                q + 1e-12,
                q - 1e-12,
                q + 0.3,
                q + std::f64::consts::FRAC_PI_4,
                q - std::f64::consts::FRAC_PI_4,
            ]);
        }
        let mut x = 0.123_456_789f64;
        for _ in 0..20_000 {
            x = (x * 3.987_654_321 + 0.271_828).fract();
            theta.push((x - 0.5) * 200.0);
            theta.push((x - 0.5) * 2.0e5);
            theta.push((x - 0.5) * 2.0e-4);
        }
        for k in 5..300 {
            let t = 10f64.powi(-k);
            theta.extend([t, -t, 3.7 * t]);
        }
        let (mut s, mut c) = (vec![0.0; theta.len()], vec![0.0; theta.len()]);
        sin_cos_block(&theta, &mut s, &mut c);
        let mut worst = 0.0f64;
        for (k, &t) in theta.iter().enumerate() {
            let (ls, lc) = t.sin_cos();
            worst = worst.max((s[k] - ls).abs()).max((c[k] - lc).abs());
            // Small angles keep their relative accuracy too.
            if t.abs() < 1e-4 {
                assert!(
                    (s[k] - ls).abs() <= 1.2e-16 * ls.abs(),
                    "{t}: {} {ls}",
                    s[k]
                );
            }
        }
        // One ulp of values in [½, 1) is 1.11e-16, the worst found.
        assert!(worst <= 1.2e-16, "worst difference {worst:e}");
        // The portable loop gives the same bits as the AVX2 copy.
        let (mut ps, mut pc) = (vec![0.0; theta.len()], vec![0.0; theta.len()]);
        sin_cos_lanes(&theta, &mut ps, &mut pc);
        for k in 0..theta.len() {
            assert_eq!(ps[k].to_bits(), s[k].to_bits(), "sin {}", theta[k]);
            assert_eq!(pc[k].to_bits(), c[k].to_bits(), "cos {}", theta[k]);
        }
        // Beyond the reduced range the library's own answer stands; the
        // sign of zero is kept.
        let t = [1e300, f64::NAN, f64::INFINITY, -0.0];
        let (mut s, mut c) = ([0.0; 4], [0.0; 4]);
        sin_cos_block(&t, &mut s, &mut c);
        assert_eq!((s[0], c[0]), 1e300f64.sin_cos());
        assert!(s[1].is_nan() && c[1].is_nan() && s[2].is_nan() && c[2].is_nan());
        assert_eq!((s[3].to_bits(), c[3]), ((-0.0f64).to_bits(), 1.0));
    }
}
