//! Scenario files: one JSON object that assembles a run from plugins.
//!
//! Unknown fields are errors. Command-line overrides (`--set grid.nx=512`)
//! are applied to the parsed JSON before it is checked, so they are validated
//! exactly like the file.

use crate::error::ScenarioError;
use crate::grid::{Axis, Boundary, Grid};
pub use crate::integration::Integration;
use crate::plugins::grid_solver::GridSolver;
use crate::plugins::kernel::Kernel;
use crate::plugins::magnetic::MagneticStrategy;
use crate::plugins::problem::Problem;
use crate::plugins::volume::VolumeUpdate;
use crate::state::Floors;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A whole run.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name (default output directory `runs/<name>/`).
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// The rectangle `[x0, x1] × [y0, y1]`.
    pub domain: Domain,
    /// Cells per axis.
    pub grid: GridSpec,
    /// Boundary condition of each side.
    pub boundaries: Boundaries,
    /// Particle loading and transfer options.
    pub particles: ParticleSpec,
    /// Ideal-gas equation of state.
    pub eos: Eos,
    /// Time control.
    pub time: TimeSpec,
    /// Output choices.
    #[serde(default)]
    pub output: OutputSpec,
    /// Floors (absent: none; the run fails loudly instead of clamping).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub floors: Option<Floors>,
    /// Initial conditions and exact solution.
    pub problem: Box<dyn Problem>,
    /// Interpolation kernel.
    pub kernel: Box<dyn Kernel>,
    /// Grid solver.
    pub grid_solver: Box<dyn GridSolver>,
    /// Volume update (absent: fixed volumes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub volume: Option<Box<dyn VolumeUpdate>>,
    /// Magnetic strategy (absent: hydrodynamics).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub magnetic: Option<Box<dyn MagneticStrategy>>,
}

/// The domain rectangle.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Domain {
    /// `[x0, x1]`.
    pub x: [f64; 2],
    /// `[y0, y1]`.
    pub y: [f64; 2],
}

/// Grid resolution.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    /// Cells in x.
    pub nx: usize,
    /// Cells in y.
    pub ny: usize,
}

/// Boundary conditions per side.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Boundaries {
    /// x = x0.
    pub left: Boundary,
    /// x = x1.
    pub right: Boundary,
    /// y = y0.
    pub bottom: Boundary,
    /// y = y1.
    pub top: Boundary,
}

/// Particle loading.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticleSpec {
    /// Particles per cell, a square number (an `n × n` sub-lattice).
    pub per_cell: usize,
    /// Random displacement of lattice positions, as a fraction of the particle spacing (0 ≤ jitter < 1).
    #[serde(default)]
    pub jitter: f64,
    /// Seed of the jitter.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// PIC fraction of the velocity update (0: pure FLIP, 1: pure PIC).
    #[serde(default)]
    pub pic_fraction: f64,
    /// Carry an affine velocity matrix `C_p` on every particle (Jiang et
    /// al. 2015): each particle deposits the momentum `m_p (u_p + C_p (x_n
    /// − x_p))` on node `n`, and takes `C_p` back from the grid's velocity
    /// moments at the end of the step. With `pic_fraction` 1 this is APIC;
    /// with 0, FLIP increments with affine deposits. Needs a kernel whose
    /// second moment is constant (B-spline of order 2 or 3). Default false.
    #[serde(default)]
    pub affine: bool,
    /// How a cell's pressure work is shared among its particles.
    #[serde(default)]
    pub energy_share: EnergyShare,
    /// Give the particles, as heat, the kinetic energy the grid gained but the
    /// FLIP velocity increments do not carry back (`½ Σ_n W |Δu_n|² − ½ |Δu_p|²`
    /// per unit mass, never negative): total energy is then conserved exactly.
    /// Default true; false is classic FLIP, which loses that energy.
    #[serde(default = "yes")]
    pub heat_kinetic_deficit: bool,
    /// Reorder the particles by cell every this many steps (0: never), so
    /// that transfers touch memory in order and each deposit chunk covers
    /// few grid rows. In random order (a well-mixed flow) Kelvin–Helmholtz
    /// at 256² × 4 on two threads takes 237–260 ns per particle-step
    /// unsorted and 158–172 sorted every step (`cargo run --release
    /// --example scaling -- --sizes 256 --ppc 4 --threads 2 --steps 20
    /// --scenes kh --shuffle --sort-every 0`, and `--sort-every 1`;
    /// 8bdc076, 2026-12-15). The order changes round-off only, and the
    /// particles' indices in the snapshots.
    #[serde(default = "default_sort_every")]
    pub sort_every: u64,
    /// Split particles where the flow opens a void (absent: never).
    #[serde(default)]
    pub split: Option<SplitSpec>,
    /// Merge particles where the flow crowds them (absent: never).
    #[serde(default)]
    pub merge: Option<MergeSpec>,
}

