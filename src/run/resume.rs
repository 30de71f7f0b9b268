//! Continuing a run from a checkpoint, in the directory that holds it.

use super::drive::drive;
use super::error::RunError;
use super::options::{ResumeOptions, RunOptions};
use super::output_dir::{mark_running, prepare_output_dir, remove_stale_temporaries};
use super::pool::with_threads;
use super::records::Records;
use super::signals::Signals;
use super::summary::{CheckpointNote, Summary};
use crate::checkpoint::{self, Checkpoint, CheckpointError, Interval, StateError};
use crate::cycle::Simulation;
use crate::error::ScenarioError;
use crate::scenario::{LoadedScenario, Scenario};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Continues a run from a checkpoint (or from the checkpoint in a run's
/// directory), in the directory that holds it. The outputs end as those of
/// an uninterrupted run: the same snapshots, history and summary, bit for
/// bit, except for wall times and the record of the resumption.
pub fn resume(checkpoint: &Path, opts: &ResumeOptions) -> Result<Summary, RunError> {
    with_threads(opts.threads, || resume_inner(checkpoint, opts))
}

/// [`resume`] on its worker pool.
fn resume_inner(given: &Path, opts: &ResumeOptions) -> Result<Summary, RunError> {
    let path = if given.is_dir() {
        checkpoint::path_in(given)
    } else {
        given.to_path_buf()
    };
    let ck = Checkpoint::read(&path)?;
    ck.check_origin(&path, opts.allow_other_build)?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let h = &ck.header;
    check_resume_dir(&dir, h, opts.overwrite)?;
    let loaded = scenario_of(h, &path)?;
    let sim = restore(&ck, &path, &loaded)?;
    let mut rec = Records::load(
        ck.section(&path, "run")?,
        &dir,
        sim.magnetic_record.is_some(),
    )
    .map_err(|e| state_err(&path, "run", e))?;
    let note = CheckpointNote {
        file: path.display().to_string(),
        step: h.step,
        time: h.time,
        reason: h.reason.clone(),
    };
    rec.resumed_from.push(note.clone());
    rec.checkpoint = Some(note);
    let every = checkpoint_interval(opts, h, &path)?;
    // Everything is checked: from here on the directory is written.
    let started = Instant::now();
    let signals = Signals::catch();
    prepare_output_dir(&dir)?;
    mark_running(&dir, &loaded.scenario.name)?;
    remove_stale_temporaries(&dir)?;
    let run_opts = RunOptions {
        out_dir: dir,
        threads: opts.threads,
        progress: opts.progress,
        snapshots: h.snapshots,
        overwrite: false,
        checkpoint_every: every,
        stop_after: opts.stop_after,
    };
    drive(&loaded, &run_opts, sim, rec, started, signals)
}

/// The scenario a checkpoint at `path` holds, with the overrides it was
/// run with.
fn scenario_of(h: &checkpoint::Header, path: &Path) -> Result<LoadedScenario, ScenarioError> {
    let text = serde_json::to_string_pretty(&h.scenario).expect("JSON value serialises");
    let origin = format!("{} (its scenario)", path.display());
    let mut loaded = Scenario::from_text(&text, &origin, &[])?;
    loaded.overrides = h.overrides.clone();
    Ok(loaded)
}

/// A section of the checkpoint at `path` that does not fit.
fn state_err(path: &Path, section: &str, error: StateError) -> CheckpointError {
    CheckpointError::State {
        path: path.display().to_string(),
        section: section.into(),
        error,
    }
}

/// The simulation of the checkpoint's scenario with the checkpoint's state
/// loaded, checked against its header: every section belongs to a
/// component, and the state is of the scenario, step and time the header
/// names.
fn restore(ck: &Checkpoint, path: &Path, loaded: &LoadedScenario) -> Result<Simulation, RunError> {
    let h = &ck.header;
    let mut sim = Simulation::new(&loaded.scenario)?;
    let known = sim.state_sections();
    if let Some(extra) = ck
        .sections
        .keys()
        .find(|k| *k != "run" && !known.contains(&k.as_str()))
    {
        // E.g. a magnetic strategy's state in a scene that has none.
        return Err(state_err(
            path,
            extra,
            StateError::new("(section)", "belongs to no component of this scenario"),
        )
        .into());
    }
    sim.load_state(&ck.sections)
        .map_err(|(section, error)| state_err(path, &section, error))?;
    // The header's summary of the state must be the state's.
    if loaded.scenario.name != h.scenario_name {
        return Err(state_err(
            path,
            "header",
            StateError::new(
                "scenario_name",
                format!(
                    "is `{}` but the scenario it holds is `{}`",
                    h.scenario_name, loaded.scenario.name
                ),
            ),
        )
        .into());
    }
    if sim.step != h.step || sim.time.to_bits() != h.time.to_bits() {
        return Err(state_err(
            path,
            "simulation",
            StateError::new(
                "step",
                format!(
                    "the state is at step {}, t = {:e}; the header says step {}, t = {:e}",
                    sim.step, sim.time, h.step, h.time
                ),
            ),
        )
        .into());
    }
    Ok(sim)
}

/// The checkpoint cadence from now on: the one asked for, else the
/// interrupted run's (from the header of the checkpoint at `path`).
fn checkpoint_interval(
    opts: &ResumeOptions,
    h: &checkpoint::Header,
    path: &Path,
) -> Result<Option<Interval>, CheckpointError> {
    Ok(match (&opts.checkpoint_every, &h.checkpoint_every) {
        (Some(c), _) => Some(*c),
        (None, Some(spec)) => Some(Interval::parse("--checkpoint-every", spec).map_err(|e| {
            CheckpointError::Damaged {
                path: path.display().to_string(),
                reason: format!("its header's checkpoint interval: {e}"),
            }
        })?),
        (None, None) => None,
    })
}

/// Refuses to resume into a directory that holds another scenario's run,
/// or (unless `overwrite`) a run that completed.
fn check_resume_dir(dir: &Path, h: &checkpoint::Header, overwrite: bool) -> Result<(), RunError> {
    let Ok(text) = std::fs::read_to_string(dir.join("summary.json")) else {
        return Ok(());
    };
    let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
    let err = |problem: String, fix: String| {
        RunError::Checkpoint(CheckpointError::Directory {
            dir: dir.display().to_string(),
            problem,
            fix,
        })
    };
    match v["scenario"].as_str() {
        Some(name) if name != h.scenario_name => {
            return Err(err(
                format!(
                    "it holds a run of scenario `{name}`, and the checkpoint is of `{}`",
                    h.scenario_name
                ),
                "resume in the directory the checkpoint was written in, or copy the checkpoint alone into an empty directory".into(),
            ))
        }
        _ => {}
    }
    if v["status"].as_str() == Some("completed") && !overwrite {
        return Err(err(
            "its summary.json says the run completed: there is nothing to resume".into(),
            format!(
                "pass --overwrite to run it again from the checkpoint (step {}, t = {:.6e}), replacing its outputs from there on",
                h.step, h.time
            ),
        ));
    }
    Ok(())
}
