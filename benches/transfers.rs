//! Hot paths of the cycle: particle → grid deposit and grid → particle
//! gather (values and gradients), per kernel order, 256² cells × 4 particles
//! per cell on a jittered lattice. Run with `cargo bench --bench transfers`.

// A bench has no public interface; `criterion_group!` writes a public
// function without a doc.
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use flipmhd::grid::{Axis, Boundary, Grid, Stagger};
use flipmhd::plugins::kernel::BSpline;
use flipmhd::plugins::kernel::Kernel;
use flipmhd::transfer::{DepositWorkspace, Source};

fn lattice(n: usize) -> (Vec<f64>, Vec<f64>) {
    let (mut x, mut y) = (Vec::new(), Vec::new());
    let h = 1.0 / (2 * n) as f64;
    for j in 0..2 * n {
        for i in 0..2 * n {
            // A deterministic sub-spacing jitter.
            let jx = 0.1 * h * (((i * 7 + j * 13) % 17) as f64 / 17.0 - 0.5);
            let jy = 0.1 * h * (((i * 11 + j * 5) % 19) as f64 / 19.0 - 0.5);
            x.push((i as f64 + 0.5) * h + jx);
            y.push((j as f64 + 0.5) * h + jy);
        }
    }
    (x, y)
}

fn transfers(c: &mut Criterion) {
    let n = 256;
    let grid = Grid::new(
        Axis::new(n, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
        Axis::new(n, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
    );
    let (x, y) = lattice(n);
    let np = x.len();
    let m = vec![1.0; np];
    let u: Vec<f64> = x.iter().map(|v| v.sin()).collect();
    let mut group = c.benchmark_group("transfers");
    group.sample_size(20);
    group.throughput(Throughput::Elements(np as u64));
    for order in 1..=3 {
        let t = BSpline { order }.build().expect("kernel");
        let mut ws = DepositWorkspace::default();
        let (mut f0, mut f1, mut f2) = (
            grid.field(Stagger::Node),
            grid.field(Stagger::Node),
            grid.field(Stagger::Node),
        );
        group.bench_function(format!("deposit_3_fields_order{order}"), |b| {
            b.iter(|| {
                t.deposit(
                    &grid,
                    Stagger::Node,
                    (&x, &y),
                    &[
                        Source::plain(&m),
                        Source::scaled(&u, &m),
                        Source::scaled(&u, &m),
                    ],
                    &mut [&mut f0, &mut f1, &mut f2],
                    &mut ws,
                )
            })
        });
        let (mut a, mut bb, mut cc, mut d) =
            (vec![0.0; np], vec![0.0; np], vec![0.0; np], vec![0.0; np]);
        group.bench_function(format!("gather_4_fields_order{order}"), |b| {
            b.iter(|| {
                t.gather(
                    &grid,
                    Stagger::Node,
                    (&x, &y),
                    &[&f0, &f1, &f2, &f0],
                    &mut [&mut a, &mut bb, &mut cc, &mut d],
                )
            })
        });
        group.bench_function(format!("gradient_2_fields_order{order}"), |b| {
            b.iter(|| {
                t.gather_gradient(
                    &grid,
                    Stagger::Node,
                    (&x, &y),
                    &[&f0, &f1],
                    &mut [&mut a, &mut bb],
                    &mut [&mut cc, &mut d],
                )
            })
        });
    }
    group.finish();
}

criterion_group!(benches, transfers);
criterion_main!(benches);
