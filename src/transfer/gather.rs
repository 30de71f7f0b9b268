//! Gathers (grid to particles) of interleaved fields: values and
//! gradients of a piece of the particles, a batch of fields at a time.

use super::lanes::{with_groups, Loops, BATCH};
use super::prepared::Interleaved;
use super::spline::Spline1D;
use super::stencils::{Stencils, BLOCK};
use crate::grid::{Grid, Stagger};
#[cfg(target_arch = "x86_64")]
use crate::simd::{Avx2, F4};
use crate::simd::{KernelLanes, Lane, F2};

/// The outputs of one batch for a piece of the particles: values of the
/// first `vals.len()` fields of the batch, x and y derivatives of the
/// `gx.len()` from field `g0` on.
struct Pieces<'a, 'v, 'x, 'y> {
    len: usize,
    vals: &'a mut [&'v mut [f64]],
    g0: usize,
    gx: &'a mut [&'x mut [f64]],
    gy: &'a mut [&'y mut [f64]],
}

/// Splits off and returns the first `k` outputs (or all there are).
fn take_front<'a, 'b>(o: &mut &'a mut [&'b mut [f64]], k: usize) -> &'a mut [&'b mut [f64]] {
    let k = k.min(o.len());
    let (head, tail) = std::mem::take(o).split_at_mut(k);
    *o = tail;
    head
}

/// Which derivatives the loops of a batch compute: none, those of one
/// lane group (the group's index), or those of all.
#[derive(Clone, Copy)]
enum Derivatives {
    None,
    OneGroup(usize),
    All,
}

/// [`Transfers::gather_prepared`](super::Transfers::gather_prepared) for
/// kernel `S` of the `batches` interleaved on `stagger`, each with the
/// loops it was interleaved for.
#[allow(clippy::too_many_arguments)]
pub(super) fn gather_interleaved<S: Spline1D>(
    grid: &Grid,
    stagger: Stagger,
    batches: &[Interleaved],
    pos: (&[f64], &[f64]),
    out: &mut [&mut [f64]],
    grad_from: usize,
    out_x: &mut [&mut [f64]],
    out_y: &mut [&mut [f64]],
) {
    let n = pos.0.len();
    let (nv, ng) = (out.len(), out_x.len());
    let (nxs, nys) = grid.dims(stagger);
    // Batches of fields; each takes the outputs that fall in it.
    let mut rest = (out, out_x, out_y);
    for (b, batch) in batches.iter().enumerate() {
        let (lo, hi) = (b * BATCH, b * BATCH + batch.nq);
        let vals = take_front(&mut rest.0, nv.min(hi).saturating_sub(lo));
        let (g_lo, g_hi) = (grad_from.max(lo), (grad_from + ng).min(hi));
        let k = g_hi.saturating_sub(g_lo);
        let (gx, gy) = (take_front(&mut rest.1, k), take_front(&mut rest.2, k));
        if vals.is_empty() && gx.is_empty() {
            continue;
        }
        let (w, np) = (batch.loops.field_lanes(), batch.np);
        debug_assert!(batch.nq <= BATCH && batch.np == batch.nq.div_ceil(w));
        let il = batch.values();
        // Every stencil point of a clamped base lies inside the grid, so
        // the unchecked loads of `gather_chunk` stay in `il`.
        let points = nxs.checked_mul(nys).and_then(|p| p.checked_mul(w * np));
        assert!(
            points.is_some_and(|p| il.len() >= p)
                && nxs >= S::SUPPORT
                && nys >= S::SUPPORT
                && nxs.max(nys) <= i32::MAX as usize,
            "fields prepared on this grid"
        );
        assert!(
            vals.iter().all(|o| o.is_empty() || o.len() >= n),
            "a value output (or an empty one) per particle"
        );
        assert!(
            gx.iter().chain(gy.iter()).all(|o| o.len() >= n),
            "a derivative output per particle"
        );
        let g0 = g_lo.saturating_sub(lo);
        let mut out = Pieces {
            len: n,
            vals,
            g0,
            gx,
            gy,
        };
        // Derivatives for the lane groups that hold the gradient fields
        // only: none, one group (a velocity), or all.
        let (first, last) = (g0 / w, (g0 + k.max(1) - 1) / w);
        let d = match (k, last - first) {
            (0, _) => Derivatives::None,
            (_, 0) => Derivatives::OneGroup(first),
            _ => Derivatives::All,
        };
        let (nq, out) = (batch.nq, &mut out);
        match batch.loops {
            #[cfg(target_arch = "x86_64")]
            Loops::Avx2Quads(avx2) => with_groups!(4, nq, NP, {
                let p = (avx2, avx2);
                // SAFETY: `avx2` proves that the processor has AVX2.
                unsafe { gather_batch_avx::<S, F4, NP>(p, d, grid, stagger, pos, il, out) }
            }),
            #[cfg(target_arch = "x86_64")]
            Loops::Avx2Pairs(avx2) => with_groups!(2, nq, NP, {
                let p = ((), avx2);
                // SAFETY: `avx2` proves that the processor has AVX2.
                unsafe { gather_batch_avx::<S, F2, NP>(p, d, grid, stagger, pos, il, out) }
            }),
            // The portable loops (the only ones where no `Avx2` exists).
            _ => with_groups!(2, nq, NP, {
                gather_batch::<S, F2, f64, NP>(((), ()), d, grid, stagger, pos, il, out)
            }),
        }
    }
}

