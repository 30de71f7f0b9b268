//! Stored reference solutions for problems with no closed form, kept under
//! `tests/reference/` and compiled into the program (a run needs no file):
//!
//! - **Athena++** (an independent second-order Godunov code: VL2, PLM,
//!   HLLD, constrained transport) in `tests/reference/athena/`, the files of
//!   `../shared/reference/peer/` copied unchanged, their provenance lines
//!   (commit, configure line, input file and changes) at their top:
//!   Brio–Wu at t = 0.1 (4096 cells, every primitive variable), Orszag–Tang
//!   at t = 0.25 and the rotor at t = 0.15 (512² averaged 2×2 to 256²:
//!   density, pressure, velocity, B). Athena++ puts these problems on
//!   `[-0.5, 0.5]`; its cells are stored here on the unit box, shifted by
//!   +0.5, which is where the problems of this crate put them.
//! - **Our own converged run** where no independent reference exists
//!   (Orszag–Tang at t = 0.5: `tests/reference/orszag_tang.json`, made by
//!   `cargo run --release --example make_reference -- …`, the command in
//!   its `made_by`). A run's summary names each error's reference
//!   (`error_references`), so a figure measured against ourselves says so.
//!
//! An error is the mean `|f − f_ref|` over the cells of the coarser grid
//! along each axis, both fields block-averaged onto it (`{field}_l1`), and
//! that over the reference's mean `|f_ref|` (`{field}_l1_rel`).

use crate::grid::Grid;
use crate::plugins::problem::Observation;
use crate::state::GridState;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Read;
use std::sync::OnceLock;

/// A cell field a reference can hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Mass density.
    Density,
    /// Gas pressure.
    Pressure,
    /// x velocity (a cell's: the mean of its four nodes).
    VelocityX,
    /// y velocity.
    VelocityY,
    /// x magnetic field.
    MagneticX,
    /// y magnetic field.
    MagneticY,
}

impl Quantity {
    /// Every quantity, in the order Athena++'s files list them.
    pub const ALL: [Quantity; 6] = [
        Quantity::Density,
        Quantity::Pressure,
        Quantity::VelocityX,
        Quantity::VelocityY,
        Quantity::MagneticX,
        Quantity::MagneticY,
    ];

    /// The name errors carry (`density`, `pressure`, `velocity_x`, …).
    pub fn name(self) -> &'static str {
        match self {
            Quantity::Density => "density",
            Quantity::Pressure => "pressure",
            Quantity::VelocityX => "velocity_x",
            Quantity::VelocityY => "velocity_y",
            Quantity::MagneticX => "magnetic_x",
            Quantity::MagneticY => "magnetic_y",
        }
    }

    fn from_name(name: &str) -> Option<Quantity> {
        Quantity::ALL.into_iter().find(|q| q.name() == name)
    }

    /// The run's interior cells of this quantity, x fastest (`None` for B in
    /// a scene without a field).
    pub fn of(self, grid: &Grid, state: &GridState) -> Option<Vec<f64>> {
        match self {
            Quantity::Density => Some(grid.interior(&state.rho)),
            Quantity::Pressure => Some(grid.interior(&state.p)),
            Quantity::VelocityX => Some(state.cell_velocity(grid).0),
            Quantity::VelocityY => Some(state.cell_velocity(grid).1),
            Quantity::MagneticX => state.magnetic.as_ref().map(|b| grid.interior(&b.x)),
            Quantity::MagneticY => state.magnetic.as_ref().map(|b| grid.interior(&b.y)),
        }
    }
}

/// A reference solution: cell fields at one time on a grid of cells.
#[derive(Debug, Clone)]
pub struct Reference {
    /// Who made it and the stored file, in a line: what a run's summary
    /// names as an error's reference.
    pub label: String,
    /// What made it: the provenance lines of an Athena++ file, or the
    /// command of one of our runs.
    pub source: String,
    /// Whether it comes from an independent code (else from a run of ours).
    pub independent: bool,
    /// Its time.
    pub time: f64,
    /// Cells along x.
    pub nx: usize,
    /// Cells along y (`1` for a 1D profile, which holds for any strip width).
    pub ny: usize,
    /// Domain `[x0, x1, y0, y1]`.
    pub domain: [f64; 4],
    /// The fields, each `nx × ny` cells, x fastest.
    pub fields: Vec<(Quantity, Vec<f64>)>,
}

