//! The fixed Eulerian grid: geometry, the ghost-layer convention and boundary folding.
//!
//! Cells `i = 0..nx` have centres at `x0 + (i + ½)Δx`; nodes `i = 0..=nx` sit at
//! `x0 + iΔx`. Every field is stored with `GHOST` extra layers on each side, so a
//! kernel stencil never leaves the array. Storage index = logical index + `GHOST`.
//!
//! After particles deposit into a field, [`Grid::fold`] adds the ghost-layer
//! deposits back into the interior as the boundary dictates (periodic images,
//! or mirror images for walls and outflow), and [`Grid::fill`] writes the ghost
//! layers from the interior before a stencil reads them.

use crate::simd::KernelLanes;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The fewest rows a parallel task takes in [`Grid::fold`] and
/// [`Grid::fill`]'s row passes: each row's work is a few values at its
/// ends, so a task needs many rows to outweigh its scheduling.
const ROWS_PER_TASK: usize = 64;

/// Ghost layers on each side of every field (enough for the cubic B-spline).
pub const GHOST: usize = 2;

/// Boundary condition of one side of the domain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Boundary {
    /// Periodic with the opposite side (both sides must say so).
    Periodic,
    /// Reflecting wall: normal velocity zero, mirror images for deposits.
    Wall,
    /// Outflow: zero-gradient mirror images; particles that leave are removed.
    Outflow,
}

/// Which lattice of the staggered grid a field lives on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stagger {
    /// Cell centres (density, energy, pressure, magnetic field).
    Cell,
    /// Cell corners (velocity, node mass).
    Node,
}

/// One axis of the grid with its folding maps.
#[derive(Debug, Clone)]
pub struct Axis {
    /// Number of cells.
    pub n: usize,
    /// Lower coordinate.
    pub lo: f64,
    /// Cell width.
    pub d: f64,
    /// Boundary at the lower side.
    pub lower: Boundary,
    /// Boundary at the upper side.
    pub upper: Boundary,
    /// The storage indices that are not canonical, in increasing order, each
    /// with its canonical storage index and the sign of the normal
    /// component there.
    cell_map: Vec<(usize, usize, f64)>,
    node_map: Vec<(usize, usize, f64)>,
    /// Storage index -> fraction of a full node volume (½ on a non-periodic boundary node).
    node_weight: Vec<f64>,
}

impl Axis {
    /// Builds an axis; `n >= 2` and consistent periodicity are checked by the scenario.
    pub fn new(n: usize, lo: f64, hi: f64, lower: Boundary, upper: Boundary) -> Self {
        let d = (hi - lo) / n as f64;
        let g = GHOST as isize;
        let ni = n as isize;
        let periodic = lower == Boundary::Periodic;
        let mirror_sign = |b: Boundary| if b == Boundary::Wall { -1.0 } else { 1.0 };
        let cell_map = (0..n + 2 * GHOST)
            .map(|s| {
                let i = s as isize - g;
                let (c, sign) = if periodic {
                    (i.rem_euclid(ni), 1.0)
                } else if i < 0 {
                    (-1 - i, mirror_sign(lower))
                } else if i >= ni {
                    (2 * ni - 1 - i, mirror_sign(upper))
                } else {
                    (i, 1.0)
                };
                ((c + g) as usize, sign)
            })
            .enumerate()
            .filter_map(|(s, (t, sign))| (t != s).then_some((s, t, sign)))
            .collect();
        let node_map = (0..n + 1 + 2 * GHOST)
            .map(|s| {
                let i = s as isize - g;
                let (c, sign) = if periodic {
                    (i.rem_euclid(ni), 1.0)
                } else if i < 0 {
                    (-i, mirror_sign(lower))
                } else if i > ni {
                    (2 * ni - i, mirror_sign(upper))
                } else {
                    (i, 1.0)
                };
                ((c + g) as usize, sign)
            })
            .enumerate()
            .filter_map(|(s, (t, sign))| (t != s).then_some((s, t, sign)))
            .collect();
        let node_weight = (0..n + 1 + 2 * GHOST)
            .map(|s| {
                let i = s as isize - g;
                if !periodic && (i == 0 || i == ni) {
                    0.5
                } else {
                    1.0
                }
            })
            .collect();
        Axis {
            n,
            lo,
            d,
            lower,
            upper,
            cell_map,
            node_map,
            node_weight,
        }
    }

    /// Upper coordinate.
    pub fn hi(&self) -> f64 {
        self.lo + self.d * self.n as f64
    }

    /// Length of the domain along this axis.
    pub fn length(&self) -> f64 {
        self.d * self.n as f64
    }

    /// Whether the axis is periodic.
    pub fn periodic(&self) -> bool {
        self.lower == Boundary::Periodic
    }

