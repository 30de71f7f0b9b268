//! The seed paper's strategy: `A_z` held constant on the markers of a second,
//! Lagrangian grid that moves with the flow (`dA_z/dt = 0` in 2D ideal MHD).
//!
//! - Step 2: every fixed node finds the marker quadrilateral that contains it
//!   (a walk from last step's quadrilateral), inverts that quadrilateral's
//!   bilinear map by Newton's method and interpolates `A_z` bilinearly (exact
//!   for a linear `A_z` on any quadrilateral); `B` is the discrete curl, so
//!   `∇·B` is round-off whatever the interpolation error.
//! - Step 6: the markers move with the fixed grid's Lagrangian velocity
//!   interpolated by the kernel, the same velocity the particles are pushed
//!   with.
//! - Remapping: the markers are reset to the fixed nodes, carrying the
//!   interpolated `A_z`, when a quadrilateral gets too distorted: a corner
//!   angle whose sine falls below `remap.min_sine` (default 0.2, about 11.5°),
//!   an edge longer than `remap.max_stretch` cells (default 4), a fold, or
//!   every `remap.every` steps if set. Each remap costs one interpolation's
//!   diffusion (a translation or rotation never triggers one); they are
//!   counted in `summary.json` (`magnetic.remaps`).
//! - The mean field is explicit: markers keep the whole `A_z`; the periodic
//!   part `Ā_z = A_z − B̄_x y + B̄_y x` is formed from their current positions,
//!   so a periodic box can hold a uniform field.
//!
//! On a wall or outflow side a fixed node outside the marker grid (material
//! has left) takes the bilinear extrapolation of the nearest edge quadrilateral.

use crate::checkpoint::{StateError, StateSection};
use crate::error::{ScenarioError, SimulationError};
use crate::grid::{Axis, Grid, Stagger};
use crate::particles::Particles;
use crate::plugin::{
    BuildContext, MagneticContext, MagneticRuntime, MagneticStrategy, ProblemRuntime,
};
use crate::register_plugin;
use crate::state::GridState;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// `{"type": "vector_potential_moving_grid", "remap": {"min_sine": 0.2, "max_stretch": 4.0}}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MovingGridPotential {
    /// When the marker grid is reset to the fixed nodes.
    #[serde(default)]
    pub remap: Remap,
}

/// The remapping policy of the moving grid.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Remap {
    /// Remap when the sine of a corner angle of any quadrilateral falls below this (0: only on a fold).
    #[serde(default = "default_min_sine")]
    pub min_sine: f64,
    /// Remap when any edge grows longer than this many cells.
    #[serde(default = "default_max_stretch")]
    pub max_stretch: f64,
    /// Remap when any quadrilateral's smallest corner area `|e₁ × e₂|`
    /// falls below this fraction of a cell's (compression, as in a shock).
    #[serde(default = "default_min_area")]
    pub min_area: f64,
    /// Also remap every this many steps (absent: only when distorted).
    #[serde(default)]
    pub every: Option<u64>,
}

fn default_min_sine() -> f64 {
    0.2
}

fn default_max_stretch() -> f64 {
    4.0
}

fn default_min_area() -> f64 {
    0.1
}

impl Default for Remap {
    fn default() -> Self {
        Remap {
            min_sine: default_min_sine(),
            max_stretch: default_max_stretch(),
            min_area: default_min_area(),
            every: None,
        }
    }
}

#[typetag::serde(name = "vector_potential_moving_grid")]
impl MagneticStrategy for MovingGridPotential {
    fn build(
        &self,
        ctx: &BuildContext,
        problem: &dyn ProblemRuntime,
        _particles: &mut Particles,
        _initial_volume: &[f64],
    ) -> Result<Option<Box<dyn MagneticRuntime>>, ScenarioError> {
        let field = super::initial_field(problem, "vector_potential_moving_grid")?;
        let r = self.remap;
        if !(r.min_sine.is_finite() && (0.0..1.0).contains(&r.min_sine)) {
            return Err(ScenarioError::invalid(
                "magnetic.remap.min_sine",
                format!("is {}: needs a sine in [0, 1)", r.min_sine),
                "use the default 0.2 (0 remaps only on a fold)",
            ));
        }
        if r.max_stretch.is_nan() || r.max_stretch <= 1.0 {
            return Err(ScenarioError::invalid(
                "magnetic.remap.max_stretch",
                format!("is {}: needs more than one cell", r.max_stretch),
                "use the default 4",
            ));
        }
        if !(r.min_area.is_finite() && (0.0..1.0).contains(&r.min_area)) {
            return Err(ScenarioError::invalid(
                "magnetic.remap.min_area",
                format!("is {}: needs a fraction of a cell in [0, 1)", r.min_area),
                "use the default 0.1",
            ));
        }
        if r.every == Some(0) {
            return Err(ScenarioError::invalid(
                "magnetic.remap.every",
                "is 0",
                "leave it out (remap only when distorted) or give a number of steps",
            ));
        }
        let grid = ctx.grid;
        let mean = field.mean_field();
        let markers = Markers::at_nodes(grid, |x, y| {
            field.vector_potential(x, y) + mean[0] * y - mean[1] * x
        });
        Ok(Some(Box::new(MovingRuntime {
            mean,
            remap: r,
            markers,
            remaps: 0,
            forced_remaps: 0,
            steps_since_remap: 0,
            longest_walk: 0,
            abar: grid.field(Stagger::Node),
            abar_next: Vec::new(),
            vel: (Vec::new(), Vec::new()),
            wrapped: (Vec::new(), Vec::new()),
        })))
    }
}

