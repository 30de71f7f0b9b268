//! The discrete magnetic operators every magnetic strategy shares, so that
//! the field the grid solver sees and the `∇·B` the run measures mean the
//! same thing whatever the strategy.
//!
//! `A_z` lives on nodes, `B` in cells. With `hx = 1/(2Δx)`, `hy = 1/(2Δy)`:
//! - [`curl`]: `B_x = ∂_y A_z`, `B_y = −∂_x A_z` in cell `(i, j)` from its
//!   four corner nodes (the cell operator `D`);
//! - [`node_divergence`]: `(∇·B)_n` at node `n` from its four cells (the node
//!   operator `G`, the negative adjoint of `D`, the same pair the pressure
//!   force and work use);
//! - [`cell_gradient`]: `∇φ` in cells of a node field (the cell operator `D`).
//!
//! Each of `G_x D_y` and `G_y D_x` is a product of a difference along one
//! axis and an average along the other, and these commute, so
//! `node_divergence(curl(A)) = 0` identically (to round-off) for any `A`; and
//! `L = G·D` is the Laplacian whose solve makes a projected field exactly
//! solenoidal in the same sense.
//!
//! `∇·B` is measured on the nodes whose four cells are all inside the domain
//! (every node of a periodic axis; not the nodes on a wall or outflow side,
//! where half the stencil is a mirror image).

use crate::grid::{Grid, Stagger};
use crate::state::CellVector;

/// Cell field of `B = ∇ × (Ā ẑ) + B̄` from the node potential `a` (ghost
/// layers filled), with ghost cells filled periodically or by even mirror
/// images (both components): a uniform field across a wall or an outflow
/// side then exerts no force at the boundary nodes.
pub fn curl(grid: &Grid, a: &[f64], mean: [f64; 2], b: &mut CellVector) {
    // B = (D_y A, −D_x A) + B̄: the cell gradient, rotated.
    cell_gradient(grid, a, &mut b.y, &mut b.x);
    for (bx, by) in b.x.iter_mut().zip(b.y.iter_mut()) {
        *bx += mean[0];
        *by = mean[1] - *by;
    }
    fill_field(grid, b);
}

/// Fills the ghost cells of a cell field `B`: periodic images, or even
/// mirror images of both components at walls and outflow sides (a flipped
/// normal component would put a spurious along-wall stress `B_x B_y` on the
/// wall nodes).
pub fn fill_field(grid: &Grid, b: &mut CellVector) {
    grid.fill(Stagger::Cell, &mut b.x, None);
    grid.fill(Stagger::Cell, &mut b.y, None);
}

/// Node divergence `G·B` of a cell vector (ghost cells filled) at node `(i, j)` (storage indices).
#[inline(always)]
pub fn divergence_at(grid: &Grid, bx: &[f64], by: &[f64], i: usize, j: usize) -> f64 {
    let nxc = grid.x.len(Stagger::Cell);
    let (hx, hy) = (0.5 / grid.x.d, 0.5 / grid.y.d);
    let c11 = j * nxc + i;
    let (c01, c10) = (c11 - 1, c11 - nxc);
    let c00 = c10 - 1;
    hx * (bx[c11] + bx[c10] - bx[c01] - bx[c00]) + hy * (by[c11] + by[c01] - by[c10] - by[c00])
}

/// `G·B` on every canonical node into `out` (other entries zeroed).
pub fn node_divergence(grid: &Grid, bx: &[f64], by: &[f64], out: &mut [f64]) {
    out.iter_mut().for_each(|x| *x = 0.0);
    let nxn = grid.x.len(Stagger::Node);
    for j in grid.y.canonical(Stagger::Node) {
        for i in grid.x.canonical(Stagger::Node) {
            out[j * nxn + i] = divergence_at(grid, bx, by, i, j);
        }
    }
}

/// Cell gradient `Dφ` of a node field (ghost nodes filled) on the canonical
/// cells, ghost cells filled periodically or by mirror images.
pub fn cell_gradient(grid: &Grid, phi: &[f64], gx: &mut [f64], gy: &mut [f64]) {
    let nxc = grid.x.len(Stagger::Cell);
    let nxn = grid.x.len(Stagger::Node);
    let (hx, hy) = (0.5 / grid.x.d, 0.5 / grid.y.d);
    for j in grid.y.canonical(Stagger::Cell) {
        for i in grid.x.canonical(Stagger::Cell) {
            let n00 = j * nxn + i;
            let (n10, n01, n11) = (n00 + 1, n00 + nxn, n00 + nxn + 1);
            let k = j * nxc + i;
            gx[k] = hx * (phi[n10] + phi[n11] - phi[n00] - phi[n01]);
            gy[k] = hy * (phi[n01] + phi[n11] - phi[n00] - phi[n10]);
        }
    }
    grid.fill(Stagger::Cell, gx, Some(0));
    grid.fill(Stagger::Cell, gy, Some(1));
}

/// Whether node `(i, j)` (storage) has all four cells inside the domain.
#[inline]
pub fn is_measured_node(grid: &Grid, i: usize, j: usize) -> bool {
    let inner = |ax: &crate::grid::Axis, s: usize| {
        ax.periodic() || (s > crate::grid::GHOST && s < crate::grid::GHOST + ax.n)
    };
    inner(&grid.x, i) && inner(&grid.y, j)
}

