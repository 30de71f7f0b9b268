//! Conserved totals and health of a simulation.

use crate::grid::Stagger;
use crate::step::Simulation;
use serde::Serialize;

/// Totals over the particles (plus what left through outflow boundaries).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Totals {
    /// Mass.
    pub mass: f64,
    /// Momentum x.
    pub momentum_x: f64,
    /// Momentum y.
    pub momentum_y: f64,
    /// Kinetic energy.
    pub kinetic: f64,
    /// Internal energy.
    pub internal: f64,
    /// Magnetic energy `Σ ΔV B²/2` of the grid field (0 in a hydrodynamic
    /// scene); the field of the last projection, so call
    /// [`Simulation::refresh_grid`] first for the current one.
    pub magnetic: f64,
}

impl Totals {
    /// Kinetic plus internal plus magnetic.
    pub fn energy(&self) -> f64 {
        self.kinetic + self.internal + self.magnetic
    }

    /// The six totals in declaration order (for checkpoints).
    pub fn to_array(&self) -> [f64; 6] {
        [
            self.mass,
            self.momentum_x,
            self.momentum_y,
            self.kinetic,
            self.internal,
            self.magnetic,
        ]
    }

    /// The inverse of [`to_array`](Self::to_array).
    pub fn from_array(t: &[f64; 6]) -> Totals {
        let [mass, momentum_x, momentum_y, kinetic, internal, magnetic] = *t;
        Totals {
            mass,
            momentum_x,
            momentum_y,
            kinetic,
            internal,
            magnetic,
        }
    }
}

/// Sums over the particles in index order (deterministic).
pub fn totals(sim: &Simulation) -> Totals {
    let p = &sim.particles;
    let mut t = Totals::default();
    for k in 0..p.len() {
        let m = p.m[k];
        t.mass += m;
        t.momentum_x += m * p.u[k];
        t.momentum_y += m * p.v[k];
        t.kinetic += 0.5 * m * (p.u[k] * p.u[k] + p.v[k] * p.v[k]);
        t.internal += m * p.e[k];
    }
    if let Some(b) = &sim.state.magnetic {
        t.magnetic = crate::mhd::magnetic_energy(&sim.grid, b);
    }
    t
}

/// Relative conservation errors against the initial totals, counting what
/// left through outflow boundaries as still present.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Conservation {
    /// `|M + M_out − M₀| / M₀`.
    pub mass_rel: f64,
    /// `|E + E_out − W_b − E_floor − E₀| / E₀` (kinetic + internal +
    /// magnetic; in a magnetic scene the field's energy follows the field
    /// strategy, not an adjoint of the Lorentz force, so this is a
    /// truncation-error measure there, not round-off; `E_floor`
    /// the energy an energy floor added, reported in `health.floors`). `W_b`, the work
    /// done through open sides, is measured as the grid's net energy change in
    /// each Lagrangian phase (zero to round-off wherever force and work are
    /// adjoint), so with outflow sides this checks the particle–grid transfers
    /// and limiters, not the solver's interior adjointness (which
    /// `explicit_lagrangian`'s unit test checks).
    pub energy_rel: f64,
    /// `|P + P_out − P₀|` (absolute: the initial momentum is often zero).
    /// It includes the physical push of walls and of the pressure outside
    /// open sides (Sod: `(p_L − p_R) t L_y`), so it is a conservation check
    /// only in periodic boxes.
    pub momentum_abs: f64,
}

/// Conservation errors of the current state against `initial`.
pub fn conservation(sim: &Simulation, initial: &Totals) -> Conservation {
    let t = totals(sim);
    let o = &sim.outflowed;
    Conservation {
        mass_rel: ((t.mass + o.mass) - initial.mass).abs() / initial.mass,
        energy_rel: ((t.energy() + o.energy - o.boundary_work - sim.floor_counts.energy_added)
            - initial.energy())
        .abs()
            / initial.energy().abs(),
        momentum_abs: ((t.momentum_x + o.momentum_x) - initial.momentum_x)
            .hypot((t.momentum_y + o.momentum_y) - initial.momentum_y),
    }
}

/// Extremes of the grid state over the cells that hold mass.
#[derive(Debug, Clone, Copy)]
pub struct GridMinima {
    /// Smallest density.
    pub density: f64,
    /// Smallest pressure.
    pub pressure: f64,
    /// Smallest projected particle volume over cell area, `Σ V_p W / ΔV`,
    /// among cells that hold mass (only with a volume update): how empty the
    /// emptiest occupied cell is. A value far below 1 inside the gas is a void
    /// the particles opened (see docs/findings.md on the contact).
    pub cell_fill: Option<f64>,
}

impl GridMinima {
    /// The smaller of two sets of minima.
    pub fn min(self, o: GridMinima) -> GridMinima {
        GridMinima {
            density: self.density.min(o.density),
            pressure: self.pressure.min(o.pressure),
            cell_fill: match (self.cell_fill, o.cell_fill) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            },
        }
    }
}

/// Smallest density, pressure and cell fill over the cells that hold mass.
pub fn grid_minima(sim: &Simulation) -> GridMinima {
    let (g, s) = (&sim.grid, &sim.state);
    let area = g.cell_area();
    let (mut rmin, mut pmin, mut fmin) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
    for j in g.y.canonical(Stagger::Cell) {
        for i in g.x.canonical(Stagger::Cell) {
            let k = g.index(Stagger::Cell, i, j);
            if s.cell_mass[k] > 0.0 {
                rmin = rmin.min(s.rho[k]);
                pmin = pmin.min(s.p[k]);
                if let Some(v) = &s.cell_volume {
                    fmin = fmin.min(v[k] / area);
                }
            }
        }
    }
    GridMinima {
        density: rmin,
        pressure: pmin,
        cell_fill: s.cell_volume.as_ref().map(|_| fmin),
    }
}
