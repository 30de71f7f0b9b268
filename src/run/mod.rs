//! A whole run: the time loop, the problem's observations, and every output
//! file (summary, history, VTK fields and particles, PNG pictures), each
//! written atomically.
//!
//! * `start`: [`run`] from a scenario; `resume`: [`resume`](fn@resume) from a
//!   checkpoint. Both execute on a worker pool (`pool`).
//! * `drive`: the time loop, one step and its diagnostics, outputs and
//!   checkpoint at a time; `finish`: how a run ends (final checkpoint,
//!   last good state, summary, outcome).
//! * `records`: what the loop keeps between steps besides the simulation
//!   (saved in checkpoints by `checkpoints`).
//! * The files: `output_dir` (which files are a run's, refusing or
//!   clearing an earlier run), `snapshots` (VTK and PNG), `history`
//!   (`history.csv`), `summary` (`summary.json`).
//! * `options` and `error`: how to run, and why a run did not complete;
//!   `signals`: SIGINT and SIGTERM; `progress`: the progress bar.

mod checkpoints;
mod drive;
mod error;
mod finish;
mod history;
mod options;
mod output_dir;
mod pool;
mod progress;
mod records;
mod resume;
mod signals;
mod snapshots;
mod start;
mod summary;

pub use error::RunError;
pub use options::{ResumeOptions, RunOptions};
pub use output_dir::{check_output_dir, prepare_output_dir};
pub(crate) use progress::progress_bar;
pub use resume::resume;
pub use start::{run, run_to_summary};
pub use summary::{CheckpointNote, EnergySplit, Health, MagneticSummary, Summary};
