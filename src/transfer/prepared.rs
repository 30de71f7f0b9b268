//! Grid fields made ready once for many gathers: interleaved point by
//! point, a batch of fields to a buffer, or (a kernel's default) copied.

use super::lanes::{Loops, BATCH};
use crate::buffers::{cache_aligned, line_offset};
use crate::grid::Stagger;
use crate::simd::Avx2;
use rayon::prelude::*;
use std::ops::Range;

/// Grid fields made ready once for many gathers by
/// [`Transfers::prepare`](super::Transfers::prepare), then read by
/// [`Transfers::gather_prepared`](super::Transfers::gather_prepared) from
/// the caller's own loop over pieces of the particles. Reused from step to
/// step, it allocates only when the fields grow.
#[derive(Debug, Default)]
pub struct PreparedFields {
    stagger: Option<Stagger>,
    fields: usize,
    layout: Layout,
    /// The fields interleaved, [`BATCH`] per buffer
    /// ([`SplineTransfers`](super::SplineTransfers)).
    batches: Vec<Interleaved>,
    /// Plain copies (the trait's default implementation).
    copies: Vec<Vec<f64>>,
}

/// What a [`PreparedFields`] holds.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
enum Layout {
    /// Nothing prepared yet.
    #[default]
    None,
    /// Interleaved batches ([`PreparedFields::interleave`]).
    Interleaved,
    /// Plain copies ([`PreparedFields::keep_copies`]).
    Copies,
}

/// One batch of interleaved fields.
#[derive(Debug, Default)]
pub(super) struct Interleaved {
    buf: Vec<f64>,
    /// Values in use, `buf[at..at + len]` (`at` the first cache line).
    at: usize,
    len: usize,
    /// Fields, and groups of `loops.field_lanes()` lanes that hold them.
    pub(super) nq: usize,
    pub(super) np: usize,
    /// The loops that gather the batch (their lanes are its layout).
    pub(super) loops: Loops,
}

impl Interleaved {
    /// The interleaved values, `loops.field_lanes() * np` per grid point.
    pub(super) fn values(&self) -> &[f64] {
        &self.buf[self.at..self.at + self.len]
    }
}

impl PreparedFields {
    /// The lattice of the prepared fields (panics before any preparation).
    pub fn stagger(&self) -> Stagger {
        self.stagger
            .expect("gathering prepared fields needs Transfers::prepare first")
    }

    /// How many fields are prepared.
    pub fn len(&self) -> usize {
        self.fields
    }

    /// Whether no field is prepared.
    pub fn is_empty(&self) -> bool {
        self.fields == 0
    }

    /// Keeps plain copies of `fields`: what [`Transfers::prepare`] does by
    /// default, for a kernel with only the required methods (see
    /// [`PreparedFields::copies`]).
    ///
    /// [`Transfers::prepare`]: super::Transfers::prepare
    pub fn keep_copies(&mut self, stagger: Stagger, fields: &[&[f64]]) {
        self.stagger = Some(stagger);
        self.fields = fields.len();
        self.layout = Layout::Copies;
        self.batches.clear();
        self.copies.resize_with(fields.len(), Vec::new);
        for (c, f) in self.copies.iter_mut().zip(fields) {
            c.clear();
            c.extend_from_slice(f);
        }
    }

    /// The copies kept by [`PreparedFields::keep_copies`] (panics on
    /// fields prepared otherwise: interleaved by
    /// [`SplineTransfers`](super::SplineTransfers), read by a kernel that
    /// does not know that layout).
    pub fn copies(&self) -> Vec<&[f64]> {
        match self.layout {
            Layout::Copies => {}
            Layout::None => panic!("gathering prepared fields needs Transfers::prepare first"),
            Layout::Interleaved => panic!(
                "fields interleaved by SplineTransfers::prepare are gathered by SplineTransfers::gather_prepared, not by a kernel with the default gather_prepared"
            ),
        }
        self.copies.iter().map(|c| c.as_slice()).collect()
    }

    /// Interleaves `fields` (of one length), [`BATCH`] to a batch, each in
    /// the lanes of the loops [`Loops::choose`] picks for it with `avx2`,
    /// which then gather it.
    pub(super) fn interleave(&mut self, stagger: Stagger, fields: &[&[f64]], avx2: Option<Avx2>) {
        self.stagger = Some(stagger);
        self.fields = fields.len();
        self.layout = Layout::Interleaved;
        self.copies.clear();
        let nb = fields.len().div_ceil(BATCH);
        self.batches.resize_with(nb, Interleaved::default);
        for (batch, fields) in self.batches.iter_mut().zip(fields.chunks(BATCH)) {
            let nq = fields.len();
            let loops = Loops::choose(nq, avx2);
            let w = loops.field_lanes();
            let np = nq.div_ceil(w);
            batch.len = interleave(fields, w * np, &mut batch.buf).len();
            batch.at = line_offset(&batch.buf);
            (batch.nq, batch.np, batch.loops) = (nq, np, loops);
        }
    }

    /// The interleaved batches, if the fields are interleaved.
    pub(super) fn interleaved(&self) -> Option<&[Interleaved]> {
        (self.layout == Layout::Interleaved).then_some(&self.batches[..])
    }
}

/// Grid points per block of the interleaving loop.
const POINTS: usize = 4096;

/// Copies `fields` (at most [`BATCH`], all of one length) into `il`, `l`
/// values per grid point; lanes past the fields are zero.
/// Returns the copy, which starts on a cache line.
fn interleave<'a>(fields: &[&[f64]], l: usize, il: &'a mut Vec<f64>) -> &'a [f64] {
    let len = fields[0].len();
    // Every value of the window is written below.
    let il = cache_aligned(il, len * l);
    il.par_chunks_mut(l * POINTS)
        .enumerate()
        .for_each(|(c, block)| {
            let points = c * POINTS..c * POINTS + block.len() / l;
            match l {
                2 => interleave_block::<2>(fields, points, block),
                4 => interleave_block::<4>(fields, points, block),
                6 => interleave_block::<6>(fields, points, block),
                8 => interleave_block::<8>(fields, points, block),
                _ => unreachable!("lane groups of two or four, at most BATCH (8) lanes"),
            }
        });
    il
}

/// One block of [`interleave`]: point by point, so that each cache line
/// of the copy is written whole, at once (a field at a time would visit
/// every line once per field, from the second level of cache).
#[inline(always)]
fn interleave_block<const L: usize>(fields: &[&[f64]], points: Range<usize>, block: &mut [f64]) {
    debug_assert!(fields.len() <= L, "at most one field per lane");
    let mut cols = [&[][..]; L];
    for (c, f) in cols.iter_mut().zip(fields) {
        *c = &f[points.clone()];
    }
    let nq = fields.len();
    for (p, point) in block.chunks_exact_mut(L).enumerate() {
        for q in 0..L {
            point[q] = if q < nq { cols[q][p] } else { 0.0 };
        }
    }
}
