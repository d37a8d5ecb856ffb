//! Offline replay of recorded trials (`smg replay`): each trial's frames are
//! tracked again from its recording ([`crate::session::recording`]) with the
//! session's logged tracking parameters, the tracker state at the trial's
//! start frame (for `anchored` its whole saved state, with the reference
//! frame), the mapping rebuilt from the calibration attempt's rows in
//! `calibrations.csv`, and each frame's logged session time, through the
//! very code the live session ran ([`LiveTracker`]). The replayed cursor must equal the logged one frame
//! for frame, bit for bit: the same numbers by construction, so any
//! difference is a bug to report, once damage is ruled out: a trial's files
//! are checked first against the checksums written when it closed
//! (`<stem>_checksums.sha256`), and a trial `trials.csv` calls complete
//! whose files end early (or whose per-frame file ends in a cut row, or has
//! fewer rows than `trials.csv` counts) is damaged, never "incomplete".
//!
//! Reads the session folder only; writes nothing.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use opencv::core::Mat;

use crate::session::engine::{Calibrated, TrackedPoint};
use crate::session::folder::{DamageKind, SessionFolder, Table};
use crate::session::live::AnchoredResume;
use crate::session::live::LiveTracker;
use crate::session::recording::{
    file_sha256, read_checksums, read_reference, recording_names, TrackerStart, VideoIndexRow,
    VideoReader, RECORDING_STOPPED, TRACKER_FORMAT, TRACKER_FORMAT_1,
};
use crate::session::records::{
    CalibrationRow, EventKind, EventRow, FrameRow, Pose, TrialRecord, TrialStatus,
};
use crate::session::store::{CALIBRATIONS_FILE, EVENTS_FILE, MANIFEST_FILE, TRIALS_FILE};
use crate::tracking::mapping::{Mapping1, Mapping2, Point};
use crate::tracking::params::TrackingParams;

/// A frame whose replayed values differ from the logged ones.
#[derive(Debug, Clone, PartialEq)]
pub struct Mismatch {
    /// The per-frame file's `frame`.
    pub frame: u64,
    pub logged: FrameValues,
    pub replayed: FrameValues,
}

/// The tracker's output columns of one frame row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameValues {
    pub cursor_y: Option<f64>,
    pub cursor_x: Option<f64>,
    pub points_ok: u32,
}

impl std::fmt::Display for FrameValues {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let c = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |v| v.to_string());
        write!(
            f,
            "cursor_y {} cursor_x {} points_ok {}",
            c(self.cursor_y),
            c(self.cursor_x),
            self.points_ok
        )
    }
}

/// What replaying one trial found.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Every logged row was replayed and matched.
    Identical,
    /// At least one replayed frame differs from its row, or rows and
    /// recorded frames do not correspond.
    Differs,
    /// Every replayed frame matched, but the recording ends before the
    /// rows do (the process was killed during the trial: see the codebook).
    Incomplete,
    /// The trial has no recording.
    NotRecorded,
    /// A file of the trial is damaged (its checksum differs, or it ends
    /// before a trial `trials.csv` calls complete should): no verdict on
    /// the numbers. The text names the file and what is wrong.
    Damaged(String),
}

/// One trial's replay.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialReplay {
    /// The per-frame file name without `_frames.csv`.
    pub id: String,
    pub verdict: Verdict,
    /// Rows in the per-frame file.
    pub rows: u64,
    /// Rows compared with a replayed frame.
    pub compared: u64,
    pub mismatches: u64,
    pub first_mismatch: Option<Mismatch>,
    /// Rows without a recorded frame, and recorded frames without a row.
    pub rows_unrecorded: u64,
    pub frames_without_row: u64,
    /// Largest |logged - replayed| cursor difference over frames where both
    /// have a cursor.
    pub max_abs_diff: f64,
    /// The offline signal: per recorded trial frame (the per-frame file's
    /// `frame`), what the replay computed.
    pub signal: Vec<(u64, FrameValues)>,
    /// Changes of the tracking quality warning compared with the trial's
    /// `quality` events (`None`: the recording predates the saved quality
    /// monitor, so they are not compared).
    pub warnings_compared: Option<u64>,
    /// The first change where the replayed warnings and the logged ones
    /// differ.
    pub warning_mismatch: Option<String>,
    /// Why the recording ended before the trial did, when the session
    /// logged it (`recording stopped: <file>: <why>`).
    pub stopped: Option<String>,
    /// The video ran out of frames before its index did.
    pub video_short: bool,
}