register_plugin!(
    Magnetic,
    "vector_potential_moving_grid",
    "A_z constant on a Lagrangian marker grid moved with the flow, interpolated to the fixed nodes; B = curl A (∇·B round-off)",
    r#"{"type": "vector_potential_moving_grid", "remap": {"min_sine": 0.2, "max_stretch": 4.0}}"#
);

/// Marker count, period and offset rules of one axis.
#[derive(Debug, Clone, Copy)]
struct MarkerAxis {
    count: usize,
    periodic: bool,
    length: f64,
    lo: f64,
    d: f64,
}

impl MarkerAxis {
    fn new(ax: &Axis) -> Self {
        MarkerAxis {
            count: if ax.periodic() { ax.n } else { ax.n + 1 },
            periodic: ax.periodic(),
            length: ax.length(),
            lo: ax.lo,
            d: ax.d,
        }
    }

    /// Marker index and position offset of logical index `a`.
    #[inline(always)]
    fn resolve(&self, a: i64) -> (usize, f64) {
        let m = self.count as i64;
        if self.periodic {
            // The indices met are within one period of the domain: no
            // integer division for them (the same values as below).
            if (0..m).contains(&a) {
                (a as usize, 0.0)
            } else if a == -1 {
                ((m - 1) as usize, -self.length)
            } else if a == m {
                (0, self.length)
            } else {
                (
                    a.rem_euclid(m) as usize,
                    a.div_euclid(m) as f64 * self.length,
                )
            }
        } else {
            (a.clamp(0, m - 1) as usize, 0.0)
        }
    }

    /// A quadrilateral index moved by `da`, kept inside a non-periodic axis.
    #[inline]
    fn step(&self, a: i64, da: i64) -> i64 {
        if self.periodic {
            a + da
        } else {
            (a + da).clamp(0, self.count as i64 - 2)
        }
    }

    /// Number of quadrilaterals along the axis.
    fn quads(&self) -> usize {
        if self.periodic {
            self.count
        } else {
            self.count - 1
        }
    }

    /// A position brought into the domain (for the velocity gather).
    #[inline]
    fn wrap(&self, x: f64) -> f64 {
        if self.periodic {
            let r = x - self.lo;
            // Inside the period `rem_euclid` returns `r` itself.
            let r = if (0.0..self.length).contains(&r) {
                r
            } else {
                r.rem_euclid(self.length)
            };
            self.lo + r
        } else {
            x.clamp(self.lo, self.lo + self.length)
        }
    }
}

/// The Lagrangian marker grid.
#[derive(Debug, Clone)]
struct Markers {
    ax: MarkerAxis,
    ay: MarkerAxis,
    /// Positions (unwrapped along periodic axes).
    x: Vec<f64>,
    y: Vec<f64>,
    /// The whole `A_z` of each marker (constant between remaps).
    a: Vec<f64>,
    /// Per canonical fixed node: the quadrilateral it was last found in.
    cache: Vec<(i64, i64)>,
}

/// The four corners of a quadrilateral, counter-clockwise from (0, 0):
/// (0,0), (1,0), (1,1), (0,1) as `(x, y, Ā)`.
type Quad = [(f64, f64, f64); 4];

impl Markers {
    fn at_nodes(grid: &Grid, a: impl Fn(f64, f64) -> f64) -> Self {
        let ax = MarkerAxis::new(&grid.x);
        let ay = MarkerAxis::new(&grid.y);
        let n = ax.count * ay.count;
        let mut m = Markers {
            ax,
            ay,
            x: Vec::with_capacity(n),
            y: Vec::with_capacity(n),
            a: Vec::with_capacity(n),
            cache: Vec::with_capacity(n),
        };
        for j in 0..ay.count {
            for i in 0..ax.count {
                let (x, y) = (ax.lo + i as f64 * ax.d, ay.lo + j as f64 * ay.d);
                m.x.push(x);
                m.y.push(y);
                m.a.push(a(x, y));
                m.cache
                    .push((i.min(ax.quads() - 1) as i64, j.min(ay.quads() - 1) as i64));
            }
        }
        m
    }

    /// The marker of a resolved column `(i, ox)` and row `(j, oy)`
    /// ([`MarkerAxis::resolve`]): its storage index, and its position as
    /// the quadrilaterals see it (periodic offsets added).
    #[inline(always)]
    fn marker(&self, (i, ox): (usize, f64), (j, oy): (usize, f64)) -> (usize, (f64, f64)) {
        let k = j * self.ax.count + i;
        (k, (self.x[k] + ox, self.y[k] + oy))
    }

    /// Corners of quadrilateral `(a, b)` with their periodic part `Ā`.
    #[inline(always)]
    fn quad(&self, a: i64, b: i64, mean: [f64; 2]) -> Quad {
        // Each of the two columns and two rows resolved once.
        let [c0, c1] = [a, a + 1].map(|a| self.ax.resolve(a));
        let [r0, r1] = [b, b + 1].map(|b| self.ay.resolve(b));
        let corner = |c, r| {
            let (k, (x, y)) = self.marker(c, r);
            // Ā from the stored (unshifted) position.
            (x, y, self.a[k] - mean[0] * self.y[k] + mean[1] * self.x[k])
        };
        [
            corner(c0, r0),
            corner(c1, r0),
            corner(c1, r1),
            corner(c0, r1),
        ]
    }
}

/// Bilinear map of a quadrilateral at `(ξ, η)`.
#[inline]
fn bilinear(q: &Quad, xi: f64, eta: f64, f: impl Fn(&(f64, f64, f64)) -> f64) -> f64 {
    (1.0 - xi) * (1.0 - eta) * f(&q[0])
        + xi * (1.0 - eta) * f(&q[1])
        + xi * eta * f(&q[2])
        + (1.0 - xi) * eta * f(&q[3])
}

