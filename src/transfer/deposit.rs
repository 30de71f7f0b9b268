//! Deposits (particles to grid): fixed chunks of particles, each into its
//! own buffer over the band of rows it touches, merged in chunk order.

use super::lanes::{with_groups, Loops, BATCH};
use super::spline::Spline1D;
use super::stencils::{clamp_base, Stencils, BLOCK};
use crate::buffers::{cache_aligned, line_offset, recycle};
use crate::grid::{Grid, Stagger};
#[cfg(target_arch = "x86_64")]
use crate::simd::F4;
use crate::simd::{Avx2, KernelLanes, Lane, F2};
use rayon::prelude::*;

/// Particles per deposit chunk.
pub const CHUNK: usize = 8192;

/// A source term of a deposit: `values[p] * scale[p]` (scale optional).
#[derive(Debug, Clone, Copy)]
pub struct Source<'a> {
    /// The particle values.
    pub values: &'a [f64],
    /// Optional per-particle factor (e.g. mass for a specific quantity).
    pub scale: Option<&'a [f64]>,
}

impl<'a> Source<'a> {
    /// `Σ_p values[p] W_pg`.
    pub fn plain(values: &'a [f64]) -> Self {
        Source {
            values,
            scale: None,
        }
    }
    /// `Σ_p scale[p] values[p] W_pg`.
    pub fn scaled(values: &'a [f64], scale: &'a [f64]) -> Self {
        Source {
            values,
            scale: Some(scale),
        }
    }
}

/// Reusable per-chunk buffers of deposits.
#[derive(Debug, Default)]
pub struct DepositWorkspace {
    /// The chunks' buffers (read by the tests of the transfers too).
    pub(super) bufs: Vec<Vec<f64>>,
    bands: Vec<(usize, usize)>,
    /// The merge's list of output rows, kept empty between calls (see
    /// [`recycle`]).
    rows: Vec<&'static mut [f64]>,
    /// The merge's chunk rows grouped by output row and the groups (lists
    /// kept empty between calls), and where each group starts
    /// ([`band_rows`]).
    chunk_rows: Vec<&'static mut [f64]>,
    row_lists: Vec<&'static mut [&'static mut [f64]]>,
    row_fill: Vec<usize>,
    /// Whether a deposit began and its merge has not ended: the buffers
    /// may then hold values (they are all zero otherwise).
    pub(super) dirty: bool,
}

/// The rows (`row_len` values each) of every chunk buffer's band, grouped
/// by the output row they add to, for `nys` output rows: `per_row[j]`
/// holds the rows of the chunks whose band covers row `j`, in chunk order
/// (`flat` holds them all; `fill` is a work array).
fn band_rows<'a, 'b>(
    bufs: &'a mut [Vec<f64>],
    bands: &[(usize, usize)],
    (row_len, nys): (usize, usize),
    fill: &mut Vec<usize>,
    flat: &'b mut Vec<&'a mut [f64]>,
    per_row: &mut Vec<&'b mut [&'a mut [f64]]>,
) {
    // Where each output row's group starts in `flat`.
    fill.clear();
    fill.resize(nys + 1, 0);
    for &(j0, rows) in bands {
        for f in &mut fill[j0 + 1..j0 + rows + 1] {
            *f += 1;
        }
    }
    for j in 0..nys {
        fill[j + 1] += fill[j];
    }
    flat.clear();
    flat.resize_with(fill[nys], Default::default);
    // Each chunk's rows into their groups, chunk by chunk; `fill[j]` then
    // ends as the start of group `j + 1`.
    for (buf, &(j0, rows)) in bufs.iter_mut().zip(bands) {
        let at = line_offset(buf);
        let band = &mut buf[at..at + rows * row_len];
        for (r, row) in band.chunks_exact_mut(row_len).enumerate() {
            flat[fill[j0 + r]] = row;
            fill[j0 + r] += 1;
        }
    }
    per_row.clear();
    let mut rest = &mut flat[..];
    let mut start = 0;
    for &end in &fill[..nys] {
        let (group, tail) = std::mem::take(&mut rest).split_at_mut(end - start);
        per_row.push(group);
        (rest, start) = (tail, end);
    }
}

