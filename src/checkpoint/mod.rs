//! Checkpoints: the whole state of a run at a step boundary, so that
//! `flipmhd resume` continues it bit for bit.
//!
//! A checkpoint file is
//!
//! ```text
//! FLIPMHD CHECKPOINT\n          magic line
//! u64 header length, header     JSON: format, version, build, scenario, step, time, ...
//! u64 payload length, payload   the sections (binary, little-endian)
//! u64 checksum                  FNV-1a of every byte before it
//! ```
//!
//! The payload holds named [`StateSection`]s: the particles, the grid
//! fields, the simulation's counters, the run loop's records, and one per
//! plugin runtime (`grid_solver`, `volume`, `magnetic`, `problem`), each
//! written by the runtime's `save_state`. Floats are stored as their bits,
//! so a restored run continues exactly where it stopped. The file is written
//! atomically (temporary file, fsync, rename): a run killed while writing
//! leaves the previous checkpoint intact.

mod simulation;

use crate::output::atomic::write_atomic;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The first line of every checkpoint file.
pub const MAGIC: &[u8] = b"FLIPMHD CHECKPOINT\n";
/// The layout version this build writes and reads: a file of another
/// layout is refused ([`CheckpointError::Format`]). It goes up with every
/// change of what a section holds.
pub const FORMAT: u32 = 3;
/// The checkpoint's file name in a run's output directory.
pub const FILE_NAME: &str = "checkpoint.flipmhd";

/// A value a component saves: an array of floats, unsigned or signed
/// integers, or a text.
#[derive(Debug, Clone, PartialEq)]
enum Entry {
    F64(Vec<f64>),
    U64(Vec<u64>),
    I64(Vec<i64>),
    Text(String),
}

impl Entry {
    fn kind(&self) -> &'static str {
        match self {
            Entry::F64(_) => "floats",
            Entry::U64(_) => "unsigned integers",
            Entry::I64(_) => "signed integers",
            Entry::Text(_) => "text",
        }
    }
}

/// Why a section could not be restored.
#[derive(Debug, Clone, Error, PartialEq)]
#[error("`{entry}`: {problem}")]
pub struct StateError {
    /// The entry that did not fit.
    pub entry: String,
    /// What was wrong with it.
    pub problem: String,
}

impl StateError {
    /// A state error for `entry`.
    pub fn new(entry: impl Into<String>, problem: impl Into<String>) -> Self {
        StateError {
            entry: entry.into(),
            problem: problem.into(),
        }
    }
}

/// The named values one component saves in a checkpoint (its counters,
/// markers, time series). What a component's `build` recreates from the
/// scenario need not be saved.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StateSection {
    entries: BTreeMap<String, Entry>,
}

