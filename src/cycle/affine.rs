//! The affine velocity transfer (`particles.affine`, APIC: Jiang, Schroeder,
//! Selle, Teran & Stomakhin 2015): every particle carries a velocity
//! matrix `C_p` besides its velocity.
//!
//! - Particles → grid: node `n` receives the momentum
//!   `Σ_p W_pn m_p (u_p + C_p (x_n − x_p))`. Written as
//!   `Σ W m (u_p − C_p x_p) + x_n Σ W m C·x̂ + y_n Σ W m C·ŷ` it is the
//!   momentum deposit of a shifted velocity and two more plain deposits
//!   per component, combined on every storage point before the ghost
//!   layers fold (coordinates from the domain's centre, so that the
//!   combination loses at most `n ε` of the affine part, `n` the cells
//!   along the axis).
//! - Grid → particles: `C_p = B_p D⁻¹` with the moments
//!   `B_p = Σ_n W_pn u_n (x_n − x_p)ᵀ` of the end-of-step node velocity,
//!   gathered as fields `x_n u_n`, `y_n u_n`, …, and
//!   `D = M Δx²` per axis, `M` the kernel's constant second moment
//!   ([`Transfers::second_moment`](crate::transfer::Transfers::second_moment)).
//!   An affine velocity field then goes through a whole transfer exactly,
//!   for any particle positions; with `pic_fraction` 1 (APIC) the
//!   transfers also conserve angular momentum (the paper's §5), which FLIP
//!   increments and blends do not promise.
//! - Energy: the grid's kinetic-energy gain owed to particle `p` gains
//!   `Σ_n W_pn (C_p (x_n − x_p))·Δu_n` from its affine momentum; with
//!   `heat_kinetic_deficit` that part joins the particle's own heat
//!   ([`AffineRule::heat`], from the gathered moments of `Δu`), so that
//!   total energy stays exact.

use crate::error::ScenarioError;
use crate::grid::{Grid, Stagger};
use crate::particles::{Column, Particles};
use crate::transfer::{Source, Transfers};
use rayon::prelude::*;

/// Names of the four columns of `C_p`: `∂u/∂x`, `∂u/∂y`, `∂v/∂x`,
/// `∂v/∂y`.
const COLUMNS: [&str; 4] = ["affine.c_xx", "affine.c_xy", "affine.c_yx", "affine.c_yy"];

/// The affine transfer of a scene: its columns, constants and work arrays.
#[derive(Debug)]
pub(crate) struct Affine {
    /// The columns of `C_p` (in the order of [`COLUMNS`]).
    pub(super) columns: [Column; 4],
    /// The constants the grid → particle pieces need.
    pub(super) rule: AffineRule,
    /// The x coordinate of every storage column of nodes, from the centre.
    node_x: Vec<f64>,
    /// Per particle, `u_p − C_p x̂_p` for each velocity component (the
    /// momentum deposit's sources).
    lever: [Vec<f64>; 2],
    /// The four extra node deposits: the sums of `m C·x̂` and `m C·ŷ` for
    /// `u`, then for `v`.
    nodes: [Vec<f64>; 4],
}

impl Affine {
    /// The affine transfer for `grid` and `transfers`, its columns added
    /// to `particles` (zero: the first deposit is PIC's).
    pub(super) fn build(
        grid: &Grid,
        transfers: &dyn Transfers,
        particles: &mut Particles,
    ) -> Result<Self, ScenarioError> {
        let m = transfers.second_moment().ok_or_else(|| {
            ScenarioError::invalid(
                "particles.affine",
                "is true, but the kernel's weights have no constant second moment (the linear B-spline's varies with the particle's position), which the affine transfer divides by",
                "use the quadratic or cubic B-spline (kernel.order 2 or 3) with particles.affine, or set particles.affine false",
            )
        })?;
        let centre = [
            0.5 * (grid.x.lo + grid.x.hi()),
            0.5 * (grid.y.lo + grid.y.hi()),
        ];
        Ok(Affine {
            columns: COLUMNS.map(|name| particles.add_column(name, 0.0)),
            rule: AffineRule {
                inverse_moment: [
                    1.0 / (m * grid.x.d * grid.x.d),
                    1.0 / (m * grid.y.d * grid.y.d),
                ],
                centre,
            },
            node_x: (0..grid.x.len(Stagger::Node))
                .map(|i| grid.x.position(i, Stagger::Node) - centre[0])
                .collect(),
            lever: Default::default(),
            nodes: Default::default(),
        })
    }

