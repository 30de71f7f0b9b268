//! This crate's binary is the whole `flipmhd` command line with the
//! crate's own plugin linked in: `plugins` lists `acoustic_wave` beside the
//! library's plugins, and `check` and `run` take a scenario that names it,
//! whose summary holds the plugin's own measures of the wave.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs this crate's binary with `args` inside `cwd` and waits for it.
fn cli(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_flipmhd-plugin-example"))
        .current_dir(cwd)
        .args(args)
        .output()
        .expect("start the binary")
}

/// Stdout of a command that must succeed.
fn ok(out: Output, what: &str) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{what} failed: {stderr}");
    String::from_utf8(out.stdout).expect("utf-8 stdout")
}

fn scenario() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/acoustic_wave.json")
}

#[test]
fn plugins_lists_the_crates_problem_beside_the_librarys() {
    let dir = tempfile::tempdir().unwrap();
    let text = ok(cli(dir.path(), &["plugins", "--json"]), "plugins --json");
    let list: Vec<serde_json::Value> = serde_json::from_str(&text).expect("a JSON array");
    let has = |family: &str, name: &str| {
        list.iter()
            .any(|p| p["family"] == family && p["name"] == name)
    };
    assert!(has("problem", "acoustic_wave"), "{text}");
    assert!(has("problem", "shock_tube") && has("kernel", "bspline"));
    let wave = list.iter().find(|p| p["name"] == "acoustic_wave").unwrap();
    assert_eq!(wave["example"]["type"], "acoustic_wave");
}

#[test]
fn the_crates_problem_runs_and_measures_the_speed_of_sound() {
    let dir = tempfile::tempdir().unwrap();
    let path = scenario();
    let path = path.to_str().unwrap();
    let checked = ok(cli(dir.path(), &["check", path]), "check");
    assert_eq!(
        checked.trim(),
        "acoustic_wave: valid (64 × 4 cells, 1024 particles)"
    );
    let out = dir.path().join("out");
    let printed = ok(
        cli(
            dir.path(),
            &[
                "run",
                path,
                "--no-snapshots",
                "--out",
                out.to_str().unwrap(),
            ],
        ),
        "run",
    );
    assert!(printed.contains("sound_speed_rel = "), "{printed}");

    let text = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(summary["status"], "completed");
    assert_eq!(summary["plugins"]["problem"]["type"], "acoustic_wave");
    assert_eq!(summary["primary_error"], "velocity_l1_rel");
    let error = |name: &str| {
        summary["errors"][name]
            .as_f64()
            .unwrap_or_else(|| panic!("no {name} in {}", summary["errors"]))
    };
    // The figures measured below are this run's `errors`, and at 128 cells
    // those of `cargo run --release -p flipmhd-plugin-example -- run
    // examples/plugin_crate/scenarios/acoustic_wave.json --no-snapshots
    // --set grid.nx=128`, on 2026-12-21.
    // The wave travels at c = √(γ p₀/ρ₀) up to the scheme's dispersion, a
    // second-order error of the scale (k Δx)² = (2π/64)² ≈ 1e-2; measured
    // -0.40% at 64 cells, -0.13% at 128. A wrong γ would miss by far more
    // (γ = 1 instead of 1.4: -15%).
    let speed = error("sound_speed_rel");
    assert!(speed.abs() < 1e-2, "sound speed off by {speed}");
    // No viscosity: the amplitude stays that of linear theory, up to a
    // first-order error (measured +1.8% at 64 cells, +0.9% at 128); 5%
    // bounds it.
    let amplitude = error("amplitude_ratio");
    assert!(
        (amplitude - 1.0).abs() < 0.05,
        "amplitude ratio {amplitude}"
    );
    // The profile as a whole (phase and amplitude together): measured 1.5%
    // of the amplitude at 64 cells, 0.7% at 128.
    let l1 = error("velocity_l1_rel");
    assert!(l1 < 0.05, "velocity L1 error {l1} of the amplitude");
}