    /// Storage length on the given lattice.
    pub fn len(&self, stagger: Stagger) -> usize {
        match stagger {
            Stagger::Cell => self.n + 2 * GHOST,
            Stagger::Node => self.n + 1 + 2 * GHOST,
        }
    }

    /// Always false: an axis has at least two cells.
    pub fn is_empty(&self) -> bool {
        false
    }

    fn map(&self, stagger: Stagger) -> &[(usize, usize, f64)] {
        match stagger {
            Stagger::Cell => &self.cell_map,
            Stagger::Node => &self.node_map,
        }
    }

    /// Storage range of canonical points: the ones that carry independent values.
    pub fn canonical(&self, stagger: Stagger) -> std::ops::Range<usize> {
        match (stagger, self.periodic()) {
            (Stagger::Cell, _) | (Stagger::Node, true) => GHOST..GHOST + self.n,
            (Stagger::Node, false) => GHOST..GHOST + self.n + 1,
        }
    }

    /// Grid coordinate (in storage units) of a position on the given
    /// lattice: of one position (`f64`) or of several at once.
    #[inline(always)]
    pub fn coord<V: KernelLanes>(&self, x: V, stagger: Stagger) -> V {
        let xi = (x - x.splat(self.lo)) / x.splat(self.d) + x.splat(GHOST as f64);
        match stagger {
            Stagger::Cell => xi - x.splat(0.5),
            Stagger::Node => xi,
        }
    }

    /// Physical coordinate of storage index `s`.
    pub fn position(&self, s: usize, stagger: Stagger) -> f64 {
        let i = s as f64 - GHOST as f64;
        match stagger {
            Stagger::Cell => self.lo + (i + 0.5) * self.d,
            Stagger::Node => self.lo + i * self.d,
        }
    }

    /// Whether storage node `s` lies on a wall (its normal velocity is zero).
    pub fn is_wall_node(&self, s: usize) -> bool {
        let i = s as isize - GHOST as isize;
        (i == 0 && self.lower == Boundary::Wall)
            || (i == self.n as isize && self.upper == Boundary::Wall)
    }

    /// Volume fraction of storage node `s` (½ on a non-periodic boundary).
    pub fn node_weight(&self, s: usize) -> f64 {
        self.node_weight[s]
    }

    /// The volume fractions of all storage nodes ([`Axis::node_weight`]).
    pub fn node_weights(&self) -> &[f64] {
        &self.node_weight
    }
}

/// The uniform 2D grid.
#[derive(Debug, Clone)]
pub struct Grid {
    /// The x axis.
    pub x: Axis,
    /// The y axis.
    pub y: Axis,
}

impl Grid {
    /// Builds the grid.
    pub fn new(x: Axis, y: Axis) -> Self {
        Grid { x, y }
    }

    /// Cell area `Δx Δy`.
    pub fn cell_area(&self) -> f64 {
        self.x.d * self.y.d
    }

    /// Number of interior cells.
    pub fn cells(&self) -> usize {
        self.x.n * self.y.n
    }

    /// Storage dimensions `(nx, ny)` of a lattice.
    pub fn dims(&self, stagger: Stagger) -> (usize, usize) {
        (self.x.len(stagger), self.y.len(stagger))
    }

    /// Storage length of a lattice.
    pub fn len(&self, stagger: Stagger) -> usize {
        let (a, b) = self.dims(stagger);
        a * b
    }

    /// Always false.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Flat storage index.
    #[inline(always)]
    pub fn index(&self, stagger: Stagger, i: usize, j: usize) -> usize {
        j * self.x.len(stagger) + i
    }

    /// A zeroed field on a lattice.
    pub fn field(&self, stagger: Stagger) -> Vec<f64> {
        vec![0.0; self.len(stagger)]
    }

    /// Adds ghost-layer deposits into their canonical points and clears the
    /// ghosts. `normal` names the vector component the field is (`Some(0)` for
    /// an x component, `Some(1)` for y, `None` for a scalar): walls flip that
    /// component of mirrored deposits.
    pub fn fold(&self, stagger: Stagger, f: &mut [f64], normal: Option<usize>) {
        let (nxs, nys) = self.dims(stagger);
        let mx = self.x.map(stagger);
        let my = self.y.map(stagger);
        let sx = normal == Some(0);
        let sy = normal == Some(1);
        // The rows are independent: in parallel, at least ROWS_PER_TASK to
        // a task (each touches only its two ends).
        f[..nys * nxs]
            .par_chunks_exact_mut(nxs)
            .with_min_len(ROWS_PER_TASK)
            .for_each(|row| {
                for &(s, t, sign) in mx {
                    let v = row[s];
                    row[t] += if sx { sign * v } else { v };
                    row[s] = 0.0;
                }
            });
        for &(s, t, sign) in my {
            for i in 0..nxs {
                let v = f[s * nxs + i];
                f[t * nxs + i] += if sy { sign * v } else { v };
                f[s * nxs + i] = 0.0;
            }
        }
    }

