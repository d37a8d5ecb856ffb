//! The engine's vocabulary: what goes in ([`Input`], [`Action`], [`Sample`]),
//! what comes out ([`Effect`], [`Display`], [`Prompt`]), and why an action is
//! refused ([`Refused`]).
//!
//! Plain data, no behaviour beyond naming: the rules that connect inputs to
//! effects live in the engine itself. Effect rows carry the monotonic session
//! time `t_s` only; the runner adds the wall clock when it hands them to the
//! store, so the engine never reads a clock.

use std::fmt;

use crate::protocol::Pose;
use crate::session::metrics::TrialErrors;
use chrono::{DateTime, Utc};

use crate::session::records::{CalibrationRow, EventKind, FrameRow, TrialStatus};
use crate::tracking::mapping::{Mapping1, Mapping2};

/// Something that happened, in the order the runner saw it.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// A decision or entry by the investigator.
    Action(Action),
    /// The tracker's newest sample.
    Sample(Sample),
    /// The caller's clock: seconds since the session started (monotonic; a
    /// simulated clock in demos and tests).
    Tick { t_s: f64 },
    /// The frame source failed (disconnect, too many bad frames). A running
    /// trial is interrupted.
    SourceLost { reason: String },
    /// A write failed because the disk is full (`session::storage`): a
    /// running trial is interrupted with the reason, its rows so far kept;
    /// the runner then stops, leaving the session to be resumed.
    DiskFull { reason: String },
}

/// An investigator's action.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Go on: consent signed, probe attached, survey done, practice done.
    Confirm,
    /// Keep the current point positions as this pose.
    CapturePose(Pose),
    AcceptCalibration,
    RejectCalibration {
        reason: String,
    },
    StartTrial,
    /// Start a new calibration attempt (from calibration, practice or a
    /// trial that has not started).
    Recalibrate,
    /// 2-DOF: the probe is moved; the poses are captured again.
    Reposition,
    Skip {
        reason: String,
    },
    /// Interrupts a running trial (it can be redone); anywhere else ends the
    /// session as aborted.
    Abort {
        reason: String,
    },
    Note {
        text: String,
    },
    /// An answer to a survey item or an intake field (`item` is its id; for
    /// a ranking, the option id).
    SurveyAnswer {
        item: String,
        value: String,
    },
    /// A review page's answers committed together: every one is checked
    /// (in order, so an intake condition can depend on an earlier answer)
    /// before any is recorded; one refusal records none of them.
    SurveyAnswers {
        answers: Vec<(String, String)>,
    },
    /// The self-selected motion, or the 2-DOF placement.
    Choose {
        value: String,
    },
    /// The survey answers as the investigator is entering them (not yet
    /// committed, nothing recorded): shown on the participant's display,
    /// `focus` the item being answered.
    SurveyDraft {
        answers: Vec<(String, String)>,
        focus: Option<String>,
    },
}

/// An action without its payload: what a help bar lists.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ActionKind {
    Confirm,
    CapturePose(Pose),
    AcceptCalibration,
    RejectCalibration,
    StartTrial,
    Recalibrate,
    Reposition,
    Skip,
    Abort,
    Note,
    SurveyAnswer,
    Choose,
}

impl Action {
    pub fn kind(&self) -> ActionKind {
        match self {
            Action::Confirm => ActionKind::Confirm,
            Action::CapturePose(p) => ActionKind::CapturePose(*p),
            Action::AcceptCalibration => ActionKind::AcceptCalibration,
            Action::RejectCalibration { .. } => ActionKind::RejectCalibration,
            Action::StartTrial => ActionKind::StartTrial,
            Action::Recalibrate => ActionKind::Recalibrate,
            Action::Reposition => ActionKind::Reposition,
            Action::Skip { .. } => ActionKind::Skip,
            Action::Abort { .. } => ActionKind::Abort,
            Action::Note { .. } => ActionKind::Note,
            Action::SurveyAnswer { .. }
            | Action::SurveyAnswers { .. }
            | Action::SurveyDraft { .. } => ActionKind::SurveyAnswer,
            Action::Choose { .. } => ActionKind::Choose,
        }
    }
}

