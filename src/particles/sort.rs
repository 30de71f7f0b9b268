//! Reordering the particles by the cell that holds them, so that a pass
//! over the particles walks the grid row by row (its stencils then stay in
//! cache).

use super::{ColumnBuf, Particles};
use crate::grid::Grid;
use rayon::prelude::*;

// A cell index and a particle index fit the sort's u32 numbers.
const _: () = assert!(crate::scenario::MAX_CELLS <= u32::MAX as usize);
const _: () = assert!(crate::scenario::MAX_PARTICLES <= u32::MAX as usize);

/// The sort's work arrays, kept from sort to sort: each particle's cell,
/// the cells' offsets, the new order, and the column buffer a permutation
/// goes through.
#[derive(Debug, Default)]
pub struct SortWorkspace {
    cell: Vec<u32>,
    offsets: Vec<usize>,
    order: Vec<u32>,
    column: ColumnBuf,
}

impl SortWorkspace {
    /// Gives the arrays their size (and their memory pages) for these
    /// particles on this grid, so that a sort allocates nothing; the first
    /// sort, else, pays for them inside a step.
    pub fn size_for(&mut self, particles: &Particles, grid: &Grid) {
        let n = particles.len();
        self.cell.resize(n, 0);
        self.offsets.resize(grid.x.n * grid.y.n + 1, 0);
        self.order.resize(n, 0);
        particles.fit_scratch(&mut self.column);
    }

    /// Reorders the particles by the cell that holds them (row by row; a
    /// stable counting sort, so particles of one cell keep their order and
    /// the result depends on the positions only, never on the thread count).
    pub fn sort(&mut self, grid: &Grid, particles: &mut Particles) {
        order_by_cell(
            grid,
            (&particles.x, &particles.y),
            &mut self.cell,
            &mut self.offsets,
            &mut self.order,
        );
        particles.permute(&self.order, &mut self.column);
    }
}

/// The stable counting sort of [`SortWorkspace::sort`]: fills `order` so
/// that `order[k]` is the old index of the particle that goes to place
/// `k`, cells row by row, particles of a cell in their old order. `cell`
/// and `offsets` are work arrays.
fn order_by_cell(
    g: &Grid,
    (x, y): (&[f64], &[f64]),
    cell: &mut Vec<u32>,
    offsets: &mut Vec<usize>,
    order: &mut Vec<u32>,
) {
    cells_of(g, (x, y), cell);
    offsets.clear();
    offsets.resize(g.x.n * g.y.n + 1, 0);
    order.resize(x.len(), 0);
    counting_sort(cell, offsets, order, rayon::current_num_threads());
}

/// Fills `cell` with the cell (row by row) that holds each particle, in
/// parallel: what the sort orders by, and what the splitting counts.
pub(crate) fn cells_of(g: &Grid, (x, y): (&[f64], &[f64]), cell: &mut Vec<u32>) {
    let (nx, ny) = (g.x.n, g.y.n);
    // (Scenarios stay far below; these guard a grid or particles set by
    // hand, and the conversion in `cell_of`.)
    assert!(
        x.len() <= u32::MAX as usize,
        "particles numbered in 32 bits"
    );
    let cells = 1..=i32::MAX as usize;
    assert!(cells.contains(&nx) && cells.contains(&ny) && nx * ny <= u32::MAX as usize);
    // Positions are inside the domain after the push; the clamp guards the
    // upper edge of a wall (and maps anything else to a valid cell).
    // Clamped as a float first, then truncated without `as`'s own checks,
    // so that the loop runs in vector lanes: the same cells as
    // `(((v - lo) / d) as usize).min(n - 1)` (NaN and below `lo` give 0).
    let cell_of = |v: f64, lo: f64, d: f64, n: usize| {
        let c = ((v - lo) / d).max(0.0).min((n - 1) as f64);
        // SAFETY: `c` lies in 0..=n - 1 (`max` turns NaN into 0), and
        // 1 <= n <= i32::MAX (asserted above).
        unsafe { c.to_int_unchecked::<i32>() as usize }
    };
    cell.resize(x.len(), 0);
    cell.par_iter_mut()
        .zip(x.par_iter().zip(y.par_iter()))
        .for_each(|(c, (&x, &y))| {
            *c = (cell_of(y, g.y.lo, g.y.d, ny) * nx + cell_of(x, g.x.lo, g.x.d, nx)) as u32;
        });
}