/// Newton steps before [`inverse_bilinear`] settles for a looser residual.
const NEWTON_STEPS: usize = 20;

/// Longest cycle of Newton iterates [`inverse_bilinear`] looks for (of the
/// cycles met on a 256² Orszag–Tang grid, 96% have period 2 to 4);
/// longer ones take every step.
const CYCLE: usize = 4;

/// `(ξ, η)` with `x(ξ, η) = (tx, ty)` by Newton's method from `start`
/// (`None`: singular or no convergence).
///
/// The tight test asks `|Δξ| + |Δη| < 1e-14`, which round-off in the
/// residual denies on fine grids (there `Δξ` is the residual over a cell
/// width): a quarter of the nodes of a 256² grid never pass it, and their
/// iterates hop among a few neighbouring values. Each iterate is a function
/// of the one before, so once one repeats one of the last [`CYCLE`] the
/// iteration cycles through states that have all failed the tests already;
/// the state after all [`NEWTON_STEPS`] is then read off the cycle, bit for
/// bit what taking the remaining steps would give.
fn inverse_bilinear(q: &Quad, tx: f64, ty: f64, start: (f64, f64)) -> Option<(f64, f64)> {
    let (mut xi, mut eta) = start;
    let scale = (q[2].0 - q[0].0).abs() + (q[2].1 - q[0].1).abs() + (q[1].0 - q[3].0).abs();
    // The last iterates by their bits (a signed zero is its own state),
    // iterate k at k % (CYCLE + 1).
    let mut seen = [(0u64, 0u64); CYCLE + 1];
    seen[0] = (xi.to_bits(), eta.to_bits());
    for k in 1..=NEWTON_STEPS {
        let fx = bilinear(q, xi, eta, |c| c.0) - tx;
        let fy = bilinear(q, xi, eta, |c| c.1) - ty;
        // ∂x/∂ξ, ∂x/∂η.
        let xa = (q[1].0 - q[0].0) * (1.0 - eta) + (q[2].0 - q[3].0) * eta;
        let ya = (q[1].1 - q[0].1) * (1.0 - eta) + (q[2].1 - q[3].1) * eta;
        let xb = (q[3].0 - q[0].0) * (1.0 - xi) + (q[2].0 - q[1].0) * xi;
        let yb = (q[3].1 - q[0].1) * (1.0 - xi) + (q[2].1 - q[1].1) * xi;
        let det = xa * yb - xb * ya;
        if det.abs() <= 1e-300 || !det.is_finite() {
            return None;
        }
        let dxi = (fx * yb - fy * xb) / det;
        let deta = (fy * xa - fx * ya) / det;
        xi -= dxi;
        eta -= deta;
        if !(xi.is_finite() && eta.is_finite()) || xi.abs() > 1e3 || eta.abs() > 1e3 {
            return None;
        }
        if dxi.abs() + deta.abs() < 1e-14 && fx.abs() + fy.abs() <= 1e-13 * scale.max(1e-300) {
            return Some((xi, eta));
        }
        let now = (xi.to_bits(), eta.to_bits());
        let at = |i: usize| i % (CYCLE + 1);
        seen[at(k)] = now;
        if let Some(p) = (1..=k.min(CYCLE)).find(|&p| seen[at(k - p)] == now) {
            // State k is state k - p: state n ≥ k - p is state
            // k - p + (n - k) mod p, one of the last p.
            let (x, e) = seen[at(k - p + (NEWTON_STEPS - k) % p)];
            (xi, eta) = (f64::from_bits(x), f64::from_bits(e));
            break;
        }
    }
    // Accept a converged-but-noisy result (round-off prevents the tight test).
    let fx = bilinear(q, xi, eta, |c| c.0) - tx;
    let fy = bilinear(q, xi, eta, |c| c.1) - ty;
    (fx.abs() + fy.abs() <= 1e-10 * scale.max(1e-300)).then_some((xi, eta))
}

/// Where the target lies relative to a quadrilateral: `(ξ, η)` (inside
/// when both are in `[0, 1]`) and the weights of the four corners for the
/// value there.
type Location = (f64, f64, [f64; 4]);

/// Bilinear weights of the corners at `(ξ, η)`.
fn bilinear_weights(xi: f64, eta: f64) -> [f64; 4] {
    [
        (1.0 - xi) * (1.0 - eta),
        xi * (1.0 - eta),
        xi * eta,
        (1.0 - xi) * eta,
    ]
}

/// Barycentric weights of `(tx, ty)` in the triangle of corners `t` (`None`: degenerate).
fn barycentric(q: &Quad, t: [usize; 3], tx: f64, ty: f64) -> Option<[f64; 3]> {
    let (a, b, c) = (q[t[0]], q[t[1]], q[t[2]]);
    let det = (b.0 - a.0) * (c.1 - a.1) - (c.0 - a.0) * (b.1 - a.1);
    if !(det.abs() > 0.0 && det.is_finite()) {
        return None;
    }
    let l1 = ((tx - a.0) * (c.1 - a.1) - (c.0 - a.0) * (ty - a.1)) / det;
    let l2 = ((b.0 - a.0) * (ty - a.1) - (tx - a.0) * (b.1 - a.1)) / det;
    Some([1.0 - l1 - l2, l1, l2])
}