impl fmt::Display for ActionKind {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self {
            ActionKind::Confirm => f.write_str("confirm"),
            ActionKind::CapturePose(p) => write!(f, "capture {}", p.id()),
            ActionKind::AcceptCalibration => f.write_str("accept calibration"),
            ActionKind::RejectCalibration => f.write_str("reject calibration"),
            ActionKind::StartTrial => f.write_str("start trial"),
            ActionKind::Recalibrate => f.write_str("recalibrate"),
            ActionKind::Reposition => f.write_str("reposition"),
            ActionKind::Skip => f.write_str("skip"),
            ActionKind::Abort => f.write_str("abort"),
            ActionKind::Note => f.write_str("note"),
            ActionKind::SurveyAnswer => f.write_str("answer"),
            ActionKind::Choose => f.write_str("choose"),
        }
    }
}

/// One tracked point in working-image pixels (x right, y down).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackedPoint {
    pub x: f64,
    pub y: f64,
    /// Whether optical flow still tracks it.
    pub tracked: bool,
}

/// A tracker sample. The tracker applies the mapping the engine last sent
/// ([`Effect::UseMapping`]); before any mapping the cursor is `None`.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Seconds since the session started, on the same clock as ticks.
    pub t_s: f64,
    pub cursor_y: Option<f64>,
    /// 2-DOF only.
    pub cursor_x: Option<f64>,
    pub points_ok: u32,
    /// The point positions, needed while calibrating (poses are captured
    /// from the newest sample that has them).
    pub points: Option<Vec<TrackedPoint>>,
}

/// Which trial: labels as they appear in file names and `trials.csv`
/// (`BIC`, `selfSelected`, `letterU`).
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TrialId {
    pub placement: String,
    pub motion: String,
    /// `None` for the 1-D trajectory.
    pub task: Option<String>,
}

/// How a trial ended, with its metrics (computed with
/// [`crate::session::metrics`]).
#[derive(Debug, Clone, PartialEq)]
pub struct TrialSummary {
    pub id: TrialId,
    pub run: u32,
    /// Trial n of N of its placement and motion (1-D trials), for titles;
    /// `None` for 2-DOF tasks and for trials read back from `trials.csv`,
    /// which does not number them.
    pub trial_of: Option<(u32, u32)>,
    pub status: TrialStatus,
    pub start_t_s: f64,
    pub end_t_s: f64,
    pub frames: u64,
    /// Overall and per segment (1-D) or overall only (2-D); `None` for an
    /// interrupted trial (its frames are on disk; a partial trial's numbers
    /// are not comparable with complete ones).
    pub errors: Option<TrialErrors>,
    /// 1-D: mean distance between the points at the up and down poses of the
    /// calibration the trial used.
    pub updown_distance_px: Option<f64>,
    /// 2-D: fraction of the workspace grid the cursor visited.
    pub coverage: Option<f64>,
    /// The motion performed: the protocol's prescribed motion or the
    /// participant's self-selected choice (1-D); empty for 2-DOF tasks.
    pub motion_description: String,
    pub reason: String,
}

/// One point of one pose of a calibration attempt.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationPoint {
    pub pose: Pose,
    pub point: u32,
    pub x: f64,
    pub y: f64,
    pub tracked: bool,
}

/// A finished calibration attempt (accepted or not), one row per point and
/// pose for `calibrations.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationAttempt {
    pub t_s: f64,
    pub step: String,
    pub placement: String,
    pub motion: String,
    /// Counts every attempt of this placement and motion in the session.
    pub attempt: u32,
    pub points: Vec<CalibrationPoint>,
    pub accepted: bool,
    pub reason: String,
}

