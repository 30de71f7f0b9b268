//! The object-safe interface of a kernel's transfers: what the cycle
//! calls, once per step, with whole arrays.

use super::deposit::{DepositWorkspace, Source};
use super::prepared::PreparedFields;
use crate::grid::{Grid, Stagger};
use std::fmt::Debug;

/// Whole-array transfer operations of a kernel (object safe).
pub trait Transfers: Send + Sync + Debug {
    /// Points per axis in the stencil.
    fn support(&self) -> usize;
    /// The weights' second moment about the particle per axis, in cells²,
    /// where it does not depend on the particle's position
    /// ([`Spline1D::SECOND_MOMENT`](super::Spline1D::SECOND_MOMENT));
    /// `None` (the default) otherwise.
    fn second_moment(&self) -> Option<f64> {
        None
    }
    /// Deposits: `out[k][g] = Σ_p source_k[p] W(x_p - x_g)` over storage points `g`
    /// (ghost layers included; the caller folds them). Overwrites `out`.
    ///
    /// # Panics
    /// Unless there is one output per source, each with one value per
    /// point of the lattice (`grid.len(stagger)`).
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
    /// Values of the first `out.len()` fields (an empty output is a value
    /// not asked for) and gradients of the `out_x.len()` fields from
    /// `grad_from` on, in one pass over the particles (the default calls
    /// [`Transfers::gather`] and [`Transfers::gather_gradient`]). The values
    /// and gradients equal those of the separate calls.
    #[allow(clippy::too_many_arguments)]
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
        for (f, o) in fields.iter().zip(out.iter_mut()) {
            if !o.is_empty() {
                self.gather(grid, stagger, pos, &[f], &mut [&mut **o]);
            }
        }
        let g = &fields[grad_from..grad_from + out_x.len()];
        self.gather_gradient(grid, stagger, pos, g, out_x, out_y);
    }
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
    /// Makes `fields` ready for [`Transfers::gather_prepared`], which a
    /// caller then runs on pieces of the particles from its own parallel
    /// loop (so that it can use each piece's values while they are in
    /// cache). The default keeps plain copies.
    fn prepare(&self, grid: &Grid, stagger: Stagger, fields: &[&[f64]], out: &mut PreparedFields) {
        let _ = grid;
        out.keep_copies(stagger, fields);
    }
    /// [`Transfers::gather_with_gradient`] of prepared fields for the
    /// particles at `pos` (a piece of them, typically), on this thread.
    /// The default calls `gather_with_gradient` on the copies.
    #[allow(clippy::too_many_arguments)]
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
        let copies = fields.copies();
        let st = fields.stagger();
        self.gather_with_gradient(grid, st, pos, &copies, out, grad_from, out_x, out_y);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Axis, Boundary};
    use crate::plugins::kernel::Quadratic;
    use crate::transfer::SplineTransfers;

    /// A kernel with only the required methods, as a user's might be.
    #[derive(Debug)]
    struct Bare(SplineTransfers<Quadratic>);

    impl Transfers for Bare {
        fn support(&self) -> usize {
            self.0.support()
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
            self.0.deposit(grid, stagger, pos, sources, out, ws)
        }
        fn gather(
            &self,
            grid: &Grid,
            stagger: Stagger,
            pos: (&[f64], &[f64]),
            fields: &[&[f64]],
            out: &mut [&mut [f64]],
        ) {
            self.0.gather(grid, stagger, pos, fields, out)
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
            self.0
                .gather_gradient(grid, stagger, pos, fields, out_x, out_y)
        }
    }

    /// Fields interleaved by one kernel and read by a kernel that only has
    /// the default `gather_prepared` stop with a message, not wrong values.
    #[test]
    #[should_panic(expected = "fields interleaved by SplineTransfers::prepare")]
    fn interleaved_fields_read_by_a_default_kernel_are_refused() {
        let grid = Grid::new(
            Axis::new(4, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
            Axis::new(4, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
        );
        let f = grid.field(Stagger::Node);
        let mut prep = PreparedFields::default();
        SplineTransfers::<Quadratic>::default().prepare(&grid, Stagger::Node, &[&f], &mut prep);
        let (x, y) = (vec![0.3; 5], vec![0.6; 5]);
        let mut out = vec![0.0; 5];
        Bare(SplineTransfers::default()).gather_prepared(
            &grid,
            &prep,
            (&x, &y),
            &mut [&mut out],
            0,
            &mut [],
            &mut [],
        );
    }

    /// Prepared fields gathered piece by piece give the bits of one whole
    /// gather, with the interleaved preparation and with the trait's
    /// default (plain copies), on both lattices.
    #[test]
    fn prepared_gathers_by_pieces_equal_one_whole_gather() {
        let grid = Grid::new(
            Axis::new(12, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
            Axis::new(9, -0.5, 0.4, Boundary::Wall, Boundary::Outflow),
        );
        let n = 3001;
        let wave = |k: usize, a: f64| (a * k as f64).sin();
        let x: Vec<f64> = (0..n).map(|k| 0.5 + 0.55 * wave(k, 0.37)).collect();
        let y: Vec<f64> = (0..n).map(|k| -0.05 + 0.5 * wave(k, 0.61)).collect();
        let kernels: [&dyn Transfers; 2] = [
            &SplineTransfers::<Quadratic>::default(),
            &Bare(SplineTransfers::default()),
        ];
        for st in [Stagger::Node, Stagger::Cell] {
            let len = grid.field(st).len();
            let fields: Vec<Vec<f64>> = (0..5)
                .map(|q| (0..len).map(|g| wave(g + 7 * q, 0.23)).collect())
                .collect();
            let fields: Vec<&[f64]> = fields.iter().map(|f| f.as_slice()).collect();
            // Values of the first three, gradients of the last two.
            let gather = |t: &dyn Transfers, piece: Option<usize>| -> Vec<Vec<f64>> {
                let mut o: Vec<Vec<f64>> = vec![vec![0.0; n]; 7];
                let mut prep = PreparedFields::default();
                t.prepare(&grid, st, &fields, &mut prep);
                let step = piece.unwrap_or(n);
                for start in (0..n).step_by(step) {
                    let r = start..n.min(start + step);
                    let mut parts: Vec<&mut [f64]> =
                        o.iter_mut().map(|o| &mut o[r.clone()]).collect();
                    let (vals, grads) = parts.split_at_mut(3);
                    let (gx, gy) = grads.split_at_mut(2);
                    let pos = (&x[r.clone()], &y[r]);
                    match piece {
                        Some(_) => t.gather_prepared(&grid, &prep, pos, vals, 3, gx, gy),
                        None => t.gather_with_gradient(&grid, st, pos, &fields, vals, 3, gx, gy),
                    }
                }
                o
            };
            let bits =
                |a: &[Vec<f64>]| -> Vec<u64> { a.iter().flatten().map(|v| v.to_bits()).collect() };
            let whole = bits(&gather(kernels[0], None));
            for t in kernels {
                for piece in [64, 700, n] {
                    assert_eq!(
                        bits(&gather(t, Some(piece))),
                        whole,
                        "{st:?}, {t:?}, pieces of {piece}"
                    );
                }
            }
        }
    }
}
