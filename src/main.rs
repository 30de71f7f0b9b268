//! The `flipmhd` command line: run, check and list plugins.

use anyhow::Context;
use clap::{Parser, Subcommand};
use flipmhd::plugin::registered;
use flipmhd::run::{run, RunOptions};
use flipmhd::scenario::Scenario;
use std::path::PathBuf;
use std::process::ExitCode;

/// `println!` that ends the process quietly when stdout has been closed
/// (`flipmhd plugins | head -3`), as Unix tools do, instead of panicking
/// (every command prints only after its files are written); any other
/// write error (a full disk under `> file`) is an error, exit code 1.
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write;
        if let Err(e) = writeln!(std::io::stdout(), $($arg)*) {
            if e.kind() == std::io::ErrorKind::BrokenPipe {
                std::process::exit(0);
            }
            eprintln!("error: cannot write to standard output: {e}");
            std::process::exit(1);
        }
    }};
}

#[derive(Parser)]
#[command(
    name = "flipmhd",
    version,
    about = "Particle-supported Lagrangian MHD (fluid PIC, FLIP-MHD)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario and write its outputs.
    Run {
        /// Scenario file (JSON).
        scenario: PathBuf,
        /// Output directory (default runs/<scenario name>/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads (default: one per core).
        #[arg(long)]
        threads: Option<usize>,
        /// Override a scenario value, e.g. --set grid.nx=512 (repeatable).
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
        /// Write only summary.json and history.csv (no VTK or PNG snapshots).
        #[arg(long)]
        no_snapshots: bool,
        /// Replace a run already in the output directory.
        #[arg(long)]
        overwrite: bool,
        /// Write a checkpoint (OUT/checkpoint.flipmhd, replaced each time)
        /// every N steps (`500` or `steps=500`), every T of simulated time
        /// (`time=0.1`) or every S wall seconds (`wall=600`).
        #[arg(long, value_name = "INTERVAL")]
        checkpoint_every: Option<String>,
        /// Stop with a checkpoint after N steps (`steps=N`), S wall seconds
        /// (`wall=S`) or on reaching simulated time T (`time=T`); exit code 75.
        #[arg(long, value_name = "INTERVAL")]
        stop_after: Option<String>,
    },
    /// Continue a run from its checkpoint, in the directory that holds it;
    /// the outputs end as an uninterrupted run's, bit for bit.
    Resume {
        /// The checkpoint (OUT/checkpoint.flipmhd), or the run's directory.
        checkpoint: PathBuf,
        /// Worker threads (default: one per core).
        #[arg(long)]
        threads: Option<usize>,
        /// A new checkpoint interval (default: the run's own).
        #[arg(long, value_name = "INTERVAL")]
        checkpoint_every: Option<String>,
        /// Stop again, with a checkpoint, as in `run` (steps and wall seconds
        /// count from this invocation; a time is absolute).
        #[arg(long, value_name = "INTERVAL")]
        stop_after: Option<String>,
        /// Resume even a run whose summary says it completed (its outputs
        /// from the checkpoint on are replaced).
        #[arg(long)]
        overwrite: bool,
        /// Accept a checkpoint written by another build of this version
        /// (the continuation is then not guaranteed bit-identical).
        #[arg(long)]
        allow_other_build: bool,
    },
    /// Validate a scenario (and build its plugins) without running it.
    Check {
        /// Scenario file (JSON).
        scenario: PathBuf,
        /// Override a scenario value (repeatable).
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
    },
    /// Run one scenario with several plugin choices or values side by side
    /// and write a table (comparison.md, .csv, .json).
    Compare {
        /// Scenario file (JSON).
        scenario: PathBuf,
        /// What to vary: KEY=V1,V2,... (repeatable; every combination runs).
        /// A bare name for a family (magnetic, volume, kernel, grid_solver)
        /// selects that plugin with its defaults.
        #[arg(long = "vary", value_name = "KEY=V1,V2,...", required = true)]
        vary: Vec<String>,
        /// Override a scenario value in every run (repeatable).
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
        /// Output directory (default runs/compare_<scenario name>/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads per run (default: one per core).
        #[arg(long)]
        threads: Option<usize>,
        /// Replace the runs of an earlier comparison in the output directory.
        #[arg(long)]
        overwrite: bool,
    },
    /// Run a study (variants × cases × a resolution ladder) and write
    /// results.csv, results.json, report.md and error plots; resumes from
    /// the runs an earlier invocation finished.
    Study {
        /// Study file (JSON), e.g. scenarios/studies/divergence_control.json.
        study: PathBuf,
        /// Output directory (default runs/study_<name>/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Which ladder of each case (`default`; the shipped studies also
        /// have `full`).
        #[arg(long, default_value = "default")]
        ladder: String,
        /// Runs at the same time (default 1: wall times stay comparable).
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// Worker threads per run (default: the cores divided among the jobs).
        #[arg(long)]
        threads: Option<usize>,
        /// List the runs (every one checked and built) without running them.
        #[arg(long)]
        plan: bool,
    },
    /// List every registered plugin by family.
    Plugins {
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    match real_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let run_error = e.downcast_ref::<flipmhd::run::RunError>();
            if let Some(stop @ flipmhd::run::RunError::Stopped { .. }) = run_error {
                // Not an error: the run stopped where it was asked to.
                eprintln!("{stop}");
                return ExitCode::from(stop.exit_code());
            }
            eprintln!("error: {e:#}");
            // An interrupted run ends as the signal's default would (128 +
            // its number), so shells and schedulers see what happened.
            match run_error {
                Some(r) => ExitCode::from(r.exit_code()),
                None => ExitCode::FAILURE,
            }
        }
    }
}

