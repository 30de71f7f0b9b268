//! Contract: every bad input to `flipmhd check` / `flipmhd run` fails with a non-zero exit code, a clear `error:` message on stderr that names the problem, no panic, and no output file (the `--out` directory is not even created).

mod common;
use common::flipmhd;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tempfile::TempDir;

/// Overrides that keep any run that would (wrongly) start tiny and fast.
const TINY: &[&str] = &[
    "--set",
    "grid.nx=16",
    "--set",
    "time.t_end=0.01",
    "--no-snapshots",
];

/// Only `--no-snapshots`: for files that are already tiny and whose error
/// position must not be disturbed by `--set`.
const NO_SNAPSHOTS: &[&str] = &["--no-snapshots"];

fn sod_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join("sod.json")
}

fn sod_text() -> String {
    fs::read_to_string(sod_path()).expect("read scenarios/sod.json")
}

fn sod_value() -> serde_json::Value {
    serde_json::from_str(&sod_text()).expect("scenarios/sod.json is valid JSON")
}

/// Asserts the common failure contract and returns stderr.
fn assert_fails(out: &Output, what: &str) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        !out.status.success(),
        "{what}: expected failure, got {:?}\nstdout:\n{stdout}\nstderr:\n{stderr}",
        out.status
    );
    assert!(
        out.status.code().is_some(),
        "{what}: killed by a signal (abort?) instead of exiting: {:?}\nstderr:\n{stderr}",
        out.status
    );
    assert!(
        !stderr.contains("panicked"),
        "{what}: the program panicked:\n{stderr}"
    );
    assert!(
        !stderr.contains("stack backtrace"),
        "{what}: the program printed a backtrace:\n{stderr}"
    );
    assert!(
        stderr.contains("error:"),
        "{what}: stderr has no `error:` line:\n{stderr}"
    );
    stderr
}

fn assert_mentions(stderr: &str, what: &str, words: &[&str]) {
    for w in words {
        assert!(
            stderr.contains(w),
            "{what}: stderr should mention `{w}`:\n{stderr}"
        );
    }
}

/// Names of all entries of `dir`, sorted.
fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(dir)
        .expect("read directory")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Asserts that a failed run left no output: ideally the directory does not
/// exist at all; if it does, it must be empty (no summary.json, no history,
/// no temporary file).
fn assert_no_output(out_dir: &Path, what: &str) {
    if out_dir.exists() {
        let left = entries(out_dir);
        assert!(
            left.is_empty(),
            "{what}: failed run left files in {}: {left:?}",
            out_dir.display()
        );
    }
    assert!(
        !out_dir.exists(),
        "{what}: failed run created the output directory {}",
        out_dir.display()
    );
}

/// Runs `check` and `run` on `scenario` with `extra` arguments; both must
/// fail with stderr mentioning every word of `words`. `run` also gets the
/// [`TINY`] overrides, placed before `extra` so the bad value wins. Returns
/// both stderrs.
fn check_and_run_fail(
    tmp: &TempDir,
    scenario: &Path,
    extra: &[&str],
    words: &[&str],
    what: &str,
) -> [String; 2] {
    check_and_run_fail_with(tmp, scenario, TINY, extra, words, what)
}

/// As [`check_and_run_fail`], with `run_first` given to `run` before `extra`.
fn check_and_run_fail_with(
    tmp: &TempDir,
    scenario: &Path,
    run_first: &[&str],
    extra: &[&str],
    words: &[&str],
    what: &str,
) -> [String; 2] {
    let scn = scenario.to_str().expect("UTF-8 path");
    let mut args = vec!["check", scn];
    args.extend_from_slice(extra);
    let check = flipmhd(tmp.path(), &args);
    let e1 = assert_fails(&check, &format!("check {what}"));
    assert_mentions(&e1, &format!("check {what}"), words);

    let out_dir = tmp.path().join("out");
    let out_str = out_dir.to_str().expect("UTF-8 path");
    let mut args = vec!["run", scn, "--out", out_str];
    args.extend_from_slice(run_first);
    args.extend_from_slice(extra);
    let run = flipmhd(tmp.path(), &args);
    let e2 = assert_fails(&run, &format!("run {what}"));
    assert_mentions(&e2, &format!("run {what}"), words);
    assert_no_output(&out_dir, &format!("run {what}"));
    assert!(
        !tmp.path().join("runs").exists(),
        "run {what}: a default runs/ directory was created"
    );
    [e1, e2]
}

