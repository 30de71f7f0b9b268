//! The performance table of `docs/performance.md`: time per particle-step,
//! split by phase of the cycle, for the hydrodynamic Kelvin–Helmholtz scene
//! (quadratic B-spline, deformation-gradient volume) and for Orszag–Tang with
//! each magnetic strategy, at several grid sizes, particles per cell and
//! thread counts.
//!
//! ```sh
//! cargo run --release --example scaling -- [--sizes 128,256,512,1024] [--ppc 4,9]
//!     [--threads 1,2] [--steps 10] [--rounds 1] [--scenes kh,ot_moving_grid,...]
//!     [--shuffle] [--sort-every N]
//! ```
//!
//! `--rounds N` measures every configuration N times, round by round (all
//! configurations once, then again), so that a change of this machine's
//! speed falls on all of them alike, and prints each cell as best / median
//! (the highest rate, the lowest times) once all rounds are done; with one
//! round each row is printed as it is measured. Each cell's best and
//! median are its own: a row's best phases may come from different rounds
//! and need not add up to its best total.
//!
//! `--shuffle` puts the particles in random order first (the order of a
//! well-mixed flow); `--sort-every` overrides `particles.sort_every`.
//!
//! Each configuration is built afresh, stepped twice to warm up, then stepped
//! `--steps` times (each step followed by the projection the next one
//! reuses, as in a run). The phases are the simulation's own timers; the
//! diagnostics a run computes after every step (totals, minima, the
//! problem's observation) are timed here separately. Prints a Markdown
//! table.

use flipmhd::cycle::{PhaseTimes, Simulation};
use flipmhd::diagnostics::{grid_minima, totals};
use flipmhd::scenario::Scenario;
use std::path::Path;
use std::rc::Rc;
use std::time::Instant;

struct Scene {
    name: &'static str,
    file: &'static str,
    sets: &'static [&'static str],
}

const SCENES: [Scene; 5] = [
    Scene {
        name: "kh",
        file: "kelvin_helmholtz.json",
        sets: &["problem.fit_window=[0,0.5]", "time.t_end=0.5"],
    },
    Scene {
        name: "ot_moving_grid",
        file: "orszag_tang.json",
        sets: &["magnetic.type=vector_potential_moving_grid"],
    },
    Scene {
        name: "ot_particle_potential",
        file: "orszag_tang.json",
        sets: &["magnetic.type=particle_vector_potential"],
    },
    Scene {
        name: "ot_projection",
        file: "orszag_tang.json",
        sets: &["magnetic.type=projection_poisson"],
    },
    Scene {
        name: "ot_uncleaned",
        file: "orszag_tang.json",
        sets: &["magnetic.type=uncleaned"],
    },
];

fn list<T: std::str::FromStr>(args: &[String], flag: &str, default: &str) -> Vec<T> {
    let v = args
        .iter()
        .position(|a| a == flag)
        .and_then(|k| args.get(k + 1))
        .map(String::as_str)
        .unwrap_or(default);
    v.split(',')
        .map(|s| {
            s.parse()
                .unwrap_or_else(|_| panic!("{flag}: cannot read `{s}`"))
        })
        .collect()
}

/// The cycle's phases (p2g, magnetic, grid solve, g2p, volume, push, sort)
/// between two readings.
fn sub(a: &PhaseTimes, b: &PhaseTimes) -> Vec<f64> {
    let (a, b) = (a.to_array(), b.to_array());
    (0..7).map(|k| a[k] - b[k]).collect()
}

/// One measurement: the scene built afresh in a pool of `threads`, warmed
/// up two steps, then `steps` steps timed. Returns the particle count and
/// the row's numbers: M particle-steps/s, ns per particle-step, the seven
/// phases and the diagnostics (ns per particle-step).
fn measure(loaded: &Scenario, threads: usize, steps: u64, shuffle: bool) -> (usize, Vec<f64>) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool");
    pool.install(|| {
        let mut sim = Simulation::new(loaded).expect("builds");
        if shuffle {
            // The particle order of a well-mixed flow: random.
            let np = sim.particles.len();
            let mut order: Vec<usize> = (0..np).collect();
            let mut s: u64 = 0x9e37_79b9_7f4a_7c15;
            for k in (1..np).rev() {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                order.swap(k, (s % (k as u64 + 1)) as usize);
            }
            let mut p = sim.particles.clone();
            p.permute(&order, &mut flipmhd::particles::ColumnBuf::new());
            sim.replace_particles(p);
            sim.refresh_grid().expect("projection");
        }
        let t_end = loaded.time.t_end;
        for _ in 0..2 {
            sim.step(t_end).expect("step");
            sim.refresh_grid().expect("projection");
        }
        let before = sim.phases;
        let np = sim.particles.len() as f64;
        let (mut wall, mut diag) = (0.0, 0.0);
        for _ in 0..steps {
            let t0 = Instant::now();
            sim.step(t_end).expect("step");
            sim.refresh_grid().expect("projection");
            wall += t0.elapsed().as_secs_f64();
            let t1 = Instant::now();
            std::hint::black_box((totals(&sim), grid_minima(&sim)));
            sim.observe();
            diag += t1.elapsed().as_secs_f64();
        }
        let phases = sub(&sim.phases, &before);
        let per = |s: f64| 1e9 * s / (np * steps as f64);
        let mut row = vec![np * steps as f64 / wall / 1e6, per(wall)];
        row.extend(phases.iter().map(|&p| per(p)));
        row.push(per(diag));
        (np as usize, row)
    })
}

