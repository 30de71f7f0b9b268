//! Sod density profile at t = 0.2 against the exact Riemann solution: fixed
//! volumes, and the deformation gradient with the seed paper's
//! volume-normalised pressure and with the energy pressure (where the volume
//! update only normalises the reported density). Writes `docs/sod_profile.png`.
//!
//! `cargo run --release --example figure_sod_profile [-- NX]` (default 256).

use flipmhd::cycle::Simulation;
use flipmhd::grid::Stagger;
use flipmhd::output::atomic::write_atomic;
use flipmhd::output::plot::{line_png, Series, SeriesStyle};
use flipmhd::plugins::problem::exact::riemann::{Primitive, RiemannProblem};
use flipmhd::scenario::Scenario;
use std::path::Path;

fn profile(n: usize, volume: &str, pressure: &str) -> anyhow::Result<(Vec<f64>, Vec<f64>)> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/sod.json");
    let sets = [
        format!("grid.nx={n}"),
        format!("volume.type={volume}"),
        format!("grid_solver.pressure={pressure}"),
    ];
    let loaded = Scenario::load(&path, &sets)?;
    let mut sim = Simulation::new(&loaded.scenario)?;
    let t_end = loaded.scenario.time.t_end;
    sim.advance_to(t_end)?;
    sim.refresh_grid()?;
    let g = &sim.grid;
    let rows = g.y.canonical(Stagger::Cell);
    let (mut x, mut rho) = (Vec::new(), Vec::new());
    for i in g.x.canonical(Stagger::Cell) {
        x.push(g.x.position(i, Stagger::Cell));
        let sum: f64 = rows
            .clone()
            .map(|j| sim.state.rho[g.index(Stagger::Cell, i, j)])
            .sum();
        rho.push(sum / rows.len() as f64);
    }
    Ok((x, rho))
}

fn main() -> anyhow::Result<()> {
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(256);
    let exact = RiemannProblem::new(
        Primitive {
            rho: 1.0,
            u: 0.0,
            p: 1.0,
        },
        Primitive {
            rho: 0.125,
            u: 0.0,
            p: 0.1,
        },
        1.4,
    )?;
    let xe: Vec<f64> = (0..2000).map(|k| k as f64 / 1999.0).collect();
    let re: Vec<f64> = xe
        .iter()
        .map(|x| exact.sample((x - 0.5) / 0.2).rho)
        .collect();
    let (x, dg) = profile(n, "deformation_gradient", "density")?;
    let (_, dge) = profile(n, "deformation_gradient", "energy")?;
    let (_, none) = profile(n, "none", "energy")?;
    let png = line_png(
        &format!("Sod, t = 0.2, {n} cells, 4 particles per cell"),
        "x",
        "density",
        &[
            Series {
                name: "exact",
                x: &xe,
                y: &re,
                style: SeriesStyle::Line,
            },
            Series {
                name: "deformation gradient, volume-normalised pressure (paper)",
                x: &x,
                y: &dg,
                style: SeriesStyle::Points,
            },
            Series {
                name: "deformation gradient, energy pressure (shipped)",
                x: &x,
                y: &dge,
                style: SeriesStyle::Points,
            },
            Series {
                name: "fixed volumes",
                x: &x,
                y: &none,
                style: SeriesStyle::Points,
            },
        ],
        false,
        false,
    )?;
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/sod_profile.png");
    write_atomic(&out, &png)?;
    eprintln!("wrote {}", out.display());
    Ok(())
}