/// Locates the target: the parallelogram estimate from the centre when it
/// is far (enough to choose the walk's direction; the bilinear map need not
/// be invertible far outside), else Newton's inverse of the bilinear map.
/// Where Newton fails (a quadrilateral near degenerate, as a shock leaves
/// it), the two triangles of the quadrilateral interpolate linearly: still
/// exact for a linear `A_z`.
fn locate(q: &Quad, tx: f64, ty: f64) -> Option<Location> {
    let cx = 0.25 * (q[0].0 + q[1].0 + q[2].0 + q[3].0);
    let cy = 0.25 * (q[0].1 + q[1].1 + q[2].1 + q[3].1);
    let xa = 0.5 * (q[1].0 - q[0].0 + q[2].0 - q[3].0);
    let ya = 0.5 * (q[1].1 - q[0].1 + q[2].1 - q[3].1);
    let xb = 0.5 * (q[3].0 - q[0].0 + q[2].0 - q[1].0);
    let yb = 0.5 * (q[3].1 - q[0].1 + q[2].1 - q[1].1);
    let det = xa * yb - xb * ya;
    if !(det.abs() > 0.0 && det.is_finite()) {
        return None;
    }
    let (dx, dy) = (tx - cx, ty - cy);
    let xi = 0.5 + (dx * yb - dy * xb) / det;
    let eta = 0.5 + (dy * xa - dx * ya) / det;
    if !((-0.5..=1.5).contains(&xi) && (-0.5..=1.5).contains(&eta)) {
        return Some((xi, eta, bilinear_weights(xi, eta)));
    }
    // Newton from the parallelogram estimate: exact for a parallelogram,
    // and a step or two from the answer for a mildly distorted quadrilateral
    // (from the centre it took three to five).
    if let Some((xi, eta)) = inverse_bilinear(q, tx, ty, (xi, eta)) {
        return Some((xi, eta, bilinear_weights(xi, eta)));
    }
    const EDGE: f64 = -1e-12;
    for t in [[0, 1, 2], [0, 2, 3]] {
        if let Some(l) = barycentric(q, t, tx, ty) {
            if l.iter().all(|&v| v >= EDGE) {
                let mut w = [0.0; 4];
                for (c, v) in t.iter().zip(l) {
                    w[*c] = v;
                }
                return Some((0.5, 0.5, w));
            }
        }
    }
    Some((xi, eta, bilinear_weights(xi, eta)))
}

const MAX_WALK: usize = 64;
const INSIDE: f64 = 1e-12;

/// Interpolates the markers' `Ā` at every canonical fixed node into `abar`
/// (ghosts filled), updating the walk caches. Returns the longest walk, or
/// `Err(node)` for the first node (in row order) that no quadrilateral
/// could be inverted for; `abar` is then left as it was. `next` is work
/// space of `abar`'s size.
fn interpolate(
    grid: &Grid,
    m: &mut Markers,
    mean: [f64; 2],
    abar: &mut Vec<f64>,
    next: &mut Vec<f64>,
) -> Result<usize, usize> {
    let nxn = grid.x.len(Stagger::Node);
    let (ax, ay) = (m.ax, m.ay);
    let cx = grid.x.canonical(Stagger::Node).start;
    let cy = grid.y.canonical(Stagger::Node).start;
    let mut cache = std::mem::take(&mut m.cache);
    let mk = &*m;
    next.clone_from(abar);
    // Marker row j is fixed-node storage row cy + j, columns from cx.
    let result = cache
        .par_chunks_mut(ax.count)
        .zip(next.par_chunks_mut(nxn).skip(cy))
        .enumerate()
        .map(|(j, (row, out))| -> Result<usize, usize> {
            let ty = ay.lo + j as f64 * ay.d;
            let out = &mut out[cx..cx + row.len()];
            let mut longest = 0;
            for (i, (c, o)) in row.iter_mut().zip(out.iter_mut()).enumerate() {
                let tx = ax.lo + i as f64 * ax.d;
                let (mut a, mut b) = *c;
                let mut walked = 0;
                let value = loop {
                    let q = mk.quad(a, b, mean);
                    let Some((xi, eta, w)) = locate(&q, tx, ty) else {
                        return Err(j * ax.count + i);
                    };
                    let da = if xi < -INSIDE {
                        -1
                    } else if xi > 1.0 + INSIDE {
                        1
                    } else {
                        0
                    };
                    let db = if eta < -INSIDE {
                        -1
                    } else if eta > 1.0 + INSIDE {
                        1
                    } else {
                        0
                    };
                    let (na, nb) = (ax.step(a, da), ay.step(b, db));
                    if (na, nb) == (a, b) {
                        break w[0] * q[0].2 + w[1] * q[1].2 + w[2] * q[2].2 + w[3] * q[3].2;
                    }
                    a = na;
                    b = nb;
                    walked += 1;
                    if walked > MAX_WALK {
                        return Err(j * ax.count + i);
                    }
                };
                *c = (a, b);
                *o = value;
                longest = longest.max(walked);
            }
            Ok(longest)
        })
        .reduce(
            || Ok(0),
            |a, b| match (a, b) {
                (Ok(x), Ok(y)) => Ok(x.max(y)),
                (Err(x), Err(y)) => Err(x.min(y)),
                (Err(x), _) | (_, Err(x)) => Err(x),
            },
        );
    m.cache = cache;
    let longest = result?;
    grid.fill(Stagger::Node, next, None);
    std::mem::swap(abar, next);
    Ok(longest)
}

