//! Grid → particles: the FLIP increments of velocity and energy (with the
//! PIC blend), in one pass over pieces of particles that also runs the
//! volume update and the push's moves where the step's plan fuses them.
//!
//! The node and cell fields are prepared once (`fields.rs`); then each
//! piece of 2048 particles (`G2P_PIECE`) is gathered and updated while its
//! increments are in cache (`pieces.rs`; they never make a whole-particle
//! array). A fused volume update runs on the piece right after, with the
//! piece's velocity gradient, and fused moves after that.

mod fields;
mod flip;
mod pieces;

pub(crate) use pieces::G2P_PIECE;

use super::plan::{volume_pieces, VolumePlacement};
use super::push::Moved;
use super::timing::{PassClock, Phase};
use super::Simulation;
use crate::buffers::{chunked, pieces_of, recycle};
use crate::error::SimulationError;
use crate::particles::{Column, FlowMut, Particles};
use crate::scenario::{EnergyShare, Integration};
use crate::state::FloorCounts;
use fields::{FieldNeeds, FieldWork};
use flip::{healthy, FlipRule};
use pieces::{size_every_thread, PassShared, Piece, PieceNeeds, PieceOutcome};
use rayon::prelude::*;
use std::time::Instant;

/// The pass's work arrays, kept from step to step so that a warm step
/// allocates nothing.
#[derive(Debug, Default)]
pub(crate) struct G2pWorkspace {
    /// The end-of-step node velocity at the particles, for a push after the
    /// pass (empty when the moves are fused).
    pub(super) ul: Vec<f64>,
    pub(super) vl: Vec<f64>,
    /// The velocity gradient at the particles for a whole-array volume
    /// update after the pass: ∂u/∂x, ∂u/∂y, ∂v/∂x, ∂v/∂y (else empty).
    grad: [Vec<f64>; 4],
    /// Which particles stay, for the push.
    pub(super) keep: Vec<bool>,
    /// The plugin columns the pieces update: the volume update's, then the
    /// affine transfer's.
    columns: Vec<Column>,
    fields: FieldWork,
    /// The pool size and piece needs every thread's piece buffers were
    /// last sized for.
    pieces_sized: Option<(usize, PieceNeeds)>,
    /// The pass's lists of column pieces, kept empty between steps (see
    /// [`crate::buffers::recycle`]): the plugin columns the pieces update
    /// (the volume update's, then the affine transfer's), the pieces, and
    /// those columns of every piece.
    volume_columns: Vec<&'static mut [f64]>,
    pieces: Vec<Piece<'static>>,
    piece_columns: Vec<&'static mut [f64]>,
}

impl G2pWorkspace {
    /// The velocity gradient the pass kept for a whole-array volume update.
    pub(super) fn gradient(&self) -> [&[f64]; 4] {
        let [a, b, c, d] = &self.grad;
        [a.as_slice(), b, c, d]
    }
}