/// [`Transfers::deposit`](super::Transfers::deposit) for kernel `S`, with
/// the loops compiled for AVX2 where `avx2` is given.
#[allow(clippy::too_many_arguments)]
pub(super) fn deposit<S: Spline1D>(
    avx2: Option<Avx2>,
    grid: &Grid,
    stagger: Stagger,
    pos: (&[f64], &[f64]),
    sources: &[Source],
    out: &mut [&mut [f64]],
    ws: &mut DepositWorkspace,
) {
    let n = pos.0.len();
    let nxs = grid.dims(stagger).0;
    let nchunks = n.div_ceil(CHUNK);
    if ws.bufs.len() < nchunks {
        ws.bufs.resize_with(nchunks, Vec::new);
        ws.bands.resize(nchunks, (0, 0));
    }
    assert_eq!(sources.len(), out.len(), "one output per deposit source");
    assert!(
        out.iter().all(|o| o.len() == grid.len(stagger)),
        "every output holds one value per {stagger:?} point of the grid"
    );
    // The chunk buffers are all zero between deposits (the merge zeroes
    // what it reads); after a deposit that stopped half way, they are
    // zeroed here.
    if ws.dirty {
        for b in &mut ws.bufs {
            b.fill(0.0);
        }
    }
    ws.dirty = true;
    for (sources, out) in sources.chunks(BATCH).zip(out.chunks_mut(BATCH)) {
        let nq = sources.len();
        // Four field lanes and four-lane stencils on a processor with
        // AVX2 (two field lanes for two fields or one), two and one
        // elsewhere.
        let l = match Loops::choose(nq, avx2) {
            #[cfg(target_arch = "x86_64")]
            Loops::Avx2Quads(avx2) => with_groups!(4, nq, NP, {
                deposit_batch::<S>(grid, stagger, pos, ws, &|c, buf, band| {
                    let p = (avx2, avx2);
                    // SAFETY: `avx2` proves that the processor has AVX2.
                    unsafe {
                        deposit_chunk_avx::<S, F4, NP>(p, grid, stagger, pos, sources, c, buf, band)
                    }
                });
                4 * NP
            }),
            #[cfg(target_arch = "x86_64")]
            Loops::Avx2Pairs(avx2) => with_groups!(2, nq, NP, {
                deposit_batch::<S>(grid, stagger, pos, ws, &|c, buf, band| {
                    let p = ((), avx2);
                    // SAFETY: `avx2` proves that the processor has AVX2.
                    unsafe {
                        deposit_chunk_avx::<S, F2, NP>(p, grid, stagger, pos, sources, c, buf, band)
                    }
                });
                2 * NP
            }),
            // The portable loops (the only ones where no `Avx2` exists).
            _ => with_groups!(2, nq, NP, {
                deposit_batch::<S>(grid, stagger, pos, ws, &|c, buf, band| {
                    let p = ((), ());
                    deposit_chunk::<S, F2, f64, NP>(p, grid, stagger, pos, sources, c, buf, band)
                });
                2 * NP
            }),
        };
        // Each output point sums the chunk buffers in chunk order, row
        // by row, every output of the batch in one pass over the
        // buffers (the rows of all outputs, row-major: `nq` per row).
        // Each output row's task owns the chunk rows it adds (in chunk
        // order) and zeroes them once added, while they are in cache.
        let nys = grid.dims(stagger).1;
        let mut out_rows: Vec<&mut [f64]> = recycle(std::mem::take(&mut ws.rows));
        out_rows.resize_with(nq * nys, Default::default);
        for (q, o) in out.iter_mut().enumerate() {
            for (j, row) in o.chunks_mut(nxs).enumerate() {
                out_rows[j * nq + q] = row;
            }
        }
        let (mut flat, mut per_row) = (
            recycle(std::mem::take(&mut ws.chunk_rows)),
            recycle(std::mem::take(&mut ws.row_lists)),
        );
        band_rows(
            &mut ws.bufs[..nchunks],
            &ws.bands[..nchunks],
            (nxs * l, nys),
            &mut ws.row_fill,
            &mut flat,
            &mut per_row,
        );
        out_rows
            .par_chunks_mut(nq)
            .zip(per_row.par_iter_mut())
            .for_each(|(out, srcs)| {
                for o in out.iter_mut() {
                    o.fill(0.0);
                }
                for src in srcs.iter_mut() {
                    for (q, o) in out.iter_mut().enumerate() {
                        for (d, s) in o.iter_mut().zip(src.chunks_exact(l)) {
                            *d += s[q];
                        }
                    }
                    src.fill(0.0);
                }
            });
        ws.row_lists = recycle(per_row);
        ws.chunk_rows = recycle(flat);
        ws.rows = recycle(out_rows);
    }
    ws.dirty = false;
}