/// The file of one of our own stored runs (`tests/reference/*.json`,
/// written by `examples/make_reference.rs`).
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OwnRun {
    /// The command that made it, with the run's size and cost.
    pub made_by: String,
    /// Its time.
    pub time: f64,
    /// Cells of the stored field along x.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
    /// Domain `[x0, x1, y0, y1]`.
    pub domain: [f64; 4],
    /// Cell densities, x fastest.
    pub density: Vec<f64>,
}

fn gunzip(bytes: &[u8]) -> Result<String, String> {
    let mut text = String::new();
    flate2::read::GzDecoder::new(bytes)
        .read_to_string(&mut text)
        .map_err(|e| format!("gzip: {e}"))?;
    Ok(text)
}

fn numbers(line: &str) -> Result<Vec<f64>, String> {
    line.split_whitespace()
        .map(|w| w.parse::<f64>().map_err(|e| format!("{w:?}: {e}")))
        .collect()
}

impl Reference {
    /// Our own stored run (density only), from the file at `path`.
    pub fn own_run(text: &str, path: &str) -> Result<Reference, String> {
        let r: OwnRun = serde_json::from_str(text).map_err(|e| e.to_string())?;
        if r.density.len() != r.nx * r.ny {
            return Err(format!(
                "{} densities for {} × {}",
                r.density.len(),
                r.nx,
                r.ny
            ));
        }
        Ok(Reference {
            label: format!("our own run (flipmhd), {path}"),
            source: format!("flipmhd (our own run): {}", r.made_by),
            independent: false,
            time: r.time,
            nx: r.nx,
            ny: r.ny,
            domain: r.domain,
            fields: vec![(Quantity::Density, r.density)],
        })
    }

    /// An Athena++ 2D file of `# field NAME` blocks (row j is y ascending,
    /// column i x ascending) on `[-0.5, 0.5]²`, at `time`, from the file at
    /// `path`; stored on the unit box.
    pub fn athena_blocks(gz: &[u8], time: f64, path: &str) -> Result<Reference, String> {
        let text = gunzip(gz)?;
        let mut source = Vec::new();
        // Each block: its quantity, its numbers and its rows.
        let mut blocks: Vec<(Quantity, Vec<f64>, usize)> = Vec::new();
        let mut nx = 0;
        for line in text.lines() {
            if let Some(name) = line.strip_prefix("# field ") {
                let q = Quantity::from_name(name.trim())
                    .ok_or_else(|| format!("unknown field {name:?}"))?;
                blocks.push((q, Vec::new(), 0));
            } else if let Some(note) = line.strip_prefix('#') {
                if blocks.is_empty() {
                    source.push(note.trim().to_string());
                }
            } else if !line.trim().is_empty() {
                let row = numbers(line)?;
                let (_, f, rows) = blocks.last_mut().ok_or("numbers before a field")?;
                if nx == 0 {
                    nx = row.len();
                } else if row.len() != nx {
                    return Err(format!("a row of {} numbers, not {nx}", row.len()));
                }
                f.extend(row);
                *rows += 1;
            }
        }
        let ny = blocks.first().map_or(0, |b| b.2);
        if ny == 0 || nx == 0 {
            return Err("no field with numbers".to_string());
        }
        if let Some((q, _, rows)) = blocks.iter().find(|b| b.2 != ny) {
            return Err(format!("{} has {rows} rows, not {ny}", q.name()));
        }
        let fields = blocks.into_iter().map(|(q, f, _)| (q, f)).collect();
        Ok(Reference {
            label: format!("Athena++, {path}"),
            source: format!("Athena++: {}", source.join(" ")),
            independent: true,
            time,
            nx,
            ny,
            domain: [0.0, 1.0, 0.0, 1.0],
            fields,
        })
    }