fn write_scenario(tmp: &TempDir, name: &str, text: &str) -> PathBuf {
    let p = tmp.path().join(name);
    fs::write(&p, text).expect("write scenario");
    p
}

fn write_value(tmp: &TempDir, name: &str, v: &serde_json::Value) -> PathBuf {
    write_scenario(
        tmp,
        name,
        &serde_json::to_string_pretty(v).expect("serialise"),
    )
}

/// 1-based line number of the first line of `text` containing `needle`.
fn line_of(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| l.contains(needle))
        .unwrap_or_else(|| panic!("`{needle}` not found in the scenario"))
        + 1
}

/// `text` with the first line containing `needle` replaced by `new_line`.
fn replace_line(text: &str, needle: &str, new_line: &str) -> String {
    let k = line_of(text, needle) - 1;
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    lines[k] = new_line.to_string();
    lines.join("\n") + "\n"
}

// ------------------------------------------------------------ malformed JSON

#[test]
fn malformed_json_names_file_line_and_column() {
    let tmp = TempDir::new().unwrap();
    // A missing comma inside one line: `{"nx": 32 "ny": 4}`.
    let bad_line = r#"  "grid": {"nx": 32 "ny": 4},"#;
    let text = replace_line(&sod_text(), "\"grid\"", bad_line);
    let line = line_of(&text, "\"grid\"");
    let column = bad_line.find("\"ny\"").unwrap() + 1;
    let path = write_scenario(&tmp, "malformed.json", &text);
    let position = format!("malformed.json:{line}:{column}");
    let [check, _] = check_and_run_fail(&tmp, &path, &[], &[&position], "malformed JSON");
    assert!(
        check.contains("expected `,`"),
        "message should say a comma is expected:\n{check}"
    );
}

#[test]
fn malformed_json_position_survives_overrides() {
    // The file is parsed before overrides, so the position is still the file's.
    let tmp = TempDir::new().unwrap();
    let bad_line = r#"  "grid": {"nx": 32 "ny": 4},"#;
    let text = replace_line(&sod_text(), "\"grid\"", bad_line);
    let line = line_of(&text, "\"grid\"");
    let path = write_scenario(&tmp, "malformed.json", &text);
    let position = format!("malformed.json:{line}:");
    check_and_run_fail(
        &tmp,
        &path,
        &["--set", "time.cfl=0.3"],
        &[&position],
        "malformed JSON with --set",
    );
}

#[test]
fn truncated_json_is_an_error() {
    let tmp = TempDir::new().unwrap();
    let text = sod_text();
    let path = write_scenario(&tmp, "truncated.json", &text[..text.len() / 2]);
    check_and_run_fail(&tmp, &path, &[], &["truncated.json:", "EOF"], "truncated");
}

#[test]
fn empty_file_is_an_error() {
    let tmp = TempDir::new().unwrap();
    let path = write_scenario(&tmp, "empty.json", "");
    check_and_run_fail(&tmp, &path, &[], &["empty.json:"], "empty file");
}

// ------------------------------------------------------------ unknown plugin type

#[test]
fn unknown_kernel_type_lists_known_names() {
    let tmp = TempDir::new().unwrap();
    let mut v = sod_value();
    v["kernel"]["type"] = "bsplin".into();
    let path = write_value(&tmp, "kernel.json", &v);
    check_and_run_fail(
        &tmp,
        &path,
        &[],
        &["bsplin", "bspline", "flipmhd plugins"],
        "unknown kernel type",
    );
}

