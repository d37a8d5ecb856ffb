//! The session engine: a pure state machine that walks a protocol's plan
//! ([`Protocol::plan`]). Investigator actions, tracker samples and clock
//! ticks go in ([`Input`]); effects come out ([`Effect`]): rows for the
//! store, the participant's display state, the investigator's prompt with
//! the actions allowed now, and the mapping the tracker should use.
//!
//! The engine enforces the study's rules (paper §IV): steps in plan order,
//! consent before anything else, the recalibration limit (after it the
//! placement–motion combination is recorded not viable and its trials are
//! skipped), unbounded practice, timed trials that end themselves, the 2-DOF
//! orthogonality test for the right pose, interrupted trials redone under a
//! new run number, and skips with a reason. An action that is not allowed
//! is refused with a reason and changes nothing. There is no IO, no thread
//! and no wall clock here: time is whatever the caller's ticks and samples
//! say, so tests run a two-minute trial in microseconds. The runner turns
//! effects into store calls and screen updates.

mod actions;
mod answers;
mod calibrate;
mod trial;
mod types;
mod view;
mod walk;

use std::collections::HashMap;
use std::mem;

use nalgebra::Vector2;

pub use types::*;

use crate::protocol::{
    Limit, MotionKind, PlanKind, PlanStep, Pose, Protocol, Task2d, Trajectory1d,
};
use crate::session::label::Label;
use crate::session::metrics::{self, Segment, DEFAULT_COVERAGE_GRID_N};
use crate::session::records::{
    CalibrationRow, EventKind, EventRow, FrameRow, TrialRecord, TrialStatus, PAUSE_END,
    PAUSE_START, SIMULATED_MARK,
};
use crate::tracking::mapping::{orthogonal_mask, Mapping1, Mapping2, MappingParams, Point};
use crate::tracking::params::PoseHoldParams;
/// One intake answer checked alone, as the engine checks it at commit: a
/// form refuses a value at its field with the engine's own words.
pub use answers::check_intake;
use answers::Answers;

/// Settings of an engine that are not in the protocol.
#[derive(Debug, Clone, PartialEq)]
pub struct EngineOptions {
    /// Calibration thresholds; the 2-DOF orthogonality tolerance and
    /// fraction come from the protocol instead.
    pub mapping: MappingParams,
    /// Seconds of "get ready" countdown between StartTrial and the trial's
    /// first frame.
    pub countdown_s: f64,
    /// How a calibration pose is held before it is captured.
    pub hold: PoseHoldParams,
}

impl EngineOptions {
    /// The options a session runs with: the calibration thresholds from its
    /// tracking parameters, the rest default. New and resumed sessions alike.
    pub fn from_tracking(tracking: &crate::tracking::params::TrackingParams) -> Self {
        EngineOptions {
            mapping: tracking.mapping.clone(),
            hold: tracking.hold.clone(),
            ..EngineOptions::default()
        }
    }
}

impl Default for EngineOptions {
    fn default() -> Self {
        EngineOptions {
            mapping: MappingParams::default(),
            countdown_s: 3.0,
            hold: PoseHoldParams::default(),
        }
    }
}

/// The engine's state as a UI shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// The current plan step, `None` once the session is over.
    pub step: Option<PlanStep>,
    pub display: Display,
    pub prompt: Prompt,
    pub outcome: Option<SessionOutcome>,
    /// The engine's clock: the latest time seen in a tick or sample.
    pub t_s: f64,
    /// The running trial and its run number (the store's, the per-frame
    /// file's), so a UI never has to guess it.
    pub running: Option<(TrialId, u32)>,
    /// The trial the current step belongs to (its attach, choice,
    /// calibration and practice steps too), named as its trials are: the
    /// one source of a step's placement and motion for titles. `None` for
    /// consent, surveys and the 2-DOF steps before a placement is chosen.
    pub combination: Option<TrialId>,
    /// Where a skip now would continue: the plan index after the steps it
    /// passes over (from the current one), so a UI can say what a skip
    /// also skips before it is confirmed. `None` once the session is over.
    pub skip_to: Option<usize>,
    /// At a calibration: what each pose of it is called for the
    /// participant ("elbow flexed"), from the protocol's motion text
    /// (`protocol::poses`); empty elsewhere.
    pub pose_names: Vec<(Pose, String)>,
    /// At a survey step: its question, scale and the selection so far, for
    /// the participant's display; `None` elsewhere.
    pub survey: Option<SurveyView>,
}

