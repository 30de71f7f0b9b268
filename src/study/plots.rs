//! The two plots of each case: error against wall time and against
//! resolution.

use super::lines::{case_lines, Line};
use super::plan::slug;
use super::results::StudyResults;
use super::rows::case_measure;
use crate::output::plot::{line_png_labelled, PlotError, PointLabel, Series, SeriesStyle};

/// The file name of a case's plot `what` (`error_vs_wall`,
/// `error_vs_resolution`).
pub(super) fn plot_name(case: &str, what: &str) -> String {
    format!("{}_{what}.png", slug(case))
}

/// The case's two plots as (file name, PNG bytes); none when no variant
/// has a completed run with a positive error.
pub(super) fn case_plots(
    results: &StudyResults,
    case: &str,
) -> anyhow::Result<Vec<(String, Vec<u8>)>> {
    let lines: Vec<Line> = case_lines(results, case)
        .into_iter()
        .filter(|l| !l.points.is_empty())
        .collect();
    if lines.iter().all(|l| l.peer) {
        return Ok(Vec::new());
    }
    let measure = case_measure(&results.rows, case).unwrap_or_else(|| "error".into());
    Ok(vec![
        (
            plot_name(case, "error_vs_wall"),
            error_vs_wall(case, &measure, &lines)?,
        ),
        (
            plot_name(case, "error_vs_resolution"),
            error_vs_resolution(case, &measure, &lines)?,
        ),
    ])
}

/// Column `k` of a line's points: 0 cells along x, 1 wall seconds, 2 the
/// error.
fn column(l: &Line, k: usize) -> Vec<f64> {
    l.points
        .iter()
        .map(|q| match k {
            0 => q.0 as f64,
            1 => q.1,
            _ => q.2,
        })
        .collect()
}

/// The error of a case's `lines` against wall seconds.
fn error_vs_wall(case: &str, measure: &str, lines: &[Line]) -> Result<Vec<u8>, PlotError> {
    // Error against wall seconds, points labelled by resolution; only lines
    // whose every wall time is known.
    let timed: Vec<&Line> = lines
        .iter()
        .filter(|l| l.points.iter().all(|q| q.1.is_finite()))
        .collect();
    let cols: Vec<(Vec<f64>, Vec<f64>)> =
        timed.iter().map(|l| (column(l, 1), column(l, 2))).collect();
    let series: Vec<Series> = timed
        .iter()
        .zip(&cols)
        .map(|(l, (t, e))| Series {
            name: &l.name,
            x: t,
            y: e,
            style: SeriesStyle::LinePoints,
        })
        .collect();
    let labels: Vec<PointLabel> = timed
        .iter()
        .flat_map(|l| {
            l.points.iter().map(|&(n, t, e)| PointLabel {
                x: t,
                y: e,
                text: n.to_string(),
            })
        })
        .collect();
    line_png_labelled(
        &format!("{case}: {measure} against wall time"),
        "wall seconds",
        measure,
        &series,
        true,
        true,
        &labels,
    )
}

/// The error of a case's `lines` against resolution.
fn error_vs_resolution(case: &str, measure: &str, lines: &[Line]) -> Result<Vec<u8>, PlotError> {
    // Error against resolution, with reference slopes N^-1 and N^-2 through
    // the geometric mean of the variants' errors at their coarsest common
    // resolution.
    let cols: Vec<(Vec<f64>, Vec<f64>)> =
        lines.iter().map(|l| (column(l, 0), column(l, 2))).collect();
    let ours = || {
        lines
            .iter()
            .filter(|l| !l.peer)
            .flat_map(|l| l.points.iter())
    };
    let nmin = ours().map(|q| q.0).min().unwrap_or(0) as f64;
    let nmax = ours().map(|q| q.0).max().unwrap_or(0) as f64;
    let coarse: Vec<f64> = ours().filter(|q| q.0 as f64 == nmin).map(|q| q.2).collect();
    let anchor = (coarse.iter().map(|e| e.ln()).sum::<f64>() / coarse.len().max(1) as f64).exp();
    let ref_x = vec![nmin, nmax];
    let ref1 = vec![anchor, anchor * nmin / nmax];
    let ref2 = vec![anchor, anchor * (nmin / nmax).powi(2)];
    let mut series: Vec<Series> = lines
        .iter()
        .zip(&cols)
        .map(|(l, (n, e))| Series {
            name: &l.name,
            x: n,
            y: e,
            style: SeriesStyle::LinePoints,
        })
        .collect();
    if nmax > nmin && !coarse.is_empty() && anchor.is_finite() && anchor > 0.0 {
        series.push(Series {
            name: "N^-1 (reference)",
            x: &ref_x,
            y: &ref1,
            style: SeriesStyle::Dashed,
        });
        series.push(Series {
            name: "N^-2 (reference)",
            x: &ref_x,
            y: &ref2,
            style: SeriesStyle::Dotted,
        });
    }
    line_png_labelled(
        &format!("{case}: {measure} against resolution"),
        "cells along x",
        measure,
        &series,
        true,
        true,
        &[],
    )
}
