//! The crash-safe session data store: one folder per participant and
//! session, `sessions/sub-<label>/ses-<NN>/`, holding `session.json` (the
//! manifest), `events.csv`, `surveys.csv`, `calibrations.csv`, `trials.csv`
//! and one per-frame CSV per trial (every column
//! is in `docs/codebook.md`).
//!
//! The rules it keeps: nothing is ever overwritten (files are created with
//! `create_new` and then only appended to; a repeated trial gets the next run
//! number and a new session the next `ses` number, both chosen by scanning
//! what exists); every row reaches the OS as it is written, and files are
//! fsynced at trial end; the manifest is replaced atomically; labels are
//! validated, so no path leaves the sessions root; headers are checked when
//! a file is reopened; and a session can be reopened after a crash
//! ([`Store::open_existing`]): a cut last row is reported and kept in the
//! file but left out of the data, and a trial that was running is recorded
//! as interrupted.
//!
//! Not responsible for what happens when (the engine decides the steps and
//! the rows) nor for computing metrics ([`super::metrics`]).

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::io;
use std::ops::Range;
use std::path::{Path, PathBuf};

use chrono::{DateTime, Utc};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::csvfile::{io_error, read_csv, sync_dir, write_atomic, Appender, ReadBack};
use super::label::{Label, LabelError};
use super::lock::{LockError, LockOwner, SessionLock};
use super::metrics::TrialErrors;
use super::records::{
    trials_header, CalibrationRow, EventKind, EventRow, FrameRow, SegmentMetric, Stamp, SurveyRow,
    TrialRecord, TrialStatus, CALIBRATIONS_HEADER, EVENTS_HEADER, FRAMES_HEADER, SURVEYS_HEADER,
};

pub const MANIFEST_FILE: &str = "session.json";
pub const EVENTS_FILE: &str = "events.csv";
pub const SURVEYS_FILE: &str = "surveys.csv";
pub const CALIBRATIONS_FILE: &str = "calibrations.csv";
pub const TRIALS_FILE: &str = "trials.csv";
/// The copy of the session's protocol script kept in its folder.
pub const PROTOCOL_COPY_FILE: &str = "protocol.toml";
/// Layout version written in every manifest.
pub const MANIFEST_FORMAT: &str = "smg-session/1";
const FRAMES_SUFFIX: &str = "_frames.csv";

/// What went wrong in the store, always with the file it concerns.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("cannot {op} {}: {source}", path.display())]
    Io {
        op: &'static str,
        path: PathBuf,
        source: io::Error,
    },
    #[error(
        "{}: the header is `{found}` but this store writes `{expected}`; a file with another layout is never appended to",
        path.display()
    )]
    HeaderMismatch {
        path: PathBuf,
        found: String,
        expected: String,
    },
    #[error("{}, line {line}: {message}", path.display())]
    BadRow {
        path: PathBuf,
        line: u64,
        message: String,
    },
    #[error("{}: {message}", path.display())]
    BadManifest { path: PathBuf, message: String },
    #[error("{}: cannot encode a row as CSV: {source}", path.display())]
    Encode { path: PathBuf, source: csv::Error },
    #[error(
        "{}: an earlier write failed part way, so this process appends no more rows to it; reopen the session to continue",
        path.display()
    )]
    Broken { path: PathBuf },
    #[error(
        "trial metrics name segment {name:?}, which is not a segment of this session ({known}); the trial row was not written to {}",
        path.display()
    )]
    UnknownSegment {
        name: String,
        known: String,
        path: PathBuf,
    },
    #[error(
        "segment id {name:?} cannot name columns of {}: segment ids are 1-32 ASCII letters, digits and '_', each used once",
        path.display()
    )]
    BadSegmentId { name: String, path: PathBuf },
    #[error(transparent)]
    Locked(#[from] LockError),
    #[error(
        "{}: a symlink (to {}); a session is never made through one, so that nothing lands \
         outside the sessions folder {}: remove the link, or give the folder it points into \
         as the sessions folder",
        path.display(),
        target.display(),
        root.display()
    )]
    OutsideRoot {
        path: PathBuf,
        target: PathBuf,
        root: PathBuf,
    },
}

fn stale_lock_detail(old: &LockOwner) -> String {
    format!(
        "the process that had this session open (pid {}, since {}) ended without closing it; its lock was taken over",
        old.pid, old.since
    )
}

fn check_segment_ids(ids: &[String], path: &Path) -> Result<(), StoreError> {
    for (k, id) in ids.iter().enumerate() {
        let ok = (1..=32).contains(&id.len())
            && id.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_')
            && !ids[..k].contains(id);
        if !ok {
            return Err(StoreError::BadSegmentId {
                name: id.clone(),
                path: path.to_path_buf(),
            });
        }
    }
    Ok(())
}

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
    fn bytes(&self) -> Range<u64> {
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

/// Which trial: placement, motion and, for tasks other than the 1-D
/// trajectory, a task label. Together with the run number it names the
/// per-frame file.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct TrialKey {
    pub placement: Label,
    pub motion: Label,
    pub task: Option<Label>,
}

