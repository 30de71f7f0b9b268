//! Contract: the `flipmhd` binary lists its plugins (text and JSON), accepts every shipped scenario with `check`, and a small `run` writes a complete, consistent output directory (summary, history, VTK series, PNGs) with no temporary leftovers and no progress-bar noise when stderr is not a terminal.

mod common;
use common::{flipmhd, repo};

use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tempfile::TempDir;

const PNG_SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";

fn sod_path() -> PathBuf {
    repo().join("scenarios").join("sod.json")
}

fn assert_ok(out: &Output, what: &str) -> (String, String) {
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        out.status.success(),
        "{what} failed with {:?}\nstdout:\n{stdout}\nstderr:\n{stderr}",
        out.status
    );
    assert!(!stderr.contains("panicked"), "{what} panicked:\n{stderr}");
    (stdout, stderr)
}

/// The families and names every build must provide.
const REQUIRED: &[(&str, &[&str])] = &[
    ("kernel", &["bspline"]),
    ("grid_solver", &["explicit_lagrangian"]),
    ("volume", &["none", "deformation_gradient", "trace_only"]),
    (
        "magnetic",
        &[
            "none",
            "vector_potential_moving_grid",
            "particle_vector_potential",
            "projection_poisson",
            "uncleaned",
        ],
    ),
    ("poisson", &["fft", "cg"]),
    (
        "problem",
        &[
            "shock_tube",
            "kelvin_helmholtz",
            "blast",
            "uniform_drift",
            "field_loop",
            "orszag_tang",
            "rotor",
            "brio_wu",
            "mhd_blast",
            "linear_wave",
        ],
    ),
];

/// Parses the text listing: a `family:` line, then indented `name summary`
/// lines and `example:` lines. Returns (family, name) pairs.
fn parse_plugin_text(text: &str) -> BTreeSet<(String, String)> {
    let mut set = BTreeSet::new();
    let mut family: Option<String> = None;
    for line in text.lines() {
        if line.trim().is_empty() {
            continue;
        }
        if !line.starts_with(' ') {
            let f = line.trim_end().strip_suffix(':').unwrap_or_else(|| {
                panic!("family line should end with `:`: {line:?}");
            });
            family = Some(f.to_string());
            continue;
        }
        let first = line.split_whitespace().next().unwrap_or("");
        if first == "example:" {
            continue;
        }
        let f = family
            .clone()
            .unwrap_or_else(|| panic!("plugin line before any family: {line:?}"));
        set.insert((f, first.to_string()));
    }
    set
}

#[test]
fn plugins_lists_every_family_and_required_name() {
    let tmp = TempDir::new().unwrap();
    let (stdout, _) = assert_ok(&flipmhd(tmp.path(), &["plugins"]), "plugins");
    let listed = parse_plugin_text(&stdout);
    for (family, names) in REQUIRED {
        for name in *names {
            assert!(
                listed.contains(&(family.to_string(), name.to_string())),
                "`plugins` should list {family} `{name}`; it lists {listed:?}"
            );
        }
    }
    // Every plugin line has an example line after it.
    assert_eq!(
        stdout.matches("example:").count(),
        listed.len(),
        "one example per plugin:\n{stdout}"
    );
}

#[test]
fn plugins_json_is_an_array_of_complete_entries() {
    let tmp = TempDir::new().unwrap();
    let (stdout, _) = assert_ok(
        &flipmhd(tmp.path(), &["plugins", "--json"]),
        "plugins --json",
    );
    let v: serde_json::Value =
        serde_json::from_str(&stdout).expect("`plugins --json` prints valid JSON");
    let list = v.as_array().expect("`plugins --json` prints an array");
    assert!(!list.is_empty());
    let mut seen = BTreeSet::new();
    for entry in list {
        let family = entry["family"].as_str().expect("family is a string");
        let name = entry["name"].as_str().expect("name is a string");
        let summary = entry["summary"].as_str().expect("summary is a string");
        assert!(!summary.trim().is_empty(), "{family}/{name}: empty summary");
        let example = &entry["example"];
        assert!(
            example.is_object(),
            "{family}/{name}: example should be a JSON object, got {example}"
        );
        assert_eq!(
            example["type"].as_str(),
            Some(name),
            "{family}/{name}: the example's type should be the plugin's name"
        );
        assert!(
            seen.insert((family.to_string(), name.to_string())),
            "{family}/{name} listed twice"
        );
    }
    for (family, names) in REQUIRED {
        for name in *names {
            assert!(
                seen.contains(&(family.to_string(), name.to_string())),
                "`plugins --json` should list {family} `{name}`"
            );
        }
    }
    // The text and JSON listings agree.
    let (text, _) = assert_ok(&flipmhd(tmp.path(), &["plugins"]), "plugins");
    assert_eq!(parse_plugin_text(&text), seen);
}

