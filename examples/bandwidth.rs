//! Memory bandwidth of this machine per thread, as the step sees it: each
//! thread streams `y[i] = a x[i] + y[i]` over arrays of its own (two reads
//! and one write per element), for several array sizes, on 1 and 2 threads.
//!
//! `cargo run --release --example bandwidth -- [--mb 1.6,16,64,256] [--threads 1,2]`
//!
//! A step of the cycle reads and writes the particle columns; once they
//! outgrow the second-level cache, this rate bounds the passes that stream
//! them from memory (see docs/performance.md, "Memory bandwidth, and what a
//! second thread gains").

use std::time::Instant;

fn list(args: &[String], flag: &str, default: &str) -> Vec<f64> {
    let text = args
        .iter()
        .position(|a| a == flag)
        .and_then(|i| args.get(i + 1))
        .map_or(default, |s| s.as_str());
    text.split(',')
        .map(|s| {
            s.trim().parse().unwrap_or_else(|_| {
                eprintln!("error: {flag} takes a comma-separated list of numbers, got {text:?}");
                std::process::exit(2)
            })
        })
        .collect()
}

/// GB/s per thread of `threads` threads, each streaming over two arrays of
/// `len` values for about `values` values in all.
fn stream(threads: usize, len: usize, values: usize) -> f64 {
    let reps = (values / len).max(1);
    let barrier = std::sync::Barrier::new(threads);
    let rates: Vec<f64> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(|| {
                    let x: Vec<f64> = (0..len).map(|i| i as f64).collect();
                    let mut y = vec![0.0; len];
                    barrier.wait();
                    let t0 = Instant::now();
                    for _ in 0..reps {
                        for (y, x) in y.iter_mut().zip(&x) {
                            *y += 1.000_000_1 * x;
                        }
                        std::hint::black_box(&mut y);
                    }
                    24.0 * (len * reps) as f64 / t0.elapsed().as_secs_f64() / 1e9
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a stream thread"))
            .collect()
    });
    rates.iter().sum::<f64>() / threads as f64
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let sizes = list(&args, "--mb", "1.6,16,64,256");
    let threads = list(&args, "--threads", "1,2");
    println!("| MB per array pair and thread | threads | GB/s per thread | GB/s in all |");
    println!("|---|---|---|---|");
    for &mb in &sizes {
        let len = ((mb * 1e6 / 16.0) as usize).max(1);
        for &t in &threads {
            let t = (t as usize).max(1);
            let rate = stream(t, len, 400_000_000);
            println!("| {mb} | {t} | {rate:.1} | {:.1} |", rate * t as f64);
        }
    }
}
