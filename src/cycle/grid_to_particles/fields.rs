//! The grid fields the grid → particle pass interpolates, made ready once
//! per step: the node velocity and its increments (with, for a volume
//! update, the velocity it differentiates), the heat owed to the
//! particles, the affine transfer's velocity moments, and the cells' work
//! per unit energy or mass.

use crate::grid::{Grid, Stagger};
use crate::plugins::volume::GradientVelocity;
use crate::scenario::EnergyShare;
use crate::state::GridState;
use crate::transfer::{PreparedFields, Transfers};
use rayon::prelude::*;

/// The work arrays of the prepared fields, kept from step to step.
#[derive(Debug, Default)]
pub(crate) struct FieldWork {
    /// Cell fields of pressure work per unit energy or mass, and viscous
    /// work per unit mass.
    pub(super) work: Vec<f64>,
    pub(super) visc: Vec<f64>,
    /// Node field of heat owed to particles.
    pub(super) heat_nodes: Vec<f64>,
    /// The time-centred node velocity, when that is the one differentiated.
    centred: [Vec<f64>; 2],
    /// The affine transfer's moment fields: `x u`, `y u`, `x v`, `y v` of
    /// the end-of-step velocity, then (with the kinetic heat) of its
    /// increments.
    moments: [Vec<f64>; 8],
    /// The node and cell fields, prepared.
    pub(super) node_fields: PreparedFields,
    pub(super) cell_fields: PreparedFields,
}

/// Where the prepared node fields hold what: the first four are the end-of-
/// step velocity `(u, v)` and its increments `(Δu, Δv)`.
#[derive(Debug, Clone, Copy)]
pub(super) struct NodeLayout {
    /// Node fields prepared.
    pub(super) fields: usize,
    /// The first of the two fields whose gradient the volume update wants.
    pub(super) grad_from: usize,
    /// Gradients asked for: 2 (of `u` and `v`) or 0.
    pub(super) gradients: usize,
    /// The heat field, if there is one.
    pub(super) heat_at: Option<usize>,
    /// The first of the affine transfer's moment fields, if any: four of
    /// the velocity, then four of its increments where there is kinetic
    /// heat.
    pub(super) moments_at: Option<usize>,
    /// How many moment fields there are (0, 4 or 8).
    pub(super) moments: usize,
}

/// What decides the fields of one step.
#[derive(Debug, Clone, Copy)]
pub(super) struct FieldNeeds {
    /// The node velocity a volume update differentiates, if any.
    pub(super) gradient: Option<GradientVelocity>,
    /// Whether the particles receive the kinetic energy the grid gained
    /// beyond theirs.
    pub(super) kinetic_heat: bool,
    /// How a cell's pressure work is shared among its particles.
    pub(super) energy_share: EnergyShare,
    /// The point the affine transfer's coordinates are measured from, when
    /// the particles carry one.
    pub(super) affine: Option<[f64; 2]>,
}

/// Prepares the node and cell fields of the pass into `w`.
pub(super) fn prepare(
    grid: &Grid,
    transfers: &dyn Transfers,
    s: &GridState,
    needs: FieldNeeds,
    w: &mut FieldWork,
) -> NodeLayout {
    // Heat per unit mass owed to the particles, as one node field:
    // ½|Δu_n|² for the kinetic deficit (the particle's own part is added
    // in the update) plus the grid solver's limiter heat h_n. Interpolated
    // with the node weights, Σ_p m_p Σ_n W f_n = Σ_n m_n f_n: exact totals.
    let heat = needs.kinetic_heat;
    let limiter_heat = s.node_heat_active;
    let extra_heat = heat || limiter_heat;
    if extra_heat {
        w.heat_nodes.clear();
        w.heat_nodes
            .par_extend((0..s.node_du.len()).into_par_iter().map(|k| {
                let kinetic = if heat {
                    0.5 * (s.node_du[k] * s.node_du[k] + s.node_dv[k] * s.node_dv[k])
                } else {
                    0.0
                };
                kinetic + if limiter_heat { s.node_heat[k] } else { 0.0 }
            }));
    }
    // The node fields: velocity and increments, the time-centred
    // velocity (differentiated, its values not asked for: a lane group of
    // its own or shared with the heat, as the kernel lays them out) and
    // the heat, as present.
    let nm = match (needs.affine, heat) {
        (None, _) => 0,
        (Some(_), false) => 4,
        (Some(_), true) => 8,
    };
    if let Some(centre) = needs.affine {
        let from = [
            &s.node_ul[..],
            &s.node_vl[..],
            &s.node_du[..],
            &s.node_dv[..],
        ];
        super::super::affine::moment_fields(grid, centre, &from[..nm / 2], &mut w.moments[..nm]);
    }
    let mut fields: [&[f64]; 15] = [
        &s.node_ul,
        &s.node_vl,
        &s.node_du,
        &s.node_dv,
        &[],
        &[],
        &[],
        &[],
        &[],
        &[],
        &[],
        &[],
        &[],
        &[],
        &[],
    ];
    let mut nf = 4;
    let grad_from = match needs.gradient {
        Some(v @ GradientVelocity::TimeCentred) => {
            [fields[4], fields[5]] = v.node_velocity(s, &mut w.centred);
            nf = 6;
            4
        }
        _ => 0,
    };
    let heat_at = extra_heat.then_some(nf);
    if extra_heat {
        fields[nf] = &w.heat_nodes;
        nf += 1;
    }
    let moments_at = needs.affine.map(|_| nf);
    if moments_at.is_some() {
        for m in &w.moments[..nm] {
            fields[nf] = m;
            nf += 1;
        }
    }
    transfers.prepare(grid, Stagger::Node, &fields[..nf], &mut w.node_fields);
    // The cell's work goes to its particles: the pressure part either in
    // proportion to each particle's internal energy (`adiabatic`: every
    // particle of a cell changes e by the same factor, as in an adiabatic
    // change, so cold particles beside hot ones never go negative), or
    // per unit mass (`mass`: classic FLIP); the viscous part per unit mass.
    // Both conserve the total exactly.
    let per = match needs.energy_share {
        EnergyShare::Adiabatic => &s.cell_energy,
        EnergyShare::Mass => &s.cell_mass,
    };
    per_unit(&s.cell_work_p, per, &mut w.work);
    per_unit(&s.cell_work_q, &s.cell_mass, &mut w.visc);
    transfers.prepare(grid, Stagger::Cell, &[&w.work, &w.visc], &mut w.cell_fields);
    NodeLayout {
        fields: nf,
        grad_from,
        gradients: if needs.gradient.is_some() { 2 } else { 0 },
        heat_at,
        moments_at,
        moments: nm,
    }
}

/// `out = work / per` cell by cell, 0 where `per` is not positive.
fn per_unit(work: &[f64], per: &[f64], out: &mut Vec<f64>) {
    out.clear();
    out.par_extend(
        work.par_iter()
            .zip(per)
            .map(|(w, m)| if *m > 0.0 { w / m } else { 0.0 }),
    );
}
