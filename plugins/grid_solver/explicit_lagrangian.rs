//! Explicit Lagrangian phase on the staggered fixed grid (Brackbill & Ruppel's
//! FLIP), energy-consistent, with a compression-only artificial viscosity.
//!
//! Velocity lives on nodes, density and pressure in cells. With `P = p + q`
//! the node force is `F_n = −w_n ΔV (G P)_n`, `G` the four-cell gradient, and
//! the cell work is `ΔE_c = −Δt ΔV P_c (D ū)_c` with `D = −Gᵀ` the four-node
//! divergence of the time-centred velocity `ū = (uⁿ + u^L)/2`. Because `D` is
//! the negative adjoint of `G` (boundary nodes weighted by their volume
//! fraction `w_n`), the grid's kinetic-energy change equals minus its
//! internal-energy change to round-off.
//!
//! Option `pressure`: where the cell pressure of the force and work comes
//! from.
//! - `density` (default): `p = (γ − 1) ρ_c e_c` with the cell density `ρ_c`,
//!   which a volume update normalises by the projected particle volume,
//!   `ρ_c = Σ m W / Σ V W` (the seed paper's method). Without a volume update
//!   `ρ_c = m_c / ΔV`.
//! - `energy`: `p = (γ − 1) E_c / ΔV` from the cell's internal energy, classic
//!   FLIP. It is independent of particle volumes, so a volume update then only
//!   changes the density the run reports and measures, not the flow.
//!
//! (Weighting force and work by the projected volume `V_c` instead of ΔV,
//! which we tried, is the `energy` choice in disguise: `p V_c = (γ − 1) E_c`
//! exactly.)
//!
//! The viscosity is compression-only over the whole step: a cell given
//! `q > 0` by `D(uⁿ) < 0` whose time-centred divergence comes out expanding
//! (the flow turned within the step) drops `q` and the nodes are updated
//! again, once; every such cell-step is counted
//! (`health.solver.viscosity_dropped_cell_steps`). Otherwise `q`'s work there
//! is negative and can exceed the internal energy of the cell's particles.
//!
//! In a magnetic scene the Lorentz force is the divergence of the Maxwell
//! stress `T = B B − |B|²/2 I` with the same node operator `G`: momentum is
//! conserved exactly; its work is an exchange with the field, not with the
//! cells, so it is not part of `boundary_work`.
use crate::checkpoint::{StateError, StateSection};
use crate::error::ScenarioError;
use crate::grid::{Grid, Stagger};
use crate::plugin::{BuildContext, GridSolver, GridSolverRuntime};
use crate::register_plugin;
use crate::state::GridState;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// `{"type": "explicit_lagrangian", "viscosity": {"linear": 0.2, "quadratic": 1.0}}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExplicitLagrangian {
    /// Artificial viscosity coefficients.
    #[serde(default)]
    pub viscosity: Viscosity,
    /// Where the cell pressure comes from.
    #[serde(default)]
    pub pressure: PressureFrom,
    /// Vacuum-edge limiter (off at 0): a node whose mass is below this
    /// fraction of the mean mass of its four cells is accelerated as if it
    /// had that mass. Such nodes sit in the thin tail of a particle's kernel
    /// at a vacuum edge, where `F/m` is unbounded; every use is counted. The
    /// difference between the force's work and the kinetic energy the node
    /// gained, `(m_eff − m) ū·Δu`, is given to its particles as heat, so
    /// energy stays conserved. It is negative where the node decelerates
    /// (about a third of the uses in the shipped blast), and a large floor
    /// (0.9 or more in the blast) can then drive a particle's energy negative.
    #[serde(default)]
    pub node_mass_floor: f64,
}

/// Coefficients of the compression-only artificial viscosity.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Viscosity {
    /// Linear coefficient `c₁` (multiplies the sound speed).
    pub linear: f64,
    /// Quadratic coefficient `c₂` (von Neumann–Richtmyer).
    pub quadratic: f64,
}

impl Default for Viscosity {
    fn default() -> Self {
        Viscosity {
            linear: 0.2,
            quadratic: 1.0,
        }
    }
}

/// The source of the cell pressure in the force and the work.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PressureFrom {
    /// `(γ − 1) ρ_c e_c` with the (volume-normalised) cell density (default).
    #[default]
    Density,
    /// `(γ − 1) E_c / ΔV`, classic FLIP, independent of particle volumes.
    Energy,
}

