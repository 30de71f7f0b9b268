//! `report.md`: the study's runs at a glance, then per case its plots, the
//! fitted convergence, the fastest variant to each target error, and a
//! table per variant.

use super::fit::{auto_targets, fit_points, time_to_target};
use super::lines::{case_lines, Line};
use super::plots::plot_name;
use super::results::StudyResults;
use super::rows::{case_measure, cases_in, error_keys, ladder_points, variants_in, StudyRow};
use super::spec::StudySpec;

/// Seconds with three significant digits for short runs.
fn secs(x: f64) -> String {
    if x < 1.0 {
        format!("{x:.3}")
    } else {
        format!("{x:.2}")
    }
}

/// A value with four significant digits, or `–`.
fn sci(v: Option<f64>) -> String {
    v.map_or("–".into(), |x| format!("{x:.3e}"))
}

/// `report.md`.
pub fn report(spec: &StudySpec, results: &StudyResults) -> String {
    let rows = &results.rows;
    let mut s = header(spec, results);
    s.push_str(&overview(rows));
    for case in cases_in(rows) {
        s.push_str(&case_section(results, &case));
    }
    s
}

/// The title, the command that regenerates the report, the study's
/// description, and what was run (with a warning when the wall times do
/// not compare one to one).
fn header(spec: &StudySpec, results: &StudyResults) -> String {
    let rows = &results.rows;
    let mut s = format!("# Study `{}`\n\n", results.study);
    s.push_str(&format!(
        "Regenerate with:\n\n```sh\n{}\n```\n\n",
        results.command
    ));
    if !spec.description.is_empty() {
        s.push_str(&format!("{}\n\n", spec.description));
    }
    let failed = rows.iter().filter(|r| r.status != "completed").count();
    let wall: f64 = rows.iter().map(|r| r.wall_seconds).sum();
    let distinct = |f: fn(&StudyRow) -> usize| {
        let mut t: Vec<usize> = rows.iter().filter(|r| r.steps > 0).map(f).collect();
        t.sort();
        t.dedup();
        t
    };
    let threads = distinct(|r| r.threads);
    let jobs = distinct(|r| r.concurrent_runs);
    s.push_str(&format!(
        "Ladder `{}`, {} runs ({} failed), {:.0} s of run wall time in all, {} worker thread(s) per run, flipmhd {}. \
         Wall seconds are whole runs (set-up and diagnostics included, no snapshot files). \
         Errors are absolute values of the problem's own measures.\n\n",
        results.ladder,
        rows.len(),
        failed,
        wall,
        threads.iter().map(|t| t.to_string()).collect::<Vec<_>>().join("/"),
        results.version
    ));
    if threads.len() > 1 || jobs.iter().any(|&j| j > 1) {
        s.push_str(&format!(
            "**Warning:** the runs were made with {} worker thread(s) and {} run(s) at a time: their wall times do not compare one to one.\n\n",
            threads.iter().map(|t| t.to_string()).collect::<Vec<_>>().join(" or "),
            jobs.iter().map(|t| t.to_string()).collect::<Vec<_>>().join(" or ")
        ));
    }
    s
}

