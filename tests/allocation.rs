//! No allocation inside the step (issue 6): once a run's reused buffers
//! have grown to the problem, a step allocates nothing, for every
//! magnetic strategy, volume update and order of the built-in B-spline
//! kernel. (Buffers still grow where the problem asks for more: a deposit
//! chunk's band of rows widens as its particles spread between sorts, and
//! keeps its largest size. Here one chunk covers the whole grid.)
//!
//! A counting global allocator sees every allocation of this test binary,
//! from every thread. The binary holds this one test, so nothing else runs
//! beside it. The steps run inside a rayon pool of their own, as `flipmhd
//! run` runs them: called from outside any pool, each parallel loop would
//! hand rayon's injector a job, and its queue allocates a block now and
//! then.

mod common;
use flipmhd::cycle::Simulation;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

/// The system allocator, counting allocations and reallocations.
struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: every call is passed on to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Relaxed);
        // SAFETY: the caller's contract is the system allocator's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Relaxed);
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Relaxed);
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made while `f` runs.
fn allocations(f: impl FnOnce()) -> u64 {
    let before = ALLOCATIONS.load(Relaxed);
    f();
    ALLOCATIONS.load(Relaxed) - before
}

/// Steps before counting: the buffers grow in the first two steps (the
/// particle sort's are sized when the simulation is built).
const WARM: usize = 2;
/// Steps counted: more than the default particle sort interval (10), so
/// the run's first sort falls inside; the forced remap interval below puts
/// the first remaps there too.
const COUNTED: usize = 16;
// The run's first sort (after step 10, the default interval) and its first
// remaps (every 4 steps, below) lie among the counted steps.
const _: () = assert!(WARM < 4 && WARM + COUNTED >= 16);

#[test]
fn a_warm_step_allocates_nothing() {
    // The counter sees an allocation (so a zero below means something).
    assert_eq!(
        allocations(|| drop(std::hint::black_box(Vec::<u8>::with_capacity(64)))),
        1
    );
    let small = ["grid.nx=32", "grid.ny=32"];
    // Each scene, with whether the moving grid remaps in the counted steps.
    let scenes: [(&str, &[&str]); 9] = [
        // Hydrodynamic, deformation gradient in the pieces, push there too.
        ("kelvin_helmholtz.json", &[]),
        (
            "kelvin_helmholtz.json",
            &["volume.type=trace_only", "kernel.order=3"],
        ),
        (
            "kelvin_helmholtz.json",
            &["volume.type=none", "kernel.order=1"],
        ),
        // Outflow sides, a one-dimensional tube.
        ("sod.json", &["grid.nx=64", "grid.ny=4"]),
        // Each magnetic strategy; the moving grid remapped every 4 steps.
        ("orszag_tang.json", &["magnetic.remap.every=4"]),
        ("orszag_tang.json", &["magnetic.type=projection_poisson"]),
        (
            "orszag_tang.json",
            &["magnetic.type=particle_vector_potential"],
        ),
        ("orszag_tang.json", &["magnetic.type=uncleaned"]),
        // Projection with the conjugate-gradient solve (outflow sides).
        ("rotor.json", &["magnetic.type=projection_poisson"]),
    ];
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("pool");
    for (file, sets) in scenes {
        let mut all: Vec<&str> = small.to_vec();
        all.extend_from_slice(sets);
        let loaded = common::load(file, &all);
        let t_end = loaded.scenario.time.t_end;
        let (counted, remaps, steps) = pool.install(|| {
            let mut sim = Simulation::new(&loaded.scenario).expect("builds");
            for _ in 0..WARM {
                sim.step(t_end).expect("step");
            }
            let remaps = |s: &Simulation| s.magnetic_counters().get("remaps").copied();
            let before = (remaps(&sim), sim.step);
            let counted = allocations(|| {
                for _ in 0..COUNTED {
                    sim.step(t_end).expect("step");
                }
            });
            (counted, [before.0, remaps(&sim)], sim.step - before.1)
        });
        assert_eq!(
            counted, 0,
            "{file} {all:?}: {counted} allocations in {COUNTED} warm steps"
        );
        // The counted steps ran, and the remaps asked for.
        assert_eq!(steps, COUNTED as u64, "{file} {all:?}");
        if sets.contains(&"magnetic.remap.every=4") {
            let [Some(a), Some(b)] = remaps else {
                panic!("{file}: the moving grid counts its remaps")
            };
            assert!(b >= a + 3.0, "{file}: remaps {a} → {b}");
        }
    }
}
