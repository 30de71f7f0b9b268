//! Problems: initial conditions of the test problems and scenes, each with
//! its exact or reference solution and its own error measures.

pub mod blast;
pub mod brio_wu;
pub mod field_loop;
pub mod kelvin_helmholtz;
pub mod linear_wave;
pub mod mhd_blast;
pub mod orszag_tang;
pub mod reference;
pub mod rotor;
pub mod shock_tube;
pub mod uniform_drift;

pub use blast::Blast;
pub use brio_wu::BrioWu;
pub use field_loop::FieldLoop;
pub use kelvin_helmholtz::KelvinHelmholtz;
pub use linear_wave::LinearWave;
pub use mhd_blast::MhdBlast;
pub use orszag_tang::OrszagTang;
pub use rotor::Rotor;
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

/// Checks that every named value is finite and positive.
pub(crate) fn require_positive(values: &[(&str, f64)]) -> Result<(), crate::error::ScenarioError> {
    for &(f, v) in values {
        if !(v.is_finite() && v > 0.0) {
            return Err(crate::error::ScenarioError::invalid(
                f,
                format!("is {v}: must be positive"),
                "use a positive value",
            ));
        }
    }
    Ok(())
}

/// Checks that both axes are periodic.
pub(crate) fn require_periodic(grid: &Grid, why: &str) -> Result<(), crate::error::ScenarioError> {
    if grid.x.periodic() && grid.y.periodic() {
        Ok(())
    } else {
        Err(crate::error::ScenarioError::invalid(
            "boundaries",
            format!("are not periodic on every side; {why}"),
            "use periodic boundaries on all four sides",
        ))
    }
}

/// Mean over canonical cells of `|B − exact(cell)|`, both components summed.
pub(crate) fn field_l1(
    grid: &Grid,
    state: &GridState,
    exact: impl Fn(f64, f64) -> [f64; 2],
) -> f64 {
    let Some(b) = &state.magnetic else {
        return f64::NAN;
    };
    let mut sum = 0.0;
    for_each_cell(grid, |x, y, k| {
        let e = exact(x, y);
        sum += (b.x[k] - e[0]).abs() + (b.y[k] - e[1]).abs();
    });
    sum / grid.cells() as f64
}
