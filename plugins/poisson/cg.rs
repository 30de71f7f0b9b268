//! Conjugate gradients on `−L` (symmetric positive semi-definite): any
//! boundaries, matrix-free, warm-started from the last solution.

use crate::error::ScenarioError;
use crate::grid::{Grid, Stagger};
use crate::plugins::poisson::laplacian::{unknowns, Laplacian};
use crate::plugins::poisson::{PoissonReport, PoissonRuntime, PoissonSolver};
use crate::register_plugin;
use serde::{Deserialize, Serialize};

/// `{"type": "cg", "tolerance": 1e-10, "max_iterations": 20000, "preconditioner": "ssor"}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConjugateGradient {
    /// `ssor` (default: symmetric Gauss–Seidel sweeps on the explicit
    /// nine-point stencil of `L`) or `none`.
    #[serde(default)]
    pub preconditioner: Preconditioner,
    /// Relative residual `‖f − Lφ‖₂ / ‖f‖₂` to reach.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Iterations before the solve is declared failed.
    #[serde(default = "default_max_iterations")]
    pub max_iterations: usize,
}

/// The preconditioner of the conjugate gradients.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preconditioner {
    /// Symmetric Gauss–Seidel (SSOR with ω = 1).
    #[default]
    Ssor,
    /// Plain conjugate gradients.
    None,
}

fn default_tolerance() -> f64 {
    1e-10
}

fn default_max_iterations() -> usize {
    20_000
}

fn check_tolerance(tol: f64) -> Result<(), ScenarioError> {
    if !(tol.is_finite() && tol > 0.0 && tol < 1.0) {
        return Err(ScenarioError::invalid(
            "magnetic.poisson.tolerance",
            format!("is {tol}: needs a relative residual between 0 and 1"),
            "use e.g. 1e-10",
        ));
    }
    Ok(())
}

#[typetag::serde(name = "cg")]
impl PoissonSolver for ConjugateGradient {
    fn build(&self, grid: &Grid) -> Result<Box<dyn PoissonRuntime>, ScenarioError> {
        check_tolerance(self.tolerance)?;
        if self.max_iterations == 0 {
            return Err(ScenarioError::invalid(
                "magnetic.poisson.max_iterations",
                "is 0",
                "use e.g. 20000",
            ));
        }
        let n = || grid.field(Stagger::Node);
        let unknowns = unknowns(grid);
        let stencil =
            (self.preconditioner == Preconditioner::Ssor).then(|| Stencil::new(grid, &unknowns));
        let mut unknown = vec![false; grid.len(Stagger::Node)];
        for &k in &unknowns {
            unknown[k] = true;
        }
        Ok(Box::new(CgRuntime {
            unknown,
            tolerance: self.tolerance,
            max_iterations: self.max_iterations,
            stencil,
            z: n(),
            unknowns,
            lap: Laplacian::new(grid),
            r: n(),
            p: n(),
            ap: n(),
        }))
    }
}

register_plugin!(
    Poisson,
    "cg",
    "conjugate gradients on the node Laplacian, any boundaries (φ = 0 on wall and outflow sides), warm-started",
    r#"{"type": "cg", "tolerance": 1e-10, "max_iterations": 20000, "preconditioner": "ssor"}"#
);

/// The explicit stencil of `A = −L` on the unknowns: `L = δx²μy²/Δx² +
/// δy²μx²/Δy²` (second differences along one axis times the (1, 2, 1)/4
/// average along the other), nine points, neighbours outside the unknowns
/// (the Dirichlet nodes) dropped.
#[derive(Debug)]
struct Stencil {
    diag: f64,
    /// Per unknown: (storage index of a neighbour unknown, coefficient), its
    /// neighbours in the order of the unknowns split at itself.
    lower: Vec<Vec<(usize, f64)>>,
    upper: Vec<Vec<(usize, f64)>>,
}