impl StateSection {
    /// An empty section.
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether nothing was saved.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The entry names, sorted.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.entries.keys().map(String::as_str)
    }

    /// Saves an array of floats (bit for bit).
    pub fn put_f64s(&mut self, name: &str, values: &[f64]) {
        self.entries
            .insert(name.to_string(), Entry::F64(values.to_vec()));
    }

    /// Saves one float.
    pub fn put_f64(&mut self, name: &str, value: f64) {
        self.put_f64s(name, &[value]);
    }

    /// Saves an array of unsigned integers.
    pub fn put_u64s(&mut self, name: &str, values: &[u64]) {
        self.entries
            .insert(name.to_string(), Entry::U64(values.to_vec()));
    }

    /// Saves one unsigned integer.
    pub fn put_u64(&mut self, name: &str, value: u64) {
        self.put_u64s(name, &[value]);
    }

    /// Saves an array of signed integers.
    pub fn put_i64s(&mut self, name: &str, values: &[i64]) {
        self.entries
            .insert(name.to_string(), Entry::I64(values.to_vec()));
    }

    /// Saves a text.
    pub fn put_text(&mut self, name: &str, value: &str) {
        self.entries
            .insert(name.to_string(), Entry::Text(value.to_string()));
    }

    /// Saves any serialisable value as JSON text (floats round-trip
    /// exactly): for records with strings, such as a list of notes.
    pub fn put_json<T: Serialize>(&mut self, name: &str, value: &T) {
        self.put_text(
            name,
            &serde_json::to_string(value).expect("checkpoint records serialise"),
        );
    }

    /// A value saved with [`put_json`](Self::put_json).
    pub fn json<T: serde::de::DeserializeOwned>(&self, name: &str) -> Result<T, StateError> {
        serde_json::from_str(self.text(name)?)
            .map_err(|e| StateError::new(name, format!("does not parse: {e}")))
    }

    fn get(&self, name: &str) -> Result<&Entry, StateError> {
        self.entries
            .get(name)
            .ok_or_else(|| StateError::new(name, "is missing"))
    }

    fn wrong_kind(name: &str, want: &str, e: &Entry) -> StateError {
        StateError::new(name, format!("holds {}, not {want}", e.kind()))
    }

    /// An array of floats.
    pub fn f64s(&self, name: &str) -> Result<&[f64], StateError> {
        match self.get(name)? {
            Entry::F64(v) => Ok(v),
            e => Err(Self::wrong_kind(name, "floats", e)),
        }
    }

    /// An array of floats of exactly `len` values.
    pub fn f64s_of_len(&self, name: &str, len: usize) -> Result<&[f64], StateError> {
        let v = self.f64s(name)?;
        if v.len() != len {
            return Err(StateError::new(
                name,
                format!("has {} values where this run has {len}", v.len()),
            ));
        }
        Ok(v)
    }

    /// Replaces `target` by the saved array, which must have its length.
    pub fn restore_f64s(&self, name: &str, target: &mut [f64]) -> Result<(), StateError> {
        target.copy_from_slice(self.f64s_of_len(name, target.len())?);
        Ok(())
    }

    /// One float.
    pub fn f64(&self, name: &str) -> Result<f64, StateError> {
        Ok(self.f64s_of_len(name, 1)?[0])
    }

    /// An array of unsigned integers.
    pub fn u64s(&self, name: &str) -> Result<&[u64], StateError> {
        match self.get(name)? {
            Entry::U64(v) => Ok(v),
            e => Err(Self::wrong_kind(name, "unsigned integers", e)),
        }
    }

    /// One unsigned integer.
    pub fn u64(&self, name: &str) -> Result<u64, StateError> {
        match self.u64s(name)? {
            [v] => Ok(*v),
            v => Err(StateError::new(
                name,
                format!("has {} values, not one", v.len()),
            )),
        }
    }

    /// An array of signed integers.
    pub fn i64s(&self, name: &str) -> Result<&[i64], StateError> {
        match self.get(name)? {
            Entry::I64(v) => Ok(v),
            e => Err(Self::wrong_kind(name, "signed integers", e)),
        }
    }

    /// A text.
    pub fn text(&self, name: &str) -> Result<&str, StateError> {
        match self.get(name)? {
            Entry::Text(v) => Ok(v),
            e => Err(Self::wrong_kind(name, "text", e)),
        }
    }
}

/// What the header of a checkpoint says (JSON, readable with `head -c`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Header {
    /// Layout version ([`FORMAT`]).
    pub format: u32,
    /// The `flipmhd` version that wrote it.
    pub flipmhd_version: String,
    /// The build that wrote it (a hash of the executable): only the same
    /// build is guaranteed to continue bit for bit.
    pub build: String,
    /// Scenario name.
    pub scenario_name: String,
    /// The effective scenario (file plus overrides).
    pub scenario: serde_json::Value,
    /// The overrides the run was started with.
    pub overrides: Vec<String>,
    /// Whether the run writes snapshots (VTK, PNG).
    pub snapshots: bool,
    /// The run's checkpoint cadence (`--checkpoint-every`), if any.
    pub checkpoint_every: Option<String>,
    /// Steps completed.
    pub step: u64,
    /// Simulated time reached.
    pub time: f64,
    /// The run's end time.
    pub t_end: f64,
    /// Why it was written: `every 100 steps`, `SIGINT`, ...
    pub reason: String,
}