impl CalibrationAttempt {
    /// The attempt's `calibrations.csv` rows, stamped with the wall-clock
    /// time the runner read when it received the effect.
    pub fn rows(&self, wall: DateTime<Utc>) -> Vec<CalibrationRow> {
        self.points
            .iter()
            .map(|p| CalibrationRow {
                t_s: self.t_s,
                wall_time: wall,
                placement: self.placement.clone(),
                motion: self.motion.clone(),
                attempt: self.attempt,
                pose: p.pose,
                point: p.point,
                x: p.x,
                y: p.y,
                tracked: p.tracked,
                accepted: self.accepted,
                reason: self.reason.clone(),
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
            })
            .collect()
    }
}

/// A mapping the tracker should apply from now on.
#[derive(Debug, Clone, PartialEq)]
pub enum Calibrated {
    One(Mapping1),
    Two(Mapping2),
}

/// What a point on the calibration display looks like.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointColour {
    /// Where the point was when a pose was captured.
    Captured(Pose),
    /// Tracked now.
    Live,
    /// Lost by optical flow.
    Lost,
    /// 2-DOF guided right pose: moves orthogonally enough (magenta).
    Qualifying,
    /// 2-DOF guided right pose: does not (green).
    NotQualifying,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisplayPoint {
    pub x: f64,
    pub y: f64,
    pub colour: PointColour,
}

/// What the participant's screen shows. Coordinates are screen fractions, 0
/// at the top / left; image points are working-image pixels.
#[derive(Debug, Clone, PartialEq)]
pub enum Display {
    Instruction {
        text: String,
        /// Whole seconds left before a trial starts.
        countdown: Option<u32>,
    },
    Calibration {
        /// The pose to capture next, `None` when all are captured.
        awaiting: Option<Pose>,
        points: Vec<DisplayPoint>,
        /// 2-DOF right pose: (qualifying, available) points now.
        qualifying: Option<(usize, usize)>,
        /// 2-DOF, once neutral and up are captured: the conditioning and
        /// the cursor at each pose if the calibration were finished now
        /// (the current frame as the right pose until it is captured).
        calib2d: Option<Box<crate::tracking::calib2d::Calib2dPreview>>,
        /// The pose-hold cue: counting down, captured, or not (moved).
        hold: Option<HoldCue>,
    },
    Task1d {
        /// `None` in practice: the cursor moves freely.
        target_y: Option<f64>,
        cursor_y: Option<f64>,
    },
    Task2d {
        target: Option<(f64, f64)>,
        cursor: Option<(f64, f64)>,
        /// The task's path, drawn faintly; empty in practice.
        path: Vec<(f64, f64)>,
        /// Where the target starts (the path's first point), while the
        /// trial counts down; `None` otherwise.
        start: Option<(f64, f64)>,
        /// Whole seconds left before the trial starts, while it counts
        /// down (the path and its start are shown meanwhile).
        countdown: Option<u32>,
    },
}

/// A survey on the participant's screen: the instrument's question and
/// scale, and the investigator's current selection as it is entered (the
/// draft of [`Action::SurveyDraft`], or the answers already recorded).
#[derive(Debug, Clone, PartialEq)]
pub struct SurveyView {
    pub title: String,
    /// The instrument's prompt; empty when it has none.
    pub prompt: String,
    pub kind: SurveyKind,
    pub items: Vec<SurveyItemView>,
    /// Index into `items` of the item being answered.
    pub focus: Option<usize>,
}

/// How a survey's items are answered, as the participant sees it.
#[derive(Debug, Clone, PartialEq)]
pub enum SurveyKind {
    /// Self-Assessment Manikin: each item is a dimension drawn as figures.
    Sam,
    /// A numeric scale with anchor words (Likert, rating).
    Scale,
    /// One of listed choices (the item's `anchors` are the choice labels).
    Choice,
    /// Rank the options 1..=N; `never` is the label of "never", if allowed.
    Ranking { never: Option<String> },
    /// Free text.
    Text,
}