impl TrialKey {
    pub fn new(placement: &str, motion: &str) -> Result<TrialKey, LabelError> {
        Ok(TrialKey {
            placement: Label::new(placement)?,
            motion: Label::new(motion)?,
            task: None,
        })
    }

    pub fn with_task(self, task: &str) -> Result<TrialKey, LabelError> {
        Ok(TrialKey {
            task: Some(Label::new(task)?),
            ..self
        })
    }
}

/// The name of a trial's per-frame file:
/// `sub-<p>_ses-<NN>_place-<pl>_motion-<m>[_task-<t>]_run-<RR>_frames.csv`.
pub fn frames_file_name(participant: &Label, session: u32, key: &TrialKey, run: u32) -> String {
    let task = key
        .task
        .as_ref()
        .map_or_else(String::new, |t| format!("_task-{t}"));
    format!(
        "sub-{participant}_ses-{session:02}_place-{}_motion-{}{task}_run-{run:02}{FRAMES_SUFFIX}",
        key.placement, key.motion
    )
}

/// A per-frame file name taken apart.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FramesFileName {
    pub participant: Label,
    pub session: u32,
    pub key: TrialKey,
    pub run: u32,
}

/// Parse a name made by [`frames_file_name`]; `None` for any other name.
pub fn parse_frames_file_name(name: &str) -> Option<FramesFileName> {
    let stem = name.strip_suffix(FRAMES_SUFFIX)?;
    let mut parts = stem.split('_').map(|p| p.split_once('-'));
    let mut next = |key: &str| match parts.next() {
        Some(Some((k, v))) if k == key => Some(v),
        _ => None,
    };
    let participant = Label::new(next("sub")?).ok()?;
    let session = number(next("ses")?)?;
    let placement = Label::new(next("place")?).ok()?;
    let motion = Label::new(next("motion")?).ok()?;
    let rest: Vec<_> = parts.collect();
    let (task, run) = match rest.as_slice() {
        [Some(("run", r))] => (None, r),
        [Some(("task", t)), Some(("run", r))] => (Some(Label::new(t).ok()?), r),
        _ => return None,
    };
    Some(FramesFileName {
        participant,
        session,
        key: TrialKey {
            placement,
            motion,
            task,
        },
        run: number(run)?,
    })
}

fn number(s: &str) -> Option<u32> {
    (!s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()))
        .then(|| s.parse().ok())
        .flatten()
}

/// How a trial ended, as the caller measured it.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialOutcome {
    pub status: TrialStatus,
    pub at: Stamp,
    /// Tracking error overall and per segment ([`super::metrics::trial_errors`]).
    pub errors: Option<TrialErrors>,
    pub updown_distance_px: Option<f64>,
    pub coverage: Option<f64>,
    pub latency_median_ms: Option<f64>,
    pub latency_p99_ms: Option<f64>,
    pub dropped_frames: u64,
    /// The motion performed ([`TrialRecord::motion_description`]).
    pub motion_description: String,
    pub reason: String,
}

impl TrialOutcome {
    /// An outcome with no metrics yet; set the fields that apply.
    pub fn new(status: TrialStatus, at: Stamp) -> TrialOutcome {
        TrialOutcome {
            status,
            at,
            errors: None,
            updown_distance_px: None,
            coverage: None,
            latency_median_ms: None,
            latency_p99_ms: None,
            dropped_frames: 0,
            motion_description: String::new(),
            reason: String::new(),
        }
    }
}

/// A trial being recorded: its per-frame file, open for appending.
pub struct TrialWriter {
    frames: Appender,
    key: TrialKey,
    run: u32,
    file_name: String,
    started: Stamp,
    written: u64,
}

impl TrialWriter {
    /// Append one frame; it is handed to the OS before this returns.
    pub fn write_frame(&mut self, row: &FrameRow) -> Result<(), StoreError> {
        self.frames.serialize(row)?;
        self.written += 1;
        Ok(())
    }

    pub fn frames_written(&self) -> u64 {
        self.written
    }

    pub fn run(&self) -> u32 {
        self.run
    }

    pub fn key(&self) -> &TrialKey {
        &self.key
    }

    pub fn path(&self) -> &Path {
        self.frames.path()
    }

    pub fn file_name(&self) -> &str {
        &self.file_name
    }
}

/// A session reopened by [`Store::open_existing`], with everything its files
/// held.
pub struct Resumed {
    pub store: Store,
    /// The step to continue at.
    pub current_step: Option<StepRef>,
    /// Every row of `trials.csv`, including those just added for
    /// `interrupted`.
    pub trials: Vec<TrialRecord>,
    /// Trials found started but never finished, now recorded as interrupted.
    pub interrupted: Vec<TrialRecord>,
    pub events: Vec<EventRow>,
    pub surveys: Vec<SurveyRow>,
    pub calibrations: Vec<CalibrationRow>,
    /// Cut rows found in this reopening (in any file, per-frame files
    /// included); each is also logged as a fault event.
    pub damaged: Vec<DamagedRange>,
}

