//! The results of a study (`results.json`): its cases as run and a row per
//! run.

use super::rows::StudyRow;
use super::spec::Peer;
use serde::{Deserialize, Serialize};

/// A case as run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CaseInfo {
    /// Name.
    pub name: String,
    /// Scenario file as the study names it.
    pub scenario: String,
    /// The error measure named by the study (`None`: the problem's primary).
    pub error: Option<String>,
    /// Target errors named by the study (empty: chosen from the results).
    pub targets: Vec<f64>,
    /// Other codes' figures.
    #[serde(default)]
    pub peers: Vec<Peer>,
}

/// The results file.
#[derive(Debug, Serialize, Deserialize)]
pub struct StudyResults {
    /// Study name.
    pub study: String,
    /// The ladder run.
    pub ladder: String,
    /// The command that made it.
    pub command: String,
    /// flipmhd version.
    pub version: String,
    /// The cases.
    pub cases: Vec<CaseInfo>,
    /// One row per run, in plan order.
    pub rows: Vec<StudyRow>,
}
