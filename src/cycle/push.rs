//! The push: particles move with the end-of-step node velocity
//! (`x_p += Δt u^L(x_p)`, not with their own), then the particle
//! boundaries wrap, reflect or remove them; what leaves through open sides
//! is booked.

use super::grid_to_particles::G2P_PIECE;
use super::timing::Phase;
use super::Simulation;
use crate::error::SimulationError;
use crate::grid::{Boundary, Grid};
use rayon::prelude::*;

/// Totals removed through outflow boundaries.
#[derive(Debug, Clone, Copy, Default)]
pub struct Outflowed {
    /// Mass.
    pub mass: f64,
    /// Momentum x.
    pub momentum_x: f64,
    /// Momentum y.
    pub momentum_y: f64,
    /// Kinetic plus internal energy.
    pub energy: f64,
    /// Work done on the gas by the pressure outside open (outflow) sides,
    /// measured on the grid as the step's total energy change there.
    pub boundary_work: f64,
}

/// What the moves found: how many particles leave, and whether a position
/// is not finite.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct Moved {
    pub(crate) removed: usize,
    pub(crate) non_finite: bool,
}

impl Moved {
    /// What two sets of moves found together.
    pub(crate) fn merge(a: Moved, b: Moved) -> Moved {
        Moved {
            removed: a.removed + b.removed,
            non_finite: a.non_finite || b.non_finite,
        }
    }
}

impl Simulation {
    /// The push as a pass of its own (when the plan does not fuse the moves
    /// into grid → particles), then [`Self::finish_push`].
    pub(super) fn push_particles(&mut self, dt: f64) -> Result<(), SimulationError> {
        let moved = self.timed(Phase::Push, |s| {
            let p = &mut s.particles;
            let w = &mut s.g2p;
            w.keep.clear();
            w.keep.resize(p.len(), true);
            let grid = &s.grid;
            let (x, y, u, v) = (&mut p.x, &mut p.y, &mut p.u, &mut p.v);
            x.par_chunks_mut(G2P_PIECE)
                .zip(y.par_chunks_mut(G2P_PIECE))
                .zip(u.par_chunks_mut(G2P_PIECE).zip(v.par_chunks_mut(G2P_PIECE)))
                .zip(w.ul.par_chunks(G2P_PIECE).zip(w.vl.par_chunks(G2P_PIECE)))
                .zip(w.keep.par_chunks_mut(G2P_PIECE))
                .map(|((((x, y), (u, v)), (ul, vl)), keep)| {
                    push_piece(dt, grid, [x, y], [u, v], [ul, vl], keep)
                })
                .reduce(Moved::default, Moved::merge)
        });
        self.finish_push(moved)
    }

    /// The rest of the push after the moves: the particles that left
    /// (marked in `keep`) are booked and removed, and a position that is
    /// not finite stops the step.
    pub(super) fn finish_push(&mut self, moved: Moved) -> Result<(), SimulationError> {
        if moved.removed > 0 {
            self.timed(Phase::Push, |s| s.remove_departed());
        }
        let p = &self.particles;
        // The first such particle, numbered after the removals.
        let first = || (0..p.len()).find(|&k| !(p.x[k].is_finite() && p.y[k].is_finite()));
        if let Some(k) = moved.non_finite.then(first).flatten() {
            return Err(self.fail(
                format!("particle {k}"),
                "position",
                p.x[k],
                "the velocity diverged: lower the CFL number",
            ));
        }
        Ok(())
    }

    /// Books the totals of the particles that left and removes them.
    fn remove_departed(&mut self) {
        let p = &mut self.particles;
        let keep = &self.g2p.keep;
        for (k, &stays) in keep.iter().enumerate() {
            if !stays {
                let (m, u, v) = (p.m[k], p.u[k], p.v[k]);
                self.outflowed.mass += m;
                self.outflowed.momentum_x += m * u;
                self.outflowed.momentum_y += m * v;
                self.outflowed.energy += m * (0.5 * (u * u + v * v) + p.e[k]);
            }
        }
        p.retain(keep);
    }
}

/// Moves one piece of particles by `dt` with their node velocity and
/// applies the boundaries (`keep` false for those that leave).
pub(crate) fn push_piece(
    dt: f64,
    grid: &Grid,
    [x, y]: [&mut [f64]; 2],
    [u, v]: [&mut [f64]; 2],
    [ul, vl]: [&[f64]; 2],
    keep: &mut [bool],
) -> Moved {
    let (ax, ay) = (&grid.x, &grid.y);
    let (xhi, yhi) = (ax.hi(), ay.hi());
    // Every slice cut to the piece's length once: no bounds checks below.
    let n = x.len();
    let (y, u, v, keep) = (&mut y[..n], &mut u[..n], &mut v[..n], &mut keep[..n]);
    let (ul, vl) = (&ul[..n], &vl[..n]);
    let (mut removed, mut non_finite) = (0, false);
    for i in 0..n {
        let (nx, ny) = (x[i] + dt * ul[i], y[i] + dt * vl[i]);
        if (nx >= ax.lo) & (nx < xhi) & (ny >= ay.lo) & (ny < yhi) {
            // Inside the domain (so finite): what `apply_boundary` leaves.
            (x[i], y[i], keep[i]) = (nx, ny, true);
            continue;
        }
        let (nx, keep_x) = apply_boundary(nx, &mut u[i], ax.lo, xhi, ax.lower, ax.upper);
        let (ny, keep_y) = apply_boundary(ny, &mut v[i], ay.lo, yhi, ay.lower, ay.upper);
        x[i] = nx;
        y[i] = ny;
        keep[i] = keep_x && keep_y;
        removed += usize::from(!keep[i]);
        non_finite |= !(nx.is_finite() && ny.is_finite());
    }
    Moved {
        removed,
        non_finite,
    }
}