impl TrialId {
    /// The id of the trials of plan step `step`: the one place a trial id
    /// is derived (the engine's trials and rows, the terminal UI's
    /// overview). A 1-D step is named by its placement and motion; a 2-DOF
    /// step by `placement_2d` (the chosen 2-DOF placement, empty before the
    /// choice), the 2-DOF motion and its task (`None` for the steps before
    /// the tasks). Labels as in file names: `BIC`, `selfSelected`,
    /// `letterU`.
    pub fn of_step(step: &PlanStep, placement_2d: Option<&str>) -> TrialId {
        if step.kind.is_2d() {
            TrialId {
                placement: label(placement_2d.unwrap_or_default()),
                motion: label(TWO_DOF_MOTION),
                task: step.kind.task_2d().map(label),
            }
        } else {
            TrialId {
                placement: label(step.placement.as_deref().unwrap_or_default()),
                motion: label(step.motion.map_or("", |m| m.id())),
                task: None,
            }
        }
    }

    /// An id as `trials.csv` holds it (an empty task is the 1-D
    /// trajectory), read back on resume and by the trial log.
    pub fn from_columns(placement: &str, motion: &str, task: &str) -> TrialId {
        TrialId {
            placement: placement.to_string(),
            motion: motion.to_string(),
            task: (!task.is_empty()).then(|| task.to_string()),
        }
    }

    /// The motion label of every 2-DOF trial id (`twoDof`), as file names
    /// and `trials.csv` hold it.
    pub fn two_dof_motion() -> String {
        label(TWO_DOF_MOTION)
    }

    /// Whether this is a trial of the 2-DOF phase.
    pub fn is_two_dof(&self) -> bool {
        self.motion == TrialId::two_dof_motion()
    }

    /// How people read it: `BIC prescribed`, `2-DOF workspace at SCM`.
    pub fn title(&self) -> String {
        if self.is_two_dof() {
            let task = self.task.as_deref().unwrap_or("phase");
            if self.placement.is_empty() {
                format!("2-DOF {task}")
            } else {
                format!("2-DOF {task} at {}", self.placement)
            }
        } else {
            match &self.task {
                Some(t) => format!("{} {} {t}", self.placement, self.motion),
                None => format!("{} {}", self.placement, self.motion),
            }
        }
    }
}

/// Start of the decision event that records a self-selected motion
/// (`self-selected motion at BIC: wrist extension`), read back on resume.
pub const CHOSEN_MOTION_EVENT: &str = "self-selected motion at ";

/// Motion label of the 2-DOF phase in trial ids.
const TWO_DOF_MOTION: &str = "two_dof";
/// The placement of a skipped 2-DOF task's `trials.csv` row when the skip
/// came before the 2-DOF placement was chosen.
pub const SKIPPED_UNCHOSEN_PLACEMENT: &str = "none";

/// Survey answers being entered (item id, value) and the item in focus.
type SurveyDraft = (Vec<(String, String)>, Option<String>);

/// The walk through one session.
#[derive(Debug, Clone)]
pub struct Engine {
    protocol: Protocol,
    plan: Vec<PlanStep>,
    options: EngineOptions,
    trajectory: Trajectory1d,
    /// Index of the current step; `plan.len()` once over.
    index: usize,
    state: StepState,
    outcome: Option<SessionOutcome>,
    now: f64,
    /// Highest run begun per trial id.
    runs: HashMap<TrialId, u32>,
    /// Complete runs per trial id: a task's attempts count across a
    /// recalibration (the protocol's `attempts` are per task).
    completions: HashMap<TrialId, u32>,
    /// Calibration attempts finished per calibrate step (index), so that
    /// coming back from practice keeps counting.
    attempts_used: HashMap<usize, u32>,
    /// Attempt numbers of calibration rows per (placement, motion) label.
    attempt_numbers: HashMap<(String, String), u32>,
    repositionings: u32,
    /// Self-selected motion per placement, as chosen.
    chosen_motion: HashMap<String, String>,
    placement_2d: Option<String>,
    /// Mean up–down point distance of the calibration in use (1-DOF).
    updown_px: Option<f64>,
    /// Why no trial or practice may run until a calibration is accepted:
    /// the source was lost (and came back, or will), so the tracker's points
    /// and the mapping belong to a stream that is gone. `None` once a
    /// calibration made after the loss is accepted.
    stale_mapping: Option<String>,
    newest_points: Option<Vec<TrackedPoint>>,
    newest_cursor: (Option<f64>, Option<f64>),
    out: Vec<Effect>,
    /// A rest break is on (the terminal UI's pause notes,
    /// `records::PAUSE_START` .. `PAUSE_END`): the participant sees "Paused".
    paused: bool,
    /// The survey answers being entered at this step, not yet committed
    /// ([`Action::SurveyDraft`]), and the item in focus.
    draft: Option<SurveyDraft>,
}

