//! What each command does, from its parsed arguments to the lines it
//! prints.

use super::args::{CheckArgs, CompareArgs, PluginsArgs, ResumeArgs, RunArgs, StudyArgs};
use super::out;
use crate::checkpoint::Interval;
use crate::run::{RunError, RunOptions, Summary};
use crate::scenario::Scenario;
use anyhow::Context;
use std::path::{Path, PathBuf};

/// `run`: one scenario, its outputs written.
pub(super) fn run(a: RunArgs) -> anyhow::Result<()> {
    check_threads(a.threads)?;
    let loaded = Scenario::load(&a.scenario, &a.set)?;
    let mut opts = RunOptions::for_scenario(&loaded.scenario);
    if let Some(o) = a.out {
        opts.out_dir = o;
    }
    opts.threads = a.threads;
    opts.snapshots = !a.no_snapshots;
    opts.overwrite = a.overwrite;
    opts.checkpoint_every = interval("--checkpoint-every", a.checkpoint_every)?;
    opts.stop_after = interval("--stop-after", a.stop_after)?;
    let summary = match crate::run::run(&loaded, &opts) {
        Err(e @ RunError::Stopped { .. }) => return Err(e.into()),
        other => {
            other.with_context(|| format!("run of {} did not complete", a.scenario.display()))?
        }
    };
    print_summary(&summary, &opts.out_dir)
}

/// `resume`: a run continued from its checkpoint.
pub(super) fn resume(a: ResumeArgs) -> anyhow::Result<()> {
    check_threads(a.threads)?;
    let opts = crate::run::ResumeOptions {
        threads: a.threads,
        progress: true,
        checkpoint_every: interval("--checkpoint-every", a.checkpoint_every)?,
        stop_after: interval("--stop-after", a.stop_after)?,
        overwrite: a.overwrite,
        allow_other_build: a.allow_other_build,
    };
    let checkpoint = a.checkpoint;
    let summary = match crate::run::resume(&checkpoint, &opts) {
        Err(e @ RunError::Stopped { .. }) => return Err(e.into()),
        other => other.with_context(|| format!("resume from {}", checkpoint.display()))?,
    };
    let dir = match checkpoint.parent() {
        _ if checkpoint.is_dir() => checkpoint.clone(),
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    print_summary(&summary, &dir)
}

/// `check`: the scenario loaded and its simulation built, not run.
pub(super) fn check(a: CheckArgs) -> anyhow::Result<()> {
    let loaded = Scenario::load(&a.scenario, &a.set)?;
    let sim = crate::cycle::Simulation::new(&loaded.scenario)?;
    out!(
        "{}: valid ({} × {} cells, {} particles)",
        loaded.scenario.name,
        sim.grid.x.n,
        sim.grid.y.n,
        sim.particles.len()
    );
    Ok(())
}

/// `compare`: every combination of the variations, and their table.
pub(super) fn compare(a: CompareArgs, command_line: &str) -> anyhow::Result<()> {
    check_threads(a.threads)?;
    let vary = a
        .vary
        .iter()
        .map(|v| crate::compare::Variation::parse(v))
        .collect::<Result<Vec<_>, _>>()?;
    let base = Scenario::load(&a.scenario, &a.set)?;
    let out_dir = a
        .out
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("compare_{}", base.scenario.name)));
    let opts = crate::compare::CompareOptions {
        out_dir: out_dir.clone(),
        threads: a.threads,
        sets: a.set,
        command: command_line.to_string(),
        overwrite: a.overwrite,
    };
    let rows = crate::compare::compare(&a.scenario, &vary, &opts)?;
    out!(
        "{}",
        crate::compare::markdown(&rows, command_line).trim_end()
    );
    out!("\ntables in {}", out_dir.display());
    Ok(())
}

/// `study`: its runs (or, with `--plan`, their list) and its report.
pub(super) fn study(a: StudyArgs, command_line: &str) -> anyhow::Result<()> {
    let spec = crate::study::StudySpec::load(&a.study)?;
    if a.plan {
        let runs = crate::study::plan(&a.study, &a.ladder)?;
        for r in &runs {
            out!(
                "{} / {} / {}: {} particles, in {}",
                r.place.case,
                r.place.variant,
                r.place.rung,
                r.particles,
                r.place.run_dir
            );
        }
        out!(
            "study {}, ladder `{}`: {} runs",
            spec.name,
            a.ladder,
            runs.len()
        );
        return Ok(());
    }
    let out_dir = a
        .out
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("study_{}", spec.name)));
    let opts = crate::study::StudyOptions {
        out_dir: out_dir.clone(),
        ladder: a.ladder,
        jobs: a.jobs,
        threads: a.threads,
        command: command_line.to_string(),
        progress: true,
    };
    let outcome = crate::study::study(&a.study, &opts)?;
    let failed = outcome
        .results
        .rows
        .iter()
        .filter(|r| r.status != "completed")
        .count();
    out!(
        "study {}: {} runs ({} run now, {} reused, {} failed); report in {}",
        outcome.results.study,
        outcome.results.rows.len(),
        outcome.ran,
        outcome.reused,
        failed,
        out_dir.join("report.md").display()
    );
    Ok(())
}

/// `plugins`: every registered implementation, by family.
pub(super) fn plugins(a: PluginsArgs) -> anyhow::Result<()> {
    let all = crate::plugin::registered();
    if a.json {
        let list: Vec<_> = all
            .iter()
            .map(|p| {
                serde_json::json!({
                    "family": p.family.key(),
                    "name": p.name,
                    "summary": p.summary,
                    "example": serde_json::from_str::<serde_json::Value>(p.example)
                        .unwrap_or(serde_json::Value::Null),
                })
            })
            .collect();
        out!("{}", serde_json::to_string_pretty(&list)?);
    } else {
        let mut family = None;
        for p in all {
            if family != Some(p.family) {
                out!("{}:", p.family.key());
                family = Some(p.family);
            }
            out!("  {:<24} {}", p.name, p.summary);
            out!("  {:<24} example: {}", "", p.example);
        }
    }
    Ok(())
}

/// The few lines a finished run prints.
fn print_summary(summary: &Summary, dir: &Path) -> anyhow::Result<()> {
    out!(
        "{}: {} steps to t = {:.4} in {:.2} s ({:.3e} particle-steps/s, {} threads)",
        summary.scenario,
        summary.steps,
        summary.time,
        summary.wall_seconds,
        summary.particle_steps_per_second,
        summary.threads
    );
    out!(
        "  conservation: mass {:.2e}, energy {:.2e}, momentum {:.2e}",
        summary.conservation.mass_rel,
        summary.conservation.energy_rel,
        summary.conservation.momentum_abs
    );
    for (k, v) in &summary.errors {
        out!("  {k} = {v:.6e}");
    }
    out!("  outputs in {}", dir.display());
    Ok(())
}

/// Refuses `--threads 0`.
fn check_threads(threads: Option<usize>) -> anyhow::Result<()> {
    if threads == Some(0) {
        anyhow::bail!("--threads 0: give at least one thread");
    }
    Ok(())
}

/// Parses an optional `--checkpoint-every` / `--stop-after` value.
fn interval(flag: &str, spec: Option<String>) -> anyhow::Result<Option<Interval>> {
    spec.map(|s| Interval::parse(flag, &s))
        .transpose()
        .map_err(anyhow::Error::msg)
}
