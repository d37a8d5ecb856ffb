//! The one read-only reader of session folders: open a `ses-*` folder and
//! get its manifest, its four CSV logs as typed rows, its per-frame files
//! and its recordings, with every damaged range (a cut last row, a row that
//! does not parse, a missing file, a wrong header) reported with its file
//! and line instead of stopping the read; and find every session folder
//! under given paths ([`discover`]: a `sessions/` root, a `sub-*` folder or
//! one `ses-*`), never following a symlink.
//!
//! It never writes and never takes the session lock: a lock file found is
//! reported ([`SessionFolder::lock`]; a live owner means "in progress").
//! Cut rows the store recorded in the manifest on an earlier resume are
//! left out of the rows, as the store itself does.
//!
//! Not responsible for writing or repairing a session (that is
//! [`super::store`], which also resumes), nor for judging whether a
//! session is complete or consistent (that is `smg check`, `crate::cli`),
//! nor for what the rows mean ([`super::records`]).

use std::collections::BTreeMap;
use std::fmt;
use std::fs;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

use super::csvfile::read_csv_lenient;
use super::lock::{lock_state, LockState, LOCK_FILE};
use super::recording::{
    TrackerStart, VideoIndexRow, CHECKSUMS_SUFFIX, REFERENCE_SUFFIX, TRACKER_SUFFIX,
    VIDEO_INDEX_HEADER, VIDEO_INDEX_HEADER_1, VIDEO_INDEX_SUFFIX, VIDEO_SUFFIX,
};
use super::records::{
    trials_header, CalibrationRow, EventRow, FrameRow, SurveyRow, TrialRecord, CALIBRATIONS_HEADER,
    EVENTS_HEADER, FRAMES_HEADER, SURVEYS_HEADER,
};
use super::store::{
    parse_frames_file_name, FramesFileName, Manifest, StoreError, CALIBRATIONS_FILE, EVENTS_FILE,
    MANIFEST_FILE, MANIFEST_FORMAT, PROTOCOL_COPY_FILE, SURVEYS_FILE, TRIALS_FILE,
};

const FRAMES_SUFFIX: &str = "_frames.csv";

/// A session folder that cannot be read at all (no manifest, or one that
/// does not parse). Everything short of that is a [`Damage`].
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct FolderError {
    pub path: PathBuf,
    pub message: String,
}

/// What kind of damage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum DamageKind {
    /// The file is not there.
    Missing,
    /// The header is not the one smg writes (or is cut).
    BadHeader,
    /// The file's last row was cut (a crash mid-write).
    CutRow,
    /// A complete row that does not parse (wrong cells, a bad value).
    BadRow,
    /// A cut row the store found on an earlier resume and recorded in the
    /// manifest; it is left out of the data.
    Recorded,
    /// The file cannot be read or parsed as a whole (JSON, I/O).
    Unreadable,
}

/// One damaged range of a session folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// File name in the session folder.
    pub file: String,
    /// 1-based line, where the damage is a row.
    pub line: Option<u64>,
    pub kind: DamageKind,
    pub message: String,
}

impl fmt::Display for Damage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "{} line {l}: {}", self.file, self.message),
            None => write!(f, "{}: {}", self.file, self.message),
        }
    }
}

/// A row with the 1-based line it starts on.
#[derive(Debug, Clone, PartialEq)]
pub struct Row<T> {
    pub line: u64,
    pub row: T,
}

/// The typed rows of one CSV file and what was wrong in it.
#[derive(Debug, Clone, PartialEq)]
pub struct Table<T> {
    pub rows: Vec<Row<T>>,
    pub damage: Vec<Damage>,
}

impl<T> Table<T> {
    /// The rows alone.
    pub fn values(&self) -> impl Iterator<Item = &T> {
        self.rows.iter().map(|r| &r.row)
    }
}

/// The files of one trial, by stem (`sub-P01_ses-01_place-BIC_motion-…_run-01`):
/// its per-frame file and its recording, each `true` when present.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TrialFiles {
    pub stem: String,
    pub name: FramesFileName,
    pub frames: bool,
    pub video: bool,
    pub video_index: bool,
    pub tracker: bool,
    pub reference: bool,
    /// The further references' frames present (`<stem>_reference_<K>.png`,
    /// `tracking.robust.multi_reference` and keyframes), by name.
    pub extra_references: Vec<String>,
}

