//! The rows of the session's CSV files, as typed values, with the exact
//! column names of each file (documented in `docs/codebook.md`).
//!
//! Responsible for what a row holds and how it maps to CSV cells (times as
//! RFC 3339 UTC with milliseconds, absent values as empty cells). Not
//! responsible for where the rows go or when they are flushed: that is
//! [`super::store`].

use std::fmt;

use chrono::{DateTime, SecondsFormat, Utc};
use serde::{Deserialize, Serialize};

use super::metrics::TrackingSample;
use crate::tracking::suitability::{Readout, Reason, Verdict};

/// When something happened: seconds since the session started (a monotonic
/// clock, or the simulated clock in demos and tests) and the wall clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stamp {
    pub t_s: f64,
    pub wall: DateTime<Utc>,
}

impl Stamp {
    /// A stamp for the wall-clock time `wall` in a session that started at
    /// `session_start`. Used when no monotonic clock spans the two (after a
    /// resume, the original process's clock is gone).
    pub fn from_wall(session_start: DateTime<Utc>, wall: DateTime<Utc>) -> Stamp {
        let t_s = (wall - session_start).num_milliseconds() as f64 / 1e3;
        Stamp { t_s, wall }
    }
}

/// Wall-clock times in every CSV: RFC 3339, UTC (`Z`), milliseconds.
pub fn format_wall(t: &DateTime<Utc>) -> String {
    t.to_rfc3339_opts(SecondsFormat::Millis, true)
}

/// Parse a wall-clock cell written by [`format_wall`] (any RFC 3339 offset is
/// accepted and converted to UTC).
pub fn parse_wall(s: &str) -> Result<DateTime<Utc>, chrono::ParseError> {
    DateTime::parse_from_rfc3339(s).map(|t| t.with_timezone(&Utc))
}

pub(crate) mod wall_serde {
    use super::*;
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(t: &DateTime<Utc>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&format_wall(t))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<DateTime<Utc>, D::Error> {
        let s = String::deserialize(d)?;
        parse_wall(&s).map_err(|e| serde::de::Error::custom(format!("time {s:?}: {e}")))
    }
}

/// What an `events.csv` row records.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// The session folder was created.
    SessionStart,
    /// The session was reopened after its process ended.
    SessionResume,
    /// The session was ended (completed or aborted).
    SessionEnd,
    /// The session's process stopped cleanly before the session ended (the
    /// investigator quit, or the runner stopped on an error); `detail` says
    /// at which step and why. A process that was killed leaves none, and
    /// the next `session_resume` says so.
    SessionStop,
    /// Frame counts over a trial, or over a process's whole run: frames
    /// the source delivered, tracked and dropped, and how often the
    /// terminal UI redrew meanwhile (`key=value` pairs, docs/codebook.md).
    FrameStats,
    /// The protocol moved to another step.
    Step,
    /// An investigator's decision (accept, reject, recalibrate, skip, abort…).
    Decision,
    /// A free-text note by the investigator.
    Note,
    /// Something went wrong (source disconnect, bad frame, damaged file…).
    Fault,
    /// A trial began; `detail` is its per-frame file name.
    TrialStart,
    /// A trial ended; `detail` is its per-frame file name and status.
    TrialEnd,
    /// A trial found unfinished on resume; `detail` is its per-frame file.
    TrialInterrupted,
    /// A placement–motion combination was recorded as not viable.
    NotViable,
    /// Another clock read together with the session clock (the Lab
    /// Streaming Layer's, when `--lsl` streams), at the start and after a
    /// resume: `clock=lsl lsl_s=… session_t_s=…`, to align the session's
    /// files with a recording of the streams.
    ClockSync,
    /// The live source's check on `smg run`'s setup screen, before the
    /// session folder was made: its verdict and figures
    /// (`source=ok|degraded reason="…" seconds=… frames=… rate=…`).
    SourceCheck,
    /// The tracking quality warning shown to the investigator changed
    /// during a trial: `<per-frame file> frame <k>: <code>: <text>` when a
    /// warning begins, `<per-frame file> frame <k>: ok` when it clears
    /// (docs/codebook.md); `smg replay` compares them.
    Quality,
    /// The placement's suitability readout (issue 20) when the probe was
    /// declared attached and with each calibration attempt:
    /// `<what>: verdict=… reason="…" <figures>` (docs/codebook.md).
    Suitability,
    /// The disk the recordings need, checked before the session began
    /// (`session::storage`): `need_bytes=… free_bytes=… trial_s=…
    /// frame=WxH fps=… verdict=ok|low`.
    Storage,
}

