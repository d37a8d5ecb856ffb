//! `session.json`, the manifest of a session folder, and the names of the
//! folder's files: what the session is (participant, protocol and its
//! sha256, source, tracking parameters, seeds, software), where it stands,
//! and the damaged ranges found on reopening.

use super::*;

pub const MANIFEST_FILE: &str = "session.json";
pub const EVENTS_FILE: &str = "events.csv";
pub const SURVEYS_FILE: &str = "surveys.csv";
pub const CALIBRATIONS_FILE: &str = "calibrations.csv";
pub const TRIALS_FILE: &str = "trials.csv";
/// The copy of the session's protocol script kept in its folder.
pub const PROTOCOL_COPY_FILE: &str = "protocol.toml";
/// Layout version written in every manifest.
pub const MANIFEST_FORMAT: &str = "smg-session/1";

/// Where the session stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SessionStatus {
    InProgress,
    Completed,
    Aborted,
}

/// The program that wrote the session.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Software {
    pub name: String,
    pub version: String,
}

impl Software {
    /// This build of smg.
    pub fn this() -> Software {
        Software {
            name: env!("CARGO_PKG_NAME").into(),
            version: env!("CARGO_PKG_VERSION").into(),
        }
    }
}

/// The protocol script a session follows, with the sha256 of its bytes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProtocolRef {
    pub path: String,
    /// Lower-case hex sha256 of the file's bytes.
    pub sha256: String,
}

impl ProtocolRef {
    /// Read the protocol file at `path` and hash it.
    pub fn from_file(path: &Path) -> Result<ProtocolRef, StoreError> {
        let bytes = fs::read(path).map_err(io_error("read protocol file", path))?;
        Ok(ProtocolRef {
            path: path.display().to_string(),
            sha256: sha256_hex(&bytes),
        })
    }
}

/// Lower-case hex sha256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// A region of interest in source pixels (the frames layer's, stored as is).
pub use crate::frames::Roi;

/// The frame source of a session.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SourceRef {
    /// Source URI as given (`synthetic:seed=3`, `video:PATH`, `igtl://…`).
    pub uri: String,
    pub roi: Option<Roi>,
}

/// A protocol step, as the engine numbers and names it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepRef {
    pub index: usize,
    pub id: String,
}

/// A cut row (the trace of a crash mid-write) found in one of the session's
/// CSV files. The bytes stay in the file; readers leave them out.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DamagedRange {
    /// File name in the session folder.
    pub file: String,
    /// Byte offset of the cut row.
    pub offset: u64,
    /// Bytes left out: the cut row, plus the newline added after it when
    /// the file was reopened for appending (none for per-frame files, which
    /// are never appended to again).
    pub len: u64,
    /// 1-based line the cut row starts on.
    pub line: u64,
    pub found_at: DateTime<Utc>,
}

impl DamagedRange {
    pub(super) fn bytes(&self) -> Range<u64> {
        self.offset..self.offset + self.len
    }
}

/// `session.json`: who, what, with which software, protocol, source and
/// parameters, and where the session stands.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Layout version, [`MANIFEST_FORMAT`].
    pub format: String,
    pub participant: Label,
    pub session: u32,
    /// Cohort code of the intake survey (`sci` or `uninjured` in the paper's
    /// study).
    pub cohort: String,
    pub investigator: String,
    pub status: SessionStatus,
    pub started_at: DateTime<Utc>,
    pub ended_at: Option<DateTime<Utc>>,
    pub software: Software,
    pub protocol: ProtocolRef,
    pub source: SourceRef,
    /// Every tracking parameter, as the tracking module serializes them.
    pub tracking: serde_json::Value,
    /// Every random seed used (trajectories, simulated participant…).
    pub seeds: BTreeMap<String, u64>,
    /// Trajectory segment ids: the per-segment columns of `trials.csv`
    /// (`mae_<id>`, `rmse_<id>`).
    pub trial_segments: Vec<String>,
    /// The step the session is at, for resume.
    pub current_step: Option<StepRef>,
    /// Wall-clock time of every reopening after the session's process ended.
    pub resumes: Vec<DateTime<Utc>>,
    /// Cut rows found in the CSV files; readers leave them out.
    pub damaged: Vec<DamagedRange>,
}

/// What a new session records about itself.
#[derive(Debug, Clone, PartialEq)]
pub struct NewSession {
    pub participant: Label,
    pub cohort: String,
    pub investigator: String,
    pub protocol: ProtocolRef,
    pub source: SourceRef,
    pub tracking: serde_json::Value,
    pub seeds: BTreeMap<String, u64>,
    /// Segment ids of the 1-D trajectory, as the protocol names them
    /// (ASCII letters, digits and `_`, 1–32 characters).
    pub trial_segments: Vec<String>,
    pub started_at: DateTime<Utc>,
}
