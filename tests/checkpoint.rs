//! Checkpoints and resume: a run stopped (by `--stop-after`, SIGINT or
//! SIGKILL) and resumed from its checkpoint ends with the outputs of an
//! uninterrupted run, bit for bit (wall times aside), for every stateful
//! plugin; a damaged, foreign or mismatched checkpoint is refused with the
//! problem named and nothing changed.

mod common;

use common::{flipmhd, scenario_path};
use flipmhd::checkpoint::Checkpoint;
use std::collections::BTreeMap;
use std::fs;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};
use tempfile::TempDir;

/// Every file a run wrote, by name, except the checkpoint (whose header
/// says when and why it was written).
fn outputs(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap() != "checkpoint.flipmhd")
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                fs::read(&p).unwrap(),
            )
        })
        .collect()
}

/// The history without its wall-clock column.
fn history_without_wall(text: &[u8]) -> Vec<String> {
    let text = String::from_utf8(text.to_vec()).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let wall = header.iter().position(|h| *h == "wall_seconds").unwrap();
    text.lines()
        .map(|l| {
            let mut cols: Vec<&str> = l.split(',').collect();
            cols.remove(wall);
            cols.join(",")
        })
        .collect()
}

/// The summary without what measures the machine (wall times, rates, the
/// thread count of the last leg) or records the interruption itself.
fn summary_without_timing(text: &[u8]) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_slice(text).unwrap();
    let m = v.as_object_mut().unwrap();
    for k in common::TIMING_KEYS
        .iter()
        .chain(&["checkpoint", "resumed_from"])
    {
        m.remove(*k);
    }
    v
}

/// Asserts that two run directories hold the same outputs: the same files,
/// byte for byte, except the history's wall-clock column and the summary's
/// timings.
fn assert_same_outputs(a: &Path, b: &Path, what: &str) {
    let (oa, ob) = (outputs(a), outputs(b));
    assert_eq!(
        oa.keys().collect::<Vec<_>>(),
        ob.keys().collect::<Vec<_>>(),
        "{what}: the same files"
    );
    for (name, bytes) in &oa {
        let other = &ob[name];
        match name.as_str() {
            "history.csv" => assert_eq!(
                history_without_wall(bytes),
                history_without_wall(other),
                "{what}: history.csv"
            ),
            "summary.json" => {
                let (sa, sb) = (summary_without_timing(bytes), summary_without_timing(other));
                assert_eq!(sa["status"], "completed", "{what}");
                assert_eq!(sa, sb, "{what}: summary.json");
            }
            _ => assert!(bytes == other, "{what}: {name} differs"),
        }
    }
}

