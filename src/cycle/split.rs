//! Particle splitting and merging. Splitting (`particles.split`): after
//! the push, every occupied cell holding fewer than `min_per_cell`
//! particles has its largest split in four, so that an expanding flow
//! keeps sampling its voids with several particles per cell instead of
//! with lone ones. Only particles larger than a `1/min_per_cell` share of
//! their cell split (splitting needs a volume update): a cell short of particles that are no larger than
//! that is not under-resolved, only crossed by a gap (docs/findings.md,
//! section 4, has what splitting those does).
//!
//! A particle is split into four children of a quarter of its mass at the
//! centres of the quarters of its domain: the parallelogram `x_p ± a ± b`
//! the volume update reports
//! ([`VolumeRuntime::domain_axes`](crate::plugins::volume::VolumeRuntime::domain_axes):
//! `J_p` applied to a square of area `V⁰_p`), or a square of the particle's
//! share of its cell without one; a domain at least twice as long as wide
//! is cut into four slices across its length, else two by two
//! (`quarters`). The offsets sum to zero and the children copy the
//! velocity and the specific energy, so mass, momentum, angular momentum
//! and energy are the parent's. The plugin columns are shared as they
//! declare ([`Share`](crate::particles::Share)): specific quantities (the
//! magnetic moment `B/ρ`, the affine velocity matrix) copied, the particle
//! potential `Ā_z` continued along its carried gradient; the volume update
//! makes each child's columns describe its quarter
//! ([`VolumeRuntime::split_child`](crate::plugins::volume::VolumeRuntime::split_child)),
//! so the volumes sum to the parent's. The children stay within half a
//! cell of the parent (the offsets are scaled down where the domain is
//! longer, as in a stretched shear layer) and inside the domain on sides
//! that are not periodic.
//!
//! Merging (`particles.merge`): in the same pass, every cell holding more
//! than `max_per_cell` particles has its smallest merged in pairs, down to
//! `max_per_cell` or to half its count, whichever is more
//! ([`Particles::merge`](crate::particles::Particles::merge): mass summed,
//! mass-weighted position and velocity, the pair's relative kinetic energy
//! turned to heat; the volume update's columns by
//! [`VolumeRuntime::merge_into`](crate::plugins::volume::VolumeRuntime::merge_into)).

use super::Simulation;
use crate::error::SimulationError;
use crate::scenario::{MergeSpec, SplitSpec, MAX_PARTICLES};

/// A row-major 2×2 matrix (or a pair of half-axes, `[a, b]`).
type Mat2 = [[f64; 2]; 2];

/// How a particle is split: the children's offsets from it, and the map
/// (row-major) from its domain to each child's.
type Quarters = ([[f64; 2]; 4], Mat2);

/// The splitter's settings, work arrays and counts (splitting and
/// merging, either or both).
#[derive(Debug, Clone)]
pub(crate) struct Splitter {
    /// The fewest particles an occupied cell may hold, when splitting.
    pub(crate) min_per_cell: Option<u32>,
    /// The most particles a cell may hold, when merging.
    pub(crate) max_per_cell: Option<u32>,
    /// Particles split so far (each into four).
    pub(crate) splits: u64,
    /// Pairs merged so far.
    pub(crate) merges: u64,
    /// Particles per cell (row by row).
    count: Vec<u32>,
    /// The cell of each particle.
    cell: Vec<u32>,
    /// The particles of deficient cells that may split, and those of
    /// over-full cells: (cell, size, particle).
    candidates: Vec<(u32, f64, u32)>,
    merging: Vec<(u32, f64, u32)>,
    /// Which particles stay after the merges.
    keep: Vec<bool>,
}

impl Splitter {
    /// The splitter of a scene that splits or merges, else `None`.
    pub(crate) fn new(split: Option<SplitSpec>, merge: Option<MergeSpec>) -> Option<Self> {
        (split.is_some() || merge.is_some()).then(|| Self {
            min_per_cell: split.map(|s| s.min_per_cell as u32),
            max_per_cell: merge.map(|m| m.max_per_cell as u32),
            splits: 0,
            merges: 0,
            count: Vec::new(),
            cell: Vec::new(),
            candidates: Vec::new(),
            merging: Vec::new(),
            keep: Vec::new(),
        })
    }
}