/// The loops over one chunk of a deposit batch: chunk index, the chunk's
/// buffer and band of rows.
type ChunkLoops<'a> = dyn Fn(usize, &mut Vec<f64>, &mut (usize, usize)) + Sync + 'a;

/// Deposits a batch of at most [`BATCH`] sources into per-chunk
/// interleaved buffers over the band of rows each chunk touches, each
/// chunk with `run`.
fn deposit_batch<S: Spline1D>(
    grid: &Grid,
    stagger: Stagger,
    pos: (&[f64], &[f64]),
    ws: &mut DepositWorkspace,
    run: &ChunkLoops,
) {
    let n = pos.0.len();
    let (nxs, nys) = grid.dims(stagger);
    let nchunks = n.div_ceil(CHUNK);
    // (Bases are stored as 32-bit indices; see `Lane::bases`.)
    assert!(nxs >= S::SUPPORT && nys >= S::SUPPORT && nxs.max(nys) <= i32::MAX as usize);
    ws.bufs[..nchunks]
        .par_iter_mut()
        .zip(ws.bands[..nchunks].par_iter_mut())
        .enumerate()
        .for_each(|(c, (buf, band))| run(c, buf, band));
}

/// One chunk of a deposit batch, `L::W · NP` lanes per grid point, with
/// stencils `V::W` particles at a time (`proofs` make the lanes of each).
// The stencil loops index several arrays by the same constant-bound
// counter; the compiler unrolls them.
#[allow(clippy::needless_range_loop, clippy::too_many_arguments)]
#[inline(always)]
fn deposit_chunk<S: Spline1D, L: Lane, V: Lane + KernelLanes, const NP: usize>(
    (lp, vp): (L::Proof, V::Proof),
    grid: &Grid,
    stagger: Stagger,
    pos: (&[f64], &[f64]),
    sources: &[Source],
    c: usize,
    buf: &mut Vec<f64>,
    band: &mut (usize, usize),
) {
    let n = pos.0.len();
    let dims = grid.dims(stagger);
    let (nxs, nys) = dims;
    let l = L::W * NP;
    let ay = &grid.y;
    let range = c * CHUNK..n.min((c + 1) * CHUNK);
    // The band of rows: a clamped base never decreases with y,
    // so the lowest and highest y give the first and last row
    // (NaN positions are left out here and clamped into the band
    // by `fill`).
    let (ylo, yhi) = pos.1[range.clone()]
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    let base = |v: f64| clamp_base(S::eval_lanes(ay.coord(v, stagger)).0, nys, S::SUPPORT);
    let jmin = base(ylo);
    let jmax = base(yhi).max(jmin);
    let rows = jmax + S::SUPPORT - jmin;
    let len = rows.checked_mul(nxs).and_then(|r| r.checked_mul(l));
    // A slice, so that its address is not reloaded after every store.
    // (All zero: see `DepositWorkspace::dirty`.)
    let buf = cache_aligned(buf, len.expect("a deposit band that fits in memory"));
    let mut st = Stencils::new();
    // The block's source values, interleaved (lanes past the
    // sources stay zero).
    let mut vals = [0.0; BLOCK * BATCH];
    for start in range.clone().step_by(BLOCK) {
        let bl = BLOCK.min(range.end - start);
        st.fill::<S, V, false>(vp, grid, stagger, pos, start, bl, dims, (jmin, jmax - jmin));
        let block = start..start + bl;
        for (q, src) in sources.iter().enumerate() {
            let v = &src.values[block.clone()];
            match src.scale {
                Some(s) => {
                    for (k, (v, s)) in v.iter().zip(&s[block.clone()]).enumerate() {
                        vals[k * l + q] = v * s;
                    }
                }
                None => {
                    for (k, v) in v.iter().enumerate() {
                        vals[k * l + q] = *v;
                    }
                }
            }
        }
        for k in 0..bl {
            let at0 = (st.j0[k] as usize * nxs + st.i0[k] as usize) * l;
            let val: [L; NP] = std::array::from_fn(|q| L::load(lp, &vals, k * l + L::W * q));
            for b in 0..S::SUPPORT {
                let wyb = L::splat(lp, st.wy[b][k]);
                let wv: [L; NP] = std::array::from_fn(|q| wyb.mul(val[q]));
                let at = at0 + b * nxs * l;
                for a in 0..S::SUPPORT {
                    let w = L::splat(lp, st.wx[a][k]);
                    for q in 0..NP {
                        let i = at + a * l + L::W * q;
                        // SAFETY: rows j0..j0 + SUPPORT and columns
                        // i0..i0 + SUPPORT lie in the band's buffer.
                        unsafe {
                            let sum = L::load_unchecked(lp, buf, i).add(w.mul(wv[q]));
                            sum.store_unchecked(buf, i);
                        }
                    }
                }
            }
        }
    }
    *band = (jmin, rows);
}