/// Smallest corner sine, longest edge (in cells) and smallest corner area
/// (in cells) over all quadrilaterals; a fold gives a sine ≤ 0.
///
/// Each quadrilateral's edges are the bottom and top edges of its row and
/// the sides it shares with its neighbours: a row computes one side per
/// quadrilateral (the last one's right side is the next one's left) and
/// its bottom and top edges, with the values of the quadrilateral's own
/// corner differences (a reversed edge is the exact negation; only a zero
/// difference can change its sign, which no comparison sees). The corner
/// area divides by the cell area once, at the end: the division is monotonic,
/// so the smallest quotient is the quotient of the smallest cross product.
fn distortion(m: &Markers, d: f64) -> (f64, f64, f64) {
    let (ax, ay) = (m.ax, m.ay);
    // Edges are measured in units of `d`: about one, so the plain square
    // root below neither overflows nor underflows, whatever the units.
    let s = 1.0 / d;
    let cell = ax.d * s * (ay.d * s);
    // Marker (a, b) as the quadrilaterals see it.
    let at = |a: i64, b: i64| m.marker(ax.resolve(a), ay.resolve(b)).1;
    // The edge from p to n, in cells, and its length.
    let edge = |p: (f64, f64), n: (f64, f64)| {
        let e = ((n.0 - p.0) * s, (n.1 - p.1) * s);
        (e, (e.0 * e.0 + e.1 * e.1).sqrt())
    };
    let neg = |((x, y), l): ((f64, f64), f64)| ((-x, -y), l);
    let (smin, lmax, cmin) = (0..ay.quads() as i64)
        .into_par_iter()
        .map(|b| {
            let (mut smin, mut lmax, mut cmin) = (1.0f64, 0.0f64, f64::INFINITY);
            let (mut p0, mut p1) = (at(0, b), at(0, b + 1));
            let mut left = edge(p0, p1);
            for a in 0..ax.quads() as i64 {
                let (n0, n1) = (at(a + 1, b), at(a + 1, b + 1));
                let right = edge(n0, n1);
                // Edge c runs from corner c to corner c + 1, counter-clockwise
                // from (0, 0); corner c sits between edges c and c - 1 (the
                // reverse of edge c - 1).
                let sides = [edge(p0, n0), right, neg(edge(p1, n1)), neg(left)];
                for c in 0..4 {
                    let (e1, l1) = sides[c];
                    let (e2, l2) = sides[(c + 3) % 4];
                    // e1 × (−e2).
                    let cross = e1.1 * e2.0 - e1.0 * e2.1;
                    smin = smin.min(if l1 * l2 > 0.0 {
                        cross / (l1 * l2)
                    } else {
                        -1.0
                    });
                    lmax = lmax.max(l1);
                    cmin = cmin.min(cross);
                }
                (p0, p1, left) = (n0, n1, right);
            }
            (smin, lmax, cmin)
        })
        .reduce(
            || (1.0, 0.0, f64::INFINITY),
            |a, b| (a.0.min(b.0), a.1.max(b.1), a.2.min(b.2)),
        );
    (smin, lmax, cmin / cell)
}

#[derive(Debug)]
struct MovingRuntime {
    mean: [f64; 2],
    remap: Remap,
    markers: Markers,
    remaps: u64,
    forced_remaps: u64,
    steps_since_remap: u64,
    longest_walk: usize,
    /// `Ā` on the fixed nodes (the last interpolation).
    abar: Vec<f64>,
    /// Work space of the next interpolation (kept when one fails).
    abar_next: Vec<f64>,
    vel: (Vec<f64>, Vec<f64>),
    wrapped: (Vec<f64>, Vec<f64>),
}

impl MovingRuntime {
    /// Resets the markers to the fixed nodes, carrying the interpolated `A_z`.
    fn reset(&mut self, grid: &Grid) {
        let abar = &self.abar;
        let mean = self.mean;
        self.markers = Markers::at_nodes(grid, |x, y| {
            let i = ((x - grid.x.lo) / grid.x.d).round() as usize + crate::grid::GHOST;
            let j = ((y - grid.y.lo) / grid.y.d).round() as usize + crate::grid::GHOST;
            abar[grid.index(Stagger::Node, i, j)] + mean[0] * y - mean[1] * x
        });
        self.steps_since_remap = 0;
    }
}

impl MagneticRuntime for MovingRuntime {
    fn project(
        &mut self,
        ctx: &MagneticContext,
        _particles: &Particles,
        state: &mut GridState,
    ) -> Result<(), SimulationError> {
        let grid = ctx.grid;
        match interpolate(
            grid,
            &mut self.markers,
            self.mean,
            &mut self.abar,
            &mut self.abar_next,
        ) {
            Ok(w) => self.longest_walk = self.longest_walk.max(w),
            Err(k) => {
                let (i, j) = (k % self.markers.ax.count, k / self.markers.ax.count);
                return Err(SimulationError {
                    step: 0,
                    time: ctx.time,
                    place: format!(
                        "fixed node ({i}, {j}) at ({:.4}, {:.4})",
                        grid.x.lo + i as f64 * grid.x.d,
                        grid.y.lo + j as f64 * grid.y.d
                    ),
                    quantity: "moving-grid quadrilateral containing the node".into(),
                    value: f64::NAN,
                    hint: "the marker grid folded within one step: lower the CFL number or remap more often (raise magnetic.remap.min_sine, lower magnetic.remap.max_stretch, or set magnetic.remap.every)".into(),
                });
            }
        }
        super::publish_potential(grid, &self.abar, self.mean, state);
        Ok(())
    }