impl TrialFiles {
    /// The per-frame file's name.
    pub fn frames_file(&self) -> String {
        format!("{}{FRAMES_SUFFIX}", self.stem)
    }
    pub fn video_file(&self) -> String {
        format!("{}{VIDEO_SUFFIX}", self.stem)
    }
    pub fn video_index_file(&self) -> String {
        format!("{}{VIDEO_INDEX_SUFFIX}", self.stem)
    }
    pub fn tracker_file(&self) -> String {
        format!("{}{TRACKER_SUFFIX}", self.stem)
    }
    /// Any part of a recording is there.
    pub fn recorded(&self) -> bool {
        self.video || self.video_index || self.tracker
    }
}

/// One session folder, read.
#[derive(Debug, Clone)]
pub struct SessionFolder {
    pub dir: PathBuf,
    pub manifest: Manifest,
    /// The lock file's state, `None` when there is none.
    pub lock: Option<LockState>,
    pub events: Table<EventRow>,
    pub surveys: Table<SurveyRow>,
    pub calibrations: Table<CalibrationRow>,
    pub trials: Table<TrialRecord>,
    /// Every trial with a per-frame file or a recording file, by stem.
    pub trial_files: Vec<TrialFiles>,
    /// Entries no part of smg writes (sorted): other files, folders,
    /// symlinks (never followed).
    pub stray: Vec<String>,
    /// `protocol.toml` is there.
    pub protocol_copy: bool,
    /// Damage in the manifest's recorded ranges and the four CSV logs.
    pub damage: Vec<Damage>,
}

impl SessionFolder {
    /// Read the session folder `dir`. Fails only when there is no usable
    /// manifest; every other problem is in the returned damage lists.
    pub fn open(dir: &Path) -> Result<SessionFolder, FolderError> {
        let manifest = read_manifest(dir)?;
        let mut damage: Vec<Damage> = manifest
            .damaged
            .iter()
            .map(|d| Damage {
                file: d.file.clone(),
                line: Some(d.line),
                kind: DamageKind::Recorded,
                message: format!(
                    "a cut row ({} bytes) recorded on resume at {}; left out",
                    d.len,
                    super::records::format_wall(&d.found_at)
                ),
            })
            .collect();
        let events = read_table(dir, &manifest, EVENTS_FILE, EVENTS_HEADER);
        let surveys = read_table(dir, &manifest, SURVEYS_FILE, SURVEYS_HEADER);
        let calibrations = read_table(dir, &manifest, CALIBRATIONS_FILE, CALIBRATIONS_HEADER);
        let trials = read_trials(dir, &manifest);
        for t in [
            &events.damage,
            &surveys.damage,
            &calibrations.damage,
            &trials.damage,
        ] {
            damage.extend(t.iter().cloned());
        }
        let (trial_files, stray, protocol_copy) = list_entries(dir)?;
        Ok(SessionFolder {
            dir: dir.to_path_buf(),
            lock: lock_state(dir),
            manifest,
            events,
            surveys,
            calibrations,
            trials,
            trial_files,
            stray,
            protocol_copy,
            damage,
        })
    }

    /// `sub-P01/ses-01`, as a data manager names the session.
    pub fn name(&self) -> String {
        format!(
            "sub-{}/ses-{:02}",
            self.manifest.participant, self.manifest.session
        )
    }

    /// A live process holds the session's lock: it is being written now.
    pub fn in_progress(&self) -> bool {
        matches!(self.lock, Some(LockState::Live(_)))
    }

    /// The path of a file in the folder.
    pub fn path(&self, file: &str) -> PathBuf {
        self.dir.join(file)
    }

    /// The byte ranges of `file` the manifest records as damaged.
    pub fn skipped(&self, file: &str) -> Vec<Range<u64>> {
        skipped(&self.manifest, file)
    }

    /// The rows of one per-frame file (by file name).
    pub fn frames(&self, file: &str) -> Table<FrameRow> {
        read_table(&self.dir, &self.manifest, file, FRAMES_HEADER)
    }