/// [`deposit_chunk`] compiled for AVX2, with four-lane stencils and field
/// lanes `L` (the second proof, of AVX2, makes the stencils' lanes).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
fn deposit_chunk_avx<S: Spline1D, L: Lane, const NP: usize>(
    proofs: (L::Proof, Avx2),
    grid: &Grid,
    stagger: Stagger,
    pos: (&[f64], &[f64]),
    sources: &[Source],
    c: usize,
    buf: &mut Vec<f64>,
    band: &mut (usize, usize),
) {
    deposit_chunk::<S, L, F4, NP>(proofs, grid, stagger, pos, sources, c, buf, band)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Axis, Boundary};
    use crate::plugins::kernel::Quadratic;
    use crate::transfer::{SplineTransfers, Transfers};

    /// The chunk buffers are zeroed by the merge that reads them; a
    /// deposit that stopped before its merge (a panic) leaves its
    /// workspace marked, and the next deposit zeroes it first.
    #[test]
    fn a_deposit_after_one_that_stopped_half_way_is_right() {
        let t = SplineTransfers::<Quadratic>::default();
        let grid = Grid::new(
            Axis::new(16, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
            Axis::new(16, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
        );
        let n = 2 * CHUNK + 5;
        let x: Vec<f64> = (0..n).map(|p| (p as f64 * 0.618_034) % 1.0).collect();
        let y: Vec<f64> = (0..n).map(|p| p as f64 / n as f64).collect();
        let m: Vec<f64> = (0..n).map(|p| 1.0 + (p % 7) as f64).collect();
        let deposit_of = |m: &[f64], ws: &mut DepositWorkspace| {
            let mut out = grid.field(Stagger::Node);
            let sources = [Source::plain(m)];
            t.deposit(
                &grid,
                Stagger::Node,
                (&x, &y),
                &sources,
                &mut [&mut out],
                ws,
            );
            out
        };
        let deposit = |ws: &mut DepositWorkspace| deposit_of(&m, ws);
        let zero = |ws: &DepositWorkspace| ws.bufs.iter().flatten().all(|v| v.to_bits() == 0);
        let want = deposit(&mut DepositWorkspace::default());
        let mut ws = DepositWorkspace::default();
        assert_eq!(deposit(&mut ws), want);
        assert!(!ws.dirty && zero(&ws));
        // A deposit that panics half way (a source shorter than the
        // positions: its last block is out of range) leaves values in the
        // buffers, marked.
        let stopped = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            deposit_of(&m[..n - 3], &mut ws)
        }));
        assert!(stopped.is_err());
        assert!(ws.dirty && !zero(&ws));
        assert_eq!(deposit(&mut ws), want);
        assert!(!ws.dirty && zero(&ws));
        // Unmarked, values left in the buffers would count.
        for b in &mut ws.bufs {
            b.fill(1.0);
        }
        assert_ne!(deposit(&mut ws), want);
    }
}
