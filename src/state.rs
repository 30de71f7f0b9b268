//! Grid fields of the staggered grid: velocity and mass on nodes; mass,
//! energy, volume, density and pressure in cells.

use crate::grid::{Grid, Stagger};

/// Cell-centred in-plane magnetic field (present only in magnetic scenes).
#[derive(Debug, Clone)]
pub struct CellVector {
    /// x component.
    pub x: Vec<f64>,
    /// y component.
    pub y: Vec<f64>,
}

/// Every grid field of the cycle, with ghost layers.
#[derive(Debug, Clone)]
pub struct GridState {
    /// Node mass `Σ m_p W_pn`.
    pub node_mass: Vec<f64>,
    /// Node velocity `u^n` (x).
    pub node_u: Vec<f64>,
    /// Node velocity `u^n` (y).
    pub node_v: Vec<f64>,
    /// Lagrangian node velocity `u^L` after the grid solve (x).
    pub node_ul: Vec<f64>,
    /// Lagrangian node velocity (y).
    pub node_vl: Vec<f64>,
    /// Increment `u^L - u^n` (x).
    pub node_du: Vec<f64>,
    /// Increment (y).
    pub node_dv: Vec<f64>,
    /// Specific heat owed to the particles by a node's limiter (energy the
    /// limited acceleration did not turn into kinetic energy, per unit node
    /// mass); meaningful only when `node_heat_active`.
    pub node_heat: Vec<f64>,
    /// Whether `node_heat` holds anything this step.
    pub node_heat_active: bool,
    /// Cell mass `Σ m_p W_pc`.
    pub cell_mass: Vec<f64>,
    /// Cell internal energy `Σ m_p e_p W_pc`.
    pub cell_energy: Vec<f64>,
    /// Cell projected volume `Σ V_p W_pc` (only with a volume update).
    pub cell_volume: Option<Vec<f64>>,
    /// Density.
    pub rho: Vec<f64>,
    /// Specific internal energy.
    pub e: Vec<f64>,
    /// Pressure.
    pub p: Vec<f64>,
    /// Pressure work of the Lagrangian phase per cell, `−Δt ΔV p D(ū)`
    /// (internal energy gained by the cell's particles).
    pub cell_work_p: Vec<f64>,
    /// Viscous work per cell, `−Δt ΔV q D(ū)`: positive in compression; it can
    /// be slightly negative where the flow turns within a step (`q` is set by
    /// `D(uⁿ)`, the work by the time-centred `D(ū)`).
    pub cell_work_q: Vec<f64>,
    /// Cell divergence of the time-centred velocity `(uⁿ + u^L)/2` of the
    /// Lagrangian phase: the divergence its `p dV` work used.
    pub cell_div: Vec<f64>,
    /// Magnetic field (only in magnetic scenes).
    pub magnetic: Option<CellVector>,
    /// The periodic part `Ā_z` of the vector potential on the nodes, ghosts
    /// filled (only for the strategies that have one).
    pub vector_potential: Option<Vec<f64>>,
}

/// The fields a checkpoint holds, by name, borrowed with `$borrow` (`&` or
/// `&mut`, the options opened with `$opt`): one list for saving and loading.
macro_rules! checkpoint_fields {
    ($s:ident, $opt:ident, $($borrow:tt)+) => {{
        let mut out = vec![
            ("node_mass", $($borrow)+ $s.node_mass),
            ("node_u", $($borrow)+ $s.node_u),
            ("node_v", $($borrow)+ $s.node_v),
            ("node_ul", $($borrow)+ $s.node_ul),
            ("node_vl", $($borrow)+ $s.node_vl),
            ("node_du", $($borrow)+ $s.node_du),
            ("node_dv", $($borrow)+ $s.node_dv),
            ("node_heat", $($borrow)+ $s.node_heat),
            ("cell_mass", $($borrow)+ $s.cell_mass),
            ("cell_energy", $($borrow)+ $s.cell_energy),
            ("rho", $($borrow)+ $s.rho),
            ("e", $($borrow)+ $s.e),
            ("p", $($borrow)+ $s.p),
            ("cell_work_p", $($borrow)+ $s.cell_work_p),
            ("cell_work_q", $($borrow)+ $s.cell_work_q),
            ("cell_div", $($borrow)+ $s.cell_div),
        ];
        if let Some(v) = $s.cell_volume.$opt() {
            out.push(("cell_volume", v));
        }
        if let Some(b) = $s.magnetic.$opt() {
            out.push(("magnetic_x", $($borrow)+ b.x));
            out.push(("magnetic_y", $($borrow)+ b.y));
        }
        out
    }};
}