/// The most parts [`counting_sort`] splits the cells into.
const SORT_PARTS: usize = 8;

/// The stable counting sort of particles by `cell`: `order` lists the
/// particles of cell 0 in index order, then those of cell 1, and so on.
/// `offsets` comes in zeroed (one more entry than cells) and leaves holding
/// each cell's end in `order`, then the particle count (as the serial sort
/// leaves it).
///
/// The cells are cut into `parts` ranges (at least 1, at most
/// [`SORT_PARTS`], at most one per cell) worked on in parallel: each part
/// scans every particle in index order and counts, then places, only those
/// of its own cells, into its own stretch of `order`. So the result is the
/// one serial order whatever `parts` is, and nothing is allocated. The
/// price is that every part reads every key (twice): the passes' reads
/// grow with the number of parts, while only the counting and the
/// scattered writes are shared out, which on two threads still beats one
/// serial pass: `sort` 1.4 → 1.1 ns per particle-step at 256² × 4 (best of
/// twelve rounds of `cargo run --release --example scaling -- --sizes 256
/// --ppc 4 --threads 1,2 --steps 10 --scenes kh`, alternated with the
/// serial sort, d42a1d7, 2026-12-18). Per-part counts of particle chunks
/// would scale further, at the cost of a count array per part.
fn counting_sort(cell: &[u32], offsets: &mut [usize], order: &mut [u32], parts: usize) {
    debug_assert!(offsets.iter().all(|&o| o == 0), "offsets come in zeroed");
    debug_assert_eq!(order.len(), cell.len());
    let ncell = offsets.len() - 1;
    let parts = parts.clamp(1, SORT_PARTS).min(ncell.max(1));
    // Part p owns cells bounds[p]..bounds[p + 1].
    let bounds: [usize; SORT_PARTS + 1] = std::array::from_fn(|p| p.min(parts) * ncell / parts);
    let (counts, _) = offsets.split_at_mut(ncell);
    // Counts: offsets[c] counts cell c (shifted down by one from the
    // serial layout, so that each part's counts are its own slice).
    let mut own: [&mut [usize]; SORT_PARTS] = Default::default();
    split_at_bounds(counts, &bounds[..=parts], &mut own);
    let mut totals = [0usize; SORT_PARTS];
    own[..parts]
        .par_iter_mut()
        .zip(totals[..parts].par_iter_mut())
        .enumerate()
        .for_each(|(p, (counts, total))| {
            let (lo, hi) = (bounds[p], bounds[p + 1]);
            for &c in cell {
                let c = c as usize;
                if (lo..hi).contains(&c) {
                    counts[c - lo] += 1;
                }
            }
            // Turned into each cell's first slot within the part.
            let mut run = 0;
            for n in counts.iter_mut() {
                (*n, run) = (run, run + *n);
            }
            *total = run;
        });
    // Each part's stretch of `order`, and the places.
    let mut starts = [0usize; SORT_PARTS + 1];
    for p in 0..parts {
        starts[p + 1] = starts[p] + totals[p];
    }
    // (A key past the last cell would be counted by no part and leave the
    // end of `order` unwritten.)
    assert_eq!(
        starts[parts],
        cell.len(),
        "every cell key below the cell count"
    );
    let mut stretches: [&mut [u32]; SORT_PARTS] = Default::default();
    split_at_bounds(order, &starts[..=parts], &mut stretches);
    own[..parts]
        .par_iter_mut()
        .zip(stretches[..parts].par_iter_mut())
        .enumerate()
        .for_each(|(p, (slots, out))| {
            let (lo, hi) = (bounds[p], bounds[p + 1]);
            for (k, &c) in cell.iter().enumerate() {
                let c = c as usize;
                if (lo..hi).contains(&c) {
                    let slot = &mut slots[c - lo];
                    out[*slot] = k as u32;
                    *slot += 1;
                }
            }
            // Each slot now ends its cell within the part: made global.
            for s in slots.iter_mut() {
                *s += starts[p];
            }
        });
    offsets[ncell] = cell.len();
}