    /// An Athena++ 1D table (`i x1v rho press vel1 vel2 vel3 Bcc1 Bcc2
    /// Bcc3`) on `[-0.5, 0.5]`; its time is the table's own. Stored on
    /// `[0, 1]` with density, pressure, both in-plane velocities and `B_y`
    /// (the uniform `B_x` and the zero z components measure nothing here).
    pub fn athena_table(gz: &[u8], path: &str) -> Result<Reference, String> {
        let text = gunzip(gz)?;
        let mut source = Vec::new();
        let mut time = None;
        let columns = [
            (2, Quantity::Density),
            (3, Quantity::Pressure),
            (4, Quantity::VelocityX),
            (5, Quantity::VelocityY),
            (8, Quantity::MagneticY),
        ];
        let mut fields: Vec<(Quantity, Vec<f64>)> =
            columns.iter().map(|&(_, q)| (q, Vec::new())).collect();
        let mut x = Vec::new();
        for line in text.lines() {
            if let Some(note) = line.strip_prefix('#') {
                if let Some(t) = note.split("time=").nth(1) {
                    let t = t.split_whitespace().next().unwrap_or("");
                    time = Some(t.parse::<f64>().map_err(|e| format!("time {t:?}: {e}"))?);
                }
                source.push(note.trim().to_string());
            } else if !line.trim().is_empty() {
                let row = numbers(line)?;
                if row.len() != 10 {
                    return Err(format!("a row of {} numbers, not 10", row.len()));
                }
                x.push(row[1]);
                for ((c, _), (_, f)) in columns.iter().zip(fields.iter_mut()) {
                    f.push(row[*c]);
                }
            }
        }
        let time = time.ok_or("no time= line")?;
        let n = x.len();
        // Uniform cells filling [-0.5, 0.5]: centres at -0.5 + (i + 1/2)/n,
        // to the table's six digits.
        let d = 1.0 / n as f64;
        if n == 0
            || x.iter()
                .enumerate()
                .any(|(i, &c)| (c - (-0.5 + (i as f64 + 0.5) * d)).abs() > 0.05 * d)
        {
            return Err(format!("{n} cells that do not fill [-0.5, 0.5] uniformly"));
        }
        Ok(Reference {
            label: format!("Athena++, {path}"),
            source: format!("Athena++: {}", source.join(" ")),
            independent: true,
            time,
            nx: n,
            ny: 1,
            domain: [0.0, 1.0, 0.0, 1.0],
            fields,
        })
    }

    /// The field of `q`, if this reference holds it.
    pub fn field(&self, q: Quantity) -> Option<&[f64]> {
        self.fields
            .iter()
            .find(|(p, _)| *p == q)
            .map(|(_, f)| f.as_slice())
    }

    /// Whether `obs` is at this reference's time and on its domain (along x
    /// only for a 1D profile).
    pub fn applies(&self, obs: &Observation) -> bool {
        let g = obs.grid;
        if (obs.time - self.time).abs() > 1e-9 * self.time.max(1.0) {
            return false;
        }
        let d = [g.x.lo, g.x.hi(), g.y.lo, g.y.hi()];
        let checked = if self.ny == 1 { 2 } else { 4 };
        d[..checked]
            .iter()
            .zip(&self.domain)
            .all(|(a, b)| (a - b).abs() <= 1e-9)
    }

    /// `(L1, L1 / mean |f_ref|)` of `run` (`nx × ny` cells, x fastest)
    /// against this reference's `q`, on the coarser grid along each axis;
    /// `None` if the grids do not nest or the reference lacks `q`.
    pub fn l1(&self, q: Quantity, run: &[f64], nx: usize, ny: usize) -> Option<(f64, f64)> {
        let r = self.field(q)?;
        let (mx, my) = (nx.min(self.nx), ny.min(self.ny));
        let a = block_average(run, nx, ny, mx, my)?;
        let b = block_average(r, self.nx, self.ny, mx, my)?;
        let n = a.len() as f64;
        let l1 = a.iter().zip(&b).map(|(p, q)| (p - q).abs()).sum::<f64>() / n;
        let mean = b.iter().map(|v| v.abs()).sum::<f64>() / n;
        Some((l1, if mean > 0.0 { l1 / mean } else { f64::NAN }))
    }

    /// Every error of `obs` against this reference (`{field}_l1` and
    /// `{field}_l1_rel`), when it applies.
    pub fn errors(&self, obs: &Observation) -> BTreeMap<String, f64> {
        let mut out = BTreeMap::new();
        if !self.applies(obs) {
            return out;
        }
        let g = obs.grid;
        for (q, _) in &self.fields {
            let Some(run) = q.of(g, obs.state) else {
                continue;
            };
            if let Some((l1, rel)) = self.l1(*q, &run, g.x.n, g.y.n) {
                out.insert(format!("{}_l1", q.name()), l1);
                if rel.is_finite() {
                    out.insert(format!("{}_l1_rel", q.name()), rel);
                }
            }
        }
        out
    }