impl GridState {
    /// The velocity of each interior cell, the mean of its four corner
    /// nodes, x fastest (what snapshots write and reference errors read).
    pub fn cell_velocity(&self, grid: &Grid) -> (Vec<f64>, Vec<f64>) {
        let nxn = grid.x.len(Stagger::Node);
        let mut cu = Vec::with_capacity(grid.cells());
        let mut cv = Vec::with_capacity(grid.cells());
        for j in grid.y.canonical(Stagger::Cell) {
            for i in grid.x.canonical(Stagger::Cell) {
                let n = j * nxn + i;
                let corners = [n, n + 1, n + nxn, n + nxn + 1];
                cu.push(corners.iter().map(|&c| self.node_u[c]).sum::<f64>() / 4.0);
                cv.push(corners.iter().map(|&c| self.node_v[c]).sum::<f64>() / 4.0);
            }
        }
        (cu, cv)
    }

    fn fields(&self) -> Vec<(&'static str, &Vec<f64>)> {
        checkpoint_fields!(self, as_ref, &)
    }

    fn fields_mut(&mut self) -> Vec<(&'static str, &mut Vec<f64>)> {
        checkpoint_fields!(self, as_mut, &mut)
    }

    /// Saves every field bit for bit into a checkpoint section.
    pub fn save(&self, out: &mut crate::checkpoint::StateSection) {
        for (name, f) in self.fields() {
            out.put_f64s(name, f);
        }
        out.put_u64("node_heat_active", u64::from(self.node_heat_active));
        if let Some(a) = &self.vector_potential {
            out.put_f64s("vector_potential", a);
        }
    }

    /// Replaces every field by the saved one (each must have this grid's size).
    pub fn load(
        &mut self,
        saved: &crate::checkpoint::StateSection,
    ) -> Result<(), crate::checkpoint::StateError> {
        for (name, f) in self.fields_mut() {
            saved.restore_f64s(name, f)?;
        }
        self.node_heat_active = saved.u64("node_heat_active")? != 0;
        // A strategy with a potential has published it when the run was
        // built: the saved state must have one exactly then.
        let saved_has = saved.names().any(|n| n == "vector_potential");
        match (self.vector_potential.as_mut(), saved_has) {
            (Some(a), true) => saved.restore_f64s("vector_potential", a)?,
            (None, false) => {}
            (mine, _) => {
                return Err(crate::checkpoint::StateError::new(
                    "vector_potential",
                    if mine.is_some() {
                        "is missing, but this run's magnetic strategy keeps one"
                    } else {
                        "is saved, but this run's magnetic strategy keeps none"
                    },
                ))
            }
        }
        Ok(())
    }

    /// Allocates the fields a scene needs.
    pub fn new(grid: &Grid, with_volume: bool, with_magnetic: bool) -> Self {
        let n = || grid.field(Stagger::Node);
        let c = || grid.field(Stagger::Cell);
        GridState {
            node_mass: n(),
            node_u: n(),
            node_v: n(),
            node_ul: n(),
            node_vl: n(),
            node_du: n(),
            node_dv: n(),
            node_heat: n(),
            node_heat_active: false,
            cell_mass: c(),
            cell_energy: c(),
            cell_volume: with_volume.then(c),
            rho: c(),
            e: c(),
            p: c(),
            cell_work_p: c(),
            cell_work_q: c(),
            cell_div: c(),
            magnetic: with_magnetic.then(|| CellVector { x: c(), y: c() }),
            vector_potential: None,
        }
    }
}

