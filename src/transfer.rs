//! Particle ↔ grid transfers, generic over a one-dimensional interpolation
//! function and monomorphised per kernel.
//!
//! A kernel plugin hands the cycle a `Box<dyn Transfers>`: one virtual call
//! per step with whole arrays, forwarding to [`SplineTransfers<S>`], whose
//! per-particle loops are generic over the static [`Spline1D`] and inlined.
//! A user kernel implements [`Spline1D`] and returns
//! `Box::new(SplineTransfers::<MyKernel>::default())`.
//!
//! Determinism: deposits run over fixed chunks of [`CHUNK`] particles (a
//! number that depends on the particle count only, never on the thread
//! count); each chunk writes its own buffer covering the band of grid rows its
//! particles touch, and the buffers are summed into the output in chunk order.
//! Results are therefore bit-identical for any number of threads.

use crate::grid::{Grid, Stagger};
use rayon::prelude::*;
use std::fmt::Debug;
use std::marker::PhantomData;

/// Particles per deposit chunk.
pub const CHUNK: usize = 8192;

/// A tensor-product interpolation function in one dimension.
pub trait Spline1D: Send + Sync + Debug + 'static {
    /// Number of grid points a particle touches per axis (at most 4).
    const SUPPORT: usize;
    /// Base index, weights `W(xi - i)` and derivatives `dW/dxi` for the `SUPPORT` points.
    /// Entries past `SUPPORT` are zero.
    fn eval(xi: f64) -> (isize, [f64; 4], [f64; 4]);
}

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
    bufs: Vec<Vec<f64>>,
    bands: Vec<(usize, usize)>,
}

/// Whole-array transfer operations of a kernel (object safe).
pub trait Transfers: Send + Sync + Debug {
    /// Points per axis in the stencil.
    fn support(&self) -> usize;
    /// Deposits: `out[k][g] = Σ_p source_k[p] W(x_p - x_g)` over storage points `g`
    /// (ghost layers included; the caller folds them). Overwrites `out`.
    fn deposit(
        &self,
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        sources: &[Source],
        out: &mut [&mut [f64]],
        ws: &mut DepositWorkspace,
    );
    /// Interpolates: `out[k][p] = Σ_g field_k[g] W(x_p - x_g)`. Ghosts must be filled.
    fn gather(
        &self,
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        fields: &[&[f64]],
        out: &mut [&mut [f64]],
    );
    /// Gradient: `out_x[k][p] = Σ_g field_k[g] ∂W/∂x`, `out_y` likewise.
    fn gather_gradient(
        &self,
        grid: &Grid,
        stagger: Stagger,
        pos: (&[f64], &[f64]),
        fields: &[&[f64]],
        out_x: &mut [&mut [f64]],
        out_y: &mut [&mut [f64]],
    );
}

/// Transfers for any [`Spline1D`].
#[derive(Debug)]
pub struct SplineTransfers<S>(PhantomData<S>);

impl<S> Default for SplineTransfers<S> {
    fn default() -> Self {
        SplineTransfers(PhantomData)
    }
}

#[inline(always)]
fn clamp_base(b: isize, len: usize, support: usize) -> usize {
    b.clamp(0, (len - support) as isize) as usize
}

/// Splits every output slice into [`CHUNK`]-sized pieces, grouped per chunk.
fn chunked<'a>(outs: &'a mut [&mut [f64]], n: usize) -> Vec<Vec<&'a mut [f64]>> {
    let nchunks = n.div_ceil(CHUNK);
    let mut per_chunk: Vec<Vec<&mut [f64]>> = (0..nchunks).map(|_| Vec::new()).collect();
    for o in outs.iter_mut() {
        for (c, piece) in o[..n].chunks_mut(CHUNK).enumerate() {
            per_chunk[c].push(piece);
        }
    }
    per_chunk
}

impl<S: Spline1D> Transfers for SplineTransfers<S> {
    fn support(&self) -> usize {
        S::SUPPORT
    }

