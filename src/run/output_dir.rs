//! The output directory of a run: which files in it are a run's, refusing
//! or clearing an earlier run's, proving it writable, marking a run in
//! progress. Nothing else in the directory is ever touched.

use crate::checkpoint;
use crate::error::OutputError;
use crate::output::atomic::write_atomic;
use std::path::{Path, PathBuf};

/// The error of a file operation on `path`.
pub(super) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |cause| OutputError::Io {
        path: path.display().to_string(),
        cause,
    }
}

/// Whether a file name is one a run writes: summary, history, the VTK
/// series, the pictures of the picture fields (`<field>_NNNN.png`), and
/// the temporary files of their atomic writes. Nothing else.
fn is_run_output(name: &str) -> bool {
    // A temporary file of `write_atomic`: `.<name>.<pid>.<counter>.tmp`.
    let name = match name.strip_prefix('.').and_then(|n| n.strip_suffix(".tmp")) {
        Some(inner) => inner.rsplitn(3, '.').nth(2).unwrap_or(inner),
        None => name,
    };
    let snapshot_of = |stems: &[&str], ext: &str| {
        name.strip_suffix(ext)
            .and_then(|s| s.rsplit_once('_'))
            .is_some_and(|(stem, n)| {
                stems.contains(&stem) && n.len() >= 4 && n.bytes().all(|b| b.is_ascii_digit())
            })
    };
    matches!(
        name,
        "summary.json" | "history.csv" | "fields.pvd" | "particles.pvd" | checkpoint::FILE_NAME
    ) || snapshot_of(&["fields"], ".vti")
        || snapshot_of(&["particles"], ".vtp")
        || snapshot_of(crate::scenario::PICTURE_FIELDS, ".png")
}

/// The files of an earlier run in `dir` (empty if none, or no directory).
fn run_files(dir: &Path) -> Result<Vec<PathBuf>, OutputError> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for e in entries {
        let e = e.map_err(io_err(dir))?;
        if e.path().is_file() && is_run_output(&e.file_name().to_string_lossy()) {
            out.push(e.path());
        }
    }
    out.sort();
    Ok(out)
}

/// Refuses a directory that holds files of a run (a summary, history,
/// snapshots or pictures), unless `overwrite`. Changes nothing.
pub fn check_output_dir(dir: &Path, overwrite: bool) -> Result<(), OutputError> {
    let files = run_files(dir)?;
    if overwrite || files.is_empty() {
        return Ok(());
    }
    let summary = dir.join("summary.json");
    let mut what = match std::fs::read_to_string(&summary) {
        Ok(t) => {
            let status = serde_json::from_str::<serde_json::Value>(&t)
                .ok()
                .and_then(|v| v["status"].as_str().map(String::from))
                .unwrap_or_else(|| "unreadable".into());
            format!("summary.json with status `{status}`")
        }
        Err(_) => format!(
            "{} file(s) of a run, e.g. {}",
            files.len(),
            files[0].file_name().unwrap_or_default().to_string_lossy()
        ),
    };
    let ck = checkpoint::path_in(dir);
    if ck.is_file() && !what.contains("`completed`") {
        what.push_str(&format!(
            "; it has a checkpoint: `flipmhd resume {}` continues it",
            ck.display()
        ));
    }
    Err(OutputError::Occupied {
        dir: dir.display().to_string(),
        what,
    })
}

/// With `overwrite`, removes the files of an earlier run from `dir`, except
/// `summary.json`, which the caller has already replaced (so that a failure
/// half-way never leaves an earlier `completed` summary over a partial
/// directory). Nothing else in the directory is touched.
pub(super) fn clear_earlier_run(dir: &Path) -> Result<(), OutputError> {
    for f in run_files(dir)? {
        if f.file_name().is_some_and(|n| n == "summary.json") {
            continue;
        }
        std::fs::remove_file(&f).map_err(io_err(&f))?;
    }
    Ok(())
}

/// Creates the output directory and proves it writable before any work.
pub fn prepare_output_dir(dir: &Path) -> Result<(), OutputError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let probe = dir.join(".flipmhd-write-probe");
    write_atomic(&probe, b"probe").map_err(io_err(dir))?;
    std::fs::remove_file(&probe).map_err(io_err(dir))?;
    Ok(())
}

/// Marks the directory as holding a run in progress, so that a crash or a
/// failed write never leaves an earlier run's summary claiming completion.
pub(super) fn mark_running(dir: &Path, name: &str) -> Result<(), OutputError> {
    let path = dir.join("summary.json");
    let running = serde_json::json!({"scenario": name, "status": "running"});
    write_atomic(&path, running.to_string().as_bytes()).map_err(io_err(&path))
}

/// Removes the temporary files of atomic writes that a killed process left
/// (a checkpoint's can be tens of MB), so the directory ends as an
/// uninterrupted run's. Only names of the form `write_atomic` uses for a
/// run's own files are touched.
pub(super) fn remove_stale_temporaries(dir: &Path) -> Result<(), OutputError> {
    for f in run_files(dir)? {
        let name = f.file_name().unwrap_or_default().to_string_lossy();
        if name.starts_with('.') && name.ends_with(".tmp") {
            std::fs::remove_file(&f).map_err(io_err(&f))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_outputs_are_recognised_and_nothing_else() {
        for n in [
            "summary.json",
            "history.csv",
            "fields.pvd",
            "particles.pvd",
            "fields_0003.vti",
            "particles_0000.vtp",
            "density_0012.png",
            "magnetic_pressure_0001.png",
            "fields_12345.vti",
            ".summary.json.4242.0.tmp",
            ".fields_0001.vti.7.3.tmp",
            "checkpoint.flipmhd",
            ".checkpoint.flipmhd.12.0.tmp",
        ] {
            assert!(is_run_output(n), "{n}");
        }
        for n in [
            "notes.txt",
            "summary.json.bak",
            "fields_12.vti",
            "my_plot.png",
            "figure_0001.png",
            "mine_0002.png",
            "_0001.png",
            "results.csv",
            ".hidden",
            "report.md",
        ] {
            assert!(!is_run_output(n), "{n}");
        }
    }
}