/// An open session folder.
pub struct Store {
    dir: PathBuf,
    manifest: Manifest,
    events: Appender,
    surveys: Appender,
    calibrations: Appender,
    trials: Appender,
    /// Held while the store is open (`.lock` in the folder).
    lock: SessionLock,
    /// `events.csv` rows written since [`Store::take_events`] was last
    /// called (the newest [`KEPT_EVENTS`] at most).
    written: Vec<EventRow>,
}

/// Events a store keeps for [`Store::take_events`] when nobody takes them.
pub const KEPT_EVENTS: usize = 4096;

impl Store {
    /// Create the next session of `new.participant` under `root`
    /// (`root/sub-<label>/ses-<NN>`, NN one more than the highest existing),
    /// with every CSV file and its header, and the manifest. Logs a
    /// `session_start` event at `t_s = 0`. Nothing half-made is left: when
    /// any of that fails (a full disk), the new folder and what was made in
    /// it are removed again, so the next session takes the same number.
    pub fn create(root: &Path, new: NewSession) -> Result<Store, StoreError> {
        let sub = root.join(format!("sub-{}", new.participant));
        check_segment_ids(&new.trial_segments, &sub.join("ses-NN").join(TRIALS_FILE))?;
        fs::create_dir_all(&sub).map_err(io_error("create folder", &sub))?;
        check_inside_root(root, &sub)?;
        let (dir, session) = loop {
            let n = highest_numbered(&sub, "ses-")? + 1;
            let dir = sub.join(format!("ses-{n:02}"));
            match fs::create_dir(&dir) {
                Ok(()) => break (dir, n),
                // Someone else took this number meanwhile: scan again.
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(io_error("create folder", &dir)(e)),
            }
        };
        match Store::fill_new(&sub, dir.clone(), session, new) {
            Ok(store) => Ok(store),
            Err(e) => {
                // The folder is this process's own (created exclusively
                // above, no manifest for anyone to resume): take it back.
                let _ = fs::remove_dir_all(&dir);
                let _ = sync_dir(&sub);
                Err(e)
            }
        }
    }

    /// The new session folder `dir`'s files, for [`Store::create`].
    fn fill_new(
        sub: &Path,
        dir: PathBuf,
        session: u32,
        new: NewSession,
    ) -> Result<Store, StoreError> {
        sync_dir(sub)?;
        if let Some(parent) = sub.parent() {
            sync_dir(parent)?;
        }
        let lock = SessionLock::acquire(&dir)?;
        let events = Appender::create(&dir.join(EVENTS_FILE), EVENTS_HEADER)?;
        let surveys = Appender::create(&dir.join(SURVEYS_FILE), SURVEYS_HEADER)?;
        let calibrations = Appender::create(&dir.join(CALIBRATIONS_FILE), CALIBRATIONS_HEADER)?;
        let trials = Appender::create(&dir.join(TRIALS_FILE), &trials_header(&new.trial_segments))?;
        let manifest = Manifest {
            format: MANIFEST_FORMAT.into(),
            participant: new.participant,
            session,
            cohort: new.cohort,
            investigator: new.investigator,
            status: SessionStatus::InProgress,
            started_at: new.started_at,
            ended_at: None,
            software: Software::this(),
            protocol: new.protocol,
            source: new.source,
            tracking: new.tracking,
            seeds: new.seeds,
            trial_segments: new.trial_segments,
            current_step: None,
            resumes: Vec::new(),
            damaged: Vec::new(),
        };
        let mut store = Store {
            dir,
            manifest,
            events,
            surveys,
            calibrations,
            trials,
            lock,
            written: Vec::new(),
        };
        store.write_manifest()?;
        let start = Stamp {
            t_s: 0.0,
            wall: store.manifest.started_at,
        };
        store.store_event(start, EventKind::SessionStart, String::new())?;
        store.events.sync()?;
        Ok(store)
    }

