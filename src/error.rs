//! Typed errors of the library: scenario input, assembly, and the run itself.

use thiserror::Error;

/// A scenario file (or a command-line override) that cannot be used.
#[derive(Debug, Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario file `{path}`: {cause}\n  fix: check the path and that the file is readable")]
    Read {
        /// Path that was asked for.
        path: String,
        /// Underlying I/O error (in the message, not chained, so it prints once).
        cause: std::io::Error,
    },
    /// The text is not valid JSON, or does not match the scenario schema.
    #[error("{origin}:{line}:{column}: {message}")]
    Parse {
        /// File name (or `<override>`).
        origin: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What serde reported, with hints.
        message: String,
    },
    /// A `--set path=value` override that does not apply.
    #[error("override `{spec}`: {reason}\n  fix: use --set section.field=value with a path that exists in the scenario, e.g. --set grid.nx=512")]
    Override {
        /// The override as given.
        spec: String,
        /// Why it failed.
        reason: String,
    },
    /// A value is out of range or inconsistent with another.
    #[error("invalid scenario: `{field}` {problem}\n  fix: {fix}")]
    Invalid {
        /// Dotted path of the offending field.
        field: String,
        /// What is wrong with it.
        problem: String,
        /// How to fix it.
        fix: String,
    },
}

impl ScenarioError {
    /// Shorthand for [`ScenarioError::Invalid`].
    pub fn invalid(
        field: impl Into<String>,
        problem: impl Into<String>,
        fix: impl Into<String>,
    ) -> Self {
        ScenarioError::Invalid {
            field: field.into(),
            problem: problem.into(),
            fix: fix.into(),
        }
    }
}

/// A simulation that cannot continue: names the step, time, place, quantity and value.
#[derive(Debug, Error, Clone, PartialEq)]
#[error("simulation failed at step {step}, t = {time:.6e}: {quantity} = {value:.6e} at {place}\n  hint: {hint}")]
pub struct SimulationError {
    /// Step number (0-based count of completed steps).
    pub step: u64,
    /// Simulated time at the start of the failing step.
    pub time: f64,
    /// Where: a particle index, a cell, or a node.
    pub place: String,
    /// Which quantity failed.
    pub quantity: String,
    /// Its value.
    pub value: f64,
    /// What to try.
    pub hint: String,
}

/// Errors of writing run outputs.
#[derive(Debug, Error)]
pub enum OutputError {
    /// File system trouble.
    #[error(
        "cannot write `{path}`: {cause}\n  fix: choose a writable output directory with --out DIR"
    )]
    Io {
        /// The path.
        path: String,
        /// The cause.
        cause: std::io::Error,
    },
    /// The output directory already holds a run.
    #[error("`{dir}` already holds a run ({what})\n  fix: pass --overwrite to replace it, or choose another directory with --out DIR")]
    Occupied {
        /// The directory.
        dir: String,
        /// What was found there.
        what: String,
    },
    /// A picture or VTK file could not be produced.
    #[error("cannot produce `{path}`: {reason}")]
    Format {
        /// The path.
        path: String,
        /// The cause.
        reason: String,
    },
}