impl TrialReplay {
    /// The line `smg replay` prints.
    pub fn summary(&self) -> String {
        match &self.verdict {
            Verdict::Damaged(what) => format!("{}: DAMAGED: {what}", self.id),
            Verdict::NotRecorded => format!("{}: not recorded ({} rows)", self.id, self.rows),
            Verdict::Incomplete => format!(
                "{}: incomplete: {} of {} frames replayed, all equal to the logged values{}; the \
                 recording ends before the last {} rows ({})",
                self.id,
                self.compared,
                self.rows,
                self.warnings_text(),
                self.rows_unrecorded,
                self.stopped
                    .as_deref()
                    .unwrap_or("cut short, e.g. the process was killed")
            ),
            Verdict::Identical => format!(
                "{}: identical: {} of {} frames replayed, cursor and points_ok equal to the logged values{}",
                self.id,
                self.compared,
                self.rows,
                self.warnings_text()
            ),
            Verdict::Differs => {
                let mut s = format!(
                    "{}: MISMATCH: {} of {} compared frames differ (max |cursor difference| {:e})",
                    self.id, self.mismatches, self.compared, self.max_abs_diff
                );
                if let Some(m) = &self.first_mismatch {
                    s.push_str(&format!(
                        "; first at frame {}: logged {}, replayed {}",
                        m.frame, m.logged, m.replayed
                    ));
                }
                if let Some(w) = &self.warning_mismatch {
                    s.push_str(&format!("; quality warnings differ: {w}"));
                }
                if self.rows_unrecorded > 0 {
                    s.push_str(&format!(
                        "; {} rows have no recorded frame",
                        self.rows_unrecorded
                    ));
                }
                if self.frames_without_row > 0 {
                    s.push_str(&format!(
                        "; {} recorded frames have no row",
                        self.frames_without_row
                    ));
                }
                s
            }
        }
    }
}

impl TrialReplay {
    /// ", and its N quality warning changes" for the summary.
    fn warnings_text(&self) -> String {
        match self.warnings_compared {
            None => ", quality warnings not compared (not saved in this recording)".into(),
            Some(n) => format!(", and its {n} quality warning changes"),
        }
    }
}

/// One change of the quality warning in a trial: the per-frame file's
/// `frame` and the warning's code (`ok` when it cleared).
type WarningChange = (u64, String);

/// The trial `file`'s warning changes, from its `quality` events
/// (`<file> frame <k>: <code>: <text>` or `<file> frame <k>: ok`).
fn logged_warnings(events: &[EventRow], file: &str) -> anyhow::Result<Vec<WarningChange>> {
    let prefix = format!("{file} frame ");
    let mut out = Vec::new();
    for e in events.iter().filter(|e| e.kind == EventKind::Quality) {
        let Some(rest) = e.detail.strip_prefix(&prefix) else {
            continue;
        };
        let parsed = rest.split_once(": ").and_then(|(k, what)| {
            let code = what.split(':').next()?.trim();
            Some((k.parse::<u64>().ok()?, code.to_string()))
        });
        match parsed {
            Some(c) => out.push(c),
            None => bail!(
                "{EVENTS_FILE}: a quality event at {} s: {:?} is not `<file> frame <k>: <code>`",
                e.t_s,
                e.detail
            ),
        }
    }
    Ok(out)
}

/// What the session logged of one trial: its per-frame rows and its
/// quality warning changes.
struct Logged<'a> {
    rows: &'a [FrameRow],
    warnings: &'a [WarningChange],
}

/// Why the recording of trial `file` stopped early, if the session said.
fn stopped_reason(events: &[EventRow], file: &str) -> Option<String> {
    let prefix = format!("{RECORDING_STOPPED}{file}: ");
    events
        .iter()
        .filter(|e| e.kind == EventKind::Fault)
        .find_map(|e| e.detail.strip_prefix(&prefix))
        .map(|why| format!("the recording stopped: {why}"))
}

/// The per-frame files of the session folder, by name.
fn frames_files(folder: &SessionFolder) -> Vec<String> {
    folder
        .trial_files
        .iter()
        .filter(|t| t.frames)
        .map(|t| t.frames_file())
        .collect()
}

/// Does trial id `want` name the per-frame file `stem`? The whole stem, or
/// its part from `place-` on (`place-BIC_motion-flex_run-01`).
fn names(stem: &str, want: &str) -> bool {
    stem == want || stem.ends_with(&format!("_{want}")) || format!("{stem}_frames.csv") == want
}

