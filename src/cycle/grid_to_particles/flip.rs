//! The FLIP update of a piece of particles: velocity increments with the
//! PIC blend, the cells' work and the heat as internal energy, and the
//! health check of every particle it updates.

/// The constants of one step's update.
#[derive(Debug, Clone, Copy)]
pub(super) struct FlipRule {
    /// PIC fraction of the velocity update.
    pub(super) pic: f64,
    /// The energy floor (0 without one).
    pub(super) floor: f64,
    /// Whether the cells' pressure work is per unit internal energy
    /// (`energy_share: adiabatic`) rather than per unit mass.
    pub(super) adiabatic: bool,
    /// Whether the kinetic deficit is given to the particles as heat.
    pub(super) kinetic_heat: bool,
}

impl FlipRule {
    /// [`flip_piece`] with the rule's switches as constants: returns the
    /// first particle of the piece that is not [`healthy`].
    #[inline(always)]
    pub(super) fn apply(
        self,
        flow: [&mut [f64]; 3],
        node: [&[f64]; 2],
        inc: [&[f64]; 4],
        heat: &[f64],
    ) -> Option<usize> {
        let (a, floor) = (self.pic, self.floor);
        match (self.adiabatic, self.kinetic_heat) {
            (true, true) => flip_piece::<true, true>(a, floor, flow, node, inc, heat),
            (true, false) => flip_piece::<true, false>(a, floor, flow, node, inc, heat),
            (false, true) => flip_piece::<false, true>(a, floor, flow, node, inc, heat),
            (false, false) => flip_piece::<false, false>(a, floor, flow, node, inc, heat),
        }
    }
}

/// Whether a particle's state may go on: a positive specific energy, at
/// least `floor`, and finite values.
#[inline(always)]
pub(super) fn healthy(e: f64, u: f64, v: f64, floor: f64) -> bool {
    // `&`, not `&&`: every test is cheap, and a branch per test costs more.
    (e > 0.0) & (e >= floor) & e.is_finite() & u.is_finite() & v.is_finite()
}

/// The update of one piece: the FLIP increments `du`, `dv` with the PIC
/// blend `a` toward the node velocity `ul`, `vl`; the cell work `de` (per
/// unit of internal energy when `ADIABATIC`, else per unit mass) and the
/// viscous work `dq`; the node `heat` (empty when there is none); and, when
/// `HEAT`, the kinetic deficit. Returns the first particle of the piece that
/// is not [`healthy`]. Every slice is cut to the piece's length once, so
/// the loop runs without bounds checks, and the first failure is kept by a
/// branch-free minimum.
#[inline(always)]
fn flip_piece<const ADIABATIC: bool, const HEAT: bool>(
    a: f64,
    floor: f64,
    [u, v, e]: [&mut [f64]; 3],
    [ul, vl]: [&[f64]; 2],
    [du, dv, de, dq]: [&[f64]; 4],
    heat: &[f64],
) -> Option<usize> {
    let n = u.len();
    let (v, e, ul, vl) = (&mut v[..n], &mut e[..n], &ul[..n], &vl[..n]);
    let (du, dv, de, dq) = (&du[..n], &dv[..n], &de[..n], &dq[..n]);
    let heat = (!heat.is_empty()).then(|| &heat[..n]);
    let mut first_bad = usize::MAX;
    for i in 0..n {
        let (u0, v0) = (u[i], v[i]);
        u[i] = (1.0 - a) * (u0 + du[i]) + a * ul[i];
        v[i] = (1.0 - a) * (v0 + dv[i]) + a * vl[i];
        let mut gain = if ADIABATIC { de[i] * e[i] } else { de[i] } + dq[i];
        if let Some(h) = heat {
            gain += h[i];
        }
        if HEAT {
            // Kinetic deficit: the grid's gain ½ Σ W |Δu_n|² + u·Δu minus
            // the particle's own, never negative for pure FLIP (Jensen),
            // summing to the grid's exactly. (The affine transfer's share,
            // of either sign, is already in `heat`.)
            let own_gain = 0.5 * (u[i] * u[i] + v[i] * v[i] - u0 * u0 - v0 * v0);
            gain += u0 * du[i] + v0 * dv[i] - own_gain;
        }
        e[i] += gain;
        let ok = healthy(e[i], u[i], v[i], floor);
        first_bad = first_bad.min(if ok { usize::MAX } else { i });
    }
    (first_bad < n).then_some(first_bad)
}