    /// Keeps a copy of the session's protocol script in its folder as
    /// `protocol.toml` (provenance: the folder then holds the very script,
    /// whatever happens to the original). The file must still hash to the
    /// manifest's sha256. An existing copy is left as it is when it holds
    /// the same bytes, and is an error otherwise; it is never replaced.
    pub fn keep_protocol_copy(&self) -> Result<(), StoreError> {
        let src = PathBuf::from(&self.manifest.protocol.path);
        let bytes = fs::read(&src).map_err(io_error("read protocol file", &src))?;
        let bad = |message: String| StoreError::BadManifest {
            path: self.dir.join(MANIFEST_FILE),
            message,
        };
        if sha256_hex(&bytes) != self.manifest.protocol.sha256 {
            return Err(bad(format!(
                "the protocol file {} no longer has the sha256 the session recorded",
                src.display()
            )));
        }
        let dst = self.dir.join(PROTOCOL_COPY_FILE);
        match fs::read(&dst) {
            Ok(have) if sha256_hex(&have) == self.manifest.protocol.sha256 => return Ok(()),
            Ok(_) => {
                return Err(bad(format!(
                    "{} differs from the session's protocol (sha256 {}); it is left as it is",
                    dst.display(),
                    self.manifest.protocol.sha256
                )))
            }
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(e) => return Err(io_error("read", &dst)(e)),
        }
        use std::io::Write as _;
        let mut f = fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&dst)
            .map_err(io_error("create", &dst))?;
        f.write_all(&bytes)
            .and_then(|()| f.sync_all())
            .map_err(io_error("write", &dst))?;
        sync_dir(&self.dir)
    }

    /// The session folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    fn write_manifest(&self) -> Result<(), StoreError> {
        write_manifest(&self.dir, &self.manifest)
    }

    fn current_step_id(&self) -> String {
        self.manifest
            .current_step
            .as_ref()
            .map_or_else(String::new, |s| s.id.clone())
    }

    fn store_event(
        &mut self,
        at: Stamp,
        kind: EventKind,
        detail: String,
    ) -> Result<(), StoreError> {
        let step = self.current_step_id();
        self.log_event(&EventRow::new(at, kind, &step, detail))
    }

    /// Move to `step`: a `step` event, and the manifest's current step (for
    /// resume), replaced atomically.
    pub fn enter_step(&mut self, at: Stamp, step: StepRef) -> Result<(), StoreError> {
        self.manifest.current_step = Some(step);
        self.write_manifest()?;
        let id = self.current_step_id();
        self.store_event(at, EventKind::Step, id)
    }

    pub fn log_event(&mut self, row: &EventRow) -> Result<(), StoreError> {
        self.events.serialize(row)?;
        if self.written.len() >= KEPT_EVENTS {
            self.written.remove(0);
        }
        self.written.push(row.clone());
        Ok(())
    }

    /// The `events.csv` rows written since the last call, in order (for
    /// the runner's sinks, e.g. an output stream's markers).
    pub fn take_events(&mut self) -> Vec<EventRow> {
        std::mem::take(&mut self.written)
    }

    pub fn log_survey(&mut self, row: &SurveyRow) -> Result<(), StoreError> {
        self.surveys.serialize(row)
    }

    pub fn log_calibration(&mut self, row: &CalibrationRow) -> Result<(), StoreError> {
        self.calibrations.serialize(row)
    }

    /// fsync every session file (rows are already with the OS; this makes
    /// them survive power loss too).
    pub fn sync(&self) -> Result<(), StoreError> {
        for a in [
            &self.events,
            &self.surveys,
            &self.calibrations,
            &self.trials,
        ] {
            a.sync()?;
        }
        Ok(())
    }

    /// Start a trial: its per-frame file (the next free run number of this
    /// placement, motion and task), and a `trial_start` event naming it.
    pub fn begin_trial(&mut self, key: TrialKey, at: Stamp) -> Result<TrialWriter, StoreError> {
        let (frames, run, file_name) = loop {
            let run = self.highest_run(&key)? + 1;
            let name =
                frames_file_name(&self.manifest.participant, self.manifest.session, &key, run);
            match Appender::create(&self.dir.join(&name), FRAMES_HEADER) {
                Ok(a) => break (a, run, name),
                Err(StoreError::Io { source, .. })
                    if source.kind() == io::ErrorKind::AlreadyExists =>
                {
                    continue
                }
                Err(e) => return Err(e),
            }
        };
        sync_dir(&self.dir)?;
        self.store_event(at, EventKind::TrialStart, file_name.clone())?;
        Ok(TrialWriter {
            frames,
            key,
            run,
            file_name,
            started: at,
            written: 0,
        })
    }

    fn highest_run(&self, key: &TrialKey) -> Result<u32, StoreError> {
        Ok(self
            .frames_files()?
            .into_iter()
            .filter(|(_, f)| &f.key == key)
            .map(|(_, f)| f.run)
            .max()
            .unwrap_or(0))
    }

    /// Per-frame files of this session in its folder, by name.
    fn frames_files(&self) -> Result<Vec<(String, FramesFileName)>, StoreError> {
        let mut out = Vec::new();
        for entry in fs::read_dir(&self.dir).map_err(io_error("list folder", &self.dir))? {
            let entry = entry.map_err(io_error("list folder", &self.dir))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            if let Some(f) = parse_frames_file_name(&name) {
                if f.participant == self.manifest.participant && f.session == self.manifest.session
                {
                    out.push((name, f));
                }
            }
        }
        out.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(out)
    }

    /// End a trial: fsync its per-frame file, append its `trials.csv` row
    /// (fsynced) and a `trial_end` event. Segment metrics must name segments
    /// of this session; otherwise nothing is written and the trial will be
    /// found interrupted on resume (its frames stay on disk).
    pub fn finish_trial(
        &mut self,
        trial: TrialWriter,
        outcome: TrialOutcome,
    ) -> Result<TrialRecord, StoreError> {
        let segments = match &outcome.errors {
            None => Vec::new(),
            Some(e) => e
                .segments
                .iter()
                .map(|s| SegmentMetric {
                    name: s.name.clone(),
                    mae: s.stats.map(|s| s.mae),
                    rmse: s.stats.map(|s| s.rmse),
                })
                .collect(),
        };
        self.check_segments(&segments)?;
        trial.frames.sync()?;
        let overall = outcome.errors.as_ref().and_then(|e| e.overall);
        let record = TrialRecord {
            started_at: Some(trial.started.wall),
            ended_at: Some(outcome.at.wall),
            start_t_s: Some(trial.started.t_s),
            end_t_s: Some(outcome.at.t_s),
            frames: trial.written,
            dropped_frames: outcome.dropped_frames,
            mae: overall.map(|s| s.mae),
            rmse: overall.map(|s| s.rmse),
            segments,
            updown_distance_px: outcome.updown_distance_px,
            coverage: outcome.coverage,
            latency_median_ms: outcome.latency_median_ms,
            latency_p99_ms: outcome.latency_p99_ms,
            frames_file: trial.file_name.clone(),
            motion_description: outcome.motion_description,
            reason: outcome.reason,
            ..blank_record(
                &self.manifest.participant,
                self.manifest.session,
                &trial.key,
                Some(trial.run),
                outcome.status,
            )
        };
        self.append_trial(&record)?;
        self.store_event(
            outcome.at,
            EventKind::TrialEnd,
            format!("{}: {}", trial.file_name, record.status),
        )?;
        self.events.sync()?;
        Ok(record)
    }

    fn check_segments(&self, segments: &[SegmentMetric]) -> Result<(), StoreError> {
        let known = &self.manifest.trial_segments;
        match segments.iter().find(|s| !known.contains(&s.name)) {
            None => Ok(()),
            Some(s) => Err(StoreError::UnknownSegment {
                name: s.name.clone(),
                known: known.join(", "),
                path: self.trials.path().to_path_buf(),
            }),
        }
    }

    fn append_trial(&mut self, record: &TrialRecord) -> Result<(), StoreError> {
        self.trials
            .record(record.to_cells(&self.manifest.trial_segments))?;
        self.trials.sync()
    }

    /// Record a placement–motion(–task) combination as not viable (after the
    /// recalibration limit): a `trials.csv` row with no run and no frames,
    /// and a `not_viable` event.
    pub fn record_not_viable(
        &mut self,
        key: &TrialKey,
        at: Stamp,
        reason: &str,
    ) -> Result<TrialRecord, StoreError> {
        let record = TrialRecord {
            ended_at: Some(at.wall),
            end_t_s: Some(at.t_s),
            reason: reason.to_owned(),
            ..blank_record(
                &self.manifest.participant,
                self.manifest.session,
                key,
                None,
                TrialStatus::NotViable,
            )
        };
        self.append_trial(&record)?;
        let what = match &key.task {
            None => format!("place-{} motion-{}", key.placement, key.motion),
            Some(t) => format!("place-{} motion-{} task-{t}", key.placement, key.motion),
        };
        self.store_event(at, EventKind::NotViable, format!("{what}: {reason}"))?;
        Ok(record)
    }

    /// Record a trial skipped before it ran: a `trials.csv` row with status
    /// `skipped`, no run and no frames, and the reason (the skip's decision
    /// events are in `events.csv` already).
    pub fn record_skipped(
        &mut self,
        key: &TrialKey,
        at: Stamp,
        motion_description: &str,
        reason: &str,
    ) -> Result<TrialRecord, StoreError> {
        let record = TrialRecord {
            ended_at: Some(at.wall),
            end_t_s: Some(at.t_s),
            motion_description: motion_description.to_owned(),
            reason: reason.to_owned(),
            ..blank_record(
                &self.manifest.participant,
                self.manifest.session,
                key,
                None,
                TrialStatus::Skipped,
            )
        };
        self.append_trial(&record)?;
        Ok(record)
    }

    /// End the session: status and end time in the manifest, a
    /// `session_end` event, every file fsynced.
    pub fn finish_session(&mut self, status: SessionStatus, at: Stamp) -> Result<(), StoreError> {
        self.manifest.status = status;
        self.manifest.ended_at = Some(at.wall);
        self.write_manifest()?;
        let detail = serde_json::to_value(status)
            .ok()
            .and_then(|v| v.as_str().map(str::to_owned))
            .unwrap_or_default();
        self.store_event(at, EventKind::SessionEnd, detail)?;
        self.sync()
    }

    /// Reopen the session folder `dir` after its process ended, now.
    /// See [`Store::open_existing_at`].
    pub fn open_existing(dir: &Path) -> Result<Resumed, StoreError> {
        Store::open_existing_at(dir, Utc::now())
    }

    /// Reopen the session folder `dir` at wall-clock time `now`: read the
    /// manifest and every CSV back (checking headers), report and keep any
    /// cut last row (terminating it so that new rows start on their own
    /// line, and listing it in the manifest so later reads leave it out),
    /// and record every trial that was started but never finished as
    /// interrupted (a `trials.csv` row and an event; its per-frame file stays
    /// as it is, and the redo gets the next run number).
    ///
    /// Events written now are stamped `t_s` = seconds from the session's
    /// start to `now` on the wall clock, or the last event's `t_s` if that is
    /// later (a simulated clock may have run ahead), so `t_s` never decreases.
    pub fn open_existing_at(dir: &Path, now: DateTime<Utc>) -> Result<Resumed, StoreError> {
        let manifest_path = dir.join(MANIFEST_FILE);
        let json = fs::read(&manifest_path).map_err(|e| {
            if e.kind() == io::ErrorKind::NotFound {
                StoreError::BadManifest {
                    path: manifest_path.clone(),
                    message: "missing: this is not a session folder, or its creation was cut short before the manifest was written".into(),
                }
            } else {
                io_error("read", &manifest_path)(e)
            }
        })?;
        // Before anything is written: one process at a time.
        let lock = SessionLock::acquire(dir)?;
        let manifest: Manifest =
            serde_json::from_slice(&json).map_err(|e| StoreError::BadManifest {
                path: manifest_path.clone(),
                message: e.to_string(),
            })?;
        if manifest.format != MANIFEST_FORMAT {
            return Err(StoreError::BadManifest {
                path: manifest_path,
                message: format!(
                    "format is {:?}, this store reads {MANIFEST_FORMAT:?}",
                    manifest.format
                ),
            });
        }
        let mut found = Vec::new();
        let mut open = |name: &str, header: &[String], manifest: &mut Manifest| {
            reopen_log(dir, name, header, manifest, now, &mut found)
        };
        let mut m = manifest;
        let (events, ev) = open(EVENTS_FILE, &strings(EVENTS_HEADER), &mut m)?;
        let (surveys, sv) = open(SURVEYS_FILE, &strings(SURVEYS_HEADER), &mut m)?;
        let (calibrations, cal) = open(CALIBRATIONS_FILE, &strings(CALIBRATIONS_HEADER), &mut m)?;
        let trials_hdr = trials_header(&m.trial_segments);
        let (trials, tr) = open(TRIALS_FILE, &trials_hdr, &mut m)?;

        let events_rows: Vec<EventRow> = typed(&dir.join(EVENTS_FILE), EVENTS_HEADER, &ev)?;
        let survey_rows: Vec<SurveyRow> = typed(&dir.join(SURVEYS_FILE), SURVEYS_HEADER, &sv)?;
        let calibration_rows: Vec<CalibrationRow> =
            typed(&dir.join(CALIBRATIONS_FILE), CALIBRATIONS_HEADER, &cal)?;
        let mut trial_rows = Vec::new();
        for (line, rec) in &tr.records {
            let cells: Vec<&str> = rec.iter().collect();
            let t = TrialRecord::from_cells(&trials_hdr, &cells, &m.trial_segments).map_err(
                |message| StoreError::BadRow {
                    path: dir.join(TRIALS_FILE),
                    line: *line,
                    message,
                },
            )?;
            trial_rows.push(t);
        }

        let last_t = events_rows.iter().map(|e| e.t_s).fold(0.0, f64::max);
        let mut at = Stamp::from_wall(m.started_at, now);
        at.t_s = at.t_s.max(last_t);

        m.resumes.push(now);
        let mut store = Store {
            dir: dir.to_path_buf(),
            manifest: m,
            events,
            surveys,
            calibrations,
            trials,
            lock,
            written: Vec::new(),
        };
        store.write_manifest()?;

        // Trials whose per-frame file exists but which have no row.
        let finished: BTreeSet<&str> = trial_rows
            .iter()
            .map(|t| t.frames_file.as_str())
            .filter(|f| !f.is_empty())
            .collect();
        let mut unfinished = Vec::new();
        for (name, f) in store.frames_files()? {
            if !finished.contains(name.as_str()) {
                unfinished.push((name, f));
            }
        }
        let mut interrupted = Vec::new();
        let why_unfinished = unfinished_reason(&events_rows);
        for (name, f) in unfinished {
            let path = dir.join(&name);
            let back = read_csv(&path, FRAMES_HEADER, &[])?;
            if let Some(frag) = &back.fragment {
                found.push(DamagedRange {
                    file: name.clone(),
                    offset: frag.offset,
                    len: frag.len,
                    line: frag.line,
                    found_at: now,
                });
            }
            let last_frame_t = match back.records.last() {
                None => None,
                Some((line, rec)) => Some(
                    rec.get(1)
                        .and_then(|t| t.parse::<f64>().ok())
                        .ok_or_else(|| StoreError::BadRow {
                            path: path.clone(),
                            line: *line,
                            message: format!("t_s {:?} is not a number", rec.get(1)),
                        })?,
                ),
            };
            let start = events_rows
                .iter()
                .rev()
                .find(|e| e.kind == EventKind::TrialStart && e.detail == name);
            let record = TrialRecord {
                started_at: start.map(|e| e.wall_time),
                ended_at: start
                    .zip(last_frame_t)
                    .map(|(e, t)| e.wall_time + chrono::Duration::microseconds((t * 1e6) as i64)),
                start_t_s: start.map(|e| e.t_s),
                end_t_s: start.zip(last_frame_t).map(|(e, t)| e.t_s + t),
                frames: back.records.len() as u64,
                frames_file: name,
                reason: why_unfinished.clone(),
                ..blank_record(
                    &f.participant,
                    f.session,
                    &f.key,
                    Some(f.run),
                    TrialStatus::Interrupted,
                )
            };
            interrupted.push(record);
        }

        store.store_event(
            at,
            EventKind::SessionResume,
            format!(
                "{} interrupted trial(s), {} cut row(s); {}; {}",
                interrupted.len(),
                found.len(),
                continues_at(store.manifest.current_step.as_ref()),
                previous_stop(&events_rows)
            ),
        )?;
        if let Some(old) = store.lock.taken_over().cloned() {
            if old.pid != std::process::id() {
                store.store_event(at, EventKind::Fault, stale_lock_detail(&old))?;
            }
        }
        for d in &found {
            store.store_event(
                at,
                EventKind::Fault,
                format!(
                    "cut last row in {} at line {} ({} bytes): kept in the file, left out of the data",
                    d.file, d.line, d.len
                ),
            )?;
        }
        for t in &interrupted {
            store.append_trial(t)?;
            store.store_event(at, EventKind::TrialInterrupted, t.frames_file.clone())?;
        }
        store.sync()?;
        trial_rows.extend(interrupted.iter().cloned());
        Ok(Resumed {
            current_step: store.manifest.current_step.clone(),
            store,
            trials: trial_rows,
            interrupted,
            events: events_rows,
            surveys: survey_rows,
            calibrations: calibration_rows,
            damaged: found,
        })
    }
}

