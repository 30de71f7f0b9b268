//! Direct solve of the periodic node Poisson problem by FFT (rustfft): the
//! symbol of `L = G·D` is
//! `−[4 sin²(θx/2) cos²(θy/2)/Δx² + 4 sin²(θy/2) cos²(θx/2)/Δy²]`, which
//! vanishes for the constant and (on even grids) the checkerboard mode; both
//! lie outside the range of `L` and are set to zero in `φ`.

use crate::error::ScenarioError;
use crate::grid::{Grid, Stagger};
use crate::plugins::poisson::laplacian::Laplacian;
use crate::plugins::poisson::{PoissonReport, PoissonRuntime, PoissonSolver};
use crate::register_plugin;
use rustfft::num_complex::Complex64;
use rustfft::FftPlanner;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::sync::Arc;

/// `{"type": "fft"}`: periodic boundaries on every side only.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fft {}

#[typetag::serde(name = "fft")]
impl PoissonSolver for Fft {
    fn build(&self, grid: &Grid) -> Result<Box<dyn PoissonRuntime>, ScenarioError> {
        if !(grid.x.periodic() && grid.y.periodic()) {
            return Err(ScenarioError::invalid(
                "magnetic.poisson",
                "is \"fft\", which solves only periodic problems, but the boundaries are not periodic on every side",
                "use {\"type\": \"cg\"} for wall and outflow boundaries",
            ));
        }
        let (nx, ny) = (grid.x.n, grid.y.n);
        let mut planner = FftPlanner::new();
        let mut symbol = vec![0.0; nx * ny];
        for b in 0..ny {
            let ty = 2.0 * PI * b as f64 / ny as f64;
            for a in 0..nx {
                let tx = 2.0 * PI * a as f64 / nx as f64;
                let (sx, cx) = ((0.5 * tx).sin().powi(2), (0.5 * tx).cos().powi(2));
                let (sy, cy) = ((0.5 * ty).sin().powi(2), (0.5 * ty).cos().powi(2));
                symbol[b * nx + a] =
                    -4.0 * (sx * cy / (grid.x.d * grid.x.d) + sy * cx / (grid.y.d * grid.y.d));
            }
        }
        let (fx, ix) = (planner.plan_fft_forward(nx), planner.plan_fft_inverse(nx));
        let (fy, iy) = (planner.plan_fft_forward(ny), planner.plan_fft_inverse(ny));
        let scratch = [&fx, &ix, &fy, &iy]
            .iter()
            .map(|p| p.get_inplace_scratch_len())
            .max()
            .unwrap_or(0);
        Ok(Box::new(FftRuntime {
            nx,
            ny,
            fx,
            ix,
            fy,
            iy,
            scratch: vec![Complex64::default(); scratch],
            symbol,
            buf: vec![Complex64::default(); nx * ny],
            col: vec![Complex64::default(); ny],
            lap: Laplacian::new(grid),
            check: grid.field(Stagger::Node),
        }))
    }
}

register_plugin!(
    Poisson,
    "fft",
    "direct FFT solve of the node Laplacian (rustfft); periodic boundaries only",
    r#"{"type": "fft"}"#
);

struct FftRuntime {
    nx: usize,
    ny: usize,
    fx: Arc<dyn rustfft::Fft<f64>>,
    ix: Arc<dyn rustfft::Fft<f64>>,
    fy: Arc<dyn rustfft::Fft<f64>>,
    iy: Arc<dyn rustfft::Fft<f64>>,
    /// The transforms' work space (so that a solve allocates nothing).
    scratch: Vec<Complex64>,
    symbol: Vec<f64>,
    buf: Vec<Complex64>,
    col: Vec<Complex64>,
    lap: Laplacian,
    check: Vec<f64>,
}

impl std::fmt::Debug for FftRuntime {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "FftRuntime({} × {})", self.nx, self.ny)
    }
}

impl FftRuntime {
    fn transform_columns(&mut self, inverse: bool) {
        let (nx, ny) = (self.nx, self.ny);
        let plan = if inverse { &self.iy } else { &self.fy };
        for a in 0..nx {
            for b in 0..ny {
                self.col[b] = self.buf[b * nx + a];
            }
            plan.process_with_scratch(&mut self.col, &mut self.scratch);
            for b in 0..ny {
                self.buf[b * nx + a] = self.col[b];
            }
        }
    }
}