/// One item of a [`SurveyView`].
#[derive(Debug, Clone, PartialEq)]
pub struct SurveyItemView {
    pub id: String,
    pub text: String,
    /// Scale bounds (scaled kinds); (1, N) for a ranking.
    pub min: i64,
    pub max: i64,
    /// Endpoint words (low, high) or one per point; choice labels.
    pub anchors: Vec<String>,
    /// Choice ids, parallel to `anchors` (choice kind only).
    pub codes: Vec<String>,
    /// The selection: a scale point, a choice id, a rank or `never`, text.
    pub selected: Option<String>,
}

/// The cue of a calibration pose being held ("hold… 3 2 1 — captured").
#[derive(Debug, Clone, PartialEq)]
pub enum HoldCue {
    /// `pose` is being held: whole seconds left (3, 2, 1).
    Holding { pose: Pose, left: u32 },
    /// `pose` was captured from a steady hold.
    Captured(Pose),
    /// The hold of `pose` was not steady (or the source was lost): why. The
    /// pose can be held again.
    Moved { pose: Pose, reason: String },
}

/// What the investigator reads, and the actions allowed now (a help bar is
/// built from `allowed`, so the keys shown are the actions accepted).
#[derive(Debug, Clone, PartialEq)]
pub struct Prompt {
    /// Index of the plan step, `None` when the session is over.
    pub step_index: Option<usize>,
    pub step_id: String,
    pub text: String,
    /// Where the step stands, e.g. "attempt 2 of 4; captured neutral, up".
    pub status: String,
    pub allowed: Vec<ActionKind>,
}

/// How the session ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SessionOutcome {
    Completed,
    Aborted,
}

/// What the runner must do, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    /// The session is now at this plan step (store: `enter_step`).
    EnterStep {
        t_s: f64,
        index: usize,
        id: String,
    },
    /// A row of `events.csv` (decisions, notes, faults, skips).
    Event {
        t_s: f64,
        kind: EventKind,
        step: String,
        detail: String,
    },
    /// A row of `surveys.csv`; intake fields use instrument `intake`.
    Survey {
        t_s: f64,
        step: String,
        placement: String,
        instrument: String,
        item: String,
        response: String,
    },
    Calibration(CalibrationAttempt),
    /// Give the tracker this mapping.
    UseMapping(Calibrated),
    /// A calibration pose was captured on the frame just tracked (the
    /// tracker may keep that frame as a further reference,
    /// `tracking.robust.multi_reference`); nothing is written for it.
    PoseCaptured(Pose),
    /// Open a trial's per-frame file (the store numbers the run; the engine
    /// numbers it the same way, counting every run begun for the id).
    BeginTrial {
        t_s: f64,
        id: TrialId,
        run: u32,
    },
    /// A row of the running trial's per-frame file.
    Frame(FrameRow),
    /// Close the running trial with its `trials.csv` row.
    FinishTrial(TrialSummary),
    /// A survey or intake item left unanswered by a skip: a `surveys.csv`
    /// row with status `skipped`.
    SurveySkipped {
        t_s: f64,
        step: String,
        placement: String,
        instrument: String,
        item: String,
        reason: String,
    },
    /// A trial skipped before it ran: a `trials.csv` row with status
    /// `skipped`.
    TrialSkipped {
        t_s: f64,
        id: TrialId,
        motion_description: String,
        reason: String,
    },
    /// A placement–motion(–task) combination is not viable.
    NotViable {
        t_s: f64,
        id: TrialId,
        reason: String,
    },
    SessionEnd {
        t_s: f64,
        outcome: SessionOutcome,
    },
}

/// An action that is not allowed now. The engine is unchanged.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refused {
    pub action: ActionKind,
    pub step: String,
    pub reason: String,
    pub allowed: Vec<ActionKind>,
}

impl fmt::Display for Refused {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let allowed: Vec<String> = self.allowed.iter().map(|a| a.to_string()).collect();
        write!(
            f,
            "{} refused at step {}: {} (allowed now: {})",
            self.action,
            if self.step.is_empty() {
                "(none)"
            } else {
                &self.step
            },
            self.reason,
            allowed.join(", ")
        )
    }
}

impl std::error::Error for Refused {}