/// A checkpoint in memory: the header and the sections.
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    /// The header.
    pub header: Header,
    /// The sections by name.
    pub sections: BTreeMap<String, StateSection>,
}

/// A checkpoint that cannot be used.
#[derive(Debug, Error)]
pub enum CheckpointError {
    /// The file could not be read.
    #[error("cannot read checkpoint `{path}`: {cause}\n  fix: check the path (a run writes `<out>/{FILE_NAME}`)")]
    Read {
        /// The path.
        path: String,
        /// The cause.
        cause: std::io::Error,
    },
    /// The file does not start like a checkpoint.
    #[error("`{path}` is not a flipmhd checkpoint (it does not start with the checkpoint header)\n  fix: give the `{FILE_NAME}` a run wrote (with --checkpoint-every, or when it was interrupted)")]
    NotACheckpoint {
        /// The path.
        path: String,
    },
    /// The file was changed or cut after it was written.
    #[error("checkpoint `{path}` is damaged: {reason}\n  fix: it was changed or truncated after it was written; resume from an intact copy, or run the scenario again")]
    Damaged {
        /// The path.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// Written in another layout.
    #[error("checkpoint `{path}` has format {found}; this flipmhd reads format {FORMAT}\n  fix: resume it with the flipmhd version that wrote it ({version})")]
    Format {
        /// The path.
        path: String,
        /// Its format.
        found: u32,
        /// The version that wrote it.
        version: String,
    },
    /// Written by another version or build.
    #[error("checkpoint `{path}` was written by {written}; this is {running}\n  fix: {fix}")]
    Mismatch {
        /// The path.
        path: String,
        /// Who wrote it.
        written: String,
        /// Who is reading it.
        running: String,
        /// What to do.
        fix: String,
    },
    /// A section does not fit the scenario it claims.
    #[error("checkpoint `{path}` does not fit its own scenario: section `{section}`, {error}\n  fix: the checkpoint is inconsistent (edited, or written by a plugin that saves its state differently); resume from another checkpoint, or run the scenario again")]
    State {
        /// The path.
        path: String,
        /// The section.
        section: String,
        /// What did not fit.
        error: StateError,
    },
    /// The output directory holds another run.
    #[error("cannot resume into `{dir}`: {problem}\n  fix: {fix}")]
    Directory {
        /// The directory.
        dir: String,
        /// What is there.
        problem: String,
        /// What to do.
        fix: String,
    },
}

// ---------------------------------------------------------------- encoding

const KIND_F64: u8 = 1;
const KIND_U64: u8 = 2;
const KIND_I64: u8 = 3;
const KIND_TEXT: u8 = 4;

fn put_bytes(out: &mut Vec<u8>, b: &[u8]) {
    out.extend_from_slice(&(b.len() as u64).to_le_bytes());
    out.extend_from_slice(b);
}

fn encode_sections(sections: &BTreeMap<String, StateSection>) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(&(sections.len() as u64).to_le_bytes());
    for (name, s) in sections {
        put_bytes(&mut out, name.as_bytes());
        out.extend_from_slice(&(s.entries.len() as u64).to_le_bytes());
        for (key, e) in &s.entries {
            put_bytes(&mut out, key.as_bytes());
            match e {
                Entry::F64(v) => {
                    out.push(KIND_F64);
                    out.extend_from_slice(&(v.len() as u64).to_le_bytes());
                    for x in v {
                        out.extend_from_slice(&x.to_bits().to_le_bytes());
                    }
                }
                Entry::U64(v) => {
                    out.push(KIND_U64);
                    out.extend_from_slice(&(v.len() as u64).to_le_bytes());
                    for x in v {
                        out.extend_from_slice(&x.to_le_bytes());
                    }
                }
                Entry::I64(v) => {
                    out.push(KIND_I64);
                    out.extend_from_slice(&(v.len() as u64).to_le_bytes());
                    for x in v {
                        out.extend_from_slice(&x.to_le_bytes());
                    }
                }
                Entry::Text(t) => {
                    out.push(KIND_TEXT);
                    put_bytes(&mut out, t.as_bytes());
                }
            }
        }
    }
    out
}