impl PoissonRuntime for FftRuntime {
    fn solve(&mut self, grid: &Grid, rhs: &[f64], phi: &mut [f64], floor: f64) -> PoissonReport {
        let (nx, ny) = (self.nx, self.ny);
        let mut norm_f = 0.0;
        for b in 0..ny {
            for a in 0..nx {
                let v = rhs[grid.index(
                    Stagger::Node,
                    a + crate::grid::GHOST,
                    b + crate::grid::GHOST,
                )];
                norm_f += v * v;
                self.buf[b * nx + a] = Complex64::new(v, 0.0);
            }
        }
        for row in self.buf.chunks_exact_mut(nx) {
            self.fx.process_with_scratch(row, &mut self.scratch);
        }
        self.transform_columns(false);
        // Modes where the symbol vanishes (constant, checkerboard) are not in
        // the range of L; their φ is zero.
        let tiny = 1e-12 * self.symbol.iter().fold(0.0f64, |m, s| m.max(s.abs()));
        for (c, &s) in self.buf.iter_mut().zip(&self.symbol) {
            *c = if s.abs() > tiny {
                *c / s
            } else {
                Complex64::default()
            };
        }
        self.transform_columns(true);
        for row in self.buf.chunks_exact_mut(nx) {
            self.ix.process_with_scratch(row, &mut self.scratch);
        }
        let scale = 1.0 / (nx * ny) as f64;
        for b in 0..ny {
            for a in 0..nx {
                phi[grid.index(
                    Stagger::Node,
                    a + crate::grid::GHOST,
                    b + crate::grid::GHOST,
                )] = self.buf[b * nx + a].re * scale;
            }
        }
        grid.fill(Stagger::Node, phi, None);
        // The residual, measured: a direct solve reaches round-off.
        self.lap.apply(grid, phi, &mut self.check);
        let mut res = 0.0;
        for (a, b) in rhs.iter().zip(&self.check) {
            res += (a - b).powi(2);
        }
        let residual = if norm_f > 0.0 {
            (res / norm_f).sqrt()
        } else {
            0.0
        };
        PoissonReport {
            iterations: 1,
            residual,
            converged: residual < 1e-9 || res.sqrt() <= floor,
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

    #[test]
    fn recovers_the_discrete_solution_to_round_off() {
        for n in [16, 15] {
            let g = square(n, Boundary::Periodic);
            recovers_discrete_solution(Fft {}.build(&g).unwrap().as_mut(), &g, 1e-12);
        }
    }

    #[test]
    fn converges_at_second_order() {
        let e: Vec<f64> = [16, 32, 64]
            .iter()
            .map(|&n| {
                let g = square(n, Boundary::Periodic);
                manufactured_error(Fft {}.build(&g).unwrap().as_mut(), &g, 1e-9)
            })
            .collect();
        for w in e.windows(2) {
            let order = (w[0] / w[1]).log2();
            assert!((1.8..2.3).contains(&order), "errors {e:?}");
        }
    }

    #[test]
    fn refuses_walls() {
        let g = square(8, Boundary::Wall);
        let e = Fft {}.build(&g).unwrap_err().to_string();
        assert!(e.contains("cg"), "{e}");
    }
}

#[cfg(test)]
mod divergence_tests {
    use super::*;
    use crate::grid::Boundary;
    use crate::plugins::poisson::laplacian::tests::square;

    /// The right side of a projection, `G·B` of an arbitrary cell field, lies
    /// in the range of `L`: the solve reaches round-off.
    #[test]
    fn solves_the_divergence_of_any_field() {
        for n in [16, 64] {
            let g = square(n, Boundary::Periodic);
            let mut bx = g.field(Stagger::Cell);
            let mut by = g.field(Stagger::Cell);
            for k in 0..bx.len() {
                bx[k] = ((k * 7919 % 101) as f64 * 0.3).sin();
                by[k] = ((k * 104_729 % 97) as f64 * 0.7).cos();
            }
            g.fill(Stagger::Cell, &mut bx, Some(0));
            g.fill(Stagger::Cell, &mut by, Some(1));
            let mut f = g.field(Stagger::Node);
            crate::mhd::node_divergence(&g, &bx, &by, &mut f);
            let mut phi = g.field(Stagger::Node);
            let rep = Fft {}.build(&g).unwrap().solve(&g, &f, &mut phi, 0.0);
            assert!(rep.converged, "{n}: {rep:?}");
        }
    }
}
