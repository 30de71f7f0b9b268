//! Contract: `flipmhd study` runs every variant × rung of a study, writes
//! results.csv / results.json / report.md / two PNG plots per case, fits the
//! convergence order a known problem has, resumes an interrupted study from
//! the runs that finished (and gives the same rows as an uninterrupted one),
//! reruns a run whose scenario changed, and refuses bad study files before
//! any run starts. Every shipped study plans (all its runs build) at both
//! ladders.

mod common;
use common::{flipmhd, repo};

use flipmhd::study::{study, StudyOptions, StudyResults, StudyRow};
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tempfile::TempDir;

const PNG_SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";

/// A study of the linear fast wave: two magnetic strategies, `ladder` cells
/// along x, written into `dir`.
fn wave_study(dir: &Path, ladder: &[usize], extra_case: &str) -> PathBuf {
    let wave = repo().join("scenarios").join("linear_wave.json");
    let text = format!(
        r#"{{
  "name": "tiny",
  "description": "Two strategies on the linear fast wave.",
  "variants": [
    {{"name": "moving grid", "set": {{"magnetic": {{"type": "vector_potential_moving_grid"}}}}}},
    {{"name": "projection", "set": {{"magnetic": {{"type": "projection_poisson"}}}}}}
  ],
  "cases": [
    {{"scenario": {wave:?}, "ladders": {{"default": {ladder:?}}}{extra_case}}}
  ]
}}"#
    );
    let path = dir.join("tiny.json");
    fs::write(&path, text).unwrap();
    path
}

fn options(out: &Path) -> StudyOptions {
    StudyOptions {
        out_dir: out.to_path_buf(),
        ladder: "default".into(),
        jobs: 1,
        threads: Some(2),
        command: "flipmhd study tiny.json".into(),
        progress: false,
    }
}

/// The rows without their timings (which differ between runs).
fn physics(rows: &[StudyRow]) -> Vec<StudyRow> {
    rows.iter()
        .map(|r| StudyRow {
            wall_seconds: 0.0,
            step_seconds: 0.0,
            particle_steps_per_second: 0.0,
            cell_steps_per_second: 0.0,
            threads: 0,
            concurrent_runs: 0,
            ..r.clone()
        })
        .collect()
}

fn read_results(dir: &Path) -> StudyResults {
    let text = fs::read_to_string(dir.join("results.json")).expect("results.json");
    serde_json::from_str(&text).expect("results.json parses")
}

