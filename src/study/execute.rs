//! Running a study: the runs an earlier invocation finished are reused,
//! the others run (several at a time), each keeping its row in its own
//! directory as soon as it ends; then the study's files are written.

use super::csv::results_csv;
use super::plan::{plan_runs, Plan};
use super::plots::{case_plots, plot_name};
use super::report::report;
use super::results::StudyResults;
use super::rows::{cases_in, StudyRow};
use super::spec::StudySpec;
use crate::output::atomic::write_atomic;
use crate::run::{progress_bar, run_to_summary, RunOptions};
use anyhow::{anyhow, bail, Context};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// How to run a study.
#[derive(Debug, Clone)]
pub struct StudyOptions {
    /// Output directory (tables, report, plots; runs under `runs/`).
    pub out_dir: PathBuf,
    /// Which ladder of each case.
    pub ladder: String,
    /// Runs at the same time.
    pub jobs: usize,
    /// Worker threads per run (`None`: all cores divided among the jobs).
    pub threads: Option<usize>,
    /// The command line, written at the top of the report.
    pub command: String,
    /// Show a progress bar (when stderr is a terminal).
    pub progress: bool,
}

/// What a study did.
#[derive(Debug)]
pub struct StudyOutcome {
    /// The results.
    pub results: StudyResults,
    /// Runs reused from an earlier, interrupted or finished, invocation.
    pub reused: usize,
    /// Runs made now.
    pub ran: usize,
}

/// What a run leaves for resumption.
#[derive(Debug, Serialize, Deserialize)]
struct Kept {
    fingerprint: String,
    /// The executable that made it (see [`crate::provenance::build_id`]).
    build: String,
    row: StudyRow,
}

/// What a run left in `path` (`result.json`), if it can be read.
fn read_kept(path: &Path) -> Option<Kept> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

/// Runs a study (resuming from the runs already in `opts.out_dir`) and
/// writes its tables, report and plots.
pub fn study(study_path: &Path, opts: &StudyOptions) -> anyhow::Result<StudyOutcome> {
    let spec = StudySpec::load(study_path)?;
    if opts.jobs == 0 {
        bail!("--jobs 0: run at least one job");
    }
    if opts.threads == Some(0) {
        bail!("--threads 0: give at least one thread");
    }
    let (plans, cases) = plan_runs(&spec, study_path, &opts.ladder)?;
    crate::run::prepare_output_dir(&opts.out_dir)?;
    // Reuse what an earlier invocation of the same build finished.
    let build = crate::provenance::build_id();
    let mut rows = kept_rows(&plans, opts, &build);
    let reused = rows.iter().filter(|r| r.is_some()).count();
    let todo: Vec<usize> = (0..plans.len()).filter(|&k| rows[k].is_none()).collect();
    let workers = opts.jobs.min(todo.len()).max(1);
    let threads = opts.threads.unwrap_or_else(|| {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        (cores / workers).max(1)
    });
    let total_weight: u64 = plans.iter().map(|p| p.weight).sum();
    let done_weight: u64 = plans
        .iter()
        .zip(&rows)
        .filter(|(_, r)| r.is_some())
        .map(|(p, _)| p.weight)
        .sum();
    let bar = progress_bar(total_weight.max(1), opts.progress);
    bar.set_position(done_weight);
    let runner = Runner {
        opts,
        build: &build,
        threads,
        workers,
        bar,
    };
    if reused > 0 {
        runner.say(format!(
            "study {}: reusing {reused} finished run(s) of {}, {} to run",
            spec.name,
            plans.len(),
            todo.len()
        ));
    }

    let slots: Mutex<&mut Vec<Option<StudyRow>>> = Mutex::new(&mut rows);
    let next = AtomicUsize::new(0);
    let finished = AtomicUsize::new(reused);
    let fatal: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    let ran = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| loop {
                if fatal.lock().map_or(true, |f| f.is_some()) {
                    return;
                }
                let Some(&k) = todo.get(next.fetch_add(1, Ordering::SeqCst)) else {
                    return;
                };
                let plan = &plans[k];
                let row = match runner.run_and_keep(plan) {
                    Ok(row) => row,
                    Err(e) => {
                        if let Ok(mut f) = fatal.lock() {
                            f.get_or_insert(e);
                        }
                        return;
                    }
                };
                ran.fetch_add(1, Ordering::SeqCst);
                let n = finished.fetch_add(1, Ordering::SeqCst) + 1;
                runner.bar.inc(plan.weight);
                runner.say(finished_line(n, plans.len(), plan, &row));
                if let Ok(mut s) = slots.lock() {
                    s[k] = Some(row);
                }
            });
        }
    });
    runner.bar.finish_and_clear();
    if let Some(e) = fatal.into_inner().ok().flatten() {
        return Err(e.context(format!(
            "study {} stopped; the runs that finished are kept, run the same command again to resume",
            spec.name
        )));
    }
    let results = StudyResults {
        study: spec.name.clone(),
        ladder: opts.ladder.clone(),
        command: opts.command.clone(),
        version: env!("CARGO_PKG_VERSION").into(),
        cases,
        rows: rows.into_iter().flatten().collect(),
    };
    write_outputs(&spec, &results, &opts.out_dir)?;
    Ok(StudyOutcome {
        results,
        reused,
        ran: ran.into_inner(),
    })
}

