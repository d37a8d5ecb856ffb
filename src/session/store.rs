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
mod error;
mod manifest;
mod naming;
mod resume;

pub use error::StoreError;
pub use manifest::*;
pub use naming::*;
use resume::blank_record;
pub use resume::Resumed;

use super::records::{
    trials_header, CalibrationRow, EventKind, EventRow, FrameRow, SegmentMetric, Stamp, SurveyRow,
    TrialRecord, TrialStatus, CALIBRATIONS_HEADER, EVENTS_HEADER, FRAMES_HEADER, SURVEYS_HEADER,
};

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