#[test]
fn unknown_volume_type_lists_known_names() {
    let tmp = TempDir::new().unwrap();
    let mut v = sod_value();
    v["volume"] = serde_json::json!({"type": "deformation"});
    let path = write_value(&tmp, "volume.json", &v);
    check_and_run_fail(
        &tmp,
        &path,
        &[],
        &[
            "`deformation`",
            "deformation_gradient",
            "none",
            "trace_only",
        ],
        "unknown volume type",
    );
}

#[test]
fn unknown_type_via_override_lists_known_names() {
    let tmp = TempDir::new().unwrap();
    check_and_run_fail(
        &tmp,
        &sod_path(),
        &["--set", "kernel.type=bsplin"],
        &["bsplin", "bspline"],
        "--set kernel.type=bsplin",
    );
}

#[test]
fn unknown_problem_type_lists_known_names() {
    let tmp = TempDir::new().unwrap();
    let mut v = sod_value();
    v["problem"]["type"] = "shocktube".into();
    let path = write_value(&tmp, "problem.json", &v);
    let check = flipmhd(tmp.path(), &["check", path.to_str().unwrap()]);
    let e = assert_fails(&check, "unknown problem type");
    assert_mentions(
        &e,
        "unknown problem type",
        &[
            "shocktube",
            "shock_tube",
            "kelvin_helmholtz",
            "blast",
            "uniform_drift",
        ],
    );
}

// ------------------------------------------------------------ unknown field

#[test]
fn unknown_field_is_named_with_its_line() {
    let tmp = TempDir::new().unwrap();
    let text = replace_line(
        &sod_text(),
        "\"grid\"",
        r#"  "grid": {"nx": 16, "ny": 4, "nz": 3},"#,
    );
    let line = line_of(&text, "\"nz\"");
    let path = write_scenario(&tmp, "nz.json", &text);
    let position = format!("nz.json:{line}:");
    // No `--set` for run: the file is already small (nx = 16).
    check_and_run_fail_with(
        &tmp,
        &path,
        NO_SNAPSHOTS,
        &[],
        &["unknown field", "`nz`", &position],
        "unknown field nz",
    );
}

/// With a `--set` override the reported line:column is still that of the
/// user's file, not of the text merged with the overrides (which would
/// give e.g. `nz.json (with --set overrides applied):25:8` for a file of 18
/// lines).
#[test]
fn unknown_field_position_refers_to_the_file_even_with_overrides() {
    let tmp = TempDir::new().unwrap();
    let text = replace_line(
        &sod_text(),
        "\"grid\"",
        r#"  "grid": {"nx": 16, "ny": 4, "nz": 3},"#,
    );
    let line = line_of(&text, "\"nz\"");
    let path = write_scenario(&tmp, "nz.json", &text);
    let out = flipmhd(
        tmp.path(),
        &["check", path.to_str().unwrap(), "--set", "time.cfl=0.3"],
    );
    let e = assert_fails(&out, "unknown field with --set");
    assert_mentions(&e, "unknown field with --set", &["`nz`"]);
    let n_lines = text.lines().count();
    assert!(
        e.contains(&format!(":{line}:")),
        "the position should be line {line} of nz.json ({n_lines} lines):\n{e}"
    );
}

#[test]
fn unknown_field_via_override_is_named() {
    let tmp = TempDir::new().unwrap();
    check_and_run_fail(
        &tmp,
        &sod_path(),
        &["--set", "grid.nz=3"],
        &["unknown field", "`nz`"],
        "--set grid.nz=3",
    );
}

#[test]
fn unknown_top_level_section_is_named() {
    let tmp = TempDir::new().unwrap();
    let mut v = sod_value();
    v["grids"] = serde_json::json!({"nx": 16});
    let path = write_value(&tmp, "grids.json", &v);
    check_and_run_fail(
        &tmp,
        &path,
        &[],
        &["unknown field", "`grids`"],
        "unknown section",
    );
}

// ------------------------------------------------------------ sizes

