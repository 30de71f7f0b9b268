//! Problems: initial conditions of the test problems and scenes, each with
//! its exact or reference solution and its own error measures.

pub mod blast;
pub mod kelvin_helmholtz;
pub mod shock_tube;
pub mod uniform_drift;

pub use blast::Blast;
pub use kelvin_helmholtz::KelvinHelmholtz;
pub use shock_tube::ShockTube;
pub use uniform_drift::UniformDrift;

use crate::grid::{Grid, Stagger};
use crate::state::GridState;

/// Calls `f(x, y, k)` for every canonical cell: centre and storage index.
pub(crate) fn for_each_cell(grid: &Grid, mut f: impl FnMut(f64, f64, usize)) {
    for j in grid.y.canonical(Stagger::Cell) {
        let y = grid.y.position(j, Stagger::Cell);
        for i in grid.x.canonical(Stagger::Cell) {
            f(
                grid.x.position(i, Stagger::Cell),
                y,
                grid.index(Stagger::Cell, i, j),
            );
        }
    }
}

/// Mean of `|ρ_c − exact(cell)|` over the canonical cells.
pub(crate) fn density_l1(grid: &Grid, state: &GridState, exact: impl Fn(f64, f64) -> f64) -> f64 {
    let mut sum = 0.0;
    for_each_cell(grid, |x, y, k| sum += (state.rho[k] - exact(x, y)).abs());
    sum / grid.cells() as f64
}
