//! [`SplineTransfers`]: the transfers of any [`Spline1D`], which choose the
//! compiled loops once per call and run the deposit and gather loops.

use super::deposit::{self, DepositWorkspace, Source};
use super::gather::gather_interleaved;
use super::prepared::PreparedFields;
use super::spline::Spline1D;
use super::transfers::Transfers;
use crate::buffers::{chunked, recycle, with_reusable};
use crate::grid::{Grid, Stagger};
use crate::simd::Avx2;
use rayon::prelude::*;
use std::marker::PhantomData;

/// Particles per piece of a gather: smaller than a deposit chunk, since a
/// gather's result does not depend on it, so that two threads share a small
/// problem evenly.
const GATHER_CHUNK: usize = 2048;

/// Transfers for any [`Spline1D`].
///
/// The loops work on the fields interleaved point by point (up to
/// eight fields per pass, padded to a whole number of lane groups), so
/// one stencil point of every field is one contiguous load, and the kernel
/// weights are computed once per particle for all the fields of a pass.
/// The lane groups are four wide where the processor has AVX2 and a pass
/// has more than two fields, two wide otherwise. Each lane does exactly the
/// arithmetic of a one-field loop, in the same order, so the results do not
/// depend on how many fields share a pass, nor on the width.
#[derive(Debug)]
pub struct SplineTransfers<S>(PhantomData<S>);

impl<S> Default for SplineTransfers<S> {
    fn default() -> Self {
        SplineTransfers(PhantomData)
    }
}

/// Set by the unit tests to run the portable loops on a processor with
/// AVX2.
#[cfg(test)]
static NARROW_ONLY: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// The proof that the loops compiled for AVX2 are to run: the processor
/// has it ([`Avx2::detect`]) and the unit tests have not asked for the
/// portable loops. Four-lane stencils then always, four field lanes for
/// passes of more than two fields. The results are the same bits either
/// way.
#[inline]
fn avx2_loops() -> Option<Avx2> {
    #[cfg(test)]
    if NARROW_ONLY.load(std::sync::atomic::Ordering::Relaxed) {
        return None;
    }
    Avx2::detect()
}