impl Simulation {
    /// Splits the largest particles of every occupied cell that holds
    /// fewer than `min_per_cell` (see the module documentation). Each
    /// split adds three particles; a cell short by `s` has its `⌈s/3⌉`
    /// largest (by volume, or by mass without a volume update) split, of
    /// those large enough to split, so it reaches the target in one pass
    /// wherever they are and the children stay in it. Serial and in
    /// particle order: the result does not depend on the thread count.
    pub(super) fn split_particles(&mut self) -> Result<(), SimulationError> {
        let Some(mut sp) = self.split.take() else {
            return Ok(());
        };
        let result = self.split_with(&mut sp);
        self.split = Some(sp);
        result
    }

    fn split_with(&mut self, sp: &mut Splitter) -> Result<(), SimulationError> {
        let grid = &self.grid;
        let p = &self.particles;
        let n = p.len();
        let (min, max) = (
            sp.min_per_cell.unwrap_or(0),
            sp.max_per_cell.unwrap_or(u32::MAX),
        );
        sp.count.clear();
        sp.count.resize(grid.x.n * grid.y.n, 0);
        crate::particles::sort::cells_of(grid, (&p.x, &p.y), &mut sp.cell);
        for &c in &sp.cell {
            sp.count[c as usize] += 1;
        }
        if !sp.count.iter().any(|&c| (c > 0 && c < min) || c > max) {
            return Ok(());
        }
        // Sizes: volumes with a volume update (which splitting needs), else masses.
        let volume = self.volume.as_ref().map(|v| v.volume_column());
        let size = volume.map_or(&p.m[..], |c| p.column(c));
        // Only particles larger than their share of a full cell split.
        let share = grid.cell_area() / f64::from(min.max(1));
        sp.candidates.clear();
        sp.merging.clear();
        for (k, &c) in sp.cell.iter().enumerate() {
            let held = sp.count[c as usize];
            if held < min && volume.is_some() && size[k] > share {
                sp.candidates.push((c, size[k], k as u32));
            } else if held > max {
                sp.merging.push((c, size[k], k as u32));
            }
        }
        // By cell, then largest first (ties in particle order).
        sp.candidates
            .sort_unstable_by(|a, b| a.0.cmp(&b.0).then(b.1.total_cmp(&a.1)).then(a.2.cmp(&b.2)));
        let mut chosen = Vec::new();
        for group in sp.candidates.chunk_by(|a, b| a.0 == b.0) {
            let short = min - sp.count[group[0].0 as usize];
            let take = (short as usize).div_ceil(3).min(group.len());
            chosen.extend(group[..take].iter().map(|e| e.2 as usize));
        }
        if n + 3 * chosen.len() > MAX_PARTICLES {
            return Err(self.fail(
                "the whole domain".into(),
                "particles",
                (n + 3 * chosen.len()) as f64,
                "splitting would pass the particle limit of this build: lower particles.split.min_per_cell or the resolution",
            ));
        }
        chosen.sort_unstable();
        for &k in &chosen {
            // A domain with no area (or not finite) is not split.
            let Some((offsets, shrink)) = self.split_offsets(k) else {
                continue;
            };
            self.particles.split(k, &offsets);
            let first_new = self.particles.len() - 3;
            for q in std::iter::once(k).chain(first_new..first_new + 3) {
                let g = &self.grid;
                let p = &mut self.particles;
                p.x[q] = inside(p.x[q], &g.x);
                p.y[q] = inside(p.y[q], &g.y);
                if let Some(v) = &self.volume {
                    v.split_child(p, q, shrink);
                }
            }
            sp.splits += 1;
        }
        self.merge_pairs(sp, max);
        Ok(())
    }

