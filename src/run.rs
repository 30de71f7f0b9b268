//! A whole run: the time loop, the problem's observations, and every output
//! file (summary, history, VTK fields and particles, PNG pictures), each
//! written atomically.

use crate::checkpoint::{self, Checkpoint, CheckpointError, Interval, StateError, StateSection};
use crate::diagnostics::{conservation, grid_minima, totals, Conservation, GridMinima, Totals};
use crate::error::{OutputError, ScenarioError, SimulationError};
use crate::grid::Stagger;
use crate::output::atomic::write_atomic;
use crate::output::plot::{field_png, FieldPicture};
use crate::output::vtk::{image_data, poly_points, FieldData, NamedField, PvdCollection};
use crate::scenario::{LoadedScenario, Scenario};
use crate::state::FloorCounts;
use crate::step::{PhaseTimes, Simulation};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;
use thiserror::Error;

/// How to run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Output directory (created if missing).
    pub out_dir: PathBuf,
    /// Worker threads (`None`: rayon's default, one per core).
    pub threads: Option<usize>,
    /// Show a progress bar when stderr is a terminal.
    pub progress: bool,
    /// Write the snapshot files (VTK, PNG); summary and history are always written.
    pub snapshots: bool,
    /// Replace a run already in `out_dir` (its files are removed first);
    /// without it such a directory is refused.
    pub overwrite: bool,
    /// Write a checkpoint at this interval (`--checkpoint-every`).
    pub checkpoint_every: Option<Interval>,
    /// Stop, with a checkpoint, after this many steps or wall seconds of
    /// this invocation, or on reaching this simulated time (`--stop-after`):
    /// for batch jobs with a time limit.
    pub stop_after: Option<Interval>,
}

impl RunOptions {
    /// Default options for a scenario: `runs/<name>/`, all cores, progress bar, snapshots.
    pub fn for_scenario(scn: &Scenario) -> Self {
        RunOptions {
            out_dir: PathBuf::from("runs").join(&scn.name),
            threads: None,
            progress: true,
            snapshots: true,
            overwrite: false,
            checkpoint_every: None,
            stop_after: None,
        }
    }
}

/// Why a run did not complete.
#[derive(Debug, Error)]
pub enum RunError {
    /// The scenario could not be assembled.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The simulation failed; the summary (status `failed`) was written.
    #[error("{error}\n  the summary of the failed run is in {summary_path}")]
    Simulation {
        /// What failed.
        error: Box<SimulationError>,
        /// Where the summary went.
        summary_path: String,
        /// The summary of the failed run, as written.
        summary: Box<Summary>,
    },
    /// An output could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The thread pool could not be built.
    #[error("cannot start {0} worker threads: {1}")]
    Threads(usize, String),
    /// A checkpoint could not be resumed.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// A signal (SIGINT, SIGTERM) stopped the run between two steps; a
    /// checkpoint, the summary (status `interrupted`), the history and a
    /// final snapshot of that state were written.
    #[error("interrupted by {signal} at step {step}, t = {time:.6e}\n  the summary of the interrupted run is in {summary_path}\n  continue it with: {resume}")]
    Interrupted {
        /// How to continue.
        resume: String,
        /// `SIGINT` or `SIGTERM`.
        signal: String,
        /// Steps completed.
        step: u64,
        /// Simulated time reached.
        time: f64,
        /// Where the summary went.
        summary_path: String,
    },
    /// The run stopped where `--stop-after` asked, with a checkpoint: not
    /// a failure, but not the end either (exit code 75, "try again").
    #[error("stopped as asked (--stop-after) at step {step}, t = {time:.6e}\n  the summary of the stopped run is in {summary_path}\n  continue it with: {resume}")]
    Stopped {
        /// Whether the state reached was checkpointed (else the exit code
        /// is 1: trying again would not continue from here).
        checkpointed: bool,
        /// How to continue.
        resume: String,
        /// Steps completed.
        step: u64,
        /// Simulated time reached.
        time: f64,
        /// Where the summary went.
        summary_path: String,
    },
}

impl RunError {
    /// The exit code a command line should end with: 128 + the signal
    /// number for an interrupted run (130 for SIGINT, 143 for SIGTERM), 75
    /// (EX_TEMPFAIL) for a run stopped by `--stop-after` with its
    /// checkpoint written, 1 otherwise.
    pub fn exit_code(&self) -> u8 {
        match self {
            RunError::Interrupted { signal, .. } if signal == "SIGTERM" => 143,
            RunError::Interrupted { .. } => 130,
            RunError::Stopped {
                checkpointed: true, ..
            } => 75,
            _ => 1,
        }
    }
}

/// SIGINT and SIGTERM, caught for the length of a run: the run stops at the
/// next step boundary with its outputs written. A second signal of either
/// kind ends the process at once (exit 1), as an impatient user expects.
struct Signals {
    caught: std::sync::Arc<std::sync::atomic::AtomicUsize>,
    ids: Vec<signal_hook::SigId>,
}

impl Signals {
    fn catch() -> Signals {
        use signal_hook::consts::{SIGINT, SIGTERM};
        let caught = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let mut ids = Vec::new();
        // One flag for both signals: whichever comes second ends the process.
        let stopping = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        for sig in [SIGINT, SIGTERM] {
            // Registration fails only for forbidden signals; then the
            // default action simply stays. Per signal, the handlers run in
            // the order registered: the shutdown check before the flag is set.
            if let Ok(id) =
                signal_hook::flag::register_conditional_shutdown(sig, 1, stopping.clone())
            {
                ids.push(id);
            }
            if let Ok(id) = signal_hook::flag::register(sig, stopping.clone()) {
                ids.push(id);
            }
            if let Ok(id) = signal_hook::flag::register_usize(sig, caught.clone(), sig as usize) {
                ids.push(id);
            }
        }
        Signals { caught, ids }
    }

