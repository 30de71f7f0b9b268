//! What the problems share to check their parameters and measure their
//! errors against an exact or reference solution on the grid.

use crate::grid::{Grid, Stagger};
use crate::state::GridState;

/// Calls `f(x, y, k)` for every canonical cell: centre and storage index.
pub fn for_each_cell(grid: &Grid, mut f: impl FnMut(f64, f64, usize)) {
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
pub fn density_l1(grid: &Grid, state: &GridState, exact: impl Fn(f64, f64) -> f64) -> f64 {
    let mut sum = 0.0;
    for_each_cell(grid, |x, y, k| sum += (state.rho[k] - exact(x, y)).abs());
    sum / grid.cells() as f64
}

/// How far the density is from point symmetry about the box's centre:
/// `max |ρ(i, j) − ρ(n_x − 1 − i, n_y − 1 − j)|` over the cells, over the
/// mean density. A problem whose initial state is point-symmetric (scalars
/// even, velocity odd, B odd or, MHD being unchanged by B → −B, even)
/// keeps it exactly; the discrete scheme keeps it up to the round-off of
/// sums taken in another order.
pub fn density_point_symmetry(grid: &Grid, state: &GridState) -> f64 {
    let rho = grid.interior(&state.rho);
    let (nx, ny) = (grid.x.n, grid.y.n);
    let mean = rho.iter().sum::<f64>() / rho.len() as f64;
    let mut worst: f64 = 0.0;
    for j in 0..ny {
        for i in 0..nx {
            let d = rho[j * nx + i] - rho[(ny - 1 - j) * nx + (nx - 1 - i)];
            worst = worst.max(d.abs());
        }
    }
    worst / mean
}

/// Checks that every named value is finite and positive.
pub fn require_positive(values: &[(&str, f64)]) -> Result<(), crate::error::ScenarioError> {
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
pub fn require_periodic(grid: &Grid, why: &str) -> Result<(), crate::error::ScenarioError> {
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
pub fn field_l1(grid: &Grid, state: &GridState, exact: impl Fn(f64, f64) -> [f64; 2]) -> f64 {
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