impl Stencil {
    fn new(grid: &Grid, unknowns: &[usize]) -> Self {
        let (ix2, iy2) = (1.0 / (grid.x.d * grid.x.d), 1.0 / (grid.y.d * grid.y.d));
        // Coefficients of L, then negated for A.
        let side_x = 0.5 * ix2 - 0.5 * iy2; // (i ± 1, j)
        let side_y = 0.5 * iy2 - 0.5 * ix2; // (i, j ± 1)
        let corner = 0.25 * (ix2 + iy2);
        let nxn = grid.x.len(Stagger::Node);
        let mut order = vec![usize::MAX; grid.len(Stagger::Node)];
        for (r, &k) in unknowns.iter().enumerate() {
            order[k] = r;
        }
        let step = |ax: &crate::grid::Axis, s: usize, d: isize| -> Option<usize> {
            let g = crate::grid::GHOST as isize;
            let i = s as isize - g + d;
            if ax.periodic() {
                Some((i.rem_euclid(ax.n as isize) + g) as usize)
            } else if i < 0 || i > ax.n as isize {
                None
            } else {
                Some((i + g) as usize)
            }
        };
        let (mut lower, mut upper) = (Vec::new(), Vec::new());
        for (r, &k) in unknowns.iter().enumerate() {
            let (i, j) = (k % nxn, k / nxn);
            let (mut lo, mut up) = (Vec::new(), Vec::new());
            for (dx, dy, c) in [
                (-1, 0, side_x),
                (1, 0, side_x),
                (0, -1, side_y),
                (0, 1, side_y),
                (-1, -1, corner),
                (1, -1, corner),
                (-1, 1, corner),
                (1, 1, corner),
            ] {
                if c == 0.0 {
                    continue;
                }
                let (Some(a), Some(b)) = (step(&grid.x, i, dx), step(&grid.y, j, dy)) else {
                    continue;
                };
                let q = b * nxn + a;
                let rq = order[q];
                if rq == usize::MAX || rq == r {
                    continue; // a Dirichlet node (φ = 0), or itself on a tiny periodic grid
                }
                if rq < r {
                    lo.push((q, -c));
                } else {
                    up.push((q, -c));
                }
            }
            lower.push(lo);
            upper.push(up);
        }
        Stencil {
            diag: ix2 + iy2,
            lower,
            upper,
        }
    }

    /// `z = M⁻¹ r`, `M = (D + L_A) D⁻¹ (D + U_A)`: a forward and a backward
    /// Gauss–Seidel sweep.
    fn apply(&self, unknowns: &[usize], r: &[f64], z: &mut [f64]) {
        for (row, &k) in unknowns.iter().enumerate() {
            let s: f64 = self.lower[row].iter().map(|&(q, c)| c * z[q]).sum();
            z[k] = (r[k] - s) / self.diag;
        }
        for (row, &k) in unknowns.iter().enumerate().rev() {
            let s: f64 = self.upper[row].iter().map(|&(q, c)| c * z[q]).sum();
            z[k] -= s / self.diag;
        }
    }
}

#[derive(Debug)]
struct CgRuntime {
    tolerance: f64,
    max_iterations: usize,
    unknowns: Vec<usize>,
    /// Per node storage point: whether it is one of `unknowns`.
    unknown: Vec<bool>,
    stencil: Option<Stencil>,
    z: Vec<f64>,
    lap: Laplacian,
    r: Vec<f64>,
    p: Vec<f64>,
    ap: Vec<f64>,
}

impl CgRuntime {
    fn dot(&self, a: &[f64], b: &[f64]) -> f64 {
        self.unknowns.iter().map(|&k| a[k] * b[k]).sum()
    }

    /// `z = M⁻¹ r` (`z = r` without a preconditioner).
    fn precondition(&mut self) {
        match &self.stencil {
            Some(st) => st.apply(&self.unknowns, &self.r, &mut self.z),
            None => {
                for &k in &self.unknowns {
                    self.z[k] = self.r[k];
                }
            }
        }
    }
}