    /// The rows of one recording's video index (by file name), in either
    /// format's header.
    pub fn video_index(&self, file: &str) -> Table<VideoIndexRow> {
        let t = read_table(&self.dir, &self.manifest, file, VIDEO_INDEX_HEADER);
        if t.damage.iter().any(|d| d.kind == DamageKind::BadHeader) {
            let t1 = read_table(&self.dir, &self.manifest, file, VIDEO_INDEX_HEADER_1);
            if !t1.damage.iter().any(|d| d.kind == DamageKind::BadHeader) {
                return t1;
            }
        }
        t
    }

    /// A recording's tracker state file (by file name), parsed.
    pub fn tracker(&self, file: &str) -> Result<TrackerStart, Damage> {
        let path = self.dir.join(file);
        let bytes = fs::read(&path).map_err(|e| Damage {
            file: file.into(),
            line: None,
            kind: if e.kind() == std::io::ErrorKind::NotFound {
                DamageKind::Missing
            } else {
                DamageKind::Unreadable
            },
            message: e.to_string(),
        })?;
        serde_json::from_slice(&bytes).map_err(|e| Damage {
            file: file.into(),
            line: Some(e.line() as u64),
            kind: DamageKind::Unreadable,
            message: format!("not a tracker state file: {e}"),
        })
    }
}

fn skipped(manifest: &Manifest, file: &str) -> Vec<Range<u64>> {
    manifest
        .damaged
        .iter()
        .filter(|d| d.file == file)
        .map(|d| d.offset..d.offset + d.len)
        .collect()
}

fn read_manifest(dir: &Path) -> Result<Manifest, FolderError> {
    let path = dir.join(MANIFEST_FILE);
    let err = |message: String| FolderError {
        path: path.clone(),
        message,
    };
    let bytes = fs::read(&path).map_err(|e| {
        err(if e.kind() == std::io::ErrorKind::NotFound {
            "missing: not a session folder, or its creation was cut short".into()
        } else {
            format!("cannot read: {e}")
        })
    })?;
    let m: Manifest = serde_json::from_slice(&bytes).map_err(|e| err(e.to_string()))?;
    if m.format != MANIFEST_FORMAT {
        return Err(err(format!(
            "format is {:?}, this reader reads {MANIFEST_FORMAT:?}",
            m.format
        )));
    }
    Ok(m)
}

/// Any CSV log of a session as maps of column → cell, for a reader that
/// wants cells by column name (the demo's summary, the tests) rather than
/// typed rows: read by the same reader as every table here, with the
/// header taken from the file's first line; a cut last row (a crash
/// mid-write) is left out, any other damage is an error naming the file
/// and line.
pub fn read_maps(path: &Path) -> anyhow::Result<Vec<BTreeMap<String, String>>> {
    let mut r = csv::Reader::from_path(path)
        .map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", path.display()))?;
    let header: Vec<String> = r
        .headers()
        .map_err(|e| anyhow::anyhow!("{}: no header: {e}", path.display()))?
        .iter()
        .map(str::to_string)
        .collect();
    let back = super::csvfile::read_csv(path, &header, &[])?;
    Ok(back
        .records
        .iter()
        .map(|(_, rec)| {
            header
                .iter()
                .zip(rec.iter())
                .map(|(h, v)| (h.clone(), v.to_string()))
                .collect()
        })
        .collect())
}