/// Suffix of the decisions and notes of a simulated investigator in
/// `events.csv`.
pub const SIMULATED_MARK: &str = " [simulated]";

/// The note the terminal UI writes when the investigator pauses for a rest
/// break, and the start of the one it writes when the pause ends ("pause
/// ended after 40 s"): `note` events the exports read back as one pause.
pub const PAUSE_START: &str = "pause: rest break";
pub const PAUSE_END: &str = "pause ended";

/// One row of `events.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventRow {
    #[serde(serialize_with = "crate::session::number::ser")]
    pub t_s: f64,
    #[serde(with = "wall_serde")]
    pub wall_time: DateTime<Utc>,
    pub kind: EventKind,
    /// Protocol step id the event happened in (empty before the first step).
    pub step: String,
    pub detail: String,
}

pub const EVENTS_HEADER: &[&str] = &["t_s", "wall_time", "kind", "step", "detail"];

impl EventRow {
    pub fn new(at: Stamp, kind: EventKind, step: &str, detail: impl Into<String>) -> EventRow {
        EventRow {
            t_s: at.t_s,
            wall_time: at.wall,
            kind,
            step: step.to_owned(),
            detail: detail.into(),
        }
    }
}

/// One row of `surveys.csv`: one answer to one item (long format).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurveyRow {
    #[serde(serialize_with = "crate::session::number::ser")]
    pub t_s: f64,
    #[serde(with = "wall_serde")]
    pub wall_time: DateTime<Utc>,
    /// Protocol step id the survey was given in.
    pub step: String,
    /// Placement the survey is about, empty for intake and final surveys.
    pub placement: String,
    /// Instrument id, e.g. `sam`, `likert`, `ranking`.
    pub instrument: String,
    /// Item id within the instrument, e.g. `valence`, or a placement id for
    /// the ranking.
    pub item: String,
    /// Response code as the data dictionary defines it (a number, `never`,
    /// or free text).
    pub response: String,
    /// True when the answer came from the simulated participant (demo).
    pub simulated: bool,
    /// `answered`, or `skipped` for an item of a step skipped before it
    /// was answered (then `response` is empty).
    pub status: SurveyStatus,
    /// Why it was skipped (the investigator's reason); empty when answered.
    pub reason: String,
}

/// Whether a `surveys.csv` row is an answer or a skipped item.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SurveyStatus {
    Answered,
    Skipped,
}

pub const SURVEYS_HEADER: &[&str] = &[
    "t_s",
    "wall_time",
    "step",
    "placement",
    "instrument",
    "item",
    "response",
    "simulated",
    "status",
    "reason",
];

/// A calibration pose (paper §III-C, §III-D): the protocol's, which the
/// data files name in lowercase.
pub use crate::protocol::Pose;

/// One row of `calibrations.csv`: one tracked point at one pose of one
/// calibration attempt.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationRow {
    #[serde(serialize_with = "crate::session::number::ser")]
    pub t_s: f64,
    #[serde(with = "wall_serde")]
    pub wall_time: DateTime<Utc>,
    pub placement: String,
    pub motion: String,
    /// 1 for the first calibration of this placement and motion, counting
    /// recalibrations.
    pub attempt: u32,
    pub pose: Pose,
    /// Index of the point in the tracked set, from 0.
    pub point: u32,
    /// Image position in working-image pixels (x right, y down).
    #[serde(serialize_with = "crate::session::number::ser")]
    pub x: f64,
    #[serde(serialize_with = "crate::session::number::ser")]
    pub y: f64,
    /// Whether optical flow still tracked the point at this pose.
    pub tracked: bool,
    /// Whether the attempt was accepted.
    pub accepted: bool,
    /// Why the attempt was accepted or rejected.
    pub reason: String,
    /// The placement's suitability readout over the attempt's frames
    /// (issue 20; `tracking::suitability`): the verdict, its reason, and
    /// the figures it rests on, the same on every row of the attempt;
    /// empty when there was none (no points, or fewer than 5 frames).
    pub suitability: Option<Verdict>,
    pub suitability_reason: Option<Reason>,
    pub suitability_frames: Option<usize>,
    pub suitability_points: Option<usize>,
    pub suitability_trackable: Option<usize>,
    #[serde(serialize_with = "crate::session::number::ser_opt")]
    pub suitability_corner_quality: Option<f64>,
    #[serde(serialize_with = "crate::session::number::ser_opt")]
    pub suitability_amplitude_px: Option<f64>,
    #[serde(serialize_with = "crate::session::number::ser_opt")]
    pub suitability_jitter_px: Option<f64>,
    #[serde(serialize_with = "crate::session::number::ser_opt")]
    pub suitability_snr: Option<f64>,
    #[serde(serialize_with = "crate::session::number::ser_opt")]
    pub suitability_coherence: Option<f64>,
    #[serde(serialize_with = "crate::session::number::ser_opt")]
    pub suitability_sliding: Option<f64>,
    #[serde(serialize_with = "crate::session::number::ser_opt")]
    pub suitability_separability: Option<f64>,
}