#[test]
fn zero_cells_are_rejected() {
    let tmp = TempDir::new().unwrap();
    let mut v = sod_value();
    v["grid"]["nx"] = 0.into();
    let path = write_value(&tmp, "nx0.json", &v);
    let out = flipmhd(tmp.path(), &["check", path.to_str().unwrap()]);
    let e = assert_fails(&out, "grid.nx = 0 in file");
    assert_mentions(&e, "grid.nx = 0 in file", &["grid.nx", "0"]);
    // Through --set (which must be validated like the file), for check and run.
    check_and_run_fail(
        &tmp,
        &sod_path(),
        &["--set", "grid.nx=0"],
        &["grid.nx", "is 0"],
        "--set grid.nx=0",
    );
}

#[test]
fn negative_cell_count_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let out = flipmhd(
        tmp.path(),
        &["check", sod_path().to_str().unwrap(), "--set", "grid.ny=-4"],
    );
    let e = assert_fails(&out, "grid.ny = -4");
    assert_mentions(&e, "grid.ny = -4", &["-4"]);
}

#[test]
fn reversed_domain_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let mut v = sod_value();
    v["domain"]["x"] = serde_json::json!([1.0, 0.0]);
    let path = write_value(&tmp, "domain.json", &v);
    check_and_run_fail(
        &tmp,
        &path,
        &[],
        &["domain.x", "[1, 0]"],
        "domain.x = [1, 0]",
    );
}

#[test]
fn empty_domain_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let out = flipmhd(
        tmp.path(),
        &[
            "check",
            sod_path().to_str().unwrap(),
            "--set",
            "domain.y=[0.5, 0.5]",
        ],
    );
    let e = assert_fails(&out, "domain.y empty");
    assert_mentions(&e, "domain.y empty", &["domain.y"]);
}

#[test]
fn overflowing_end_time_is_rejected() {
    // JSON has no NaN/inf; 1e400 overflows f64 and serde_json rejects it.
    let tmp = TempDir::new().unwrap();
    let text = sod_text();
    let t_end = serde_json::to_string(&sod_value()["time"]["t_end"]).unwrap();
    let needle = format!("\"t_end\": {t_end}");
    assert!(text.contains(&needle), "sod.json has `{needle}`");
    let text = text.replacen(&needle, "\"t_end\": 1e400", 1);
    let line = line_of(&text, "1e400");
    let path = write_scenario(&tmp, "huge.json", &text);
    let position = format!("huge.json:{line}:");
    check_and_run_fail(
        &tmp,
        &path,
        &[],
        &["number out of range", &position],
        "t_end = 1e400",
    );
}

#[test]
fn overflowing_end_time_via_override_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let out = flipmhd(
        tmp.path(),
        &[
            "check",
            sod_path().to_str().unwrap(),
            "--set",
            "time.t_end=1e400",
        ],
    );
    let e = assert_fails(&out, "--set time.t_end=1e400");
    assert_mentions(&e, "--set time.t_end=1e400", &["1e400"]);
}

#[test]
fn negative_end_time_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let mut v = sod_value();
    v["time"]["t_end"] = (-1.0).into();
    let path = write_value(&tmp, "tneg.json", &v);
    let out = flipmhd(tmp.path(), &["check", path.to_str().unwrap()]);
    let e = assert_fails(&out, "t_end = -1 in file");
    assert_mentions(&e, "t_end = -1 in file", &["time.t_end", "-1"]);
    check_and_run_fail(
        &tmp,
        &sod_path(),
        &["--set", "time.t_end=-1"],
        &["time.t_end", "-1"],
        "--set time.t_end=-1",
    );
}

#[test]
fn zero_end_time_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let out = flipmhd(
        tmp.path(),
        &[
            "check",
            sod_path().to_str().unwrap(),
            "--set",
            "time.t_end=0",
        ],
    );
    let e = assert_fails(&out, "t_end = 0");
    assert_mentions(&e, "t_end = 0", &["time.t_end"]);
}