fn ok(out: &Output, what: &str) {
    assert!(
        out.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// The arguments of `flipmhd run` for `scenario` with `sets` into `dir`,
/// then `extra`.
fn run_args(scenario: &str, sets: &[&str], dir: &Path, extra: &[&str]) -> Vec<String> {
    let mut args = vec![
        "run".to_string(),
        scenario_path(scenario).display().to_string(),
        "--out".into(),
        dir.display().to_string(),
    ];
    for s in sets {
        args.extend(["--set".to_string(), s.to_string()]);
    }
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

/// Runs `scenario` with `sets` into `dir` with extra arguments.
fn run(cwd: &Path, scenario: &str, sets: &[&str], dir: &Path, extra: &[&str]) -> Output {
    let args = run_args(scenario, sets, dir, extra);
    flipmhd(cwd, &args.iter().map(String::as_str).collect::<Vec<_>>())
}

/// Each case exercises a stateful component: the moving grid's markers and
/// counters, the deformation gradient's columns, the projection's Poisson
/// warm start (conjugate gradients) with outflow removing particles, the
/// particle potential's columns, the Kelvin–Helmholtz amplitude series and
/// the drift's peak noise.
#[test]
fn a_stopped_and_resumed_run_matches_an_uninterrupted_one_bit_for_bit() {
    let cases: [(&str, &[&str], u64, &[&str]); 7] = [
        (
            "field_loop.json",
            &[
                "grid.nx=32",
                "grid.ny=16",
                "time.t_end=0.5",
                "output.every=0.125",
            ],
            12,
            &[],
        ),
        (
            "brio_wu.json",
            &[
                "grid.nx=64",
                "domain.y=[0,0.0625]",
                "time.t_end=0.05",
                "output.every=0.02",
                "magnetic={\"type\":\"projection_poisson\"}",
            ],
            9,
            // Thread count does not change a bit of the result.
            &["--threads", "1"],
        ),
        (
            "linear_wave.json",
            &[
                "grid.nx=32",
                "grid.ny=16",
                "time.t_end=0.2",
                "magnetic.type=particle_vector_potential",
            ],
            8,
            &[],
        ),
        (
            "kelvin_helmholtz.json",
            &[
                "grid.nx=32",
                "grid.ny=32",
                "time.t_end=0.3",
                "problem.fit_window=[0,0.3]",
                "output.every=0.1",
            ],
            11,
            &[],
        ),
        (
            "orszag_tang.json",
            &[
                "grid.nx=32",
                "grid.ny=32",
                "time.t_end=0.1",
                "output.every=0.05",
                "particles.affine=true",
            ],
            9,
            &[],
        ),
        (
            "uniform_drift.json",
            &[
                "grid.nx=16",
                "grid.ny=16",
                "time.t_end=0.4",
                "volume.type=trace_only",
            ],
            7,
            &[],
        ),
        (
            "einfeldt.json",
            &[
                "grid.nx=128",
                "time.t_end=0.03",
                "output.every=0.01",
                "particles.split={\"min_per_cell\":3}",
                "particles.merge={\"max_per_cell\":6}",
            ],
            17,
            &[],
        ),
    ];
    for (scenario, sets, stop, resume_args) in cases {
        let tmp = TempDir::new().unwrap();
        let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
        ok(
            &run(tmp.path(), scenario, sets, &a, &["--checkpoint-every", "5"]),
            scenario,
        );
        let stop_arg = format!("steps={stop}");
        let out = run(
            tmp.path(),
            scenario,
            sets,
            &b,
            &["--checkpoint-every", "5", "--stop-after", &stop_arg],
        );
        assert_eq!(
            out.status.code(),
            Some(75),
            "{scenario}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains("flipmhd resume"), "{stderr}");
        let s = summary(&b);
        assert_eq!(s["status"], "stopped", "{scenario}");
        assert_eq!(s["steps"], stop, "{scenario}");
        assert_eq!(s["checkpoint"]["step"], stop, "{scenario}");
        let splits = sets.iter().any(|s| s.starts_with("particles.split"));
        assert_eq!(
            s["health"]["particles_split"].is_u64(),
            splits,
            "{scenario}"
        );
        if let Some(at_stop) = s["health"]["particles_split"].as_u64() {
            let total = summary(&a)["health"]["particles_split"].as_u64().unwrap();
            assert!(
                at_stop > 0 && total > at_stop,
                "{scenario}: {at_stop} splits by the stop, {total} in all"
            );
        }
        assert!(
            summary(&a)["steps"].as_u64().unwrap() > stop + 5,
            "{scenario}: the run goes on well past the stop"
        );
        // What a write killed half-way leaves: resuming removes it.
        fs::write(b.join(".checkpoint.flipmhd.4242.7.tmp"), "partial").unwrap();
        let ck = b.join("checkpoint.flipmhd");
        let mut args = vec!["resume", ck.to_str().unwrap()];
        args.extend(resume_args);
        ok(&flipmhd(tmp.path(), &args), scenario);
        let s = summary(&b);
        assert_eq!(s["resumed_from"][0]["step"], stop, "{scenario}");
        assert_same_outputs(&a, &b, scenario);
    }
}

/// The field loop at 64×32 to t = 1 (about 340 steps, a second or two run
/// to the end, 2026-12-15): long enough to be killed after its first
/// checkpoint.
const LONG: [&str; 4] = [
    "grid.nx=64",
    "grid.ny=32",
    "time.t_end=1.0",
    "output.every=0.25",
];

/// Starts the long run with a checkpoint every 3 steps and waits until its
/// first checkpoint is on disk.
fn start_and_wait_for_checkpoint(cwd: &Path, dir: &Path) -> std::process::Child {
    let args = run_args("field_loop.json", &LONG, dir, &["--checkpoint-every", "3"]);
    let mut child = Command::new(env!("CARGO_BIN_EXE_flipmhd"))
        .current_dir(cwd)
        .args(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !dir.join("checkpoint.flipmhd").exists() {
        assert!(start.elapsed() < Duration::from_secs(60), "no checkpoint");
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before its first checkpoint"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    child
}

/// SIGKILL leaves the last checkpoint and every finished file valid (all
/// writes are atomic); SIGINT writes a final checkpoint. Both resume to the
/// uninterrupted run's outputs.
#[cfg(unix)]
#[test]
fn killed_and_interrupted_runs_resume_to_the_same_outputs() {
    let tmp = TempDir::new().unwrap();
    let reference = tmp.path().join("reference");
    ok(
        &run(
            tmp.path(),
            "field_loop.json",
            &LONG,
            &reference,
            &["--checkpoint-every", "3"],
        ),
        "reference",
    );
    for signal in ["KILL", "INT"] {
        let dir = tmp.path().join(signal);
        let child = start_and_wait_for_checkpoint(tmp.path(), &dir);
        common::send_signal(&child, signal);
        let out = child.wait_with_output().unwrap();
        let s = summary(&dir);
        if signal == "KILL" {
            assert_eq!(out.status.code(), None, "killed by the signal");
            assert_eq!(s["status"], "running", "killed mid-run");
        } else {
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(130), "{stderr}");
            assert!(stderr.contains("flipmhd resume"), "{stderr}");
            assert_eq!(s["status"], "interrupted");
            assert_eq!(s["checkpoint"]["reason"], "SIGINT");
            assert_eq!(s["checkpoint"]["step"], s["steps"]);
        }
        let ck = Checkpoint::read(&dir.join("checkpoint.flipmhd")).expect("a valid checkpoint");
        assert!(ck.header.step >= 3 && ck.header.time < 1.0);
        ok(
            &flipmhd(tmp.path(), &["resume", dir.to_str().unwrap()]),
            signal,
        );
        assert_same_outputs(&reference, &dir, signal);
    }
}

/// Runs the short field loop to a stop at step 6 in `dir`, returning the
/// checkpoint's path.
fn stopped_run(cwd: &Path, dir: &Path) -> std::path::PathBuf {
    let out = run(
        cwd,
        "field_loop.json",
        &["grid.nx=32", "grid.ny=16", "time.t_end=0.2"],
        dir,
        &["--stop-after", "6"],
    );
    assert_eq!(out.status.code(), Some(75));
    dir.join("checkpoint.flipmhd")
}

/// Resumes and expects a refusal whose message holds every one of `words`,
/// with a fix, and with the directory's files unchanged.
fn refused(cwd: &Path, ck: &Path, extra: &[&str], words: &[&str]) {
    let dir = ck.parent().unwrap();
    let before = outputs(dir);
    let mut args = vec!["resume", ck.to_str().unwrap()];
    args.extend(extra);
    let out = flipmhd(cwd, &args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    for w in words {
        assert!(stderr.contains(w), "`{w}` not in: {stderr}");
    }
    assert!(stderr.contains("fix:"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(before == outputs(dir), "a refusal changes nothing");
}

#[test]
fn damaged_and_mismatched_checkpoints_are_refused() {
    let tmp = TempDir::new().unwrap();
    let cwd = tmp.path();
    let ck = stopped_run(cwd, &cwd.join("run"));
    let good = fs::read(&ck).unwrap();
    let damage = |bytes: &[u8]| {
        fs::write(&ck, bytes).unwrap();
    };

    // One flipped bit in the particles, and a file cut short.
    let mut flipped = good.clone();
    let k = good.len() / 2;
    flipped[k] ^= 0x04;
    damage(&flipped);
    refused(cwd, &ck, &[], &["is damaged", "checksum"]);
    damage(&good[..good.len() - 100]);
    refused(cwd, &ck, &[], &["is damaged"]);
    damage(b"{\"not\": \"a checkpoint\"}");
    refused(cwd, &ck, &[], &["is not a flipmhd checkpoint"]);
    let missing = cwd.join("run").join("nothing.flipmhd");
    refused(cwd, &missing, &[], &["cannot read checkpoint"]);

    // Another version, another build, a state that does not fit its scenario.
    let edit = |f: &dyn Fn(&mut Checkpoint)| {
        let mut c = Checkpoint::from_bytes(&good, "good").unwrap();
        f(&mut c);
        damage(&c.to_bytes());
    };
    edit(&|c| c.header.flipmhd_version = "0.0.1".into());
    refused(cwd, &ck, &[], &["written by flipmhd 0.0.1"]);
    edit(&|c| c.header.build = "0123456789abcdef".into());
    refused(
        cwd,
        &ck,
        &[],
        &["build 0123456789abcdef", "--allow-other-build"],
    );
    edit(&|c| c.header.scenario["grid"]["nx"] = 64.into());
    refused(
        cwd,
        &ck,
        &[],
        &["does not fit its own scenario", "section `grid`"],
    );
    edit(&|c| c.header.step += 1);
    refused(cwd, &ck, &[], &["the header says step 7"]);
    edit(&|c| {
        c.sections.remove("magnetic");
    });
    refused(cwd, &ck, &[], &["section `magnetic`", "is missing"]);
    edit(&|c| {
        let p = c.sections.get_mut("particles").unwrap();
        p.put_text("plugin_columns", "something_else");
    });
    refused(cwd, &ck, &[], &["section `particles`", "plugin_columns"]);

    // A checkpoint from another build resumes when asked to.
    edit(&|c| c.header.build = "0123456789abcdef".into());
    ok(
        &flipmhd(
            cwd,
            &["resume", ck.to_str().unwrap(), "--allow-other-build"],
        ),
        "other build",
    );
    assert_eq!(summary(&cwd.join("run"))["status"], "completed");

    // A completed run is not resumed unless --overwrite.
    damage(&good);
    refused(cwd, &ck, &[], &["completed", "--overwrite"]);
    ok(
        &flipmhd(cwd, &["resume", ck.to_str().unwrap(), "--overwrite"]),
        "overwrite",
    );

    // A directory holding another scenario's run.
    let other = cwd.join("other");
    let out = run(
        cwd,
        "sod.json",
        &["grid.nx=32", "time.t_end=0.01"],
        &other,
        &["--no-snapshots"],
    );
    ok(&out, "sod");
    fs::write(other.join("checkpoint.flipmhd"), &good).unwrap();
    refused(
        cwd,
        &other.join("checkpoint.flipmhd"),
        &[],
        &["holds a run of scenario `sod`", "field_loop"],
    );

    // Bad intervals are refused before anything runs.
    for (flag, bad) in [("--checkpoint-every", "0"), ("--stop-after", "hours=2")] {
        let fresh = cwd.join("fresh");
        let out = run(cwd, "sod.json", &[], &fresh, &[flag, bad]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        assert!(stderr.contains(flag) && stderr.contains("fix:"), "{stderr}");
        assert!(!fresh.exists(), "nothing written");
    }
}

/// `run` treats a checkpoint as a run's file: a directory holding one is
/// refused (the message says how to resume it), and `--overwrite` removes it.
#[test]
fn a_checkpointed_directory_is_refused_by_run() {
    let tmp = TempDir::new().unwrap();
    let dir = tmp.path().join("run");
    let ck = stopped_run(tmp.path(), &dir);
    let sets = ["grid.nx=32", "grid.ny=16", "time.t_end=0.2"];
    let out = run(tmp.path(), "field_loop.json", &sets, &dir, &[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("already holds a run"), "{stderr}");
    assert!(stderr.contains("flipmhd resume"), "{stderr}");
    ok(
        &run(tmp.path(), "field_loop.json", &sets, &dir, &["--overwrite"]),
        "overwrite",
    );
    assert!(!ck.exists(), "the old checkpoint is removed");
}