    fn advance(
        &mut self,
        ctx: &MagneticContext,
        _particles: &mut Particles,
        state: &GridState,
    ) -> Result<(), SimulationError> {
        let grid = ctx.grid;
        let m = &mut self.markers;
        let n = m.x.len();
        let (wx, wy) = &mut self.wrapped;
        wx.clear();
        wy.clear();
        wx.par_extend(m.x.par_iter().map(|&x| m.ax.wrap(x)));
        wy.par_extend(m.y.par_iter().map(|&y| m.ay.wrap(y)));
        let (vx, vy) = &mut self.vel;
        vx.resize(n, 0.0);
        vy.resize(n, 0.0);
        ctx.transfers.gather(
            grid,
            Stagger::Node,
            (wx, wy),
            &[&state.node_ul, &state.node_vl],
            &mut [vx, vy],
        );
        let dt = ctx.dt;
        m.x.par_iter_mut().zip(&*vx).for_each(|(x, v)| *x += dt * v);
        m.y.par_iter_mut().zip(&*vy).for_each(|(y, v)| *y += dt * v);
        self.steps_since_remap += 1;
        let (sine, stretch, area) = distortion(m, grid.x.d.min(grid.y.d));
        let r = self.remap;
        let due = r.every.is_some_and(|e| self.steps_since_remap >= e);
        if sine <= 0.0 || sine < r.min_sine || stretch > r.max_stretch || area < r.min_area || due {
            // Interpolate A at the fixed nodes from the moved markers, then
            // restart the markers there.
            let (m, abar, next) = (&mut self.markers, &mut self.abar, &mut self.abar_next);
            if interpolate(grid, m, self.mean, abar, next).is_err() {
                self.forced_remaps += 1;
                // The moved grid cannot be inverted everywhere: keep the
                // last interpolation (one step old) rather than fail.
            }
            self.reset(grid);
            self.remaps += 1;
        }
        Ok(())
    }

    fn save_state(&self, out: &mut StateSection) {
        let m = &self.markers;
        out.put_f64s("markers_x", &m.x);
        out.put_f64s("markers_y", &m.y);
        out.put_f64s("markers_a", &m.a);
        // The walk caches decide where each search starts: saved so that
        // the longest walk (a reported counter) continues exactly.
        let cache: Vec<i64> = m.cache.iter().flat_map(|&(i, j)| [i, j]).collect();
        out.put_i64s("markers_cache", &cache);
        out.put_f64s("abar", &self.abar);
        out.put_u64("remaps", self.remaps);
        out.put_u64("forced_remaps", self.forced_remaps);
        out.put_u64("steps_since_remap", self.steps_since_remap);
        out.put_u64("longest_walk", self.longest_walk as u64);
    }

    fn load_state(&mut self, saved: &StateSection) -> Result<(), StateError> {
        let m = &mut self.markers;
        let n = m.ax.count * m.ay.count;
        m.x = saved.f64s_of_len("markers_x", n)?.to_vec();
        m.y = saved.f64s_of_len("markers_y", n)?.to_vec();
        m.a = saved.f64s_of_len("markers_a", n)?.to_vec();
        let cache = saved.i64s("markers_cache")?;
        if cache.len() != 2 * n {
            return Err(StateError::new(
                "markers_cache",
                format!("has {} values where this grid has {}", cache.len(), 2 * n),
            ));
        }
        // Unwrapped indices along periodic axes may leave [0, count), but
        // never by more than the markers ever move (bounded so that index
        // arithmetic cannot overflow on a hand-made file).
        if let Some(v) = cache.iter().find(|v| v.unsigned_abs() > 1 << 40) {
            return Err(StateError::new(
                "markers_cache",
                format!("holds the impossible index {v}"),
            ));
        }
        m.cache = cache.chunks_exact(2).map(|c| (c[0], c[1])).collect();
        saved.restore_f64s("abar", &mut self.abar)?;
        self.remaps = saved.u64("remaps")?;
        self.forced_remaps = saved.u64("forced_remaps")?;
        self.steps_since_remap = saved.u64("steps_since_remap")?;
        self.longest_walk = saved.u64("longest_walk")? as usize;
        Ok(())
    }