/// A bounds-checked reader of the payload (every length is checked against
/// what is left, so a damaged length never allocates or reads past the end).
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        if n > self.bytes.len() - self.at {
            return Err(format!(
                "a length at byte {} runs past the end of the payload",
                self.at
            ));
        }
        let s = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }

    fn u64(&mut self) -> Result<u64, String> {
        let b = self.take(8)?;
        Ok(u64::from_le_bytes(b.try_into().expect("8 bytes")))
    }

    fn len(&mut self, item: usize) -> Result<usize, String> {
        let n = self.u64()?;
        match usize::try_from(n) {
            Ok(n) if n.checked_mul(item).is_some_and(|b| b <= self.bytes.len()) => Ok(n),
            _ => Err(format!("an impossible length {n} at byte {}", self.at - 8)),
        }
    }

    fn text(&mut self) -> Result<String, String> {
        let n = self.len(1)?;
        String::from_utf8(self.take(n)?.to_vec()).map_err(|_| "a name is not UTF-8".to_string())
    }
}

fn decode_sections(bytes: &[u8]) -> Result<BTreeMap<String, StateSection>, String> {
    let mut r = Reader { bytes, at: 0 };
    let mut sections = BTreeMap::new();
    for _ in 0..r.len(1)? {
        let name = r.text()?;
        let mut s = StateSection::new();
        for _ in 0..r.len(1)? {
            let key = r.text()?;
            let kind = r.take(1)?[0];
            let words = |r: &mut Reader| -> Result<Vec<[u8; 8]>, String> {
                let n = r.len(8)?;
                Ok(r.take(8 * n)?
                    .chunks_exact(8)
                    .map(|c| c.try_into().expect("8 bytes"))
                    .collect())
            };
            let e = match kind {
                KIND_F64 => Entry::F64(
                    words(&mut r)?
                        .into_iter()
                        .map(|w| f64::from_bits(u64::from_le_bytes(w)))
                        .collect(),
                ),
                KIND_U64 => {
                    Entry::U64(words(&mut r)?.into_iter().map(u64::from_le_bytes).collect())
                }
                KIND_I64 => {
                    Entry::I64(words(&mut r)?.into_iter().map(i64::from_le_bytes).collect())
                }
                KIND_TEXT => Entry::Text(r.text()?),
                k => return Err(format!("entry `{name}.{key}` has an unknown kind {k}")),
            };
            if s.entries.insert(key.clone(), e).is_some() {
                return Err(format!("entry `{name}.{key}` appears twice"));
            }
        }
        if sections.insert(name.clone(), s).is_some() {
            return Err(format!("section `{name}` appears twice"));
        }
    }
    if r.at != bytes.len() {
        return Err(format!(
            "{} bytes follow the last section",
            bytes.len() - r.at
        ));
    }
    Ok(sections)
}

impl Checkpoint {
    /// The file's bytes: magic, header, payload, checksum.
    pub fn to_bytes(&self) -> Vec<u8> {
        let header = serde_json::to_vec_pretty(&self.header).expect("header serialises");
        let payload = encode_sections(&self.sections);
        let mut out = Vec::with_capacity(MAGIC.len() + header.len() + payload.len() + 24);
        out.extend_from_slice(MAGIC);
        put_bytes(&mut out, &header);
        put_bytes(&mut out, &payload);
        let sum = crate::provenance::fnv1a(&out);
        out.extend_from_slice(&sum.to_le_bytes());
        out
    }