/// A grid of 65536 × 65536 cells is refused with a clear error before
/// anything is allocated: were it accepted, `check` would die with `memory
/// allocation of … bytes failed` and SIGABRT (exit 134). Run under `ulimit
/// -v` so the test cannot eat the machine.
#[cfg(unix)]
#[test]
fn huge_grid_is_refused_cleanly() {
    let tmp = TempDir::new().unwrap();
    let bin = env!("CARGO_BIN_EXE_flipmhd");
    let scn = sod_path();
    let out = Command::new("sh")
        .current_dir(tmp.path())
        .arg("-c")
        .arg("ulimit -v 4000000 && exec \"$0\" \"$@\"")
        .arg(bin)
        .args([
            "check",
            scn.to_str().unwrap(),
            "--set",
            "grid.nx=65536",
            "--set",
            "grid.ny=65536",
        ])
        .output()
        .expect("start sh");
    assert_fails(&out, "65536 × 65536 grid");
}

// ------------------------------------------------------------ CFL

#[test]
fn cfl_zero_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let mut v = sod_value();
    v["time"]["cfl"] = 0.into();
    let path = write_value(&tmp, "cfl0.json", &v);
    check_and_run_fail(&tmp, &path, &[], &["time.cfl", "(0, 1]"], "cfl = 0");
}

#[test]
fn cfl_above_one_is_rejected() {
    let tmp = TempDir::new().unwrap();
    check_and_run_fail(
        &tmp,
        &sod_path(),
        &["--set", "time.cfl=1.5"],
        &["time.cfl", "1.5", "(0, 1]"],
        "cfl = 1.5",
    );
}

#[test]
fn cfl_negative_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let out = flipmhd(
        tmp.path(),
        &[
            "check",
            sod_path().to_str().unwrap(),
            "--set",
            "time.cfl=-0.4",
        ],
    );
    let e = assert_fails(&out, "cfl = -0.4");
    assert_mentions(&e, "cfl = -0.4", &["time.cfl"]);
}