    /// Writes every non-canonical point from its canonical image (the inverse of
    /// [`Grid::fold`]'s mapping), with the same sign convention.
    pub fn fill(&self, stagger: Stagger, f: &mut [f64], normal: Option<usize>) {
        let (nxs, _) = self.dims(stagger);
        let mx = self.x.map(stagger);
        let my = self.y.map(stagger);
        let sx = normal == Some(0);
        let sy = normal == Some(1);
        f.par_chunks_exact_mut(nxs)
            .with_min_len(ROWS_PER_TASK)
            .for_each(|row| {
                for &(s, t, sign) in mx {
                    row[s] = if sx { sign * row[t] } else { row[t] };
                }
            });
        for &(s, t, sign) in my {
            let (src, dst) = if t < s {
                let (a, b) = f.split_at_mut(s * nxs);
                (&a[t * nxs..(t + 1) * nxs], &mut b[..nxs])
            } else {
                let (a, b) = f.split_at_mut(t * nxs);
                (&b[..nxs], &mut a[s * nxs..(s + 1) * nxs])
            };
            for (d, &v) in dst.iter_mut().zip(src) {
                *d = if sy { sign * v } else { v };
            }
        }
    }

    /// Sum over canonical points, weighted by the node volume fraction on the node lattice.
    pub fn canonical_sum(&self, stagger: Stagger, f: &[f64]) -> f64 {
        let mut total = 0.0;
        for j in self.y.canonical(stagger) {
            let wy = if stagger == Stagger::Node {
                self.y.node_weight(j)
            } else {
                1.0
            };
            let mut row = 0.0;
            for i in self.x.canonical(stagger) {
                let wx = if stagger == Stagger::Node {
                    self.x.node_weight(i)
                } else {
                    1.0
                };
                row += wx * f[self.index(stagger, i, j)];
            }
            total += wy * row;
        }
        total
    }

    /// Copies the canonical cells into a row-major `nx × ny` array (x fastest).
    pub fn interior(&self, f: &[f64]) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.cells());
        for j in self.y.canonical(Stagger::Cell) {
            for i in self.x.canonical(Stagger::Cell) {
                out.push(f[self.index(Stagger::Cell, i, j)]);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(bx: Boundary, by: Boundary) -> Grid {
        Grid::new(
            Axis::new(6, 0.0, 1.0, bx, bx),
            Axis::new(4, 0.0, 0.5, by, by),
        )
    }

    #[test]
    fn fold_conserves_scalar_totals() {
        for b in [Boundary::Periodic, Boundary::Wall, Boundary::Outflow] {
            let g = grid(b, Boundary::Periodic);
            for st in [Stagger::Cell, Stagger::Node] {
                let mut f: Vec<f64> = (0..g.len(st)).map(|k| 1.0 + (k % 7) as f64).collect();
                let total: f64 = f.iter().sum();
                g.fold(st, &mut f, None);
                let after: f64 = f.iter().sum();
                assert!((total - after).abs() < 1e-12 * total, "{b:?} {st:?}");
            }
        }
    }

    #[test]
    fn fill_then_fold_images_agree() {
        let g = grid(Boundary::Wall, Boundary::Periodic);
        let mut f = g.field(Stagger::Node);
        for j in 0..g.y.len(Stagger::Node) {
            for i in 0..g.x.len(Stagger::Node) {
                f[g.index(Stagger::Node, i, j)] = (i * 10 + j) as f64;
            }
        }
        g.fill(Stagger::Node, &mut f, Some(0));
        // Mirror of node 1 across the wall at node 0 carries the opposite normal component.
        let j = GHOST + 1;
        assert_eq!(
            f[g.index(Stagger::Node, GHOST - 1, j)],
            -f[g.index(Stagger::Node, GHOST + 1, j)]
        );
        // Periodic in y: node row ny is node row 0.
        let top = GHOST + g.y.n;
        assert_eq!(
            f[g.index(Stagger::Node, 3, top)],
            f[g.index(Stagger::Node, 3, GHOST)]
        );
    }

    #[test]
    fn canonical_node_weights_sum_to_domain_area() {
        for b in [Boundary::Periodic, Boundary::Wall] {
            let g = grid(b, b);
            let ones = vec![1.0; g.len(Stagger::Node)];
            let area = g.canonical_sum(Stagger::Node, &ones) * g.cell_area();
            assert!((area - 0.5).abs() < 1e-14, "{b:?}: {area}");
        }
    }
}