/// The overview table: every run on one line, with what a reader of an
/// extreme case asks first (did it complete, how positive did it stay,
/// which safety mechanism acted, why did it fail).
fn overview(rows: &[StudyRow]) -> String {
    let mut s = String::from(
        "## Overview\n\n| case | variant | rung | status | error | energy_rel | min density | min pressure | wall s | safety mechanisms that acted | failure |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let err = match (&r.error_measure, r.error) {
            (Some(m), Some(v)) => format!("{m} {v:.3e}"),
            _ => "–".into(),
        };
        let safety = if r.safety.is_empty() {
            "none".to_string()
        } else {
            r.safety
                .iter()
                .map(|(k, v)| format!("{k} {v}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let failure = r
            .failure
            .as_deref()
            .and_then(|f| f.lines().next())
            .unwrap_or("–")
            .replace('|', "/");
        s.push_str(&format!(
            "| {} | {} | {} | {} | {err} | {} | {} | {} | {} | {safety} | {failure} |\n",
            r.case,
            r.variant,
            r.rung,
            r.status,
            sci(r.energy_rel),
            sci(r.min_density),
            sci(r.min_pressure),
            secs(r.wall_seconds)
        ));
    }
    s.push('\n');
    s
}

/// The section of one case.
fn case_section(results: &StudyResults, case: &str) -> String {
    let rows = &results.rows;
    let mut s = String::new();
    let case_rows: Vec<&StudyRow> = rows.iter().filter(|r| r.case == case).collect();
    let measure = case_measure(rows, case).unwrap_or_else(|| "(none)".into());
    let scenario = results
        .cases
        .iter()
        .find(|c| c.name == case)
        .map_or(String::new(), |c| format!("Scenario `{}`; e", c.scenario));
    s.push_str(&format!(
        "## {case}\n\n{}rror measure `{measure}`.\n\n",
        if scenario.is_empty() {
            "E".into()
        } else {
            scenario
        }
    ));
    let mut measures: Vec<&str> = case_rows
        .iter()
        .filter_map(|r| r.error_measure.as_deref())
        .collect();
    measures.sort();
    measures.dedup();
    if measures.len() > 1 {
        s.push_str(&format!(
            "**Warning:** the runs of this case report different principal measures ({}): the fits and targets mix them. Name one with the case's `error`.\n\n",
            measures.join(", ")
        ));
    }
    let lines = case_lines(results, case);
    if lines.iter().any(|l| !l.peer && !l.points.is_empty()) {
        s.push_str(&format!(
            "![error against wall time]({})\n![error against resolution]({})\n\n",
            plot_name(case, "error_vs_wall"),
            plot_name(case, "error_vs_resolution")
        ));
    } else {
        s.push_str("No completed run has a positive error: nothing to plot or fit.\n\n");
    }
    s.push_str(&convergence_table(rows, case, &lines));
    s.push_str(&targets_table(results, case, &case_rows, &lines));
    s.push_str(&variant_tables(rows, case, &case_rows));
    s
}

/// The fitted orders of each line of a case.
fn convergence_table(rows: &[StudyRow], case: &str, lines: &[Line]) -> String {
    let mut s = String::new();
    s.push_str("### Convergence\n\n| variant | order in resolution (fit) | between rungs | error ∝ wall^s, s = | finest error | its wall s | failed rungs |\n|---|---|---|---|---|---|---|\n");
    for Line {
        name: v,
        points: pts,
        ..
    } in lines
    {
        let c = fit_points(pts);
        let last = pts.last();
        let fails: Vec<&str> = ladder_points(rows, case, v)
            .into_iter()
            .filter(|r| r.status != "completed")
            .map(|r| r.rung.as_str())
            .collect();
        s.push_str(&format!(
            "| {v} | {} | {} | {} | {} | {} | {} |\n",
            c.order.map_or("–".into(), |o| format!("{o:.2}")),
            if c.local_orders.is_empty() {
                "–".into()
            } else {
                c.local_orders
                    .iter()
                    .map(|o| format!("{o:.2}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            },
            c.wall_slope.map_or("–".into(), |o| format!("{o:.2}")),
            sci(last.map(|q| q.2)),
            last.filter(|q| q.1.is_finite())
                .map_or("–".into(), |q| secs(q.1)),
            if fails.is_empty() {
                "–".into()
            } else {
                fails.join(", ")
            }
        ));
    }
    s.push('\n');
    s
}

/// The fastest line to each target error of a case (the case's targets,
/// else round ones spread over the errors reached); empty without targets.
fn targets_table(
    results: &StudyResults,
    case: &str,
    case_rows: &[&StudyRow],
    lines: &[Line],
) -> String {
    let mut s = String::new();
    let targets = {
        let given = results
            .cases
            .iter()
            .find(|c| c.name == case)
            .map(|c| c.targets.clone())
            .unwrap_or_default();
        if given.is_empty() {
            let errs: Vec<f64> = case_rows
                .iter()
                .filter(|r| r.status == "completed")
                .filter_map(|r| r.error)
                .filter(|e| *e > 0.0)
                .collect();
            let lo = errs.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = errs.iter().copied().fold(0.0, f64::max);
            auto_targets(lo, hi, 4)
        } else {
            given
        }
    };
    if !targets.is_empty() {
        s.push_str("### Fastest to each target error\n\nWall seconds interpolated log–log between the rungs that bracket the target (`≤`: the coarsest rung is already below it). Peers (other codes' figures, where their wall times are known) compete too.\n\n| target | fastest | wall s | runner-up | wall s | × | all that reach it (wall s) | not reached by |\n|---|---|---|---|---|---|---|---|\n");
        for t in &targets {
            let mut times: Vec<(String, f64, bool)> = Vec::new();
            let mut missed = Vec::new();
            for Line {
                name: v,
                points: pts,
                ..
            } in lines
            {
                if pts.iter().any(|q| !q.1.is_finite()) {
                    continue;
                }
                let pts: Vec<(f64, f64)> = pts.iter().map(|q| (q.1, q.2)).collect();
                match time_to_target(&pts, *t) {
                    Some((w, bound)) => times.push((v.clone(), w, bound)),
                    None => missed.push(v.as_str()),
                }
            }
            times.sort_by(|a, b| a.1.total_cmp(&b.1));
            let cell = |x: Option<&(String, f64, bool)>| match x {
                Some((v, w, b)) => (
                    v.clone(),
                    format!("{}{}", if *b { "≤ " } else { "" }, secs(*w)),
                ),
                None => ("–".into(), "–".into()),
            };
            let (v1, w1) = cell(times.first());
            let (v2, w2) = cell(times.get(1));
            let ratio = match (times.first(), times.get(1)) {
                (Some(a), Some(b)) if a.1 > 0.0 => format!("{:.2}", b.1 / a.1),
                _ => "–".into(),
            };
            let every = times
                .iter()
                .map(|(v, w, b)| format!("{v} {}{}", if *b { "≤ " } else { "" }, secs(*w)))
                .collect::<Vec<_>>()
                .join("; ");
            s.push_str(&format!(
                "| {t:e} | {v1} | {w1} | {v2} | {w2} | {ratio} | {every} | {} |\n",
                if missed.is_empty() {
                    "–".into()
                } else {
                    missed.join(", ")
                }
            ));
        }
        s.push('\n');
    }
    s
}

/// One table per variant of a case: every rung with every error measure,
/// then the first line of each failure.
fn variant_tables(rows: &[StudyRow], case: &str, case_rows: &[&StudyRow]) -> String {
    let variants = variants_in(rows, case);
    let mut s = String::new();
    let keys = error_keys(case_rows.iter().copied());
    let magnetic = case_rows.iter().any(|r| r.div_b_max_rel.is_some());
    for v in &variants {
        s.push_str(&format!("### {case}: {v}\n\n| rung | status | "));
        for k in &keys {
            s.push_str(&format!("{k} | "));
        }
        if magnetic {
            s.push_str("div_b_max_rel | ");
        }
        s.push_str("energy_rel | steps | wall s | particle-steps/s |\n|");
        for _ in 0..keys.len() + 6 + usize::from(magnetic) {
            s.push_str("---|");
        }
        s.push('\n');
        let ladder = ladder_points(rows, case, v);
        for r in &ladder {
            s.push_str(&format!("| {} | {} | ", r.rung, r.status));
            for k in &keys {
                let cell = match r.errors.get(k) {
                    Some(x) if k.contains("ratio") => format!("{x:.6}"),
                    Some(x) => format!("{x:.3e}"),
                    None if r.errors_not_computed.contains(k) => "not computed".into(),
                    None => "–".into(),
                };
                s.push_str(&format!("{cell} | "));
            }
            if magnetic {
                s.push_str(&format!("{} | ", sci(r.div_b_max_rel)));
            }
            s.push_str(&format!(
                "{} | {} | {} | {:.3e} |\n",
                sci(r.energy_rel),
                r.steps,
                secs(r.wall_seconds),
                r.particle_steps_per_second
            ));
        }
        for r in &ladder {
            if let Some(f) = &r.failure {
                let first = f.lines().next().unwrap_or("");
                s.push_str(&format!("\n{}: {first}\n", r.rung));
            }
        }
        s.push('\n');
    }
    s
}