impl Simulation {
    /// Runs the pass over `dt`. Returns, when the plan fuses the moves, what
    /// they found, for [`Simulation::finish_push`].
    ///
    /// On an error the state is a partial step, further on than the
    /// phases one after the other would leave it: the volume columns (and
    /// the affine transfer's `C_p`) of every piece have been advanced, and
    /// with fused moves every piece
    /// without a failed particle has moved (the error itself, and the failed
    /// particle's position in it, are those of the phases one after the
    /// other).
    pub(super) fn grid_to_particles(&mut self, dt: f64) -> Result<Option<Moved>, SimulationError> {
        let start = Instant::now();
        let n = self.particles.len();
        let push = self.plan.push_in_pass;
        let volume = match self.plan.volume {
            VolumePlacement::InPass => Some(
                self.volume
                    .as_deref()
                    .and_then(volume_pieces)
                    .expect("the plan fuses a volume update with a per-piece form"),
            ),
            _ => None,
        };
        let gradient = self
            .volume
            .as_ref()
            .and_then(|v| v.wants_velocity_gradient());
        let rule_affine = self.affine.as_ref().map(|a| a.rule);
        let w = &mut self.g2p;
        // The node velocity at the particles, for the push: in each piece's
        // own buffer when the moves are fused, else whole arrays; the
        // velocity gradient likewise for the volume update.
        for a in [&mut w.ul, &mut w.vl] {
            a.resize(if push { 0 } else { n }, 0.0);
        }
        for g in &mut w.grad {
            g.resize(
                if gradient.is_some() && volume.is_none() {
                    n
                } else {
                    0
                },
                0.0,
            );
        }
        let s = &self.state;
        let (grid, transfers) = (&self.grid, self.transfers.as_ref());
        let needs = FieldNeeds {
            gradient,
            kinetic_heat: self.heat_kinetic_deficit,
            energy_share: self.energy_share,
            affine: rule_affine.map(|r| r.centre),
        };
        let layout = fields::prepare(grid, transfers, s, needs, &mut w.fields);
        let rule = FlipRule {
            pic: self.pic_fraction,
            floor: self.floors.and_then(|f| f.specific_energy).unwrap_or(0.0),
            adiabatic: self.energy_share == EnergyShare::Adiabatic,
            kinetic_heat: self.heat_kinetic_deficit,
        };
        let piece_needs = (
            layout.heat_at.is_some(),
            volume.is_some(),
            push,
            layout.moments,
        );
        size_every_thread(piece_needs, &mut w.pieces_sized);
        // The lists of pieces (recycled: no allocation once grown).
        let mut vcols = recycle(std::mem::take(&mut w.volume_columns));
        let mut pieces: Vec<Piece> = recycle(std::mem::take(&mut w.pieces));
        let mut piece_columns = recycle(std::mem::take(&mut w.piece_columns));
        // The volume update's columns, then the affine transfer's.
        w.columns.clear();
        w.columns
            .extend_from_slice(volume.map_or(&[][..], |v| v.columns()));
        if let Some(a) = &self.affine {
            w.columns.extend_from_slice(&a.columns);
        }
        let FlowMut {
            position: [px, py],
            flow: [pu, pv, pe],
        } = self.particles.flow_and_columns_mut(&w.columns, &mut vcols);
        w.keep.clear();
        w.keep.resize(if push { n } else { 0 }, true);
        {
            // (`pieces_of` gives empty pieces past a column's end: every
            // column holds a value per particle, or none.)
            debug_assert!([&px, &py, &pu, &pv, &pe].iter().all(|c| c.len() == n));
            debug_assert!([&w.ul, &w.vl]
                .into_iter()
                .chain(&w.grad)
                .all(|c| c.is_empty() || c.len() == n));
            debug_assert!(w.keep.is_empty() || w.keep.len() == n);
            let mut keep = pieces_of(&mut w.keep, G2P_PIECE);
            let [mut x, mut y, mut u, mut v, mut e] =
                [px, py, pu, pv, pe].map(|c| pieces_of(c, G2P_PIECE));
            let [mut ul, mut vl] = [&mut w.ul, &mut w.vl].map(|c| pieces_of(c, G2P_PIECE));
            let [gux, guy, gvx, gvy] = &mut w.grad;
            let mut g = [gux, guy, gvx, gvy].map(|g| pieces_of(g, G2P_PIECE));
            pieces.extend((0..n.div_ceil(G2P_PIECE)).map(|_| {
                fn next<'a, T: 'a>(i: &mut impl Iterator<Item = &'a mut [T]>) -> &'a mut [T] {
                    i.next().expect("pieces for ever")
                }
                let [ux, uy, vx, vy] = &mut g;
                (
                    [next(&mut x), next(&mut y)],
                    next(&mut keep),
                    [next(&mut u), next(&mut v), next(&mut e)],
                    [next(&mut ul), next(&mut vl)],
                    [next(ux), next(uy), next(vx), next(vy)],
                )
            }));
        }
        let ncols = vcols.len();
        let stride = chunked(&mut vcols, n, G2P_PIECE, &mut piece_columns);
        let clock = PassClock::new(Phase::Volume, Phase::Push);
        let shared = PassShared {
            grid,
            transfers,
            node_fields: &w.fields.node_fields,
            cell_fields: &w.fields.cell_fields,
            layout,
            rule,
            dt,
            volume,
            push,
            centred_drift: self.integration == Integration::Midpoint,
            affine: rule_affine,
            needs: piece_needs,
            clock: &clock,
        };
        // The update and the health check in one pass.
        let outcome = pieces
            .par_drain(..)
            .zip(piece_columns.par_chunks_mut(stride))
            .enumerate()
            .map(|(c, (piece, vcols))| shared.run(c, piece, &mut vcols[..ncols]))
            .reduce(PieceOutcome::default, PieceOutcome::merge);
        w.pieces = recycle(pieces);
        w.piece_columns = recycle(piece_columns);
        w.volume_columns = recycle(vcols);
        let mut bad = outcome.first_bad;
        if bad.is_some() && rule.floor > 0.0 {
            bad = repair_energy_floor(&mut self.particles, &mut self.floor_counts, rule.floor);
        }
        self.phases.add_pass(Phase::GridToParticles, start, clock);
        if let Some(k) = bad {
            let p = &self.particles;
            let (q, v) = if !p.e[k].is_finite() || p.e[k] <= 0.0 {
                ("specific internal energy", p.e[k])
            } else {
                ("velocity", p.u[k].hypot(p.v[k]))
            };
            return Err(self.fail(
                format!("particle {k} at ({:.4}, {:.4})", p.x[k], p.y[k]),
                q,
                v,
                "an explicit step too large for the flow, or a near-vacuum region: lower the CFL number, raise the artificial viscosity, or set floors.specific_energy",
            ));
        }
        if let (Some((k, value)), Some(vp)) = (outcome.volume_bad, volume) {
            return Err(vp.failure(self.step, self.time, &self.particles, k, value));
        }
        Ok(push.then_some(outcome.moved))
    }
}

/// The scenario asked for an energy floor: raises every finite particle
/// below it (counted, with the energy added, in `counts`). Returns the
/// first particle that is not finite, which still fails.
fn repair_energy_floor(p: &mut Particles, counts: &mut FloorCounts, floor: f64) -> Option<usize> {
    for k in 0..p.len() {
        if healthy(p.e[k], p.u[k], p.v[k], floor) {
            continue;
        }
        if p.e[k].is_finite() && p.u[k].is_finite() && p.v[k].is_finite() {
            counts.energy_added += p.m[k] * (floor - p.e[k]);
            p.e[k] = floor;
            counts.specific_energy += 1;
        } else {
            return Some(k);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cycle::plan::StepPlan;
    use crate::grid::Stagger;
    use crate::plugins::volume::{GradientVelocity, VolumeContext, VolumeRuntime};

    /// The grid → particle pass gives, bit for bit as plain gathers and the
    /// plain FLIP update would: the node velocity, the particles' velocity
    /// and energy, and the volume update's columns (done in the pass's
    /// pieces, and, for an update without a per-piece form, after the pass
    /// from the whole gradient arrays, which are checked too). Both
    /// velocities, with and without the heat field (the four field layouts
    /// of `interpolate_to_particles`).
    #[test]
    fn the_node_gather_gives_the_volume_update_its_velocity_gradient() {
        use crate::scenario::Scenario;
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/scenarios/kelvin_helmholtz.json"
        );
        let text = std::fs::read_to_string(path).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for (velocity, heat, whole) in [
            ("time_centred", true, false),
            ("time_centred", false, false),
            ("end_of_step", true, false),
            ("end_of_step", false, false),
            ("time_centred", false, true),
            ("end_of_step", true, true),
        ] {
            {
                let sets = [
                    // 4096 particles: two pieces of the grid → particle step.
                    "grid.nx=32".to_string(),
                    "grid.ny=32".to_string(),
                    format!("volume.velocity=\"{velocity}\""),
                    format!("particles.heat_kinetic_deficit={heat}"),
                ];
                let loaded = Scenario::from_text(&text, "kh", &sets).unwrap();
                let mut sim = Simulation::new(&loaded.scenario).unwrap();
                if whole {
                    // An update without a per-piece form.
                    let v = sim.volume.take().unwrap();
                    sim.volume = Some(Box::new(Whole(v)));
                }
                // The moves after the pass, to compare its node velocity.
                sim.plan =
                    StepPlan::for_scene(sim.volume.as_deref(), false, false).with_push_after_pass();
                sim.step(1.0).unwrap(); // so that u^n and u^{n+1} differ
                                        // The first half of the next step, by hand.
                sim.refresh_grid().unwrap();
                sim.grid_current = false;
                let dt = sim.time_step(1.0).unwrap();
                sim.solver.advance(&sim.grid, &mut sim.state, dt);
                let before = sim.particles.clone();
                sim.grid_to_particles(dt).unwrap();
                assert_eq!(sim.plan.volume == VolumePlacement::InPass, !whole);
                if whole {
                    // As the step does after the pass.
                    let [a, b, c, d] = &sim.g2p.grad;
                    let ctx = VolumeContext {
                        grid: &sim.grid,
                        transfers: sim.transfers.as_ref(),
                        state: &sim.state,
                        dt,
                        step: sim.step,
                        time: sim.time,
                        velocity_gradient: Some([a, b, c, d]),
                    };
                    sim.volume
                        .as_mut()
                        .unwrap()
                        .update(&ctx, &mut sim.particles)
                        .unwrap();
                }
                let (s, p, t) = (&sim.state, &sim.particles, sim.transfers.as_ref());
                let n = p.len();
                let pos = (p.x.as_slice(), p.y.as_slice());
                let (fu, fv): (Vec<f64>, Vec<f64>) = if velocity == "time_centred" {
                    (
                        s.node_u
                            .iter()
                            .zip(&s.node_ul)
                            .map(|(a, b)| 0.5 * (a + b))
                            .collect(),
                        s.node_v
                            .iter()
                            .zip(&s.node_vl)
                            .map(|(a, b)| 0.5 * (a + b))
                            .collect(),
                    )
                } else {
                    (s.node_ul.clone(), s.node_vl.clone())
                };
                let mut g: Vec<Vec<f64>> = vec![vec![0.0; n]; 4];
                let [ux, uy, vx, vy] = &mut g[..] else {
                    unreachable!()
                };
                t.gather_gradient(
                    &sim.grid,
                    Stagger::Node,
                    pos,
                    &[&fu, &fv],
                    &mut [ux, vx],
                    &mut [uy, vy],
                );
                // The whole gradient arrays: filled for an update without a
                // per-piece form, else not kept.
                for (k, g) in g.iter().enumerate() {
                    let want = if whole { bits(g) } else { Vec::new() };
                    assert_eq!(
                        bits(&sim.g2p.grad[k]),
                        want,
                        "{velocity}, heat {heat}: gradient {k}"
                    );
                }
                // The deformation gradient's columns (updated in the pass's
                // pieces, or after it) equal the whole update's given the
                // plain gradient.
                let mut expect = before.clone();
                let ctx = VolumeContext {
                    grid: &sim.grid,
                    transfers: t,
                    state: s,
                    dt,
                    step: sim.step,
                    time: sim.time,
                    velocity_gradient: Some([&g[0], &g[1], &g[2], &g[3]]),
                };
                sim.volume
                    .as_mut()
                    .unwrap()
                    .update(&ctx, &mut expect)
                    .unwrap();
                let p = &sim.particles;
                let mut columns = 0;
                for ((name, got), (_, want)) in p.columns().zip(expect.columns()) {
                    let differs = bits(got).iter().zip(bits(want)).position(|(a, b)| *a != b);
                    assert_eq!(
                        differs, None,
                        "{velocity}, heat {heat}, whole {whole}: column {name}, first particle that differs"
                    );
                    columns += 1;
                }
                assert!(columns >= 7, "the deformation gradient's columns");
                // The node and cell values, and the FLIP update done plainly.
                let (w, f) = (&sim.g2p, &sim.g2p.fields);
                let mut v: Vec<Vec<f64>> = vec![vec![0.0; n]; 7];
                let [a, b, c, d, de, dq, h] = &mut v[..] else {
                    unreachable!()
                };
                let fields: [&[f64]; 5] = [
                    &s.node_ul,
                    &s.node_vl,
                    &s.node_du,
                    &s.node_dv,
                    &f.heat_nodes,
                ];
                // The heat field: the kinetic deficit, the limiter's heat.
                let extra = heat || s.node_heat_active;
                let nf = if extra { 5 } else { 4 };
                let mut outs: [&mut [f64]; 5] = [a, b, c, d, h];
                t.gather(
                    &sim.grid,
                    Stagger::Node,
                    pos,
                    &fields[..nf],
                    &mut outs[..nf],
                );
                let cells: [&[f64]; 2] = [&f.work, &f.visc];
                t.gather(
                    &sim.grid,
                    Stagger::Cell,
                    pos,
                    &cells,
                    &mut [&mut de[..], &mut dq[..]],
                );
                for (k, got) in [&w.ul, &w.vl].iter().enumerate() {
                    assert_eq!(
                        bits(got),
                        bits(&v[k]),
                        "{velocity}, heat {heat}: node value {k}"
                    );
                }
                assert_eq!(sim.pic_fraction, 0.0, "pure FLIP in this scene");
                assert_eq!(sim.energy_share, EnergyShare::Adiabatic);
                #[allow(clippy::needless_range_loop)]
                for k in 0..n {
                    let (u0, v0, e0) = (before.u[k], before.v[k], before.e[k]);
                    let (u, w) = (u0 + v[2][k], v0 + v[3][k]);
                    let mut gain = v[4][k] * e0 + v[5][k];
                    if extra {
                        gain += v[6][k];
                    }
                    if heat {
                        gain +=
                            u0 * v[2][k] + v0 * v[3][k] - 0.5 * (u * u + w * w - u0 * u0 - v0 * v0);
                    }
                    let got = [p.u[k], p.v[k], p.e[k]].map(f64::to_bits);
                    assert_eq!(
                        got,
                        [u, w, e0 + gain].map(f64::to_bits),
                        "{velocity}, heat {heat}: particle {k}"
                    );
                }
            }
        }
    }

    /// A volume update without a per-piece form (the default `pieces`).
    #[derive(Debug)]
    struct Whole(Box<dyn VolumeRuntime>);

    impl VolumeRuntime for Whole {
        fn volume_column(&self) -> crate::particles::Column {
            self.0.volume_column()
        }
        fn wants_velocity_gradient(&self) -> Option<GradientVelocity> {
            self.0.wants_velocity_gradient()
        }
        fn update(
            &mut self,
            ctx: &VolumeContext,
            p: &mut Particles,
        ) -> Result<(), SimulationError> {
            self.0.update(ctx, p)
        }
    }
}