/// The cells of one CSV file read leniently, with its damage.
fn read_cells(
    dir: &Path,
    manifest: &Manifest,
    file: &str,
    header: &[impl AsRef<str>],
) -> (Vec<(u64, csv::StringRecord)>, Vec<Damage>) {
    let path = dir.join(file);
    let mut damage = Vec::new();
    let d = |line, kind, message: String| Damage {
        file: file.into(),
        line,
        kind,
        message,
    };
    if fs::symlink_metadata(&path).is_err() {
        damage.push(d(None, DamageKind::Missing, "missing".into()));
        return (Vec::new(), damage);
    }
    let mut bad = Vec::new();
    match read_csv_lenient(&path, header, &skipped(manifest, file), &mut bad) {
        Err(StoreError::HeaderMismatch {
            found, expected, ..
        }) => {
            damage.push(d(
                Some(1),
                DamageKind::BadHeader,
                format!("the header is `{found}`, smg writes `{expected}`"),
            ));
            (Vec::new(), damage)
        }
        Err(StoreError::BadRow { line, message, .. }) => {
            damage.push(d(Some(line), DamageKind::BadRow, message));
            (Vec::new(), damage)
        }
        Err(e) => {
            damage.push(d(None, DamageKind::Unreadable, e.to_string()));
            (Vec::new(), damage)
        }
        Ok(back) => {
            if !back.header_present {
                damage.push(d(
                    Some(1),
                    DamageKind::BadHeader,
                    "the header line is cut (the file's creation was cut short)".into(),
                ));
            } else if let Some(f) = &back.fragment {
                damage.push(d(
                    Some(f.line),
                    DamageKind::CutRow,
                    format!("a cut last row ({} bytes): a crash mid-write", f.len),
                ));
            }
            for (line, message) in bad {
                damage.push(d(Some(line), DamageKind::BadRow, message));
            }
            (back.records, damage)
        }
    }
}

/// The header of the CSV file at `path` when it is a proper prefix of
/// `header` (a file written by an earlier smg, before columns were added at
/// the end); `None` otherwise, the file then being read against `header`.
fn earlier_layout(path: &Path, header: &[&str]) -> Option<Vec<String>> {
    // A header line cut by a crash is damage, not a layout: it has no end.
    let mut first = Vec::new();
    std::io::BufRead::read_until(
        &mut std::io::BufReader::new(fs::File::open(path).ok()?),
        b'\n',
        &mut first,
    )
    .ok()?;
    if !first.ends_with(b"\n") {
        return None;
    }
    let mut r = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_path(path)
        .ok()?;
    let found: Vec<String> = r.headers().ok()?.iter().map(str::to_owned).collect();
    (!found.is_empty()
        && found.len() < header.len()
        && found.iter().zip(header).all(|(a, b)| a == b))
    .then_some(found)
}

fn read_table<T: DeserializeOwned>(
    dir: &Path,
    manifest: &Manifest,
    file: &str,
    header: &[&str],
) -> Table<T> {
    // A file of an earlier layout (the same columns, fewer of them at the
    // end: columns are only ever added last, and they are optional) is read
    // with its own header; the columns it lacks read as empty.
    let own = earlier_layout(&dir.join(file), header);
    let header: Vec<&str> = match &own {
        Some(h) => h.iter().map(String::as_str).collect(),
        None => header.to_vec(),
    };
    let (cells, mut damage) = read_cells(dir, manifest, file, &header);
    let h = csv::StringRecord::from(header);
    let mut rows = Vec::new();
    for (line, rec) in cells {
        match rec.deserialize(Some(&h)) {
            Ok(row) => rows.push(Row { line, row }),
            Err(e) => damage.push(Damage {
                file: file.into(),
                line: Some(line),
                kind: DamageKind::BadRow,
                message: e.to_string(),
            }),
        }
    }
    damage.sort_by_key(|d| d.line);
    Table { rows, damage }
}

fn read_trials(dir: &Path, manifest: &Manifest) -> Table<TrialRecord> {
    let header = trials_header(&manifest.trial_segments);
    let (cells, mut damage) = read_cells(dir, manifest, TRIALS_FILE, &header);
    let mut rows = Vec::new();
    for (line, rec) in cells {
        let cells: Vec<&str> = rec.iter().collect();
        match TrialRecord::from_cells(&header, &cells, &manifest.trial_segments) {
            Ok(row) => rows.push(Row { line, row }),
            Err(message) => damage.push(Damage {
                file: TRIALS_FILE.into(),
                line: Some(line),
                kind: DamageKind::BadRow,
                message,
            }),
        }
    }
    damage.sort_by_key(|d| d.line);
    Table { rows, damage }
}