/// Replays the recorded trials of the session folder `dir` (only `trial`
/// when given: see [`TrialReplay::id`]).
pub fn replay_session(dir: &Path, trial: Option<&str>) -> anyhow::Result<Vec<TrialReplay>> {
    let folder = SessionFolder::open(dir)?;
    let manifest_path = dir.join(MANIFEST_FILE);
    let tracking: TrackingParams = serde_json::from_value(folder.manifest.tracking.clone())
        .with_context(|| format!("{}: tracking parameters", manifest_path.display()))?;
    let mut files = frames_files(&folder);
    if let Some(want) = trial {
        files.retain(|f| names(f.strip_suffix("_frames.csv").unwrap_or(f), want));
        if files.is_empty() {
            let all: Vec<String> = frames_files(&folder)
                .iter()
                .map(|f| f.trim_end_matches("_frames.csv").to_string())
                .collect();
            bail!(
                "{}: no trial {want:?}; the trials are: {}",
                dir.display(),
                if all.is_empty() {
                    "(none)".into()
                } else {
                    all.join(", ")
                }
            );
        }
    }
    let calibrations: Vec<CalibrationRow> = strict(dir, &folder.calibrations)?.0;
    let events: Vec<EventRow> = strict(dir, &folder.events)?.0;
    // Each trial's status, as far as `trials.csv` can be read (a damaged
    // row there only loses the damage checks against it, and `smg check`
    // reports it).
    let trials: Vec<TrialRecord> = folder.trials.values().cloned().collect();
    let mut out = Vec::new();
    for f in files {
        let names = recording_names(&f).expect("a per-frame file name");
        let id = f.trim_end_matches("_frames.csv").to_string();
        let (rows, cut_row): (Vec<FrameRow>, _) = strict(dir, &folder.frames(&f))?;
        let tracker_path = dir.join(&names.tracker);
        if !tracker_path.exists() {
            if trial.is_some() {
                bail!(
                    "{}: trial {id} was not recorded (no {}); record with smg run (on by default) or smg demo --record",
                    dir.display(),
                    names.tracker
                );
            }
            out.push(TrialReplay {
                id,
                verdict: Verdict::NotRecorded,
                rows: rows.len() as u64,
                compared: 0,
                mismatches: 0,
                first_mismatch: None,
                rows_unrecorded: rows.len() as u64,
                frames_without_row: 0,
                max_abs_diff: 0.0,
                signal: Vec::new(),
                warnings_compared: None,
                warning_mismatch: None,
                stopped: None,
                video_short: false,
            });
            continue;
        }
        let trial_record = trials.iter().find(|t| t.frames_file == f);
        let complete = trial_record.is_some_and(|t| t.status == TrialStatus::Complete);
        let damaged = |what: String| TrialReplay {
            id: id.clone(),
            verdict: Verdict::Damaged(what),
            rows: rows.len() as u64,
            compared: 0,
            mismatches: 0,
            first_mismatch: None,
            rows_unrecorded: 0,
            frames_without_row: 0,
            max_abs_diff: 0.0,
            signal: Vec::new(),
            video_short: false,
            warnings_compared: None,
            warning_mismatch: None,
            stopped: None,
        };
        if let Some(what) = checksum_damage(dir, &names.checksums) {
            out.push(damaged(what));
            continue;
        }
        if complete {
            let want = trial_record.map_or(0, |t| t.frames);
            if let Some(cut) = &cut_row {
                out.push(damaged(format!(
                    "{f}: damaged: cut at line {} although {TRIALS_FILE} says the trial is complete",
                    cut
                )));
                continue;
            }
            if rows.len() as u64 != want {
                out.push(damaged(format!(
                    "{f}: damaged: {} rows, {TRIALS_FILE} says the complete trial has {want}",
                    rows.len()
                )));
                continue;
            }
        }
        let logged = logged_warnings(&events, &f)?;
        let mut r = replay_trial(
            dir,
            &id,
            &tracker_path,
            &tracking,
            &calibrations,
            Logged {
                rows: &rows,
                warnings: &logged,
            },
            &folder,
        )
        .with_context(|| format!("replay {id}"))?;
        r.stopped = stopped_reason(&events, &f);
        let r = match (&r.verdict, complete) {
            (Verdict::Incomplete | Verdict::Differs, true)
                if r.video_short && r.stopped.is_none() =>
            {
                damaged(format!(
                "{}: damaged: it holds fewer frames than {} lists, although {TRIALS_FILE} says \
                 the trial is complete",
                names.video, names.index
            ))
            }
            // A recording the session itself stopped (and said why) is
            // incomplete, not damaged.
            (Verdict::Incomplete, true) if r.stopped.is_none() => damaged(format!(
                "{}: damaged: it ends before the last {} rows of {f}, although {TRIALS_FILE} says \
                 the trial is complete",
                names.index, r.rows_unrecorded
            )),
            _ => r,
        };
        out.push(r);
    }
    Ok(out)
}

