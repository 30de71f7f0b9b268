//! The node Laplacian `L = D G` the Poisson solvers invert, and the nodes
//! they solve for.

use crate::grid::{Grid, Stagger};
use crate::mhd::{cell_gradient, divergence_at, is_measured_node};

/// The operator `L`, with the scratch cell fields that applying it needs.
#[derive(Debug)]
pub struct Laplacian {
    gx: Vec<f64>,
    gy: Vec<f64>,
}

impl Laplacian {
    /// The operator on `grid` (its scratch fields sized for it).
    pub fn new(grid: &Grid) -> Self {
        Laplacian {
            gx: grid.field(Stagger::Cell),
            gy: grid.field(Stagger::Cell),
        }
    }

    /// `out = L φ` on the unknown nodes, 0 elsewhere; `phi` must have its
    /// ghosts filled and be zero on non-periodic boundary nodes.
    pub fn apply(&mut self, grid: &Grid, phi: &[f64], out: &mut [f64]) {
        cell_gradient(grid, phi, &mut self.gx, &mut self.gy);
        let nxn = grid.x.len(Stagger::Node);
        out.iter_mut().for_each(|x| *x = 0.0);
        for j in grid.y.canonical(Stagger::Node) {
            for i in grid.x.canonical(Stagger::Node) {
                if is_measured_node(grid, i, j) {
                    out[j * nxn + i] = divergence_at(grid, &self.gx, &self.gy, i, j);
                }
            }
        }
    }
}

/// Storage indices of the unknown nodes (the measured nodes), row by row.
pub fn unknowns(grid: &Grid) -> Vec<usize> {
    let nxn = grid.x.len(Stagger::Node);
    let mut v = Vec::new();
    for j in grid.y.canonical(Stagger::Node) {
        for i in grid.x.canonical(Stagger::Node) {
            if is_measured_node(grid, i, j) {
                v.push(j * nxn + i);
            }
        }
    }
    v
}

#[cfg(test)]
pub(crate) mod tests {
    use crate::grid::{Axis, Boundary, Grid, Stagger};
    use crate::plugins::poisson::PoissonRuntime;
    use std::f64::consts::PI;

    /// Max error of the discrete solution of `L φ = ∇²φ_exact` (the
    /// continuous Laplacian, sampled) against `φ_exact`, on an `n × n` grid of
    /// the unit square; `φ_exact` vanishes on the sides, so it suits both
    /// periodic and Dirichlet problems.
    pub(crate) fn manufactured_error(
        solver: &mut dyn PoissonRuntime,
        grid: &Grid,
        tol: f64,
    ) -> f64 {
        let exact = |x: f64, y: f64| (2.0 * PI * x).sin() * (PI * y).sin().powi(2);
        let lap = |x: f64, y: f64| {
            let sx = (2.0 * PI * x).sin();
            let s2 = (PI * y).sin().powi(2);
            let c2y = (2.0 * PI * y).cos();
            -4.0 * PI * PI * sx * s2 + sx * 2.0 * PI * PI * c2y
        };
        let mut f = grid.field(Stagger::Node);
        for j in grid.y.canonical(Stagger::Node) {
            for i in grid.x.canonical(Stagger::Node) {
                if crate::mhd::is_measured_node(grid, i, j) {
                    let (x, y) = (
                        grid.x.position(i, Stagger::Node),
                        grid.y.position(j, Stagger::Node),
                    );
                    f[grid.index(Stagger::Node, i, j)] = lap(x, y);
                }
            }
        }
        let mut phi = grid.field(Stagger::Node);
        let rep = solver.solve(grid, &f, &mut phi, 0.0);
        assert!(rep.converged && rep.residual <= tol, "{rep:?}");
        let mut err = 0.0f64;
        for j in grid.y.canonical(Stagger::Node) {
            for i in grid.x.canonical(Stagger::Node) {
                let (x, y) = (
                    grid.x.position(i, Stagger::Node),
                    grid.y.position(j, Stagger::Node),
                );
                err = err.max((phi[grid.index(Stagger::Node, i, j)] - exact(x, y)).abs());
            }
        }
        err
    }

    /// The discrete problem itself: a random `φ`, `f = Lφ`, solved back to
    /// the tolerance (up to the null space on a periodic grid, removed by
    /// comparing `Lφ`).
    pub(crate) fn recovers_discrete_solution(
        solver: &mut dyn PoissonRuntime,
        grid: &Grid,
        tol: f64,
    ) {
        let mut lap = super::Laplacian::new(grid);
        let mut phi0 = grid.field(Stagger::Node);
        for &k in &super::unknowns(grid) {
            phi0[k] = ((k * 7919 % 211) as f64 * 0.1).sin();
        }
        grid.fill(Stagger::Node, &mut phi0, None);
        let mut f = grid.field(Stagger::Node);
        lap.apply(grid, &phi0, &mut f);
        let mut phi = grid.field(Stagger::Node);
        let rep = solver.solve(grid, &f, &mut phi, 0.0);
        assert!(rep.converged, "{rep:?}");
        let mut lphi = grid.field(Stagger::Node);
        lap.apply(grid, &phi, &mut lphi);
        let norm = f.iter().map(|x| x * x).sum::<f64>().sqrt();
        let res = f
            .iter()
            .zip(&lphi)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt()
            / norm;
        assert!(res <= tol * 1.01, "residual {res} vs tolerance {tol}");
    }

    pub(crate) fn square(n: usize, b: Boundary) -> Grid {
        Grid::new(Axis::new(n, 0.0, 1.0, b, b), Axis::new(n, 0.0, 1.0, b, b))
    }
}