/// Files smg writes in a session folder besides the per-trial ones.
const FIXED_FILES: &[&str] = &[
    MANIFEST_FILE,
    EVENTS_FILE,
    SURVEYS_FILE,
    CALIBRATIONS_FILE,
    TRIALS_FILE,
    PROTOCOL_COPY_FILE,
    LOCK_FILE,
];

/// The suffixes of a trial's files after its stem.
const TRIAL_SUFFIXES: &[&str] = &[
    VIDEO_INDEX_SUFFIX,
    FRAMES_SUFFIX,
    VIDEO_SUFFIX,
    TRACKER_SUFFIX,
    REFERENCE_SUFFIX,
    CHECKSUMS_SUFFIX,
];

/// Stands for a further reference's file in `list_entries`.
const EXTRA_REFERENCE: &str = "_reference_<K>.png";

type Entries = (Vec<TrialFiles>, Vec<String>, bool);

fn list_entries(dir: &Path) -> Result<Entries, FolderError> {
    let err = |e: std::io::Error| FolderError {
        path: dir.to_path_buf(),
        message: format!("cannot list the folder: {e}"),
    };
    let mut trials: BTreeMap<String, TrialFiles> = BTreeMap::new();
    let mut stray = Vec::new();
    let mut protocol_copy = false;
    for entry in fs::read_dir(dir).map_err(err)? {
        let entry = entry.map_err(err)?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let ty = entry.file_type().map_err(err)?;
        if ty.is_symlink() {
            stray.push(format!("{name} (a symlink, not followed)"));
            continue;
        }
        if ty.is_dir() {
            stray.push(format!("{name}/"));
            continue;
        }
        if FIXED_FILES.contains(&name.as_str()) {
            protocol_copy |= name == PROTOCOL_COPY_FILE;
            continue;
        }
        // Scratch files of atomic replacement (`.<name>.tmp`), left by a
        // crash between write and rename: smg's own, harmless.
        if name.starts_with('.') && name.ends_with(".tmp") {
            continue;
        }
        let trial = TRIAL_SUFFIXES
            .iter()
            .find_map(|suffix| {
                let stem = name.strip_suffix(suffix)?;
                let parsed = parse_frames_file_name(&format!("{stem}{FRAMES_SUFFIX}"))?;
                Some((stem.to_string(), *suffix, parsed))
            })
            .or_else(|| {
                // A further reference, `<stem>_reference_<K>.png`.
                let (base, k) = name.strip_suffix(".png")?.rsplit_once('_')?;
                let stem = base.strip_suffix("_reference")?;
                if k.is_empty() || !k.bytes().all(|b| b.is_ascii_digit()) {
                    return None;
                }
                let parsed = parse_frames_file_name(&format!("{stem}{FRAMES_SUFFIX}"))?;
                Some((stem.to_string(), EXTRA_REFERENCE, parsed))
            });
        let Some((stem, suffix, parsed)) = trial else {
            stray.push(name);
            continue;
        };
        let t = trials.entry(stem.clone()).or_insert_with(|| TrialFiles {
            stem,
            name: parsed,
            frames: false,
            video: false,
            video_index: false,
            tracker: false,
            reference: false,
            extra_references: Vec::new(),
        });
        match suffix {
            s if s == FRAMES_SUFFIX => t.frames = true,
            s if s == VIDEO_SUFFIX => t.video = true,
            s if s == VIDEO_INDEX_SUFFIX => t.video_index = true,
            s if s == TRACKER_SUFFIX => t.tracker = true,
            s if s == CHECKSUMS_SUFFIX => {}
            s if s == EXTRA_REFERENCE => t.extra_references.push(name),
            _ => t.reference = true,
        }
    }
    stray.sort();
    for t in trials.values_mut() {
        t.extra_references.sort();
    }
    Ok((trials.into_values().collect(), stray, protocol_copy))
}

/// Every session folder found under some paths.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Discovered {
    /// Session folders (`…/ses-*`), sorted, each once.
    pub sessions: Vec<PathBuf>,
    /// Paths that were not what they should be: missing, not a folder, a
    /// symlink (not followed), an entry of a `sub-*` folder that is not a
    /// session. One line each.
    pub problems: Vec<String>,
}

fn is_ses(name: &str) -> bool {
    name.starts_with("ses-")
}