impl CalibrationRow {
    /// Sets the suitability columns from `r` (all empty for `None`).
    pub fn with_suitability(mut self, r: Option<&Readout>) -> CalibrationRow {
        self.suitability = r.map(|r| r.verdict);
        self.suitability_reason = r.and_then(|r| r.reason);
        self.suitability_frames = r.map(|r| r.frames);
        self.suitability_points = r.map(|r| r.points_selected);
        self.suitability_trackable = r.map(|r| r.points_trackable);
        self.suitability_corner_quality = r.map(|r| r.corner_quality);
        self.suitability_amplitude_px = r.map(|r| r.amplitude_px);
        self.suitability_jitter_px = r.map(|r| r.jitter_px);
        self.suitability_snr = r.map(|r| r.snr);
        self.suitability_coherence = r.map(|r| r.coherence);
        self.suitability_sliding = r.map(|r| r.sliding_share);
        self.suitability_separability = r.and_then(|r| r.separability);
        self
    }
}

pub const CALIBRATIONS_HEADER: &[&str] = &[
    "t_s",
    "wall_time",
    "placement",
    "motion",
    "attempt",
    "pose",
    "point",
    "x",
    "y",
    "tracked",
    "accepted",
    "reason",
    "suitability",
    "suitability_reason",
    "suitability_frames",
    "suitability_points",
    "suitability_trackable",
    "suitability_corner_quality",
    "suitability_amplitude_px",
    "suitability_jitter_px",
    "suitability_snr",
    "suitability_coherence",
    "suitability_sliding",
    "suitability_separability",
];

/// One row of a per-frame trial file. 1-D trials leave the `_x` columns
/// empty; a frame without a cursor (tracking lost) leaves the cursor empty.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameRow {
    /// Frame index within the trial, from 0.
    pub frame: u64,
    /// Seconds since the trial started.
    #[serde(serialize_with = "crate::session::number::ser")]
    pub t_s: f64,
    #[serde(serialize_with = "crate::session::number::ser_opt")]
    pub target_y: Option<f64>,
    #[serde(serialize_with = "crate::session::number::ser_opt")]
    pub cursor_y: Option<f64>,
    #[serde(serialize_with = "crate::session::number::ser_opt")]
    pub target_x: Option<f64>,
    #[serde(serialize_with = "crate::session::number::ser_opt")]
    pub cursor_x: Option<f64>,
    /// Points the cursor was computed from in this frame.
    pub points_ok: u32,
    /// Trajectory segment name, empty outside segments.
    pub segment: String,
}

pub const FRAMES_HEADER: &[&str] = &[
    "frame",
    "t_s",
    "target_y",
    "cursor_y",
    "target_x",
    "cursor_x",
    "points_ok",
    "segment",
];

impl TrackingSample for FrameRow {
    fn t_s(&self) -> f64 {
        self.t_s
    }

    /// 1-D when only `y` is present, 2-D when both axes are; otherwise the
    /// frame has no error.
    fn error(&self) -> Option<f64> {
        use super::metrics::{error_1d, error_2d};
        match (self.target_y?, self.cursor_y?, self.target_x, self.cursor_x) {
            (ty, cy, None, None) => Some(error_1d(ty, cy)),
            (ty, cy, Some(tx), Some(cx)) => Some(error_2d(
                nalgebra::Vector2::new(tx, ty),
                nalgebra::Vector2::new(cx, cy),
            )),
            _ => None,
        }
    }
}

/// Outcome of a trial in `trials.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrialStatus {
    Complete,
    Interrupted,
    NotViable,
    /// The investigator skipped the trial before it ran (no run, no frames;
    /// the reason in `reason`).
    Skipped,
}

