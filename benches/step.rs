//! Whole-step throughput: 256² cells, 4 particles per cell, quadratic
//! B-spline, deformation-gradient volume: the Kelvin–Helmholtz scene
//! (hydrodynamics) and the Orszag–Tang scene with each magnetic strategy;
//! the per-phase split printed once each. The `scaling` group steps the
//! hydrodynamic scene at 128² to 1024² cells with 4 and 9 particles per
//! cell (time per particle-step should not grow with the problem). Run with
//! `cargo bench --bench step` (`-- scaling` for that group alone).

// A bench has no public interface; `criterion_group!` writes a public
// function without a doc.
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use flipmhd::cycle::Simulation;
use flipmhd::scenario::Scenario;
use std::path::Path;

fn scene(n: usize, volume: &str) -> Simulation {
    scene_ppc(n, 4, volume)
}

fn scene_ppc(n: usize, ppc: usize, volume: &str) -> Simulation {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/kelvin_helmholtz.json");
    let sets = vec![
        format!("grid.nx={n}"),
        format!("grid.ny={n}"),
        format!("particles.per_cell={ppc}"),
        format!("volume.type={volume}"),
        "time.t_end=100".to_string(),
        "problem.fit_window=[0.4,0.8]".to_string(),
    ];
    let loaded = Scenario::load(&path, &sets).expect("scenario");
    Simulation::new(&loaded.scenario).expect("builds")
}

fn mhd_scene(n: usize, strategy: &str) -> Simulation {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/orszag_tang.json");
    let sets = vec![
        format!("grid.nx={n}"),
        format!("grid.ny={n}"),
        format!("magnetic={{\"type\": \"{strategy}\"}}"),
        "time.t_end=100".to_string(),
    ];
    let loaded = Scenario::load(&path, &sets).expect("scenario");
    Simulation::new(&loaded.scenario).expect("builds")
}

fn print_phases(label: &str, sim: &Simulation) {
    let p = sim.phases;
    if sim.step == 0 {
        return; // filtered out: nothing was stepped
    }
    let total = p.p2g + p.magnetic + p.grid_solve + p.g2p + p.volume + p.push + p.sort;
    eprintln!(
        "phases ({label}): p2g {:.1}%, magnetic {:.1}%, grid solve {:.1}%, g2p {:.1}%, volume {:.1}%, push {:.1}%, sort {:.1}%",
        100.0 * p.p2g / total,
        100.0 * p.magnetic / total,
        100.0 * p.grid_solve / total,
        100.0 * p.g2p / total,
        100.0 * p.volume / total,
        100.0 * p.push / total,
        100.0 * p.sort / total
    );
}

fn whole_step_mhd(c: &mut Criterion) {
    let mut group = c.benchmark_group("whole_step_mhd");
    group.sample_size(10);
    for strategy in [
        "vector_potential_moving_grid",
        "particle_vector_potential",
        "projection_poisson",
        "uncleaned",
    ] {
        let mut sim = mhd_scene(256, strategy);
        group.throughput(Throughput::Elements(sim.particles.len() as u64));
        group.bench_function(format!("orszag_tang_256x256_ppc4_{strategy}"), |b| {
            b.iter(|| sim.step(1e9).expect("step"))
        });
        print_phases(strategy, &sim);
    }
    group.finish();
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
        print_phases(volume, &sim);
    }
    group.finish();
}

fn scaling(c: &mut Criterion) {
    let mut group = c.benchmark_group("scaling");
    group.sample_size(10);
    for n in [128, 256, 512, 1024] {
        for ppc in [4, 9] {
            // Built inside the closure, so a filter that skips the group
            // never builds its scenes (up to 9.4 M particles).
            group.throughput(Throughput::Elements((n * n * ppc) as u64));
            group.bench_function(format!("{n}x{n}_ppc{ppc}"), |b| {
                let mut sim = scene_ppc(n, ppc, "deformation_gradient");
                b.iter(|| sim.step(1e9).expect("step"))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, whole_step, whole_step_mhd, scaling);
criterion_main!(benches);