fn is_sub(name: &str) -> bool {
    name.starts_with("sub-")
}

/// The session folders under `paths`: each path is a sessions root (its
/// `sub-*/ses-*`), a `sub-*` folder (its `ses-*`) or one `ses-*` folder.
/// A path given is taken as it is; no symlink inside it is followed.
pub fn discover(paths: &[impl AsRef<Path>]) -> Discovered {
    let mut out = Discovered::default();
    for p in paths {
        let p = p.as_ref();
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        match fs::metadata(p) {
            Err(e) => {
                out.problems.push(format!("{}: {e}", p.display()));
                continue;
            }
            Ok(m) if !m.is_dir() => {
                out.problems.push(format!("{}: not a folder", p.display()));
                continue;
            }
            Ok(_) => {}
        }
        let before = out.sessions.len();
        if is_ses(&name) {
            out.sessions.push(p.to_path_buf());
        } else if is_sub(&name) {
            children(p, is_ses, true, &mut out);
        } else {
            let mut subs = Discovered::default();
            children(p, is_sub, false, &mut subs);
            out.problems.extend(subs.problems);
            for sub in subs.sessions {
                children(&sub, is_ses, true, &mut out);
            }
        }
        if out.sessions.len() == before {
            out.problems.push(format!(
                "{}: no session folders (a sessions root holds sub-*/ses-*)",
                p.display()
            ));
        }
    }
    out.sessions.sort();
    out.sessions.dedup();
    out
}