/// The command line as typed, quoted where the shell needs it.
fn command_line() -> String {
    std::iter::once("flipmhd".to_string())
        .chain(std::env::args().skip(1).map(|a| {
            if a.contains([' ', '{', '"']) {
                format!("'{a}'")
            } else {
                a
            }
        }))
        .collect::<Vec<_>>()
        .join(" ")
}

fn real_main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Run {
            scenario,
            out,
            threads,
            set,
            no_snapshots,
            overwrite,
            checkpoint_every,
            stop_after,
        } => {
            check_threads(threads)?;
            let loaded = Scenario::load(&scenario, &set)?;
            let mut opts = RunOptions::for_scenario(&loaded.scenario);
            if let Some(o) = out {
                opts.out_dir = o;
            }
            opts.threads = threads;
            opts.snapshots = !no_snapshots;
            opts.overwrite = overwrite;
            opts.checkpoint_every = interval("--checkpoint-every", checkpoint_every)?;
            opts.stop_after = interval("--stop-after", stop_after)?;
            let summary = match run(&loaded, &opts) {
                Err(e @ flipmhd::run::RunError::Stopped { .. }) => return Err(e.into()),
                other => other
                    .with_context(|| format!("run of {} did not complete", scenario.display()))?,
            };
            print_summary(&summary, &opts.out_dir);
        }
        Command::Resume {
            checkpoint,
            threads,
            checkpoint_every,
            stop_after,
            overwrite,
            allow_other_build,
        } => {
            check_threads(threads)?;
            let opts = flipmhd::run::ResumeOptions {
                threads,
                progress: true,
                checkpoint_every: interval("--checkpoint-every", checkpoint_every)?,
                stop_after: interval("--stop-after", stop_after)?,
                overwrite,
                allow_other_build,
            };
            let summary = match flipmhd::run::resume(&checkpoint, &opts) {
                Err(e @ flipmhd::run::RunError::Stopped { .. }) => return Err(e.into()),
                other => other.with_context(|| format!("resume from {}", checkpoint.display()))?,
            };
            let dir = match checkpoint.parent() {
                _ if checkpoint.is_dir() => checkpoint.clone(),
                Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
                _ => PathBuf::from("."),
            };
            print_summary(&summary, &dir);
        }
        Command::Compare {
            scenario,
            vary,
            set,
            out,
            threads,
            overwrite,
        } => {
            check_threads(threads)?;
            let vary = vary
                .iter()
                .map(|v| flipmhd::compare::Variation::parse(v))
                .collect::<Result<Vec<_>, _>>()?;
            let base = Scenario::load(&scenario, &set)?;
            let out_dir = out.unwrap_or_else(|| {
                PathBuf::from("runs").join(format!("compare_{}", base.scenario.name))
            });
            let command = command_line();
            let opts = flipmhd::compare::CompareOptions {
                out_dir: out_dir.clone(),
                threads,
                sets: set,
                command: command.clone(),
                overwrite,
            };
            let rows = flipmhd::compare::compare(&scenario, &vary, &opts)?;
            out!("{}", flipmhd::compare::markdown(&rows, &command).trim_end());
            out!(
                "
tables in {}",
                out_dir.display()
            );
        }
        Command::Study {
            study,
            out,
            ladder,
            jobs,
            threads,
            plan,
        } => {
            let spec = flipmhd::study::StudySpec::load(&study)?;
            if plan {
                let runs = flipmhd::study::plan(&study, &ladder)?;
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
                    "study {}, ladder `{ladder}`: {} runs",
                    spec.name,
                    runs.len()
                );
                return Ok(());
            }
            let out_dir =
                out.unwrap_or_else(|| PathBuf::from("runs").join(format!("study_{}", spec.name)));
            let opts = flipmhd::study::StudyOptions {
                out_dir: out_dir.clone(),
                ladder,
                jobs,
                threads,
                command: command_line(),
                progress: true,
            };
            let outcome = flipmhd::study::study(&study, &opts)?;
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
        }
        Command::Check { scenario, set } => {
            let loaded = Scenario::load(&scenario, &set)?;
            let sim = flipmhd::cycle::Simulation::new(&loaded.scenario)?;
            out!(
                "{}: valid ({} × {} cells, {} particles)",
                loaded.scenario.name,
                sim.grid.x.n,
                sim.grid.y.n,
                sim.particles.len()
            );
        }
        Command::Plugins { json } => {
            let all = registered();
            if json {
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
        }
    }
    Ok(())
}

/// The few lines a finished run prints.
fn print_summary(summary: &flipmhd::run::Summary, dir: &std::path::Path) {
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
}

/// Refuses `--threads 0`.
fn check_threads(threads: Option<usize>) -> anyhow::Result<()> {
    if threads == Some(0) {
        anyhow::bail!("--threads 0: give at least one thread");
    }
    Ok(())
}

/// Parses an optional `--checkpoint-every` / `--stop-after` value.
fn interval(
    flag: &str,
    spec: Option<String>,
) -> anyhow::Result<Option<flipmhd::checkpoint::Interval>> {
    spec.map(|s| flipmhd::checkpoint::Interval::parse(flag, &s))
        .transpose()
        .map_err(anyhow::Error::msg)
}