/// Where a resumed session continues, for its `session_resume` event.
fn continues_at(step: Option<&StepRef>) -> String {
    match step {
        Some(s) => format!("continues at step {} ({})", s.index + 1, s.id),
        None => "continues at the first step".into(),
    }
}

/// The `session_stop` the previous process logged after its last start or
/// resume, if it stopped cleanly.
fn clean_stop(events: &[EventRow]) -> Option<&EventRow> {
    let since = events
        .iter()
        .rposition(|e| matches!(e.kind, EventKind::SessionStart | EventKind::SessionResume))
        .map_or(0, |i| i + 1);
    events[since..]
        .iter()
        .rev()
        .find(|e| e.kind == EventKind::SessionStop)
}

/// Why a trial found unfinished on resume has no row: the previous process
/// stopped cleanly during it (the investigator quit; its reason from the
/// `session_stop` event), or it ended without stopping (killed, power lost,
/// crashed).
fn unfinished_reason(events: &[EventRow]) -> String {
    match clean_stop(events) {
        Some(stop) => {
            // `stopped at step N (<id>): <why>; the session stays in progress`
            let why = stop
                .detail
                .split_once("): ")
                .map_or(stop.detail.as_str(), |(_, w)| w);
            let why = why
                .split_once("; the session stays")
                .map_or(why, |(w, _)| w);
            format!(
                "the session was stopped cleanly during the trial ({why}); its row was written \
                 on resume"
            )
        }
        None => "the session's process ended during the trial without stopping cleanly \
                 (killed, power lost or crashed); found on resume"
            .into(),
    }
}