#[typetag::serde(name = "explicit_lagrangian")]
impl GridSolver for ExplicitLagrangian {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn GridSolverRuntime>, ScenarioError> {
        let v = self.viscosity;
        for (field, c) in [
            ("grid_solver.viscosity.linear", v.linear),
            ("grid_solver.viscosity.quadratic", v.quadratic),
        ] {
            if !(c.is_finite() && (0.0..=10.0).contains(&c)) {
                return Err(ScenarioError::invalid(
                    field,
                    format!("is {c}: needs a coefficient between 0 and 10"),
                    "use the defaults (linear 0.2, quadratic 1.0)",
                ));
            }
        }
        if !(self.node_mass_floor.is_finite() && (0.0..=1.0).contains(&self.node_mass_floor)) {
            return Err(ScenarioError::invalid(
                "grid_solver.node_mass_floor",
                format!(
                    "is {}: needs a fraction between 0 (off) and 1",
                    self.node_mass_floor
                ),
                "use 0 (off) or e.g. 0.25",
            ));
        }
        Ok(Box::new(ExplicitRuntime {
            impulse_x: ctx.grid.field(Stagger::Node),
            impulse_y: ctx.grid.field(Stagger::Node),
            node_mass_floor: self.node_mass_floor,
            limiter_uses: 0,
            visc: v,
            pressure: self.pressure,
            gamma: ctx.gamma,
            ptot: ctx.grid.field(Stagger::Cell),
            pcell: ctx.grid.field(Stagger::Cell),
            div: ctx.grid.field(Stagger::Cell),
            speed: ctx.grid.field(Stagger::Node),
            maxwell: None,
            viscosity_dropped: 0,
        }))
    }
}

register_plugin!(
    GridSolver,
    "explicit_lagrangian",
    "explicit, energy-consistent Lagrangian phase on the staggered grid with compression-only viscosity",
    r#"{"type": "explicit_lagrangian", "viscosity": {"linear": 0.2, "quadratic": 1.0}, "pressure": "density"}"#
);

#[derive(Debug)]
struct ExplicitRuntime {
    /// `Δt F_n` per node of the last step.
    impulse_x: Vec<f64>,
    impulse_y: Vec<f64>,
    node_mass_floor: f64,
    limiter_uses: u64,
    visc: Viscosity,
    pressure: PressureFrom,
    gamma: f64,
    /// `(p + q) ΔV` per cell.
    ptot: Vec<f64>,
    /// The pressure `p` of the work per cell.
    pcell: Vec<f64>,
    /// `∇·uⁿ` per cell.
    div: Vec<f64>,
    /// `|uⁿ|` per node (each node is a corner of four cells).
    speed: Vec<f64>,
    /// Maxwell stress `ΔV (B_x² − B_y²)/2` and `ΔV B_x B_y` per cell
    /// (allocated on the first magnetic step).
    maxwell: Option<(Vec<f64>, Vec<f64>)>,
    /// Cell-steps whose viscosity was dropped because the flow turned
    /// within the step.
    viscosity_dropped: u64,
}

/// Four-node divergence at cell `(i, j)` (storage indices; nodes `(i..=i+1, j..=j+1)`).
#[inline(always)]
fn divergence(u: &[f64], v: &[f64], nxn: usize, i: usize, j: usize, hx: f64, hy: f64) -> f64 {
    let n00 = j * nxn + i;
    let n10 = n00 + 1;
    let n01 = n00 + nxn;
    let n11 = n01 + 1;
    hx * (u[n10] + u[n11] - u[n00] - u[n01]) + hy * (v[n01] + v[n11] - v[n00] - v[n10])
}

impl ExplicitRuntime {
    /// Cell divergence of the node field `(u, v)` into `out` (canonical cells; ghosts filled).
    fn cell_divergence(grid: &Grid, u: &[f64], v: &[f64], out: &mut [f64]) {
        let nxc = grid.x.len(Stagger::Cell);
        let nxn = grid.x.len(Stagger::Node);
        let (hx, hy) = (0.5 / grid.x.d, 0.5 / grid.y.d);
        let cx = grid.x.canonical(Stagger::Cell);
        let cy = grid.y.canonical(Stagger::Cell);
        out.par_chunks_mut(nxc).enumerate().for_each(|(j, row)| {
            if !cy.contains(&j) {
                return;
            }
            for i in cx.clone() {
                row[i] = divergence(u, v, nxn, i, j, hx, hy);
            }
        });
        grid.fill(Stagger::Cell, out, None);
    }
}

impl GridSolverRuntime for ExplicitRuntime {
    fn limiter_uses(&self) -> u64 {
        self.limiter_uses
    }