    /// The node deposit's sources with the affine transfer, but for the
    /// mass: the momenta `m (u_p − C_p x̂_p)` per component, then `m C·x̂`
    /// and `m C·ŷ` of each (`x̂` from the domain's centre), with the four
    /// node arrays the last go to; [`Affine::combine`] then adds
    /// `x̂_n Σ m C·x̂ + ŷ_n Σ m C·ŷ` to the momenta. Seven sources with
    /// the mass: one batch of the deposit's eight lanes.
    pub(super) fn deposit_parts<'a>(
        &'a mut self,
        grid: &Grid,
        p: &'a Particles,
    ) -> ([Source<'a>; 6], [&'a mut [f64]; 4]) {
        let [xc, yc] = self.rule.centre;
        let c = self.columns.map(|k| p.column(k));
        let flow = [p.u.as_slice(), p.v.as_slice()];
        for ((lever, [cx, cy]), u) in self
            .lever
            .iter_mut()
            .zip([[c[0], c[1]], [c[2], c[3]]])
            .zip(flow)
        {
            lever.clear();
            lever.par_extend(
                (p.x.as_slice(), p.y.as_slice(), cx, cy, u)
                    .into_par_iter()
                    .map(|(x, y, a, b, u)| u - (a * (x - xc) + b * (y - yc))),
            );
        }
        let len = grid.len(Stagger::Node);
        for f in &mut self.nodes {
            f.resize(len, 0.0);
        }
        let m = p.m.as_slice();
        let [lu, lv] = &self.lever;
        let sources = [
            Source::scaled(lu, m),
            Source::scaled(lv, m),
            Source::scaled(c[0], m),
            Source::scaled(c[1], m),
            Source::scaled(c[2], m),
            Source::scaled(c[3], m),
        ];
        let [a, b, e, f] = &mut self.nodes;
        (sources, [a, b, e, f])
    }

    /// Adds `x̂_n Σ W m C·x̂ + ŷ_n Σ W m C·ŷ`, from the deposits of
    /// [`Affine::deposit_parts`], to the node momenta `mu`, `mv` on every
    /// storage point (before the ghost layers fold, as the plain
    /// deposits): with the deposited `Σ W m (u_p − C_p x̂_p)` they make
    /// `Σ_p W m_p (u_p + C_p (x_n − x_p))`.
    pub(super) fn combine(&self, grid: &Grid, mu: &mut [f64], mv: &mut [f64]) {
        let yc = self.rule.centre[1];
        let (nxs, xs) = (self.node_x.len(), &self.node_x[..]);
        let [a, b, e, f] = &self.nodes;
        mu.par_chunks_exact_mut(nxs)
            .zip(mv.par_chunks_exact_mut(nxs))
            .enumerate()
            .for_each(|(j, (ru, rv))| {
                let y = grid.y.position(j, Stagger::Node) - yc;
                let r = j * nxs..(j + 1) * nxs;
                let (a, b) = (&a[r.clone()], &b[r.clone()]);
                let (e, f) = (&e[r.clone()], &f[r]);
                for i in 0..nxs {
                    ru[i] += xs[i] * a[i] + y * b[i];
                    rv[i] += xs[i] * e[i] + y * f[i];
                }
            });
    }
}

/// The node fields whose gathers give the moments: `x_n f_n` and `y_n f_n`
/// for each of `fields` (storage points, ghosts included, so each ghost
/// pairs its value with its own position), into `out` (two per field).
pub(super) fn moment_fields(
    grid: &Grid,
    [xc, yc]: [f64; 2],
    fields: &[&[f64]],
    out: &mut [Vec<f64>],
) {
    let nxs = grid.x.len(Stagger::Node);
    for (f, pair) in fields.iter().zip(out.chunks_exact_mut(2)) {
        let [fx, fy] = pair else { unreachable!() };
        // (Every value is written below: the arrays keep their length
        // from step to step and are not zeroed first.)
        for o in [&mut *fx, &mut *fy] {
            o.resize(f.len(), 0.0);
        }
        fx.par_chunks_exact_mut(nxs)
            .zip(fy.par_chunks_exact_mut(nxs))
            .zip(f.par_chunks_exact(nxs))
            .enumerate()
            .for_each(|(j, ((ox, oy), row))| {
                let y = grid.y.position(j, Stagger::Node) - yc;
                for i in 0..nxs {
                    let x = grid.x.position(i, Stagger::Node) - xc;
                    ox[i] = x * row[i];
                    oy[i] = y * row[i];
                }
            });
    }
}

