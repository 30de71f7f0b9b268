//! The seed paper's figure 1: Kelvin–Helmholtz at t = 2.5 with and without
//! volume evolution, side by side. Writes `docs/kh_volume_evolution.png`.
//!
//! `cargo run --release --example figure_kh_volume [-- NX]` (default 128).

use flipmhd::cycle::Simulation;
use flipmhd::output::atomic::write_atomic;
use flipmhd::output::plot::field_panels_png;
use flipmhd::scenario::Scenario;
use std::path::Path;

fn density_at_end(n: usize, volume: &str) -> anyhow::Result<(Vec<f64>, f64)> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/kelvin_helmholtz.json");
    let sets = vec![
        format!("grid.nx={n}"),
        format!("grid.ny={n}"),
        format!("volume.type={volume}"),
    ];
    let loaded = Scenario::load(&path, &sets)?;
    let mut sim = Simulation::new(&loaded.scenario)?;
    let t_end = loaded.scenario.time.t_end;
    let start = std::time::Instant::now();
    sim.advance_to(t_end)?;
    sim.refresh_grid()?;
    Ok((
        sim.grid.interior(&sim.state.rho),
        start.elapsed().as_secs_f64(),
    ))
}

fn main() -> anyhow::Result<()> {
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(128);
    let (with, tw) = density_at_end(n, "deformation_gradient")?;
    let (without, to) = density_at_end(n, "none")?;
    eprintln!("{n}²: with volume evolution {tw:.1} s, without {to:.1} s");
    let png = field_panels_png(
        &format!("Kelvin-Helmholtz, t = 2.5, {n}x{n} cells, 4 particles per cell"),
        n,
        n,
        [0.0, 1.0, 0.0, 1.0],
        &[
            ("with volume evolution (deformation gradient)", &with),
            ("without (fixed volumes)", &without),
        ],
        "density",
        Some((0.9, 2.1)),
    )?;
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/kh_volume_evolution.png");
    write_atomic(&out, &png)?;
    eprintln!("wrote {}", out.display());
    Ok(())
}
