//! Shared helpers of the integration tests.
#![allow(dead_code)]

use flipmhd::run::{run, RunOptions, Summary};
use flipmhd::scenario::{LoadedScenario, Scenario};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Path of a shipped scenario.
pub fn scenario_path(name: &str) -> PathBuf {
    repo().join("scenarios").join(name)
}

/// Runs the `flipmhd` binary with `args` inside `cwd` (so a default `runs/`
/// directory would land there, never in the repository) and waits for it.
pub fn flipmhd(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_flipmhd"))
        .current_dir(cwd)
        .args(args)
        .output()
        .expect("start the flipmhd binary")
}

/// Sends `signal` (`INT`, `TERM`, `KILL`, ...) to a child process.
pub fn send_signal(child: &std::process::Child, signal: &str) {
    let sent = Command::new("kill")
        .args([format!("-{signal}"), child.id().to_string()])
        .status()
        .expect("run kill");
    assert!(sent.success(), "kill -{signal} failed");
}

/// Loads a shipped scenario with overrides.
pub fn load(name: &str, overrides: &[&str]) -> LoadedScenario {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scenario::load(&scenario_path(name), &o).expect("scenario loads")
}

/// Runs a loaded scenario into a temporary directory (summary and history only).
pub fn run_loaded(loaded: &LoadedScenario, threads: Option<usize>) -> Summary {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut opts = RunOptions::for_scenario(&loaded.scenario);
    opts.out_dir = dir.path().to_path_buf();
    opts.progress = false;
    opts.snapshots = false;
    opts.threads = threads;
    run(loaded, &opts).expect("run completes")
}

/// Runs a shipped scenario with overrides.
pub fn run_scenario(name: &str, overrides: &[&str]) -> Summary {
    run_loaded(&load(name, overrides), None)
}

/// The keys of `summary.json` that measure the machine, not the physics:
/// they differ between identical runs.
pub const TIMING_KEYS: [&str; 6] = [
    "wall_seconds",
    "step_seconds",
    "particle_steps_per_second",
    "cell_steps_per_second",
    "phases",
    "threads",
];

/// The named error measure of a summary.
pub fn error(s: &Summary, key: &str) -> f64 {
    *s.errors
        .get(key)
        .unwrap_or_else(|| panic!("summary has no error `{key}`: {:?}", s.errors))
}