/// `particles.merge`: after every push (and any splitting), each cell
/// holding more than `max_per_cell` particles has its smallest particles
/// merged in pairs (the smallest with the next, by volume, or by mass
/// without a volume update), down to `max_per_cell` or to half its count,
/// whichever is more (the next pass goes on). Mass, momentum, the
/// particles' energy (the kinetic energy the pair's mean velocity does not
/// carry becomes heat), volume and the magnetic moments are conserved
/// exactly (src/cycle/split.rs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MergeSpec {
    /// The most particles a cell may hold (at least 2, and at least
    /// `split.min_per_cell + 3` when splitting too, so that a cell a split
    /// has just filled is not merged).
    pub max_per_cell: usize,
}

/// `particles.split`: after every push, each occupied cell holding fewer
/// than `min_per_cell` particles has its largest particles split, of those
/// larger than a `1/min_per_cell` share of the cell: each into four
/// children of a quarter of its mass at the centres of the quarters of its
/// domain (the volume update's deformed lattice cell), enough of them to
/// make up the shortfall if the children stay in the cell. Mass, momentum,
/// energy, volume and the magnetic moments are conserved exactly. Needs a
/// volume update (src/cycle/split.rs; docs/findings.md, section 4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitSpec {
    /// The fewest particles an occupied cell may hold (2 to 256).
    pub min_per_cell: usize,
}

fn default_sort_every() -> u64 {
    10
}

/// How the grid's `p dV` work is handed to the particles of a cell.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EnergyShare {
    /// In proportion to each particle's internal energy `m_p e_p` (every
    /// particle of a cell changes `e` by the same factor, as an adiabatic
    /// change does): keeps cold particles beside hot ones positive. Default.
    #[default]
    Adiabatic,
    /// Per unit mass, the same `Δe` for every particle (classic FLIP).
    Mass,
}

fn default_seed() -> u64 {
    1
}

/// Equation of state.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Eos {
    /// Adiabatic index, > 1.
    pub gamma: f64,
}

/// Time control.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeSpec {
    /// End time.
    pub t_end: f64,
    /// Courant number in (0, 1].
    pub cfl: f64,
    /// Largest ratio of one step to the previous.
    #[serde(default = "default_growth")]
    pub dt_growth: f64,
    /// Smallest acceptable step: a run whose step collapses below it fails.
    #[serde(default = "default_dt_min")]
    pub dt_min: f64,
    /// Step budget: a run that needs more fails.
    #[serde(default = "default_max_steps")]
    pub max_steps: u64,
    /// How the step advances the flow in time.
    #[serde(default)]
    pub integration: Integration,
}

fn default_growth() -> f64 {
    1.1
}
fn default_dt_min() -> f64 {
    1e-12
}
fn default_max_steps() -> u64 {
    1_000_000
}

/// What to write.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// Simulated time between snapshots (fields, particles, pictures); 0: only the final state.
    #[serde(default)]
    pub every: f64,
    /// VTK image data of the grid fields, with a `.pvd` series.
    #[serde(default = "yes")]
    pub vtk: bool,
    /// VTK point data of the particles.
    #[serde(default = "yes")]
    pub particles: bool,
    /// PNG pictures of the `pictures` fields.
    #[serde(default = "yes")]
    pub png: bool,
    /// Fields drawn as pictures: any of `density`, `pressure`, `specific_energy`, `speed`, `velocity_x`, `velocity_y`, and in magnetic scenes `magnetic_pressure`, `magnetic_x`, `magnetic_y`.
    #[serde(default = "default_pictures")]
    pub pictures: Vec<String>,
    /// A history row every this many steps (the last step always gets one).
    #[serde(default = "one")]
    pub history_every: u64,
    /// Keep a copy of the particles from before each step, so that a failed
    /// run writes the last good state as its final snapshot (one copy of
    /// the particle columns per step; `false` saves it).
    #[serde(default = "yes")]
    pub last_good_state: bool,
}

fn yes() -> bool {
    true
}
fn one() -> u64 {
    1
}
fn default_pictures() -> Vec<String> {
    vec!["density".into()]
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec {
            every: 0.0,
            vtk: true,
            particles: true,
            png: true,
            pictures: default_pictures(),
            history_every: 1,
            last_good_state: true,
        }
    }
}