/// Optional floors, applied only when the scenario asks; every use is counted.
///
/// Only the particles' specific internal energy has a floor: it adds energy
/// where it acts, and that energy is counted. (A floor on grid density or
/// pressure would raise the pressure with no energy behind it, so expansion
/// work could take more energy than the particles hold.)
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Floors {
    /// Minimum particle specific internal energy.
    #[serde(default)]
    pub specific_energy: Option<f64>,
}

/// How often each floor acted, and what it added.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct FloorCounts {
    /// Specific-energy floor uses (particle-steps).
    pub specific_energy: u64,
    /// Internal energy the floor added.
    pub energy_added: f64,
}

impl FloorCounts {
    /// Total uses.
    pub fn total(&self) -> u64 {
        self.specific_energy
    }
}

/// Turns the folded deposits into primitive fields: `u = P/m` on nodes (zero
/// normal velocity on walls), `e = E/m`, `ρ = m / V` (projected volume when a
/// volume update runs, else the cell area) and `p = (γ-1)ρe` in cells; fills
/// the ghost layers.
pub fn derive_primitives(grid: &Grid, s: &mut GridState, gamma: f64) {
    use rayon::prelude::*;
    // Row by row, in parallel (each point on its own: the same bits for
    // any thread count).
    let (ax, ay) = (&grid.x, &grid.y);
    let nxs = ax.len(Stagger::Node);
    let mass = &s.node_mass;
    s.node_u
        .par_chunks_mut(nxs)
        .zip(s.node_v.par_chunks_mut(nxs))
        .zip(mass.par_chunks(nxs))
        .enumerate()
        .for_each(|(j, ((u, v), m))| {
            let wall_y = ay.is_wall_node(j);
            for (i, ((u, v), &m)) in u.iter_mut().zip(v.iter_mut()).zip(m).enumerate() {
                if m > 0.0 {
                    *u /= m;
                    *v /= m;
                } else {
                    *u = 0.0;
                    *v = 0.0;
                }
                if ax.is_wall_node(i) {
                    *u = 0.0;
                }
                if wall_y {
                    *v = 0.0;
                }
            }
        });
    grid.fill(Stagger::Node, &mut s.node_mass, None);
    grid.fill(Stagger::Node, &mut s.node_u, Some(0));
    grid.fill(Stagger::Node, &mut s.node_v, Some(1));

    let area = grid.cell_area();
    let nxc = ax.len(Stagger::Cell);
    let (mass, energy, volume) = (&s.cell_mass, &s.cell_energy, s.cell_volume.as_deref());
    s.rho
        .par_chunks_mut(nxc)
        .zip(s.e.par_chunks_mut(nxc))
        .zip(s.p.par_chunks_mut(nxc))
        .enumerate()
        .for_each(|(j, ((rho, e), p))| {
            for (i, ((rho, e), p)) in rho.iter_mut().zip(e).zip(p).enumerate() {
                let k = j * nxc + i;
                let m = mass[k];
                if m > 0.0 {
                    let vol = volume.map_or(area, |v| v[k]);
                    *rho = if vol > 0.0 { m / vol } else { m / area };
                    *e = energy[k] / m;
                    *p = (gamma - 1.0) * *rho * *e;
                } else {
                    (*rho, *e, *p) = (0.0, 0.0, 0.0);
                }
            }
        });
    for f in [
        &mut s.cell_mass,
        &mut s.cell_energy,
        &mut s.rho,
        &mut s.e,
        &mut s.p,
    ] {
        grid.fill(Stagger::Cell, f, None);
    }
    if let Some(v) = s.cell_volume.as_mut() {
        grid.fill(Stagger::Cell, v, None);
    }
}