/// Cuts `s` at `bounds` (rising, the first 0 and the last `s.len()`) into
/// `out[..bounds.len() - 1]`.
fn split_at_bounds<'a, T>(mut s: &'a mut [T], bounds: &[usize], out: &mut [&'a mut [T]]) {
    debug_assert_eq!(bounds.last(), Some(&s.len()));
    for (p, w) in bounds.windows(2).enumerate() {
        let (head, tail) = std::mem::take(&mut s).split_at_mut(w[1] - w[0]);
        out[p] = head;
        s = tail;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Boundary;

    #[test]
    fn counting_sort_is_the_stable_order_for_any_number_of_parts() {
        // Keys clustered as a sorted run's are (most particles near their
        // place), plus strays, over grids of 1, 3 and 97 cells; then with
        // empty cells and empty parts, and with no particles at all.
        for (ncell, n, gaps) in [
            (1usize, 5000, false),
            (3, 5000, false),
            (97, 5000, false),
            (97, 5000, true),
            (97, 0, false),
        ] {
            let mut s: u64 = 12345;
            let cell: Vec<u32> = (0..n)
                .map(|k| {
                    s ^= s << 13;
                    s ^= s >> 7;
                    s ^= s << 17;
                    let near = k * ncell / n + (s % 3) as usize;
                    let key = if s.is_multiple_of(17) {
                        s as usize
                    } else {
                        near
                    };
                    // Gaps: only the even cells below 30, so the odd cells
                    // and, with 4 or more parts, whole parts are empty.
                    let c = key % ncell;
                    (if gaps { c % 30 / 2 * 2 } else { c }) as u32
                })
                .collect();
            let mut want: Vec<u32> = (0..n as u32).collect();
            want.sort_by_key(|&k| cell[k as usize]);
            let mut ends = vec![0usize; ncell + 1];
            for &c in &cell {
                ends[c as usize] += 1;
            }
            for c in 1..ncell {
                ends[c] += ends[c - 1];
            }
            ends[ncell] = n;
            for parts in 1..=SORT_PARTS + 2 {
                let (mut offsets, mut order) = (vec![0; ncell + 1], vec![0; n]);
                counting_sort(&cell, &mut offsets, &mut order, parts);
                assert_eq!(order, want, "{ncell} cells, {parts} parts");
                assert_eq!(offsets, ends, "{ncell} cells, {parts} parts");
            }
        }
    }

    #[test]
    fn particles_are_ordered_by_cell_stably() {
        use crate::grid::Axis;
        let g = Grid::new(
            Axis::new(4, 0.0, 1.0, Boundary::Wall, Boundary::Wall),
            Axis::new(2, 0.0, 1.0, Boundary::Wall, Boundary::Wall),
        );
        // Cells (i, j) of width 0.25 × 0.5; the particle at (1, 1) sits on
        // the upper walls, which belong to the last cell.
        let x = [0.9, 0.1, 0.6, 0.12, 0.3, 1.0, 0.11];
        let y = [0.2, 0.7, 0.1, 0.2, 0.9, 1.0, 0.1];
        let (mut c, mut o, mut order) = (Vec::new(), Vec::new(), Vec::new());
        order_by_cell(&g, (&x, &y), &mut c, &mut o, &mut order);
        // Row j = 0: cell 0 holds 3 then 6 (old order kept), cell 2 holds 2,
        // cell 3 holds 0; row j = 1: cell 4 holds 1, cell 5 holds 4, cell 7
        // holds 5.
        assert_eq!(order, vec![3, 6, 2, 0, 1, 4, 5]);
        let mut seen = order.clone();
        seen.sort_unstable();
        assert_eq!(
            seen,
            (0..x.len() as u32).collect::<Vec<_>>(),
            "a permutation"
        );
        order_by_cell(&g, (&[], &[]), &mut c, &mut o, &mut order);
        assert!(order.is_empty());
        // Off the grid (the push keeps particles on it; the sort maps
        // anything to a cell), as `(((v - lo) / d) as usize).min(n - 1)`.
        let odd = [
            f64::NAN,
            -0.0,
            -1.0,
            f64::NEG_INFINITY,
            f64::INFINITY,
            1e300,
            1.0,
            0.999_999,
        ];
        let old = |v: f64, n: usize| (((v - 0.0) / (1.0 / n as f64)) as usize).min(n - 1);
        for &vx in &odd {
            for &vy in &odd {
                order_by_cell(&g, (&[vx], &[vy]), &mut c, &mut o, &mut order);
                assert_eq!(c[0] as usize, old(vy, 2) * 4 + old(vx, 4), "({vx}, {vy})");
            }
        }
    }
}