/// What a piece needs of the affine transfer.
#[derive(Debug, Clone, Copy)]
pub(super) struct AffineRule {
    /// `1/(M Δx²)` and `1/(M Δy²)`: `D⁻¹` per axis.
    pub(super) inverse_moment: [f64; 2],
    /// The point coordinates are measured from (the domain's centre).
    pub(super) centre: [f64; 2],
}

impl AffineRule {
    /// The affine part of the kinetic heat, added to `heat`: per particle
    /// `C_p : Σ_n W (Δu_n (x_n − x_p)ᵀ)`, its own affine momentum's share
    /// of the grid's kinetic-energy gain, from the gathered moments of the
    /// increments `[x Δu, y Δu, x Δv, y Δv]` and the gathered `Δu`, `Δv`.
    pub(super) fn heat(
        self,
        [x, y]: [&[f64]; 2],
        c: [&[f64]; 4],
        [du, dv]: [&[f64]; 2],
        m: [&[f64]; 4],
        heat: &mut [f64],
    ) {
        let [xc, yc] = self.centre;
        for i in 0..heat.len() {
            let (rx, ry) = (x[i] - xc, y[i] - yc);
            heat[i] += c[0][i] * (m[0][i] - rx * du[i])
                + c[1][i] * (m[1][i] - ry * du[i])
                + c[2][i] * (m[2][i] - rx * dv[i])
                + c[3][i] * (m[3][i] - ry * dv[i]);
        }
    }