#[test]
fn cfl_of_one_is_accepted() {
    // The boundary of (0, 1] is allowed.
    let tmp = TempDir::new().unwrap();
    let out = flipmhd(
        tmp.path(),
        &["check", sod_path().to_str().unwrap(), "--set", "time.cfl=1"],
    );
    assert!(
        out.status.success(),
        "cfl = 1 must be accepted:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

// ------------------------------------------------------------ missing file

#[test]
fn missing_scenario_file_is_named() {
    let tmp = TempDir::new().unwrap();
    let path = tmp.path().join("no_such_dir").join("missing.json");
    let p = path.to_str().unwrap().to_string();
    check_and_run_fail(
        &tmp,
        &path,
        &[],
        &[&p, "cannot read scenario file"],
        "missing file",
    );
}

/// The I/O cause is printed once, in the message, and not again appended
/// to the `fix:` hint by anyhow's `{:#}` chain (which would give `… (os
/// error 2)\n  fix: check the path and that the file is readable: No such
/// file or directory (os error 2)`).
#[test]
fn io_cause_is_printed_once() {
    let tmp = TempDir::new().unwrap();
    let path = tmp.path().join("missing.json");
    let out = flipmhd(tmp.path(), &["check", path.to_str().unwrap()]);
    let e = assert_fails(&out, "missing file");
    assert_eq!(
        e.matches("os error").count(),
        1,
        "the I/O cause should appear once:\n{e}"
    );
}

#[test]
fn directory_as_scenario_is_an_error() {
    let tmp = TempDir::new().unwrap();
    let dir = tmp.path().join("adir");
    fs::create_dir(&dir).unwrap();
    let out = flipmhd(tmp.path(), &["check", dir.to_str().unwrap()]);
    let e = assert_fails(&out, "directory as scenario");
    assert_mentions(&e, "directory as scenario", &[dir.to_str().unwrap()]);
}

// ------------------------------------------------------------ unwritable --out

#[test]
fn out_under_a_regular_file_is_refused() {
    let tmp = TempDir::new().unwrap();
    let blocker = tmp.path().join("blocker");
    fs::write(&blocker, b"i am a file").unwrap();
    let out_dir = blocker.join("sub");
    let sod = sod_path();
    let mut args = vec![
        "run",
        sod.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ];
    args.extend_from_slice(TINY);
    let out = flipmhd(tmp.path(), &args);
    let e = assert_fails(&out, "--out under a file");
    assert_mentions(&e, "--out under a file", &["blocker/sub", "--out"]);
    // The blocker is untouched and nothing else appeared beside it.
    assert_eq!(fs::read(&blocker).unwrap(), b"i am a file");
    assert_eq!(entries(tmp.path()), vec!["blocker".to_string()]);
}

#[test]
fn out_that_is_a_regular_file_is_refused() {
    let tmp = TempDir::new().unwrap();
    let blocker = tmp.path().join("blocker");
    fs::write(&blocker, b"i am a file").unwrap();
    let sod = sod_path();
    let mut args = vec![
        "run",
        sod.to_str().unwrap(),
        "--out",
        blocker.to_str().unwrap(),
    ];
    args.extend_from_slice(TINY);
    let out = flipmhd(tmp.path(), &args);
    let e = assert_fails(&out, "--out is a file");
    assert_mentions(&e, "--out is a file", &["blocker", "--out"]);
    assert_eq!(fs::read(&blocker).unwrap(), b"i am a file");
    assert_eq!(entries(tmp.path()), vec!["blocker".to_string()]);
}

// ------------------------------------------------------------ bad --set

#[test]
fn set_without_equals_is_rejected() {
    let tmp = TempDir::new().unwrap();
    check_and_run_fail(
        &tmp,
        &sod_path(),
        &["--set", "grid"],
        &["override `grid`", "path=value"],
        "--set grid",
    );
}

#[test]
fn set_through_a_number_is_rejected() {
    let tmp = TempDir::new().unwrap();
    check_and_run_fail(
        &tmp,
        &sod_path(),
        &["--set", "grid.nx.foo=3"],
        &["grid.nx.foo=3", "`grid.nx` is not an object"],
        "--set grid.nx.foo=3",
    );
}

#[test]
fn set_with_empty_path_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let out = flipmhd(
        tmp.path(),
        &["check", sod_path().to_str().unwrap(), "--set", "=3"],
    );
    let e = assert_fails(&out, "--set =3");
    assert_mentions(&e, "--set =3", &["empty path"]);
}

#[test]
fn set_array_index_out_of_range_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let out = flipmhd(
        tmp.path(),
        &[
            "check",
            sod_path().to_str().unwrap(),
            "--set",
            "domain.x.5=1",
        ],
    );
    let e = assert_fails(&out, "--set domain.x.5=1");
    assert_mentions(&e, "--set domain.x.5=1", &["index 5", "length 2"]);
}

#[test]
fn set_with_wrong_type_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let out = flipmhd(
        tmp.path(),
        &[
            "check",
            sod_path().to_str().unwrap(),
            "--set",
            "grid.nx=lots",
        ],
    );
    let e = assert_fails(&out, "--set grid.nx=lots");
    assert_mentions(&e, "--set grid.nx=lots", &["lots", "invalid type"]);
}

#[test]
fn zero_threads_are_rejected() {
    let tmp = TempDir::new().unwrap();
    let out_dir = tmp.path().join("out");
    let sod = sod_path();
    let mut args = vec![
        "run",
        sod.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--threads",
        "0",
    ];
    args.extend_from_slice(TINY);
    let out = flipmhd(tmp.path(), &args);
    let e = assert_fails(&out, "--threads 0");
    assert_mentions(&e, "--threads 0", &["--threads"]);
    assert_no_output(&out_dir, "--threads 0");
}

// ------------------------------------------------------------ other validation