    /// This reference's label for each of `errors` that
    /// [`errors`](Self::errors) measures (`{field}_l1`, `{field}_l1_rel` of
    /// its fields); a problem's other measures are left out.
    pub fn describe(&self, errors: &BTreeMap<String, f64>) -> BTreeMap<String, String> {
        self.fields
            .iter()
            .flat_map(|(q, _)| [format!("{}_l1", q.name()), format!("{}_l1_rel", q.name())])
            .filter(|k| errors.contains_key(k))
            .map(|k| (k, self.label.clone()))
            .collect()
    }
}

/// The errors of `obs` against `r` (none without a reference, or where it
/// does not apply): what a problem's `errors` returns.
pub fn errors_against(r: Option<&Reference>, obs: &Observation) -> BTreeMap<String, f64> {
    r.map(|r| r.errors(obs)).unwrap_or_default()
}

/// What each of the run's `errors` that [`errors_against`] measured is
/// measured against: what a problem's `error_references` returns.
pub fn references_of(
    r: Option<&Reference>,
    obs: &Observation,
    errors: &BTreeMap<String, f64>,
) -> BTreeMap<String, String> {
    r.filter(|r| r.applies(obs))
        .map(|r| r.describe(errors))
        .unwrap_or_default()
}

fn stored(
    cell: &'static OnceLock<Reference>,
    make: fn() -> Result<Reference, String>,
) -> &'static Reference {
    // The stored files are part of the program: one that does not parse is a
    // build defect, which the tests below catch.
    cell.get_or_init(|| make().unwrap_or_else(|e| panic!("stored reference: {e}")))
}

/// A file under the repository's root, compiled in: its bytes and its path.
macro_rules! stored_file {
    ($path:literal) => {
        (include_bytes!(concat!("../../", $path)), $path)
    };
}

/// Athena++'s Orszag–Tang at t = 0.25 (512² averaged to 256²).
pub fn orszag_tang_athena() -> &'static Reference {
    static R: OnceLock<Reference> = OnceLock::new();
    stored(&R, || {
        let (gz, path) =
            stored_file!("tests/reference/athena/orszag_tang_t0.25_athena_512_to_256.txt.gz");
        Reference::athena_blocks(gz, 0.25, path)
    })
}

/// Our own Orszag–Tang at t = 0.5 (512², averaged to 64²; density only).
pub fn orszag_tang_own() -> &'static Reference {
    static R: OnceLock<Reference> = OnceLock::new();
    stored(&R, || {
        let (json, path) = stored_file!("tests/reference/orszag_tang.json");
        Reference::own_run(std::str::from_utf8(json).map_err(|e| e.to_string())?, path)
    })
}

/// Athena++'s rotor at t = 0.15 (512² averaged to 256², the taper of its
/// `rotor.cpp`).
pub fn rotor_athena() -> &'static Reference {
    static R: OnceLock<Reference> = OnceLock::new();
    stored(&R, || {
        let (gz, path) =
            stored_file!("tests/reference/athena/rotor_t0.15_athena_512_to_256.txt.gz");
        Reference::athena_blocks(gz, 0.15, path)
    })
}

/// Athena++'s Brio–Wu at t = 0.1 (4096 cells).
pub fn brio_wu_athena() -> &'static Reference {
    static R: OnceLock<Reference> = OnceLock::new();
    stored(&R, || {
        let (gz, path) = stored_file!("tests/reference/athena/brio_wu_t0.1_athena_4096.tab.gz");
        Reference::athena_table(gz, path)
    })
}