    fn counters(&self) -> std::collections::BTreeMap<String, f64> {
        std::collections::BTreeMap::from([(
            "viscosity_dropped_cell_steps".to_string(),
            self.viscosity_dropped as f64,
        )])
    }

    fn save_state(&self, out: &mut StateSection) {
        // Everything else is work arrays, rewritten by every advance.
        out.put_u64("limiter_uses", self.limiter_uses);
        out.put_u64("viscosity_dropped", self.viscosity_dropped);
    }

    fn load_state(&mut self, saved: &StateSection) -> Result<(), StateError> {
        self.limiter_uses = saved.u64("limiter_uses")?;
        self.viscosity_dropped = saved.u64("viscosity_dropped")?;
        Ok(())
    }

    fn boundary_work(&self, grid: &Grid, s: &GridState) -> f64 {
        // Σ_n ū·(Δt F) + Σ_c ΔE_c: zero to round-off where force and work are
        // adjoint (walls, periodic sides), the open sides' pressure work else.
        let mut total = 0.0;
        for j in grid.y.canonical(Stagger::Node) {
            for i in grid.x.canonical(Stagger::Node) {
                let k = grid.index(Stagger::Node, i, j);
                total += 0.5 * (s.node_u[k] + s.node_ul[k]) * self.impulse_x[k]
                    + 0.5 * (s.node_v[k] + s.node_vl[k]) * self.impulse_y[k];
            }
        }
        for j in grid.y.canonical(Stagger::Cell) {
            for i in grid.x.canonical(Stagger::Cell) {
                let k = grid.index(Stagger::Cell, i, j);
                total += s.cell_work_p[k] + s.cell_work_q[k];
            }
        }
        total
    }

    fn stable_dt(&mut self, grid: &Grid, s: &GridState, gamma: f64, cfl: f64) -> (f64, usize) {
        Self::cell_divergence(grid, &s.node_u, &s.node_v, &mut self.div);
        let nxc = grid.x.len(Stagger::Cell);
        let nxn = grid.x.len(Stagger::Node);
        let l = grid.x.d.min(grid.y.d);
        let visc = self.visc;
        let cx = grid.x.canonical(Stagger::Cell);
        let cy = grid.y.canonical(Stagger::Cell);
        let div = &self.div;
        self.speed.resize(s.node_u.len(), 0.0);
        self.speed
            .par_chunks_mut(nxn)
            .zip(s.node_u.par_chunks(nxn).zip(s.node_v.par_chunks(nxn)))
            .for_each(|(w, (u, v))| {
                for (w, (u, v)) in w.iter_mut().zip(u.iter().zip(v)) {
                    *w = u.hypot(*v);
                }
            });
        let node_speed = &self.speed;
        let (speed, at) = cy
            .into_par_iter()
            .map(|j| {
                let mut best = (0.0f64, j * nxc + cx.start);
                for i in cx.clone() {
                    let k = j * nxc + i;
                    let rho = s.rho[k];
                    if rho <= 0.0 {
                        continue;
                    }
                    let mut c2 = gamma * s.p[k].max(0.0) / rho;
                    if let Some(b) = &s.magnetic {
                        c2 += (b.x[k] * b.x[k] + b.y[k] * b.y[k]) / rho;
                    }
                    let cs = c2.sqrt();
                    let n00 = j * nxn + i;
                    let mut umax = 0.0f64;
                    for n in [n00, n00 + 1, n00 + nxn, n00 + nxn + 1] {
                        umax = umax.max(node_speed[n]);
                    }
                    let d = div[k];
                    let q = if d < 0.0 {
                        2.0 * (visc.linear * cs + visc.quadratic * l * d.abs())
                    } else {
                        0.0
                    };
                    let sig = umax + cs + q;
                    if sig > best.0 || !sig.is_finite() {
                        best = (sig, k);
                        if !sig.is_finite() {
                            break;
                        }
                    }
                }
                best
            })
            .reduce(
                || (0.0, 0),
                |a, b| {
                    // A total order, so the winner never depends on how rayon
                    // splits the rows: non-finite speeds first, then the
                    // largest, ties to the lower index.
                    let key = |s: f64| if s.is_finite() { s } else { f64::INFINITY };
                    let (ka, kb) = (key(a.0), key(b.0));
                    if kb > ka || (kb == ka && b.1 < a.1) {
                        b
                    } else {
                        a
                    }
                },
            );
        if speed > 0.0 || !speed.is_finite() {
            (cfl * l / speed, at)
        } else {
            (f64::INFINITY, at)
        }
    }