#[test]
fn bad_plugin_option_is_rejected_before_any_output() {
    let tmp = TempDir::new().unwrap();
    check_and_run_fail(
        &tmp,
        &sod_path(),
        &["--set", "kernel.order=7"],
        &["kernel.order", "7"],
        "kernel.order = 7",
    );
}

#[test]
fn affine_transfer_with_the_linear_kernel_is_rejected() {
    let tmp = TempDir::new().unwrap();
    check_and_run_fail(
        &tmp,
        &sod_path(),
        &["--set", "kernel.order=1", "--set", "particles.affine=true"],
        &["particles.affine", "second moment", "kernel.order 2 or 3"],
        "particles.affine with the linear kernel",
    );
}

#[test]
fn bad_splitting_settings_are_rejected() {
    let tmp = TempDir::new().unwrap();
    let four = "particles.split={\"min_per_cell\":4}";
    let cases: [(&[&str], &[&str], &str); 4] = [
        (
            &["particles.split={\"min_per_cell\":1}"],
            &["particles.split.min_per_cell", "is 1", "needs 2 to 256"],
            "particles.split with min_per_cell 1",
        ),
        (
            &["particles.split={\"min\":4}"],
            &["unknown field `min`", "min_per_cell"],
            "particles.split with a misspelt field",
        ),
        (
            &[four, "volume=null"],
            &[
                "particles.split",
                "needs a volume update",
                "deformation_gradient",
            ],
            "particles.split without a volume update",
        ),
        (
            &[four, "particles.merge={\"max_per_cell\":5}"],
            &["particles.merge.max_per_cell", "is 5", "needs 7 to 4096"],
            "particles.merge too close to the split's minimum",
        ),
    ];
    for (sets, expect, what) in cases {
        let args: Vec<&str> = sets.iter().flat_map(|s| ["--set", s]).collect();
        check_and_run_fail(&tmp, &sod_path(), &args, expect, what);
    }
}

#[test]
fn one_sided_periodic_boundary_is_rejected() {
    let tmp = TempDir::new().unwrap();
    check_and_run_fail(
        &tmp,
        &sod_path(),
        &["--set", "boundaries.left=periodic"],
        &["boundaries (x)", "periodic"],
        "one-sided periodic",
    );
}

#[test]
fn non_square_particles_per_cell_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let out = flipmhd(
        tmp.path(),
        &[
            "check",
            sod_path().to_str().unwrap(),
            "--set",
            "particles.per_cell=3",
        ],
    );
    let e = assert_fails(&out, "per_cell = 3");
    assert_mentions(&e, "per_cell = 3", &["particles.per_cell", "3"]);
}

#[test]
fn shock_tube_walls_reached_by_the_waves_are_rejected() {
    let tmp = TempDir::new().unwrap();
    let mut v = sod_value();
    v["boundaries"]["left"] = "wall".into();
    v["boundaries"]["right"] = "wall".into();
    v["time"]["t_end"] = 0.5.into();
    let path = write_value(&tmp, "walls.json", &v);
    // No size overrides: they would shorten the run below the reflection time.
    check_and_run_fail_with(
        &tmp,
        &path,
        &[],
        &[],
        &["boundaries.", "wall", "t_end"],
        "reflecting walls",
    );
}

#[test]
fn too_many_snapshots_are_rejected() {
    let tmp = TempDir::new().unwrap();
    let mut v = sod_value();
    v["output"]["every"] = 1e-9.into();
    let path = write_value(&tmp, "every.json", &v);
    check_and_run_fail(
        &tmp,
        &path,
        &[],
        &["output.every", "10000"],
        "tiny output interval",
    );
}

#[test]
fn kelvin_helmholtz_band_must_straddle_the_middle() {
    let tmp = TempDir::new().unwrap();
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/kelvin_helmholtz.json"),
    )
    .unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["problem"]["band"] = serde_json::json!([0.1, 0.3]);
    let path = write_value(&tmp, "band.json", &v);
    check_and_run_fail(
        &tmp,
        &path,
        &[],
        &["problem.band", "0.5"],
        "band in one half",
    );
}

