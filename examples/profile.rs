//! Prints the y-averaged grid profile (x, density, velocity, pressure, energy) of a scenario at its end time:
//! `cargo run --release --example profile -- scenarios/sod.json [--set k=v ...]`.
use flipmhd::grid::Stagger;
use flipmhd::scenario::Scenario;
use flipmhd::step::Simulation;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args
        .first()
        .ok_or_else(|| anyhow::anyhow!("usage: profile SCENARIO [--set k=v ...]"))?;
    let sets: Vec<String> = args[1..]
        .iter()
        .filter(|a| *a != "--set")
        .cloned()
        .collect();
    let loaded = Scenario::load(std::path::Path::new(path), &sets)?;
    let mut sim = Simulation::new(&loaded.scenario)?;
    let t_end = loaded.scenario.time.t_end;
    while t_end - sim.time > 1e-12 * t_end {
        if let Err(e) = sim.step(t_end) {
            eprintln!("{e}");
            break;
        }
    }
    sim.refresh_grid()?;
    let g = &sim.grid;
    let s = &sim.state;
    let cy = g.y.canonical(Stagger::Cell);
    let ny = cy.len() as f64;
    if let Ok(win) = std::env::var("PARTICLES") {
        let w: Vec<f64> = win.split(',').map(|v| v.parse().unwrap()).collect();
        let p = &sim.particles;
        let cols: Vec<_> = p.columns().collect();
        println!(
            "# particles: x y u e m {}",
            cols.iter().map(|c| c.0).collect::<Vec<_>>().join(" ")
        );
        for k in 0..p.len() {
            if p.x[k] > w[0] && p.x[k] < w[1] && p.y[k] < w[2] {
                print!(
                    "{:.5} {:.5} {:.5} {:.5} {:.5}",
                    p.x[k], p.y[k], p.u[k], p.e[k], p.m[k]
                );
                for c in &cols {
                    print!(" {:.4e}", c.1[k]);
                }
                println!();
            }
        }
        return Ok(());
    }
    println!("# x rho u p e");
    for i in g.x.canonical(Stagger::Cell) {
        let (mut r, mut u, mut p, mut e) = (0.0, 0.0, 0.0, 0.0);
        for j in cy.clone() {
            let k = g.index(Stagger::Cell, i, j);
            r += s.rho[k] / ny;
            p += s.p[k] / ny;
            e += s.e[k] / ny;
            let n = g.index(Stagger::Node, i, j);
            u += 0.5 * (s.node_u[n] + s.node_u[n + 1]) / ny;
        }
        println!(
            "{:.5} {:.5} {:.5} {:.5} {:.5}",
            g.x.position(i, Stagger::Cell),
            r,
            u,
            p,
            e
        );
    }
    Ok(())
}