    /// Parses a file's bytes, checking the magic line, the checksum and the
    /// layout (`path` names the file in errors). Version and build are not
    /// checked here: see [`Checkpoint::check_origin`].
    pub fn from_bytes(bytes: &[u8], path: &str) -> Result<Checkpoint, CheckpointError> {
        if !bytes.starts_with(MAGIC) {
            return Err(CheckpointError::NotACheckpoint { path: path.into() });
        }
        let damaged = |reason: String| CheckpointError::Damaged {
            path: path.into(),
            reason,
        };
        if bytes.len() < MAGIC.len() + 24 {
            return Err(damaged(format!("it is only {} bytes long", bytes.len())));
        }
        let (body, sum) = bytes.split_at(bytes.len() - 8);
        let stored = u64::from_le_bytes(sum.try_into().expect("8 bytes"));
        let computed = crate::provenance::fnv1a(body);
        if stored != computed {
            return Err(damaged(format!(
                "its checksum is {stored:016x} but its contents hash to {computed:016x} (changed, or cut short)"
            )));
        }
        let mut r = Reader {
            bytes: body,
            at: MAGIC.len(),
        };
        let header_bytes = r.len(1).and_then(|n| r.take(n)).map_err(damaged)?;
        let value: serde_json::Value = serde_json::from_slice(header_bytes)
            .map_err(|e| damaged(format!("its header is not JSON: {e}")))?;
        let format = value["format"].as_u64().unwrap_or(0) as u32;
        if format != FORMAT {
            return Err(CheckpointError::Format {
                path: path.into(),
                found: format,
                version: value["flipmhd_version"]
                    .as_str()
                    .unwrap_or("unknown")
                    .to_string(),
            });
        }
        let header: Header = serde_json::from_value(value)
            .map_err(|e| damaged(format!("its header does not parse: {e}")))?;
        let payload = r.len(1).and_then(|n| r.take(n)).map_err(damaged)?;
        if r.at != body.len() {
            return Err(damaged("bytes follow the payload".into()));
        }
        let sections = decode_sections(payload).map_err(damaged)?;
        Ok(Checkpoint { header, sections })
    }

    /// Reads and checks a checkpoint file (its first line first, so that a
    /// large file of another kind is refused without reading it whole).
    pub fn read(path: &Path) -> Result<Checkpoint, CheckpointError> {
        use std::io::Read;
        let read_err = |cause| CheckpointError::Read {
            path: path.display().to_string(),
            cause,
        };
        let mut file = std::fs::File::open(path).map_err(read_err)?;
        let mut bytes = Vec::new();
        (&mut file)
            .take(MAGIC.len() as u64)
            .read_to_end(&mut bytes)
            .map_err(read_err)?;
        if bytes != MAGIC {
            return Err(CheckpointError::NotACheckpoint {
                path: path.display().to_string(),
            });
        }
        file.read_to_end(&mut bytes).map_err(read_err)?;
        Self::from_bytes(&bytes, &path.display().to_string())
    }

    /// Writes the checkpoint atomically.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        write_atomic(path, &self.to_bytes())
    }

    /// Refuses a checkpoint written by another version of flipmhd, or (unless
    /// `allow_other_build`) by another build of this version: only the build
    /// that wrote a checkpoint is guaranteed to continue it bit for bit.
    pub fn check_origin(
        &self,
        path: &Path,
        allow_other_build: bool,
    ) -> Result<(), CheckpointError> {
        let h = &self.header;
        let version = env!("CARGO_PKG_VERSION");
        let path = path.display().to_string();
        if h.flipmhd_version != version {
            return Err(CheckpointError::Mismatch {
                path,
                written: format!("flipmhd {}", h.flipmhd_version),
                running: format!("flipmhd {version}"),
                fix: format!(
                    "resume it with flipmhd {} (the state a plugin saves may differ between versions), or run the scenario again",
                    h.flipmhd_version
                ),
            });
        }
        let build = crate::provenance::build_id();
        if h.build != build && !allow_other_build {
            return Err(CheckpointError::Mismatch {
                path,
                written: format!("build {} of flipmhd {version}", h.build),
                running: format!("build {build}"),
                fix: "resume it with the executable that wrote it, or pass --allow-other-build to continue anyway (the continuation is then not guaranteed to match an uninterrupted run bit for bit)".into(),
            });
        }
        Ok(())
    }

    /// A section, or an error naming it.
    pub fn section(&self, path: &Path, name: &str) -> Result<&StateSection, CheckpointError> {
        self.sections
            .get(name)
            .ok_or_else(|| CheckpointError::State {
                path: path.display().to_string(),
                section: name.into(),
                error: StateError::new("(section)", "is missing"),
            })
    }
}