    fn advance(&mut self, grid: &Grid, s: &mut GridState, dt: f64) {
        let nxc = grid.x.len(Stagger::Cell);
        let nxn = grid.x.len(Stagger::Node);
        let l = grid.x.d.min(grid.y.d);
        let area = grid.cell_area();
        let visc = self.visc;
        let gamma = self.gamma;
        let pressure = self.pressure;
        let (hx, hy) = (0.5 / grid.x.d, 0.5 / grid.y.d);

        // Viscous pressure from the divergence of uⁿ (computed by stable_dt);
        // `ptot` holds (p + q) ΔV and `pcell` the pressure of the work.
        let div = &self.div;
        self.ptot
            .par_chunks_mut(nxc)
            .zip(self.pcell.par_chunks_mut(nxc))
            .enumerate()
            .for_each(|(j, (row, prow))| {
                for (i, (pt, pc)) in row.iter_mut().zip(prow.iter_mut()).enumerate() {
                    let k = j * nxc + i;
                    let (p, rho) = match pressure {
                        PressureFrom::Density => (s.p[k], s.rho[k]),
                        PressureFrom::Energy => (
                            (gamma - 1.0) * s.cell_energy[k] / area,
                            s.cell_mass[k] / area,
                        ),
                    };
                    let d = div[k];
                    let mut q = 0.0;
                    if d < 0.0 && rho > 0.0 {
                        // The sound speed, also in a magnetic scene: a
                        // linear term with the fast speed makes q far
                        // exceed p where β is low, and where the flow turns
                        // within a step its (negative) work then takes more
                        // internal energy than the particles hold
                        // (Orszag–Tang at 256² failed so, docs/mhd.md).
                        let cs = (gamma * p.max(0.0) / rho).sqrt();
                        q = rho * (visc.quadratic * l * l * d * d - visc.linear * cs * l * d);
                    }
                    *pc = p;
                    *pt = (p + q) * area;
                }
            });
        // Lorentz force as the divergence of the Maxwell stress
        // T = B B − |B|²/2 I, with the same node operator as the pressure
        // force: momentum is conserved exactly.
        if let Some(b) = &s.magnetic {
            let (mxx, mxy) = self
                .maxwell
                .get_or_insert_with(|| (grid.field(Stagger::Cell), grid.field(Stagger::Cell)));
            mxx.par_iter_mut()
                .zip(mxy.par_iter_mut())
                .enumerate()
                .for_each(|(k, (xx, xy))| {
                    *xx = 0.5 * area * (b.x[k] * b.x[k] - b.y[k] * b.y[k]);
                    *xy = area * b.x[k] * b.y[k];
                });
        }
        let maxwell = if s.magnetic.is_some() {
            self.maxwell.as_ref()
        } else {
            None
        };

        // Compression-only viscosity, kept so over the step: where the
        // time-centred divergence of a cell with q > 0 comes out expanding
        // (the flow turned within the step), q's work would be negative and
        // can take more internal energy than the cell's particles hold
        // (Orszag–Tang at 256²). Such cells drop q and the nodes are updated
        // again (one corrector pass); force and work stay adjoint.
        let mut last_uses = 0u64;
        for pass in 0..2 {
            let ptot = &self.ptot;
            // Node momentum: u^L = uⁿ + Δt F/m, F = −w G((p + q) V).
            let cxn = grid.x.canonical(Stagger::Node);
            let cyn = grid.y.canonical(Stagger::Node);
            let (ax, ay) = (&grid.x, &grid.y);
            let (mass, u, v) = (&s.node_mass, &s.node_u, &s.node_v);
            let cell_mass = &s.cell_mass;
            let floor = self.node_mass_floor;
            let uses: u64 = s
                .node_ul
                .par_chunks_mut(nxn)
                .zip(s.node_vl.par_chunks_mut(nxn))
                .zip(
                    self.impulse_x
                        .par_chunks_mut(nxn)
                        .zip(self.impulse_y.par_chunks_mut(nxn)),
                )
                .zip(s.node_heat.par_chunks_mut(nxn))
                .enumerate()
                .map(|(j, (((ul, vl), (ix, iy)), heat))| {
                    let mut uses = 0u64;
                    if !cyn.contains(&j) {
                        return 0;
                    }
                    for i in cxn.clone() {
                        let k = j * nxn + i;
                        let m = mass[k];
                        heat[i] = 0.0;
                        if m <= 0.0 {
                            ul[i] = 0.0;
                            vl[i] = 0.0;
                            ix[i] = 0.0;
                            iy[i] = 0.0;
                            continue;
                        }
                        let m_node = m;
                        // Cells around node (i, j): (i-1, j-1), (i, j-1), (i-1, j), (i, j).
                        let c11 = j * nxc + i;
                        let c01 = c11 - 1;
                        let c10 = c11 - nxc;
                        let c00 = c10 - 1;
                        let gx = hx * (ptot[c11] + ptot[c10] - ptot[c01] - ptot[c00]);
                        let gy = hy * (ptot[c11] + ptot[c01] - ptot[c10] - ptot[c00]);
                        let (mut lx, mut ly) = (0.0, 0.0);
                        if let Some((xx, xy)) = maxwell {
                            let dx = |f: &[f64]| hx * (f[c11] + f[c10] - f[c01] - f[c00]);
                            let dy = |f: &[f64]| hy * (f[c11] + f[c01] - f[c10] - f[c00]);
                            lx = dx(xx) + dy(xy);
                            ly = dx(xy) - dy(xx);
                        }
                        let w = ax.node_weight(i) * ay.node_weight(j);
                        let mut m = m;
                        if floor > 0.0 {
                            let mean = 0.25
                                * w
                                * (cell_mass[c00]
                                    + cell_mass[c01]
                                    + cell_mass[c10]
                                    + cell_mass[c11]);
                            if m < floor * mean {
                                m = floor * mean;
                                uses += 1;
                            }
                        }
                        let mut a_x = w * (lx - gx) / m;
                        let mut a_y = w * (ly - gy) / m;
                        // The impulse of the pressure force itself (not of a
                        // limited acceleration; the Lorentz force's work is an
                        // exchange with the field, not with the cells).
                        ix[i] = -dt * w * gx;
                        iy[i] = -dt * w * gy;
                        if ax.is_wall_node(i) {
                            a_x = 0.0;
                            ix[i] = 0.0;
                        }
                        if ay.is_wall_node(j) {
                            a_y = 0.0;
                            iy[i] = 0.0;
                        }
                        let (dux, duy) = (dt * a_x, dt * a_y);
                        ul[i] = u[k] + dux;
                        vl[i] = v[k] + duy;
                        if m > m_node {
                            // The force did work ū·F Δt = m ū·Δu, the node gained
                            // only m_node ū·Δu: owe the rest to its particles as heat.
                            let ubar = (u[k] + 0.5 * dux, v[k] + 0.5 * duy);
                            heat[i] = (m - m_node) * (ubar.0 * dux + ubar.1 * duy) / m_node;
                        }
                    }
                    uses
                })
                .sum();
            last_uses = uses;
            s.node_heat_active = uses > 0;
            if s.node_heat_active {
                grid.fill(Stagger::Node, &mut s.node_heat, None);
            }
            grid.fill(Stagger::Node, &mut s.node_ul, Some(0));
            grid.fill(Stagger::Node, &mut s.node_vl, Some(1));
            s.node_du
                .par_chunks_mut(nxn)
                .zip(s.node_dv.par_chunks_mut(nxn))
                .zip(s.node_ul.par_chunks(nxn).zip(s.node_vl.par_chunks(nxn)))
                .zip(s.node_u.par_chunks(nxn).zip(s.node_v.par_chunks(nxn)))
                .for_each(|(((du, dv), (ul, vl)), (u, v))| {
                    for i in 0..du.len() {
                        du[i] = ul[i] - u[i];
                        dv[i] = vl[i] - v[i];
                    }
                });
            if pass == 1 {
                break;
            }
            let (ul, vl) = (&s.node_ul, &s.node_vl);
            let cxc = grid.x.canonical(Stagger::Cell);
            let cyc = grid.y.canonical(Stagger::Cell);
            let (pcell, div) = (&self.pcell, &self.div);
            let turned: u64 = self
                .ptot
                .par_chunks_mut(nxc)
                .enumerate()
                .map(|(j, row)| {
                    let mut turned = 0;
                    if !cyc.contains(&j) {
                        return turned;
                    }
                    for i in cxc.clone() {
                        let k = j * nxc + i;
                        let q_part = row[i] - area * pcell[k];
                        if q_part > 0.0 && div[k] + divergence(ul, vl, nxn, i, j, hx, hy) > 0.0 {
                            row[i] = area * pcell[k];
                            turned += 1;
                        }
                    }
                    turned
                })
                .sum();
            if turned == 0 {
                break;
            }
            grid.fill(Stagger::Cell, &mut self.ptot, None);
            self.viscosity_dropped += turned;
        }
        self.limiter_uses += last_uses;
        let pcell = &self.pcell;
        let ptot = &self.ptot;

        // Cell work with the time-centred velocity: ΔE = −Δt ΔV (p + q) D(ū),
        // split into its pressure and viscous parts.
        let cxc = grid.x.canonical(Stagger::Cell);
        let cyc = grid.y.canonical(Stagger::Cell);
        // D(uⁿ) is `div`, computed by stable_dt from the same node velocities.
        let (ul, vl) = (&s.node_ul, &s.node_vl);
        s.cell_work_p
            .par_chunks_mut(nxc)
            .zip(s.cell_work_q.par_chunks_mut(nxc))
            .zip(s.cell_div.par_chunks_mut(nxc))
            .enumerate()
            .for_each(|(j, ((wp, wq), dv))| {
                if !cyc.contains(&j) {
                    return;
                }
                for i in cxc.clone() {
                    let k = j * nxc + i;
                    let d = 0.5 * (div[k] + divergence(ul, vl, nxn, i, j, hx, hy));
                    dv[i] = d;
                    wp[i] = -dt * area * pcell[k] * d;
                    wq[i] = -dt * (ptot[k] - area * pcell[k]) * d;
                }
            });
        grid.fill(Stagger::Cell, &mut s.cell_work_p, None);
        grid.fill(Stagger::Cell, &mut s.cell_work_q, None);
        grid.fill(Stagger::Cell, &mut s.cell_div, None);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Axis, Boundary};