impl PoissonRuntime for CgRuntime {
    fn solve(&mut self, grid: &Grid, rhs: &[f64], phi: &mut [f64], floor: f64) -> PoissonReport {
        // Zero outside the unknowns (the Dirichlet nodes), ghosts filled.
        assert_eq!(phi.len(), self.unknown.len(), "phi is a node field");
        for (x, &unknown) in phi.iter_mut().zip(&self.unknown) {
            if !unknown {
                *x = 0.0;
            }
        }
        grid.fill(Stagger::Node, phi, None);
        let norm_f = self.dot(rhs, rhs).sqrt();
        if norm_f <= floor {
            phi.iter_mut().for_each(|x| *x = 0.0);
            return PoissonReport {
                iterations: 0,
                residual: 0.0,
                converged: true,
            };
        }
        // Solve A φ = b with A = −L, b = −f: r = b − Aφ = Lφ − f.
        self.lap.apply(grid, phi, &mut self.r);
        for &k in &self.unknowns {
            self.r[k] -= rhs[k];
        }
        self.precondition();
        self.p.iter_mut().for_each(|x| *x = 0.0);
        for &k in &self.unknowns {
            self.p[k] = self.z[k];
        }
        let mut rr = self.dot(&self.r, &self.r);
        let mut rz = self.dot(&self.r, &self.z);
        let target = (self.tolerance * norm_f).max(floor).powi(2);
        let mut it = 0;
        while rr > target && it < self.max_iterations {
            grid.fill(Stagger::Node, &mut self.p, None);
            self.lap.apply(grid, &self.p, &mut self.ap);
            // A p = −L p.
            let pap = -self.dot(&self.p, &self.ap);
            if pap <= 0.0 {
                break; // the rest of r lies in the null space
            }
            let alpha = rz / pap;
            for &k in &self.unknowns {
                phi[k] += alpha * self.p[k];
                self.r[k] += alpha * self.ap[k]; // r −= α A p
            }
            rr = self.dot(&self.r, &self.r);
            self.precondition();
            let rz_new = self.dot(&self.r, &self.z);
            let beta = rz_new / rz;
            for &k in &self.unknowns {
                self.p[k] = self.z[k] + beta * self.p[k];
            }
            rz = rz_new;
            it += 1;
        }
        grid.fill(Stagger::Node, phi, None);
        // The true residual (the recursion drifts in round-off).
        self.lap.apply(grid, phi, &mut self.ap);
        let mut res = 0.0;
        for &k in &self.unknowns {
            res += (rhs[k] - self.ap[k]).powi(2);
        }
        let residual = res.sqrt() / norm_f;
        PoissonReport {
            iterations: it,
            residual,
            converged: residual <= self.tolerance * 1.01 || res.sqrt() <= floor * 1.01,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Boundary;
    use crate::plugins::poisson::laplacian::tests::{
        manufactured_error, recovers_discrete_solution, square,
    };
    use crate::plugins::poisson::PoissonSolver;

    fn solver(grid: &Grid, tol: f64) -> Box<dyn PoissonRuntime> {
        solver_with(grid, tol, Preconditioner::Ssor)
    }

    fn solver_with(
        grid: &Grid,
        tol: f64,
        preconditioner: Preconditioner,
    ) -> Box<dyn PoissonRuntime> {
        ConjugateGradient {
            preconditioner,
            tolerance: tol,
            max_iterations: 20_000,
        }
        .build(grid)
        .unwrap()
    }

    /// The stencil is the operator: SSOR-preconditioned and plain CG reach
    /// the same tolerance, the preconditioned one in at most 3/4 of the
    /// iterations.
    #[test]
    fn ssor_preconditioning_cuts_the_iterations() {
        for b in [Boundary::Periodic, Boundary::Wall] {
            let g = square(48, b);
            let mut f = g.field(Stagger::Node);
            for &k in &crate::plugins::poisson::laplacian::unknowns(&g) {
                f[k] = ((k * 7919 % 211) as f64 * 0.1).sin();
            }
            if b == Boundary::Periodic {
                // Project out the null space (constant, checkerboard) so f is in the range.
                let mut lap = crate::plugins::poisson::laplacian::Laplacian::new(&g);
                let mut phi0 = f.clone();
                g.fill(Stagger::Node, &mut phi0, None);
                lap.apply(&g, &phi0, &mut f);
            }
            let mut iters = Vec::new();
            for pc in [Preconditioner::Ssor, Preconditioner::None] {
                let mut phi = g.field(Stagger::Node);
                let rep = solver_with(&g, 1e-10, pc).solve(&g, &f, &mut phi, 0.0);
                assert!(rep.converged, "{b:?} {pc:?}: {rep:?}");
                iters.push(rep.iterations);
            }
            // Symmetric Gauss–Seidel (ω = 1) improves the condition number
            // by a constant factor: 42 iterations against 74 on the
            // periodic grid (`iters` here, `cargo test --release --lib
            // ssor_preconditioning_cuts_the_iterations`, 3f11e7c, 2026-12-14).
            assert!(
                4 * iters[0] < 3 * iters[1],
                "{b:?}: ssor {} vs plain {}",
                iters[0],
                iters[1]
            );
        }
    }

    #[test]
    fn recovers_the_discrete_solution_to_its_tolerance() {
        for b in [Boundary::Periodic, Boundary::Wall, Boundary::Outflow] {
            let g = square(24, b);
            recovers_discrete_solution(solver(&g, 1e-11).as_mut(), &g, 1e-11);
        }
    }

    /// Second order against the continuous solution, on walls (Dirichlet) and periodic.
    #[test]
    fn converges_at_second_order() {
        for b in [Boundary::Periodic, Boundary::Wall] {
            let e: Vec<f64> = [16, 32, 64]
                .iter()
                .map(|&n| {
                    let g = square(n, b);
                    manufactured_error(solver(&g, 1e-12).as_mut(), &g, 1e-12)
                })
                .collect();
            for w in e.windows(2) {
                let order = (w[0] / w[1]).log2();
                assert!((1.8..2.3).contains(&order), "{b:?}: errors {e:?}");
            }
        }
    }
}
