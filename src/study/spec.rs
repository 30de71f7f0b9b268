//! The study file: its variants, its cases with their resolution ladders
//! and peers, read and checked.

use crate::error::ScenarioError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A study file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudySpec {
    /// Name (default output directory `runs/study_<name>/`).
    pub name: String,
    /// What the study asks, written at the top of the report.
    #[serde(default)]
    pub description: String,
    /// Overrides applied to every run (dotted path → JSON value).
    #[serde(default)]
    pub set: BTreeMap<String, serde_json::Value>,
    /// The variants compared in every case.
    pub variants: Vec<VariantSpec>,
    /// The problems.
    pub cases: Vec<CaseSpec>,
}

/// One variant: a name and its overrides.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariantSpec {
    /// Name in tables and legends.
    pub name: String,
    /// Overrides (dotted path → JSON value; an object replaces the whole
    /// entry, e.g. `"magnetic": {"type": "uncleaned"}`).
    #[serde(default)]
    pub set: BTreeMap<String, serde_json::Value>,
}

/// One case: a base scenario and its resolution ladders.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseSpec {
    /// Name (default: the scenario's name).
    #[serde(default)]
    pub name: Option<String>,
    /// Scenario file, relative to the study file.
    pub scenario: PathBuf,
    /// The error measure plotted and fitted (default: the problem's
    /// `primary_error`).
    #[serde(default)]
    pub error: Option<String>,
    /// Overrides for every run of this case (after the study's, before the
    /// variant's).
    #[serde(default)]
    pub set: BTreeMap<String, serde_json::Value>,
    /// How a rung given as a number of cells sets the grid: `xy` (default)
    /// sets `grid.nx` and scales `grid.ny` by the same factor; `x` sets
    /// `grid.nx` only; `strip` sets `grid.nx`, keeps `grid.ny` and scales
    /// the domain's y extent so that the cells keep their shape
    /// (quasi-one-dimensional strips, periodic in y: the time step then
    /// follows Δx as it would in one dimension).
    #[serde(default)]
    pub scale: Scale,
    /// Named ladders (`default` is run unless `--ladder` names another).
    pub ladders: BTreeMap<String, Vec<Rung>>,
    /// Target errors for "which variant reaches it fastest" (default: round
    /// values spread over the errors reached).
    #[serde(default)]
    pub targets: Vec<f64>,
    /// Variants of the study this case runs (default: all).
    #[serde(default)]
    pub variants: Option<Vec<String>>,
    /// Published or measured figures of other codes on the same problem
    /// and measure, drawn beside the variants and competing in the
    /// fastest-to-target table.
    #[serde(default)]
    pub peers: Vec<Peer>,
}

/// Another code's errors on a case (for comparison, not run here).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Peer {
    /// Name in tables and legends, e.g. `Athena++`.
    pub name: String,
    /// Where the figures come from.
    pub source: String,
    /// Cells along x of each point.
    pub resolution: Vec<usize>,
    /// The case's error measure at each point.
    pub error: Vec<f64>,
    /// Wall seconds of each point (empty: not known; the point is then
    /// drawn against resolution only).
    #[serde(default)]
    pub wall_seconds: Vec<f64>,
}

/// How a numeric rung scales the grid.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Scale {
    /// `grid.nx = n`, `grid.ny` scaled with it.
    #[default]
    Xy,
    /// `grid.nx = n` only.
    X,
    /// `grid.nx = n`, `grid.ny` kept, the y extent scaled with `1/n`.
    Strip,
}

/// One rung of a ladder: cells along x, or explicit overrides.
#[derive(Debug, Clone)]
pub enum Rung {
    /// Cells along x.
    Cells(usize),
    /// Overrides (dotted path → JSON value).
    Set(BTreeMap<String, serde_json::Value>),
}

impl<'de> Deserialize<'de> for Rung {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        match serde_json::Value::deserialize(d)? {
            serde_json::Value::Number(n) if n.as_u64().is_some() => {
                Ok(Rung::Cells(n.as_u64().unwrap_or(0) as usize))
            }
            serde_json::Value::Object(m) => Ok(Rung::Set(m.into_iter().collect())),
            other => Err(D::Error::custom(format!(
                "a rung is a number of cells along x (a positive integer) or an object of overrides such as {{\"grid.nx\": 64}}, not {other}"
            ))),
        }
    }
}

