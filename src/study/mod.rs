//! Studies: which combination of plugins gives the smallest error for the
//! computing time spent.
//!
//! `flipmhd study STUDY.json` runs every *variant* (a named set of scenario
//! overrides: a plugin choice, a parameter) of every *case* (a base scenario
//! with a resolution ladder) at every rung of the chosen ladder, and writes
//! `results.csv`, `results.json`, `report.md` and, per case, two PNG plots:
//! error against wall seconds and error against resolution. The error
//! measures come from the problem plugins (their `errors`, and the one named
//! by their `primary_error` unless the case names another), so a new problem
//! joins studies with no change here.
//!
//! Each run writes `result.json` into its own directory as soon as it ends;
//! running the same study again into the same directory reuses every run
//! whose effective scenario is unchanged (the fingerprint in `result.json`),
//! so an interrupted study resumes where it stopped.
//!
//! * `spec`: the study file; `plan`: every run it asks for, checked before
//!   any runs; `execute`: running them and writing the study's files.
//! * `rows`: a run's row and the questions tables ask of rows; `results`:
//!   `results.json`.
//! * `fit`: convergence orders and times to a target; `lines`: each
//!   variant's and peer's points in a case.
//! * The files: `csv` (`results.csv`), `plots` (the PNG plots), `report`
//!   (`report.md`).

mod csv;
mod execute;
mod fit;
mod lines;
mod plan;
mod plots;
mod report;
mod results;
mod rows;
mod spec;

pub use csv::results_csv;
pub use execute::{study, StudyOptions, StudyOutcome};
pub use fit::{convergence, fit_loglog, time_to_target, Convergence};
pub(crate) use plan::slug;
pub use plan::{plan, PlannedRun};
pub use report::report;
pub use results::{CaseInfo, StudyResults};
pub(crate) use rows::error_keys;
pub use rows::{RowPlace, StudyRow};
pub use spec::{CaseSpec, Peer, Rung, Scale, StudySpec, VariantSpec};