fn replay_trial(
    dir: &Path,
    id: &str,
    tracker_path: &Path,
    tracking: &TrackingParams,
    calibrations: &[CalibrationRow],
    logged: Logged<'_>,
    folder: &SessionFolder,
) -> anyhow::Result<TrialReplay> {
    let (rows, logged_warnings) = (logged.rows, logged.warnings);
    let start: TrackerStart = serde_json::from_slice(
        &fs::read(tracker_path).with_context(|| format!("read {}", tracker_path.display()))?,
    )
    .with_context(|| format!("{}: not a tracker start state", tracker_path.display()))?;
    let format_1 = start.format == TRACKER_FORMAT_1;
    if !format_1 && start.format != TRACKER_FORMAT {
        bail!(
            "{}: format {:?}, this replay reads {TRACKER_FORMAT:?} and {TRACKER_FORMAT_1:?}",
            tracker_path.display(),
            start.format
        );
    }
    let anchored = tracking.config == crate::tracking::TrackerConfig::Anchored;
    if format_1 && anchored && !start.points.is_empty() {
        bail!(
            "{}: recorded in format {TRACKER_FORMAT_1:?}, which does not hold the `anchored` \
             tracker's reference frame, point status and filter state, so this trial (tracked \
             with `anchored`) cannot be replayed; recordings in format {TRACKER_FORMAT:?} can",
            tracker_path.display()
        );
    }
    if format_1 && start.anchored.is_some() {
        bail!(
            "{}: field `anchored` in a format {TRACKER_FORMAT_1:?} file",
            tracker_path.display()
        );
    }
    let mapping = match &start.calibration {
        None => None,
        Some(c) => Some(
            rebuild_mapping(calibrations, c, &start.mapping_params).with_context(|| {
                format!(
                    "the calibration {}/{} attempt {} in {CALIBRATIONS_FILE}",
                    c.placement, c.motion, c.attempt
                )
            })?,
        ),
    };
    let index_path = dir.join(&start.video_index_file);
    let index: Vec<VideoIndexRow> = strict(dir, &folder.video_index(&start.video_index_file))?.0;
    // The time the tracker was given with each frame: logged exactly since
    // format 2 (the One Euro filter depends on it); format 1 replays only
    // `paper`, which does not use it.
    let session_t = |ix: &VideoIndexRow| -> anyhow::Result<f64> {
        match (format_1, ix.session_t_s) {
            (true, _) => Ok(ix.t_s),
            (false, Some(t)) => Ok(t),
            (false, None) => bail!(
                "{}: video frame {} has no session_t_s",
                index_path.display(),
                ix.video_frame
            ),
        }
    };
    let mut video = VideoReader::open(&dir.join(&start.video_file))?;
    let video_path: PathBuf = dir.join(&start.video_file);
    let mut frames = index.iter();
    let points: Vec<TrackedPoint> = start
        .points
        .iter()
        .map(|p| TrackedPoint {
            x: p.x,
            y: p.y,
            tracked: p.tracked,
        })
        .collect();
    let first = if start.start_frame {
        frames.next();
        video
            .next_frame()?
            .with_context(|| format!("{}: no start frame", video_path.display()))?
    } else {
        Mat::default()
    };
    let reference = match &start.anchored {
        Some(a) if !start.points.is_empty() => {
            let read = |field: &str, file: &str| -> anyhow::Result<Mat> {
                let name = Path::new(file);
                if file.is_empty()
                    || name.file_name() != Some(name.as_os_str())
                    || name.parent() != Some(Path::new(""))
                {
                    bail!(
                        "{}: field `anchored.{field}`: {:?} is not a file name in the session folder",
                        tracker_path.display(),
                        file
                    );
                }
                Ok(read_reference(&dir.join(file), start.width, start.height)?)
            };
            let r = read("reference_file", &a.reference_file)?;
            let extra = a
                .extra_reference_files
                .iter()
                .map(|f| read("extra_reference_files", f))
                .collect::<anyhow::Result<Vec<_>>>()?;
            Some((r, extra))
        }
        _ => None,
    };
    let resume = match (&start.anchored, &reference) {
        (Some(a), Some((r, extra))) => Some(AnchoredResume {
            reference: r,
            tracker: &a.tracker,
            filter: &a.cursor_filter,
            extra,
        }),
        _ => None,
    };
    let mut live = LiveTracker::resume(tracking.clone(), &first, &points, resume, mapping)
        .with_context(|| {
            format!(
                "{}: rebuild the tracker at the start frame",
                tracker_path.display()
            )
        })?;
    // The quality monitor's timers as the live one had them, so that a
    // condition that began before the trial warns on the same frame.
    if let Some(q) = &start.quality {
        live.restore_quality(q);
    }
    let mut warning: Option<crate::tracking::quality::QualityWarning> = None;
    let mut replayed_warnings: Vec<WarningChange> = Vec::new();
    let by_frame: BTreeMap<u64, &FrameRow> = rows.iter().map(|r| (r.frame, r)).collect();
    let mut r = TrialReplay {
        id: id.to_string(),
        verdict: Verdict::Identical,
        rows: rows.len() as u64,
        compared: 0,
        mismatches: 0,
        first_mismatch: None,
        rows_unrecorded: 0,
        frames_without_row: 0,
        max_abs_diff: 0.0,
        signal: Vec::with_capacity(rows.len()),
        warnings_compared: None,
        warning_mismatch: None,
        stopped: None,
        video_short: false,
    };
    let mut seen = std::collections::BTreeSet::new();
    for ix in frames {
        let Some(image) = video.next_frame()? else {
            // A recording cut short (the process was killed): the rows
            // after it have no frame.
            r.video_short = true;
            break;
        };
        let sample = live
            .frame(&image, session_t(ix)?, false)
            .with_context(|| format!("track video frame {}", ix.video_frame))?;
        let replayed = FrameValues {
            cursor_y: sample.sample.cursor_y,
            cursor_x: sample.sample.cursor_x,
            points_ok: sample.sample.points_ok,
        };
        if let Some(k) = ix.frame {
            r.signal.push((k, replayed));
        }
        let Some(row) = ix.frame.and_then(|k| by_frame.get(&k)) else {
            r.frames_without_row += 1;
            continue;
        };
        seen.insert(row.frame);
        r.compared += 1;
        // As the live runner logs them: a change of the warning on a
        // trial frame, from none at the trial's start.
        let now = live.quality().and_then(|q| q.warning);
        if now != warning {
            warning = now;
            replayed_warnings.push((row.frame, now.map_or("ok", |w| w.code()).to_string()));
        }
        let logged = FrameValues {
            cursor_y: row.cursor_y,
            cursor_x: row.cursor_x,
            points_ok: row.points_ok,
        };
        for (a, b) in [
            (logged.cursor_y, replayed.cursor_y),
            (logged.cursor_x, replayed.cursor_x),
        ] {
            if let (Some(a), Some(b)) = (a, b) {
                r.max_abs_diff = r.max_abs_diff.max((a - b).abs());
            }
        }
        if logged != replayed {
            r.mismatches += 1;
            if r.first_mismatch.is_none() {
                r.first_mismatch = Some(Mismatch {
                    frame: row.frame,
                    logged,
                    replayed,
                });
            }
        }
    }
    r.rows_unrecorded = rows.iter().filter(|x| !seen.contains(&x.frame)).count() as u64;
    if start.quality.is_some() {
        // Only the changes on frames that were replayed.
        let logged: Vec<&WarningChange> = logged_warnings
            .iter()
            .filter(|(k, _)| seen.contains(k))
            .collect();
        r.warnings_compared = Some(logged.len().max(replayed_warnings.len()) as u64);
        let n = logged.len().max(replayed_warnings.len());
        r.warning_mismatch = (0..n).find_map(|i| {
            let (a, b) = (logged.get(i).copied(), replayed_warnings.get(i));
            (a != b).then(|| {
                let show = |c: Option<&WarningChange>| {
                    c.map_or_else(
                        || "nothing".to_string(),
                        |(k, w)| format!("{w} at frame {k}"),
                    )
                };
                format!("logged {}, replayed {}", show(a), show(b))
            })
        });
    }
    // Rows without a frame are a cut-short recording when they are the
    // last ones; anywhere else the files disagree.
    let tail_only = rows
        .iter()
        .skip_while(|x| seen.contains(&x.frame))
        .all(|x| !seen.contains(&x.frame));
    if r.mismatches > 0
        || r.warning_mismatch.is_some()
        || r.frames_without_row > 0
        || (r.rows_unrecorded > 0 && !tail_only)
    {
        r.verdict = Verdict::Differs;
    } else if r.rows_unrecorded > 0 {
        r.verdict = Verdict::Incomplete;
    }
    Ok(r)
}