/// Most cells a scenario may ask for (4096²).
pub const MAX_CELLS: usize = 1 << 24;
/// Most particles a scenario may ask for.
pub const MAX_PARTICLES: usize = 1 << 27;

/// The cell fields a picture can show.
pub const PICTURE_FIELDS: &[&str] = &[
    "density",
    "pressure",
    "specific_energy",
    "speed",
    "velocity_x",
    "velocity_y",
    "magnetic_pressure",
    "magnetic_x",
    "magnetic_y",
];

/// A scenario with the overrides that made it.
#[derive(Debug)]
pub struct LoadedScenario {
    /// The scenario.
    pub scenario: Scenario,
    /// The overrides as given (`path=value`).
    pub overrides: Vec<String>,
    /// The effective JSON (file plus overrides).
    pub json: serde_json::Value,
}

/// serde's message without serde_json's trailing " at line L column C" (the
/// position is reported separately).
pub(crate) fn serde_message(e: &serde_json::Error) -> String {
    let mut message = e.to_string();
    if let Some(k) = message.rfind(" at line ") {
        message.truncate(k);
    }
    message
}

/// serde's message without serde_json's trailing " at line L column C", with a hint.
fn message_of(e: &serde_json::Error) -> String {
    let mut message = serde_message(e);
    if message.contains("unknown field") {
        message.push_str(
            "\n  fix: remove the field or correct its spelling (unknown fields are errors)",
        );
    } else if message.contains("unknown variant") {
        message.push_str("\n  fix: use one of the registered names (`flipmhd plugins` lists them)");
    } else if message.contains("missing field") {
        message.push_str("\n  fix: add the field (see the shipped scenarios in scenarios/)");
    }
    message
}

fn parse_error(origin: &str, e: serde_json::Error) -> ScenarioError {
    ScenarioError::Parse {
        origin: origin.to_string(),
        line: e.line(),
        column: e.column(),
        message: message_of(&e),
    }
}

/// Applies one `path=value` override to a JSON tree. The value is read as JSON
/// when it parses (numbers, booleans, objects), else as a string.
pub fn apply_override(json: &mut serde_json::Value, spec: &str) -> Result<(), ScenarioError> {
    let err = |reason: String| ScenarioError::Override {
        spec: spec.to_string(),
        reason,
    };
    let (path, value) = spec
        .split_once('=')
        .ok_or_else(|| err("expected `path=value`".into()))?;
    if path.is_empty() {
        return Err(err("empty path".into()));
    }
    let value: serde_json::Value = serde_json::from_str(value)
        .unwrap_or_else(|_| serde_json::Value::String(value.to_string()));
    let mut node = json;
    let parts: Vec<&str> = path.split('.').collect();
    for (k, part) in parts.iter().enumerate() {
        let last = k + 1 == parts.len();
        node = match node {
            serde_json::Value::Object(map) => {
                if last {
                    map.insert(part.to_string(), value);
                    return Ok(());
                }
                map.entry(part.to_string())
                    .or_insert_with(|| serde_json::Value::Object(Default::default()))
            }
            serde_json::Value::Array(items) => {
                let idx: usize = part
                    .parse()
                    .map_err(|_| err(format!("`{part}` indexes an array: use a number")))?;
                let len = items.len();
                let slot = items
                    .get_mut(idx)
                    .ok_or_else(|| err(format!("index {idx} out of range (length {len})")))?;
                if last {
                    *slot = value;
                    return Ok(());
                }
                slot
            }
            _ => {
                return Err(err(format!(
                    "`{}` is not an object or array",
                    parts[..k].join(".")
                )))
            }
        };
    }
    Ok(())
}