thread_local! {
    /// This thread's reusable copy of the interleaved fields of a gather.
    static PREPARED: std::cell::RefCell<PreparedFields> = std::cell::RefCell::new(PreparedFields::default());
    /// This thread's lists of a gather's output pieces (values, x and y
    /// derivatives), kept empty between calls (see [`recycle`]).
    static OUTPUT_PIECES: std::cell::RefCell<[Vec<&'static mut [f64]>; 3]> =
        std::cell::RefCell::new(Default::default());
}

impl<S: Spline1D> Transfers for SplineTransfers<S> {
    fn support(&self) -> usize {
        S::SUPPORT
    }

    fn second_moment(&self) -> Option<f64> {
        S::SECOND_MOMENT
    }

    fn deposit(
        &self,
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        sources: &[Source],
        out: &mut [&mut [f64]],
        ws: &mut DepositWorkspace,
    ) {
        deposit::deposit::<S>(avx2_loops(), grid, stagger, pos, sources, out, ws);
    }

    fn gather(
        &self,
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        fields: &[&[f64]],
        out: &mut [&mut [f64]],
    ) {
        self.gather_with_gradient(grid, stagger, pos, fields, out, 0, &mut [], &mut []);
    }

    fn gather_gradient(
        &self,
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        fields: &[&[f64]],
        out_x: &mut [&mut [f64]],
        out_y: &mut [&mut [f64]],
    ) {
        self.gather_with_gradient(grid, stagger, pos, fields, &mut [], 0, out_x, out_y);
    }

    fn gather_with_gradient(
        &self,
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        fields: &[&[f64]],
        out: &mut [&mut [f64]],
        grad_from: usize,
        out_x: &mut [&mut [f64]],
        out_y: &mut [&mut [f64]],
    ) {
        let n = pos.0.len();
        assert!(out.len() <= fields.len() && grad_from + out_x.len() <= fields.len());
        assert_eq!(
            out_x.len(),
            out_y.len(),
            "one y derivative per x derivative"
        );
        if n == 0 {
            return;
        }
        let (nv, ng) = (out.len(), out_x.len());
        with_reusable(&PREPARED, |prep| {
            with_reusable(&OUTPUT_PIECES, |lists| {
                self.prepare(grid, stagger, fields, prep);
                // Pieces of the particles in parallel, each with its pieces
                // of the outputs.
                let [mut v, mut x, mut y] = std::mem::take(lists).map(recycle);
                let sv = chunked(out, n, GATHER_CHUNK, &mut v);
                let sg = chunked(out_x, n, GATHER_CHUNK, &mut x);
                chunked(out_y, n, GATHER_CHUNK, &mut y);
                v.par_chunks_mut(sv)
                    .zip(x.par_chunks_mut(sg))
                    .zip(y.par_chunks_mut(sg))
                    .enumerate()
                    .for_each(|(c, ((v, x), y))| {
                        let r = c * GATHER_CHUNK..n.min((c + 1) * GATHER_CHUNK);
                        let pos = (&pos.0[r.clone()], &pos.1[r]);
                        let (v, x, y) = (&mut v[..nv], &mut x[..ng], &mut y[..ng]);
                        self.gather_prepared(grid, prep, pos, v, grad_from, x, y);
                    });
                *lists = [v, x, y].map(recycle);
            })
        });
    }

    fn prepare(&self, grid: &Grid, stagger: Stagger, fields: &[&[f64]], out: &mut PreparedFields) {
        let len = grid.len(stagger);
        assert!(
            fields.iter().all(|f| f.len() == len),
            "every field holds one value per {stagger:?} point of the grid"
        );
        out.interleave(stagger, fields, avx2_loops());
    }

    fn gather_prepared(
        &self,
        grid: &Grid,
        fields: &PreparedFields,
        pos: (&[f64], &[f64]),
        out: &mut [&mut [f64]],
        grad_from: usize,
        out_x: &mut [&mut [f64]],
        out_y: &mut [&mut [f64]],
    ) {
        let (nv, ng) = (out.len(), out_x.len());
        assert!(
            nv <= fields.len() && grad_from + ng <= fields.len(),
            "outputs for prepared fields that exist"
        );
        assert_eq!(ng, out_y.len(), "one y derivative per x derivative");
        let st = fields.stagger();
        match fields.interleaved() {
            Some(batches) => {
                gather_interleaved::<S>(grid, st, batches, pos, out, grad_from, out_x, out_y)
            }
            // Plain copies (prepared by the trait's default).
            None => {
                let copies = fields.copies();
                self.gather_with_gradient(grid, st, pos, &copies, out, grad_from, out_x, out_y)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Axis, Boundary};
    use crate::plugins::kernel::{Cubic, Linear, Quadratic};
    use crate::transfer::stencils::clamp_base;
    use crate::transfer::CHUNK;

    /// The transfers written plainly, one field and one particle at a time,
    /// with the arithmetic in the order the fast loops promise.
    struct Plain<'a, S: Spline1D>(&'a Grid, Stagger, PhantomData<S>);

    impl<S: Spline1D> Plain<'_, S> {
        fn stencil(&self, x: f64, y: f64) -> (usize, usize, [[f64; 4]; 4]) {
            let (nxs, nys) = self.0.dims(self.1);
            let (bx, wx, dwx) = S::eval(self.0.x.coord(x, self.1));
            let (by, wy, dwy) = S::eval(self.0.y.coord(y, self.1));
            let i0 = clamp_base(bx as f64, nxs, S::SUPPORT);
            let j0 = clamp_base(by as f64, nys, S::SUPPORT);
            (i0, j0, [wx, wy, dwx, dwy])
        }
        fn deposit(&self, x: &[f64], y: &[f64], vals: &[f64]) -> Vec<f64> {
            let (nxs, nys) = self.0.dims(self.1);
            let mut chunks = Vec::new();
            for c in 0..x.len().div_ceil(CHUNK) {
                let mut buf = vec![0.0; nxs * nys];
                for p in c * CHUNK..x.len().min((c + 1) * CHUNK) {
                    let (i0, j0, [wx, wy, ..]) = self.stencil(x[p], y[p]);
                    for b in 0..S::SUPPORT {
                        let wyv = wy[b] * vals[p];
                        for a in 0..S::SUPPORT {
                            buf[(j0 + b) * nxs + i0 + a] += wx[a] * wyv;
                        }
                    }
                }
                chunks.push(buf);
            }
            (0..nxs * nys)
                .map(|g| chunks.iter().fold(0.0, |acc, c| acc + c[g]))
                .collect()
        }
        fn gather(&self, x: f64, y: f64, f: &[f64]) -> [f64; 3] {
            let nxs = self.0.dims(self.1).0;
            let (i0, j0, [wx, wy, dwx, dwy]) = self.stencil(x, y);
            let (mut v, mut sx, mut sy) = (0.0, 0.0, 0.0);
            for b in 0..S::SUPPORT {
                let (mut r, mut rx) = (0.0, 0.0);
                for a in 0..S::SUPPORT {
                    let g = f[(j0 + b) * nxs + i0 + a];
                    r += wx[a] * g;
                    rx += dwx[a] * g;
                }
                v += wy[b] * r;
                sx += wy[b] * rx;
                sy += dwy[b] * r;
            }
            [v, sx * (1.0 / self.0.x.d), sy * (1.0 / self.0.y.d)]
        }
    }

    /// Every field of a many-field transfer equals the plain one-field
    /// transfer bit for bit: for each order, both lattices, periodic and
    /// wall axes, 1 to 11 fields (odd counts, and more than one pass), and
    /// several deposit chunks, with particles outside the grid clamped.
    #[test]
    fn many_fields_equal_plain_transfers_bit_for_bit() {
        fn check<S: Spline1D>() {
            let t = SplineTransfers::<S>::default();
            let grid = Grid::new(
                Axis::new(12, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
                Axis::new(9, -0.5, 0.4, Boundary::Wall, Boundary::Outflow),
            );
            let n = 5 * CHUNK + 123;
            let mut seed = 0x2545_f491_4f6c_dd1du64;
            let mut rnd = move || {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                (seed >> 11) as f64 / (1u64 << 53) as f64
            };
            // The first chunks in random order (each covers the whole grid,
            // so a point sums several chunks), the rest sorted in y (each
            // chunk covers a band of rows); a few outside the domain.
            let mut y: Vec<f64> = (0..n).map(|_| -0.6 + 1.1 * rnd()).collect();
            y[3 * CHUNK..].sort_by(f64::total_cmp);
            let x: Vec<f64> = (0..n).map(|_| -0.1 + 1.2 * rnd()).collect();
            // One workspace for every deposit below (lattices, lane counts
            // and bands change between them): its buffers are zero again
            // after each merge.
            let mut ws = DepositWorkspace::default();
            for st in [Stagger::Node, Stagger::Cell] {
                let plain = Plain::<S>(&grid, st, PhantomData);
                let len = grid.field(st).len();
                for nq in [1usize, 2, 3, 4, 5, 8, 9, 11] {
                    let vals: Vec<Vec<f64>> = (0..nq)
                        .map(|_| (0..n).map(|_| rnd() - 0.3).collect())
                        .collect();
                    let scale: Vec<f64> = (0..n).map(|_| 0.5 + rnd()).collect();
                    let sources: Vec<Source> = vals
                        .iter()
                        .enumerate()
                        .map(|(q, v)| {
                            if q % 2 == 1 {
                                Source::scaled(v, &scale)
                            } else {
                                Source::plain(v)
                            }
                        })
                        .collect();
                    let mut outs: Vec<Vec<f64>> = (0..nq).map(|_| vec![7.0; len]).collect();
                    let mut refs: Vec<&mut [f64]> =
                        outs.iter_mut().map(|o| o.as_mut_slice()).collect();
                    t.deposit(&grid, st, (&x, &y), &sources, &mut refs, &mut ws);
                    assert!(!ws.dirty && ws.bufs.iter().flatten().all(|v| v.to_bits() == 0));
                    for (q, o) in outs.iter().enumerate() {
                        let v: Vec<f64> = if q % 2 == 1 {
                            vals[q].iter().zip(&scale).map(|(a, b)| a * b).collect()
                        } else {
                            vals[q].clone()
                        };
                        let want = plain.deposit(&x, &y, &v);
                        assert!(
                            o.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()),
                            "deposit, {st:?}, field {q} of {nq}"
                        );
                    }
                    // Gather and differentiate the deposited fields.
                    let fields: Vec<&[f64]> = outs.iter().map(|o| o.as_slice()).collect();
                    let mut v: Vec<Vec<f64>> = (0..nq).map(|_| vec![0.0; n]).collect();
                    let mut gx = v.clone();
                    let mut gy = v.clone();
                    {
                        let mut vr: Vec<&mut [f64]> = v.iter_mut().map(|o| &mut o[..]).collect();
                        t.gather(&grid, st, (&x, &y), &fields, &mut vr);
                        let mut xr: Vec<&mut [f64]> = gx.iter_mut().map(|o| &mut o[..]).collect();
                        let mut yr: Vec<&mut [f64]> = gy.iter_mut().map(|o| &mut o[..]).collect();
                        t.gather_gradient(&grid, st, (&x, &y), &fields, &mut xr, &mut yr);
                    }
                    // One pass for values of the first fields and gradients
                    // of some from `g0` on gives the same bits: the last
                    // half (across a batch boundary when there are more than
                    // 8, or lane groups), and the last group of four (one
                    // group of four lanes, or one or two pairs).
                    let halves = (nq - nq.div_ceil(2), nq.div_ceil(2));
                    let quad = (4 * ((nq - 1) / 4), nq - 4 * ((nq - 1) / 4));
                    for (g0, ng) in [halves, quad] {
                        let nv = (nq - 1).max(1);
                        let mut v2: Vec<Vec<f64>> = (0..nv).map(|_| vec![0.0; n]).collect();
                        let (mut gx2, mut gy2) = (vec![vec![0.0; n]; ng], vec![vec![0.0; n]; ng]);
                        // The second value is not asked for (an empty output).
                        if nv > 2 {
                            v2[1] = Vec::new();
                        }
                        {
                            let mut vr: Vec<&mut [f64]> =
                                v2.iter_mut().map(|o| &mut o[..]).collect();
                            let mut xr: Vec<&mut [f64]> =
                                gx2.iter_mut().map(|o| &mut o[..]).collect();
                            let mut yr: Vec<&mut [f64]> =
                                gy2.iter_mut().map(|o| &mut o[..]).collect();
                            t.gather_with_gradient(
                                &grid,
                                st,
                                (&x, &y),
                                &fields,
                                &mut vr,
                                g0,
                                &mut xr,
                                &mut yr,
                            );
                        }
                        let bits = |a: &[Vec<f64>]| -> Vec<u64> {
                            a.iter().flatten().map(|v| v.to_bits()).collect()
                        };
                        let mut want: Vec<Vec<f64>> = v[..nv].to_vec();
                        if nv > 2 {
                            want[1] = Vec::new();
                        }
                        assert_eq!(bits(&v2), bits(&want), "fused values, {st:?}, {nq} fields");
                        assert_eq!(
                            bits(&gx2),
                            bits(&gx[g0..]),
                            "fused x derivatives, {st:?}, {nq} fields"
                        );
                        assert_eq!(
                            bits(&gy2),
                            bits(&gy[g0..]),
                            "fused y derivatives, {st:?}, {nq} fields"
                        );
                    }
                    for q in 0..nq {
                        for p in 0..n {
                            let want = plain.gather(x[p], y[p], fields[q]);
                            let got = [v[q][p], gx[q][p], gy[q][p]];
                            assert!(
                                got.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()),
                                "gather, {st:?}, field {q} of {nq}, particle {p}: {got:?} against {want:?}"
                            );
                        }
                    }
                }
            }
        }
        // Four lanes where the processor has AVX2, then two lanes.
        // (`gather_with_gradient` itself runs `prepare` and, piece by piece,
        // `gather_prepared`.)
        for narrow in [false, true] {
            NARROW_ONLY.store(narrow, std::sync::atomic::Ordering::Relaxed);
            check::<Linear>();
            check::<Quadratic>();
            check::<Cubic>();
        }
        NARROW_ONLY.store(false, std::sync::atomic::Ordering::Relaxed);
    }

    /// No fields is nothing to do, not an endless fallback.
    #[test]
    fn a_gather_of_no_fields_does_nothing() {
        let grid = Grid::new(
            Axis::new(4, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
            Axis::new(4, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
        );
        let t = SplineTransfers::<Quadratic>::default();
        let (x, y) = (vec![0.3; 5], vec![0.6; 5]);
        t.gather_with_gradient(
            &grid,
            Stagger::Node,
            (&x, &y),
            &[],
            &mut [],
            0,
            &mut [],
            &mut [],
        );
        let mut prep = PreparedFields::default();
        t.prepare(&grid, Stagger::Cell, &[], &mut prep);
        assert!(prep.is_empty());
        t.gather_prepared(&grid, &prep, (&x, &y), &mut [], 0, &mut [], &mut []);
    }
}