    /// The signal caught so far, if any.
    fn caught(&self) -> Option<&'static str> {
        use signal_hook::consts::{SIGINT, SIGTERM};
        match self.caught.load(std::sync::atomic::Ordering::SeqCst) {
            0 => None,
            s if s == SIGTERM as usize => Some("SIGTERM"),
            s if s == SIGINT as usize => Some("SIGINT"),
            _ => Some("a signal"),
        }
    }
}

impl Drop for Signals {
    fn drop(&mut self) {
        for id in self.ids.drain(..) {
            signal_hook::low_level::unregister(id);
        }
    }
}

/// Health of the run.
#[derive(Debug, Clone, Serialize)]
pub struct Health {
    /// Smallest cell density seen (over cells holding mass, every step).
    pub min_density: f64,
    /// Smallest cell pressure seen.
    pub min_pressure: f64,
    /// Smallest `Σ V_p W / ΔV` of a cell holding mass (with a volume update):
    /// how far the particles opened a void.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_cell_fill: Option<f64>,
    /// Total floor uses.
    pub floors_used: u64,
    /// Floor uses by kind.
    pub floors: FloorCounts,
    /// Limiter uses (grid solver), counted like floors.
    pub limiters_used: u64,
    /// The grid solver's own safeguards (`explicit_lagrangian`:
    /// `viscosity_dropped_cell_steps`, cells whose viscosity was dropped for
    /// a step because the flow turned from compression within it).
    pub solver: BTreeMap<String, f64>,
}

/// The machine-readable result of a run (`summary.json`).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// `completed` or `failed`.
    pub status: String,
    /// The failure, when there was one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
    /// The `--set` overrides applied.
    pub overrides: Vec<String>,
    /// The plugin configuration of each family.
    pub plugins: BTreeMap<String, serde_json::Value>,
    /// Steps taken.
    pub steps: u64,
    /// Requested end time.
    pub t_end: f64,
    /// Simulated time reached.
    pub time: f64,
    /// Wall time of the time loop (outputs included).
    pub wall_seconds: f64,
    /// Wall time of the steps alone.
    pub step_seconds: f64,
    /// Particles at the end.
    pub particles: usize,
    /// Particles at the start.
    pub particles_initial: usize,
    /// Interior cells.
    pub cells: usize,
    /// Worker threads.
    pub threads: usize,
    /// Particle updates per second of step time (Σ particles over steps / step seconds).
    pub particle_steps_per_second: f64,
    /// Cell updates per second of step time.
    pub cell_steps_per_second: f64,
    /// Conservation errors at the end.
    pub conservation: Conservation,
    /// Health.
    pub health: Health,
    /// The problem's own error measures against its exact or reference solution.
    pub errors: BTreeMap<String, f64>,
    /// Which of `errors` is the problem's principal measure (what studies plot).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub primary_error: Option<String>,
    /// Things to know about this result (e.g. an error measure that could
    /// not be computed).
    pub warnings: Vec<String>,
    /// Wall seconds per phase of the cycle.
    pub phases: PhaseTimes,
    /// Energies at the end (particles and grid field), before any outflow accounting.
    pub energy: EnergySplit,
    /// The magnetic field's record (magnetic scenes only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub magnetic: Option<MagneticSummary>,
    /// The last checkpoint written, or the one this leg resumed from if it
    /// wrote none (`flipmhd resume` continues from it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoint: Option<CheckpointNote>,
    /// The checkpoints this run was resumed from, in order.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub resumed_from: Vec<CheckpointNote>,
}

/// Energy by kind.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct EnergySplit {
    /// Kinetic energy of the particles.
    pub kinetic: f64,
    /// Internal (thermal) energy of the particles.
    pub thermal: f64,
    /// Magnetic energy of the grid field, `Σ ΔV B²/2` (magnetic scenes only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub magnetic: Option<f64>,
    /// Their sum.
    pub total: f64,
}

/// `∇·B` and magnetic energy over a magnetic run.
#[derive(Debug, Clone, Serialize)]
pub struct MagneticSummary {
    /// Largest `max |∇·B| Δ / max |B|` over every field of the run.
    pub div_b_max_rel: f64,
    /// Largest `rms(∇·B) Δ / rms |B|` over the run.
    pub div_b_l2_rel: f64,
    /// `max |∇·B| Δ / max |B|` of the final field.
    pub div_b_final_max_rel: f64,
    /// Magnetic energy of the first field.
    pub magnetic_energy_initial: f64,
    /// Magnetic energy of the final field.
    pub magnetic_energy_final: f64,
    /// Final over initial.
    pub magnetic_energy_ratio: f64,
    /// The strategy's own counters (remaps, Poisson iterations, ...).
    pub counters: BTreeMap<String, f64>,
}

/// One row of `history.csv`.
#[derive(Debug, Clone, Copy)]
struct HistoryRow {
    step: u64,
    time: f64,
    dt: f64,
    totals: Totals,
    energy_rel: f64,
    min_density: f64,
    min_pressure: f64,
    wall: f64,
    div_b: Option<crate::mhd::DivergenceMeasure>,
}

const HISTORY_HEADER: &str = "step,time,dt,mass,momentum_x,momentum_y,kinetic_energy,internal_energy,total_energy,energy_rel_error,min_density,min_pressure,wall_seconds\n";

fn history_csv(rows: &[HistoryRow]) -> String {
    let magnetic = rows.first().is_some_and(|r| r.div_b.is_some());
    let mut s = String::from(HISTORY_HEADER);
    if magnetic {
        s.pop();
        s.push_str(",magnetic_energy,div_b_max_rel,div_b_l2_rel\n");
    }
    for r in rows {
        let t = &r.totals;
        s.push_str(&format!(
            "{},{:.12e},{:.6e},{:.12e},{:.6e},{:.6e},{:.12e},{:.12e},{:.12e},{:.3e},{:.6e},{:.6e},{:.4}\n",
            r.step,
            r.time,
            r.dt,
            t.mass,
            t.momentum_x,
            t.momentum_y,
            t.kinetic,
            t.internal,
            t.energy(),
            r.energy_rel,
            r.min_density,
            r.min_pressure,
            r.wall
        ));
        if let Some(d) = r.div_b {
            s.pop();
            s.push_str(&format!(
                ",{:.12e},{:.3e},{:.3e}\n",
                t.magnetic, d.max_rel, d.l2_rel
            ));
        }
    }
    s
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |cause| OutputError::Io {
        path: path.display().to_string(),
        cause,
    }
}