/// An interval of steps, simulated time or wall seconds: how often a run
/// writes checkpoints (`--checkpoint-every`), or when it stops
/// (`--stop-after`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Interval {
    /// Steps.
    Steps(u64),
    /// Simulated time.
    Time(f64),
    /// Wall seconds.
    Wall(f64),
}

impl Interval {
    /// Parses `N` or `steps=N`, `time=T`, `wall=SECONDS`; `flag` names
    /// the option in errors.
    pub fn parse(flag: &str, spec: &str) -> Result<Self, String> {
        let bad = |why: &str| {
            format!("{flag} `{spec}`: {why}\n  fix: give a step count (`500` or `steps=500`), a simulated time (`time=0.1`) or wall seconds (`wall=600`)")
        };
        let (kind, value) = spec.split_once('=').unwrap_or(("steps", spec));
        match kind.trim() {
            "steps" => match value.trim().parse::<u64>() {
                Ok(n) if n > 0 => Ok(Interval::Steps(n)),
                _ => Err(bad("the step count must be a whole number ≥ 1")),
            },
            "time" | "wall" => match value.trim().parse::<f64>() {
                Ok(t) if t.is_finite() && t > 0.0 => Ok(if kind.trim() == "time" {
                    Interval::Time(t)
                } else {
                    Interval::Wall(t)
                }),
                _ => Err(bad("the interval must be a positive number")),
            },
            _ => Err(bad("unknown kind")),
        }
    }

    /// The canonical spelling ([`parse`](Self::parse) reads it back).
    pub fn spec(&self) -> String {
        match self {
            Interval::Steps(n) => format!("steps={n}"),
            Interval::Time(t) => format!("time={t}"),
            Interval::Wall(s) => format!("wall={s}"),
        }
    }

    /// For `--stop-after`: whether a run that has made `steps` steps and
    /// `wall` seconds since it (re)started, now at simulated `time`, should
    /// stop (a time is reached when the run gets to it: it is absolute).
    pub fn reached(&self, steps: u64, time: f64, wall: f64) -> bool {
        match *self {
            Interval::Steps(n) => steps >= n,
            Interval::Time(t) => time >= t,
            Interval::Wall(s) => wall >= s,
        }
    }

    /// For `--checkpoint-every`: whether a checkpoint is due after a step that took the run from
    /// `(step - 1, time_before)` to `(step, time)`, `wall` seconds after
    /// the last checkpoint (or the start of this leg).
    pub fn due(&self, step: u64, time_before: f64, time: f64, wall: f64) -> bool {
        match *self {
            Interval::Steps(n) => step.is_multiple_of(n),
            Interval::Time(dt) => {
                // Multiples crossed, with a relative tolerance so a step that
                // lands on a multiple counts it.
                let k = |t: f64| ((t + 1e-9 * dt) / dt).floor();
                k(time) > k(time_before)
            }
            Interval::Wall(s) => wall >= s,
        }
    }

    /// Why a checkpoint of this cadence was written.
    pub fn reason(&self) -> String {
        match self {
            Interval::Steps(n) => format!("every {n} steps"),
            Interval::Time(t) => format!("every {t} of simulated time"),
            Interval::Wall(s) => format!("every {s} wall seconds"),
        }
    }
}