/// Averages an `nx × ny` field onto `mx × my` blocks (`None` unless they nest).
pub fn block_average(f: &[f64], nx: usize, ny: usize, mx: usize, my: usize) -> Option<Vec<f64>> {
    if mx == 0 || my == 0 || !nx.is_multiple_of(mx) || !ny.is_multiple_of(my) || f.len() != nx * ny
    {
        return None;
    }
    let (bx, by) = (nx / mx, ny / my);
    let mut out = vec![0.0; mx * my];
    for j in 0..ny {
        for i in 0..nx {
            out[(j / by) * mx + i / bx] += f[j * nx + i];
        }
    }
    let w = 1.0 / (bx * by) as f64;
    out.iter_mut().for_each(|v| *v *= w);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_average_nests_or_refuses() {
        let f: Vec<f64> = (0..16).map(|k| k as f64).collect();
        assert_eq!(
            block_average(&f, 4, 4, 2, 2).unwrap(),
            vec![2.5, 4.5, 10.5, 12.5]
        );
        assert_eq!(
            block_average(&f, 4, 4, 4, 1).unwrap(),
            vec![6.0, 7.0, 8.0, 9.0]
        );
        assert!(block_average(&f, 4, 4, 3, 1).is_none());
    }

    /// The stored files parse, hold what their headers say, and are
    /// physical: the initial invariants each problem keeps are there to
    /// read (Brio–Wu's undisturbed ends, Orszag–Tang's mean density and
    /// zero mean momentum-free field, the rotor's ambient corners).
    #[test]
    fn stored_references_parse_and_are_physical() {
        let bw = brio_wu_athena();
        assert!(bw.independent && bw.source.contains("ed4d1e3e"));
        assert_eq!((bw.nx, bw.ny, bw.time), (4096, 1, 0.1));
        let rho = bw.field(Quantity::Density).unwrap();
        let by = bw.field(Quantity::MagneticY).unwrap();
        // Left and right states untouched at the ends at t = 0.1.
        assert_eq!((rho[0], by[0]), (1.0, 1.0));
        assert_eq!((rho[4095], by[4095]), (0.125, -1.0));

        for (r, t) in [(orszag_tang_athena(), 0.25), (rotor_athena(), 0.15)] {
            assert!(r.independent && r.source.contains("ed4d1e3e"));
            assert_eq!((r.nx, r.ny, r.time), (256, 256, t));
            assert_eq!(r.fields.len(), 6);
            for q in [Quantity::Density, Quantity::Pressure] {
                assert!(r.field(q).unwrap().iter().all(|v| *v > 0.0), "{q:?}");
            }
        }
        // Orszag–Tang conserves mass on its periodic box: the mean density
        // stays 25/(36π) to Athena++'s round-off and the text's 6 digits.
        let ot = orszag_tang_athena().field(Quantity::Density).unwrap();
        let mean = ot.iter().sum::<f64>() / ot.len() as f64;
        let rho0 = 25.0 / (36.0 * std::f64::consts::PI);
        assert!((mean / rho0 - 1.0).abs() < 1e-5, "{mean} against {rho0}");
        // The rotor's fast front has not reached the corners by t = 0.15.
        let rot = rotor_athena();
        let rho = rot.field(Quantity::Density).unwrap();
        assert!((rho[0] - 1.0).abs() < 1e-6 && (rho[256 * 256 - 1] - 1.0).abs() < 1e-6);

        let own = orszag_tang_own();
        assert!(!own.independent && own.source.contains("make_reference"));
        assert_eq!(own.time, 0.5);
        assert_eq!(own.nx * own.ny, own.field(Quantity::Density).unwrap().len());
    }

    #[test]
    fn l1_compares_on_the_coarser_grid() {
        let r = Reference {
            label: String::new(),
            source: String::new(),
            independent: true,
            time: 1.0,
            nx: 4,
            ny: 1,
            domain: [0.0, 1.0, 0.0, 1.0],
            fields: vec![(Quantity::Density, vec![1.0, 3.0, 5.0, 7.0])],
        };
        // Averaged onto 2 cells the reference is [2, 6]; the run [2, 4].
        let (l1, rel) = r.l1(Quantity::Density, &[2.0, 4.0], 2, 1).unwrap();
        assert_eq!((l1, rel), (1.0, 0.25));
        assert!(r.l1(Quantity::Pressure, &[2.0, 4.0], 2, 1).is_none());
        assert!(r.l1(Quantity::Density, &[1.0, 2.0, 3.0], 3, 1).is_none());
    }

    #[test]
    fn malformed_files_are_refused_with_the_reason() {
        use std::io::Write;
        let gz = |s: &str| {
            let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
            e.write_all(s.as_bytes()).unwrap();
            e.finish().unwrap()
        };
        let e = Reference::athena_blocks(&gz("# field density\n1 2\n3\n"), 0.1, "t").unwrap_err();
        assert!(e.contains("a row of 1 numbers, not 2"), "{e}");
        let e = Reference::athena_blocks(&gz("# field entropy\n1 2\n"), 0.1, "t").unwrap_err();
        assert!(e.contains("unknown field"), "{e}");
        let e = Reference::athena_table(&gz("0 -0.25 1 1 0 0 0 0.75 1 0\n"), "t").unwrap_err();
        assert!(e.contains("no time="), "{e}");
        assert!(Reference::athena_blocks(b"not gzip", 0.1, "t")
            .unwrap_err()
            .contains("gzip"));
    }
}
