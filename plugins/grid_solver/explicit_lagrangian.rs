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
//! (Weighting force and work by the projected volume `V_c` instead of ΔV
//! would be the `energy` choice in disguise: `p V_c = (γ − 1) E_c`
//! exactly.)
//!
//! The viscosity is compression-only over the whole step: a cell given
//! `q > 0` by `D(uⁿ) < 0` whose time-centred divergence comes out expanding
//! (the flow turned within the step) drops `q`, and the nodes around such
//! cells and the cells around those nodes are updated again, once (exactly
//! what updating all again gives, with less work); every such cell-step is
//! counted
//! (`health.solver.viscosity_dropped_cell_steps`). Otherwise `q`'s work there
//! is negative and can exceed the internal energy of the cell's particles.
//!
//! Option `viscosity.limiter`: `christensen` scales `q` by `1 − ψ`, ψ
//! Christensen's monotonic limiter of the neighbours' divergence over the
//! cell's own (1 for a compression that varies smoothly across the cells, 0
//! where the neighbours do not compress, as beside a shock), so a smooth
//! wave is not damped and a larger linear coefficient can be used at the
//! shocks (`docs/studies.md`, "Shock accuracy").
//!
//! In a magnetic scene the Lorentz force is the divergence of the Maxwell
//! stress `T = B B − |B|²/2 I` with the same node operator `G`: momentum is
//! conserved exactly; its work is an exchange with the field, not with the
//! cells, so it is not part of `boundary_work`.
use crate::checkpoint::{StateError, StateSection};
use crate::error::ScenarioError;
use crate::grid::{Grid, Stagger};
use crate::plugin::BuildContext;
use crate::plugins::grid_solver::{GridSolver, GridSolverRuntime};
use crate::register_plugin;
use crate::scenario::Integration;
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
    /// can then drive a particle's energy negative: the blast fails so at
    /// 0.9 (`flipmhd run scenarios/blast_hydro.json --no-snapshots --set
    /// grid_solver.node_mass_floor=0.9`, 2026-12-14; docs/findings.md,
    /// section 4).
    #[serde(default)]
    pub node_mass_floor: f64,
}

/// Coefficients of the compression-only artificial viscosity; each may be
/// given alone (`--set grid_solver.viscosity.linear=0.5`), the others keep
/// their defaults.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Viscosity {
    /// Linear coefficient `c₁` (multiplies the sound speed; default 0.2).
    #[serde(default = "d_linear")]
    pub linear: f64,
    /// Quadratic coefficient `c₂` (von Neumann–Richtmyer; default 1).
    #[serde(default = "d_quadratic")]
    pub quadratic: f64,
    /// Whether `q` is limited where the compression is smooth.
    #[serde(default)]
    pub limiter: ViscosityLimiter,
}

/// How the viscosity tells a shock from a smooth compression.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ViscosityLimiter {
    /// Every compressing cell gets the whole `q` (default).
    #[default]
    None,
    /// Christensen's monotonic limiter (1990), per axis: with `r∓` the
    /// divergence of the cell's neighbours below and above over its own,
    /// `ψ = max(0, min(1, (r⁻ + r⁺)/2, 2r⁻, 2r⁺))`, the smaller of the two
    /// axes' ψ kept, and `q` (and its part of the signal speed) scaled by
    /// `1 − ψ`. A compression that varies smoothly over the cells (`r ≈ 1`)
    /// loses its viscosity; a shock, whose neighbours compress much less
    /// or not at all (`r ≈ 0`), keeps it.
    Christensen,
}

fn d_linear() -> f64 {
    0.2
}
fn d_quadratic() -> f64 {
    1.0
}