/// How the previous process left the session, from its events: the
/// `session_stop` it logged after its last start or resume, or, when there
/// is none (the process was killed or crashed), its last event.
fn previous_stop(events: &[EventRow]) -> String {
    if let Some(stop) = clean_stop(events) {
        return format!(
            "the previous process stopped cleanly at {:.3} s in step {}",
            stop.t_s, stop.step
        );
    }
    match events.last() {
        Some(last) => format!(
            "the previous process ended without stopping cleanly (no session_stop event; \
             its last event: {} at {:.3} s in step {})",
            serde_json::to_value(last.kind)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default(),
            last.t_s,
            if last.step.is_empty() {
                "-"
            } else {
                &last.step
            }
        ),
        None => "the previous process left no events".into(),
    }
}

/// A trials.csv row with its ids and status, and nothing measured yet.
fn blank_record(
    participant: &Label,
    session: u32,
    key: &TrialKey,
    run: Option<u32>,
    status: TrialStatus,
) -> TrialRecord {
    TrialRecord {
        participant: participant.to_string(),
        session,
        placement: key.placement.to_string(),
        motion: key.motion.to_string(),
        motion_description: String::new(),
        task: key.task.as_ref().map_or_else(String::new, Label::to_string),
        run,
        status,
        started_at: None,
        ended_at: None,
        start_t_s: None,
        end_t_s: None,
        frames: 0,
        dropped_frames: 0,
        mae: None,
        rmse: None,
        segments: Vec::new(),
        updown_distance_px: None,
        coverage: None,
        latency_median_ms: None,
        latency_p99_ms: None,
        frames_file: String::new(),
        reason: String::new(),
    }
}

