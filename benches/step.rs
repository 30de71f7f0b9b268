//! Whole-step throughput: 256² cells, 4 particles per cell, quadratic
//! B-spline, deformation-gradient volume (the Kelvin–Helmholtz scene), plus
//! the per-phase split printed once. Run with `cargo bench --bench step`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use flipmhd::scenario::Scenario;
use flipmhd::step::Simulation;
use std::path::Path;

fn scene(n: usize, volume: &str) -> Simulation {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/kelvin_helmholtz.json");
    let sets = vec![
        format!("grid.nx={n}"),
        format!("grid.ny={n}"),
        format!("volume.type={volume}"),
        "time.t_end=100".to_string(),
        "problem.fit_window=[0.4,0.8]".to_string(),
    ];
    let loaded = Scenario::load(&path, &sets).expect("scenario");
    Simulation::new(&loaded.scenario).expect("builds")
}

fn whole_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("whole_step");
    group.sample_size(20);
    for volume in ["deformation_gradient", "none"] {
        let mut sim = scene(256, volume);
        group.throughput(Throughput::Elements(sim.particles.len() as u64));
        group.bench_function(format!("256x256_ppc4_quadratic_{volume}"), |b| {
            b.iter(|| sim.step(1e9).expect("step"))
        });
        let p = sim.phases;
        let total = p.p2g + p.magnetic + p.grid_solve + p.g2p + p.volume + p.push;
        eprintln!(
            "phases ({volume}): p2g {:.1}%, grid solve {:.1}%, g2p {:.1}%, volume {:.1}%, push {:.1}%",
            100.0 * p.p2g / total,
            100.0 * p.grid_solve / total,
            100.0 * p.g2p / total,
            100.0 * p.volume / total,
            100.0 * p.push / total
        );
    }
    group.finish();
}

criterion_group!(benches, whole_step);
criterion_main!(benches);