#[test]
fn non_positive_energy_floor_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let mut v = sod_value();
    v["floors"] = serde_json::json!({"specific_energy": -1.0});
    let path = write_value(&tmp, "floor.json", &v);
    check_and_run_fail(
        &tmp,
        &path,
        &[],
        &["floors.specific_energy"],
        "negative floor",
    );
}

#[test]
fn shock_tube_wall_beside_moving_gas_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/einfeldt.json"),
    )
    .unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["boundaries"]["left"] = "wall".into();
    v["boundaries"]["right"] = "wall".into();
    let path = write_value(&tmp, "einfeldt_walls.json", &v);
    check_and_run_fail(
        &tmp,
        &path,
        &[],
        &["boundaries.left", "moves"],
        "walls beside moving gas",
    );
}

fn scenario_value(name: &str) -> serde_json::Value {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenarios")
            .join(name),
    )
    .unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn magnetic_problem_without_a_strategy_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let mut v = scenario_value("field_loop.json");
    v.as_object_mut().unwrap().remove("magnetic");
    v["output"]["pictures"] = serde_json::json!(["density"]);
    let path = write_value(&tmp, "loop_no_field.json", &v);
    check_and_run_fail(
        &tmp,
        &path,
        &[],
        &["magnetic", "vector_potential_moving_grid"],
        "magnetic problem without a strategy",
    );
}

#[test]
fn magnetic_strategy_on_a_hydrodynamic_problem_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let mut v = sod_value();
    v["magnetic"] = serde_json::json!({"type": "vector_potential_moving_grid"});
    let path = write_value(&tmp, "sod_field.json", &v);
    check_and_run_fail(
        &tmp,
        &path,
        &[],
        &["magnetic", "no magnetic field"],
        "strategy without a field",
    );
}

#[test]
fn fft_poisson_on_outflow_sides_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let mut v = scenario_value("rotor.json");
    v["magnetic"] = serde_json::json!({"type": "projection_poisson", "poisson": {"type": "fft"}});
    let path = write_value(&tmp, "rotor_fft.json", &v);
    check_and_run_fail(
        &tmp,
        &path,
        &[],
        &["magnetic.poisson", "cg"],
        "fft with outflow sides",
    );
}

#[test]
fn magnetic_picture_in_a_hydrodynamic_scene_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let mut v = sod_value();
    v["output"]["pictures"] = serde_json::json!(["magnetic_pressure"]);
    let path = write_value(&tmp, "sod_picture.json", &v);
    check_and_run_fail(
        &tmp,
        &path,
        &[],
        &["output.pictures", "no magnetic field"],
        "magnetic picture",
    );
}

#[test]
fn bad_remap_policy_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let mut v = scenario_value("field_loop.json");
    v["magnetic"] =
        serde_json::json!({"type": "vector_potential_moving_grid", "remap": {"min_sine": 1.5}});
    let path = write_value(&tmp, "loop_remap.json", &v);
    check_and_run_fail(
        &tmp,
        &path,
        &[],
        &["magnetic.remap.min_sine"],
        "remap sine out of range",
    );
    v["magnetic"] =
        serde_json::json!({"type": "vector_potential_moving_grid", "remap": {"sine": 0.3}});
    let path = write_value(&tmp, "loop_remap_unknown.json", &v);
    check_and_run_fail(&tmp, &path, &[], &["sine"], "unknown remap field");
}

#[test]
fn bad_poisson_tolerance_is_rejected() {
    let tmp = TempDir::new().unwrap();
    let mut v = scenario_value("field_loop.json");
    v["magnetic"] = serde_json::json!({"type": "projection_poisson", "poisson": {"type": "cg", "tolerance": 0.0}});
    let path = write_value(&tmp, "loop_tol.json", &v);
    check_and_run_fail(
        &tmp,
        &path,
        &[],
        &["magnetic.poisson.tolerance"],
        "zero tolerance",
    );
}