    /// Σ_n w_n ΔV u_n·(G p)_n = −ΔV Σ_c p_c (D u)_c for arbitrary fields: the
    /// discrete adjointness that makes the update energy-consistent, on
    /// periodic and on walled grids.
    #[test]
    fn gradient_is_minus_adjoint_of_divergence() {
        for b in [Boundary::Periodic, Boundary::Wall] {
            let grid = Grid::new(
                Axis::new(7, 0.0, 1.0, b, b),
                Axis::new(5, 0.0, 0.6, Boundary::Periodic, Boundary::Periodic),
            );
            let mut p = grid.field(Stagger::Cell);
            let mut u = grid.field(Stagger::Node);
            let mut v = grid.field(Stagger::Node);
            for (k, x) in p.iter_mut().enumerate() {
                *x = ((k * 37 % 11) as f64).sin() + 2.0;
            }
            for (k, x) in u.iter_mut().enumerate() {
                *x = ((k * 13 % 17) as f64).cos();
            }
            for (k, x) in v.iter_mut().enumerate() {
                *x = ((k * 7 % 19) as f64).sin();
            }
            // Impose the wall condition (zero normal velocity) and fill ghosts.
            let nxn = grid.x.len(Stagger::Node);
            for (k, x) in u.iter_mut().enumerate() {
                if grid.x.is_wall_node(k % nxn) {
                    *x = 0.0;
                }
            }
            grid.fill(Stagger::Cell, &mut p, None);
            grid.fill(Stagger::Node, &mut u, Some(0));
            grid.fill(Stagger::Node, &mut v, Some(1));
            let nxc = grid.x.len(Stagger::Cell);
            let (hx, hy) = (0.5 / grid.x.d, 0.5 / grid.y.d);
            let mut lhs = 0.0;
            for j in grid.y.canonical(Stagger::Node) {
                for i in grid.x.canonical(Stagger::Node) {
                    let c11 = j * nxc + i;
                    let (c01, c10) = (c11 - 1, c11 - nxc);
                    let c00 = c10 - 1;
                    let gx = hx * (p[c11] + p[c10] - p[c01] - p[c00]);
                    let gy = hy * (p[c11] + p[c01] - p[c10] - p[c00]);
                    let w = grid.x.node_weight(i) * grid.y.node_weight(j);
                    let k = j * nxn + i;
                    lhs += w * (u[k] * gx + v[k] * gy);
                }
            }
            let mut rhs = 0.0;
            for j in grid.y.canonical(Stagger::Cell) {
                for i in grid.x.canonical(Stagger::Cell) {
                    rhs -= p[j * nxc + i] * divergence(&u, &v, nxn, i, j, hx, hy);
                }
            }
            assert!(
                (lhs - rhs).abs() < 1e-12 * lhs.abs().max(1.0),
                "{b:?}: {lhs} vs {rhs}"
            );
        }
    }
}