#[test]
fn check_accepts_every_shipped_scenario() {
    let tmp = TempDir::new().unwrap();
    let mut files: Vec<PathBuf> = fs::read_dir(repo().join("scenarios"))
        .expect("read scenarios/")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    assert!(
        files.iter().any(|p| p.ends_with("sod.json")),
        "scenarios/ should ship sod.json: {files:?}"
    );
    for f in &files {
        let what = format!("check {}", f.display());
        let (stdout, _) = assert_ok(&flipmhd(tmp.path(), &["check", f.to_str().unwrap()]), &what);
        assert!(stdout.contains("valid"), "{what}: stdout:\n{stdout}");
    }
    assert!(
        !tmp.path().join("runs").exists(),
        "check must not create output"
    );
}

/// Runs the sod scenario small into `dir` and returns (stdout, stderr).
/// `flipmhd run` of Sod at 32 cells to t = 0.02 into `dir`, with `extra` arguments.
fn run_sod(cwd: &Path, dir: &Path, extra: &[&str]) -> Output {
    let sod = sod_path();
    let mut args = vec![
        "run",
        sod.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--set",
        "grid.nx=32",
        "--set",
        "time.t_end=0.02",
    ];
    args.extend_from_slice(extra);
    flipmhd(cwd, &args)
}

fn run_small_sod(cwd: &Path, dir: &Path) -> (String, String) {
    assert_ok(&run_sod(cwd, dir, &[]), "run sod")
}

fn names_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(dir)
        .expect("read output directory")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn get<'a>(v: &'a serde_json::Value, path: &str) -> &'a serde_json::Value {
    let mut node = v;
    for part in path.split('.') {
        node = node
            .get(part)
            .unwrap_or_else(|| panic!("summary.json lacks `{path}`:\n{v:#}"));
    }
    node
}

fn number(v: &serde_json::Value, path: &str) -> f64 {
    let x = get(v, path)
        .as_f64()
        .unwrap_or_else(|| panic!("summary.json `{path}` is not a number"));
    assert!(x.is_finite(), "summary.json `{path}` = {x}");
    x
}