/// `∇·B` of a grid field, relative to the field's size.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct DivergenceMeasure {
    /// `max_n |G·B| Δ / max_c |B|`, `Δ = min(Δx, Δy)`.
    pub max_rel: f64,
    /// `rms_n(G·B) Δ / rms_c |B|`.
    pub l2_rel: f64,
}

/// Measures `∇·B` on the measured nodes (see the module notes).
pub fn divergence_measure(grid: &Grid, b: &CellVector) -> DivergenceMeasure {
    let (mut dmax, mut dsum, mut count) = (0.0f64, 0.0, 0usize);
    for j in grid.y.canonical(Stagger::Node) {
        for i in grid.x.canonical(Stagger::Node) {
            if !is_measured_node(grid, i, j) {
                continue;
            }
            let d = divergence_at(grid, &b.x, &b.y, i, j);
            dmax = dmax.max(d.abs());
            dsum += d * d;
            count += 1;
        }
    }
    let (mut bmax, mut bsum) = (0.0f64, 0.0);
    for j in grid.y.canonical(Stagger::Cell) {
        for i in grid.x.canonical(Stagger::Cell) {
            let k = grid.index(Stagger::Cell, i, j);
            let b2 = b.x[k] * b.x[k] + b.y[k] * b.y[k];
            bmax = bmax.max(b2.sqrt());
            bsum += b2;
        }
    }
    if bmax == 0.0 || count == 0 {
        return DivergenceMeasure::default();
    }
    let l = grid.x.d.min(grid.y.d);
    let brms = (bsum / grid.cells() as f64).sqrt();
    DivergenceMeasure {
        max_rel: dmax * l / bmax,
        l2_rel: (dsum / count as f64).sqrt() * l / brms,
    }
}

/// Magnetic energy `Σ_c ΔV |B_c|²/2` over the canonical cells.
pub fn magnetic_energy(grid: &Grid, b: &CellVector) -> f64 {
    let mut e = 0.0;
    for j in grid.y.canonical(Stagger::Cell) {
        for i in grid.x.canonical(Stagger::Cell) {
            let k = grid.index(Stagger::Cell, i, j);
            e += b.x[k] * b.x[k] + b.y[k] * b.y[k];
        }
    }
    0.5 * e * grid.cell_area()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Axis, Boundary};

    fn grid(b: Boundary) -> Grid {
        Grid::new(
            Axis::new(9, -1.0, 1.0, b, b),
            Axis::new(6, 0.0, 0.7, Boundary::Periodic, Boundary::Periodic),
        )
    }

    /// `div(curl A) = 0` to round-off for an arbitrary node potential.
    #[test]
    fn divergence_of_curl_vanishes() {
        for bc in [Boundary::Periodic, Boundary::Wall, Boundary::Outflow] {
            let g = grid(bc);
            let mut a = g.field(Stagger::Node);
            for (k, v) in a.iter_mut().enumerate() {
                *v = ((k * 7919 % 101) as f64 * 0.37).sin() * 3.0;
            }
            g.fill(Stagger::Node, &mut a, None);
            let mut b = CellVector {
                x: g.field(Stagger::Cell),
                y: g.field(Stagger::Cell),
            };
            curl(&g, &a, [0.3, -0.2], &mut b);
            let m = divergence_measure(&g, &b);
            assert!(m.max_rel < 1e-14, "{bc:?}: {m:?}");
            assert!(m.l2_rel < 1e-14, "{bc:?}: {m:?}");
            // A random cell field is far from solenoidal: the measure sees it.
            for (k, v) in b.x.iter_mut().enumerate() {
                *v += ((k * 31 % 17) as f64).cos() * 0.1;
            }
            g.fill(Stagger::Cell, &mut b.x, Some(0));
            assert!(divergence_measure(&g, &b).max_rel > 1e-3);
        }
    }

    /// The curl of a linear potential is the uniform field it encodes, and
    /// the mean-field split `A = Ā + B̄_x y − B̄_y x` gives the same field.
    #[test]
    fn curl_of_linear_potential_is_uniform() {
        let g = grid(Boundary::Wall);
        let (bx, by) = (0.7, -1.3);
        let mut a = g.field(Stagger::Node);
        for j in 0..g.y.len(Stagger::Node) {
            for i in 0..g.x.len(Stagger::Node) {
                let (x, y) = (
                    g.x.position(i, Stagger::Node),
                    g.y.position(j, Stagger::Node),
                );
                a[g.index(Stagger::Node, i, j)] = bx * y - by * x;
            }
        }
        let mut b = CellVector {
            x: g.field(Stagger::Cell),
            y: g.field(Stagger::Cell),
        };
        curl(&g, &a, [0.0, 0.0], &mut b);
        for j in g.y.canonical(Stagger::Cell) {
            for i in g.x.canonical(Stagger::Cell) {
                let k = g.index(Stagger::Cell, i, j);
                assert!((b.x[k] - bx).abs() < 1e-13 && (b.y[k] - by).abs() < 1e-13);
            }
        }
        let zero = g.field(Stagger::Node);
        let mut b2 = b.clone();
        curl(&g, &zero, [bx, by], &mut b2);
        let e = magnetic_energy(&g, &b2);
        let area = 2.0 * 0.7;
        assert!((e - 0.5 * (bx * bx + by * by) * area).abs() < 1e-12);
    }
}