#[derive(Debug, Clone, PartialEq)]
enum StepState {
    /// Waiting for Confirm (consent, attach) or Choose.
    Waiting,
    Answering(Answers),
    Calibrating(Cal),
    Practising {
        since: f64,
    },
    Trial {
        phase: TrialPhase,
        completed: u32,
    },
    Over,
}

#[derive(Debug, Clone, PartialEq)]
struct Cal {
    captured: Vec<(Pose, Vec<TrackedPoint>)>,
    /// Once every pose is captured: the mapping, or why there is none.
    result: Option<Result<Calibrated, String>>,
    /// A pose being held for capture.
    hold: Option<Hold>,
    /// How the last hold ended (shown until the next one starts).
    cue: Option<HoldCue>,
}

/// A pose held for capture: the tracker's points of every sample until
/// `until`.
#[derive(Debug, Clone, PartialEq)]
struct Hold {
    pose: Pose,
    until: f64,
    frames: Vec<Vec<TrackedPoint>>,
}

#[derive(Debug, Clone, PartialEq)]
enum TrialPhase {
    Ready,
    Countdown { until: f64 },
    Running(Run),
}

#[derive(Debug, Clone, PartialEq)]
struct Run {
    id: TrialId,
    run: u32,
    t0: f64,
    frames: Vec<FrameRow>,
}

fn label(id: &str) -> String {
    // Protocol ids are validated to map onto labels; keep the id otherwise.
    Label::from_id(id).map_or_else(|_| id.to_string(), |l| l.to_string())
}

fn to_points(p: &[TrackedPoint]) -> Vec<Point> {
    p.iter().map(|p| Vector2::new(p.x, p.y)).collect()
}
impl Engine {
    /// An engine at the first step of `protocol`'s plan. `seed` is the
    /// trajectory seed the session logs. The first effects (entering the
    /// first step) are returned by the first
    /// [`Engine::handle`], or at once by [`Engine::take_effects`].
    pub fn new(protocol: &Protocol, seed: u64, options: EngineOptions) -> Engine {
        let mut e = Engine::bare(protocol, seed, options, 0.0);
        e.enter(0);
        e
    }

    /// An engine that continues a session which stopped at plan step
    /// `step_index` at time `t_s`, given the rows the store read back
    /// (`trials` for run numbers, `calibrations` for attempt numbers).
    ///
    /// What the stopped process held in memory is gone, so a step that
    /// needs it is redone from the step that builds it: practice and trials
    /// from their calibration (the tracker has no mapping), 2-DOF steps from
    /// the placement choice. Recalibration limits count again from that
    /// calibration step.
    pub fn resume_at(
        protocol: &Protocol,
        seed: u64,
        options: EngineOptions,
        step_index: usize,
        t_s: f64,
        trials: &[TrialRecord],
        calibrations: &[CalibrationRow],
    ) -> Engine {
        let mut e = Engine::bare(protocol, seed, options, t_s);
        for t in trials {
            if let Some(run) = t.run {
                let id = TrialId::from_columns(&t.placement, &t.motion, &t.task);
                let r = e.runs.entry(id).or_insert(0);
                *r = (*r).max(run);
            }
        }
        for c in calibrations {
            let n = e
                .attempt_numbers
                .entry((c.placement.clone(), c.motion.clone()))
                .or_insert(0);
            *n = (*n).max(c.attempt);
        }
        let stopped = step_index.min(e.plan.len());
        let at = e.restart_point(stopped);
        if at < e.plan.len() {
            let detail = if at == stopped {
                format!("resumed at {}", e.plan[at].id)
            } else {
                format!(
                    "resumed at {} (stopped at {}, which needs it redone)",
                    e.plan[at].id, e.plan[stopped].id
                )
            };
            e.event(EventKind::Decision, &e.plan[at].id.clone(), detail);
        }
        e.enter(at);
        e
    }