/// [`gather_batch`] compiled for AVX2, with four-lane stencils and field
/// lanes `L` (the second proof, of AVX2, makes the stencils' lanes).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn gather_batch_avx<S: Spline1D, L: Lane, const NP: usize>(
    proofs: (L::Proof, Avx2),
    d: Derivatives,
    grid: &Grid,
    stagger: Stagger,
    pos: (&[f64], &[f64]),
    il: &[f64],
    out: &mut Pieces,
) {
    gather_batch::<S, L, F4, NP>(proofs, d, grid, stagger, pos, il, out)
}

/// The loops of a batch of `NP` groups of field lanes `L` with stencils
/// `V::W` particles at a time, for the derivatives `d` asked for.
#[inline(always)]
fn gather_batch<S: Spline1D, L: Lane, V: Lane + KernelLanes, const NP: usize>(
    proofs: (L::Proof, V::Proof),
    d: Derivatives,
    grid: &Grid,
    stagger: Stagger,
    pos: (&[f64], &[f64]),
    il: &[f64],
    out: &mut Pieces,
) {
    match d {
        Derivatives::None => gather_chunk::<S, L, V, NP, 0>(proofs, grid, stagger, pos, il, 0, out),
        Derivatives::OneGroup(gq) => {
            gather_chunk::<S, L, V, NP, 1>(proofs, grid, stagger, pos, il, gq, out)
        }
        Derivatives::All => gather_chunk::<S, L, V, NP, NP>(proofs, grid, stagger, pos, il, 0, out),
    }
}