/// Killed after its first run finished, the study resumes from it, and the
/// resumed results equal an uninterrupted study's. The files are complete
/// and the fitted order of the linear wave is second order.
#[test]
fn tiny_study_writes_its_files_fits_the_order_and_resumes() {
    let tmp = TempDir::new().unwrap();
    // 32x16 and 128x64: the second rung runs about 2.5 s, long enough to be
    // interrupted in (its `wall_seconds` in this study, 2026-12-14).
    let file = wave_study(tmp.path(), &[32, 128], "");
    let out = tmp.path().join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_flipmhd"))
        .current_dir(tmp.path())
        .args([
            "study",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start flipmhd study");
    let first = out.join("runs/linear_wave/moving_grid/32x16/result.json");
    let start = Instant::now();
    while !first.exists() {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the first run never finished"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the study ended before its first run was kept"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().expect("interrupt the study");
    child.wait().unwrap();
    assert!(
        !out.join("results.json").exists(),
        "the study completed before it could be interrupted"
    );
    let kept = fs::read(&first).unwrap();

    // Resume.
    let resumed = flipmhd(
        tmp.path(),
        &[
            "study",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    let stdout = String::from_utf8_lossy(&resumed.stdout);
    let stderr = String::from_utf8_lossy(&resumed.stderr);
    assert!(resumed.status.success(), "resume failed:\n{stderr}");
    let reused: usize = stdout
        .split(" reused")
        .next()
        .and_then(|s| s.rsplit(", ").next())
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or_else(|| panic!("no reuse count in {stdout}"));
    // One run at a time: exactly the first one had finished.
    assert_eq!(
        reused, 1,
        "should reuse the finished run and rerun the rest: {stdout}"
    );
    assert_eq!(
        fs::read(&first).unwrap(),
        kept,
        "a reused run was rewritten"
    );

    // The files.
    let results = read_results(&out);
    assert_eq!(results.rows.len(), 4);
    assert!(results.rows.iter().all(|r| r.status == "completed"));
    let csv = fs::read_to_string(out.join("results.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5, "header and four rows:\n{csv}");
    let header = csv.lines().next().unwrap();
    for col in [
        "rms_l1",
        "energy_rel",
        "div_b_max_rel",
        "steps",
        "wall_seconds",
        "particle_steps_per_second",
    ] {
        assert!(header.split(',').any(|c| c == col), "no {col} in {header}");
    }
    let report = fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("flipmhd study"), "command at the top");
    assert!(report.contains("### Convergence"));
    assert!(report.contains("### Fastest to each target error"));
    assert!(report.contains("### linear_wave: moving grid"));
    for png in [
        "linear_wave_error_vs_wall.png",
        "linear_wave_error_vs_resolution.png",
    ] {
        let bytes = fs::read(out.join(png)).unwrap_or_else(|e| panic!("{png}: {e}"));
        assert!(
            bytes.starts_with(PNG_SIGNATURE) && bytes.len() > 5_000,
            "{png}"
        );
        assert!(report.contains(png), "report shows {png}");
    }

    // The fitted order: the scheme is second order in space; 1.90 (moving
    // grid) and 1.83 (projection) between 32x16 and 64x32 (this study with
    // the ladder [32, 64], 2026-12-14), and the error of a first-order
    // method would halve per doubling (order 1).
    // Between 32 and 128 cells the band [1.6, 2.4] separates the two.
    for v in ["moving grid", "projection"] {
        let rows: Vec<&StudyRow> = results.rows.iter().filter(|r| r.variant == v).collect();
        let c = flipmhd::study::convergence(&rows);
        let order = c.order.expect("an order");
        assert!((1.6..=2.4).contains(&order), "{v}: order {order}");
        assert!(c.wall_slope.is_some_and(|s| s < 0.0), "{v}: {c:?}");
    }

    // Resumed = uninterrupted, bit for bit.
    let fresh = tmp.path().join("fresh");
    let outcome = study(&file, &options(&fresh)).expect("fresh study");
    assert_eq!(outcome.reused, 0);
    let run_dir_free = |rows: &[StudyRow]| physics(rows);
    assert_eq!(
        run_dir_free(&outcome.results.rows),
        run_dir_free(&results.rows)
    );
}

/// A run whose effective scenario changed is run again; an unchanged study
/// reuses everything.
#[test]
fn changed_scenarios_are_rerun_and_unchanged_ones_reused() {
    let tmp = TempDir::new().unwrap();
    let out = tmp.path().join("out");
    let file = wave_study(tmp.path(), &[8, 16], "");
    let a = study(&file, &options(&out)).unwrap();
    assert_eq!((a.ran, a.reused), (4, 0));
    let b = study(&file, &options(&out)).unwrap();
    assert_eq!((b.ran, b.reused), (0, 4));
    assert_eq!(physics(&a.results.rows), physics(&b.results.rows));
    let file = wave_study(tmp.path(), &[8, 16], r#", "set": {"time.cfl": 0.3}"#);
    let c = study(&file, &options(&out)).unwrap();
    assert_eq!((c.ran, c.reused), (4, 0));
    assert_ne!(physics(&a.results.rows), physics(&c.results.rows));
    // Two runs at a time, one thread each: the same rows, in plan order.
    let mut opts = options(&tmp.path().join("parallel"));
    opts.jobs = 2;
    opts.threads = Some(1);
    let d = study(&file, &opts).unwrap();
    assert_eq!((d.ran, d.reused), (4, 0));
    assert_eq!(physics(&c.results.rows), physics(&d.results.rows));
}

/// Rungs may be listed in any order (fits and "finest" follow the
/// resolution); renaming the measure or a variant reuses the runs and the
/// rows follow the study as it is now.
#[test]
fn ladder_order_and_renames() {
    let tmp = TempDir::new().unwrap();
    let out = tmp.path().join("out");
    let file = wave_study(tmp.path(), &[32, 16], "");
    let a = study(&file, &options(&out)).unwrap();
    let mg: Vec<&StudyRow> = a
        .results
        .rows
        .iter()
        .filter(|r| r.variant == "moving grid")
        .collect();
    assert_eq!(mg[0].resolution, 32, "rows keep the ladder's order");
    // Error 3.2e-6 at 16x8 and 1.0e-6 at 32x16 (order 1.65, this study's
    // rows, 2026-12-15): a positive order, which a fit in ladder order would
    // make negative.
    let c = flipmhd::study::convergence(&mg);
    assert!(c.order.is_some_and(|o| o > 1.0), "{c:?}");
    let report = fs::read_to_string(out.join("report.md")).unwrap();
    let finest = format!("{:.3e}", mg[0].error.unwrap());
    assert!(
        report
            .lines()
            .any(|l| l.starts_with("| moving grid |") && l.contains(&finest)),
        "finest error is the 32x16 one ({finest}):\n{report}"
    );
    // Name another measure: the runs are reused, the rows say the new one.
    let file = wave_study(tmp.path(), &[32, 16], r#", "error": "rms_l1_rel""#);
    let b = study(&file, &options(&out)).unwrap();
    assert_eq!((b.ran, b.reused), (0, 4));
    for r in &b.results.rows {
        assert_eq!(r.error_measure.as_deref(), Some("rms_l1_rel"));
        assert_eq!(r.error, Some(r.errors["rms_l1_rel"].abs()));
    }
}

/// A study whose every run fails completes: each run is a `failed` row
/// (no error, no conservation figures), and the report says there is
/// nothing to fit.
#[test]
fn failing_runs_are_rows_not_the_end() {
    let tmp = TempDir::new().unwrap();
    let out = tmp.path().join("out");
    let file = wave_study(tmp.path(), &[8, 16], r#", "set": {"time.max_steps": 3}"#);
    let o = study(&file, &options(&out)).expect("the study completes");
    assert_eq!(o.results.rows.len(), 4);
    for r in &o.results.rows {
        assert_eq!(r.status, "failed");
        assert!(
            r.failure
                .as_deref()
                .is_some_and(|f| f.contains("max_steps")),
            "{r:?}"
        );
        assert!(r.error.is_none() && r.energy_rel.is_none(), "{r:?}");
    }
    let report = fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("nothing to plot or fit"), "{report}");
    assert!(!out.join("linear_wave_error_vs_wall.png").exists());
}

/// Bad study files are refused with the problem named, before anything is
/// written.
#[test]
fn bad_studies_are_refused_before_any_run() {
    let tmp = TempDir::new().unwrap();
    let wave = repo().join("scenarios").join("linear_wave.json");
    let case = format!(r#"{{"scenario": {wave:?}, "ladders": {{"default": [8]}}}}"#);
    let v = r#"{"name": "a", "set": {}}"#;
    let cases: Vec<(&str, String, &str)> = vec![
        ("malformed", "{\"name\": ".into(), "tiny.json:1"),
        (
            "unknown field",
            format!(r#"{{"name": "s", "variant": [], "cases": [{case}]}}"#),
            "unknown field `variant`",
        ),
        (
            "no variants",
            format!(r#"{{"name": "s", "variants": [], "cases": [{case}]}}"#),
            "`variants` is empty",
        ),
        (
            "duplicate variants",
            format!(r#"{{"name": "s", "variants": [{v}, {v}], "cases": [{case}]}}"#),
            "names `a` twice",
        ),
        (
            "missing scenario",
            format!(
                r#"{{"name": "s", "variants": [{v}], "cases": [{{"scenario": "nowhere.json", "ladders": {{"default": [8]}}}}]}}"#
            ),
            "nowhere.json",
        ),
        (
            "bad variant value",
            format!(
                r#"{{"name": "s", "variants": [{{"name": "cubic+", "set": {{"kernel.order": 7}}}}], "cases": [{case}]}}"#
            ),
            "variant `cubic+`",
        ),
        (
            "zero cells",
            format!(
                r#"{{"name": "s", "variants": [{v}], "cases": [{{"scenario": {wave:?}, "ladders": {{"default": [0]}}}}]}}"#
            ),
            "rung of 0 cells",
        ),
        (
            "fractional rung",
            format!(
                r#"{{"name": "s", "variants": [{v}], "cases": [{{"scenario": {wave:?}, "ladders": {{"default": [8.5]}}}}]}}"#
            ),
            "a rung is a number of cells along x",
        ),
        (
            "repeated rung",
            format!(
                r#"{{"name": "s", "variants": [{v}], "cases": [{{"scenario": {wave:?}, "ladders": {{"default": [8, 8]}}}}]}}"#
            ),
            "list each rung of a ladder once",
        ),
        (
            "unknown case variant",
            format!(
                r#"{{"name": "s", "variants": [{v}], "cases": [{{"scenario": {wave:?}, "ladders": {{"default": [8]}}, "variants": ["b"]}}]}}"#
            ),
            "names `b`, which is not a variant",
        ),
    ];
    for (what, text, expect) in cases {
        let file = tmp.path().join("tiny.json");
        fs::write(&file, &text).unwrap();
        let out = tmp.path().join(format!("out_{}", what.replace(' ', "_")));
        let o = flipmhd(
            tmp.path(),
            &[
                "study",
                file.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
        );
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{what}: accepted");
        assert!(!stderr.contains("panicked"), "{what}: {stderr}");
        assert!(
            stderr.contains(expect),
            "{what}: expected `{expect}` in\n{stderr}"
        );
        assert!(
            stderr.contains("fix") || what == "malformed",
            "{what}: no fix in\n{stderr}"
        );
        assert!(!out.exists(), "{what}: wrote {}", out.display());
    }
    // An unknown ladder.
    let file = wave_study(tmp.path(), &[8], "");
    let o = flipmhd(
        tmp.path(),
        &["study", file.to_str().unwrap(), "--ladder", "huge"],
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && stderr.contains("no ladder `huge`") && stderr.contains("default"),
        "{stderr}"
    );
}

/// Every shipped study plans at both its ladders: the files parse and every
/// run's scenario and plugins build.
#[test]
fn shipped_studies_plan() {
    let dir = repo().join("scenarios").join("studies");
    let mut files: Vec<PathBuf> = fs::read_dir(&dir)
        .expect("scenarios/studies/")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    let names: Vec<String> = files
        .iter()
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    for want in [
        "divergence_control",
        "volume_evolution",
        "kernel_order",
        "particles_per_cell",
        "shock_accuracy",
    ] {
        assert!(
            names.iter().any(|n| n == want),
            "{want} not shipped: {names:?}"
        );
    }
    let tmp = TempDir::new().unwrap();
    for f in &files {
        for ladder in ["default", "full"] {
            let o = flipmhd(
                tmp.path(),
                &["study", f.to_str().unwrap(), "--ladder", ladder, "--plan"],
            );
            let stdout = String::from_utf8_lossy(&o.stdout);
            let stderr = String::from_utf8_lossy(&o.stderr);
            assert!(o.status.success(), "{} {ladder}: {stderr}", f.display());
            assert!(stdout.contains(" runs"), "{stdout}");
        }
    }
    assert!(
        fs::read_dir(tmp.path()).unwrap().next().is_none(),
        "--plan wrote files"
    );
}
