//! Conjugate gradients on `−L` (symmetric positive semi-definite): any
//! boundaries, matrix-free, warm-started from the last solution.

use super::{unknowns, Laplacian};
use crate::error::ScenarioError;
use crate::grid::{Grid, Stagger};
use crate::plugin::{PoissonReport, PoissonRuntime, PoissonSolver};
use crate::register_plugin;
use serde::{Deserialize, Serialize};

/// `{"type": "cg", "tolerance": 1e-10, "max_iterations": 20000}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConjugateGradient {
    /// Relative residual `‖f − Lφ‖₂ / ‖f‖₂` to reach.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Iterations before the solve is declared failed.
    #[serde(default = "default_max_iterations")]
    pub max_iterations: usize,
}

fn default_tolerance() -> f64 {
    1e-10
}

fn default_max_iterations() -> usize {
    20_000
}

pub(crate) fn check_tolerance(tol: f64) -> Result<(), ScenarioError> {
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
        Ok(Box::new(CgRuntime {
            tolerance: self.tolerance,
            max_iterations: self.max_iterations,
            unknowns: unknowns(grid),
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
    r#"{"type": "cg", "tolerance": 1e-10, "max_iterations": 20000}"#
);

#[derive(Debug)]
struct CgRuntime {
    tolerance: f64,
    max_iterations: usize,
    unknowns: Vec<usize>,
    lap: Laplacian,
    r: Vec<f64>,
    p: Vec<f64>,
    ap: Vec<f64>,
}

impl CgRuntime {
    fn dot(&self, a: &[f64], b: &[f64]) -> f64 {
        self.unknowns.iter().map(|&k| a[k] * b[k]).sum()
    }
}

impl PoissonRuntime for CgRuntime {
    fn solve(&mut self, grid: &Grid, rhs: &[f64], phi: &mut [f64], floor: f64) -> PoissonReport {
        // Zero outside the unknowns (the Dirichlet nodes), ghosts filled.
        let mut keep = vec![false; phi.len()];
        for &k in &self.unknowns {
            keep[k] = true;
        }
        for (k, x) in phi.iter_mut().enumerate() {
            if !keep[k] {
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
        self.p.iter_mut().for_each(|x| *x = 0.0);
        for &k in &self.unknowns {
            self.p[k] = self.r[k];
        }
        let mut rr = self.dot(&self.r, &self.r);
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
            let alpha = rr / pap;
            for &k in &self.unknowns {
                phi[k] += alpha * self.p[k];
                self.r[k] += alpha * self.ap[k]; // r −= α A p
            }
            let rr_new = self.dot(&self.r, &self.r);
            let beta = rr_new / rr;
            for &k in &self.unknowns {
                self.p[k] = self.r[k] + beta * self.p[k];
            }
            rr = rr_new;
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
    use crate::plugin::PoissonSolver;
    use crate::plugins::poisson::tests::{manufactured_error, recovers_discrete_solution, square};

    fn solver(grid: &Grid, tol: f64) -> Box<dyn PoissonRuntime> {
        ConjugateGradient {
            tolerance: tol,
            max_iterations: 20_000,
        }
        .build(grid)
        .unwrap()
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