impl Scenario {
    /// Reads, overrides and validates a scenario file.
    pub fn load(path: &Path, overrides: &[String]) -> Result<LoadedScenario, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|cause| ScenarioError::Read {
            path: path.display().to_string(),
            cause,
        })?;
        Self::from_text(&text, &path.display().to_string(), overrides)
    }

    /// Parses, overrides and validates scenario text; `origin` names it in errors.
    pub fn from_text(
        text: &str,
        origin: &str,
        overrides: &[String],
    ) -> Result<LoadedScenario, ScenarioError> {
        // Parse the file on its own first, so errors carry its line and column.
        let mut json: serde_json::Value =
            serde_json::from_str(text).map_err(|e| parse_error(origin, e))?;
        let scenario = if overrides.is_empty() {
            serde_json::from_str::<Scenario>(text).map_err(|e| parse_error(origin, e))?
        } else {
            for o in overrides {
                apply_override(&mut json, o)?;
            }
            let merged = serde_json::to_string_pretty(&json).expect("JSON value serialises");
            match serde_json::from_str::<Scenario>(&merged) {
                Ok(s) => s,
                Err(merged_err) => {
                    // When the file alone fails the same way, the fault is in
                    // the file: report it at the file's own line and column.
                    // Otherwise the overrides caused it; there is no file
                    // position to give.
                    return Err(match serde_json::from_str::<Scenario>(text) {
                        Err(e) if message_of(&e) == message_of(&merged_err) => {
                            parse_error(origin, e)
                        }
                        _ => ScenarioError::Override {
                            spec: overrides.join(" "),
                            reason: message_of(&merged_err),
                        },
                    });
                }
            }
        };
        scenario.validate()?;
        Ok(LoadedScenario {
            scenario,
            overrides: overrides.to_vec(),
            json,
        })
    }

    /// Checks every number and their consistency (plugins check their own options when built).
    pub fn validate(&self) -> Result<(), ScenarioError> {
        if self.name.trim().is_empty()
            || self
                .name
                .chars()
                .any(|c| !(c.is_ascii_alphanumeric() || "_-.".contains(c)))
        {
            return Err(ScenarioError::invalid(
                "name",
                format!("`{}` is not a usable run name", self.name),
                "use letters, digits, `_`, `-` or `.` only (it names the output directory)",
            ));
        }
        for (field, [a, b]) in [("domain.x", self.domain.x), ("domain.y", self.domain.y)] {
            if !(a.is_finite() && b.is_finite()) || b <= a {
                return Err(ScenarioError::invalid(
                    field,
                    format!("is [{a}, {b}]: needs two finite numbers, the second larger"),
                    "give the lower and upper coordinate, e.g. [0.0, 1.0]",
                ));
            }
        }
        for (field, n) in [("grid.nx", self.grid.nx), ("grid.ny", self.grid.ny)] {
            if !(2..=1 << 16).contains(&n) {
                return Err(ScenarioError::invalid(
                    field,
                    format!("is {n}: needs between 2 and 65536 cells"),
                    "give a cell count of at least 2",
                ));
            }
        }
        let cells = self.grid.nx * self.grid.ny;
        if cells > MAX_CELLS {
            return Err(ScenarioError::invalid(
                "grid",
                format!(
                    "has {} × {} = {cells} cells, more than this build allows ({MAX_CELLS}, about 3 GB of grid fields)",
                    self.grid.nx, self.grid.ny
                ),
                "use fewer cells",
            ));
        }
        let b = &self.boundaries;
        for (axis, lo, hi) in [("x", b.left, b.right), ("y", b.bottom, b.top)] {
            if (lo == Boundary::Periodic) != (hi == Boundary::Periodic) {
                return Err(ScenarioError::invalid(
                    format!("boundaries ({axis})"),
                    "is periodic on one side only",
                    "make both sides of the axis periodic, or neither",
                ));
            }
        }
        let ppc = self.particles.per_cell;
        let root = (ppc as f64).sqrt().round() as usize;
        if ppc == 0 || root * root != ppc || ppc > 256 {
            return Err(ScenarioError::invalid(
                "particles.per_cell",
                format!(
                    "is {ppc}: needs a square number from 1 to 256 (an n × n lattice per cell)"
                ),
                "use 1, 4, 9, 16, …",
            ));
        }
        if cells * ppc > MAX_PARTICLES {
            return Err(ScenarioError::invalid(
                "particles.per_cell",
                format!(
                    "gives {cells} cells × {ppc} = {} particles, more than this build allows ({MAX_PARTICLES}, about 14 GB)",
                    cells * ppc
                ),
                "use fewer cells or fewer particles per cell",
            ));
        }
        if let Some(split) = self.particles.split {
            let n = split.min_per_cell;
            if !(2..=256).contains(&n) {
                return Err(ScenarioError::invalid(
                    "particles.split.min_per_cell",
                    format!("is {n}: needs 2 to 256 (an occupied cell always holds at least 1)"),
                    "use e.g. 4, or remove \"split\"",
                ));
            }
        }
        if let Some(merge) = self.particles.merge {
            let n = merge.max_per_cell;
            let least = self.particles.split.map_or(2, |s| s.min_per_cell + 3);
            if !(least..=4096).contains(&n) {
                return Err(ScenarioError::invalid(
                    "particles.merge.max_per_cell",
                    format!("is {n}: needs {least} to 4096 (at least 2, and at least split.min_per_cell + 3 when splitting, or a split cell would be merged at once)"),
                    format!("use e.g. {}, or remove \"merge\"", least.max(16)),
                ));
            }
        }
        let jitter = self.particles.jitter;
        if !(0.0..1.0).contains(&jitter) {
            return Err(ScenarioError::invalid(
                "particles.jitter",
                format!("is {jitter}: needs 0 ≤ jitter < 1 (a fraction of the particle spacing)"),
                "use 0 for a regular lattice or a small fraction such as 0.01",
            ));
        }
        let pic = self.particles.pic_fraction;
        if !(0.0..=1.0).contains(&pic) {
            return Err(ScenarioError::invalid(
                "particles.pic_fraction",
                format!("is {pic}: needs 0 ≤ pic_fraction ≤ 1"),
                "use 0 for pure FLIP, 1 for pure PIC",
            ));
        }
        let g = self.eos.gamma;
        if !(g.is_finite() && g > 1.0) {
            return Err(ScenarioError::invalid(
                "eos.gamma",
                format!("is {g}: the adiabatic index must be a finite number > 1"),
                "use e.g. 1.4 or 5/3 = 1.6666666666666667",
            ));
        }
        let t = &self.time;
        if !(t.t_end.is_finite() && t.t_end > 0.0) {
            return Err(ScenarioError::invalid(
                "time.t_end",
                format!("is {}: needs a finite positive end time", t.t_end),
                "give the simulated time to reach",
            ));
        }
        if !(t.cfl > 0.0 && t.cfl <= 1.0) {
            return Err(ScenarioError::invalid(
                "time.cfl",
                format!("is {}: the Courant number must lie in (0, 1]", t.cfl),
                "use e.g. 0.4",
            ));
        }
        if !(t.dt_growth.is_finite() && t.dt_growth >= 1.0) {
            return Err(ScenarioError::invalid(
                "time.dt_growth",
                format!("is {}: needs a finite number ≥ 1", t.dt_growth),
                "use e.g. 1.1",
            ));
        }
        if !(t.dt_min.is_finite() && t.dt_min > 0.0 && t.dt_min < t.t_end) {
            return Err(ScenarioError::invalid(
                "time.dt_min",
                format!("is {}: needs 0 < dt_min < t_end", t.dt_min),
                "use e.g. 1e-12",
            ));
        }
        if t.max_steps == 0 {
            return Err(ScenarioError::invalid(
                "time.max_steps",
                "is 0",
                "allow at least one step",
            ));
        }
        let o = &self.output;
        if !(o.every.is_finite() && o.every >= 0.0) {
            return Err(ScenarioError::invalid(
                "output.every",
                format!("is {}: needs a finite number ≥ 0", o.every),
                "use 0 for the final state only",
            ));
        }
        if o.history_every == 0 {
            return Err(ScenarioError::invalid(
                "output.history_every",
                "is 0",
                "use 1 for a row every step",
            ));
        }
        for f in &o.pictures {
            if !PICTURE_FIELDS.contains(&f.as_str()) {
                return Err(ScenarioError::invalid(
                    "output.pictures",
                    format!("names `{f}`, which is not a picture field"),
                    format!("use any of {}", PICTURE_FIELDS.join(", ")),
                ));
            }
            let field_free = self
                .magnetic
                .as_ref()
                .is_none_or(|m| serde_json::to_value(m).is_ok_and(|v| v["type"] == "none"));
            if f.starts_with("magnetic") && field_free {
                return Err(ScenarioError::invalid(
                    "output.pictures",
                    format!("names `{f}`, but the scene has no magnetic field"),
                    "remove it, or add a magnetic strategy and a magnetic problem",
                ));
            }
        }
        if let Some(v) = self.floors.and_then(|f| f.specific_energy) {
            if !(v.is_finite() && v > 0.0) {
                return Err(ScenarioError::invalid(
                    "floors.specific_energy",
                    format!("is {v}: a floor must be finite and positive"),
                    "remove it or give a small positive value",
                ));
            }
        }
        let every = self.output.every;
        if every > 0.0 && every < 1e-4 * self.time.t_end {
            return Err(ScenarioError::invalid(
                "output.every",
                format!(
                    "is {every}: more than 10000 snapshots before t_end = {}",
                    self.time.t_end
                ),
                "use 0 (final state only) or an interval of at least t_end / 10000",
            ));
        }
        Ok(())
    }

    /// The grid the scenario describes.
    pub fn build_grid(&self) -> Grid {
        let b = &self.boundaries;
        Grid::new(
            Axis::new(
                self.grid.nx,
                self.domain.x[0],
                self.domain.x[1],
                b.left,
                b.right,
            ),
            Axis::new(
                self.grid.ny,
                self.domain.y[0],
                self.domain.y[1],
                b.bottom,
                b.top,
            ),
        )
    }
}