/// Replace the manifest of the session folder `dir` atomically.
fn write_manifest(dir: &Path, manifest: &Manifest) -> Result<(), StoreError> {
    let path = dir.join(MANIFEST_FILE);
    let mut json = serde_json::to_vec_pretty(manifest).map_err(|e| StoreError::BadManifest {
        path: path.clone(),
        message: format!("cannot encode: {e}"),
    })?;
    json.push(b'\n');
    write_atomic(&path, &json)
}

fn strings(h: &[&str]) -> Vec<String> {
    h.iter().map(|s| s.to_string()).collect()
}

/// Highest `N` among entries `<prefix>N` of `dir` (0 when none).
/// `sub` (a participant's folder in `root`) is a real folder, not a
/// symlink: following one would put the session's files outside `root`.
fn check_inside_root(root: &Path, sub: &Path) -> Result<(), StoreError> {
    let meta = fs::symlink_metadata(sub).map_err(io_error("inspect", sub))?;
    if meta.file_type().is_symlink() {
        return Err(StoreError::OutsideRoot {
            path: sub.to_path_buf(),
            target: fs::canonicalize(sub).unwrap_or_else(|_| sub.to_path_buf()),
            root: root.to_path_buf(),
        });
    }
    Ok(())
}

fn highest_numbered(dir: &Path, prefix: &str) -> Result<u32, StoreError> {
    let mut max = 0;
    for entry in fs::read_dir(dir).map_err(io_error("list folder", dir))? {
        let entry = entry.map_err(io_error("list folder", dir))?;
        if let Some(n) = entry
            .file_name()
            .to_str()
            .and_then(|n| n.strip_prefix(prefix))
            .and_then(number)
        {
            max = max.max(n);
        }
    }
    Ok(max)
}