    /// Merges, in each cell holding more than `max`, its smallest
    /// particles in pairs (the smallest with the next), down to `max` or to
    /// half its count, whichever is more, from the candidates
    /// `sp.merging`; the merged-away particles are removed. Particles
    /// appended by this pass's splits (past the candidates' indices) stay.
    fn merge_pairs(&mut self, sp: &mut Splitter, max: u32) {
        if sp.merging.is_empty() {
            return;
        }
        // By cell, then smallest first (ties in particle order).
        sp.merging
            .sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)));
        sp.keep.clear();
        sp.keep.resize(self.particles.len(), true);
        let mut merged = 0;
        for group in sp.merging.chunk_by(|a, b| a.0 == b.0) {
            let excess = (sp.count[group[0].0 as usize] - max) as usize;
            let pairs = excess.min(group.len() / 2);
            for pair in group[..2 * pairs].chunks_exact(2) {
                let (a, b) = (pair[0].2 as usize, pair[1].2 as usize);
                let (i, j) = (a.min(b), a.max(b));
                if let Some(v) = &self.volume {
                    v.merge_into(&mut self.particles, i, j);
                }
                self.particles.merge(i, j);
                sp.keep[j] = false;
            }
            merged += pairs;
        }
        self.particles.retain(&sp.keep);
        sp.merges += merged as u64;
    }

    /// The four children's offsets from particle `k`, the centres of the
    /// quarters of its domain, scaled to stay within half a cell and inside
    /// the walls; and the map from the parent's domain to a child's
    /// (`quarters`). `None` where the domain has no area or is not finite.
    fn split_offsets(&self, k: usize) -> Option<Quarters> {
        let g = &self.grid;
        let p = &self.particles;
        let [a, b] = self.volume.as_ref()?.domain_axes(p, k)?;
        let (offsets, shrink) = quarters(a, b)?;
        let (x, y) = (p.x[k], p.y[k]);
        let mut scale: f64 = 1.0;
        for d in &offsets {
            for (dv, v, axis) in [(d[0], x, &g.x), (d[1], y, &g.y)] {
                let reach = dv.abs();
                if reach == 0.0 {
                    continue;
                }
                scale = scale.min(0.5 * axis.d / reach);
                if !axis.periodic() {
                    // Room to the wall on the side the child goes to, less
                    // a sliver (and `inside` clamps what rounding leaves).
                    let room = if dv > 0.0 { axis.hi() - v } else { v - axis.lo };
                    scale = scale.min(0.999 * room / reach);
                }
            }
        }
        Some((offsets.map(|[dx, dy]| [scale * dx, scale * dy]), shrink))
    }
}

/// A child's coordinate on `axis`: wrapped into `[lo, hi)` on a periodic
/// axis, else clamped there (the offsets were scaled to fit; this catches
/// a rounding onto `hi`).
fn inside(v: f64, axis: &crate::grid::Axis) -> f64 {
    if axis.periodic() {
        wrap(v, axis.lo, axis.length(), true)
    } else {
        v.clamp(axis.lo, axis.hi().next_down())
    }
}

/// `v` brought into `[lo, lo + length)` on a periodic axis.
fn wrap(v: f64, lo: f64, length: f64, periodic: bool) -> f64 {
    if !periodic {
        return v;
    }
    let w = lo + (v - lo).rem_euclid(length);
    if w >= lo + length {
        lo
    } else {
        w
    }
}