/// One batch of a gather for the particles at `pos`: values of every
/// lane group, and derivatives of the `GP` groups from group `gq` on, with
/// stencils `V::W` particles at a time (`proofs` make the lanes of each).
/// The caller has checked that `il` covers the grid.
// The stencil loops index several arrays by the same constant-bound
// counter; the compiler unrolls them.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn gather_chunk<S: Spline1D, L: Lane, V: Lane + KernelLanes, const NP: usize, const GP: usize>(
    (lp, vp): (L::Proof, V::Proof),
    grid: &Grid,
    stagger: Stagger,
    pos: (&[f64], &[f64]),
    il: &[f64],
    gq: usize,
    out: &mut Pieces,
) {
    let dims = grid.dims(stagger);
    let (nxs, nys) = dims;
    let (idx, idy) = (1.0 / grid.x.d, 1.0 / grid.y.d);
    let (w, l) = (L::W, L::W * NP);
    debug_assert!(gq + GP <= NP);
    let gq = gq.min(NP - GP);
    let mut st = Stencils::new();
    // A block's results, interleaved as the fields are, written out
    // field by field after the block (one plain copy loop per output
    // instead of a walk over every output per particle).
    let mut vb = [0.0; BLOCK * BATCH];
    let mut xb = [0.0; BLOCK * BATCH];
    let mut yb = [0.0; BLOCK * BATCH];
    for block in (0..out.len).step_by(BLOCK) {
        let bl = BLOCK.min(out.len - block);
        let band = (0, nys - S::SUPPORT);
        if GP > 0 {
            st.fill::<S, V, true>(vp, grid, stagger, pos, block, bl, dims, band);
        } else {
            st.fill::<S, V, false>(vp, grid, stagger, pos, block, bl, dims, band);
        }
        for k in 0..bl {
            let at0 = (st.j0[k] as usize * nxs + st.i0[k] as usize) * l;
            // Values: Σ_b wy (Σ_a wx f); derivatives: Σ_b wy (Σ_a dwx f)
            // and Σ_b dwy (Σ_a wx f).
            let mut acc = [L::zero(lp); NP];
            let mut sx = [L::zero(lp); GP];
            let mut sy = [L::zero(lp); GP];
            for b in 0..S::SUPPORT {
                let at = at0 + b * nxs * l;
                let mut r = [L::zero(lp); NP];
                let mut rx = [L::zero(lp); GP];
                for a in 0..S::SUPPORT {
                    let wa = L::splat(lp, st.wx[a][k]);
                    for q in 0..NP {
                        // SAFETY: in the grid (checked by the caller).
                        let f = unsafe { L::load_unchecked(lp, il, at + a * l + w * q) };
                        r[q] = r[q].add(wa.mul(f));
                    }
                    let dw = L::splat(lp, st.dwx[a][k]);
                    for t in 0..GP {
                        // SAFETY: as above; gq + t < NP.
                        let f = unsafe { L::load_unchecked(lp, il, at + a * l + w * (gq + t)) };
                        rx[t] = rx[t].add(dw.mul(f));
                    }
                }
                let wb = L::splat(lp, st.wy[b][k]);
                for q in 0..NP {
                    acc[q] = acc[q].add(wb.mul(r[q]));
                }
                let dw = L::splat(lp, st.dwy[b][k]);
                for t in 0..GP {
                    sx[t] = sx[t].add(wb.mul(rx[t]));
                    sy[t] = sy[t].add(dw.mul(r[gq + t]));
                }
            }
            for q in 0..NP {
                acc[q].store(&mut vb, k * l + w * q);
            }
            for t in 0..GP {
                sx[t].store(&mut xb, (k * GP + t) * w);
                sy[t].store(&mut yb, (k * GP + t) * w);
            }
        }
        for (q, o) in out.vals.iter_mut().enumerate() {
            // An empty output is a value not asked for.
            if let Some(o) = o.get_mut(block..block + bl) {
                for (k, o) in o.iter_mut().enumerate() {
                    *o = vb[k * l + q];
                }
            }
        }
        if GP > 0 {
            let g0 = out.g0;
            for (q, (ox, oy)) in out.gx.iter_mut().zip(out.gy.iter_mut()).enumerate() {
                // The lane of field g0 + q among the GP differentiated groups.
                let lane = g0 + q - w * gq;
                let (ox, oy) = (&mut ox[block..block + bl], &mut oy[block..block + bl]);
                for (k, (ox, oy)) in ox.iter_mut().zip(oy.iter_mut()).enumerate() {
                    *ox = xb[k * w * GP + lane] * idx;
                    *oy = yb[k * w * GP + lane] * idy;
                }
            }
        }
    }
}
