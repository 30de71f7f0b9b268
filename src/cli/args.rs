//! The command line's grammar: the clap definitions of every command and
//! option (their doc comments are the `--help` text).

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

/// The whole command line.
#[derive(Parser)]
#[command(
    name = "flipmhd",
    version,
    about = "Particle-supported Lagrangian MHD (fluid PIC, FLIP-MHD)"
)]
pub(super) struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// One command of the command line.
#[derive(Subcommand)]
pub(super) enum Command {
    /// Run a scenario and write its outputs.
    Run(RunArgs),
    /// Continue a run from its checkpoint, in the directory that holds it;
    /// the outputs end as an uninterrupted run's, bit for bit.
    Resume(ResumeArgs),
    /// Validate a scenario (and build its plugins) without running it.
    Check(CheckArgs),
    /// Run one scenario with several plugin choices or values side by side
    /// and write a table (comparison.md, .csv, .json).
    Compare(CompareArgs),
    /// Run a study (variants × cases × a resolution ladder) and write
    /// results.csv, results.json, report.md and error plots; resumes from
    /// the runs an earlier invocation finished.
    Study(StudyArgs),
    /// List every registered plugin by family.
    Plugins(PluginsArgs),
}

// The argument structs carry no doc comment of their own: clap would take
// it as the command's `about`, and the variant's comment above says it.

#[derive(Args)]
pub(super) struct RunArgs {
    /// Scenario file (JSON).
    pub scenario: PathBuf,
    /// Output directory (default runs/<scenario name>/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Override a scenario value, e.g. --set grid.nx=512 (repeatable).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub set: Vec<String>,
    /// Write only summary.json and history.csv (no VTK or PNG snapshots).
    #[arg(long)]
    pub no_snapshots: bool,
    /// Replace a run already in the output directory.
    #[arg(long)]
    pub overwrite: bool,
    /// Write a checkpoint (OUT/checkpoint.flipmhd, replaced each time)
    /// every N steps (`500` or `steps=500`), every T of simulated time
    /// (`time=0.1`) or every S wall seconds (`wall=600`).
    #[arg(long, value_name = "INTERVAL")]
    pub checkpoint_every: Option<String>,
    /// Stop with a checkpoint after N steps (`steps=N`), S wall seconds
    /// (`wall=S`) or on reaching simulated time T (`time=T`); exit code 75.
    #[arg(long, value_name = "INTERVAL")]
    pub stop_after: Option<String>,
}

#[derive(Args)]
pub(super) struct ResumeArgs {
    /// The checkpoint (OUT/checkpoint.flipmhd), or the run's directory.
    pub checkpoint: PathBuf,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// A new checkpoint interval (default: the run's own).
    #[arg(long, value_name = "INTERVAL")]
    pub checkpoint_every: Option<String>,
    /// Stop again, with a checkpoint, as in `run` (steps and wall seconds
    /// count from this invocation; a time is absolute).
    #[arg(long, value_name = "INTERVAL")]
    pub stop_after: Option<String>,
    /// Resume even a run whose summary says it completed (its outputs
    /// from the checkpoint on are replaced).
    #[arg(long)]
    pub overwrite: bool,
    /// Accept a checkpoint written by another build of this version
    /// (the continuation is then not guaranteed bit-identical).
    #[arg(long)]
    pub allow_other_build: bool,
}

#[derive(Args)]
pub(super) struct CheckArgs {
    /// Scenario file (JSON).
    pub scenario: PathBuf,
    /// Override a scenario value (repeatable).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub set: Vec<String>,
}

#[derive(Args)]
pub(super) struct CompareArgs {
    /// Scenario file (JSON).
    pub scenario: PathBuf,
    /// What to vary: KEY=V1,V2,... (repeatable; every combination runs).
    /// A bare name for a family (magnetic, volume, kernel, grid_solver)
    /// selects that plugin with its defaults.
    #[arg(long = "vary", value_name = "KEY=V1,V2,...", required = true)]
    pub vary: Vec<String>,
    /// Override a scenario value in every run (repeatable).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub set: Vec<String>,
    /// Output directory (default runs/compare_<scenario name>/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads per run (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Replace the runs of an earlier comparison in the output directory.
    #[arg(long)]
    pub overwrite: bool,
}

#[derive(Args)]
pub(super) struct StudyArgs {
    /// Study file (JSON), e.g. scenarios/studies/divergence_control.json.
    pub study: PathBuf,
    /// Output directory (default runs/study_<name>/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Which ladder of each case (`default`; the shipped studies also
    /// have `full`).
    #[arg(long, default_value = "default")]
    pub ladder: String,
    /// Runs at the same time (default 1: wall times stay comparable).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Worker threads per run (default: the cores divided among the jobs).
    #[arg(long)]
    pub threads: Option<usize>,
    /// List the runs (every one checked and built) without running them.
    #[arg(long)]
    pub plan: bool,
}

#[derive(Args)]
pub(super) struct PluginsArgs {
    /// Machine-readable output.
    #[arg(long)]
    pub json: bool,
}
