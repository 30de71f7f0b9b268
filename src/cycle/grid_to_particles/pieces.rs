//! One piece of the grid → particle pass: its slices of the particle
//! columns, its thread's increment buffers, and the work done on it while
//! it is in cache (gathers, FLIP update, and the fused volume update and
//! moves).

use super::fields::NodeLayout;
use super::flip::FlipRule;
use crate::buffers::with_reusable;
use crate::cycle::affine::AffineRule;
use crate::cycle::push::{push_piece, Moved};
use crate::cycle::timing::{PassClock, Phase};
use crate::grid::Grid;
use crate::plugins::volume::VolumePieces;
#[cfg(doc)]
use crate::scenario::Integration;
use crate::transfer::{PreparedFields, Transfers};

/// Particles per piece of the grid → particle pass: small enough that a
/// piece's increments stay in cache, large enough to share two threads'
/// work evenly.
pub(crate) const G2P_PIECE: usize = 2048;

/// One piece's slices: positions, push flags, velocity and energy, the
/// node velocity at the particles, the velocity gradient (each empty where
/// the pass keeps it in the piece's own buffers, or does not need it).
pub(super) type Piece<'a> = (
    [&'a mut [f64]; 2],
    &'a mut [bool],
    [&'a mut [f64]; 3],
    [&'a mut [f64]; 2],
    [&'a mut [f64]; 4],
);

/// Which of a piece's buffers a step needs: the heat, the gradient of a
/// volume update done in the piece, the node velocity of moves done there,
/// and how many moment fields the affine transfer gathers (0, 4 or 8).
pub(super) type PieceNeeds = (bool, bool, bool, usize);

thread_local! {
    /// This thread's increments of the grid → particle pass, kept from step
    /// to step (no allocation once they have grown).
    static INCREMENTS: std::cell::RefCell<PieceIncrements> =
        std::cell::RefCell::new(PieceIncrements::default());
}

/// One thread's increments of a piece of particles: node velocity change,
/// cell work, viscous work, heat, the velocity gradient of a volume update
/// done piece by piece, and the node velocity of moves done there.
#[derive(Debug, Default)]
struct PieceIncrements {
    du: Vec<f64>,
    dv: Vec<f64>,
    de: Vec<f64>,
    dq: Vec<f64>,
    heat: Vec<f64>,
    grad: [Vec<f64>; 4],
    ul: Vec<f64>,
    vl: Vec<f64>,
    /// The affine transfer's gathered moments (see `NodeLayout::moments_at`).
    moments: [Vec<f64>; 8],
}

impl PieceIncrements {
    /// Sized for a piece of `len` particles and the pass's needs. Sized
    /// once for a whole piece on every thread ([`size_every_thread`]), the
    /// buffers never grow again.
    fn resize(&mut self, len: usize, (heat, grad, push, moments): PieceNeeds) {
        for a in [&mut self.du, &mut self.dv, &mut self.de, &mut self.dq] {
            a.resize(len, 0.0);
        }
        self.heat.resize(if heat { len } else { 0 }, 0.0);
        for g in &mut self.grad {
            g.resize(if grad { len } else { 0 }, 0.0);
        }
        for a in [&mut self.ul, &mut self.vl] {
            a.resize(if push { len } else { 0 }, 0.0);
        }
        for (k, m) in self.moments.iter_mut().enumerate() {
            m.resize(if k < moments { len } else { 0 }, 0.0);
        }
    }
}

/// Sizes every pool thread's piece buffers for `needs`, unless `sized`
/// says they already are for this pool: no step later allocates for them,
/// whichever threads its pieces happen to run on.
pub(super) fn size_every_thread(needs: PieceNeeds, sized: &mut Option<(usize, PieceNeeds)>) {
    let pool = (rayon::current_num_threads(), needs);
    if *sized != Some(pool) {
        rayon::broadcast(|_| {
            with_reusable(&INCREMENTS, |inc| inc.resize(G2P_PIECE, needs));
        });
        *sized = Some(pool);
    }
}

/// What the pass found in its pieces: the first particle that failed its
/// health check, the first the volume update failed (with the value to
/// report), and what the moves found.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct PieceOutcome {
    pub(super) first_bad: Option<usize>,
    pub(super) volume_bad: Option<(usize, f64)>,
    pub(super) moved: Moved,
}

impl PieceOutcome {
    /// The outcome of two sets of pieces: the first particle of each kind
    /// (None when none), the moves added up.
    pub(super) fn merge(a: PieceOutcome, b: PieceOutcome) -> PieceOutcome {
        PieceOutcome {
            first_bad: a.first_bad.into_iter().chain(b.first_bad).min(),
            volume_bad: a
                .volume_bad
                .into_iter()
                .chain(b.volume_bad)
                .min_by_key(|f: &(usize, f64)| f.0),
            moved: Moved::merge(a.moved, b.moved),
        }
    }
}

/// What every piece of one pass shares.
pub(super) struct PassShared<'a> {
    pub(super) grid: &'a Grid,
    pub(super) transfers: &'a dyn Transfers,
    pub(super) node_fields: &'a PreparedFields,
    pub(super) cell_fields: &'a PreparedFields,
    pub(super) layout: NodeLayout,
    pub(super) rule: FlipRule,
    pub(super) dt: f64,
    /// The volume update done in the pieces, if the plan fuses it.
    pub(super) volume: Option<&'a dyn VolumePieces>,
    /// Whether the pieces are moved too.
    pub(super) push: bool,
    /// Whether the particles drift with the time-centred node velocity
    /// `(uⁿ + u^L)/2` ([`Integration::Midpoint`]) rather than `u^L`.
    pub(super) centred_drift: bool,
    /// The affine transfer, when the particles carry one: its columns are
    /// the four after the volume update's in each piece's columns.
    pub(super) affine: Option<AffineRule>,
    pub(super) needs: PieceNeeds,
    pub(super) clock: &'a PassClock,
}

impl PassShared<'_> {
    /// Runs piece `c` (particles from `c * G2P_PIECE` on), with its slices
    /// and its plugin columns (the volume update's, then the affine
    /// transfer's), on this thread's increments (fresh
    /// ones when this thread is already inside a piece: one run while it
    /// waited inside a user kernel's parallel gather).
    pub(super) fn run(&self, c: usize, piece: Piece, vcols: &mut [&mut [f64]]) -> PieceOutcome {
        with_reusable(&INCREMENTS, |inc| {
            self.clock.piece(|| self.run_with(c, piece, vcols, inc))
        })
    }

    fn run_with(
        &self,
        c: usize,
        ([x, y], keep, [u, v, e], [ul, vl], grad): Piece,
        vcols: &mut [&mut [f64]],
        inc: &mut PieceIncrements,
    ) -> PieceOutcome {
        let (grid, transfers, layout) = (self.grid, self.transfers, self.layout);
        let start = c * G2P_PIECE;
        let pos = (&*x, &*y);
        inc.resize(u.len(), self.needs);
        let PieceIncrements {
            du,
            dv,
            de,
            dq,
            heat: heat_p,
            grad: local_grad,
            ul: ul_p,
            vl: vl_p,
            moments,
        } = inc;
        let (ul, vl) = if self.push {
            (&mut ul_p[..], &mut vl_p[..])
        } else {
            (ul, vl)
        };
        {
            let mut vals: [&mut [f64]; 15] = Default::default();
            [vals[0], vals[1], vals[2], vals[3]] = [&mut *ul, &mut *vl, &mut *du, &mut *dv];
            if let Some(h) = layout.heat_at {
                vals[h] = heat_p;
            }
            if let Some(at) = layout.moments_at {
                for (k, m) in moments.iter_mut().enumerate() {
                    if !m.is_empty() {
                        vals[at + k] = m;
                    }
                }
            }
            // The gradient into this piece's buffers for a volume update
            // done here, else into the whole arrays.
            let [ux, uy, vx, vy] = if self.volume.is_some() {
                let [a, b, c, d] = local_grad;
                [&mut a[..], b, c, d]
            } else {
                grad
            };
            let (mut gx, mut gy) = ([ux, vx], [uy, vy]);
            let ng = layout.gradients;
            transfers.gather_prepared(
                grid,
                self.node_fields,
                pos,
                &mut vals[..layout.fields],
                layout.grad_from,
                &mut gx[..ng],
                &mut gy[..ng],
            );
        }
        transfers.gather_prepared(
            grid,
            self.cell_fields,
            pos,
            &mut [de, dq],
            0,
            &mut [],
            &mut [],
        );
        let (vcols, affine_columns) =
            vcols.split_at_mut(vcols.len() - if self.affine.is_some() { 4 } else { 0 });
        let m = moments.each_ref().map(|m| m.as_slice());
        if let (Some(a), false) = (self.affine, m[4].is_empty()) {
            let c = std::array::from_fn(|k| &*affine_columns[k]);
            let mk = [m[4], m[5], m[6], m[7]];
            a.heat([&*x, &*y], c, [&du[..], &dv[..]], mk, heat_p);
        }
        let flow = [&mut *u, &mut *v, &mut *e];
        let node = [&*ul, &*vl];
        // (The heat buffer is empty where there is no heat.)
        let first_bad = self
            .rule
            .apply(flow, node, [&du[..], dv, de, dq], heat_p)
            .map(|i| start + i);
        if let Some(a) = self.affine {
            let [c0, c1, c2, c3] = affine_columns else {
                unreachable!("four columns of C_p")
            };
            a.update(
                [&*x, &*y],
                [&*ul, &*vl],
                [m[0], m[1], m[2], m[3]],
                [c0, c1, c2, c3],
            );
        }
        if self.centred_drift {
            // (uⁿ + u^L)/2 at the particle is u^L − Δu/2 there: the
            // gather is linear.
            for (w, d) in ul.iter_mut().zip(&du[..]) {
                *w -= 0.5 * d;
            }
            for (w, d) in vl.iter_mut().zip(&dv[..]) {
                *w -= 0.5 * d;
            }
        }
        let mut volume_bad = None;
        if let Some(vp) = self.volume {
            let [a, b, c, d] = &*local_grad;
            volume_bad = self.clock.part(Phase::Volume, || {
                vp.update_piece(self.dt, start, [a, b, c, d], vcols)
            });
        }
        // The moves, unless the piece failed (the step stops, and the
        // error names the particle where it was).
        let mut moved = Moved::default();
        if self.push && first_bad.is_none() && volume_bad.is_none() {
            moved = self.clock.part(Phase::Push, || {
                push_piece(self.dt, grid, [x, y], [u, v], [ul, vl], keep)
            });
        }
        PieceOutcome {
            first_bad,
            volume_bad,
            moved,
        }
    }
}
