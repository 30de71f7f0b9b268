//! Makes a stored reference solution (`tests/reference/*.json`): runs a
//! scenario at high resolution, block-averages the final density to a
//! coarse grid and writes it with the command that made it.
//!
//! `cargo run --release --example make_reference -- SCENARIO OUT NX_STORED NY_STORED [--set k=v]...`
//!
//! The shipped references:
//! - `tests/reference/orszag_tang.json`: `-- scenarios/orszag_tang.json tests/reference/orszag_tang.json 64 64 --set grid.nx=512 --set grid.ny=512`

use anyhow::{bail, Context};
use flipmhd::cycle::Simulation;
use flipmhd::grid::Stagger;
use flipmhd::output::atomic::write_atomic;
use flipmhd::plugins::problem::reference::{block_average, OwnRun};
use flipmhd::scenario::Scenario;
use std::path::Path;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 4 {
        bail!("usage: make_reference SCENARIO OUT NX_STORED NY_STORED [--set key=value]...");
    }
    let (scenario, out) = (&args[0], &args[1]);
    let nx: usize = args[2].parse().context("NX_STORED")?;
    let ny: usize = args[3].parse().context("NY_STORED")?;
    let mut sets = Vec::new();
    let mut rest = args[4..].iter();
    while let Some(a) = rest.next() {
        if a != "--set" {
            bail!("unexpected argument {a}");
        }
        sets.push(rest.next().context("--set needs key=value")?.clone());
    }
    let loaded = Scenario::load(Path::new(scenario), &sets)?;
    let scn = &loaded.scenario;
    let started = std::time::Instant::now();
    let mut sim = Simulation::new(scn)?;
    sim.advance_to(scn.time.t_end)?;
    sim.refresh_grid()?;
    let g = &sim.grid;
    let mut rho = Vec::with_capacity(g.cells());
    for j in g.y.canonical(Stagger::Cell) {
        for i in g.x.canonical(Stagger::Cell) {
            rho.push(sim.state.rho[g.index(Stagger::Cell, i, j)]);
        }
    }
    let density = block_average(&rho, g.x.n, g.y.n, nx, ny)
        .context("the stored grid must divide the run's grid")?;
    let r = OwnRun {
        made_by: format!(
            "cargo run --release --example make_reference -- {} {} {} {} {} ({} x {} cells, {} steps, {:.0} s on {} thread(s) of the development machine, flipmhd {})",
            scenario,
            out,
            nx,
            ny,
            sets.iter().map(|s| format!("--set {s}")).collect::<Vec<_>>().join(" "),
            g.x.n,
            g.y.n,
            sim.step,
            started.elapsed().as_secs_f64(),
            rayon::current_num_threads(),
            env!("CARGO_PKG_VERSION")
        ),
        time: sim.time,
        nx,
        ny,
        domain: [g.x.lo, g.x.hi(), g.y.lo, g.y.hi()],
        density: density.iter().map(|v| (v * 1e8).round() / 1e8).collect(),
    };
    let text = serde_json::to_string(&r)?;
    write_atomic(Path::new(out), text.as_bytes())?;
    println!("{}", r.made_by);
    Ok(())
}
