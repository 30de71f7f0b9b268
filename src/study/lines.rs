//! The lines of a case: each variant's completed points and each peer's
//! figures, which the plots draw and the report's tables fit.

use super::fit::{completed, Points};
use super::results::StudyResults;
use super::rows::{ladder_points, variants_in};

/// One line of a case's plots and tables: a variant's completed points or
/// a peer's figures, by increasing resolution.
#[derive(Debug, Clone)]
pub(super) struct Line {
    pub(super) name: String,
    pub(super) points: Points,
    pub(super) peer: bool,
}

/// Each variant's completed points, then each peer's (named `<peer>
/// (peer)`; wall seconds NaN where the peer gives none).
pub(super) fn case_lines(results: &StudyResults, case: &str) -> Vec<Line> {
    let mut out: Vec<Line> = variants_in(&results.rows, case)
        .into_iter()
        .map(|v| Line {
            points: completed(&ladder_points(&results.rows, case, &v)),
            name: v,
            peer: false,
        })
        .collect();
    if let Some(info) = results.cases.iter().find(|c| c.name == case) {
        for p in &info.peers {
            let mut points: Points = p
                .resolution
                .iter()
                .zip(&p.error)
                .enumerate()
                .map(|(k, (&n, &e))| (n, p.wall_seconds.get(k).copied().unwrap_or(f64::NAN), e))
                .collect();
            points.sort_by_key(|q| q.0);
            out.push(Line {
                name: format!("{} (peer)", p.name),
                points,
                peer: true,
            });
        }
    }
    out
}