impl Default for Viscosity {
    fn default() -> Self {
        Viscosity {
            linear: d_linear(),
            quadratic: d_quadratic(),
            limiter: ViscosityLimiter::None,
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
        Ok(Box::new(self.runtime(ctx)))
    }
}

impl ExplicitLagrangian {
    /// The runtime of validated options.
    fn runtime(&self, ctx: &BuildContext) -> ExplicitRuntime {
        ExplicitRuntime {
            impulse_x: ctx.grid.field(Stagger::Node),
            impulse_y: ctx.grid.field(Stagger::Node),
            node_mass_floor: self.node_mass_floor,
            limiter_uses: 0,
            pressure: self.pressure,
            gamma: ctx.gamma,
            ptot: ctx.grid.field(Stagger::Cell),
            pcell: ctx.grid.field(Stagger::Cell),
            div: ctx.grid.field(Stagger::Cell),
            div_ahead: match self.viscosity.limiter {
                ViscosityLimiter::None => Vec::new(),
                ViscosityLimiter::Christensen => ctx.grid.field(Stagger::Cell),
            },
            speed: ctx.grid.field(Stagger::Node),
            turned: ctx.grid.field(Stagger::Cell),
            redone: ctx.grid.field(Stagger::Node),
            maxwell: None,
            viscosity_dropped: 0,
            visc: self.viscosity,
            midpoint: ctx.integration == Integration::Midpoint,
        }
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
    /// `∇·uⁿ` per cell with its ghosts, computed before the viscosity for
    /// the limiter to read the neighbours' (empty without a limiter).
    div_ahead: Vec<f64>,
    /// `|uⁿ|` per node (each node is a corner of four cells).
    speed: Vec<f64>,
    /// 1 where a cell dropped its viscosity this step, else 0 (the ghosts
    /// filled only on steps where one did, the only ones that read them).
    turned: Vec<f64>,
    /// 1 where the corrector updated a node again, else 0 (written on the
    /// steps where a cell dropped its viscosity).
    redone: Vec<f64>,
    /// Maxwell stress `ΔV (B_x² − B_y²)/2` and `ΔV B_x B_y` per cell
    /// (allocated on the first magnetic step).
    maxwell: Option<(Vec<f64>, Vec<f64>)>,
    /// Cell-steps whose viscosity was dropped because the flow turned
    /// within the step.
    viscosity_dropped: u64,
    /// Whether the forces come from the state predicted at the half step
    /// ([`Integration::Midpoint`]).
    midpoint: bool,
}

/// Four-node velocity gradient `[∂u/∂x, ∂u/∂y, ∂v/∂x, ∂v/∂y]` at cell
/// `(i, j)` (storage indices; nodes `(i..=i+1, j..=j+1)`; `hx, hy` are
/// `1/(2Δx), 1/(2Δy)`).
#[inline(always)]
fn velocity_gradient(
    u: &[f64],
    v: &[f64],
    nxn: usize,
    i: usize,
    j: usize,
    hx: f64,
    hy: f64,
) -> [f64; 4] {
    let n00 = j * nxn + i;
    let n10 = n00 + 1;
    let n01 = n00 + nxn;
    let n11 = n01 + 1;
    [
        hx * (u[n10] + u[n11] - u[n00] - u[n01]),
        hy * (u[n01] + u[n11] - u[n00] - u[n10]),
        hx * (v[n10] + v[n11] - v[n00] - v[n01]),
        hy * (v[n01] + v[n11] - v[n00] - v[n10]),
    ]
}

/// Four-node divergence at cell `(i, j)`, the trace of [`velocity_gradient`].
#[inline(always)]
fn divergence(u: &[f64], v: &[f64], nxn: usize, i: usize, j: usize, hx: f64, hy: f64) -> f64 {
    let [ux, _, _, vy] = velocity_gradient(u, v, nxn, i, j, hx, hy);
    ux + vy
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
        // Everything else is work arrays, rewritten by every stable_dt and
        // advance.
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
        let nxc = grid.x.len(Stagger::Cell);
        let nxn = grid.x.len(Stagger::Node);
        let l = grid.x.d.min(grid.y.d);
        let area = grid.cell_area();
        let (hx, hy) = (0.5 / grid.x.d, 0.5 / grid.y.d);
        let (visc, pressure, gas) = (self.visc, self.pressure, self.gamma);
        let cx = grid.x.canonical(Stagger::Cell);
        let cy = grid.y.canonical(Stagger::Cell);
        self.speed.resize(s.node_u.len(), 0.0);
        self.speed
            .par_chunks_mut(nxn)
            .zip(s.node_u.par_chunks(nxn).zip(s.node_v.par_chunks(nxn)))
            .for_each(|(w, (u, v))| {
                for (w, (u, v)) in w.iter_mut().zip(u.iter().zip(v)) {
                    // Not `hypot`, a library call per node: with it
                    // `stable_dt` takes 20.4 M instructions, without it
                    // 15.5 M (`valgrind --tool=callgrind
                    // target/release/examples/scaling --sizes 128 --ppc 4
                    // --threads 1 --steps 3 --scenes kh`, 78cdf2f,
                    // 2026-12-17). The two differ by round-off, and
                    // u² + v² overflows only past 1e154, where the step
                    // fails either way.
                    *w = (u * u + v * v).sqrt();
                }
            });
        let (u, v) = (&s.node_u, &s.node_v);
        if visc.limiter != ViscosityLimiter::None {
            self.div_ahead
                .par_chunks_mut(nxc)
                .enumerate()
                .for_each(|(j, row)| {
                    if cy.contains(&j) {
                        for i in cx.clone() {
                            row[i] = divergence(u, v, nxn, i, j, hx, hy);
                        }
                    }
                });
            grid.fill(Stagger::Cell, &mut self.div_ahead, None);
        }
        let ahead = &self.div_ahead;
        // The fraction of q a compressing cell keeps.
        let kept = |k: usize, d: f64| -> f64 {
            if ahead.is_empty() {
                return 1.0;
            }
            let axis = |below: f64, above: f64| {
                let (rm, rp) = (below / d, above / d);
                (0.5 * (rm + rp))
                    .min(2.0 * rm)
                    .min(2.0 * rp)
                    .clamp(0.0, 1.0)
            };
            let psi = axis(ahead[k - 1], ahead[k + 1]).min(axis(ahead[k - nxc], ahead[k + nxc]));
            1.0 - psi
        };
        let node_speed = &self.speed;
        // One pass over the cells: the divergence of uⁿ (the limiter's, when
        // it computed them ahead), the viscous pressure that `advance`
        // applies (neither depends on Δt) and the signal speed.
        let (speed, at) = self
            .div
            .par_chunks_mut(nxc)
            .zip(
                self.ptot
                    .par_chunks_mut(nxc)
                    .zip(self.pcell.par_chunks_mut(nxc)),
            )
            .enumerate()
            .map(|(j, (drow, (trow, prow)))| {
                if !cy.contains(&j) {
                    // Ghost rows are filled below; this is the reduction's identity.
                    return (0.0, 0);
                }
                let mut best = (0.0f64, j * nxc + cx.start);
                // Until the row's first non-finite speed, which is kept.
                let mut open = true;
                for i in cx.clone() {
                    let k = j * nxc + i;
                    let d = if ahead.is_empty() {
                        divergence(u, v, nxn, i, j, hx, hy)
                    } else {
                        ahead[k]
                    };
                    drow[i] = d;
                    let keep = if d < 0.0 { kept(k, d) } else { 1.0 };
                    // `ptot` holds (p + q) ΔV and `pcell` the pressure of the work.
                    let (p, rho) = match pressure {
                        PressureFrom::Density => (s.p[k], s.rho[k]),
                        PressureFrom::Energy => {
                            ((gas - 1.0) * s.cell_energy[k] / area, s.cell_mass[k] / area)
                        }
                    };
                    let mut q = 0.0;
                    if d < 0.0 && rho > 0.0 {
                        // The sound speed, also in a magnetic scene: a
                        // linear term with the fast speed makes q far
                        // exceed p where β is low, and where the flow turns
                        // within a step its (negative) work then takes more
                        // internal energy than the particles hold
                        // (Orszag–Tang at 256² fails so, docs/mhd.md).
                        let cs = (gas * p.max(0.0) / rho).sqrt();
                        q = keep
                            * rho
                            * (visc.quadratic * l * l * d * d - visc.linear * cs * l * d);
                    }
                    prow[i] = p;
                    trow[i] = (p + q) * area;

                    let rho = s.rho[k];
                    if !open || rho <= 0.0 {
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
                    let q = if d < 0.0 {
                        2.0 * keep * (visc.linear * cs + visc.quadratic * l * d.abs())
                    } else {
                        0.0
                    };
                    let sig = umax + cs + q;
                    if sig > best.0 || !sig.is_finite() {
                        best = (sig, k);
                        open = sig.is_finite();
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
        for f in [&mut self.div, &mut self.ptot, &mut self.pcell] {
            grid.fill(Stagger::Cell, f, None);
        }
        if speed > 0.0 || !speed.is_finite() {
            (cfl * l / speed, at)
        } else {
            (f64::INFINITY, at)
        }
    }

    fn advance(&mut self, grid: &Grid, s: &mut GridState, dt: f64) {
        let nxc = grid.x.len(Stagger::Cell);
        let nxn = grid.x.len(Stagger::Node);
        let area = grid.cell_area();
        let (hx, hy) = (0.5 / grid.x.d, 0.5 / grid.y.d);

        // The viscous pressure `ptot` (and `pcell`, the pressure of the
        // work) and D(uⁿ) `div` come from stable_dt, for the same state.
        if self.midpoint {
            // The half-step pressure of each Lagrangian cell, advanced over
            // Δt/2 with D(uⁿ): dp/dt = −(γ p + (γ − 1) q) ∇·u, its adiabatic
            // part integrated exactly (p* > 0 whatever the step), q kept.
            let (g, half) = (self.gamma, 0.5 * dt);
            self.ptot
                .par_iter_mut()
                .zip(self.pcell.par_iter_mut())
                .zip(self.div.par_iter())
                .for_each(|((t, p), &d)| {
                    let q = *t / area - *p;
                    let ps = *p * (-g * half * d).exp() - (g - 1.0) * q * half * d;
                    *p = ps;
                    *t = (ps + q) * area;
                });
        }

        // Lorentz force as the divergence of the Maxwell stress
        // T = B B − |B|²/2 I, with the same node operator as the pressure
        // force: momentum is conserved exactly.
        if let Some(b) = &s.magnetic {
            let (mxx, mxy) = self
                .maxwell
                .get_or_insert_with(|| (grid.field(Stagger::Cell), grid.field(Stagger::Cell)));
            let (u, v) = (&s.node_u, &s.node_v);
            let half = if self.midpoint { 0.5 * dt } else { 0.0 };
            mxx.par_iter_mut()
                .zip(mxy.par_iter_mut())
                .enumerate()
                .for_each(|(k, (xx, xy))| {
                    let (mut bx, mut by) = (b.x[k], b.y[k]);
                    if half > 0.0 {
                        // The half-step field of the Lagrangian cell,
                        // dB/dt = (B·∇)u − B ∇·u with the cell's ∇uⁿ.
                        let (i, j) = (k % nxc, k / nxc);
                        let [ux, uy, vx, vy] = velocity_gradient(u, v, nxn, i, j, hx, hy);
                        (bx, by) = (
                            bx + half * (by * uy - bx * vy),
                            by + half * (bx * vx - by * ux),
                        );
                    }
                    *xx = 0.5 * area * (bx * bx - by * by);
                    *xy = area * bx * by;
                });
        }
        let cxc = grid.x.canonical(Stagger::Cell);
        let cyc = grid.y.canonical(Stagger::Cell);

        // Node momentum: u^L = uⁿ + Δt F/m, F = −w G((p + q) V), and its
        // increment Δu = u^L − uⁿ, every node.
        let maxwell = self.maxwell.as_ref().filter(|_| s.magnetic.is_some());
        let floor = self.node_mass_floor;
        // (A macro: the corrector does the same with `ptot` changed, on
        // the nodes beside the cells `marks` marks.)
        macro_rules! update_nodes {
            ($marks:expr) => {
                NodeForce {
                    grid,
                    h: (hx, hy),
                    ptot: &self.ptot,
                    maxwell,
                    mass: &s.node_mass,
                    cell_mass: &s.cell_mass,
                    u: &s.node_u,
                    v: &s.node_v,
                    floor,
                    dt,
                }
                .update(
                    NodeRows {
                        ul: &mut s.node_ul,
                        vl: &mut s.node_vl,
                        du: &mut s.node_du,
                        dv: &mut s.node_dv,
                        ix: &mut self.impulse_x,
                        iy: &mut self.impulse_y,
                        heat: &mut s.node_heat,
                        redone: &mut self.redone,
                    },
                    $marks,
                )
            };
        }
        let uses = update_nodes!(None);
        // The limiter's uses do not depend on the pressure, so the
        // corrector below (which counts only the nodes it redoes) changes
        // neither them nor whether heat is owed.
        self.limiter_uses += uses;
        s.node_heat_active = uses > 0;
        fill_nodes(grid, s);

        // Cell work with the time-centred velocity: ΔE = −Δt ΔV (p + q) D(ū),
        // split into its pressure and viscous parts. Compression-only
        // viscosity, kept so over the step: where the time-centred
        // divergence of a cell with q > 0 comes out expanding (the flow
        // turned within the step), q's work would be negative and can take
        // more internal energy than the cell's particles hold (Orszag–Tang
        // at 256²). Such cells drop q (marked in `turned`) and the nodes
        // around them are updated again (one corrector pass); force and
        // work stay adjoint.
        let work = CellWork {
            grid,
            h: (hx, hy),
            pcell: &self.pcell,
            div: &self.div,
            dt,
        };
        let turned: u64 = {
            let (ul, vl) = (&s.node_ul, &s.node_vl);
            self.ptot
                .par_chunks_mut(nxc)
                .zip(self.turned.par_chunks_mut(nxc))
                .zip(s.cell_work_p.par_chunks_mut(nxc))
                .zip(s.cell_work_q.par_chunks_mut(nxc))
                .zip(s.cell_div.par_chunks_mut(nxc))
                .enumerate()
                .map(|(j, ((((row, mark), wp), wq), dv))| {
                    let mut turned = 0;
                    if !cyc.contains(&j) {
                        return turned;
                    }
                    for i in cxc.clone() {
                        let k = j * nxc + i;
                        let sum = work.divergence_sum(ul, vl, i, j);
                        let drop = row[i] - area * work.pcell[k] > 0.0 && sum > 0.0;
                        if drop {
                            row[i] = area * work.pcell[k];
                            turned += 1;
                        }
                        mark[i] = if drop { 1.0 } else { 0.0 };
                        (dv[i], wp[i], wq[i]) = work.of(k, row[i], sum);
                    }
                    turned
                })
                .sum()
        };
        if turned > 0 {
            self.viscosity_dropped += turned;
            grid.fill(Stagger::Cell, &mut self.ptot, None);
            grid.fill(Stagger::Cell, &mut self.turned, None);
            // The nodes that read a dropped cell's pressure, updated again
            // as the first pass updates every node.
            update_nodes!(Some(&self.turned));
            fill_nodes(grid, s);
            grid.fill(Stagger::Node, &mut self.redone, None);
            // The cells with a node updated again, with the pressure kept.
            let (ul, vl) = (&s.node_ul, &s.node_vl);
            let (ptot, redone) = (&self.ptot, &self.redone);
            s.cell_work_p
                .par_chunks_mut(nxc)
                .zip(s.cell_work_q.par_chunks_mut(nxc))
                .zip(s.cell_div.par_chunks_mut(nxc))
                .enumerate()
                .for_each(|(j, ((wp, wq), dv))| {
                    if !cyc.contains(&j) {
                        return;
                    }
                    let (below, above) = (
                        &redone[j * nxn..(j + 1) * nxn],
                        &redone[(j + 1) * nxn..(j + 2) * nxn],
                    );
                    if !below.iter().chain(above).any(|&m| m != 0.0) {
                        return;
                    }
                    for i in cxc.clone() {
                        if below[i] + below[i + 1] + above[i] + above[i + 1] == 0.0 {
                            continue;
                        }
                        let k = j * nxc + i;
                        let sum = work.divergence_sum(ul, vl, i, j);
                        (dv[i], wp[i], wq[i]) = work.of(k, ptot[k], sum);
                    }
                });
        }
        grid.fill(Stagger::Cell, &mut s.cell_work_p, None);
        grid.fill(Stagger::Cell, &mut s.cell_work_q, None);
        grid.fill(Stagger::Cell, &mut s.cell_div, None);
    }
}

/// Fills the ghosts of the Lagrangian node velocities (and of the heat
/// owed, when any) and computes the ghosts' increments from them, as the
/// canonical nodes' are.
fn fill_nodes(grid: &Grid, s: &mut GridState) {
    if s.node_heat_active {
        grid.fill(Stagger::Node, &mut s.node_heat, None);
    }
    grid.fill(Stagger::Node, &mut s.node_ul, Some(0));
    grid.fill(Stagger::Node, &mut s.node_vl, Some(1));
    let nxn = grid.x.len(Stagger::Node);
    let cxn = grid.x.canonical(Stagger::Node);
    let cyn = grid.y.canonical(Stagger::Node);
    for (j, ((du, dv), ((ul, vl), (u, v)))) in s
        .node_du
        .chunks_exact_mut(nxn)
        .zip(s.node_dv.chunks_exact_mut(nxn))
        .zip(
            (s.node_ul.chunks_exact(nxn).zip(s.node_vl.chunks_exact(nxn)))
                .zip(s.node_u.chunks_exact(nxn).zip(s.node_v.chunks_exact(nxn))),
        )
        .enumerate()
    {
        let ghosts = if cyn.contains(&j) {
            [0..cxn.start, cxn.end..nxn]
        } else {
            [0..nxn, 0..0]
        };
        for i in ghosts.into_iter().flatten() {
            du[i] = ul[i] - u[i];
            dv[i] = vl[i] - v[i];
        }
    }
}

/// What the node update reads.
#[derive(Clone, Copy)]
struct NodeForce<'a> {
    grid: &'a Grid,
    /// `(1/(2 Δx), 1/(2 Δy))`.
    h: (f64, f64),
    /// `(p + q) ΔV` per cell.
    ptot: &'a [f64],
    maxwell: Option<&'a (Vec<f64>, Vec<f64>)>,
    mass: &'a [f64],
    cell_mass: &'a [f64],
    u: &'a [f64],
    v: &'a [f64],
    floor: f64,
    dt: f64,
}

/// The arrays the node update writes: at the canonical nodes it updates
/// (the ghosts are filled afterwards by [`fill_nodes`]).
struct NodeRows<'a> {
    ul: &'a mut [f64],
    vl: &'a mut [f64],
    du: &'a mut [f64],
    dv: &'a mut [f64],
    ix: &'a mut [f64],
    iy: &'a mut [f64],
    heat: &'a mut [f64],
    /// 1 where the corrector updated a node again, else 0 (written only by
    /// the corrector).
    redone: &'a mut [f64],
}

/// One node's update.
struct NodeUpdate {
    ul: f64,
    vl: f64,
    du: f64,
    dv: f64,
    ix: f64,
    iy: f64,
    heat: f64,
    /// Whether the vacuum-edge limiter set the node's mass.
    limited: bool,
}

impl<'a> NodeForce<'a> {
    /// Updates the canonical nodes, or with `marks` (1 per cell whose
    /// pressure changed, ghosts filled) only those beside a marked cell,
    /// marked in `redone`; returns the uses of the vacuum-edge limiter.
    fn update(&self, out: NodeRows, marks: Option<&[f64]>) -> u64 {
        let grid = self.grid;
        let nxn = grid.x.len(Stagger::Node);
        let nxc = grid.x.len(Stagger::Cell);
        let cxn = grid.x.canonical(Stagger::Node);
        let cyn = grid.y.canonical(Stagger::Node);
        out.ul
            .par_chunks_mut(nxn)
            .zip(out.vl.par_chunks_mut(nxn))
            .zip(out.du.par_chunks_mut(nxn).zip(out.dv.par_chunks_mut(nxn)))
            .zip(out.ix.par_chunks_mut(nxn).zip(out.iy.par_chunks_mut(nxn)))
            .zip(
                out.heat
                    .par_chunks_mut(nxn)
                    .zip(out.redone.par_chunks_mut(nxn)),
            )
            .enumerate()
            .map(|(j, ((((ul, vl), (du, dv)), (ix, iy)), (heat, redone)))| {
                if marks.is_some() {
                    redone.fill(0.0);
                }
                if !cyn.contains(&j) {
                    return 0;
                }
                let Some(marks) = marks else {
                    let out = [ul, vl, du, dv, ix, iy, heat];
                    return match (self.floor > 0.0, self.maxwell.is_some()) {
                        (false, false) => self.row::<false, false>(j, out),
                        (false, true) => self.row::<false, true>(j, out),
                        (true, false) => self.row::<true, false>(j, out),
                        (true, true) => self.row::<true, true>(j, out),
                    };
                };
                // Cells (i-1, j-1), (i, j-1), (i-1, j), (i, j) around node (i, j).
                let (below, here) = (
                    &marks[(j - 1) * nxc..j * nxc],
                    &marks[j * nxc..(j + 1) * nxc],
                );
                if !below.iter().chain(here).any(|&m| m != 0.0) {
                    return 0;
                }
                let mut uses = 0u64;
                for i in cxn.clone() {
                    if below[i - 1] + below[i] + here[i - 1] + here[i] == 0.0 {
                        continue;
                    }
                    redone[i] = 1.0;
                    let n = self.at(i, j);
                    (ul[i], vl[i], du[i], dv[i]) = (n.ul, n.vl, n.du, n.dv);
                    (ix[i], iy[i], heat[i]) = (n.ix, n.iy, n.heat);
                    uses += u64::from(n.limited);
                }
                uses
            })
            .sum()
    }

    /// The update of canonical row `j`, every node of it, written to
    /// `[ul, vl, du, dv, ix, iy, heat]`; returns the limiter's uses. The
    /// same bits as [`NodeForce::at`] node by node, computed without
    /// branches (both sides of each choice, then a selection) so that the
    /// compiler can use vector lanes (two, SSE2, in the default build); the
    /// nodes on a wall in x are then done again by `at`.
    #[inline(always)]
    fn row<const FLOOR: bool, const MAXWELL: bool>(&self, j: usize, out: [&mut [f64]; 7]) -> u64 {
        let (ax, ay) = (&self.grid.x, &self.grid.y);
        let nxn = ax.len(Stagger::Node);
        let nxc = ax.len(Stagger::Cell);
        let (hx, hy) = self.h;
        let (dt, floor) = (self.dt, self.floor);
        let c = ax.canonical(Stagger::Node);
        let (i0, n) = (c.start, c.len());
        // Node i0 + i of the row reads cells (i0 + i - 1, j - 1),
        // (i0 + i, j - 1), (i0 + i - 1, j) and (i0 + i, j).
        type Cells<'c> = (&'c [f64], &'c [f64], &'c [f64], &'c [f64]);
        let (b, t) = ((j - 1) * nxc + i0, j * nxc + i0);
        let cells = |f: &'a [f64]| -> Cells<'a> {
            (
                &f[b - 1..b - 1 + n],
                &f[b..b + n],
                &f[t - 1..t - 1 + n],
                &f[t..t + n],
            )
        };
        let (p00, p10, p01, p11) = cells(self.ptot);
        let (m00, m10, m01, m11) = cells(self.cell_mass);
        let ((xx00, xx10, xx01, xx11), (xy00, xy10, xy01, xy11)) = match (MAXWELL, self.maxwell) {
            (true, Some((xx, xy))) => (cells(xx), cells(xy)),
            // Unread: any slices of the right length.
            (false, _) => (cells(self.ptot), cells(self.ptot)),
            (true, None) => unreachable!("the Maxwell variant runs only with a Maxwell stress"),
        };
        let k = j * nxn + i0;
        let (mass, u, v) = (&self.mass[k..k + n], &self.u[k..k + n], &self.v[k..k + n]);
        let wx = &ax.node_weights()[i0..i0 + n];
        let wy = ay.node_weight(j);
        let wall_y = ay.is_wall_node(j);
        let [ul, vl, du, dv, ix, iy, heat] = out;
        let (ul, vl, du, dv) = (
            &mut ul[i0..i0 + n],
            &mut vl[i0..i0 + n],
            &mut du[i0..i0 + n],
            &mut dv[i0..i0 + n],
        );
        let (ix, iy, heat) = (
            &mut ix[i0..i0 + n],
            &mut iy[i0..i0 + n],
            &mut heat[i0..i0 + n],
        );
        let mut uses = 0u64;
        for i in 0..n {
            let m_node = mass[i];
            let gx = hx * (p11[i] + p10[i] - p01[i] - p00[i]);
            let gy = hy * (p11[i] + p01[i] - p10[i] - p00[i]);
            let (mut lx, mut ly) = (0.0, 0.0);
            if MAXWELL {
                let dxx = hx * (xx11[i] + xx10[i] - xx01[i] - xx00[i]);
                let dyx = hy * (xx11[i] + xx01[i] - xx10[i] - xx00[i]);
                let dxy = hx * (xy11[i] + xy10[i] - xy01[i] - xy00[i]);
                let dyy = hy * (xy11[i] + xy01[i] - xy10[i] - xy00[i]);
                lx = dxx + dyy;
                ly = dxy - dyx;
            }
            let w = wx[i] * wy;
            let mut m = m_node;
            let mut limited = false;
            if FLOOR {
                let mean = 0.25 * w * (m00[i] + m01[i] + m10[i] + m11[i]);
                limited = m_node < floor * mean;
                m = if limited { floor * mean } else { m_node };
            }
            let a_x = w * (lx - gx) / m;
            let a_y = if wall_y { 0.0 } else { w * (ly - gy) / m };
            let dux = dt * a_x;
            let duy = dt * a_y;
            let (l_u, l_v) = (u[i] + dux, v[i] + duy);
            let owed =
                (m - m_node) * ((u[i] + 0.5 * dux) * dux + (v[i] + 0.5 * duy) * duy) / m_node;
            // As `at`'s test (a NaN mass is live there too).
            let live = m_node > 0.0 || m_node.is_nan();
            ul[i] = if live { l_u } else { 0.0 };
            vl[i] = if live { l_v } else { 0.0 };
            du[i] = if live { l_u - u[i] } else { 0.0 - u[i] };
            dv[i] = if live { l_v - v[i] } else { 0.0 - v[i] };
            ix[i] = if live { -dt * w * gx } else { 0.0 };
            iy[i] = if live && !wall_y { -dt * w * gy } else { 0.0 };
            heat[i] = if live && limited { owed } else { 0.0 };
            uses += u64::from(live & limited);
        }
        // The wall nodes in x (their acceleration and impulse across it are zero).
        for s in [i0, i0 + n - 1] {
            if ax.is_wall_node(s) {
                let r = self.at(s, j);
                let i = s - i0;
                (ul[i], vl[i], du[i], dv[i]) = (r.ul, r.vl, r.du, r.dv);
                (ix[i], iy[i], heat[i]) = (r.ix, r.iy, r.heat);
            }
        }
        uses
    }

    /// The update of canonical node `(i, j)` (storage indices).
    #[inline(always)]
    fn at(&self, i: usize, j: usize) -> NodeUpdate {
        let (ax, ay) = (&self.grid.x, &self.grid.y);
        let nxn = ax.len(Stagger::Node);
        let nxc = ax.len(Stagger::Cell);
        let (hx, hy) = self.h;
        let (ptot, dt) = (self.ptot, self.dt);
        let k = j * nxn + i;
        let (u, v) = (self.u[k], self.v[k]);
        let m = self.mass[k];
        if m <= 0.0 {
            return NodeUpdate {
                ul: 0.0,
                vl: 0.0,
                du: 0.0 - u,
                dv: 0.0 - v,
                ix: 0.0,
                iy: 0.0,
                heat: 0.0,
                limited: false,
            };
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
        if let Some((xx, xy)) = self.maxwell {
            let dx = |f: &[f64]| hx * (f[c11] + f[c10] - f[c01] - f[c00]);
            let dy = |f: &[f64]| hy * (f[c11] + f[c01] - f[c10] - f[c00]);
            lx = dx(xx) + dy(xy);
            ly = dx(xy) - dy(xx);
        }
        let w = ax.node_weight(i) * ay.node_weight(j);
        let mut m = m;
        let mut limited = false;
        if self.floor > 0.0 {
            let cm = self.cell_mass;
            let mean = 0.25 * w * (cm[c00] + cm[c01] + cm[c10] + cm[c11]);
            if m < self.floor * mean {
                m = self.floor * mean;
                limited = true;
            }
        }
        let mut a_x = w * (lx - gx) / m;
        let mut a_y = w * (ly - gy) / m;
        // The impulse of the pressure force itself (not of a limited
        // acceleration; the Lorentz force's work is an exchange with the
        // field, not with the cells).
        let mut ix = -dt * w * gx;
        let mut iy = -dt * w * gy;
        if ax.is_wall_node(i) {
            a_x = 0.0;
            ix = 0.0;
        }
        if ay.is_wall_node(j) {
            a_y = 0.0;
            iy = 0.0;
        }
        let (dux, duy) = (dt * a_x, dt * a_y);
        let (ul, vl) = (u + dux, v + duy);
        let mut heat = 0.0;
        if m > m_node {
            // The force did work ū·F Δt = m ū·Δu, the node gained only
            // m_node ū·Δu: owe the rest to its particles as heat.
            let ubar = (u + 0.5 * dux, v + 0.5 * duy);
            heat = (m - m_node) * (ubar.0 * dux + ubar.1 * duy) / m_node;
        }
        NodeUpdate {
            ul,
            vl,
            du: ul - u,
            dv: vl - v,
            ix,
            iy,
            heat,
            limited,
        }
    }
}

/// What the cell work reads besides the node velocities and `(p + q) ΔV`.
#[derive(Clone, Copy)]
struct CellWork<'a> {
    grid: &'a Grid,
    /// `(1/(2 Δx), 1/(2 Δy))`.
    h: (f64, f64),
    pcell: &'a [f64],
    /// `D(uⁿ)` per cell.
    div: &'a [f64],
    dt: f64,
}

impl CellWork<'_> {
    /// `D(uⁿ) + D(u^L)` of canonical cell `(i, j)`.
    #[inline(always)]
    fn divergence_sum(&self, ul: &[f64], vl: &[f64], i: usize, j: usize) -> f64 {
        let ax = &self.grid.x;
        let nxn = ax.len(Stagger::Node);
        let k = j * ax.len(Stagger::Cell) + i;
        self.div[k] + divergence(ul, vl, nxn, i, j, self.h.0, self.h.1)
    }

    /// `(D(ū), ΔE_p, ΔE_q)` of cell `k` from its `(p + q) ΔV` and
    /// divergence sum.
    #[inline(always)]
    fn of(&self, k: usize, ptot: f64, sum: f64) -> (f64, f64, f64) {
        let (area, dt, d) = (self.grid.cell_area(), self.dt, 0.5 * sum);
        // As grouped here: (−Δt ΔV) p, not −Δt (ΔV p), where ΔV is not a
        // power of two.
        (
            d,
            -dt * area * self.pcell[k] * d,
            -dt * (ptot - area * self.pcell[k]) * d,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Axis, Boundary};

    /// Christensen's limiter tells a smooth compression from a shock: in a
    /// uniform compression along x or along y (`u = −x` or `v = −y`: every
    /// cell's divergence −1, so r = 1) the limited viscosity is zero, the
    /// plain one `ρ(c₂ l² + c₁ c_s l)` per cell, and the limited time step
    /// is the one without viscosity's signal speed (longer than the plain
    /// one by `(c + 2(c₁ c_s + c₂ l))/c`, c = c_s + |u|max); at a velocity
    /// jump along either axis, whose compression sits in one row of cells
    /// beside rows at rest (r = 0), the limited and the plain `q` agree.
    #[test]
    fn christensen_limiter_keeps_shocks_and_drops_smooth_compression() {
        let p = Boundary::Periodic;
        let grid = Grid::new(Axis::new(8, 0.0, 1.0, p, p), Axis::new(8, 0.0, 1.0, p, p));
        let area = grid.cell_area();
        let ctx = BuildContext {
            grid: &grid,
            gamma: 1.4,
            particles_per_cell: 4,
            t_end: 1.0,
            integration: Default::default(),
        };
        // q per canonical cell (row-major) and the time step, for a node
        // velocity f(position along the axis) along x (axis 0) or y (1).
        let q_of = |limiter: &str, axis: usize, f: &dyn Fn(f64) -> f64| -> (Vec<f64>, f64) {
            let solver: ExplicitLagrangian =
                serde_json::from_str(&format!(r#"{{"viscosity": {{"limiter": "{limiter}"}}}}"#))
                    .unwrap();
            let mut run = solver.runtime(&ctx);
            let mut s = GridState::new(&grid, false, false);
            let nxn = grid.x.len(Stagger::Node);
            for j in 0..grid.y.len(Stagger::Node) {
                for i in 0..nxn {
                    let (x, y) = (
                        grid.x.position(i, Stagger::Node),
                        grid.y.position(j, Stagger::Node),
                    );
                    if axis == 0 {
                        s.node_u[j * nxn + i] = f(x);
                    } else {
                        s.node_v[j * nxn + i] = f(y);
                    }
                }
            }
            s.rho.fill(1.0);
            s.p.fill(1.0);
            let (dt, _) = run.stable_dt(&grid, &s, 1.4, 0.4);
            let mut q = Vec::new();
            for j in grid.y.canonical(Stagger::Cell) {
                for i in grid.x.canonical(Stagger::Cell) {
                    q.push(run.ptot[grid.index(Stagger::Cell, i, j)] / area - 1.0);
                }
            }
            (q, dt)
        };
        let (l, cs) = (grid.x.d, 1.4f64.sqrt());
        // Away from the periodic seam, where the compression wraps.
        let inside =
            |k: usize, axis: usize| (1..7).contains(&if axis == 0 { k % 8 } else { k / 8 });
        let uniform = |x: f64| -(x - 0.5);
        for axis in [0, 1] {
            let (plain, dt_plain) = q_of("none", axis, &uniform);
            let (limited, dt_limited) = q_of("christensen", axis, &uniform);
            for (k, (&a, &b)) in plain.iter().zip(&limited).enumerate() {
                if inside(k, axis) {
                    assert!(
                        (a - (l * l + 0.2 * cs * l)).abs() < 1e-12,
                        "{axis} {k}: {a}"
                    );
                    assert!(b.abs() < 1e-15, "{axis} {k}: {b}");
                }
            }
            // The fastest cells: |u| = 0.5 at the seam's neighbours.
            let c = cs + 0.5;
            let want = (c + 2.0 * (0.2 * cs + l)) / c;
            assert!(
                (dt_limited / dt_plain - want).abs() < 1e-9,
                "{axis}: {dt_limited} / {dt_plain}, want {want}"
            );
            let jump = |x: f64| if x < 0.5 - 1e-9 { 1.0 } else { 0.0 };
            let (plain, _) = q_of("none", axis, &jump);
            let (limited, _) = q_of("christensen", axis, &jump);
            assert!(plain.iter().any(|&q| q > 0.1), "{axis}: {plain:?}");
            for (a, b) in plain.iter().zip(&limited) {
                assert!((a - b).abs() < 1e-15, "{axis}: {a} {b}");
            }
        }
    }

    /// One viscosity coefficient may be given alone; the other keeps its
    /// default.
    #[test]
    fn one_viscosity_coefficient_keeps_the_other_default() {
        let s: ExplicitLagrangian =
            serde_json::from_str(r#"{"viscosity": {"linear": 0.5}}"#).unwrap();
        assert_eq!((s.viscosity.linear, s.viscosity.quadratic), (0.5, 1.0));
        let s: ExplicitLagrangian =
            serde_json::from_str(r#"{"viscosity": {"quadratic": 2.0}}"#).unwrap();
        assert_eq!((s.viscosity.linear, s.viscosity.quadratic), (0.2, 2.0));
    }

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

    /// The corrector updates again only the nodes around the cells that
    /// dropped their viscosity, and then only the cells around those nodes.
    /// Whatever it leaves must be what updating every node and cell again
    /// gives, bit for bit, and the viscous pressure and the cell work must
    /// be what the formulas give computed pass by pass, as the reference
    /// (spelled out here; the grid's cell area, 0.7/108, is not a power of
    /// two, so a regrouped product shows, and Δx ≠ Δy). Checked on grids with periodic
    /// sides, walls and an outflow side (a dropped cell on a periodic side
    /// changes nodes on the far side through its ghost), both pressures,
    /// with and without the vacuum-edge limiter (heat owed) and a magnetic
    /// field, both time integrations (the midpoint's half-step pressure
    /// computed here again), nodes without mass among them. The reference nodes come from
    /// `NodeForce::at`, node by node; the first pass's branch-free rows
    /// (`NodeForce::row`, all four variants) are also checked against it at
    /// every node, with massless nodes that move and a NaN mass.
    #[test]
    fn corrector_leaves_what_a_full_second_pass_gives() {
        use crate::grid::GHOST;
        // Dropped cells seen on a periodic side in x, in y, and beside a
        // wall or an outflow side.
        let mut covered = [false; 3];
        let (nx, ny) = (12, 9);
        for (bx, by) in [
            (
                (Boundary::Periodic, Boundary::Periodic),
                (Boundary::Periodic, Boundary::Periodic),
            ),
            (
                (Boundary::Wall, Boundary::Outflow),
                (Boundary::Periodic, Boundary::Periodic),
            ),
            (
                (Boundary::Periodic, Boundary::Periodic),
                (Boundary::Wall, Boundary::Wall),
            ),
            (
                (Boundary::Wall, Boundary::Wall),
                (Boundary::Outflow, Boundary::Wall),
            ),
        ] {
            let forms = [Integration::SymplecticEuler, Integration::Midpoint];
            for (pressure, magnetic, floor, integration) in [
                (PressureFrom::Density, false, 0.5),
                (PressureFrom::Energy, true, 0.5),
                (PressureFrom::Density, true, 0.0),
                (PressureFrom::Energy, false, 0.0),
            ]
            .into_iter()
            .flat_map(|(p, m, f)| forms.map(|i| (p, m, f, i)))
            {
                let grid = Grid::new(
                    Axis::new(nx, 0.0, 1.0, bx.0, bx.1),
                    // Δy ≠ Δx: a swapped half-width shows.
                    Axis::new(ny, 0.0, 0.7, by.0, by.1),
                );
                let area = grid.cell_area();
                let ctx = BuildContext {
                    grid: &grid,
                    gamma: 1.4,
                    particles_per_cell: 4,
                    t_end: 1.0,
                    integration,
                };
                let solver = ExplicitLagrangian {
                    pressure,
                    node_mass_floor: floor,
                    ..serde_json::from_str(r#"{}"#).unwrap()
                };
                let mut run = solver.runtime(&ctx);
                let mut s = GridState::new(&grid, false, magnetic);
                // A rough field: small node masses (the limiter acts where
                // it is on), a slow converging and diverging flow (q > 0 in
                // about half the cells) and pressure forces that turn it
                // within the step.
                let hash = |k: usize, a: usize| (((k * a + 17) % 101) as f64 / 101.0 * 6.3).sin();
                for k in 0..s.node_mass.len() {
                    // Some nodes without mass, the rest down to a few
                    // per cent of their cells'.
                    s.node_mass[k] = if k % 23 == 5 {
                        0.0
                    } else {
                        0.02 + 0.5 * (1.0 + hash(k, 37))
                    };
                    s.node_u[k] = 0.01 * s.node_mass[k] * hash(k, 13);
                    s.node_v[k] = 0.01 * s.node_mass[k] * hash(k, 7);
                }
                for k in 0..s.cell_mass.len() {
                    s.cell_mass[k] = 0.6 + 0.4 * hash(k, 11);
                    s.cell_energy[k] = s.cell_mass[k] * (1.0 + 0.5 * hash(k, 5));
                }
                if let Some(b) = s.magnetic.as_mut() {
                    for k in 0..b.x.len() {
                        (b.x[k], b.y[k]) = (0.3 * hash(k, 3), 0.2 * hash(k, 19));
                    }
                    grid.fill(Stagger::Cell, &mut b.x, None);
                    grid.fill(Stagger::Cell, &mut b.y, None);
                }
                crate::state::derive_primitives(&grid, &mut s, 1.4);
                let (dt, _) = run.stable_dt(&grid, &s, 1.4, 0.4);

                // The reference D(uⁿ) and (p + q) ΔV, each in a pass of
                // its own: the divergence of the canonical cells, filled;
                // the pressure of every cell, ghosts from their own
                // (filled) inputs.
                let nxn = grid.x.len(Stagger::Node);
                let nxc = grid.x.len(Stagger::Cell);
                let (hx, hy, l) = (0.5 / grid.x.d, 0.5 / grid.y.d, grid.x.d.min(grid.y.d));
                let mut div = grid.field(Stagger::Cell);
                for j in grid.y.canonical(Stagger::Cell) {
                    for i in grid.x.canonical(Stagger::Cell) {
                        div[j * nxc + i] = divergence(&s.node_u, &s.node_v, nxn, i, j, hx, hy);
                    }
                }
                grid.fill(Stagger::Cell, &mut div, None);
                let (mut ptot, mut pcell) = (grid.field(Stagger::Cell), grid.field(Stagger::Cell));
                for k in 0..ptot.len() {
                    let (p, rho) = match pressure {
                        PressureFrom::Density => (s.p[k], s.rho[k]),
                        PressureFrom::Energy => {
                            ((1.4 - 1.0) * s.cell_energy[k] / area, s.cell_mass[k] / area)
                        }
                    };
                    let (d, v) = (div[k], solver.viscosity);
                    let mut q = 0.0;
                    if d < 0.0 && rho > 0.0 {
                        let cs = (1.4 * p.max(0.0) / rho).sqrt();
                        q = rho * (v.quadratic * l * l * d * d - v.linear * cs * l * d);
                    }
                    pcell[k] = p;
                    ptot[k] = (p + q) * area;
                }
                let bits = |f: &[f64]| f.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                let case = format!(
                    "{bx:?}/{by:?} {pressure:?}, B {magnetic}, floor {floor}, {integration:?}"
                );
                assert_eq!(bits(&run.div), bits(&div), "{case}: div");
                assert_eq!(bits(&run.ptot), bits(&ptot), "{case}: (p + q) ΔV");
                assert_eq!(bits(&run.pcell), bits(&pcell), "{case}: p");
                if integration == Integration::Midpoint {
                    // The half-step pressure the advance takes its forces
                    // and work from: p advanced over Δt/2 with D(uⁿ), q kept.
                    let (g, half) = (1.4, 0.5 * dt);
                    for k in 0..ptot.len() {
                        let q = ptot[k] / area - pcell[k];
                        let p =
                            pcell[k] * (-g * half * div[k]).exp() - (g - 1.0) * q * half * div[k];
                        (pcell[k], ptot[k]) = (p, (p + q) * area);
                    }
                }

                run.advance(&grid, &mut s, dt);
                let (dropped, uses) = (run.viscosity_dropped as usize, run.limiter_uses);
                assert!(dropped > 0 && dropped < grid.cells(), "{dropped} dropped");
                assert_eq!(uses > 0, floor > 0.0, "the limiter acts where it is on");
                // The dropped cells keep only their pressure.
                for (k, &m) in run.turned.iter().enumerate() {
                    if m != 0.0 {
                        ptot[k] = area * pcell[k];
                    }
                }
                assert_eq!(bits(&run.ptot), bits(&ptot), "{case}: (p + q) ΔV after");

                // Every node and cell again, from the final (p + q) ΔV.
                let rt = &run;
                let mut full = s.clone();
                let maxwell = rt.maxwell.as_ref().filter(|_| magnetic);
                let nodes = NodeForce {
                    grid: &grid,
                    h: (hx, hy),
                    ptot: &ptot,
                    maxwell,
                    mass: &s.node_mass,
                    cell_mass: &s.cell_mass,
                    u: &s.node_u,
                    v: &s.node_v,
                    floor,
                    dt,
                };
                let mut full_uses = 0;
                let (mut ix, mut iy) = (grid.field(Stagger::Node), grid.field(Stagger::Node));
                for j in grid.y.canonical(Stagger::Node) {
                    for i in grid.x.canonical(Stagger::Node) {
                        let k = j * nxn + i;
                        let n = nodes.at(i, j);
                        (full.node_ul[k], full.node_vl[k]) = (n.ul, n.vl);
                        (full.node_du[k], full.node_dv[k]) = (n.du, n.dv);
                        (ix[k], iy[k], full.node_heat[k]) = (n.ix, n.iy, n.heat);
                        full_uses += u64::from(n.limited);
                    }
                }
                assert_eq!(uses, full_uses);
                // The first pass's rows against `at` at every node (the
                // corrector overwrote some above), here with moving
                // massless nodes and one NaN mass besides.
                let (mut mass, mut u, mut v) =
                    (s.node_mass.clone(), s.node_u.clone(), s.node_v.clone());
                for k in 0..mass.len() {
                    if mass[k] == 0.0 {
                        (u[k], v[k]) = (0.3, -0.2);
                    }
                }
                mass[GHOST * nxn + GHOST + 3] = f64::NAN;
                let nodes = NodeForce {
                    mass: &mass,
                    u: &u,
                    v: &v,
                    ..nodes
                };
                let mut rows: Vec<Vec<f64>> = (0..8).map(|_| grid.field(Stagger::Node)).collect();
                let [ul, vl, du, dv, rx, ry, heat, redone] = &mut rows[..] else {
                    unreachable!()
                };
                let out = NodeRows {
                    ul,
                    vl,
                    du,
                    dv,
                    ix: rx,
                    iy: ry,
                    heat,
                    redone,
                };
                let row_uses = nodes.update(out, None);
                let same =
                    |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
                let mut at_uses = 0;
                for j in grid.y.canonical(Stagger::Node) {
                    for i in grid.x.canonical(Stagger::Node) {
                        let (k, n) = (j * nxn + i, nodes.at(i, j));
                        at_uses += u64::from(n.limited);
                        let want = [n.ul, n.vl, n.du, n.dv, n.ix, n.iy, n.heat];
                        for (q, w) in want.into_iter().enumerate() {
                            assert!(
                                same(rows[q][k], w),
                                "{bx:?}/{by:?}: row output {q} at node ({i}, {j})"
                            );
                        }
                    }
                }
                assert_eq!(row_uses, at_uses);
                fill_nodes(&grid, &mut full);
                // The reference cell work, in a pass of its own.
                let (ul, vl) = (&full.node_ul, &full.node_vl);
                for j in grid.y.canonical(Stagger::Cell) {
                    for i in grid.x.canonical(Stagger::Cell) {
                        let k = j * nxc + i;
                        let d = 0.5 * (div[k] + divergence(ul, vl, nxn, i, j, hx, hy));
                        full.cell_div[k] = d;
                        full.cell_work_p[k] = -dt * area * pcell[k] * d;
                        full.cell_work_q[k] = -dt * (ptot[k] - area * pcell[k]) * d;
                    }
                }
                for f in [
                    &mut full.cell_div,
                    &mut full.cell_work_p,
                    &mut full.cell_work_q,
                ] {
                    grid.fill(Stagger::Cell, f, None);
                }
                for (name, got, want) in [
                    ("u^L", &s.node_ul, &full.node_ul),
                    ("v^L", &s.node_vl, &full.node_vl),
                    ("du", &s.node_du, &full.node_du),
                    ("dv", &s.node_dv, &full.node_dv),
                    ("heat", &s.node_heat, &full.node_heat),
                    ("div", &s.cell_div, &full.cell_div),
                    ("work p", &s.cell_work_p, &full.cell_work_p),
                    ("work q", &s.cell_work_q, &full.cell_work_q),
                ] {
                    assert_eq!(bits(got), bits(want), "{case}: {name}");
                }
                let canonical = |f: &[f64], g: &[f64]| {
                    grid.y.canonical(Stagger::Node).all(|j| {
                        grid.x.canonical(Stagger::Node).all(|i| {
                            let k = j * nxn + i;
                            f[k].to_bits() == g[k].to_bits()
                        })
                    })
                };
                assert!(canonical(&rt.impulse_x, &ix), "{case}: impulse x");
                assert!(canonical(&rt.impulse_y, &iy), "{case}: impulse y");
                // Where the dropped cells sat: on the first or last column
                // or row (ghost images across a periodic side), beside a
                // wall or an outflow side.
                let cx = grid.x.canonical(Stagger::Cell);
                let cy = grid.y.canonical(Stagger::Cell);
                let marked = |i: usize, j: usize| rt.turned[j * nxc + i] != 0.0;
                let col = |i: usize| cy.clone().any(|j| marked(i, j));
                let row = |j: usize| cx.clone().any(|i| marked(i, j));
                let (x_edge, y_edge) = (
                    col(GHOST) || col(GHOST + nx - 1),
                    row(GHOST) || row(GHOST + ny - 1),
                );
                covered[0] |= bx.0 == Boundary::Periodic && x_edge;
                covered[1] |= by.0 == Boundary::Periodic && y_edge;
                covered[2] |= (bx.0 != Boundary::Periodic && x_edge)
                    || (by.0 != Boundary::Periodic && y_edge);
            }
        }
        assert_eq!(
            covered, [true; 3],
            "dropped cells on the sides of each kind"
        );
    }
}