/// The quarters of a domain with half-axes `a` and `b` (the parallelogram
/// `±a ± b`): their centres' offsets from the parent's, and the map `s`
/// (row-major) that takes the parent's domain to each quarter's
/// (`det s = 1/4`), or `None` for a domain with no area. A domain whose
/// one half-axis is at least twice the other is cut into four slices
/// across the longer, `a` say: offsets `±a/4`, `±3a/4`, and `s` maps `a`
/// to `a/4` and keeps `b`. Any other is cut two by two: offsets
/// `(±a ± b)/2`, `s = I/2`. Either way the children's domains tile the
/// parent's and the offsets sum to zero.
fn quarters(a: [f64; 2], b: [f64; 2]) -> Option<Quarters> {
    let det = a[0] * b[1] - a[1] * b[0];
    if !(det.is_finite() && det != 0.0) {
        return None;
    }
    let (la, lb) = (a[0].hypot(a[1]), b[0].hypot(b[1]));
    // `s = I − ¾ c ⊗ ĉ` with `c` the axis cut across and `ĉ` its row of
    // `M⁻¹` (`M = [a b]`), so that `s c = c/4` and `s` keeps the other.
    let slice = |c: [f64; 2], dual: [f64; 2]| {
        let offsets = [-0.75, -0.25, 0.25, 0.75].map(|f| [f * c[0], f * c[1]]);
        let s = [
            [1.0 - 0.75 * c[0] * dual[0], -0.75 * c[0] * dual[1]],
            [-0.75 * c[1] * dual[0], 1.0 - 0.75 * c[1] * dual[1]],
        ];
        (offsets, s)
    };
    Some(if la >= 2.0 * lb {
        slice(a, [b[1] / det, -b[0] / det])
    } else if lb >= 2.0 * la {
        slice(b, [-a[1] / det, a[0] / det])
    } else {
        let offsets = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
            .map(|(f, g)| [0.5 * (f * a[0] + g * b[0]), 0.5 * (f * a[1] + g * b[1])]);
        (offsets, [[0.5, 0.0], [0.0, 0.5]])
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::particles::Particles;
    use crate::scenario::Scenario;
    use std::path::Path;

    /// Orszag–Tang 16² with `sets`, and particles split where a cell holds
    /// fewer than sixteen: a cell of the four-per-cell lattice is short by
    /// twelve, so one pass splits all four of its particles (each larger
    /// than a sixteenth of the cell).
    fn orszag_tang(sets: &[&str]) -> Simulation {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/orszag_tang.json");
        let mut o: Vec<String> = [
            "grid.nx=16",
            "grid.ny=16",
            "particles.jitter=0.3",
            "particles.split={\"min_per_cell\":16}",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        o.extend(sets.iter().map(|s| s.to_string()));
        Simulation::new(&Scenario::load(&path, &o).unwrap().scenario).unwrap()
    }

    /// Mass; momentum; energy; centre of mass (times mass); angular
    /// momentum about the origin; then `Σ m c` for every plugin column
    /// but the volume update's, whose `Σ V` comes last.
    fn totals(sim: &Simulation) -> Vec<f64> {
        let p = &sim.particles;
        let n = p.len();
        let sum = |f: &dyn Fn(usize) -> f64| (0..n).map(f).sum::<f64>();
        let mut t = vec![
            sum(&|k| p.m[k]),
            sum(&|k| p.m[k] * p.u[k]),
            sum(&|k| p.m[k] * p.v[k]),
            sum(&|k| p.m[k] * (0.5 * (p.u[k] * p.u[k] + p.v[k] * p.v[k]) + p.e[k])),
            sum(&|k| p.m[k] * p.x[k]),
            sum(&|k| p.m[k] * p.y[k]),
            sum(&|k| p.m[k] * (p.x[k] * p.v[k] - p.y[k] * p.u[k])),
        ];
        for (name, c) in p.columns() {
            if !name.starts_with('J') && !name.starts_with("volume") {
                t.push(sum(&|k| p.m[k] * c[k]));
            }
        }
        let vol = sim.volume.as_ref().map(|v| v.volume_column());
        t.push(vol.map_or(0.0, |c| p.column(c).iter().sum()));
        t
    }

    /// [`totals`] before and after one pass of the splitter on Orszag–Tang
    /// 16² with `sets`, its velocities given shear and rotation (so that
    /// the angular momentum and the affine matrix are not trivial); and the
    /// simulation after, with the particle count before.
    fn one_pass(sets: &[&str]) -> (Vec<f64>, Vec<f64>, Simulation, usize) {
        let mut sim = orszag_tang(sets);
        let n = sim.particles.len();
        for k in 0..n {
            let (x, y) = (sim.particles.x[k], sim.particles.y[k]);
            sim.particles.u[k] += 0.3 * y - 0.1 * x;
        }
        // Volumes of 0.6 to 1.4 times the lattice's, `V = V⁰ det J` kept,
        // so that sizes differ and a merge must set `det J` anew.
        let p = &mut sim.particles;
        let det = p.find_column("J_det").or(p.find_column("J")).unwrap();
        let vol = p.find_column("volume").unwrap();
        for k in 0..n {
            let f = 0.6 + 0.8 * (k as f64 * 0.618_033_988_749_895).fract();
            p.column_mut(det)[k] *= f;
            p.column_mut(vol)[k] *= f;
        }
        let before = totals(&sim);
        sim.split_particles().unwrap();
        let after = totals(&sim);
        (before, after, sim, n)
    }

    fn assert_split_conserves(sets: &[&str]) {
        let (before, after, sim, n) = one_pass(sets);
        assert_eq!(sim.particles.len(), 4 * n, "{sets:?}: every particle split");
        assert_eq!(sim.particles_split(), Some(n as u64));
        // Exact but for the order of summation: 4n terms summed in another
        // order differ by at most about 4n ε (16 384 ε ≈ 3.6e-12) relative.
        for (i, (a, b)) in before.iter().zip(&after).enumerate() {
            let scale = a.abs().max(before[0]);
            assert!(
                (a - b).abs() <= 4e-12 * scale,
                "{sets:?}: total {i} {a:e} became {b:e}"
            );
        }
        // The split children every particle in place: none leaves the box.
        let g = &sim.grid;
        let p = &sim.particles;
        assert!((0..p.len()).all(|k| {
            (g.x.lo..g.x.hi()).contains(&p.x[k]) && (g.y.lo..g.y.hi()).contains(&p.y[k])
        }));
    }

    #[test]
    fn a_split_conserves_mass_momentum_energy_volume_and_the_magnetic_carriers() {
        // The particle potential (Ā_z continued along its gradient), the
        // affine velocity matrix, the deformation gradient's volume.
        assert_split_conserves(&[
            "magnetic.type=particle_vector_potential",
            "particles.affine=true",
        ]);
        // The magnetic moment B/ρ with the trace-only volume.
        assert_split_conserves(&[
            "magnetic={\"type\":\"projection_poisson\"}",
            "volume.type=trace_only",
        ]);
    }

    /// The children of particle 0 after one pass with every particle's
    /// deformation gradient set to `j`: their offsets from the parent and
    /// their domains' half-axes, with the parent's.
    fn children_of_the_first(j: [f64; 4]) -> (Vec<[f64; 2]>, Vec<Mat2>, Mat2) {
        let mut sim = orszag_tang(&[]);
        let det = j[0] * j[3] - j[1] * j[2];
        let p = &mut sim.particles;
        let column = |p: &Particles, name| p.find_column(name).unwrap();
        let v0 = p.column(column(p, "volume0")).to_vec();
        let v: Vec<f64> = v0.iter().map(|v0| v0 * det).collect();
        for (name, value) in ["J_xx", "J_xy", "J_yx", "J_yy", "J_det"]
            .iter()
            .zip([j[0], j[1], j[2], j[3], det])
        {
            let c = column(p, name);
            p.column_mut(c).fill(value);
        }
        let c = column(p, "volume");
        p.column_mut(c).copy_from_slice(&v);
        let (n, parent_volume) = (p.len(), v[0]);
        let axes = |sim: &Simulation, k| {
            sim.volume
                .as_ref()
                .unwrap()
                .domain_axes(&sim.particles, k)
                .unwrap()
        };
        let parent = axes(&sim, 0);
        let (x0, y0) = (sim.particles.x[0], sim.particles.y[0]);
        sim.split_particles().unwrap();
        let p = &sim.particles;
        let children = [0, n, n + 1, n + 2];
        let cols: std::collections::BTreeMap<_, _> = p.columns().collect();
        for &k in &children {
            // V = V⁰ det J holds, with a quarter of the parent's volume.
            let (v, v0, det) = (cols["volume"][k], cols["volume0"][k], cols["J_det"][k]);
            assert!((v - v0 * det).abs() <= 1e-14 * v, "V = V⁰ det J");
            assert!((v - 0.25 * parent_volume).abs() <= 1e-14 * v);
        }
        // (Across a periodic side, the shorter way round.)
        let (lx, ly) = (sim.grid.x.length(), sim.grid.y.length());
        let unwrap = |d: f64, l: f64| d - l * (d / l).round();
        let offsets = children
            .iter()
            .map(|&k| [unwrap(p.x[k] - x0, lx), unwrap(p.y[k] - y0, ly)])
            .collect();
        let domains = children.iter().map(|&k| axes(&sim, k)).collect();
        (offsets, domains, parent)
    }

    #[test]
    fn a_merge_conserves_mass_momentum_energy_volume_and_the_magnetic_carriers() {
        for sets in [
            &[
                "magnetic.type=particle_vector_potential",
                "particles.affine=true",
            ][..],
            &[
                "magnetic={\"type\":\"projection_poisson\"}",
                "volume.type=trace_only",
            ][..],
        ] {
            let mut o = vec![
                "particles.split=null",
                "particles.merge={\"max_per_cell\":3}",
            ];
            o.extend(sets);
            let (before, after, sim, n) = one_pass(&o);
            // Four per cell, three at most: one pair merged in each cell.
            let cells = (sim.grid.x.n * sim.grid.y.n) as u64;
            assert_eq!(sim.particles.len() as u64, n as u64 - cells, "{sets:?}");
            assert_eq!(sim.particles_merged(), Some(cells));
            assert_eq!(sim.particles_split(), None);
            // Every total but the angular momentum (index 6) is kept, to
            // summation order: the energy with the pairs' relative kinetic
            // energy turned to heat.
            for (i, (a, b)) in before.iter().zip(&after).enumerate() {
                if i == 6 {
                    continue;
                }
                let scale = a.abs().max(before[0]);
                assert!(
                    (a - b).abs() <= 4e-12 * scale,
                    "{sets:?}: total {i} {a:e} became {b:e}"
                );
            }
            let p = &sim.particles;
            let cols: std::collections::BTreeMap<_, _> = p.columns().collect();
            let det = cols.get("J_det").or(cols.get("J")).unwrap();
            for k in 0..p.len() {
                let (v, v0) = (cols["volume"][k], cols["volume0"][k]);
                assert!((v - v0 * det[k]).abs() <= 1e-14 * v, "V = V⁰ det J");
            }
        }
    }

    #[test]
    fn split_children_tile_their_parents_domain() {
        let close =
            |u: [f64; 2], v: [f64; 2]| (u[0] - v[0]).abs() < 1e-15 && (u[1] - v[1]).abs() < 1e-15;
        let (c, s) = (0.5f64.sqrt(), 0.5f64.sqrt());
        // The lattice's square, rotated by 45°, and sheared: the quarters
        // of the parallelogram ±a ± b, each with half its half-axes.
        for j in [[1.0, 0.0, 0.0, 1.0], [c, -s, s, c], [1.0, 0.6, 0.0, 1.0]] {
            let (offsets, domains, [a, b]) = children_of_the_first(j);
            for (f, g) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)] {
                let want = [0.5 * (f * a[0] + g * b[0]), 0.5 * (f * a[1] + g * b[1])];
                assert!(
                    offsets.iter().any(|&o| close(o, want)),
                    "{j:?}: {offsets:?} lacks {want:?}"
                );
            }
            for [ca, cb] in domains {
                assert!(
                    close(ca, [0.5 * a[0], 0.5 * a[1]]) && close(cb, [0.5 * b[0], 0.5 * b[1]]),
                    "{j:?}"
                );
            }
        }
        // Stretched twofold along x: four slices across x, each a quarter
        // as wide, as tall as the parent.
        let (offsets, domains, [a, b]) = children_of_the_first([2.0, 0.0, 0.0, 1.0]);
        for f in [-0.75, -0.25, 0.25, 0.75] {
            assert!(
                offsets.iter().any(|&o| close(o, [f * a[0], 0.0])),
                "{offsets:?}"
            );
        }
        for [ca, cb] in domains {
            assert!(close(ca, [0.25 * a[0], 0.0]) && close(cb, b));
        }
    }

    #[test]
    fn a_long_domain_is_cut_across_its_length() {
        // Stretched four times along (1, 1)/√2 and sheared across.
        let r = std::f64::consts::FRAC_1_SQRT_2;
        let (a, b) = ([4.0 * r, 4.0 * r], [-0.5 * r, 0.9 * r]);
        let (offsets, s) = quarters(a, b).unwrap();
        for (d, f) in offsets.iter().zip([-0.75, -0.25, 0.25, 0.75]) {
            assert!((d[0] - f * a[0]).abs() < 1e-12 && (d[1] - f * a[1]).abs() < 1e-12);
        }
        // The map shrinks the long axis to a quarter and keeps the other.
        let apply = |v: [f64; 2]| {
            [
                s[0][0] * v[0] + s[0][1] * v[1],
                s[1][0] * v[0] + s[1][1] * v[1],
            ]
        };
        let (sa, sb) = (apply(a), apply(b));
        for i in 0..2 {
            assert!((sa[i] - 0.25 * a[i]).abs() < 1e-12 && (sb[i] - b[i]).abs() < 1e-12);
        }
        // The longer axis second: cut across it the same way.
        let (offsets, _) = quarters(b, a).unwrap();
        assert!((offsets[3][0] - 0.75 * a[0]).abs() < 1e-12);
        // No area, or not finite: no split.
        assert!(quarters([0.0, 2.0], [0.0, 0.0]).is_none());
        assert!(quarters([f64::NAN, 0.0], [0.0, 1.0]).is_none());
        // A square domain splits two by two, the map halving both axes.
        let (offsets, s) = quarters([1.0, 0.0], [0.0, 1.0]).unwrap();
        assert_eq!(s, [[0.5, 0.0], [0.0, 0.5]]);
        let mut o: Vec<[f64; 2]> = offsets.iter().map(|d| [d[0].abs(), d[1].abs()]).collect();
        o.dedup_by(|u, v| (u[0] - v[0]).abs() < 1e-12 && (u[1] - v[1]).abs() < 1e-12);
        assert_eq!(o.len(), 1);
        assert!((o[0][0] - 0.5).abs() < 1e-12 && (o[0][1] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn children_stay_inside_walls_and_wrap_across_periodic_sides() {
        assert_eq!(wrap(1.05, 0.0, 1.0, true), 0.050000000000000044);
        assert_eq!(wrap(-0.25, 0.0, 1.0, true), 0.75);
        assert_eq!(wrap(1.05, 0.0, 1.0, false), 1.05);
        // The particle nearest the left side, moved against it: its
        // children are pulled in to fit.
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/sod.json");
        let o = ["grid.nx=16", "particles.split={\"min_per_cell\":16}"].map(String::from);
        let mut sim = Simulation::new(&Scenario::load(&path, &o).unwrap().scenario).unwrap();
        let (lo, d) = (sim.grid.x.lo, sim.grid.x.d);
        let k = (0..sim.particles.len())
            .min_by(|&a, &b| sim.particles.x[a].total_cmp(&sim.particles.x[b]))
            .unwrap();
        sim.particles.x[k] = lo + 1e-3 * d;
        let n = sim.particles.len();
        sim.split_particles().unwrap();
        // (Sixteen short of twelve: every particle splits, this one too.)
        assert_eq!(sim.particles_split(), Some(n as u64));
        let p = &sim.particles;
        assert!((0..p.len()).all(|q| p.x[q] >= lo && p.x[q] < sim.grid.x.hi()));
        assert!(
            p.x[k] < lo + 2e-3 * d,
            "the child in the parent's place is by the wall"
        );
        assert!(inside(sim.grid.x.hi(), &sim.grid.x) < sim.grid.x.hi());
    }
}