/// Reopen one of the session's CSV logs for appending: check its header,
/// read its rows, and if its last row was cut, record that in the manifest
/// (first, atomically) and then terminate the cut row with a newline.
fn reopen_log(
    dir: &Path,
    name: &str,
    header: &[String],
    manifest: &mut Manifest,
    now: DateTime<Utc>,
    found: &mut Vec<DamagedRange>,
) -> Result<(Appender, ReadBack), StoreError> {
    let path = dir.join(name);
    let known: Vec<Range<u64>> = manifest
        .damaged
        .iter()
        .filter(|d| d.file == name)
        .map(DamagedRange::bytes)
        .collect();
    let back = read_csv(&path, header, &known)?;
    if !back.header_present {
        return Err(StoreError::BadRow {
            path,
            line: 1,
            message: "the header line is incomplete; the session's creation was cut short".into(),
        });
    }
    let mut appender = Appender::open(&path)?;
    // A crash between recording a cut row and terminating it leaves the
    // recorded range one byte past the end of the file.
    let pending = known.iter().any(|r| r.end == back.len + 1);
    if let Some(frag) = &back.fragment {
        let d = DamagedRange {
            file: name.to_owned(),
            offset: frag.offset,
            len: frag.len + 1,
            line: frag.line,
            found_at: now,
        };
        manifest.damaged.push(d.clone());
        found.push(d);
        write_manifest(dir, manifest)?;
    }
    if pending || back.fragment.is_some() {
        appender.terminate_fragment()?;
        appender.sync()?;
    }
    Ok((appender, back))
}

fn typed<T: DeserializeOwned>(
    path: &Path,
    header: &[&str],
    back: &ReadBack,
) -> Result<Vec<T>, StoreError> {
    let header = csv::StringRecord::from(header.to_vec());
    back.records
        .iter()
        .map(|(line, rec)| {
            rec.deserialize(Some(&header))
                .map_err(|e| StoreError::BadRow {
                    path: path.to_path_buf(),
                    line: *line,
                    message: e.to_string(),
                })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_file_names_round_trip() {
        let p = Label::new("P03").unwrap();
        let k = TrialKey::new("BIC", "prescribed").unwrap();
        let name = frames_file_name(&p, 1, &k, 1);
        assert_eq!(
            name,
            "sub-P03_ses-01_place-BIC_motion-prescribed_run-01_frames.csv"
        );
        let back = parse_frames_file_name(&name).unwrap();
        assert_eq!(
            (back.participant, back.session, &back.key, back.run),
            (p.clone(), 1, &k, 1)
        );
        let k2 = TrialKey::new("SCM", "selfselected")
            .unwrap()
            .with_task("letterU")
            .unwrap();
        let name = frames_file_name(&p, 12, &k2, 103);
        assert_eq!(
            name,
            "sub-P03_ses-12_place-SCM_motion-selfselected_task-letterU_run-103_frames.csv"
        );
        assert_eq!(parse_frames_file_name(&name).unwrap().key, k2);
        for other in [
            "events.csv",
            "sub-P03_ses-01_place-BIC_motion-prescribed_run-01_frames.csv.tmp",
            "sub-P03_ses-01_place-BIC_motion-prescribed_run-_frames.csv",
            "sub-P03_ses-01_place-BIC_motion-prescribed_run-+1_frames.csv",
            "sub-P03_ses-01_motion-prescribed_place-BIC_run-01_frames.csv",
            "sub-P03_ses-01_place-BIC_motion-prescribed_run-01_x-1_frames.csv",
        ] {
            assert_eq!(parse_frames_file_name(other), None, "{other}");
        }
    }

    #[test]
    fn sha256_is_lower_hex() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
