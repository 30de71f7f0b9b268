//! Wall time per phase of the cycle, and the one helper that measures it.

use std::time::Instant;

/// Seconds spent in each phase of the cycle.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct PhaseTimes {
    /// Particles → grid, including the derivation of primitives.
    pub p2g: f64,
    /// Magnetic projection and advance.
    pub magnetic: f64,
    /// Time-step estimate and grid solve.
    pub grid_solve: f64,
    /// Grid → particles.
    pub g2p: f64,
    /// Volume update. For an update done piece by piece inside the grid →
    /// particle pass, its share of that pass's wall time (by the summed
    /// per-piece times).
    pub volume: f64,
    /// Particle push and boundaries. When the push runs inside the grid →
    /// particle pass, its share of that pass's wall time (as for `volume`)
    /// plus the removals after it.
    pub push: f64,
    /// Reordering the particles by cell (`particles.sort_every`), and
    /// splitting them (`particles.split`).
    pub sort: f64,
    /// What a run computes after each step outside the cycle: totals,
    /// minima, the problem's observation, the history row (filled by the
    /// run loop).
    pub diagnostics: f64,
    /// Writing the snapshots and history of the output times and the
    /// periodic checkpoints (filled by the run loop; the final writes of a
    /// run that stops or fails are not counted).
    pub output: f64,
}

/// A phase of [`PhaseTimes`] that the cycle times.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// [`PhaseTimes::p2g`].
    ParticlesToGrid,
    /// [`PhaseTimes::magnetic`].
    Magnetic,
    /// [`PhaseTimes::grid_solve`].
    GridSolve,
    /// [`PhaseTimes::g2p`].
    GridToParticles,
    /// [`PhaseTimes::volume`].
    Volume,
    /// [`PhaseTimes::push`].
    Push,
    /// [`PhaseTimes::sort`].
    Sort,
}

impl PhaseTimes {
    /// The phases in declaration order (for checkpoints).
    pub fn to_array(&self) -> [f64; 9] {
        [
            self.p2g,
            self.magnetic,
            self.grid_solve,
            self.g2p,
            self.volume,
            self.push,
            self.sort,
            self.diagnostics,
            self.output,
        ]
    }

    /// The inverse of [`to_array`](Self::to_array).
    pub fn from_array(t: &[f64; 9]) -> PhaseTimes {
        let [p2g, magnetic, grid_solve, g2p, volume, push, sort, diagnostics, output] = *t;
        PhaseTimes {
            p2g,
            magnetic,
            grid_solve,
            g2p,
            volume,
            push,
            sort,
            diagnostics,
            output,
        }
    }

    /// The seconds of `phase`.
    pub fn of_mut(&mut self, phase: Phase) -> &mut f64 {
        match phase {
            Phase::ParticlesToGrid => &mut self.p2g,
            Phase::Magnetic => &mut self.magnetic,
            Phase::GridSolve => &mut self.grid_solve,
            Phase::GridToParticles => &mut self.g2p,
            Phase::Volume => &mut self.volume,
            Phase::Push => &mut self.push,
            Phase::Sort => &mut self.sort,
        }
    }

    /// Adds the wall time since `start` to `phase`.
    pub fn add_since(&mut self, phase: Phase, start: Instant) {
        *self.of_mut(phase) += start.elapsed().as_secs_f64();
    }

    /// Shares the wall time of a pass that ran several phases piece by
    /// piece ([`PassClock`]) among them, in proportion to the time its
    /// pieces spent in each, summed over the threads: the rest of the
    /// pass's wall time (its serial set-up included) goes to `main`.
    pub fn add_pass(&mut self, main: Phase, start: Instant, clock: PassClock) {
        let wall = start.elapsed().as_secs_f64();
        let all = clock.all.into_inner() as f64;
        let share = |t: f64| if all > 0.0 { t / all } else { 0.0 };
        let mut rest = 1.0;
        for (phase, t) in clock.parts {
            let s = share(t.into_inner() as f64);
            *self.of_mut(phase) += wall * s;
            rest -= s;
        }
        *self.of_mut(main) += wall * rest;
    }
}

/// The per-piece times of a pass that runs several phases on each piece of
/// particles from many threads at once: nanoseconds in whole pieces, and
/// in each fused phase within them (see [`PhaseTimes::add_pass`]).
#[derive(Debug)]
pub struct PassClock {
    all: std::sync::atomic::AtomicU64,
    parts: [(Phase, std::sync::atomic::AtomicU64); 2],
}

impl PassClock {
    /// A clock for a pass whose pieces may also run `a` and `b`.
    pub fn new(a: Phase, b: Phase) -> PassClock {
        let zero = std::sync::atomic::AtomicU64::new;
        PassClock {
            all: zero(0),
            parts: [(a, zero(0)), (b, zero(0))],
        }
    }

    /// Runs one whole piece, timed.
    pub fn piece<R>(&self, f: impl FnOnce() -> R) -> R {
        Self::timed(&self.all, f)
    }

    /// Runs the part of a piece that belongs to `phase` (one of the two the
    /// clock was made with), timed.
    pub fn part<R>(&self, phase: Phase, f: impl FnOnce() -> R) -> R {
        let (_, t) = self
            .parts
            .iter()
            .find(|(p, _)| *p == phase)
            .expect("a phase the clock was made with");
        Self::timed(t, f)
    }

    fn timed<R>(t: &std::sync::atomic::AtomicU64, f: impl FnOnce() -> R) -> R {
        let start = Instant::now();
        let r = f();
        t.fetch_add(
            start.elapsed().as_nanos() as u64,
            std::sync::atomic::Ordering::Relaxed,
        );
        r
    }
}