/// The rows that an earlier invocation of the same `build` kept for these
/// plans, placed as the study is now (`None`: the plan is to run).
fn kept_rows(plans: &[Plan], opts: &StudyOptions, build: &str) -> Vec<Option<StudyRow>> {
    plans
        .iter()
        .map(|p| {
            read_kept(&opts.out_dir.join(&p.place.run_dir).join("result.json"))
                .filter(|k| k.fingerprint == p.fingerprint && k.build == build)
                .map(|k| {
                    let mut row = k.row;
                    row.place(&p.place(opts.jobs));
                    row
                })
        })
        .collect()
}

/// What every worker of a study shares.
struct Runner<'a> {
    opts: &'a StudyOptions,
    /// The running build (see [`crate::provenance::build_id`]).
    build: &'a str,
    /// Worker threads per run.
    threads: usize,
    /// Runs at the same time.
    workers: usize,
    bar: indicatif::ProgressBar,
}

impl Runner<'_> {
    /// Prints a line above the progress bar (or alone without one).
    fn say(&self, line: String) {
        if self.bar.is_hidden() {
            eprintln!("{line}");
        } else {
            self.bar.println(line);
        }
    }

    /// Runs `plan` in its directory and keeps its row there
    /// (`result.json`). A run that fails, or panics (a bug), is a row; an
    /// error stops the study: a run that could not start, or a row that
    /// could not be kept.
    fn run_and_keep(&self, plan: &Plan) -> anyhow::Result<StudyRow> {
        self.bar.set_message(format!(
            "{} / {} / {}",
            plan.place.case, plan.place.variant, plan.place.rung
        ));
        let dir = self.opts.out_dir.join(&plan.place.run_dir);
        let run_opts = RunOptions {
            out_dir: dir.clone(),
            threads: Some(self.threads),
            progress: false,
            snapshots: false,
            // A run the study runs (again) is the study's own.
            overwrite: true,
            checkpoint_every: None,
            stop_after: None,
        };
        let place = plan.place(self.workers);
        // A panic inside one run (a bug) is that run's failure, not
        // the end of the study.
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            run_to_summary(&plan.loaded, &run_opts)
        }));
        let row = match outcome {
            Ok(Ok(s)) => StudyRow::from_summary(&place, &s),
            Err(panic) => {
                let what = panic
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "unknown panic".into());
                StudyRow::without_summary(
                    &place,
                    format!("the run panicked (a bug in flipmhd or a plugin): {what}"),
                )
            }
            Ok(Err(e)) => {
                return Err(anyhow!(
                    "{} / {} / {}: {e}",
                    plan.place.case,
                    plan.place.variant,
                    plan.place.rung
                ))
            }
        };
        let kept = Kept {
            fingerprint: plan.fingerprint.clone(),
            build: self.build.to_string(),
            row: row.clone(),
        };
        let path = dir.join("result.json");
        let text = serde_json::to_string_pretty(&kept).expect("row serialises");
        write_atomic(&path, text.as_bytes())
            .map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
        Ok(row)
    }
}

/// The line that reports the `n`-th finished run of `total`.
fn finished_line(n: usize, total: usize, plan: &Plan, row: &StudyRow) -> String {
    let err = match (&row.error_measure, row.error) {
        (Some(m), Some(v)) => format!(", {m} = {v:.3e}"),
        _ => String::new(),
    };
    format!(
        "[{n}/{total}] {} / {} / {}: {} in {:.2} s{err}",
        plan.place.case, plan.place.variant, plan.place.rung, row.status, row.wall_seconds
    )
}

/// Writes `results.json`, `results.csv`, the plots and `report.md` into
/// `dir`.
fn write_outputs(spec: &StudySpec, results: &StudyResults, dir: &Path) -> anyhow::Result<()> {
    // Everything is made before anything is written, so that a failure
    // leaves the previous set of files whole.
    let mut plots = Vec::new();
    for case in cases_in(&results.rows) {
        plots.extend(case_plots(results, &case).with_context(|| format!("plots of case {case}"))?);
        // A case with nothing to plot now keeps no plots of an earlier run.
        for what in ["error_vs_wall", "error_vs_resolution"] {
            let name = plot_name(&case, what);
            if !plots.iter().any(|(n, _)| *n == name) {
                let _ = std::fs::remove_file(dir.join(name));
            }
        }
    }
    let report = report(spec, results);
    let json = serde_json::to_string_pretty(results)?;
    write_atomic(&dir.join("results.json"), json.as_bytes())?;
    write_atomic(
        &dir.join("results.csv"),
        results_csv(&results.rows).as_bytes(),
    )?;
    for (name, png) in &plots {
        write_atomic(&dir.join(name), png)?;
    }
    write_atomic(&dir.join("report.md"), report.as_bytes())?;
    Ok(())
}