    fn counters(&self) -> BTreeMap<String, f64> {
        BTreeMap::from([
            ("remaps".to_string(), self.remaps as f64),
            (
                "remaps_from_last_field".to_string(),
                self.forced_remaps as f64,
            ),
            ("longest_walk".to_string(), self.longest_walk as f64),
        ])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Boundary;

    /// Bilinear interpolation on a distorted marker grid reproduces a linear
    /// `A_z` exactly (to round-off), periodic mean field included.
    #[test]
    fn reproduces_linear_potential_on_a_distorted_grid() {
        for b in [Boundary::Periodic, Boundary::Wall] {
            let grid = Grid::new(Axis::new(12, -1.0, 1.0, b, b), Axis::new(8, 0.0, 1.0, b, b));
            // A linear A: the mean-field part when periodic, else plain.
            let (mean, lin) = if b == Boundary::Periodic {
                ([0.4, -0.7], [0.0, 0.0])
            } else {
                ([0.0, 0.0], [0.4, -0.7])
            };
            let a = |x: f64, y: f64| 0.3 + lin[0] * y - lin[1] * x + mean[0] * y - mean[1] * x;
            let mut m = Markers::at_nodes(&grid, a);
            // Distort smoothly (a wobble that respects the periods) and
            // translate by a few cells along periodic axes; the markers then
            // carry A at their new (unwrapped) positions.
            let pi = std::f64::consts::PI;
            for k in 0..m.x.len() {
                let (x, y) = (m.x[k], m.y[k]);
                let wob = 0.3 * grid.x.d * (pi * x).sin() * (2.0 * pi * y).cos();
                if b == Boundary::Periodic {
                    m.x[k] = x + 0.37 + 0.8 * grid.x.d * (2.0 * pi * y).sin() + wob;
                    m.y[k] = y + 0.21 + wob;
                } else {
                    m.x[k] = x + wob;
                }
                m.a[k] = a(m.x[k], m.y[k]);
            }
            let mut abar = grid.field(Stagger::Node);
            for _ in 0..2 {
                interpolate(&grid, &mut m, mean, &mut abar, &mut Vec::new()).unwrap();
            }
            let mut field = crate::state::CellVector {
                x: grid.field(Stagger::Cell),
                y: grid.field(Stagger::Cell),
            };
            crate::mhd::curl(&grid, &abar, mean, &mut field);
            for j in grid.y.canonical(Stagger::Node) {
                for i in grid.x.canonical(Stagger::Node) {
                    let (x, y) = (
                        grid.x.position(i, Stagger::Node),
                        grid.y.position(j, Stagger::Node),
                    );
                    let want = 0.3 + lin[0] * y - lin[1] * x;
                    let got = abar[grid.index(Stagger::Node, i, j)];
                    assert!(
                        (got - want).abs() < 1e-12,
                        "{b:?} ({x}, {y}): {got} vs {want}"
                    );
                }
            }
            let total = [mean[0] + lin[0], mean[1] + lin[1]];
            for j in grid.y.canonical(Stagger::Cell) {
                for i in grid.x.canonical(Stagger::Cell) {
                    let k = grid.index(Stagger::Cell, i, j);
                    assert!((field.x[k] - total[0]).abs() < 1e-11, "{b:?}");
                    assert!((field.y[k] - total[1]).abs() < 1e-11, "{b:?}");
                }
            }
        }
    }

    #[test]
    fn distortion_sees_shear_and_folds() {
        let grid = Grid::new(
            Axis::new(8, 0.0, 1.0, Boundary::Wall, Boundary::Wall),
            Axis::new(8, 0.0, 1.0, Boundary::Wall, Boundary::Wall),
        );
        let mut m = Markers::at_nodes(&grid, |_, _| 0.0);
        let (s, l, a) = distortion(&m, grid.x.d);
        assert!((s - 1.0).abs() < 1e-12 && (l - 1.0).abs() < 1e-12 && (a - 1.0).abs() < 1e-12);
        // Shear x += 3y: corner sine 1/√10.
        for k in 0..m.x.len() {
            m.x[k] += 3.0 * m.y[k];
        }
        let (s, _, _) = distortion(&m, grid.x.d);
        assert!((s - 1.0 / 10f64.sqrt()).abs() < 1e-9, "{s}");
        m.x[9] += 2.0 * grid.x.d; // folds its quadrilaterals
        assert!(distortion(&m, grid.x.d).0 <= 0.0);
        // The measures are in cells: the same in any units, even where the
        // squared lengths would underflow or overflow.
        for scale in [1e-200, 1e200] {
            let grid = Grid::new(
                Axis::new(8, 0.0, scale, Boundary::Wall, Boundary::Wall),
                Axis::new(8, 0.0, scale, Boundary::Wall, Boundary::Wall),
            );
            let m = Markers::at_nodes(&grid, |_, _| 0.0);
            let (s, l, a) = distortion(&m, grid.x.d);
            assert!((s - 1.0).abs() < 1e-12 && (l - 1.0).abs() < 1e-12 && (a - 1.0).abs() < 1e-12);
        }
    }

    /// The Newton inverse as it was before it read the rest of a cycle off
    /// the states seen: every step taken. Returns the answer and whether an
    /// iterate repeated one of the last [`CYCLE`] (where the shortcut takes
    /// over).
    fn inverse_bilinear_all_steps(
        q: &Quad,
        tx: f64,
        ty: f64,
        start: (f64, f64),
    ) -> (Option<(f64, f64)>, bool) {
        let (mut xi, mut eta) = start;
        let scale = (q[2].0 - q[0].0).abs() + (q[2].1 - q[0].1).abs() + (q[1].0 - q[3].0).abs();
        // Whether an iterate repeated one of the last CYCLE before the end:
        // where the shortcut takes over.
        let mut states = vec![(xi.to_bits(), eta.to_bits())];
        let mut cycled = false;
        for k in 1..=NEWTON_STEPS {
            let fx = bilinear(q, xi, eta, |c| c.0) - tx;
            let fy = bilinear(q, xi, eta, |c| c.1) - ty;
            let xa = (q[1].0 - q[0].0) * (1.0 - eta) + (q[2].0 - q[3].0) * eta;
            let ya = (q[1].1 - q[0].1) * (1.0 - eta) + (q[2].1 - q[3].1) * eta;
            let xb = (q[3].0 - q[0].0) * (1.0 - xi) + (q[2].0 - q[1].0) * xi;
            let yb = (q[3].1 - q[0].1) * (1.0 - xi) + (q[2].1 - q[1].1) * xi;
            let det = xa * yb - xb * ya;
            if det.abs() <= 1e-300 || !det.is_finite() {
                return (None, cycled);
            }
            let dxi = (fx * yb - fy * xb) / det;
            let deta = (fy * xa - fx * ya) / det;
            xi -= dxi;
            eta -= deta;
            if !(xi.is_finite() && eta.is_finite()) || xi.abs() > 1e3 || eta.abs() > 1e3 {
                return (None, cycled);
            }
            if dxi.abs() + deta.abs() < 1e-14 && fx.abs() + fy.abs() <= 1e-13 * scale.max(1e-300) {
                return (Some((xi, eta)), cycled);
            }
            let now = (xi.to_bits(), eta.to_bits());
            cycled |= (1..=k.min(CYCLE)).any(|p| states[k - p] == now);
            states.push(now);
        }
        let fx = bilinear(q, xi, eta, |c| c.0) - tx;
        let fy = bilinear(q, xi, eta, |c| c.1) - ty;
        let ok = fx.abs() + fy.abs() <= 1e-10 * scale.max(1e-300);
        (ok.then_some((xi, eta)), cycled)
    }

    /// Reading the end of a cycle off the states seen gives the bits of
    /// taking every step, on cells from coarse to very fine (where most
    /// iterations never pass the tight test), distorted, for targets inside
    /// and outside, from the centre and from a random point of the cell.
    #[test]
    fn newton_shortcut_matches_every_step_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let (mut cases, mut shortcut, mut found) = (0, 0, 0);
        for d in [0.5, 1.0 / 64.0, 1.0 / 256.0, 1.0 / 1024.0, 1.0 / 8192.0] {
            for _ in 0..4000 {
                let (x0, y0) = (rng.gen_range(-3.0..3.0), rng.gen_range(-3.0..3.0));
                let distort = rng.gen_range(0.0..0.35) * d;
                let mut jitter = || rng.gen_range(-1.0..1.0) * distort;
                let q: Quad = [
                    (x0 + jitter(), y0 + jitter(), 0.0),
                    (x0 + d + jitter(), y0 + jitter(), 0.0),
                    (x0 + d + jitter(), y0 + d + jitter(), 0.0),
                    (x0 + jitter(), y0 + d + jitter(), 0.0),
                ];
                let (tx, ty) = (
                    x0 + rng.gen_range(-0.3..1.3) * d,
                    y0 + rng.gen_range(-0.3..1.3) * d,
                );
                for start in [
                    (0.5, 0.5),
                    (rng.gen_range(0.0..1.0), rng.gen_range(0.0..1.0)),
                ] {
                    let (want, cycled) = inverse_bilinear_all_steps(&q, tx, ty, start);
                    let got = inverse_bilinear(&q, tx, ty, start);
                    let bits = |r: Option<(f64, f64)>| r.map(|(a, b)| (a.to_bits(), b.to_bits()));
                    assert_eq!(bits(got), bits(want), "{q:?} ({tx}, {ty}) from {start:?}");
                    cases += 1;
                    shortcut += usize::from(cycled);
                    found += usize::from(want.is_some());
                }
            }
        }
        // The shortcut took over in a good share of the cases, and most
        // targets were found.
        assert!(
            shortcut > cases / 10,
            "the shortcut took over in {shortcut} of {cases}"
        );
        assert!(found > cases * 9 / 10, "{found} of {cases} found");
    }

