//! `history.csv`: one row every `output.history_every` steps (and at the
//! end) of the conserved totals, the energy error and the grid minima.

use super::output_dir::io_err;
use crate::diagnostics::Totals;
use crate::error::OutputError;
use crate::output::atomic::write_atomic;
use std::path::Path;

/// One row of `history.csv`.
#[derive(Debug, Clone, Copy)]
pub(super) struct HistoryRow {
    pub(super) step: u64,
    pub(super) time: f64,
    pub(super) dt: f64,
    pub(super) totals: Totals,
    pub(super) energy_rel: f64,
    pub(super) min_density: f64,
    pub(super) min_pressure: f64,
    pub(super) wall: f64,
    pub(super) div_b: Option<crate::mhd::DivergenceMeasure>,
}

/// The columns of every scene; a magnetic one adds three.
const HISTORY_HEADER: &str = "step,time,dt,mass,momentum_x,momentum_y,kinetic_energy,internal_energy,total_energy,energy_rel_error,min_density,min_pressure,wall_seconds\n";

/// The text of `history.csv`: a line per row, with the magnetic energy
/// and the two measures of `∇·B` in a magnetic scene.
fn history_csv(rows: &[HistoryRow]) -> String {
    let magnetic = rows.first().is_some_and(|r| r.div_b.is_some());
    let mut s = String::from(HISTORY_HEADER);
    if magnetic {
        s.pop();
        s.push_str(",magnetic_energy,div_b_max_rel,div_b_l2_rel\n");
    }
    for r in rows {
        let t = &r.totals;
        s.push_str(&format!(
            "{},{:.12e},{:.6e},{:.12e},{:.6e},{:.6e},{:.12e},{:.12e},{:.12e},{:.3e},{:.6e},{:.6e},{:.4}\n",
            r.step,
            r.time,
            r.dt,
            t.mass,
            t.momentum_x,
            t.momentum_y,
            t.kinetic,
            t.internal,
            t.energy(),
            r.energy_rel,
            r.min_density,
            r.min_pressure,
            r.wall
        ));
        if let Some(d) = r.div_b {
            s.pop();
            s.push_str(&format!(
                ",{:.12e},{:.3e},{:.3e}\n",
                t.magnetic, d.max_rel, d.l2_rel
            ));
        }
    }
    s
}

/// Writes `history.csv` of `rows` into `dir`.
pub(super) fn write_history(dir: &Path, rows: &[HistoryRow]) -> Result<(), OutputError> {
    let path = dir.join("history.csv");
    write_atomic(&path, history_csv(rows).as_bytes()).map_err(io_err(&path))
}