/// The mapping of calibration attempt `c`, from its rows.
fn rebuild_mapping(
    rows: &[CalibrationRow],
    c: &crate::session::recording::CalibrationRef,
    params: &crate::tracking::mapping::MappingParams,
) -> anyhow::Result<Calibrated> {
    let rows: Vec<&CalibrationRow> = rows
        .iter()
        .filter(|r| r.placement == c.placement && r.motion == c.motion && r.attempt == c.attempt)
        .collect();
    if rows.is_empty() {
        bail!("no rows");
    }
    if !rows.iter().all(|r| r.accepted) {
        bail!("the attempt was not accepted");
    }
    let poses = if c.dof == 2 {
        [Pose::Neutral, Pose::Up, Pose::Right]
    } else {
        [Pose::Neutral, Pose::Up, Pose::Down]
    };
    let n = rows.iter().map(|r| r.point as usize + 1).max().unwrap_or(0);
    let mut pos = vec![vec![None::<(Point, bool)>; n]; 3];
    for r in &rows {
        let Some(k) = poses.iter().position(|p| *p == r.pose) else {
            bail!("a {:?} pose row in a {}-DOF calibration", r.pose, c.dof);
        };
        pos[k][r.point as usize] = Some((Point::new(r.x, r.y), r.tracked));
    }
    let mut pts: Vec<Vec<Point>> = (0..3).map(|_| Vec::with_capacity(n)).collect();
    let mut valid = vec![true; n];
    for (k, pose) in pos.iter().enumerate() {
        for (i, p) in pose.iter().enumerate() {
            let (p, tracked) =
                p.with_context(|| format!("no row for point {i} at {:?}", poses[k]))?;
            pts[k].push(p);
            valid[i] &= tracked;
        }
    }
    Ok(if c.dof == 2 {
        Calibrated::Two(Mapping2::calibrate(
            &pts[0], &pts[1], &pts[2], &valid, params,
        )?)
    } else {
        Calibrated::One(Mapping1::calibrate(
            &pts[0], &pts[1], &pts[2], &valid, params,
        )?)
    })
}