/// The checkpoint path of an output directory.
pub fn path_in(dir: &Path) -> PathBuf {
    dir.join(FILE_NAME)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Checkpoint {
        let mut s = StateSection::new();
        s.put_f64s("x", &[1.0, -0.0, f64::NAN, f64::MIN_POSITIVE / 3.0, 0.1]);
        s.put_u64("n", 7);
        s.put_i64s("cache", &[-3, 4]);
        s.put_text("files", "a\nb");
        let mut sections = BTreeMap::new();
        sections.insert("particles".to_string(), s);
        sections.insert("empty".to_string(), StateSection::new());
        Checkpoint {
            header: Header {
                format: FORMAT,
                flipmhd_version: env!("CARGO_PKG_VERSION").into(),
                build: "test".into(),
                scenario_name: "t".into(),
                scenario: serde_json::json!({"name": "t"}),
                overrides: vec![],
                snapshots: true,
                checkpoint_every: Some("steps=5".into()),
                step: 3,
                time: 0.1,
                t_end: 1.0,
                reason: "test".into(),
            },
            sections,
        }
    }

    #[test]
    fn round_trip_is_bit_exact() {
        let c = sample();
        let back = Checkpoint::from_bytes(&c.to_bytes(), "mem").unwrap();
        assert_eq!(back.header, c.header);
        let (a, b) = (&c.sections["particles"], &back.sections["particles"]);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(a.f64s("x").unwrap()), bits(b.f64s("x").unwrap()));
        assert_eq!(b.u64("n").unwrap(), 7);
        assert_eq!(b.i64s("cache").unwrap(), &[-3, 4]);
        assert_eq!(b.text("files").unwrap(), "a\nb");
        assert!(back.sections["empty"].is_empty());
    }

    #[test]
    fn every_damaged_byte_and_every_cut_is_refused() {
        let bytes = sample().to_bytes();
        for k in 0..bytes.len() {
            let mut b = bytes.clone();
            b[k] ^= 0x10;
            assert!(Checkpoint::from_bytes(&b, "mem").is_err(), "byte {k}");
        }
        for n in 0..bytes.len() {
            assert!(
                Checkpoint::from_bytes(&bytes[..n], "mem").is_err(),
                "cut {n}"
            );
        }
        let e = Checkpoint::from_bytes(b"{\"name\": 1}", "mem").unwrap_err();
        assert!(e.to_string().contains("not a flipmhd checkpoint"), "{e}");
    }

    #[test]
    fn state_errors_name_the_entry() {
        let c = sample();
        let s = &c.sections["particles"];
        assert!(s
            .f64s("y")
            .unwrap_err()
            .to_string()
            .contains("`y`: is missing"));
        assert!(s
            .u64s("x")
            .unwrap_err()
            .to_string()
            .contains("holds floats"));
        let e = s.f64s_of_len("x", 4).unwrap_err().to_string();
        assert!(e.contains("has 5 values where this run has 4"), "{e}");
    }

    #[test]
    fn cadences_parse_and_fall_due() {
        assert_eq!(
            Interval::parse("--checkpoint-every", "50"),
            Ok(Interval::Steps(50))
        );
        assert_eq!(
            Interval::parse("--checkpoint-every", "time=0.25"),
            Ok(Interval::Time(0.25))
        );
        for bad in ["0", "steps=-1", "time=0", "wall=nan", "hours=2", "x"] {
            let e = Interval::parse("--checkpoint-every", bad).unwrap_err();
            assert!(e.contains("fix:"), "{bad}: {e}");
        }
        for c in [Interval::Steps(3), Interval::Time(0.1), Interval::Wall(2.5)] {
            assert_eq!(Interval::parse("x", &c.spec()), Ok(c));
        }
        let t = Interval::Time(0.1);
        assert!(t.due(5, 0.09, 0.1, 0.0));
        assert!(!t.due(6, 0.1, 0.15, 0.0));
        assert!(t.due(7, 0.15, 0.31, 0.0));
        assert!(Interval::Steps(3).due(6, 0.0, 0.0, 0.0));
        assert!(!Interval::Steps(3).due(7, 0.0, 0.0, 0.0));
    }
}