    fn bare(protocol: &Protocol, seed: u64, options: EngineOptions, t_s: f64) -> Engine {
        Engine {
            protocol: protocol.clone(),
            plan: protocol.plan(),
            options,
            trajectory: protocol.trajectory_1d(seed),
            index: 0,
            state: StepState::Over,
            outcome: None,
            now: t_s,
            runs: HashMap::new(),
            completions: HashMap::new(),
            attempts_used: HashMap::new(),
            attempt_numbers: HashMap::new(),
            repositionings: 0,
            chosen_motion: HashMap::new(),
            placement_2d: None,
            updown_px: None,
            stale_mapping: None,
            newest_points: None,
            newest_cursor: (None, None),
            out: Vec::new(),
            paused: false,
            draft: None,
        }
    }

    /// The plan this engine walks.
    pub fn plan(&self) -> &[PlanStep] {
        &self.plan
    }

    /// Index of the current step (`plan().len()` once the session is over),
    /// what a runner saves for resume.
    pub fn step_index(&self) -> usize {
        self.index
    }

    pub fn is_over(&self) -> bool {
        self.outcome.is_some()
    }

    /// Effects produced since the last call (those of construction, before
    /// any input).
    pub fn take_effects(&mut self) -> Vec<Effect> {
        mem::take(&mut self.out)
    }

    /// Feeds one input; returns its effects, or why an action is refused
    /// (the engine is then unchanged and no effect is produced).
    pub fn handle(&mut self, input: Input) -> Result<Vec<Effect>, Refused> {
        match input {
            Input::Action(a) => {
                let kind = a.kind();
                let allowed = self.allowed();
                if !allowed.contains(&kind) {
                    return Err(self.refuse(kind, self.why_not(kind)));
                }
                // Work on a copy: a payload that turns out invalid must leave
                // the engine as it was.
                let mut next = self.clone();
                next.act(a).map_err(|reason| self.refuse(kind, reason))?;
                *self = next;
            }
            Input::Sample(s) => {
                self.clock(s.t_s);
                self.sample(s);
            }
            Input::Tick { t_s } => self.clock(t_s),
            Input::DiskFull { reason } => {
                let step = self.step_id();
                self.event(EventKind::Fault, &step, format!("disk full: {reason}"));
                self.interrupt(&format!("disk full: {reason}"));
            }
            Input::SourceLost { reason } => {
                // The tracker's points went with the source: a pose must
                // not be captured from them.
                self.newest_points = None;
                let step = self.step_id();
                self.event(EventKind::Fault, &step, format!("source lost: {reason}"));
                self.interrupt(&format!("source lost: {reason}"));
                // Poses captured from the old stream cannot be mixed with
                // poses of the new one: the attempt ends, not counted
                // against the limit (nobody judged it).
                if let StepState::Calibrating(cal) = &mut self.state {
                    if let Some(h) = cal.hold.take() {
                        cal.cue = Some(HoldCue::Moved {
                            pose: h.pose,
                            reason: format!("source lost: {reason}"),
                        });
                    }
                }
                if let StepState::Calibrating(cal) = &self.state {
                    if !cal.captured.is_empty() {
                        self.finish_attempt(false, format!("source lost: {reason}"));
                        self.enter(self.index);
                    }
                }
                if self.outcome.is_none() {
                    self.stale_mapping = Some(reason);
                }
            }
        }
        Ok(self.take_effects())
    }

    fn refuse(&self, action: ActionKind, reason: String) -> Refused {
        Refused {
            action,
            step: self.step_id(),
            reason,
            allowed: self.allowed(),
        }
    }

    fn step_id(&self) -> String {
        self.plan
            .get(self.index)
            .map_or_else(String::new, |s| s.id.clone())
    }

    fn step(&self) -> &PlanStep {
        &self.plan[self.index]
    }

    fn event(&mut self, kind: EventKind, step: &str, detail: impl Into<String>) {
        self.out.push(Effect::Event {
            t_s: self.now,
            kind,
            step: step.to_string(),
            detail: detail.into(),
        });
    }
}

#[cfg(test)]
mod tests;
