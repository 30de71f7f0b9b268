//! The same scenario on 1 and on 2 threads gives bit-identical particles and summary errors.

mod common;
use flipmhd::cycle::Simulation;

fn evolve(threads: usize) -> Vec<Vec<u64>> {
    // 64² cells × 9 particles = 36 864 particles: several deposit chunks.
    let loaded = common::load(
        "kelvin_helmholtz.json",
        &[
            "grid.nx=64",
            "grid.ny=64",
            "particles.per_cell=9",
            "time.t_end=0.5",
            "problem.fit_window=[0.1,0.5]",
        ],
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut sim = Simulation::new(&loaded.scenario).unwrap();
        for _ in 0..25 {
            sim.step(1.0).unwrap();
        }
        let p = &sim.particles;
        let mut cols: Vec<Vec<u64>> = [&p.x, &p.y, &p.u, &p.v, &p.e]
            .iter()
            .map(|c| c.iter().map(|v| v.to_bits()).collect())
            .collect();
        for (_, c) in p.columns() {
            cols.push(c.iter().map(|v| v.to_bits()).collect());
        }
        cols.push(sim.state.rho.iter().map(|v| v.to_bits()).collect());
        cols
    })
}

#[test]
fn one_and_two_threads_agree_to_the_bit() {
    assert_eq!(evolve(1), evolve(2));
}

#[test]
fn summaries_agree_across_thread_counts() {
    let loaded = common::load("sod.json", &["grid.nx=128"]);
    let a = common::run_loaded(&loaded, Some(1));
    let b = common::run_loaded(&loaded, Some(2));
    assert_eq!(a.steps, b.steps);
    for (k, v) in &a.errors {
        assert_eq!(v.to_bits(), b.errors[k].to_bits(), "{k}");
    }
    assert_eq!(
        a.conservation.energy_rel.to_bits(),
        b.conservation.energy_rel.to_bits()
    );
}