impl TrialStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            TrialStatus::Complete => "complete",
            TrialStatus::Interrupted => "interrupted",
            TrialStatus::NotViable => "not_viable",
            TrialStatus::Skipped => "skipped",
        }
    }

    pub fn parse(s: &str) -> Option<TrialStatus> {
        [
            TrialStatus::Complete,
            TrialStatus::Interrupted,
            TrialStatus::NotViable,
            TrialStatus::Skipped,
        ]
        .into_iter()
        .find(|st| st.as_str() == s)
    }
}

impl fmt::Display for TrialStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Error metrics of one trajectory segment in a trial row.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentMetric {
    pub name: String,
    pub mae: Option<f64>,
    pub rmse: Option<f64>,
}

/// One row of `trials.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialRecord {
    pub participant: String,
    pub session: u32,
    pub placement: String,
    pub motion: String,
    /// What the motion was: the protocol's prescribed motion, or the one the
    /// participant chose for `selfSelected`; empty where not known (2-DOF
    /// tasks, not-viable records, trials found interrupted on resume).
    pub motion_description: String,
    /// Task label (e.g. `workspace`, `letterU`), empty for the 1-D task.
    pub task: String,
    /// Run number of this placement, motion and task; `None` for a
    /// not-viable record, which has no frames.
    pub run: Option<u32>,
    pub status: TrialStatus,
    pub started_at: Option<DateTime<Utc>>,
    pub ended_at: Option<DateTime<Utc>>,
    /// Seconds since session start.
    pub start_t_s: Option<f64>,
    pub end_t_s: Option<f64>,
    /// Rows in the per-frame file.
    pub frames: u64,
    /// Frames the source delivered that the tracker had to drop.
    pub dropped_frames: u64,
    pub mae: Option<f64>,
    pub rmse: Option<f64>,
    /// One entry per segment column of the session, in column order.
    pub segments: Vec<SegmentMetric>,
    pub updown_distance_px: Option<f64>,
    pub coverage: Option<f64>,
    pub latency_median_ms: Option<f64>,
    pub latency_p99_ms: Option<f64>,
    /// Per-frame file name (in the session folder), empty when none.
    pub frames_file: String,
    pub reason: String,
}

const TRIALS_HEAD: &[&str] = &[
    "participant",
    "session",
    "placement",
    "motion",
    "motion_description",
    "task",
    "run",
    "status",
    "started_at",
    "ended_at",
    "start_t_s",
    "end_t_s",
    "frames",
    "dropped_frames",
    "mae",
    "rmse",
];
const TRIALS_TAIL: &[&str] = &[
    "updown_distance_px",
    "coverage",
    "latency_median_ms",
    "latency_p99_ms",
    "frames_file",
    "reason",
];

/// The `trials.csv` header of a session whose trajectories have the segments
/// `segments`: `mae_<name>` and `rmse_<name>` for each, between the overall
/// metrics and the rest.
pub fn trials_header(segments: &[impl AsRef<str>]) -> Vec<String> {
    let mut h: Vec<String> = TRIALS_HEAD.iter().map(|s| s.to_string()).collect();
    for s in segments {
        h.push(format!("mae_{}", s.as_ref()));
        h.push(format!("rmse_{}", s.as_ref()));
    }
    h.extend(TRIALS_TAIL.iter().map(|s| s.to_string()));
    h
}

fn opt<T: ToString>(v: Option<T>) -> String {
    v.map_or_else(String::new, |v| v.to_string())
}

impl TrialRecord {
    /// The cells of this row under [`trials_header`]`(segments)`. A segment
    /// of the header that the record lacks gets empty cells.
    pub fn to_cells(&self, segments: &[impl AsRef<str>]) -> Vec<String> {
        let mut c = vec![
            self.participant.clone(),
            format!("{:02}", self.session),
            self.placement.clone(),
            self.motion.clone(),
            self.motion_description.clone(),
            self.task.clone(),
            self.run.map_or_else(String::new, |r| format!("{r:02}")),
            self.status.to_string(),
            opt(self.started_at.as_ref().map(format_wall)),
            opt(self.ended_at.as_ref().map(format_wall)),
            opt(self.start_t_s),
            opt(self.end_t_s),
            self.frames.to_string(),
            self.dropped_frames.to_string(),
            opt(self.mae),
            opt(self.rmse),
        ];
        for name in segments {
            let m = self.segments.iter().find(|m| m.name == name.as_ref());
            c.push(opt(m.and_then(|m| m.mae)));
            c.push(opt(m.and_then(|m| m.rmse)));
        }
        c.extend([
            opt(self.updown_distance_px),
            opt(self.coverage),
            opt(self.latency_median_ms),
            opt(self.latency_p99_ms),
            self.frames_file.clone(),
            self.reason.clone(),
        ]);
        c
    }