impl StudySpec {
    /// Reads and checks a study file.
    pub fn load(path: &Path) -> Result<StudySpec, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|cause| ScenarioError::Read {
            path: path.display().to_string(),
            cause,
        })?;
        let spec: StudySpec =
            serde_json::from_str(&text).map_err(|e| ScenarioError::Parse {
                origin: path.display().to_string(),
                line: e.line(),
                column: e.column(),
                message: {
                    let m = crate::scenario::serde_message(&e);
                    format!("{m}\n  fix: a study has `name`, `variants` [{{name, set}}] and `cases` [{{scenario, ladders, ...}}]; see docs/studies.md")
                },
            })?;
        spec.validate()?;
        Ok(spec)
    }

    fn validate(&self) -> Result<(), ScenarioError> {
        if self.variants.is_empty() {
            return Err(ScenarioError::invalid(
                "variants",
                "is empty",
                "name at least one variant (it may have no overrides: {\"name\": \"base\"})",
            ));
        }
        if self.cases.is_empty() {
            return Err(ScenarioError::invalid("cases", "is empty", "name at least one case: {\"scenario\": \"../sod.json\", \"ladders\": {\"default\": [64, 128]}}"));
        }
        let mut names: Vec<&str> = self.variants.iter().map(|v| v.name.as_str()).collect();
        names.sort();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(ScenarioError::invalid(
                "variants",
                format!("names `{}` twice", w[0]),
                "give every variant its own name",
            ));
        }
        if names.iter().any(|n| n.trim().is_empty()) {
            return Err(ScenarioError::invalid(
                "variants",
                "has an empty name",
                "name every variant",
            ));
        }
        for (k, c) in self.cases.iter().enumerate() {
            if c.ladders.is_empty() {
                return Err(ScenarioError::invalid(
                    format!("cases[{k}].ladders"),
                    "is empty",
                    "give at least a `default` ladder, e.g. {\"default\": [32, 64]}",
                ));
            }
            for (name, rungs) in &c.ladders {
                if rungs.is_empty() {
                    return Err(ScenarioError::invalid(
                        format!("cases[{k}].ladders.{name}"),
                        "has no rungs",
                        "list at least one resolution",
                    ));
                }
                if rungs.iter().any(|r| matches!(r, Rung::Cells(0))) {
                    return Err(ScenarioError::invalid(
                        format!("cases[{k}].ladders.{name}"),
                        "has a rung of 0 cells",
                        "give cells along x as positive integers",
                    ));
                }
            }
            for t in &c.targets {
                if !(t.is_finite() && *t > 0.0) {
                    return Err(ScenarioError::invalid(
                        format!("cases[{k}].targets"),
                        format!("holds {t}"),
                        "target errors are positive numbers",
                    ));
                }
            }
            for (j, p) in c.peers.iter().enumerate() {
                let field = format!("cases[{k}].peers[{j}]");
                let n = p.resolution.len();
                if n == 0
                    || p.error.len() != n
                    || !(p.wall_seconds.is_empty() || p.wall_seconds.len() == n)
                {
                    return Err(ScenarioError::invalid(
                        field,
                        format!(
                            "has {n} resolutions, {} errors and {} wall times",
                            p.error.len(),
                            p.wall_seconds.len()
                        ),
                        "give one error (and, if known, one wall time) per resolution",
                    ));
                }
                if p.error
                    .iter()
                    .chain(&p.wall_seconds)
                    .any(|v| !(v.is_finite() && *v > 0.0))
                    || p.resolution.contains(&0)
                {
                    return Err(ScenarioError::invalid(
                        field,
                        "holds a value that is not positive",
                        "errors, wall times and resolutions of a peer are positive numbers",
                    ));
                }
            }
            if let Some(vs) = &c.variants {
                for v in vs {
                    if !self.variants.iter().any(|x| &x.name == v) {
                        return Err(ScenarioError::invalid(
                            format!("cases[{k}].variants"),
                            format!("names `{v}`, which is not a variant of the study"),
                            format!("use one of: {}", names.join(", ")),
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}