/// The name of snapshot `k` of a series (`fields`, `particles`, or a
/// picture field) with extension `ext`: `<stem>_NNNN.<ext>` (four digits or
/// more).
fn snapshot_name(stem: &str, k: usize, ext: &str) -> String {
    format!("{stem}_{k:04}.{ext}")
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
fn clear_earlier_run(dir: &Path) -> Result<(), OutputError> {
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

/// Writes the snapshot files of the current state.
#[derive(Debug)]
struct Snapshots {
    dir: PathBuf,
    count: usize,
    /// Simulated time of the last snapshot written.
    last_time: Option<f64>,
    fields: PvdCollection,
    particles: PvdCollection,
}

impl Snapshots {
    fn new(dir: &Path) -> Snapshots {
        Snapshots {
            dir: dir.to_path_buf(),
            count: 0,
            last_time: None,
            fields: PvdCollection::new(),
            particles: PvdCollection::new(),
        }
    }

    fn write(&mut self, sim: &Simulation, scn: &Scenario) -> Result<(), OutputError> {
        let out = &scn.output;
        let g = &sim.grid;
        let s = &sim.state;
        let k = self.count;
        let (nx, ny) = (g.x.n, g.y.n);
        let rho = g.interior(&s.rho);
        let p = g.interior(&s.p);
        let e = g.interior(&s.e);
        let (bx, by) = match &s.magnetic {
            Some(b) => (g.interior(&b.x), g.interior(&b.y)),
            None => (Vec::new(), Vec::new()),
        };
        let pb: Vec<f64> = bx
            .iter()
            .zip(&by)
            .map(|(a, b)| 0.5 * (a * a + b * b))
            .collect();
        // Cell velocity: mean of the four corner nodes.
        let nxn = g.x.len(Stagger::Node);
        let (mut cu, mut cv) = (Vec::with_capacity(nx * ny), Vec::with_capacity(nx * ny));
        for j in g.y.canonical(Stagger::Cell) {
            for i in g.x.canonical(Stagger::Cell) {
                let n = j * nxn + i;
                let corners = [n, n + 1, n + nxn, n + nxn + 1];
                cu.push(corners.iter().map(|&c| s.node_u[c]).sum::<f64>() / 4.0);
                cv.push(corners.iter().map(|&c| s.node_v[c]).sum::<f64>() / 4.0);
            }
        }
        let fmt_err = |path: &Path, reason: String| OutputError::Format {
            path: path.display().to_string(),
            reason,
        };
        if out.vtk {
            let name = snapshot_name("fields", k, "vti");
            let path = self.dir.join(&name);
            let mut fields = vec![
                NamedField {
                    name: "density",
                    data: FieldData::Scalar(&rho),
                },
                NamedField {
                    name: "pressure",
                    data: FieldData::Scalar(&p),
                },
                NamedField {
                    name: "specific_energy",
                    data: FieldData::Scalar(&e),
                },
                NamedField {
                    name: "velocity",
                    data: FieldData::Vector2(&cu, &cv),
                },
            ];
            if s.magnetic.is_some() {
                fields.push(NamedField {
                    name: "magnetic_field",
                    data: FieldData::Vector2(&bx, &by),
                });
            }
            let bytes = image_data(
                [g.x.lo, g.y.lo],
                [g.x.d, g.y.d],
                [nx, ny],
                &fields,
                &[],
                sim.time,
            )
            .map_err(|e| fmt_err(&path, e.to_string()))?;
            write_atomic(&path, &bytes).map_err(io_err(&path))?;
            self.fields.push(sim.time, &name, 0);
            let pvd = self.dir.join("fields.pvd");
            write_atomic(&pvd, &self.fields.to_xml()).map_err(io_err(&pvd))?;
        }
        if out.particles {
            let pt = &sim.particles;
            let name = snapshot_name("particles", k, "vtp");
            let path = self.dir.join(&name);
            let mut fields = vec![
                NamedField {
                    name: "velocity",
                    data: FieldData::Vector2(&pt.u, &pt.v),
                },
                NamedField {
                    name: "mass",
                    data: FieldData::Scalar(&pt.m),
                },
                NamedField {
                    name: "specific_energy",
                    data: FieldData::Scalar(&pt.e),
                },
            ];
            for (cname, col) in pt.columns() {
                fields.push(NamedField {
                    name: cname,
                    data: FieldData::Scalar(col),
                });
            }
            let bytes = poly_points(&pt.x, &pt.y, &fields, sim.time)
                .map_err(|e| fmt_err(&path, e.to_string()))?;
            write_atomic(&path, &bytes).map_err(io_err(&path))?;
            self.particles.push(sim.time, &name, 0);
            let pvd = self.dir.join("particles.pvd");
            write_atomic(&pvd, &self.particles.to_xml()).map_err(io_err(&pvd))?;
        }
        if out.png {
            let speed: Vec<f64> = cu.iter().zip(&cv).map(|(a, b)| a.hypot(*b)).collect();
            for field in &out.pictures {
                let (values, label): (&[f64], &str) = match field.as_str() {
                    "density" => (&rho, "density"),
                    "pressure" => (&p, "pressure"),
                    "specific_energy" => (&e, "specific internal energy"),
                    "speed" => (&speed, "speed"),
                    "velocity_x" => (&cu, "velocity x"),
                    "velocity_y" => (&cv, "velocity y"),
                    // Validated: magnetic pictures only in magnetic scenes.
                    "magnetic_x" if s.magnetic.is_some() => (&bx, "magnetic field x"),
                    "magnetic_y" if s.magnetic.is_some() => (&by, "magnetic field y"),
                    "magnetic_pressure" if s.magnetic.is_some() => (&pb, "magnetic pressure B²/2"),
                    _ => continue,
                };
                let path = self.dir.join(snapshot_name(field, k, "png"));
                let title = format!("{}: {label}, t = {:.4}", scn.name, sim.time);
                let bytes = field_png(&FieldPicture {
                    title: &title,
                    nx,
                    ny,
                    values,
                    extent: [g.x.lo, g.x.hi(), g.y.lo, g.y.hi()],
                    colorbar_label: label,
                    range: None,
                })
                .map_err(|e| fmt_err(&path, e.to_string()))?;
                write_atomic(&path, &bytes).map_err(io_err(&path))?;
            }
        }
        self.count += 1;
        self.last_time = Some(sim.time);
        Ok(())
    }
}

fn plugin_configs(scn: &Scenario) -> BTreeMap<String, serde_json::Value> {
    let mut m = BTreeMap::new();
    let mut put = |k: &str, v: serde_json::Result<serde_json::Value>| {
        if let Ok(v) = v {
            m.insert(k.to_string(), v);
        }
    };
    put("problem", serde_json::to_value(&scn.problem));
    put("kernel", serde_json::to_value(&scn.kernel));
    put("grid_solver", serde_json::to_value(&scn.grid_solver));
    if let Some(v) = &scn.volume {
        put("volume", serde_json::to_value(v));
    }
    if let Some(v) = &scn.magnetic {
        put("magnetic", serde_json::to_value(v));
    }
    m
}

/// Runs a loaded scenario to its end time and writes its outputs.
pub fn run(loaded: &LoadedScenario, opts: &RunOptions) -> Result<Summary, RunError> {
    with_threads(opts.threads, || run_inner(loaded, opts))
}

/// Runs `f` on a pool of `threads` workers (`None`: the caller's pool when
/// called from inside one, else rayon's default count, `RAYON_NUM_THREADS`
/// or one per core).
///
/// The run loop always executes on a worker thread, so each parallel loop
/// of the step starts without handing its work to another thread first.
/// From the main thread every loop of every step paid that hand-off: the
/// field loop (128×64, 1296 steps, default threads) took 10.1–11.3 s that
/// way against 8.8–9.3 s on a worker.
fn with_threads(
    threads: Option<usize>,
    f: impl FnOnce() -> Result<Summary, RunError> + Send,
) -> Result<Summary, RunError> {
    if threads.is_none() && rayon::current_thread_index().is_some() {
        return f();
    }
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        builder = builder.num_threads(n);
    }
    let pool = builder.build().map_err(|e| {
        let n = threads.unwrap_or_else(rayon::current_num_threads);
        RunError::Threads(n, e.to_string())
    })?;
    pool.install(f)
}

/// [`run`], with a failed simulation returned as its summary (status
/// `failed`, already written): only errors that leave no summary (scenario,
/// output, threads) are `Err`.
pub fn run_to_summary(loaded: &LoadedScenario, opts: &RunOptions) -> Result<Summary, RunError> {
    match run(loaded, opts) {
        Err(RunError::Simulation { summary, .. }) => Ok(*summary),
        other => other,
    }
}

/// A checkpoint a run wrote or resumed from (in `summary.json`).
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct CheckpointNote {
    /// The file (resume with `flipmhd resume FILE`).
    pub file: String,
    /// Steps completed at the checkpoint.
    pub step: u64,
    /// Simulated time at the checkpoint.
    pub time: f64,
    /// Why it was written (`every 100 steps`, `SIGINT`, ...).
    pub reason: String,
}

/// What the run loop keeps between steps besides the simulation: the
/// records that end in `history.csv`, the snapshot series and
/// `summary.json`. A checkpoint saves them in its `run` section.
struct Records {
    initial: Totals,
    particles_initial: usize,
    minima: GridMinima,
    rows: Vec<HistoryRow>,
    snaps: Snapshots,
    step_seconds: f64,
    particle_steps: f64,
    next_out: f64,
    /// Wall seconds of the earlier legs of a resumed run.
    wall_before: f64,
    resumed_from: Vec<CheckpointNote>,
    /// The last checkpoint written (or resumed from).
    checkpoint: Option<CheckpointNote>,
    /// Warnings raised while the run went (a checkpoint that could not be
    /// written); the summary adds those of the end.
    warnings: Vec<String>,
}

const HISTORY_FLOATS: usize = 12;

impl Records {
    fn fresh(sim: &Simulation, scn: &Scenario, dir: &Path) -> Records {
        let out = &scn.output;
        Records {
            initial: totals(sim),
            particles_initial: sim.particles.len(),
            minima: grid_minima(sim),
            rows: Vec::new(),
            snaps: Snapshots::new(dir),
            step_seconds: 0.0,
            particle_steps: 0.0,
            next_out: if out.every > 0.0 {
                out.every.min(scn.time.t_end)
            } else {
                scn.time.t_end
            },
            wall_before: 0.0,
            resumed_from: Vec::new(),
            checkpoint: None,
            warnings: Vec::new(),
        }
    }

    fn save(&self, wall: f64) -> StateSection {
        let mut s = StateSection::new();
        s.put_f64s("initial_totals", &self.initial.to_array());
        s.put_u64("particles_initial", self.particles_initial as u64);
        let m = &self.minima;
        s.put_f64s("minima", &[m.density, m.pressure]);
        s.put_f64s("min_cell_fill", m.cell_fill.as_slice());
        s.put_u64s(
            "history_step",
            &self.rows.iter().map(|r| r.step).collect::<Vec<_>>(),
        );
        let mut h = Vec::with_capacity(HISTORY_FLOATS * self.rows.len());
        let mut div = Vec::new();
        for r in &self.rows {
            h.extend([r.time, r.dt]);
            h.extend(r.totals.to_array());
            h.extend([r.energy_rel, r.min_density, r.min_pressure, r.wall]);
            if let Some(d) = r.div_b {
                div.extend([d.max_rel, d.l2_rel]);
            }
        }
        s.put_f64s("history", &h);
        s.put_f64s("history_div_b", &div);
        s.put_u64("snapshots", self.snaps.count as u64);
        s.put_f64s("snapshot_last_time", self.snaps.last_time.as_slice());
        for (name, pvd) in [
            ("fields", &self.snaps.fields),
            ("particles", &self.snaps.particles),
        ] {
            let (mut times, mut files, mut parts) = (Vec::new(), Vec::new(), Vec::new());
            for (t, f, p) in pvd.entries() {
                times.push(t);
                files.push(f);
                parts.push(p as u64);
            }
            s.put_f64s(&format!("pvd_{name}_time"), &times);
            s.put_text(&format!("pvd_{name}_file"), &files.join("\n"));
            s.put_u64s(&format!("pvd_{name}_part"), &parts);
        }
        s.put_f64("step_seconds", self.step_seconds);
        s.put_f64("particle_steps", self.particle_steps);
        s.put_f64("next_out", self.next_out);
        s.put_f64("wall_seconds", wall);
        s.put_json("resumed_from", &self.resumed_from);
        s.put_json("warnings", &self.warnings);
        s
    }

    fn load(s: &StateSection, dir: &Path, magnetic: bool) -> Result<Records, StateError> {
        let lines = |name: &str, n: usize| -> Result<Vec<String>, StateError> {
            let text = s.text(name)?;
            let v: Vec<String> = if n == 0 {
                Vec::new()
            } else {
                text.split('\n').map(String::from).collect()
            };
            if v.len() != n {
                return Err(StateError::new(
                    name,
                    format!("has {} lines where {n} are listed", v.len()),
                ));
            }
            Ok(v)
        };
        let initial = Totals::from_array(
            s.f64s_of_len("initial_totals", 6)?
                .try_into()
                .expect("six values"),
        );
        let m = s.f64s_of_len("minima", 2)?;
        let minima = GridMinima {
            density: m[0],
            pressure: m[1],
            cell_fill: s.f64s("min_cell_fill")?.first().copied(),
        };
        let steps = s.u64s("history_step")?;
        let h = s.f64s_of_len("history", HISTORY_FLOATS * steps.len())?;
        let div = s.f64s_of_len("history_div_b", if magnetic { 2 * steps.len() } else { 0 })?;
        let rows = steps
            .iter()
            .zip(h.chunks_exact(HISTORY_FLOATS))
            .enumerate()
            .map(|(k, (&step, r))| HistoryRow {
                step,
                time: r[0],
                dt: r[1],
                totals: Totals::from_array(r[2..8].try_into().expect("six values")),
                energy_rel: r[8],
                min_density: r[9],
                min_pressure: r[10],
                wall: r[11],
                div_b: magnetic.then(|| crate::mhd::DivergenceMeasure {
                    max_rel: div[2 * k],
                    l2_rel: div[2 * k + 1],
                }),
            })
            .collect();
        let mut snaps = Snapshots::new(dir);
        snaps.count = s.u64("snapshots")? as usize;
        snaps.last_time = s.f64s("snapshot_last_time")?.first().copied();
        for (name, pvd) in [
            ("fields", &mut snaps.fields),
            ("particles", &mut snaps.particles),
        ] {
            let times = s.f64s(&format!("pvd_{name}_time"))?;
            let files = lines(&format!("pvd_{name}_file"), times.len())?;
            let parts = s.u64s(&format!("pvd_{name}_part"))?;
            if parts.len() != times.len() {
                return Err(StateError::new(
                    format!("pvd_{name}_part"),
                    format!(
                        "has {} values where {} are listed",
                        parts.len(),
                        times.len()
                    ),
                ));
            }
            for ((t, f), p) in times.iter().zip(&files).zip(parts) {
                pvd.push(*t, f, *p as usize);
            }
        }
        Ok(Records {
            initial,
            particles_initial: s.u64("particles_initial")? as usize,
            minima,
            rows,
            snaps,
            step_seconds: s.f64("step_seconds")?,
            particle_steps: s.f64("particle_steps")?,
            next_out: s.f64("next_out")?,
            wall_before: s.f64("wall_seconds")?,
            resumed_from: s.json("resumed_from")?,
            checkpoint: None,
            warnings: s.json("warnings")?,
        })
    }
}

fn run_inner(loaded: &LoadedScenario, opts: &RunOptions) -> Result<Summary, RunError> {
    let scn = &loaded.scenario;
    // Refused before any work, and before anything is written.
    check_output_dir(&opts.out_dir, opts.overwrite)?;
    let mut sim = Simulation::new(scn)?;
    // Caught before the first file is written: a signal from someone who
    // saw the run start is never lost (nor does it kill the run half way
    // through its first snapshot).
    let signals = Signals::catch();
    prepare_output_dir(&opts.out_dir)?;
    mark_running(&opts.out_dir, &scn.name)?;
    if opts.overwrite {
        clear_earlier_run(&opts.out_dir)?;
    }
    let mut rec = Records::fresh(&sim, scn, &opts.out_dir);
    let started = Instant::now();
    sim.observe();
    if opts.snapshots {
        rec.snaps.write(&sim, scn)?;
    }
    drive(loaded, opts, sim, rec, started, signals)
}

/// Marks the directory as holding a run in progress, so that a crash or a
/// failed write never leaves an earlier run's summary claiming completion.
fn mark_running(dir: &Path, name: &str) -> Result<(), OutputError> {
    let path = dir.join("summary.json");
    let running = serde_json::json!({"scenario": name, "status": "running"});
    write_atomic(&path, running.to_string().as_bytes()).map_err(io_err(&path))
}

/// How to resume.
#[derive(Debug, Clone, Default)]
pub struct ResumeOptions {
    /// Worker threads (`None`: one per core).
    pub threads: Option<usize>,
    /// Show a progress bar when stderr is a terminal.
    pub progress: bool,
    /// Checkpoint cadence from now on (`None`: the interrupted run's).
    pub checkpoint_every: Option<Interval>,
    /// Stop again, with a checkpoint (see [`RunOptions::stop_after`]: steps
    /// and wall seconds count from this invocation, a time is absolute).
    pub stop_after: Option<Interval>,
    /// Resume even where the directory's summary says the run completed
    /// (its outputs after the checkpoint are then replaced).
    pub overwrite: bool,
    /// Accept a checkpoint written by another build of this version.
    pub allow_other_build: bool,
}

/// Continues a run from a checkpoint (or from the checkpoint in a run's
/// directory), in the directory that holds it. The outputs end as those of
/// an uninterrupted run: the same snapshots, history and summary, bit for
/// bit, except for wall times and the record of the resumption.
pub fn resume(checkpoint: &Path, opts: &ResumeOptions) -> Result<Summary, RunError> {
    with_threads(opts.threads, || resume_inner(checkpoint, opts))
}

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
    let text = serde_json::to_string_pretty(&h.scenario).expect("JSON value serialises");
    let origin = format!("{} (its scenario)", path.display());
    let mut loaded = Scenario::from_text(&text, &origin, &[])?;
    loaded.overrides = h.overrides.clone();
    let mut sim = Simulation::new(&loaded.scenario)?;
    let state_err = |section: &str, error: StateError| CheckpointError::State {
        path: path.display().to_string(),
        section: section.into(),
        error,
    };
    let known = sim.state_sections();
    if let Some(extra) = ck
        .sections
        .keys()
        .find(|k| *k != "run" && !known.contains(&k.as_str()))
    {
        // E.g. a magnetic strategy's state in a scene that has none.
        return Err(state_err(
            extra,
            StateError::new("(section)", "belongs to no component of this scenario"),
        )
        .into());
    }
    sim.load_state(&ck.sections)
        .map_err(|(section, error)| state_err(&section, error))?;
    // The header's summary of the state must be the state's.
    if loaded.scenario.name != h.scenario_name {
        return Err(state_err(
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
    let mut rec = Records::load(
        ck.section(&path, "run")?,
        &dir,
        sim.magnetic_record.is_some(),
    )
    .map_err(|e| state_err("run", e))?;
    let note = CheckpointNote {
        file: path.display().to_string(),
        step: h.step,
        time: h.time,
        reason: h.reason.clone(),
    };
    rec.resumed_from.push(note.clone());
    rec.checkpoint = Some(note);
    let every = match (&opts.checkpoint_every, &h.checkpoint_every) {
        (Some(c), _) => Some(*c),
        (None, Some(spec)) => Some(Interval::parse("--checkpoint-every", spec).map_err(|e| {
            CheckpointError::Damaged {
                path: path.display().to_string(),
                reason: format!("its header's checkpoint interval: {e}"),
            }
        })?),
        (None, None) => None,
    };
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

/// Removes the temporary files of atomic writes that a killed process left
/// (a checkpoint's can be tens of MB), so the directory ends as an
/// uninterrupted run's. Only names of the form `write_atomic` uses for a
/// run's own files are touched.
fn remove_stale_temporaries(dir: &Path) -> Result<(), OutputError> {
    for f in run_files(dir)? {
        let name = f.file_name().unwrap_or_default().to_string_lossy();
        if name.starts_with('.') && name.ends_with(".tmp") {
            std::fs::remove_file(&f).map_err(io_err(&f))?;
        }
    }
    Ok(())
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

/// Writes a checkpoint of the current state; returns its note, or a
/// warning when it could not be written (the run goes on: a checkpoint is
/// insurance, not a result).
fn write_checkpoint(
    loaded: &LoadedScenario,
    opts: &RunOptions,
    sim: &mut Simulation,
    rec: &Records,
    wall: f64,
    reason: String,
) -> Result<CheckpointNote, String> {
    let path = checkpoint::path_in(&opts.out_dir);
    let scn = &loaded.scenario;
    let (step, time) = (sim.step, sim.time);
    let fail = |why: String| {
        format!(
            "the checkpoint at step {step}, t = {time:.6e} ({reason}) could not be written to {}: {why}",
            path.display()
        )
    };
    let mut sections = sim.save_state().map_err(|e| fail(e.to_string()))?;
    sections.insert("run".into(), rec.save(wall));
    let ck = Checkpoint {
        header: checkpoint::Header {
            format: checkpoint::FORMAT,
            flipmhd_version: env!("CARGO_PKG_VERSION").into(),
            build: crate::provenance::build_id(),
            scenario_name: scn.name.clone(),
            scenario: loaded.json.clone(),
            overrides: loaded.overrides.clone(),
            snapshots: opts.snapshots,
            checkpoint_every: opts.checkpoint_every.map(|c| c.spec()),
            step: sim.step,
            time: sim.time,
            t_end: scn.time.t_end,
            reason: reason.clone(),
        },
        sections,
    };
    ck.write(&path).map_err(|e| fail(e.to_string()))?;
    Ok(CheckpointNote {
        file: path.display().to_string(),
        step: sim.step,
        time: sim.time,
        reason,
    })
}

/// Why the loop stopped before the end time.
enum Halt {
    Signal(&'static str),
    Asked(Interval),
}

/// The time loop, from wherever `sim` and `rec` stand, and the final outputs.
fn drive(
    loaded: &LoadedScenario,
    opts: &RunOptions,
    mut sim: Simulation,
    mut rec: Records,
    started: Instant,
    signals: Signals,
) -> Result<Summary, RunError> {
    let scn = &loaded.scenario;
    let threads = rayon::current_num_threads();
    let t_end = scn.time.t_end;
    let out = &scn.output;
    let wall = |rec: &Records| rec.wall_before + started.elapsed().as_secs_f64();
    let bar = if opts.progress && std::io::stderr().is_terminal() {
        let b = indicatif::ProgressBar::new(1000);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:40} {percent:>3}% ETA {eta} {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let eps = 1e-12 * t_end;
    let mut failure: Option<SimulationError> = None;
    let mut halt: Option<Halt> = None;
    let (leg_start_step, mut last_checkpoint) = (sim.step, Instant::now());
    // The particles before the step under way (outside the step's timing).
    struct Good {
        particles: crate::particles::Particles,
        step: u64,
        time: f64,
    }
    let mut good = (out.last_good_state && opts.snapshots).then(|| Good {
        particles: sim.particles.clone(),
        step: sim.step,
        time: sim.time,
    });
    while t_end - sim.time > eps {
        if let Some(s) = signals.caught() {
            halt = Some(Halt::Signal(s));
            break;
        }
        if sim.step >= scn.time.max_steps {
            failure = Some(SimulationError {
                step: sim.step,
                time: sim.time,
                place: "the whole run".into(),
                quantity: "steps".into(),
                value: sim.step as f64,
                hint: "the run needs more than time.max_steps steps: raise it, or check why the time step is so small".into(),
            });
            break;
        }
        let n = sim.particles.len() as f64;
        if let Some(g) = good.as_mut() {
            g.particles.clone_from(&sim.particles);
            (g.step, g.time) = (sim.step, sim.time);
        }
        let time_before = sim.time;
        let t0 = Instant::now();
        // The next step's projection (steps 1, 2), done now so that the
        // observation, the minima and the history see the current state; the
        // next step reuses it.
        let result = sim
            .step(rec.next_out)
            .and_then(|dt| sim.refresh_grid().map(|()| dt));
        rec.step_seconds += t0.elapsed().as_secs_f64();
        let dt = match result {
            Ok(dt) => dt,
            Err(e) => {
                failure = Some(e);
                break;
            }
        };
        rec.particle_steps += n;
        let t_diagnostics = Instant::now();
        let now = grid_minima(&sim);
        rec.minima = rec.minima.min(now);
        sim.observe();
        let done = t_end - sim.time <= eps;
        if sim.step.is_multiple_of(out.history_every) || done {
            let t = totals(&sim);
            let initial = rec.initial;
            rec.rows.push(HistoryRow {
                step: sim.step,
                time: sim.time,
                dt,
                totals: t,
                energy_rel: (t.energy() + sim.outflowed.energy
                    - sim.outflowed.boundary_work
                    - initial.energy())
                    / initial.energy(),
                min_density: now.density,
                min_pressure: now.pressure,
                wall: wall(&rec),
                div_b: sim.magnetic_record.map(|r| r.latest),
            });
        }
        sim.phases.diagnostics += t_diagnostics.elapsed().as_secs_f64();
        if rec.next_out - sim.time <= eps {
            if let Err(e) = sim.refresh_grid() {
                failure = Some(e);
                break;
            }
            rec.minima = rec.minima.min(grid_minima(&sim));
            let t_output = Instant::now();
            if opts.snapshots {
                rec.snaps.write(&sim, scn)?;
            }
            let path = opts.out_dir.join("history.csv");
            write_atomic(&path, history_csv(&rec.rows).as_bytes()).map_err(io_err(&path))?;
            sim.phases.output += t_output.elapsed().as_secs_f64();
            rec.next_out = if out.every > 0.0 {
                (rec.next_out + out.every).min(t_end)
            } else {
                t_end
            };
        }
        bar.set_position((1000.0 * sim.time / t_end) as u64);
        bar.set_message(format!("step {} t = {:.4e}", sim.step, sim.time));
        if done {
            break;
        }
        let stop = opts.stop_after.filter(|s| {
            s.reached(
                sim.step - leg_start_step,
                sim.time,
                started.elapsed().as_secs_f64(),
            )
        });
        if let Some(stop) = stop {
            // The stop writes its own checkpoint of this state.
            halt = Some(Halt::Asked(stop));
            break;
        }
        if let Some(every) = opts.checkpoint_every {
            let since = last_checkpoint.elapsed().as_secs_f64();
            if every.due(sim.step, time_before, sim.time, since) {
                let t_output = Instant::now();
                let w = wall(&rec);
                match write_checkpoint(loaded, opts, &mut sim, &rec, w, every.reason()) {
                    Ok(note) => rec.checkpoint = Some(note),
                    Err(w) => rec.warnings.push(w),
                }
                sim.phases.output += t_output.elapsed().as_secs_f64();
                last_checkpoint = Instant::now();
            }
        }
    }
    bar.finish_and_clear();
    drop(signals);
    // A run stopped between two steps (a signal, --stop-after) ends with a
    // checkpoint of the state reached, so `flipmhd resume` continues it.
    let mut final_checkpoint = false;
    if let (Some(h), None) = (&halt, &failure) {
        let reason = match h {
            Halt::Signal(s) => s.to_string(),
            Halt::Asked(i) => format!("--stop-after {}", i.spec()),
        };
        let w = wall(&rec);
        match write_checkpoint(loaded, opts, &mut sim, &rec, w, reason) {
            Ok(note) => {
                rec.checkpoint = Some(note);
                final_checkpoint = true;
            }
            Err(w) => rec.warnings.push(w),
        }
    }
    // A failed run ends with the last good state: the particles from before
    // the failing step, projected again, as its final snapshot.
    let mut last_good: Option<String> = None;
    if let (Some(_), Some(g)) = (&failure, good.take()) {
        sim.replace_particles(g.particles);
        (sim.step, sim.time) = (g.step, g.time);
        if sim.refresh_grid().is_ok() {
            rec.snaps.write(&sim, scn)?;
            let k = rec.snaps.count - 1;
            last_good = Some(format!(
                "the last good state (step {}, t = {:.6e}, before the failing step) is the last snapshot, number {k} ({}, {}){}",
                g.step,
                g.time,
                snapshot_name("fields", k, "vti"),
                snapshot_name("particles", k, "vtp"),
                if sim.magnetic_record.is_some() {
                    "; its particles are exact, its magnetic field is projected from the strategy's state, which may be one step further"
                } else {
                    ""
                }
            ));
        }
    }
    if failure.is_none() {
        match sim.refresh_grid() {
            Ok(()) => rec.minima = rec.minima.min(grid_minima(&sim)),
            Err(e) => failure = Some(e),
        }
    }
    // A stopped run ends on a complete step: its state is written as the
    // last snapshot (unless that time was just written). The checkpoint
    // above was taken first, so a resumed run numbers its snapshots as an
    // uninterrupted one would (and overwrites this one).
    if halt.is_some()
        && failure.is_none()
        && opts.snapshots
        && rec.snaps.last_time.is_none_or(|t| t < sim.time)
    {
        rec.snaps.write(&sim, scn)?;
    }
    let complete = failure.is_none() && halt.is_none();
    // Warnings of every leg: the earlier legs' come with the checkpoint.
    let mut warnings = rec.warnings.clone();
    let errors = if complete {
        sim.problem_errors()
    } else {
        BTreeMap::new()
    };
    warnings.extend(
        errors
            .iter()
            .filter(|(_, v)| !v.is_finite())
            .map(|(k, v)| format!("error measure `{k}` is {v}: the problem could not compute it (for a fitted rate, check that its fit_window and fit_growth are reached within the run)")),
    );
    let counters = sim.magnetic_counters();
    if let Some(&n) = counters.get("remaps_from_last_field") {
        if n > 0.0 {
            warnings.push(format!("the moving grid could not be inverted {n} times when it was remapped: those remaps restarted from the previous step's field (one step of advection of A_z lost each time); lower the CFL number or remap earlier (magnetic.remap)"));
        }
    }
    warnings.extend(last_good);
    if sim.magnetic_record.is_some() && sim.open_boundaries {
        warnings.push("energy_rel does not account the Poynting flux through outflow sides (nor the Lorentz force's work there): in this magnetic scene it is not a conservation check".into());
    }
    let step_seconds = rec.step_seconds;
    let summary = Summary {
        warnings,
        scenario: scn.name.clone(),
        status: match (&failure, &halt) {
            (Some(_), _) => "failed",
            (None, Some(Halt::Signal(_))) => "interrupted",
            (None, Some(Halt::Asked(_))) => "stopped",
            (None, None) => "completed",
        }
        .into(),
        failure: failure.as_ref().map(|e| e.to_string()),
        overrides: loaded.overrides.clone(),
        plugins: plugin_configs(scn),
        steps: sim.step,
        t_end,
        time: sim.time,
        wall_seconds: wall(&rec),
        step_seconds,
        particles: sim.particles.len(),
        particles_initial: rec.particles_initial,
        cells: sim.grid.cells(),
        threads,
        particle_steps_per_second: rec.particle_steps / step_seconds.max(1e-12),
        cell_steps_per_second: sim.step as f64 * sim.grid.cells() as f64 / step_seconds.max(1e-12),
        conservation: conservation(&sim, &rec.initial),
        health: Health {
            min_density: rec.minima.density,
            min_pressure: rec.minima.pressure,
            min_cell_fill: rec.minima.cell_fill,
            floors_used: sim.floor_counts.total(),
            floors: sim.floor_counts,
            limiters_used: sim.limiter_uses(),
            solver: sim.solver_counters(),
        },
        errors,
        primary_error: sim.primary_error().map(String::from),
        phases: sim.phases,
        energy: {
            let t = totals(&sim);
            EnergySplit {
                kinetic: t.kinetic,
                thermal: t.internal,
                magnetic: sim.state.magnetic.is_some().then_some(t.magnetic),
                total: t.energy(),
            }
        },
        magnetic: sim.magnetic_record.map(|r| MagneticSummary {
            div_b_max_rel: r.max_rel,
            div_b_l2_rel: r.l2_rel,
            div_b_final_max_rel: r.latest.max_rel,
            magnetic_energy_initial: r.energy_initial,
            magnetic_energy_final: r.energy,
            magnetic_energy_ratio: if r.energy_initial > 0.0 {
                r.energy / r.energy_initial
            } else {
                f64::NAN
            },
            counters: sim.magnetic_counters(),
        }),
        checkpoint: rec.checkpoint.clone(),
        resumed_from: rec.resumed_from.clone(),
    };
    let hist = opts.out_dir.join("history.csv");
    write_atomic(&hist, history_csv(&rec.rows).as_bytes()).map_err(io_err(&hist))?;
    let path = opts.out_dir.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).expect("summary serialises");
    write_atomic(&path, text.as_bytes()).map_err(io_err(&path))?;
    let resume_with = |c: &Option<CheckpointNote>| {
        match c {
        Some(c) if final_checkpoint => format!("flipmhd resume {}", c.file),
        Some(c) => format!(
            "flipmhd resume {} (the state reached could not be checkpointed, see the summary's warnings: this earlier checkpoint, of step {}, repeats the steps after it)",
            c.file, c.step
        ),
        None => "nothing: no checkpoint could be written (see the summary's warnings)".into(),
    }
    };
    match (failure, halt) {
        (Some(error), _) => Err(RunError::Simulation {
            error: Box::new(error),
            summary_path: path.display().to_string(),
            summary: Box::new(summary),
        }),
        (None, Some(Halt::Signal(signal))) => Err(RunError::Interrupted {
            signal: signal.into(),
            step: sim.step,
            time: sim.time,
            summary_path: path.display().to_string(),
            resume: resume_with(&rec.checkpoint),
        }),
        (None, Some(Halt::Asked(_))) => Err(RunError::Stopped {
            checkpointed: final_checkpoint,
            step: sim.step,
            time: sim.time,
            summary_path: path.display().to_string(),
            resume: resume_with(&rec.checkpoint),
        }),
        (None, None) => Ok(summary),
    }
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