    /// The shared-edge distortion gives the per-quadrilateral measures
    /// exactly (as numbers, which is all the remap compares), on periodic
    /// and walled marker grids moved at random, folds included.
    #[test]
    fn distortion_matches_the_per_quadrilateral_measures() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        for (bx, by) in [
            (Boundary::Periodic, Boundary::Periodic),
            (Boundary::Wall, Boundary::Periodic),
            (Boundary::Periodic, Boundary::Wall),
            (Boundary::Wall, Boundary::Wall),
        ] {
            for amp in [0.0, 0.05, 0.3, 0.9] {
                let grid = Grid::new(
                    Axis::new(13, -1.0, 1.0, bx, bx),
                    Axis::new(9, 0.0, 0.7, by, by),
                );
                let mut m = Markers::at_nodes(&grid, |_, _| 0.0);
                for k in 0..m.x.len() {
                    // A smooth drift (wrapping the periodic sides) and noise.
                    m.x[k] += 0.37 + amp * grid.x.d * rng.gen_range(-1.0..1.0);
                    m.y[k] += -0.21 * m.x[k] + amp * grid.y.d * rng.gen_range(-1.0..1.0);
                }
                let d = grid.x.d.min(grid.y.d);
                let (got, want) = (distortion(&m, d), distortion_per_quad(&m, d));
                assert_eq!(got, want, "{bx:?} {by:?} amplitude {amp}");
                if amp == 0.9 {
                    assert!(got.0 <= 0.0, "noise of 0.9 cells folds some quadrilateral");
                }
            }
        }
    }

    /// The distortion measures as they were computed before the edges were
    /// shared: four edges and four quotients per quadrilateral.
    fn distortion_per_quad(m: &Markers, d: f64) -> (f64, f64, f64) {
        let (ax, ay) = (m.ax, m.ay);
        // Edges are measured in units of `d`: about one, so the plain square
        // root below neither overflows nor underflows, whatever the units.
        let s = 1.0 / d;
        let cell = ax.d * s * (ay.d * s);
        (0..ay.quads())
            .into_par_iter()
            .map(|b| {
                let (mut smin, mut lmax, mut amin) = (1.0f64, 0.0f64, f64::INFINITY);
                for a in 0..ax.quads() {
                    let q = m.quad(a as i64, b as i64, [0.0, 0.0]);
                    // Edge c runs from corner c to corner c + 1; corner c sits
                    // between edges c and c - 1 (the reverse of edge c - 1).
                    let e: [(f64, f64); 4] = std::array::from_fn(|c| {
                        let (p, n) = (q[c], q[(c + 1) % 4]);
                        ((n.0 - p.0) * s, (n.1 - p.1) * s)
                    });
                    let len = e.map(|(x, y)| (x * x + y * y).sqrt());
                    for c in 0..4 {
                        let e1 = e[c];
                        let e2 = e[(c + 3) % 4];
                        let (l1, l2) = (len[c], len[(c + 3) % 4]);
                        // e1 × (−e2).
                        let cross = e1.1 * e2.0 - e1.0 * e2.1;
                        smin = smin.min(if l1 * l2 > 0.0 {
                            cross / (l1 * l2)
                        } else {
                            -1.0
                        });
                        lmax = lmax.max(l1);
                        amin = amin.min(cross / cell);
                    }
                }
                (smin, lmax, amin)
            })
            .reduce(
                || (1.0, 0.0, f64::INFINITY),
                |a, b| (a.0.min(b.0), a.1.max(b.1), a.2.min(b.2)),
            )
    }
}