#[test]
fn run_writes_a_complete_output_directory() {
    let tmp = TempDir::new().unwrap();
    let dir = tmp.path().join("sod_out");
    run_small_sod(tmp.path(), &dir);
    let names = names_in(&dir);

    // summary.json with the documented keys.
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap())
            .expect("summary.json is JSON");
    assert_eq!(get(&summary, "scenario").as_str(), Some("sod"));
    assert_eq!(get(&summary, "status").as_str(), Some("completed"));
    let steps = get(&summary, "steps")
        .as_u64()
        .expect("steps is an integer");
    assert!(steps > 0, "the run took no step");
    assert!((number(&summary, "t_end") - 0.02).abs() < 1e-12);
    assert!(number(&summary, "wall_seconds") >= 0.0);
    let particles = get(&summary, "particles").as_u64().expect("particles");
    assert!(particles > 0);
    get(&summary, "cells").as_u64().expect("cells");
    assert!(number(&summary, "particle_steps_per_second") > 0.0);
    for k in [
        "conservation.mass_rel",
        "conservation.energy_rel",
        "conservation.momentum_abs",
        "health.min_density",
        "health.min_pressure",
        "errors.density_l1",
    ] {
        number(&summary, k);
    }
    get(&summary, "health.floors_used")
        .as_u64()
        .expect("floors_used is an integer");
    assert!(number(&summary, "health.min_density") > 0.0);
    assert!(number(&summary, "health.min_pressure") > 0.0);
    let overrides: Vec<&str> = get(&summary, "overrides")
        .as_array()
        .expect("overrides is an array")
        .iter()
        .map(|o| o.as_str().expect("override is a string"))
        .collect();
    assert!(
        overrides.contains(&"grid.nx=32"),
        "overrides: {overrides:?}"
    );

    // history.csv: header plus one row per step.
    let history = fs::read_to_string(dir.join("history.csv")).unwrap();
    let mut lines = history.lines();
    let header = lines.next().expect("history.csv has a header");
    assert!(header.starts_with("step,time,dt"), "header: {header}");
    let columns = header.split(',').count();
    let rows: Vec<&str> = lines.filter(|l| !l.is_empty()).collect();
    assert_eq!(
        rows.len() as u64,
        steps,
        "history.csv should have one data row per step"
    );
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r.split(',').count(), columns, "row {k}: {r}");
        let step: u64 = r.split(',').next().unwrap().parse().expect("step column");
        assert_eq!(step, k as u64 + 1, "row {k} step number");
    }

    // VTK series and snapshots.
    for pvd in ["fields.pvd", "particles.pvd"] {
        let text = fs::read_to_string(dir.join(pvd)).unwrap_or_else(|_| panic!("{pvd}"));
        assert!(text.contains("<VTKFile"), "{pvd}: {text}");
        // Every file the collection names exists.
        for piece in text.split("file=\"").skip(1) {
            let name = piece.split('"').next().unwrap();
            assert!(dir.join(name).is_file(), "{pvd} names missing file {name}");
        }
    }
    let with = |prefix: &str, suffix: &str| -> Vec<&String> {
        names
            .iter()
            .filter(|n| n.starts_with(prefix) && n.ends_with(suffix))
            .collect()
    };
    let vti = with("fields_", ".vti");
    let vtp = with("particles_", ".vtp");
    let png = with("density_", ".png");
    assert!(!vti.is_empty(), "no fields_*.vti in {names:?}");
    assert!(!vtp.is_empty(), "no particles_*.vtp in {names:?}");
    assert!(!png.is_empty(), "no density_*.png in {names:?}");
    for f in vti.iter().chain(&vtp) {
        let text = fs::read_to_string(dir.join(f)).unwrap();
        assert!(
            text.starts_with("<?xml") && text.contains("<VTKFile"),
            "{f} is not VTK XML"
        );
        assert!(text.trim_end().ends_with("</VTKFile>"), "{f} is truncated");
    }
    for f in &png {
        let bytes = fs::read(dir.join(f)).unwrap();
        assert!(bytes.starts_with(PNG_SIGNATURE), "{f} is not a PNG");
    }

    // No temporary leftovers.
    let leftovers: Vec<&String> = names
        .iter()
        .filter(|n| n.starts_with('.') || n.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    assert!(
        !tmp.path().join("runs").exists(),
        "--out was given: no default runs/ directory"
    );
}

#[test]
fn set_override_is_recorded_and_takes_effect() {
    let tmp = TempDir::new().unwrap();
    let dir = tmp.path().join("out");
    run_small_sod(tmp.path(), &dir);
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let ny = {
        let scn: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(sod_path()).unwrap()).unwrap();
        scn["grid"]["ny"].as_u64().expect("sod grid.ny")
    };
    assert_eq!(ny, 4, "sod.json is a 4-cell strip in y");
    assert_eq!(get(&summary, "cells").as_u64(), Some(32 * 4));
    let overrides = get(&summary, "overrides").as_array().unwrap();
    assert!(overrides.iter().any(|o| o == "grid.nx=32"));
    assert!(overrides.iter().any(|o| o == "time.t_end=0.02"));
    assert!((number(&summary, "t_end") - 0.02).abs() < 1e-12);
    assert!((number(&summary, "time") - 0.02).abs() < 1e-9);
    // The check subcommand reports the overridden grid too.
    let (stdout, _) = assert_ok(
        &flipmhd(
            tmp.path(),
            &["check", sod_path().to_str().unwrap(), "--set", "grid.nx=32"],
        ),
        "check --set grid.nx=32",
    );
    assert!(stdout.contains("32 × 4 cells"), "check stdout: {stdout}");
}

#[test]
fn run_reports_throughput_without_progress_bar_noise() {
    let tmp = TempDir::new().unwrap();
    let dir = tmp.path().join("out");
    let (stdout, stderr) = run_small_sod(tmp.path(), &dir);
    assert!(
        stdout.contains("particle-steps/s"),
        "stdout should report particle-steps/s:\n{stdout}"
    );
    assert!(
        stdout.contains(dir.to_str().unwrap()),
        "stdout should say where the outputs are:\n{stdout}"
    );
    for (what, s) in [("stdout", &stdout), ("stderr", &stderr)] {
        assert!(
            !s.contains('\r'),
            "{what} has a carriage return (progress bar) though it is not a terminal: {s:?}"
        );
        assert!(
            !s.contains("\x1b["),
            "{what} has ANSI escape sequences though it is not a terminal: {s:?}"
        );
    }
}