/// The folders of `dir` whose names `want`, into `out.sessions` (never a
/// symlink). With `strict`, every other entry is a problem.
fn children(dir: &Path, want: fn(&str) -> bool, strict: bool, out: &mut Discovered) {
    let entries = match fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) => {
            out.problems
                .push(format!("{}: cannot list: {e}", dir.display()));
            return;
        }
    };
    let mut found = Vec::new();
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let path = entry.path();
        let Ok(ty) = entry.file_type() else { continue };
        if ty.is_symlink() {
            if want(&name) || strict {
                out.problems
                    .push(format!("{}: a symlink, not followed", path.display()));
            }
        } else if ty.is_dir() && want(&name) {
            found.push(path);
        } else if strict {
            out.problems.push(format!(
                "{}: no part of smg writes this here",
                path.display()
            ));
        }
    }
    found.sort();
    out.sessions.extend(found);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::records::{EventKind, Stamp};
    use crate::session::store::{NewSession, ProtocolRef, SourceRef, Store, TrialKey};
    use crate::session::Label;
    use chrono::{TimeZone, Utc};

    struct Tmp(PathBuf);
    impl Drop for Tmp {
        fn drop(&mut self) {
            let _ = fs::remove_dir_all(&self.0);
        }
    }
    fn tmp(name: &str) -> Tmp {
        let d = std::env::temp_dir().join(format!("smg-folder-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        Tmp(d)
    }

    /// A real session written by the store: two events, one finished
    /// trial with two frames.
    fn session(root: &Path) -> PathBuf {
        let t0 = Utc.with_ymd_and_hms(2026, 1, 2, 3, 4, 5).unwrap();
        let mut s = Store::create(
            root,
            NewSession {
                participant: Label::new("P01").unwrap(),
                cohort: "uninjured".into(),
                investigator: "inv".into(),
                protocol: ProtocolRef {
                    path: "quick.toml".into(),
                    sha256: "00".into(),
                },
                source: SourceRef {
                    uri: "synthetic:seed=1".into(),
                    roi: None,
                },
                tracking: serde_json::json!({}),
                seeds: Default::default(),
                trial_segments: vec!["stair".into()],
                started_at: t0,
            },
        )
        .unwrap();
        let at = Stamp::from_wall(t0, t0);
        s.log_event(&EventRow::new(at, EventKind::Note, "s1", "hello"))
            .unwrap();
        let mut w = s
            .begin_trial(TrialKey::new("BIC", "flex").unwrap(), at)
            .unwrap();
        for k in 0..2 {
            w.write_frame(&FrameRow {
                frame: k,
                t_s: k as f64 * 0.1,
                target_y: Some(0.5),
                cursor_y: Some(0.4),
                target_x: None,
                cursor_x: None,
                points_ok: 9,
                segment: "stair".into(),
            })
            .unwrap();
        }
        s.finish_trial(
            w,
            crate::session::store::TrialOutcome::new(crate::session::TrialStatus::Complete, at),
        )
        .unwrap();
        s.sync().unwrap();
        let dir = s.dir().to_path_buf();
        drop(s);
        dir
    }

    #[test]
    fn reads_a_store_written_session_without_writing() {
        let t = tmp("clean");
        let dir = session(&t.0);
        let before: Vec<_> = fs::read_dir(&dir)
            .unwrap()
            .map(|e| {
                let p = e.unwrap().path();
                (p.clone(), fs::read(&p).unwrap())
            })
            .collect();
        let f = SessionFolder::open(&dir).unwrap();
        assert_eq!(f.name(), "sub-P01/ses-01");
        assert!(f.damage.is_empty(), "{:?}", f.damage);
        assert!(f.lock.is_none() && !f.in_progress());
        assert!(f.stray.is_empty(), "{:?}", f.stray);
        assert!(f.events.values().any(|e| e.detail == "hello"));
        assert_eq!(f.trials.rows.len(), 1);
        let trial = &f.trials.rows[0].row;
        assert_eq!(trial.frames, 2);
        assert_eq!(f.trial_files.len(), 1);
        assert!(f.trial_files[0].frames && !f.trial_files[0].recorded());
        assert_eq!(f.trial_files[0].frames_file(), trial.frames_file);
        let frames = f.frames(&trial.frames_file);
        assert_eq!(frames.rows.len(), 2);
        assert_eq!(frames.rows[1].line, 3);
        let after: Vec<_> = fs::read_dir(&dir)
            .unwrap()
            .map(|e| {
                let p = e.unwrap().path();
                (p.clone(), fs::read(&p).unwrap())
            })
            .collect();
        assert_eq!(before.len(), after.len());
        for b in &before {
            assert!(after.contains(b), "{} changed", b.0.display());
        }
    }

    #[test]
    fn a_calibrations_file_of_an_earlier_layout_reads_with_its_columns_empty() {
        let t = tmp("layout");
        let dir = session(&t.0);
        // As smg wrote it before the suitability columns were added: the
        // same columns up to `reason`.
        let old = &CALIBRATIONS_HEADER[..CALIBRATIONS_HEADER
            .iter()
            .position(|c| *c == "reason")
            .unwrap()
            + 1];
        assert!(old.len() < CALIBRATIONS_HEADER.len());
        let row = "1.5,2026-01-02T03:04:05.000Z,BIC,flex,1,up,0,10.5,20.25,true,true,\"ok, kept\"";
        fs::write(
            dir.join(CALIBRATIONS_FILE),
            format!("{}\n{row}\n", old.join(",")),
        )
        .unwrap();
        let f = SessionFolder::open(&dir).unwrap();
        assert!(f.damage.is_empty(), "{:?}", f.damage);
        assert_eq!(f.calibrations.rows.len(), 1);
        let c = &f.calibrations.rows[0].row;
        assert_eq!(
            (c.placement.as_str(), c.x, c.reason.as_str()),
            ("BIC", 10.5, "ok, kept")
        );
        assert!(c.suitability.is_none() && c.suitability_snr.is_none());
        // A header cut by a crash is still damage, not a layout.
        fs::write(dir.join(CALIBRATIONS_FILE), old[..3].join(",")).unwrap();
        let f = SessionFolder::open(&dir).unwrap();
        assert!(
            f.damage.iter().any(|d| d.file == CALIBRATIONS_FILE),
            "{:?}",
            f.damage
        );
    }

    #[test]
    fn damage_is_reported_with_file_and_line_and_reading_goes_on() {
        let t = tmp("damaged");
        let dir = session(&t.0);
        // A row that does not parse in the middle, and a cut last row.
        let ev = dir.join(EVENTS_FILE);
        let mut text = fs::read_to_string(&ev).unwrap();
        let good_rows = text.lines().count() - 1;
        text.push_str("not,a,row\n");
        let first_row = text.lines().nth(1).unwrap().to_owned();
        text.push_str(&first_row);
        text.push('\n');
        text.push_str("2026-01-02T03:04:05.000Z,1.0,note,s1,\"cut");
        fs::write(&ev, text).unwrap();
        // A missing per-frame file, a stray file, a stray folder.
        let trial = SessionFolder::open(&dir).unwrap().trials.rows[0]
            .row
            .frames_file
            .clone();
        fs::remove_file(dir.join(&trial)).unwrap();
        fs::write(dir.join("notes.txt"), "x").unwrap();
        fs::create_dir(dir.join("extra")).unwrap();
        // A lock whose owner is gone.
        fs::write(
            dir.join(LOCK_FILE),
            format!(
                "host={}\npid=999999999\nstart_ticks=1\nsince=x\n",
                fs::read_to_string("/proc/sys/kernel/hostname")
                    .unwrap_or_default()
                    .trim()
            ),
        )
        .unwrap();

        let f = SessionFolder::open(&dir).unwrap();
        let bad_line = good_rows as u64 + 2;
        let cut_line = bad_line + 2;
        assert_eq!(f.events.rows.len(), good_rows + 1, "reading went on");
        let kinds: Vec<_> = f.events.damage.iter().map(|d| (d.line, d.kind)).collect();
        assert_eq!(
            kinds,
            vec![
                (Some(bad_line), DamageKind::BadRow),
                (Some(cut_line), DamageKind::CutRow)
            ]
        );
        assert!(f.damage[0]
            .to_string()
            .starts_with(&format!("events.csv line {bad_line}: ")));
        assert_eq!(f.stray, vec!["extra/".to_string(), "notes.txt".to_string()]);
        assert!(matches!(f.lock, Some(LockState::Stale(_))));
        assert!(!f.in_progress());
        assert!(f.trial_files.is_empty(), "the per-frame file was deleted");
        let missing = f.frames(&trial);
        assert_eq!(missing.damage[0].kind, DamageKind::Missing);
        // The reader took no lock and wrote nothing.
        assert!(dir.join(LOCK_FILE).exists());
        assert!(fs::read_to_string(dir.join(LOCK_FILE))
            .unwrap()
            .contains("pid=999999999"));
    }

    #[test]
    fn no_manifest_is_an_error_naming_the_file() {
        let t = tmp("nomanifest");
        let e = SessionFolder::open(&t.0).unwrap_err();
        assert!(e.to_string().contains("session.json: missing"), "{e}");
        fs::write(t.0.join(MANIFEST_FILE), "{").unwrap();
        let e = SessionFolder::open(&t.0).unwrap_err();
        assert!(e.to_string().contains("session.json: EOF"), "{e}");
    }

    #[test]
    fn discovers_roots_subjects_and_sessions_never_through_symlinks() {
        let t = tmp("discover");
        let root = t.0.join("sessions");
        let a = session(&root);
        let b = session(&root); // ses-02
        let outside = tmp("discover-outside");
        let c = session(&outside.0);
        // A symlinked subject and a symlinked session point out of the root.
        std::os::unix::fs::symlink(c.parent().unwrap(), root.join("sub-P09")).unwrap();
        std::os::unix::fs::symlink(&c, a.parent().unwrap().join("ses-07")).unwrap();
        fs::write(root.join("README"), "x").unwrap();

        let d = discover(&[&root]);
        assert_eq!(d.sessions, vec![a.clone(), b.clone()]);
        assert_eq!(d.problems.len(), 2, "{:?}", d.problems);
        assert!(d
            .problems
            .iter()
            .all(|p| p.ends_with("a symlink, not followed")));

        let d = discover(&[a.parent().unwrap(), &b, &t.0.join("nope")]);
        assert_eq!(d.sessions, vec![a.clone(), b.clone()]);
        assert!(d.problems.iter().any(|p| p.contains("nope")));
        assert!(discover(&[&outside.0.join("sub-P01")]).sessions == vec![c]);
        let d = discover(&[&t.0]);
        assert!(d.sessions.is_empty());
        assert!(d.problems[0].contains("no session folders"));
    }
}