/// Applies one axis' boundaries to a pushed coordinate; returns the new
/// coordinate and whether the particle stays. Walls reflect the position and
/// the normal velocity; periodic sides wrap; outflow removes.
fn apply_boundary(
    x: f64,
    vel: &mut f64,
    lo: f64,
    hi: f64,
    lower: Boundary,
    upper: Boundary,
) -> (f64, bool) {
    if (x >= lo && x < hi) || !x.is_finite() {
        // A non-finite coordinate is left for the caller's check to report.
        return (x, true);
    }
    let len = hi - lo;
    match (x < lo, lower, upper) {
        (_, Boundary::Periodic, _) => {
            let mut w = lo + (x - lo).rem_euclid(len);
            if w >= hi {
                w = lo;
            }
            (w, true)
        }
        (true, Boundary::Wall, _) => {
            *vel = -*vel;
            ((2.0 * lo - x).min(hi), true)
        }
        (false, _, Boundary::Wall) => {
            if x == hi {
                return (x, true);
            }
            *vel = -*vel;
            ((2.0 * hi - x).max(lo), true)
        }
        _ => (x, false),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The push inside the grid → particle pieces gives the bits of the
    /// push after the pass, with particles leaving through an outflow side
    /// and several pieces.
    #[test]
    fn the_push_in_the_pieces_equals_the_push_after_them() {
        use crate::scenario::Scenario;
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/sod.json");
        let text = std::fs::read_to_string(path).unwrap();
        // The gas streams out through the right side: 4096 particles, two
        // pieces.
        let sets = [
            "problem.left.u=3.0".to_string(),
            "problem.right.u=3.0".to_string(),
        ];
        let loaded = Scenario::from_text(&text, "sod", &sets).unwrap();
        let mut fused = Simulation::new(&loaded.scenario).unwrap();
        let mut after = Simulation::new(&loaded.scenario).unwrap();
        after.plan = after.plan.with_push_after_pass();
        assert!(fused.plan.push_in_pass && !after.plan.push_in_pass);
        assert!(fused.particles.len() > G2P_PIECE);
        for _ in 0..40 {
            fused.step(1.0).unwrap();
            after.step(1.0).unwrap();
        }
        assert!(fused.outflowed.mass > 0.0, "particles left");
        assert_eq!(fused.particles.len(), after.particles.len());
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (a, b) = (&fused.particles, &after.particles);
        for (name, (x, y)) in ["x", "y", "u", "v", "m", "e"].iter().zip([
            (&a.x, &b.x),
            (&a.y, &b.y),
            (&a.u, &b.u),
            (&a.v, &b.v),
            (&a.m, &b.m),
            (&a.e, &b.e),
        ]) {
            assert_eq!(bits(x), bits(y), "column {name}");
        }
        for ((name, x), (_, y)) in a.columns().zip(b.columns()) {
            assert_eq!(bits(x), bits(y), "column {name}");
        }
        let o = |s: &Simulation| {
            let o = s.outflowed;
            [
                o.mass,
                o.momentum_x,
                o.momentum_y,
                o.energy,
                o.boundary_work,
            ]
            .map(f64::to_bits)
        };
        assert_eq!(o(&fused), o(&after), "outflow totals");
    }

    #[test]
    fn boundaries_wrap_reflect_and_remove() {
        let mut v = 1.0;
        assert_eq!(
            apply_boundary(
                1.25,
                &mut v,
                0.0,
                1.0,
                Boundary::Periodic,
                Boundary::Periodic
            ),
            (0.25, true)
        );
        let (x, keep) = apply_boundary(1.25, &mut v, 0.0, 1.0, Boundary::Wall, Boundary::Wall);
        assert!((x - 0.75).abs() < 1e-15 && keep && v == -1.0);
        let (x, keep) = apply_boundary(-0.25, &mut v, 0.0, 1.0, Boundary::Wall, Boundary::Wall);
        assert!((x - 0.25).abs() < 1e-15 && keep && v == 1.0);
        assert!(!apply_boundary(-0.1, &mut v, 0.0, 1.0, Boundary::Outflow, Boundary::Wall).1);
        assert!(apply_boundary(-0.1, &mut v, 0.0, 1.0, Boundary::Wall, Boundary::Outflow).1);
        assert!(!apply_boundary(1.1, &mut v, 0.0, 1.0, Boundary::Wall, Boundary::Outflow).1);
    }
}