#[test]
fn no_snapshots_writes_only_summary_and_history() {
    let tmp = TempDir::new().unwrap();
    let dir = tmp.path().join("out");
    let sod = sod_path();
    let out = flipmhd(
        tmp.path(),
        &[
            "run",
            sod.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
            "--threads",
            "1",
            "--set",
            "grid.nx=16",
            "--set",
            "time.t_end=0.01",
            "--no-snapshots",
        ],
    );
    assert_ok(&out, "run --no-snapshots");
    assert_eq!(
        names_in(&dir),
        vec!["history.csv".to_string(), "summary.json".to_string()]
    );
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(get(&summary, "threads").as_u64(), Some(1));
}

/// `compare` runs every variant, prints the table and writes it three ways;
/// the uncleaned baseline's `∇·B` stands out in it.
#[test]
fn compare_writes_a_table_of_every_variant() {
    let tmp = TempDir::new().unwrap();
    let scn = repo().join("scenarios").join("orszag_tang.json");
    let out_dir = tmp.path().join("cmp");
    let out = flipmhd(
        tmp.path(),
        &[
            "compare",
            scn.to_str().unwrap(),
            "--vary",
            "magnetic=vector_potential_moving_grid,uncleaned",
            "--set",
            "grid.nx=16",
            "--set",
            "grid.ny=16",
            "--set",
            "time.t_end=0.1",
            "--out",
            out_dir.to_str().unwrap(),
        ],
    );
    let (stdout, _) = assert_ok(&out, "compare");
    assert!(
        stdout.contains("| magnetic=uncleaned | completed |"),
        "{stdout}"
    );
    for f in ["comparison.md", "comparison.csv", "comparison.json"] {
        assert!(out_dir.join(f).is_file(), "{f} missing");
    }
    let rows: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out_dir.join("comparison.json")).unwrap())
            .unwrap();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 2);
    let div = |r: &serde_json::Value| r["div_b_max_rel"].as_f64().unwrap();
    assert!(div(&rows[0]) < 1e-12 && div(&rows[1]) > 1e-6, "{rows:?}");
    let csv = fs::read_to_string(out_dir.join("comparison.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    // Each run keeps its own outputs beside the table.
    assert!(out_dir
        .join("magnetic_uncleaned")
        .join("summary.json")
        .is_file());
}

/// A bad `--vary` is refused before anything runs.
#[test]
fn compare_refuses_a_bad_variation() {
    let tmp = TempDir::new().unwrap();
    let scn = repo().join("scenarios").join("orszag_tang.json");
    let out_dir = tmp.path().join("cmp");
    for bad in ["magnetic", "magnetic=no_such_strategy", "grid.nx=16,,32"] {
        let out = flipmhd(
            tmp.path(),
            &[
                "compare",
                scn.to_str().unwrap(),
                "--vary",
                bad,
                "--out",
                out_dir.to_str().unwrap(),
            ],
        );
        assert!(!out.status.success(), "{bad}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.contains("error:") && !stderr.contains("panicked"),
            "{bad}: {stderr}"
        );
        assert!(!out_dir.exists(), "{bad}: output written");
    }
}

/// A directory that already holds a run is refused, and nothing in it
/// changes; with `--overwrite` the earlier run's files are replaced (no
/// stale snapshot of the longer earlier run is left) and other files are
/// kept.
#[test]
fn an_earlier_run_is_refused_unless_overwritten() {
    let tmp = TempDir::new().unwrap();
    let dir = tmp.path().join("sod_out");
    let run = |every: &str, extra: &[&str]| {
        let every = format!("output.every={every}");
        let mut args = vec!["--set", every.as_str()];
        args.extend_from_slice(extra);
        run_sod(tmp.path(), &dir, &args)
    };
    let vti = || {
        names_in(&dir)
            .into_iter()
            .filter(|n| n.starts_with("fields_") && n.ends_with(".vti"))
            .count()
    };
    assert_ok(&run("0.005", &[]), "first run");
    assert_eq!(vti(), 5, "snapshots at t = 0, 0.005, 0.01, 0.015, 0.02");
    fs::write(dir.join("notes.txt"), "mine").unwrap();
    // A user picture named like a snapshot, but of no picture field.
    fs::write(dir.join("figure_0001.png"), "mine").unwrap();
    let before = fs::read(dir.join("summary.json")).unwrap();
    let names_before = names_in(&dir);

    let refused = run("0.01", &[]);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        !refused.status.success(),
        "a second run into the same directory was accepted"
    );
    assert!(
        stderr.contains("already holds a run") && stderr.contains("--overwrite"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(fs::read(dir.join("summary.json")).unwrap(), before);
    assert_eq!(
        names_in(&dir),
        names_before,
        "the refused run changed the directory"
    );

    assert_ok(&run("0.01", &["--overwrite"]), "run with --overwrite");
    assert_eq!(
        vti(),
        3,
        "only the new run's snapshots: {:?}",
        names_in(&dir)
    );
    assert_eq!(fs::read_to_string(dir.join("notes.txt")).unwrap(), "mine");
    assert_eq!(
        fs::read_to_string(dir.join("figure_0001.png")).unwrap(),
        "mine"
    );
}

/// SIGINT or SIGTERM stops a run at the next step boundary: the summary
/// says `interrupted` (with the steps and time reached), the history holds
/// every step done, the state reached is written as the last snapshot, and
/// the exit code is 128 + the signal (130, 143).
#[cfg(unix)]
#[test]
fn a_signal_stops_a_run_with_its_outputs_written() {
    use std::time::{Duration, Instant};
    let scn = repo().join("scenarios").join("orszag_tang.json");
    for (signal, code) in [("INT", 130), ("TERM", 143)] {
        let tmp = TempDir::new().unwrap();
        let dir = tmp.path().join("ot");
        // 128² to t = 0.5 takes about 8 s (its `wall_seconds` run to the
        // end, 2026-12-15): long enough to be interrupted.
        let mut child = Command::new(env!("CARGO_BIN_EXE_flipmhd"))
            .current_dir(tmp.path())
            .args([
                "run",
                scn.to_str().unwrap(),
                "--out",
                dir.to_str().unwrap(),
                "--set",
                "grid.nx=128",
                "--set",
                "grid.ny=128",
                "--set",
                "output.every=0",
                "--set",
                "output.pictures=[\"density\"]",
            ])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // Wait for the first snapshot (t = 0): the run has started, and its
        // signal handlers are in place.
        let start = Instant::now();
        while !dir.join("fields_0000.vti").exists() {
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "the run never started"
            );
            assert!(
                child.try_wait().unwrap().is_none(),
                "the run ended before the signal"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        std::thread::sleep(Duration::from_millis(500));
        common::send_signal(&child, signal);
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(code), "SIG{signal}: {stderr}");
        assert!(
            stderr.contains(&format!("interrupted by SIG{signal}")),
            "{stderr}"
        );
        let summary: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
        assert_eq!(summary["status"], "interrupted", "SIG{signal}");
        let steps = summary["steps"].as_u64().unwrap();
        let time = summary["time"].as_f64().unwrap();
        // Usually some steps in; on a loaded machine the signal can come
        // before the first (the handlers are in place before the first file
        // is written, so it is never lost): either way a state before t_end.
        assert!(
            time < 0.5 && (steps == 0) == (time == 0.0),
            "{steps} steps, t = {time}"
        );
        let history = fs::read_to_string(dir.join("history.csv")).unwrap();
        assert_eq!(history.lines().count() as u64, steps + 1, "a row per step");
        // The state reached is written: a snapshot of its own after some
        // steps; before the first step it is the initial snapshot, and no
        // second copy is made.
        let last = if steps == 0 { "0000" } else { "0001" };
        assert!(
            dir.join(format!("fields_{last}.vti")).is_file(),
            "the state reached is written ({steps} steps)"
        );
        assert!(dir.join(format!("density_{last}.png")).is_file());
        if steps == 0 {
            assert!(
                !dir.join("fields_0001.vti").exists(),
                "no copy of the initial state"
            );
        }
        let names = names_in(&dir);
        assert!(!names.iter().any(|n| n.ends_with(".tmp")), "{names:?}");
    }
}
