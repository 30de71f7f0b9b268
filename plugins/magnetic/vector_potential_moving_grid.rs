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
//!   an edge longer than `remap.max_stretch` cells (default 4), a corner
//!   area `|e₁ × e₂|` below `remap.min_area` of a cell (default 0.1), a fold,
//!   or every `remap.every` steps if set, all measured in cell coordinates
//!   (x in units of Δx, y of Δy), so that an undeformed cell of any aspect
//!   ratio is the unit square. Each remap costs one interpolation's
//!   diffusion (a translation never triggers one, nor a rotation of square
//!   cells); they are counted in `summary.json` (`magnetic.remaps`).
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
use crate::plugin::BuildContext;
use crate::plugins::magnetic::field_setup;
use crate::plugins::magnetic::{MagneticContext, MagneticRuntime, MagneticStrategy};
use crate::plugins::problem::ProblemRuntime;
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
    /// Remap when any edge grows longer than this many cells (an edge along
    /// x in units of Δx, along y of Δy: this many times its length at the
    /// last reset).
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
        let field = field_setup::initial_field(problem, "vector_potential_moving_grid")?;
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
        let mut m = Markers {
            ax: MarkerAxis::new(&grid.x),
            ay: MarkerAxis::new(&grid.y),
            x: Vec::new(),
            y: Vec::new(),
            a: Vec::new(),
            cache: Vec::new(),
        };
        m.place_at_nodes(a);
        m
    }

    /// Puts the markers back on the fixed nodes with `A = a(x, y)`, each
    /// caching the quadrilateral it starts in; the arrays keep their
    /// allocation (a remap allocates nothing).
    fn place_at_nodes(&mut self, a: impl Fn(f64, f64) -> f64) {
        let (ax, ay) = (self.ax, self.ay);
        let n = ax.count * ay.count;
        for v in [&mut self.x, &mut self.y, &mut self.a] {
            v.clear();
            v.reserve_exact(n);
        }
        self.cache.clear();
        self.cache.reserve_exact(n);
        for j in 0..ay.count {
            for i in 0..ax.count {
                let (x, y) = (ax.lo + i as f64 * ax.d, ay.lo + j as f64 * ay.d);
                self.x.push(x);
                self.y.push(y);
                self.a.push(a(x, y));
                self.cache
                    .push((i.min(ax.quads() - 1) as i64, j.min(ay.quads() - 1) as i64));
            }
        }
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

/// Newton steps before [`inverse_bilinear`] settles for a looser residual.
const NEWTON_STEPS: usize = 20;

/// Newton's step `|Δξ| + |Δη|` at or below which [`inverse_bilinear`] stops.
///
/// Newton converges quadratically: after a step of size `δ` the error is
/// at most `K δ²`, with `K` half the map's twist `|x_ξη|` over the
/// Jacobian's smallest stretch. For a target inside a quadrilateral that
/// the default remap lets through (edges up to 4 cells, corner areas down
/// to 0.1 of a cell) the twist is at most 8 cells and the smallest stretch
/// at least about 0.018, so `K` is below about 230: a step of `1e-9`
/// leaves an error below `3e-16`, round-off, and another step would only
/// move the iterate by round-off. Past those limits (looser remap
/// settings, targets outside, the one interpolation a remap makes on the
/// distorted markers before it resets them) `K` has no bound, but the
/// error `K·1e-18` stays under `1e-14` up to `K = 10⁴`. With this
/// constant at `1e-6` the test that asks for round-off fails, at `1e-7` it
/// passes (`cargo test --release --lib
/// newton_finds_the_inverse_to_round_off`, ab2ee4f, 2026-12-17).
///
/// There is no residual test at convergence: a small step means a small
/// residual, the step being the residual through a Jacobian whose size
/// the corners bound.
const CONVERGED: f64 = 1e-9;

/// The bilinear map of a quadrilateral less a target, written from
/// corner 0: `x(ξ, η) − t = h + ξ e + η f + ξη g`, `h = x₀ − t`.
///
/// Every term is a difference of nearby positions (exact when the two are
/// within a factor two of each other, and small anyway near the origin),
/// so the residual's round-off is `ε` times a cell width, not `ε` times the
/// coordinates, and Newton's answer is as good on a fine grid far from the
/// origin as on a coarse one.
#[derive(Debug, Clone, Copy)]
struct Bilinear {
    h: (f64, f64),
    e: (f64, f64),
    f: (f64, f64),
    g: (f64, f64),
}

impl Bilinear {
    #[inline(always)]
    fn new(q: &Quad, tx: f64, ty: f64) -> Self {
        let d = |a: usize, b: usize| (q[a].0 - q[b].0, q[a].1 - q[b].1);
        let (e, f, top) = (d(1, 0), d(3, 0), d(2, 3));
        Bilinear {
            h: (q[0].0 - tx, q[0].1 - ty),
            e,
            f,
            g: (top.0 - e.0, top.1 - e.1),
        }
    }

    /// `x(ξ, η) − t`.
    #[inline(always)]
    fn residual(&self, xi: f64, eta: f64) -> (f64, f64) {
        let Bilinear { h, e, f, g } = *self;
        (
            h.0 + xi * e.0 + eta * (f.0 + xi * g.0),
            h.1 + xi * e.1 + eta * (f.1 + xi * g.1),
        )
    }

    /// The Jacobian `(∂x/∂ξ, ∂x/∂η)` at `(ξ, η)`.
    #[inline(always)]
    fn jacobian(&self, xi: f64, eta: f64) -> ((f64, f64), (f64, f64)) {
        let Bilinear { e, f, g, .. } = *self;
        (
            (e.0 + eta * g.0, e.1 + eta * g.1),
            (f.0 + xi * g.0, f.1 + xi * g.1),
        )
    }

    /// Newton's correction `(Δξ, Δη)` at `(ξ, η)`, to be subtracted
    /// (`None`: a zero or non-finite Jacobian determinant; a tiny one gives
    /// a non-finite or huge correction, which the callers test).
    #[inline(always)]
    fn newton(&self, xi: f64, eta: f64) -> Option<(f64, f64)> {
        let (fx, fy) = self.residual(xi, eta);
        let ((xa, ya), (xb, yb)) = self.jacobian(xi, eta);
        let det = xa * yb - xb * ya;
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        let r = 1.0 / det;
        Some(((fx * yb - fy * xb) * r, (fy * xa - fx * ya) * r))
    }
}

/// `(ξ, η)` with `x(ξ, η) = t` by Newton's method from `start` (`None`:
/// singular or no convergence). Stops after the first step of at most
/// [`CONVERGED`]; after [`NEWTON_STEPS`] it accepts a residual of `1e-10`
/// of the quadrilateral's size.
fn inverse_bilinear(q: &Quad, map: &Bilinear, start: (f64, f64)) -> Option<(f64, f64)> {
    let (mut xi, mut eta) = start;
    for _ in 0..NEWTON_STEPS {
        let (dxi, deta) = map.newton(xi, eta)?;
        xi -= dxi;
        eta -= deta;
        if !(xi.is_finite() && eta.is_finite()) || xi.abs() > 1e3 || eta.abs() > 1e3 {
            return None;
        }
        if dxi.abs() + deta.abs() <= CONVERGED {
            return Some((xi, eta));
        }
    }
    // Accept a slowly converging result.
    let scale = (q[2].0 - q[0].0).abs()
        + (q[2].1 - q[0].1).abs()
        + (q[1].0 - q[3].0).abs()
        + (q[1].1 - q[3].1).abs();
    let (fx, fy) = map.residual(xi, eta);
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
    let map = Bilinear::new(q, tx, ty);
    // The parallelogram estimate is one Newton step from the centre (the
    // map's value there is the mean of the corners, its Jacobian the mean
    // edges): exact for a parallelogram, a step or two from the answer for
    // a mildly distorted quadrilateral.
    let (dxi, deta) = map.newton(0.5, 0.5)?;
    let (xi, eta) = (0.5 - dxi, 0.5 - deta);
    if !(xi.is_finite() && eta.is_finite()) {
        return None;
    }
    if !((-0.5..=1.5).contains(&xi) && (-0.5..=1.5).contains(&eta)) {
        return Some((xi, eta, bilinear_weights(xi, eta)));
    }
    if let Some((xi, eta)) = inverse_bilinear(q, &map, (xi, eta)) {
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
    // Marker row j is fixed-node storage row cy + j, columns from cx (the
    // rows cut off before the split: rayon's `skip` would allocate a task).
    let result = cache
        .par_chunks_mut(ax.count)
        .zip(next[cy * nxn..].par_chunks_mut(nxn))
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

/// Smallest corner sine, longest edge and smallest corner area over all
/// quadrilaterals, measured in the fixed grid's cell coordinates (x in units
/// of Δx, y of Δy), where every undeformed cell is the unit square: so the
/// measures are the deformation since the last reset whatever the cells'
/// aspect ratio (an edge of 1, a sine of 1, an area of 1 at a reset); a
/// fold gives a sine ≤ 0.
///
/// Each quadrilateral's edges are the bottom and top edges of its row and
/// the sides it shares with its neighbours: a row computes one side per
/// quadrilateral (the last one's right side is the next one's left) and
/// its bottom and top edges, with the values of the quadrilateral's own
/// corner differences (a reversed edge is the exact negation; only a zero
/// difference can change its sign, which no comparison sees). In cell
/// coordinates an undeformed cell's area is 1, so the corner area is the
/// cross product itself.
fn distortion(m: &Markers) -> (f64, f64, f64) {
    let (ax, ay) = (m.ax, m.ay);
    // Edges in cells are about one, so the plain square root below neither
    // overflows nor underflows, whatever the units.
    let (sx, sy) = (1.0 / ax.d, 1.0 / ay.d);
    // The edge from p to n, in cells, and its length.
    let edge = |p: (f64, f64), n: (f64, f64)| {
        let e = ((n.0 - p.0) * sx, (n.1 - p.1) * sy);
        (e, (e.0 * e.0 + e.1 * e.1).sqrt())
    };
    let neg = |((x, y), l): ((f64, f64), f64)| ((-x, -y), l);
    let (smin, lmax, cmin) = (0..ay.quads() as i64)
        .into_par_iter()
        .map(|b| {
            let (mut smin, mut lmax, mut cmin) = (1.0f64, 0.0f64, f64::INFINITY);
            // The row's two marker rows, resolved once; column a's two
            // markers as the quadrilaterals see them.
            let (r0, r1) = (ay.resolve(b), ay.resolve(b + 1));
            let at = |a: i64| {
                let c = ax.resolve(a);
                (m.marker(c, r0).1, m.marker(c, r1).1)
            };
            let (mut p0, mut p1) = at(0);
            let mut left = edge(p0, p1);
            for a in 0..ax.quads() as i64 {
                let (n0, n1) = at(a + 1);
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
                    let sine = if l1 * l2 > 0.0 {
                        cross / (l1 * l2)
                    } else {
                        -1.0
                    };
                    // Plain comparisons (one `minsd` each, where `min`
                    // adds NaN handling): a NaN loses, as with `min`; a
                    // tie keeps the first, which only a zero's sign could
                    // tell, and no test reads a zero's sign.
                    if sine < smin {
                        smin = sine;
                    }
                    if l1 > lmax {
                        lmax = l1;
                    }
                    if cross < cmin {
                        cmin = cross;
                    }
                }
                (p0, p1, left) = (n0, n1, right);
            }
            (smin, lmax, cmin)
        })
        .reduce(
            || (1.0, 0.0, f64::INFINITY),
            |a, b| (a.0.min(b.0), a.1.max(b.1), a.2.min(b.2)),
        );
    (smin, lmax, cmin)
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
        self.markers.place_at_nodes(|x, y| {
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
        field_setup::publish_potential(grid, &self.abar, self.mean, state);
        Ok(())
    }

    fn advance(
        &mut self,
        ctx: &MagneticContext,
        _particles: &mut Particles,
        _state: &GridState,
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
        ctx.transfers
            .gather(grid, Stagger::Node, (wx, wy), &ctx.drift, &mut [vx, vy]);
        let dt = ctx.dt;
        m.x.par_iter_mut().zip(&*vx).for_each(|(x, v)| *x += dt * v);
        m.y.par_iter_mut().zip(&*vy).for_each(|(y, v)| *y += dt * v);
        self.steps_since_remap += 1;
        let (sine, stretch, area) = distortion(m);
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
        let (s, l, a) = distortion(&m);
        assert!((s - 1.0).abs() < 1e-12 && (l - 1.0).abs() < 1e-12 && (a - 1.0).abs() < 1e-12);
        // Shear x += 3y: corner sine 1/√10.
        for k in 0..m.x.len() {
            m.x[k] += 3.0 * m.y[k];
        }
        let (s, _, _) = distortion(&m);
        assert!((s - 1.0 / 10f64.sqrt()).abs() < 1e-9, "{s}");
        m.x[9] += 2.0 * grid.x.d; // folds its quadrilaterals
        assert!(distortion(&m).0 <= 0.0);
        // Undeformed cells of any aspect ratio measure as the unit square:
        // cells 4 Δx tall (Brio–Wu's strip at 1024 × 4) and 256 Δy wide; a
        // stretch along y is in units of Δy.
        for (nx, ny, height) in [(64, 4, 0.25), (4, 64, 1.0 / 16.0)] {
            let grid = Grid::new(
                Axis::new(nx, 0.0, 1.0, Boundary::Wall, Boundary::Wall),
                Axis::new(ny, 0.0, height, Boundary::Wall, Boundary::Wall),
            );
            let mut m = Markers::at_nodes(&grid, |_, _| 0.0);
            let (s, l, a) = distortion(&m);
            assert!((s - 1.0).abs() < 1e-12 && (l - 1.0).abs() < 1e-12 && (a - 1.0).abs() < 1e-12);
            for k in 0..m.y.len() {
                m.y[k] *= 3.0;
            }
            let (s, l, a) = distortion(&m);
            assert!((s - 1.0).abs() < 1e-12 && (l - 3.0).abs() < 1e-12 && (a - 3.0).abs() < 1e-12);
        }
        // The measures are in cells: the same in any units, even where the
        // squared lengths would underflow or overflow.
        for scale in [1e-200, 1e200] {
            let grid = Grid::new(
                Axis::new(8, 0.0, scale, Boundary::Wall, Boundary::Wall),
                Axis::new(8, 0.0, scale, Boundary::Wall, Boundary::Wall),
            );
            let m = Markers::at_nodes(&grid, |_, _| 0.0);
            let (s, l, a) = distortion(&m);
            assert!((s - 1.0).abs() < 1e-12 && (l - 1.0).abs() < 1e-12 && (a - 1.0).abs() < 1e-12);
        }
    }

    /// Bilinear map of a quadrilateral at `(ξ, η)`.
    #[inline]
    fn bilinear(q: &Quad, xi: f64, eta: f64, f: impl Fn(&(f64, f64, f64)) -> f64) -> f64 {
        let w = bilinear_weights(xi, eta);
        w[0] * f(&q[0]) + w[1] * f(&q[1]) + w[2] * f(&q[2]) + w[3] * f(&q[3])
    }

    /// Newton's inverse finds a known `(ξ, η)` to round-off in cell
    /// units, whatever the cell size and the distance from the origin.
    ///
    /// The quadrilaterals span what the default remap lets through: a
    /// square of side `d` at up to 3 from the origin, stretched along x
    /// (up to the remap's 4 cells), sheared and jittered, kept when their
    /// corner sines are at least 0.2, their edges at most 4 cells and their
    /// corner areas at least 0.1 of a cell. Corners, `(ξ, η)` and so the
    /// target are multiples of `d / 1024` and `1 / 64`, so the target is
    /// exact: the error is the inverse's own. It must stay within 8 `ε`
    /// times the inverse Jacobian in cells, plus the rounding of `(ξ, η)`
    /// themselves. Evaluating the map from the coordinates rather than from
    /// corner 0 would miss by `ε |x| / d`, 24 thousand times that on the
    /// finest cells. Outside the quadrilateral the map may have a second
    /// root, which Newton may find: there the answer must be a root. One
    /// more call from the answer stays put.
    #[test]
    fn newton_finds_the_inverse_to_round_off() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let (mut cases, mut stretched) = (0, 0);
        for k in [1, 6, 8, 10, 13] {
            let d = 0.5f64.powi(k);
            let mut kept = 0;
            while kept < 3000 {
                let x0 = (rng.gen_range(-3.0..3.0) / d).round() * d;
                let y0 = (rng.gen_range(-3.0..3.0) / d).round() * d;
                let unit = d / 1024.0;
                let mut jitter = |r: i64| rng.gen_range(-r..=r) as f64 * unit;
                let (sx, shear) = (jitter(2560) + 2.25 * d, jitter(512));
                let mut corner = |i: f64, j: f64| {
                    (
                        x0 + i * sx + j * shear + jitter(358),
                        y0 + j * d + jitter(358),
                        0.0,
                    )
                };
                let q: Quad = [
                    corner(0.0, 0.0),
                    corner(1.0, 0.0),
                    corner(1.0, 1.0),
                    corner(0.0, 1.0),
                ];
                // The default remap's limits, corner by corner.
                let ok = (0..4).all(|c| {
                    let (p, n, l) = (q[c], q[(c + 1) % 4], q[(c + 3) % 4]);
                    let (a, b) = ((n.0 - p.0, n.1 - p.1), (l.0 - p.0, l.1 - p.1));
                    let cross = a.0 * b.1 - a.1 * b.0;
                    let (la, lb) = (a.0.hypot(a.1), b.0.hypot(b.1));
                    cross >= 0.2 * la * lb && la <= 4.0 * d && cross >= 0.1 * d * d
                });
                if !ok {
                    continue;
                }
                kept += 1;
                stretched += usize::from((q[1].0 - q[0].0).abs() > 3.0 * d);
                let want = (
                    rng.gen_range(-19..=83) as f64 / 64.0,
                    rng.gen_range(-19..=83) as f64 / 64.0,
                );
                let tx = bilinear(&q, want.0, want.1, |c| c.0);
                let ty = bilinear(&q, want.0, want.1, |c| c.1);
                let map = Bilinear::new(&q, tx, ty);
                // The inverse Jacobian's size in cells, at the root.
                let ((xa, ya), (xb, yb)) = map.jacobian(want.0, want.1);
                let stretch =
                    d * (xa.abs() + ya.abs() + xb.abs() + yb.abs()) / (xa * yb - xb * ya).abs();
                let floor = f64::EPSILON * (stretch + want.0.abs() + want.1.abs());
                let inside = (0.0..=1.0).contains(&want.0) && (0.0..=1.0).contains(&want.1);
                for start in [
                    (0.5, 0.5),
                    (rng.gen_range(0.0..1.0), rng.gen_range(0.0..1.0)),
                ] {
                    let got = inverse_bilinear(&q, &map, start)
                        .unwrap_or_else(|| panic!("{q:?} ({tx}, {ty}) from {start:?}"));
                    let case = format!("{q:?} ({tx}, {ty}) from {start:?}: {got:?}");
                    let err = (got.0 - want.0).abs() + (got.1 - want.1).abs();
                    if inside {
                        assert!(
                            err <= 8.0 * floor,
                            "{case} against {want:?}: {err:e}, floor {floor:e}"
                        );
                    } else if err > 8.0 * floor {
                        // The other root: its residual is round-off of the
                        // corners' size by the weights' absolute sum.
                        let rx = bilinear(&q, got.0, got.1, |c| c.0) - tx;
                        let ry = bilinear(&q, got.0, got.1, |c| c.1) - ty;
                        let size = q.iter().fold(0.0f64, |s, c| s.max(c.0.abs() + c.1.abs()));
                        let weights = ((1.0 - got.0).abs() + got.0.abs())
                            * ((1.0 - got.1).abs() + got.1.abs());
                        let residual = rx.abs() + ry.abs();
                        assert!(
                            residual <= 8.0 * f64::EPSILON * size * weights,
                            "{case}: residual {residual:e}"
                        );
                    }
                    let again = inverse_bilinear(&q, &map, got).expect("converged");
                    let moved = (again.0 - got.0).abs() + (again.1 - got.1).abs();
                    assert!(moved <= 8.0 * floor, "{case}: moved {moved:e}");
                    cases += 1;
                }
            }
        }
        // The stretched quadrilaterals (the large twists) were met.
        assert!(stretched > cases / 20, "{stretched} of {cases} stretched");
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
                let (got, want) = (distortion(&m), distortion_per_quad(&m));
                assert_eq!(got, want, "{bx:?} {by:?} amplitude {amp}");
                if amp == 0.9 {
                    assert!(got.0 <= 0.0, "noise of 0.9 cells folds some quadrilateral");
                }
            }
        }
    }

    /// The distortion measures computed quadrilateral by quadrilateral, as
    /// the reference: four edges and four quotients per quadrilateral.
    fn distortion_per_quad(m: &Markers) -> (f64, f64, f64) {
        let (ax, ay) = (m.ax, m.ay);
        let (sx, sy) = (1.0 / ax.d, 1.0 / ay.d);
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
                        ((n.0 - p.0) * sx, (n.1 - p.1) * sy)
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
                        amin = amin.min(cross);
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