/// A row's numbers as table cells: with one round the values; with
/// several the best and the median (the highest rate, the lowest times).
fn cells(rounds: &[Vec<f64>]) -> String {
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let m = v.len() / 2;
        if v.len() % 2 == 1 {
            v[m]
        } else {
            0.5 * (v[m - 1] + v[m])
        }
    };
    (0..rounds[0].len())
        .map(|k| {
            let v: Vec<f64> = rounds.iter().map(|r| r[k]).collect();
            let digits = if k == 0 { 2 } else { 1 };
            if v.len() == 1 {
                return format!("{:.digits$}", v[0]);
            }
            let best = if k == 0 {
                v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            } else {
                v.iter().copied().fold(f64::INFINITY, f64::min)
            };
            format!("{best:.digits$} / {:.digits$}", median(v))
        })
        .collect::<Vec<_>>()
        .join(" | ")
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let sizes: Vec<usize> = list(&args, "--sizes", "128,256,512,1024");
    let ppcs: Vec<usize> = list(&args, "--ppc", "4,9");
    let threads: Vec<usize> = list(&args, "--threads", "1,2");
    let steps: Vec<u64> = list(&args, "--steps", "10");
    let rounds: Vec<usize> = list(&args, "--rounds", "1");
    let scenes: Vec<String> = list(&args, "--scenes", "kh,ot_moving_grid");
    let (steps, rounds) = (steps[0], rounds[0]);
    assert!(rounds >= 1, "--rounds: at least 1");
    let shuffle = args.iter().any(|a| a == "--shuffle");
    let sort_every: Option<String> = args
        .iter()
        .position(|a| a == "--sort-every")
        .and_then(|k| args.get(k + 1).cloned());
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    // Every configuration: scene, cells, particles per cell, threads.
    let mut configs = Vec::new();
    for scene in SCENES.iter().filter(|s| scenes.iter().any(|n| n == s.name)) {
        for &n in &sizes {
            for &ppc in &ppcs {
                let mut sets: Vec<String> = scene.sets.iter().map(|s| s.to_string()).collect();
                sets.push(format!("grid.nx={n}"));
                sets.push(format!("grid.ny={n}"));
                sets.push(format!("particles.per_cell={ppc}"));
                if let Some(s) = &sort_every {
                    sets.push(format!("particles.sort_every={s}"));
                }
                let loaded = Scenario::load(&root.join(scene.file), &sets).expect("scenario");
                let scenario = Rc::new(loaded.scenario);
                for &t in &threads {
                    configs.push((scene.name, n, ppc, t, Rc::clone(&scenario)));
                }
            }
        }
    }
    println!(
        "| scene | cells | ppc | threads | particles | M particle-steps/s | ns/particle-step | p2g | magnetic | grid solve | g2p | volume | push | sort | diagnostics |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    type Config = (&'static str, usize, usize, usize, Rc<Scenario>);
    let line = |(name, n, ppc, t, _): &Config, np: usize, row: &[Vec<f64>]| {
        println!("| {name} | {n}² | {ppc} | {t} | {np} | {} |", cells(row));
    };
    // Round by round over all configurations, so that a change in the
    // machine's speed falls on every configuration alike.
    let mut results: Vec<(usize, Vec<Vec<f64>>)> = vec![(0, Vec::new()); configs.len()];
    for round in 0..rounds {
        for (c, r) in configs.iter().zip(&mut results) {
            let (np, row) = measure(&c.4, c.3, steps, shuffle);
            r.0 = np;
            r.1.push(row);
            if rounds == 1 {
                line(c, np, &r.1);
            }
        }
        if rounds > 1 {
            eprintln!("round {} of {rounds} done", round + 1);
        }
    }
    if rounds > 1 {
        for (c, (np, rows)) in configs.iter().zip(&results) {
            line(c, *np, rows);
        }
    }
}