    /// The new `C_p = B_p D⁻¹` from the gathered end-of-step velocity `ul`,
    /// `vl` and its moments `[x u, y u, x v, y v]`.
    pub(super) fn update(
        self,
        [x, y]: [&[f64]; 2],
        [ul, vl]: [&[f64]; 2],
        m: [&[f64]; 4],
        c: [&mut [f64]; 4],
    ) {
        let [xc, yc] = self.centre;
        let [ix, iy] = self.inverse_moment;
        let [cxx, cxy, cyx, cyy] = c;
        for i in 0..cxx.len() {
            let (rx, ry) = (x[i] - xc, y[i] - yc);
            cxx[i] = (m[0][i] - rx * ul[i]) * ix;
            cxy[i] = (m[1][i] - ry * ul[i]) * iy;
            cyx[i] = (m[2][i] - rx * vl[i]) * ix;
            cyy[i] = (m[3][i] - ry * vl[i]) * iy;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Axis, Boundary};
    use crate::plugins::kernel::{Cubic, Quadratic};
    use crate::transfer::{DepositWorkspace, SplineTransfers};

    /// An affine velocity field `u = A x + b` carried by particles at
    /// irregular positions with unequal masses goes through a whole
    /// transfer exactly (to round-off): every node with mass gets
    /// `A x_n + b`, and every particle gets back its velocity and `C_p = A`,
    /// for both kernels that have a constant second moment. Without the
    /// affine part (PIC) the same cloud's node velocities are off by
    /// `O(|A| Δx)`: the test tells the two apart.
    #[test]
    fn an_affine_velocity_field_goes_through_a_transfer_exactly() {
        let grid = Grid::new(
            Axis::new(16, 0.0, 1.0, Boundary::Periodic, Boundary::Periodic),
            Axis::new(12, -0.5, 0.25, Boundary::Periodic, Boundary::Periodic),
        );
        let a = [[0.7, -1.3], [2.1, 0.4]];
        let b = [0.25, -0.5];
        let field = |x: f64, y: f64| {
            [
                a[0][0] * x + a[0][1] * y + b[0],
                a[1][0] * x + a[1][1] * y + b[1],
            ]
        };
        let kernels: [Box<dyn Transfers>; 2] = [
            Box::new(SplineTransfers::<Quadratic>::default()),
            Box::new(SplineTransfers::<Cubic>::default()),
        ];
        for t in &kernels {
            // A cloud well inside the domain (the periodic seam is not
            // affine), at quasi-random positions.
            let mut p = Particles::default();
            for k in 0..3000 {
                let x = 0.3 + 0.4 * ((k as f64 * 0.618_034) % 1.0);
                let y = -0.3 + 0.3 * ((k as f64 * 0.414_214) % 1.0);
                let [u, v] = field(x, y);
                p.push(x, y, u, v, 1.0 + 0.5 * (k as f64 * 0.3).sin(), 1.0);
            }
            let mut aff = Affine::build(&grid, t.as_ref(), &mut p).unwrap();
            for (col, value) in aff.columns.iter().zip([a[0][0], a[0][1], a[1][0], a[1][1]]) {
                p.column_mut(*col).fill(value);
            }
            let len = grid.len(Stagger::Node);
            let (mut mass, mut mu, mut mv) = (vec![0.0; len], vec![0.0; len], vec![0.0; len]);
            let mut ws = DepositWorkspace::default();
            let node_velocity = |aff: Option<&mut Affine>,
                                 mass: &mut Vec<f64>,
                                 mu: &mut Vec<f64>,
                                 mv: &mut Vec<f64>,
                                 ws: &mut DepositWorkspace| {
                let plain = [
                    Source::plain(&p.m),
                    Source::scaled(&p.u, &p.m),
                    Source::scaled(&p.v, &p.m),
                ];
                match aff {
                    None => t.deposit(
                        &grid,
                        Stagger::Node,
                        (&p.x, &p.y),
                        &plain,
                        &mut [mass, mu, mv],
                        ws,
                    ),
                    Some(aff) => {
                        let (s, [a, b, e, f]) = aff.deposit_parts(&grid, &p);
                        let sources = [plain[0], s[0], s[1], s[2], s[3], s[4], s[5]];
                        let mut outs: [&mut [f64]; 7] = [mass, mu, mv, a, b, e, f];
                        t.deposit(&grid, Stagger::Node, (&p.x, &p.y), &sources, &mut outs, ws);
                        aff.combine(&grid, mu, mv);
                    }
                }
                grid.fold(Stagger::Node, mass, None);
                grid.fold(Stagger::Node, mu, Some(0));
                grid.fold(Stagger::Node, mv, Some(1));
                // The worst node error against the field.
                let nxs = grid.x.len(Stagger::Node);
                let mut worst: f64 = 0.0;
                for k in 0..len {
                    if mass[k] > 1e-9 {
                        let (x, y) = (
                            grid.x.position(k % nxs, Stagger::Node),
                            grid.y.position(k / nxs, Stagger::Node),
                        );
                        let [u, v] = field(x, y);
                        mu[k] /= mass[k];
                        mv[k] /= mass[k];
                        worst = worst.max((mu[k] - u).abs()).max((mv[k] - v).abs());
                    }
                }
                worst
            };
            let pic = node_velocity(None, &mut mass, &mut mu, &mut mv, &mut ws);
            assert!(pic > 1e-3, "PIC's node velocity is not affine: {pic}");
            let worst = node_velocity(Some(&mut aff), &mut mass, &mut mu, &mut mv, &mut ws);
            assert!(worst < 1e-12, "{t:?}: node velocity off by {worst}");
            // Back to the particles: the node field is affine wherever a
            // particle's stencil reaches.
            for f in [&mut mu, &mut mv] {
                grid.fill(Stagger::Node, f, Some(0));
            }
            let mut moments = vec![Vec::new(); 4];
            moment_fields(&grid, aff.rule.centre, &[&mu, &mv], &mut moments);
            let n = p.len();
            let mut out = vec![vec![0.0; n]; 6];
            let [ul, vl, m0, m1, m2, m3] = &mut out[..] else {
                unreachable!()
            };
            let fields = [
                &mu[..],
                &mv,
                &moments[0],
                &moments[1],
                &moments[2],
                &moments[3],
            ];
            t.gather(
                &grid,
                Stagger::Node,
                (&p.x, &p.y),
                &fields,
                &mut [ul, vl, m0, m1, m2, m3],
            );
            let mut c = vec![vec![0.0; n]; 4];
            let [c0, c1, c2, c3] = &mut c[..] else {
                unreachable!()
            };
            let m = [&out[2][..], &out[3], &out[4], &out[5]];
            aff.rule
                .update([&p.x, &p.y], [&out[0], &out[1]], m, [c0, c1, c2, c3]);
            for k in 0..n {
                assert!((out[0][k] - p.u[k]).abs() < 1e-12 && (out[1][k] - p.v[k]).abs() < 1e-12);
                for (q, want) in [a[0][0], a[0][1], a[1][0], a[1][1]].iter().enumerate() {
                    assert!(
                        (c[q][k] - want).abs() < 1e-9,
                        "{t:?}: C[{q}] {} vs {want}",
                        c[q][k]
                    );
                }
            }
        }
    }
}