/// The rows of a table of the session folder `dir` as replay needs them:
/// every row sound, with the line of a cut last row (a crash mid-write) if
/// any; ranges the store recorded as cut on a resume are left out. Any other
/// damage (a missing file, a wrong header, a row that does not parse) is an
/// error naming the file and line: replay gives no verdict on such data.
fn strict<T: Clone>(dir: &Path, t: &Table<T>) -> anyhow::Result<(Vec<T>, Option<u64>)> {
    let mut cut = None;
    for d in &t.damage {
        match d.kind {
            DamageKind::Recorded => {}
            DamageKind::CutRow => cut = d.line,
            _ => bail!("{}: {d}", dir.display()),
        }
    }
    Ok((t.values().cloned().collect(), cut))
}

/// What is wrong with a trial's files by its checksums file `name` in
/// `dir` (`None`: every sum matches, or there is no checksums file, as
/// after a killed process or in recordings older than it).
fn checksum_damage(dir: &Path, name: &str) -> Option<String> {
    let path = dir.join(name);
    if !path.exists() {
        return None;
    }
    let sums = match read_checksums(&path) {
        Ok(s) => s,
        Err(e) => return Some(format!("{name}: damaged: {e}")),
    };
    for (file, want) in sums {
        match file_sha256(&dir.join(&file)) {
            Err(e) => return Some(format!("{file}: cannot read: {e} (listed in {name})")),
            Ok(got) if got != want => {
                return Some(format!(
                "{file}: damaged: its sha256 is not the one {name} recorded when the trial closed"
            ))
            }
            Ok(_) => {}
        }
    }
    None
}