    /// Read a row back; `header` is the file's header, already checked to be
    /// [`trials_header`]`(segments)`.
    pub fn from_cells(
        header: &[String],
        cells: &[&str],
        segments: &[impl AsRef<str>],
    ) -> Result<TrialRecord, String> {
        if cells.len() != header.len() {
            return Err(format!(
                "{} cells, but the header has {} columns",
                cells.len(),
                header.len()
            ));
        }
        let get = |col: &str| -> &str {
            let i = header
                .iter()
                .position(|h| h == col)
                .expect("header checked");
            cells[i]
        };
        fn num<T: std::str::FromStr>(col: &str, s: &str) -> Result<Option<T>, String> {
            if s.is_empty() {
                return Ok(None);
            }
            s.parse()
                .map(Some)
                .map_err(|_| format!("column {col}: {s:?} is not a number"))
        }
        let time = |col: &str| -> Result<Option<DateTime<Utc>>, String> {
            let s = get(col);
            if s.is_empty() {
                return Ok(None);
            }
            parse_wall(s)
                .map(Some)
                .map_err(|e| format!("column {col}: {s:?} is not an RFC 3339 time: {e}"))
        };
        let req = |col: &str| -> Result<u64, String> {
            num(col, get(col))?.ok_or_else(|| format!("column {col} is empty"))
        };
        let status = TrialStatus::parse(get("status")).ok_or_else(|| {
            format!(
                "column status: {:?} is not complete, interrupted or not_viable",
                get("status")
            )
        })?;
        let mut seg = Vec::new();
        for name in segments {
            let name = name.as_ref();
            let (m, r) = (format!("mae_{name}"), format!("rmse_{name}"));
            seg.push(SegmentMetric {
                name: name.to_owned(),
                mae: num(&m, get(&m))?,
                rmse: num(&r, get(&r))?,
            });
        }
        Ok(TrialRecord {
            participant: get("participant").to_owned(),
            session: num("session", get("session"))?.ok_or("column session is empty")?,
            placement: get("placement").to_owned(),
            motion: get("motion").to_owned(),
            motion_description: get("motion_description").to_owned(),
            task: get("task").to_owned(),
            run: num("run", get("run"))?,
            status,
            started_at: time("started_at")?,
            ended_at: time("ended_at")?,
            start_t_s: num("start_t_s", get("start_t_s"))?,
            end_t_s: num("end_t_s", get("end_t_s"))?,
            frames: req("frames")?,
            dropped_frames: req("dropped_frames")?,
            mae: num("mae", get("mae"))?,
            rmse: num("rmse", get("rmse"))?,
            segments: seg,
            updown_distance_px: num("updown_distance_px", get("updown_distance_px"))?,
            coverage: num("coverage", get("coverage"))?,
            latency_median_ms: num("latency_median_ms", get("latency_median_ms"))?,
            latency_p99_ms: num("latency_p99_ms", get("latency_p99_ms"))?,
            frames_file: get("frames_file").to_owned(),
            reason: get("reason").to_owned(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The header constants are what serde writes for the row types, so a
    /// renamed field cannot silently change a file's layout.
    fn serde_header<T: Serialize>(row: &T) -> Vec<String> {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(row).unwrap();
        let out = String::from_utf8(w.into_inner().unwrap()).unwrap();
        out.lines()
            .next()
            .unwrap()
            .split(',')
            .map(String::from)
            .collect()
    }

    fn stamp() -> Stamp {
        Stamp {
            t_s: 1.5,
            wall: parse_wall("2025-03-04T10:00:01.500Z").unwrap(),
        }
    }

    #[test]
    fn headers_match_row_types() {
        let at = stamp();
        assert_eq!(
            serde_header(&EventRow::new(at, EventKind::Note, "s", "d")),
            EVENTS_HEADER
        );
        let survey = SurveyRow {
            t_s: 0.0,
            wall_time: at.wall,
            step: String::new(),
            placement: String::new(),
            instrument: String::new(),
            item: String::new(),
            response: String::new(),
            simulated: false,
            status: SurveyStatus::Answered,
            reason: String::new(),
        };
        assert_eq!(serde_header(&survey), SURVEYS_HEADER);
        let cal = CalibrationRow {
            t_s: 0.0,
            wall_time: at.wall,
            placement: String::new(),
            motion: String::new(),
            attempt: 1,
            pose: Pose::Up,
            point: 0,
            x: 0.0,
            y: 0.0,
            tracked: true,
            accepted: true,
            reason: String::new(),
            suitability: None,
            suitability_reason: None,
            suitability_frames: None,
            suitability_points: None,
            suitability_trackable: None,
            suitability_corner_quality: None,
            suitability_amplitude_px: None,
            suitability_jitter_px: None,
            suitability_snr: None,
            suitability_coherence: None,
            suitability_sliding: None,
            suitability_separability: None,
        };
        assert_eq!(serde_header(&cal), CALIBRATIONS_HEADER);
        let frame = FrameRow {
            frame: 0,
            t_s: 0.0,
            target_y: None,
            cursor_y: None,
            target_x: None,
            cursor_x: None,
            points_ok: 0,
            segment: String::new(),
        };
        assert_eq!(serde_header(&frame), FRAMES_HEADER);
    }

    #[test]
    fn wall_time_is_rfc3339_utc_millis() {
        let row = EventRow::new(stamp(), EventKind::TrialStart, "bic", "f.csv");
        let mut w = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(Vec::new());
        w.serialize(&row).unwrap();
        let out = String::from_utf8(w.into_inner().unwrap()).unwrap();
        assert_eq!(out, "1.5,2025-03-04T10:00:01.500Z,trial_start,bic,f.csv\n");
    }

    #[test]
    fn trial_record_round_trips_with_segments() {
        let segs = ["stair", "slowsine"];
        let rec = TrialRecord {
            participant: "P03".into(),
            session: 1,
            placement: "BIC".into(),
            motion: "prescribed".into(),
            motion_description: "elbow flexion, \"full\" range".into(),
            task: String::new(),
            run: Some(2),
            status: TrialStatus::Complete,
            started_at: Some(stamp().wall),
            ended_at: None,
            start_t_s: Some(10.25),
            end_t_s: Some(130.25),
            frames: 3600,
            dropped_frames: 3,
            mae: Some(0.125),
            rmse: Some(0.2),
            segments: vec![
                SegmentMetric {
                    name: "stair".into(),
                    mae: Some(0.05),
                    rmse: None,
                },
                SegmentMetric {
                    name: "slowsine".into(),
                    mae: None,
                    rmse: None,
                },
            ],
            updown_distance_px: Some(12.5),
            coverage: None,
            latency_median_ms: None,
            latency_p99_ms: None,
            frames_file: "x.csv".into(),
            reason: "a, \"quoted\" reason".into(),
        };
        let header = trials_header(&segs);
        assert_eq!(header.len(), 16 + 4 + 6);
        assert_eq!(header[16], "mae_stair");
        assert_eq!(header[19], "rmse_slowsine");
        let cells = rec.to_cells(&segs);
        assert_eq!(cells[6], "02");
        assert_eq!(cells[1], "01");
        assert_eq!(cells[4], "elbow flexion, \"full\" range");
        let refs: Vec<&str> = cells.iter().map(String::as_str).collect();
        assert_eq!(TrialRecord::from_cells(&header, &refs, &segs).unwrap(), rec);
        let mut bad = refs.clone();
        bad[7] = "done";
        let e = TrialRecord::from_cells(&header, &bad, &segs).unwrap_err();
        assert!(e.contains("status") && e.contains("done"), "{e}");
    }

    #[test]
    fn frame_error_is_1d_or_2d_by_present_columns() {
        let mut f = FrameRow {
            frame: 0,
            t_s: 0.0,
            target_y: Some(0.5),
            cursor_y: Some(0.25),
            target_x: None,
            cursor_x: None,
            points_ok: 30,
            segment: String::new(),
        };
        assert_eq!(f.error(), Some(0.25));
        f.target_x = Some(0.0);
        assert_eq!(f.error(), None, "target_x without cursor_x");
        f.cursor_x = Some(0.75);
        // distance between (0, 0.5) and (0.75, 0.25)
        assert!((f.error().unwrap() - (0.5625f64 + 0.0625).sqrt()).abs() < 1e-12);
        f.cursor_y = None;
        assert_eq!(f.error(), None);
    }
}