    fn deposit(
        &self,
        grid: &Grid,
        stagger: Stagger,
        (x, y): (&[f64], &[f64]),
        sources: &[Source],
        out: &mut [&mut [f64]],
        ws: &mut DepositWorkspace,
    ) {
        let n = x.len();
        let nq = sources.len();
        let (nxs, nys) = grid.dims(stagger);
        let nchunks = n.div_ceil(CHUNK);
        if ws.bufs.len() < nchunks {
            ws.bufs.resize_with(nchunks, Vec::new);
            ws.bands.resize(nchunks, (0, 0));
        }
        let (ax, ay) = (&grid.x, &grid.y);
        ws.bufs[..nchunks]
            .par_iter_mut()
            .zip(ws.bands[..nchunks].par_iter_mut())
            .enumerate()
            .for_each(|(c, (buf, band))| {
                let range = c * CHUNK..n.min((c + 1) * CHUNK);
                let (mut jmin, mut jmax) = (usize::MAX, 0);
                for p in range.clone() {
                    let j = clamp_base(S::eval(ay.coord(y[p], stagger)).0, nys, S::SUPPORT);
                    jmin = jmin.min(j);
                    jmax = jmax.max(j);
                }
                let rows = jmax + S::SUPPORT - jmin;
                let len = rows * nxs;
                buf.clear();
                buf.resize(nq * len, 0.0);
                for p in range {
                    let (bx, wx, _) = S::eval(ax.coord(x[p], stagger));
                    let (by, wy, _) = S::eval(ay.coord(y[p], stagger));
                    let i0 = clamp_base(bx, nxs, S::SUPPORT);
                    let j0 = clamp_base(by, nys, S::SUPPORT) - jmin;
                    for (q, src) in sources.iter().enumerate() {
                        let val = match src.scale {
                            Some(s) => src.values[p] * s[p],
                            None => src.values[p],
                        };
                        let bq = &mut buf[q * len..(q + 1) * len];
                        for b in 0..S::SUPPORT {
                            let wyv = wy[b] * val;
                            let row =
                                &mut bq[(j0 + b) * nxs + i0..(j0 + b) * nxs + i0 + S::SUPPORT];
                            for a in 0..S::SUPPORT {
                                row[a] += wx[a] * wyv;
                            }
                        }
                    }
                }
                *band = (jmin, rows);
            });
        let bufs = &ws.bufs[..nchunks];
        let bands = &ws.bands[..nchunks];
        for (q, o) in out.iter_mut().enumerate() {
            o.par_chunks_mut(nxs).enumerate().for_each(|(j, row)| {
                row.iter_mut().for_each(|v| *v = 0.0);
                for (buf, &(j0, rows)) in bufs.iter().zip(bands) {
                    if j >= j0 && j < j0 + rows {
                        let len = rows * nxs;
                        let src = &buf[q * len + (j - j0) * nxs..q * len + (j - j0 + 1) * nxs];
                        for (d, s) in row.iter_mut().zip(src) {
                            *d += s;
                        }
                    }
                }
            });
        }
    }

    fn gather(
        &self,
        grid: &Grid,
        stagger: Stagger,
        (x, y): (&[f64], &[f64]),
        fields: &[&[f64]],
        out: &mut [&mut [f64]],
    ) {
        let n = x.len();
        let (nxs, nys) = grid.dims(stagger);
        let (ax, ay) = (&grid.x, &grid.y);
        chunked(out, n)
            .into_par_iter()
            .enumerate()
            .for_each(|(c, mut outs)| {
                let start = c * CHUNK;
                for k in 0..outs[0].len() {
                    let p = start + k;
                    let (bx, wx, _) = S::eval(ax.coord(x[p], stagger));
                    let (by, wy, _) = S::eval(ay.coord(y[p], stagger));
                    let i0 = clamp_base(bx, nxs, S::SUPPORT);
                    let j0 = clamp_base(by, nys, S::SUPPORT);
                    for (f, o) in fields.iter().zip(outs.iter_mut()) {
                        let mut acc = 0.0;
                        for b in 0..S::SUPPORT {
                            let row = &f[(j0 + b) * nxs + i0..(j0 + b) * nxs + i0 + S::SUPPORT];
                            let mut r = 0.0;
                            for a in 0..S::SUPPORT {
                                r += wx[a] * row[a];
                            }
                            acc += wy[b] * r;
                        }
                        o[k] = acc;
                    }
                }
            });
    }

    fn gather_gradient(
        &self,
        grid: &Grid,
        stagger: Stagger,
        (x, y): (&[f64], &[f64]),
        fields: &[&[f64]],
        out_x: &mut [&mut [f64]],
        out_y: &mut [&mut [f64]],
    ) {
        let n = x.len();
        let (nxs, nys) = grid.dims(stagger);
        let (ax, ay) = (&grid.x, &grid.y);
        let (idx, idy) = (1.0 / ax.d, 1.0 / ay.d);
        chunked(out_x, n)
            .into_par_iter()
            .zip(chunked(out_y, n).into_par_iter())
            .enumerate()
            .for_each(|(c, (mut gx, mut gy))| {
                let start = c * CHUNK;
                for k in 0..gx[0].len() {
                    let p = start + k;
                    let (bx, wx, dwx) = S::eval(ax.coord(x[p], stagger));
                    let (by, wy, dwy) = S::eval(ay.coord(y[p], stagger));
                    let i0 = clamp_base(bx, nxs, S::SUPPORT);
                    let j0 = clamp_base(by, nys, S::SUPPORT);
                    for (q, f) in fields.iter().enumerate() {
                        let (mut sx, mut sy) = (0.0, 0.0);
                        for b in 0..S::SUPPORT {
                            let row = &f[(j0 + b) * nxs + i0..(j0 + b) * nxs + i0 + S::SUPPORT];
                            let (mut rx, mut ry) = (0.0, 0.0);
                            for a in 0..S::SUPPORT {
                                rx += dwx[a] * row[a];
                                ry += wx[a] * row[a];
                            }
                            sx += wy[b] * rx;
                            sy += dwy[b] * ry;
                        }
                        gx[q][k] = sx * idx;
                        gy[q][k] = sy * idy;
                    }
                }
            });
    }
}
