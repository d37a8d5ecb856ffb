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

mod answers;
mod types;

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
use crate::tracking::calib2d::Calib2dPreview;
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
    /// Whether this is a trial of the 2-DOF phase.
    pub fn is_two_dof(&self) -> bool {
        self.motion == label(TWO_DOF_MOTION)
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

/// A usable 2-DOF calibration's readout for the investigator: which
/// mapping, its conditioning (joint: the angle between the pooled up and
/// right motions), and where the cursor lands at each captured pose
/// (neutral should be x 0 y 1, up x 0 y 0, right x 1 y 1; the paper's
/// mapping moves y at the right pose by the motions' coupling).
fn two_dof_readout(m: &Mapping2, captured: &[(Pose, Vec<TrackedPoint>)]) -> String {
    let mut s = match m.joint() {
        Some(j) => format!(
            "; joint mapping, up and right motions {:.0}° apart",
            j.conditioning().angle_deg
        ),
        None => "; paper mapping".to_string(),
    };
    for (pose, pts) in captured {
        let ok: Vec<bool> = pts.iter().map(|p| p.tracked).collect();
        if let Some(c) = m.cursor(&to_points(pts), &ok) {
            s.push_str(&format!(
                "; {} → x {:.2} y {:.2}",
                pose.id(),
                c.cursor_x,
                c.cursor_y
            ));
        }
    }
    s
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
                let id = TrialId {
                    placement: t.placement.clone(),
                    motion: t.motion.clone(),
                    task: (!t.task.is_empty()).then(|| t.task.clone()),
                };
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

    /// Where a resumed session restarts when it stopped at `index`.
    fn restart_point(&self, index: usize) -> usize {
        let Some(step) = self.plan.get(index) else {
            return index;
        };
        let back_to = |pred: &dyn Fn(&PlanStep) -> bool| {
            self.plan[..=index].iter().rposition(pred).unwrap_or(index)
        };
        match step.kind {
            PlanKind::Practice { .. } | PlanKind::Trial { .. } => back_to(&|s: &PlanStep| {
                matches!(s.kind, PlanKind::Calibrate { .. })
                    && s.placement == step.placement
                    && s.motion == step.motion
            }),
            PlanKind::Calibrate2d { .. }
            | PlanKind::Practice2d { .. }
            | PlanKind::Task2d { .. } => {
                back_to(&|s: &PlanStep| matches!(s.kind, PlanKind::ChoosePlacement2d { .. }))
            }
            _ => index,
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

    /// The current state, as a UI draws it.
    pub fn view(&self) -> View {
        View {
            step: self.plan.get(self.index).cloned(),
            display: self.display(),
            prompt: self.prompt(),
            outcome: self.outcome,
            t_s: self.now,
            running: self.running().map(|r| (r.id.clone(), r.run)),
            combination: self.combination(),
            skip_to: (self.index < self.plan.len()).then(|| self.skip_span()),
            pose_names: self.pose_names(),
            survey: self.survey_view(),
        }
    }

    /// See [`View::combination`].
    fn combination(&self) -> Option<TrialId> {
        let step = self.plan.get(self.index)?;
        if is_2d_kind(&step.kind) {
            let task = match &step.kind {
                PlanKind::Task2d { task, .. } => Some(task.as_str()),
                _ => None,
            };
            self.placement_2d.as_ref()?;
            Some(self.trial_id_2d(task))
        } else {
            (step.placement.is_some() && step.motion.is_some()).then(|| self.trial_id_1d(step))
        }
    }

    /// The actions allowed now.
    pub fn allowed(&self) -> Vec<ActionKind> {
        let mut v = Vec::new();
        let Some(step) = self.plan.get(self.index) else {
            v.push(ActionKind::Note);
            return v;
        };
        match (&step.kind, &self.state) {
            (PlanKind::Consent, _) => v.push(ActionKind::Confirm),
            (PlanKind::Intake, StepState::Answering(a)) => {
                v.push(ActionKind::SurveyAnswer);
                if answers::missing_intake(self.protocol.intake(), a).is_empty() {
                    v.push(ActionKind::Confirm);
                }
                v.push(ActionKind::Skip);
            }
            (PlanKind::Survey { instrument }, StepState::Answering(a)) => {
                v.push(ActionKind::SurveyAnswer);
                let ins = self.protocol.instrument(instrument).expect("validated");
                if answers::missing_survey(ins, a).is_empty() {
                    v.push(ActionKind::Confirm);
                }
                v.push(ActionKind::Skip);
            }
            (PlanKind::Attach, _) => v.extend([ActionKind::Confirm, ActionKind::Skip]),
            (PlanKind::ChooseMotion { .. } | PlanKind::ChoosePlacement2d { .. }, _) => {
                v.extend([ActionKind::Choose, ActionKind::Skip])
            }
            (
                PlanKind::Calibrate { poses, .. } | PlanKind::Calibrate2d { poses, .. },
                StepState::Calibrating(cal),
            ) => {
                let can_capture = self.newest_points.is_some() && cal.hold.is_none();
                if let Some(next) = poses.get(cal.captured.len()) {
                    if can_capture {
                        v.push(ActionKind::CapturePose(*next));
                    }
                }
                if let Some((last, _)) = cal.captured.last() {
                    if can_capture {
                        v.push(ActionKind::CapturePose(*last));
                    }
                }
                if matches!(cal.result, Some(Ok(_))) && cal.hold.is_none() {
                    v.push(ActionKind::AcceptCalibration);
                }
                if !cal.captured.is_empty() {
                    v.push(ActionKind::RejectCalibration);
                }
                if self.can_reposition(step) {
                    v.push(ActionKind::Reposition);
                }
                v.push(ActionKind::Skip);
            }
            (PlanKind::Practice { .. } | PlanKind::Practice2d { .. }, _) => {
                if self.stale_mapping.is_none() {
                    v.push(ActionKind::Confirm);
                }
                v.push(ActionKind::Recalibrate);
                if self.can_reposition(step) {
                    v.push(ActionKind::Reposition);
                }
                v.push(ActionKind::Skip);
            }
            (
                PlanKind::Trial { .. } | PlanKind::Task2d { .. },
                StepState::Trial { phase, completed },
            ) => match phase {
                TrialPhase::Ready => {
                    if self.stale_mapping.is_none() {
                        v.push(ActionKind::StartTrial);
                    }
                    if matches!(step.kind, PlanKind::Task2d { .. }) && *completed > 0 {
                        v.push(ActionKind::Confirm);
                    }
                    // Before the first completion a spent limit makes the
                    // combination not viable (§IV-C); after it, and after a
                    // lost source, recalibrating is a new attempt as long as
                    // the protocol's limit allows one.
                    if *completed == 0 || self.stale_mapping.is_some() || self.recalibration_left()
                    {
                        v.push(ActionKind::Recalibrate);
                    }
                    if *completed == 0 && self.can_reposition(step) {
                        v.push(ActionKind::Reposition);
                    }
                    v.push(ActionKind::Skip);
                }
                TrialPhase::Countdown { .. } | TrialPhase::Running(_) => {}
            },
            _ => {}
        }
        v.push(ActionKind::Abort);
        v.push(ActionKind::Note);
        v
    }

    /// Whether the calibrate step the current step goes back to has an
    /// attempt left under the protocol's recalibration limit (attempts =
    /// the first calibration plus the recalibrations, accepted or not).
    fn recalibration_left(&self) -> bool {
        self.calibrate_step_before().is_some_and(|cal| {
            let used = self.attempts_used.get(&cal).copied().unwrap_or(0);
            self.max_attempts(cal).allows(used + 1)
        })
    }

    fn can_reposition(&self, step: &PlanStep) -> bool {
        let max = match self.calibrate_2d_step() {
            Some(PlanKind::Calibrate2d {
                max_repositionings, ..
            }) => *max_repositionings,
            _ => return false,
        };
        matches!(
            step.kind,
            PlanKind::Calibrate2d { .. } | PlanKind::Practice2d { .. } | PlanKind::Task2d { .. }
        ) && max.allows(self.repositionings + 1)
    }

    fn calibrate_2d_step(&self) -> Option<&PlanKind> {
        self.plan
            .iter()
            .map(|s| &s.kind)
            .find(|k| matches!(k, PlanKind::Calibrate2d { .. }))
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

    fn why_not(&self, kind: ActionKind) -> String {
        let Some(step) = self.plan.get(self.index) else {
            return "the session is over".into();
        };
        let name = step.kind.name();
        match (kind, &self.state) {
            (_, StepState::Trial { phase, .. }) if !matches!(phase, TrialPhase::Ready) => {
                "a trial is running; it ends by itself, or abort it".into()
            }
            (
                ActionKind::CapturePose(_) | ActionKind::AcceptCalibration,
                StepState::Calibrating(cal),
            ) if cal.hold.is_some() => {
                let h = cal.hold.as_ref().expect("holding");
                format!(
                    "the {} pose is being held ({:.0} s left)",
                    h.pose.id(),
                    (h.until - self.now).max(0.0).ceil()
                )
            }
            (ActionKind::CapturePose(p), StepState::Calibrating(cal)) => {
                if self.newest_points.is_none() {
                    "no point positions from the tracker yet".into()
                } else {
                    let poses = match &step.kind {
                        PlanKind::Calibrate { poses, .. } | PlanKind::Calibrate2d { poses, .. } => {
                            poses.to_vec()
                        }
                        _ => Vec::new(),
                    };
                    match poses.get(cal.captured.len()) {
                        Some(next) => format!(
                            "poses are captured in order; capture {} next, not {}",
                            next.id(),
                            p.id()
                        ),
                        None => format!(
                            "every pose is captured; {} is not the last one to retake",
                            p.id()
                        ),
                    }
                }
            }
            (ActionKind::AcceptCalibration, StepState::Calibrating(cal)) => match &cal.result {
                None => "capture every pose first".into(),
                Some(Err(why)) => format!("the calibration cannot be used: {why}"),
                Some(Ok(_)) => "accepted already".into(),
            },
            (ActionKind::RejectCalibration, StepState::Calibrating(_)) => {
                "nothing is captured yet".into()
            }
            (ActionKind::Confirm, StepState::Answering(a)) => {
                let missing = match &step.kind {
                    PlanKind::Intake => answers::missing_intake(self.protocol.intake(), a),
                    PlanKind::Survey { instrument } => answers::missing_survey(
                        self.protocol.instrument(instrument).expect("validated"),
                        a,
                    ),
                    _ => Vec::new(),
                };
                format!(
                    "required items are not answered yet: {} (or skip with a reason)",
                    missing.join(", ")
                )
            }
            (ActionKind::Confirm, StepState::Trial { .. }) => {
                "the trial has not run yet; start it, or skip with a reason".into()
            }
            (ActionKind::Skip, _) if matches!(step.kind, PlanKind::Consent) => {
                "consent comes before anything else; it cannot be skipped".into()
            }
            (ActionKind::Reposition, _) => {
                if matches!(
                    step.kind,
                    PlanKind::Calibrate2d { .. }
                        | PlanKind::Practice2d { .. }
                        | PlanKind::Task2d { .. }
                ) {
                    "the repositioning limit is reached".into()
                } else {
                    "repositioning is part of the 2-DOF phase only".into()
                }
            }
            (
                ActionKind::StartTrial | ActionKind::Confirm,
                StepState::Trial { .. } | StepState::Practising { .. },
            ) if self.stale_mapping.is_some() => self.stale_reason(),
            (ActionKind::Recalibrate, StepState::Trial { .. }) => {
                match self.calibrate_step_before() {
                    Some(cal) => format!(
                    "the recalibration limit is spent ({} of {} attempts used) and this task has \
                     run already",
                    self.attempts_used.get(&cal).copied().unwrap_or(0),
                    self.max_attempts(cal)
                ),
                    None => "no calibration step to go back to".into(),
                }
            }
            _ => format!("not part of a {name} step"),
        }
    }

    /// Why a trial or practice cannot run after a lost source.
    fn stale_reason(&self) -> String {
        format!(
            "the source was lost ({}): the tracker's points and the calibration belong to the \
             old stream; recalibrate on the new one first",
            self.stale_mapping.as_deref().unwrap_or_default()
        )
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

    // ---------------------------------------------------------- stepping

    fn enter(&mut self, index: usize) {
        self.index = index;
        self.draft = None;
        let Some(step) = self.plan.get(index) else {
            self.state = StepState::Over;
            if self.outcome.is_none() {
                self.outcome = Some(SessionOutcome::Completed);
                self.out.push(Effect::SessionEnd {
                    t_s: self.now,
                    outcome: SessionOutcome::Completed,
                });
            }
            return;
        };
        self.out.push(Effect::EnterStep {
            t_s: self.now,
            index,
            id: step.id.clone(),
        });
        self.state = match step.kind {
            PlanKind::Intake | PlanKind::Survey { .. } => StepState::Answering(Answers::new()),
            PlanKind::Calibrate { .. } | PlanKind::Calibrate2d { .. } => {
                StepState::Calibrating(Cal {
                    captured: Vec::new(),
                    result: None,
                    hold: None,
                    cue: None,
                })
            }
            PlanKind::Practice { .. } | PlanKind::Practice2d { .. } => {
                StepState::Practising { since: self.now }
            }
            PlanKind::Trial { .. } => StepState::Trial {
                phase: TrialPhase::Ready,
                completed: 0,
            },
            PlanKind::Task2d { ref task, .. } => StepState::Trial {
                phase: TrialPhase::Ready,
                completed: self
                    .completions
                    .get(&self.trial_id_2d(Some(task)))
                    .copied()
                    .unwrap_or(0),
            },
            _ => StepState::Waiting,
        };
    }

    fn advance(&mut self) {
        self.enter(self.index + 1);
    }

    /// Leaves out the steps `self.index..to`, each with an event saying why,
    /// and enters `to`.
    /// Leave out steps `index..to`, each with a decision event. With
    /// `rows`, a skipped trial gets its `trials.csv` row and a skipped
    /// survey's unanswered items their `surveys.csv` rows (status
    /// `skipped`), so merged tables show what was left out and why; a
    /// not-viable combination has its own row instead.
    fn skip_to(&mut self, to: usize, why: &str, rows: bool) {
        for i in self.index..to {
            let id = self.plan[i].id.clone();
            self.event(EventKind::Decision, &id, format!("skipped: {why}"));
            if rows {
                self.skipped_rows(i, why);
            }
        }
        self.enter(to);
    }

    fn skipped_rows(&mut self, i: usize, why: &str) {
        let step = self.plan[i].clone();
        let answered = match (&self.state, i == self.index) {
            (StepState::Answering(a), true) => a.clone(),
            _ => Answers::new(),
        };
        let items: Vec<(String, String)> = match &step.kind {
            PlanKind::Intake => answers::unanswered_intake(self.protocol.intake(), &answered)
                .into_iter()
                .map(|f| ("intake".to_string(), f))
                .collect(),
            PlanKind::Survey { instrument } => answers::unanswered_survey(
                self.protocol.instrument(instrument).expect("validated"),
                &answered,
            )
            .into_iter()
            .map(|it| (instrument.clone(), it))
            .collect(),
            PlanKind::Trial { .. } => {
                let id = self.trial_id_1d(&step);
                let motion_description = self.motion_description(&step);
                self.out.push(Effect::TrialSkipped {
                    t_s: self.now,
                    id,
                    motion_description,
                    reason: why.to_string(),
                });
                Vec::new()
            }
            PlanKind::Task2d { task, .. } => {
                let mut id = self.trial_id_2d(Some(task));
                if id.placement.is_empty() {
                    // Skipped before the 2-DOF placement was chosen.
                    id.placement = SKIPPED_UNCHOSEN_PLACEMENT.to_string();
                }
                self.out.push(Effect::TrialSkipped {
                    t_s: self.now,
                    id,
                    motion_description: String::new(),
                    reason: why.to_string(),
                });
                Vec::new()
            }
            _ => Vec::new(),
        };
        for (instrument, item) in items {
            self.out.push(Effect::SurveySkipped {
                t_s: self.now,
                step: step.id.clone(),
                placement: step.placement.clone().unwrap_or_default(),
                instrument,
                item,
                reason: why.to_string(),
            });
        }
    }

    /// The end (exclusive) of the run of steps a skip at the current step
    /// leaves out.
    fn skip_span(&self) -> usize {
        let cur = self.step();
        let same = |s: &PlanStep| -> bool {
            if s.phase != cur.phase {
                return false;
            }
            match cur.kind {
                PlanKind::Attach => s.placement == cur.placement,
                PlanKind::ChooseMotion { .. }
                | PlanKind::Calibrate { .. }
                | PlanKind::Practice { .. }
                | PlanKind::Trial { .. } => {
                    s.placement == cur.placement
                        && s.motion == cur.motion
                        && (cur.trial.is_none() || s.trial == cur.trial)
                }
                PlanKind::ChoosePlacement2d { .. }
                | PlanKind::Calibrate2d { .. }
                | PlanKind::Practice2d { .. } => !matches!(s.kind, PlanKind::Survey { .. }),
                _ => false,
            }
        };
        let n = self.plan[self.index + 1..]
            .iter()
            .take_while(|s| same(s))
            .count();
        self.index + 1 + n
    }

    /// The placement–motion combination (or the 2-DOF phase) of the current
    /// step is not viable: record it and go past its remaining steps.
    fn not_viable(&mut self, reason: String) {
        let cur = self.step().clone();
        let (id, end) = if is_2d_kind(&cur.kind) {
            let end = self.index
                + self.plan[self.index..]
                    .iter()
                    .take_while(|s| {
                        s.phase == cur.phase && !matches!(s.kind, PlanKind::Survey { .. })
                    })
                    .count();
            (self.trial_id_2d(None), end)
        } else {
            let end = self.index
                + self.plan[self.index..]
                    .iter()
                    .take_while(|s| {
                        s.phase == cur.phase
                            && s.placement == cur.placement
                            && s.motion == cur.motion
                    })
                    .count();
            (self.trial_id_1d(&cur), end)
        };
        self.out.push(Effect::NotViable {
            t_s: self.now,
            id,
            reason: reason.clone(),
        });
        self.skip_to(end, &format!("not viable ({reason})"), false);
    }

    /// What the motion of a 1-D step is: the placement's prescribed motion,
    /// or the participant's choice for the self-selected one.
    fn motion_description(&self, step: &PlanStep) -> String {
        let Some(pl) = step.placement.as_deref() else {
            return String::new();
        };
        match step.motion {
            Some(MotionKind::Prescribed) => self
                .protocol
                .placement(pl)
                .map(|p| p.prescribed.clone())
                .unwrap_or_default(),
            Some(MotionKind::SelfSelected) => {
                self.chosen_motion.get(pl).cloned().unwrap_or_default()
            }
            None => String::new(),
        }
    }

    /// On resume: the self-selected motions chosen before the stop, from the
    /// session's decision events (the newest choice per placement wins), so
    /// that trials redone after a resume still say what the motion was.
    pub fn restore_choices(&mut self, events: &[EventRow]) {
        for e in events {
            if e.kind != EventKind::Decision {
                continue;
            }
            let Some(rest) = e.detail.strip_prefix(CHOSEN_MOTION_EVENT) else {
                continue;
            };
            let rest = rest.strip_suffix(SIMULATED_MARK).unwrap_or(rest);
            if let Some((pl, value)) = rest.split_once(": ") {
                self.chosen_motion.insert(pl.to_string(), value.to_string());
            }
        }
    }

    fn trial_id_1d(&self, step: &PlanStep) -> TrialId {
        TrialId {
            placement: label(step.placement.as_deref().unwrap_or_default()),
            motion: label(step.motion.map_or("", |m| m.id())),
            task: None,
        }
    }

    fn trial_id_2d(&self, task: Option<&str>) -> TrialId {
        TrialId {
            placement: label(self.placement_2d.as_deref().unwrap_or_default()),
            motion: label(TWO_DOF_MOTION),
            task: task.map(label),
        }
    }

    fn calibration_names(&self) -> (String, String) {
        let step = self.step();
        if is_2d_kind(&step.kind) {
            let id = self.trial_id_2d(None);
            (id.placement, id.motion)
        } else {
            let id = self.trial_id_1d(step);
            (id.placement, id.motion)
        }
    }

    /// The calibrate step that the current practice or trial step goes back
    /// to on Recalibrate / Reposition.
    fn calibrate_step_before(&self) -> Option<usize> {
        let cur = self.step();
        self.plan[..self.index].iter().rposition(|s| match s.kind {
            PlanKind::Calibrate { .. } => s.placement == cur.placement && s.motion == cur.motion,
            PlanKind::Calibrate2d { .. } => s.phase == cur.phase,
            _ => false,
        })
    }

    fn max_attempts(&self, index: usize) -> Limit {
        match self.plan[index].kind {
            PlanKind::Calibrate { max_attempts, .. }
            | PlanKind::Calibrate2d { max_attempts, .. } => max_attempts,
            _ => Limit::Unbounded,
        }
    }

    // ----------------------------------------------------------- actions

    fn act(&mut self, action: Action) -> Result<(), String> {
        let step = self.plan.get(self.index).cloned();
        let sid = self.step_id();
        match action {
            Action::Note { text } => {
                if text.starts_with(PAUSE_START) {
                    self.paused = true;
                } else if text.starts_with(PAUSE_END) {
                    self.paused = false;
                }
                self.event(EventKind::Note, &sid, text);
            }
            Action::SurveyDraft { answers, focus } => {
                // Shown, never recorded: the commit is what counts.
                self.draft = Some((answers, focus));
            }
            Action::Abort { reason } => {
                if self.running().is_some() || self.counting_down() {
                    self.event(EventKind::Decision, &sid, format!("abort trial: {reason}"));
                    self.interrupt(&format!("aborted: {reason}"));
                } else {
                    self.event(
                        EventKind::Decision,
                        &sid,
                        format!("abort session: {reason}"),
                    );
                    self.index = self.plan.len();
                    self.state = StepState::Over;
                    self.outcome = Some(SessionOutcome::Aborted);
                    self.out.push(Effect::SessionEnd {
                        t_s: self.now,
                        outcome: SessionOutcome::Aborted,
                    });
                }
            }
            Action::Skip { reason } => {
                let reason = nonempty(reason, "a skip needs a reason")?;
                let to = self.skip_span();
                self.skip_to(to, &reason, true);
            }
            Action::Confirm => {
                let step = step.expect("allowed only at a step");
                let detail = match step.kind {
                    PlanKind::Consent => "consent confirmed".to_string(),
                    PlanKind::Attach => "probe attached".to_string(),
                    PlanKind::Practice { .. } | PlanKind::Practice2d { .. } => {
                        "practice done".to_string()
                    }
                    PlanKind::Task2d { .. } => "task done".to_string(),
                    _ => "confirmed".to_string(),
                };
                self.event(EventKind::Decision, &sid, detail);
                self.advance();
            }
            Action::SurveyAnswer { item, value } => self.answer(&sid, vec![(item, value)])?,
            Action::SurveyAnswers { answers } => self.answer(&sid, answers)?,
            Action::Choose { value } => {
                let step = step.expect("allowed only at a step");
                let value = value.trim().to_string();
                match &step.kind {
                    PlanKind::ChooseMotion {
                        choices,
                        allow_other,
                    } => {
                        if !(choices.contains(&value) || (*allow_other && !value.is_empty())) {
                            return Err(format!(
                                "{value:?} is not one of the listed motions: {}",
                                choices.join("; ")
                            ));
                        }
                        let pl = step.placement.clone().unwrap_or_default();
                        self.event(
                            EventKind::Decision,
                            &sid,
                            format!("{CHOSEN_MOTION_EVENT}{pl}: {value}"),
                        );
                        self.chosen_motion.insert(pl, value);
                    }
                    PlanKind::ChoosePlacement2d { choices } => {
                        if !choices.contains(&value) {
                            return Err(format!(
                                "{value:?} is not a 2-DOF placement; expected one of {}",
                                choices.join(", ")
                            ));
                        }
                        self.event(
                            EventKind::Decision,
                            &sid,
                            format!("2-DOF placement: {value}"),
                        );
                        self.placement_2d = Some(value);
                    }
                    _ => unreachable!("allowed only at choose steps"),
                }
                self.advance();
            }
            Action::CapturePose(pose) => self.capture(pose)?,
            Action::AcceptCalibration => self.accept(),
            Action::RejectCalibration { reason } => {
                let reason = nonempty(reason, "a rejection needs a reason")?;
                self.event(
                    EventKind::Decision,
                    &sid,
                    format!("reject calibration: {reason}"),
                );
                self.finish_attempt(false, format!("rejected: {reason}"));
                let used = self.bump_attempts(self.index);
                let max = self.max_attempts(self.index);
                if max.allows(used + 1) {
                    self.enter(self.index);
                } else {
                    self.not_viable(format!(
                        "calibration rejected {used} times, the limit of {max} attempts"
                    ));
                }
            }
            Action::Recalibrate => {
                let cal = self
                    .calibrate_step_before()
                    .ok_or("no calibration step to go back to")?;
                let used = self.attempts_used.get(&cal).copied().unwrap_or(0);
                let max = self.max_attempts(cal);
                self.event(EventKind::Decision, &sid, "recalibrate");
                self.clear_mapping();
                if max.allows(used + 1) {
                    self.enter(cal);
                } else {
                    // The limit is spent and control is not adequate: the
                    // combination is not viable (§IV-C).
                    self.not_viable(format!(
                        "recalibration needed after all {max} calibration attempts"
                    ));
                }
            }
            Action::Reposition => {
                self.repositionings += 1;
                let n = self.repositionings;
                self.event(EventKind::Decision, &sid, format!("reposition probe ({n})"));
                if let StepState::Calibrating(cal) = &self.state {
                    if !cal.captured.is_empty() {
                        self.finish_attempt(false, "probe repositioned".into());
                    }
                }
                let cal = if matches!(self.step().kind, PlanKind::Calibrate2d { .. }) {
                    self.index
                } else {
                    self.calibrate_step_before().ok_or("no calibration step")?
                };
                self.clear_mapping();
                self.enter(cal);
            }
            Action::StartTrial => {
                let until = self.now + self.options.countdown_s.max(0.0);
                if let StepState::Trial { phase, .. } = &mut self.state {
                    *phase = TrialPhase::Countdown { until };
                }
                self.event(EventKind::Decision, &sid, "start trial");
                self.clock(self.now);
            }
        }
        Ok(())
    }

    fn clear_mapping(&mut self) {
        self.updown_px = None;
    }

    fn bump_attempts(&mut self, index: usize) -> u32 {
        let n = self.attempts_used.entry(index).or_insert(0);
        *n += 1;
        *n
    }

    /// Checks every answer against the step's answers so far plus the
    /// earlier ones of this batch, then records them all, or none.
    fn answer(&mut self, sid: &str, batch: Vec<(String, String)>) -> Result<(), String> {
        let step = self.step().clone();
        let StepState::Answering(a) = &self.state else {
            unreachable!("allowed only while answering")
        };
        let mut trial = a.clone();
        let mut checked = Vec::with_capacity(batch.len());
        for (item, value) in batch {
            let (instrument, code) = match &step.kind {
                PlanKind::Intake => (
                    "intake".to_string(),
                    answers::check_intake(self.protocol.intake(), &trial, &item, &value)?,
                ),
                PlanKind::Survey { instrument } => {
                    let ins = self.protocol.instrument(instrument).expect("validated");
                    (
                        instrument.clone(),
                        answers::check_survey(ins, &trial, &item, &value)?,
                    )
                }
                _ => unreachable!("answering only in intake and surveys"),
            };
            trial.insert(item.clone(), code.clone());
            checked.push((instrument, item, code));
        }
        self.state = StepState::Answering(trial);
        for (instrument, item, response) in checked {
            self.out.push(Effect::Survey {
                t_s: self.now,
                step: sid.to_string(),
                placement: step.placement.clone().unwrap_or_default(),
                instrument,
                item,
                response,
            });
        }
        Ok(())
    }

    /// CapturePose: the hold begins (or, with no hold time, the newest
    /// points are the pose).
    fn capture(&mut self, pose: Pose) -> Result<(), String> {
        let points = self.newest_points.clone().ok_or("no point positions yet")?;
        self.check_point_count(points.len())?;
        let hold_s = self.options.hold.hold_s;
        if hold_s.is_nan() || hold_s <= 0.0 {
            return self.take_pose(pose, points, String::new());
        }
        let until = self.now + hold_s;
        let sid = self.step_id();
        if let StepState::Calibrating(cal) = &mut self.state {
            cal.hold = Some(Hold {
                pose,
                until,
                frames: Vec::new(),
            });
            cal.cue = None;
        }
        self.event(
            EventKind::Decision,
            &sid,
            format!("hold {} pose for {hold_s} s", pose.id()),
        );
        Ok(())
    }

    fn check_point_count(&self, n: usize) -> Result<(), String> {
        let StepState::Calibrating(cal) = &self.state else {
            unreachable!("allowed only while calibrating")
        };
        if let Some((_, first)) = cal.captured.first() {
            if first.len() != n {
                return Err(format!(
                    "the tracker now has {n} points but {} were captured at {}; reposition or \
                     reject and start again",
                    first.len(),
                    cal.captured[0].0.id()
                ));
            }
        }
        Ok(())
    }

    /// The hold is over: the pose is captured from its frames if it was
    /// steady, else refused with the reason (the pose can be held again).
    fn finish_hold(&mut self) {
        let StepState::Calibrating(cal) = &mut self.state else {
            return;
        };
        let Some(hold) = cal.hold.take() else {
            return;
        };
        let pose = hold.pose;
        let sid = self.step_id();
        let outcome = steady_pose(&hold.frames, self.options.hold.steady_px)
            .and_then(|(pts, how)| self.check_point_count(pts.len()).map(|()| (pts, how)));
        match outcome {
            Ok((points, how)) => {
                self.take_pose(pose, points, format!(" ({how})"))
                    .expect("counts checked");
                if let StepState::Calibrating(cal) = &mut self.state {
                    cal.cue = Some(HoldCue::Captured(pose));
                }
            }
            Err(reason) => {
                self.event(
                    EventKind::Decision,
                    &sid,
                    format!("{} pose not captured: {reason}", pose.id()),
                );
                if let StepState::Calibrating(cal) = &mut self.state {
                    cal.cue = Some(HoldCue::Moved { pose, reason });
                }
            }
        }
    }

    /// `points` are pose `pose` (retaking the last pose replaces it).
    fn take_pose(
        &mut self,
        pose: Pose,
        points: Vec<TrackedPoint>,
        how: String,
    ) -> Result<(), String> {
        self.check_point_count(points.len())?;
        let step = self.step().clone();
        let StepState::Calibrating(cal) = &mut self.state else {
            unreachable!("allowed only while calibrating")
        };
        if cal.captured.last().is_some_and(|(last, _)| *last == pose) {
            cal.captured.pop();
        }
        cal.captured.push((pose, points));
        let all = match &step.kind {
            PlanKind::Calibrate { poses, .. } | PlanKind::Calibrate2d { poses, .. } => {
                cal.captured.len() == poses.len()
            }
            _ => false,
        };
        cal.result = None;
        if all {
            let result = self.compute_mapping(&step);
            if let StepState::Calibrating(cal) = &mut self.state {
                cal.result = Some(result);
            }
        }
        let sid = step.id.clone();
        self.event(
            EventKind::Decision,
            &sid,
            format!("captured {} pose{how}", pose.id()),
        );
        Ok(())
    }

    /// The mapping of the captured poses, or why there is none.
    /// The mapping thresholds a calibration at a step of `kind` uses: the
    /// options' own, with a 2-DOF step's orthogonality tolerance and
    /// qualifying fraction (§III-D). The runner records a calibration's
    /// reference with these, so they are said here once.
    pub fn mapping_params_for(&self, kind: &PlanKind) -> MappingParams {
        match kind {
            PlanKind::Calibrate2d {
                orthogonality_tolerance_deg,
                min_qualifying_fraction,
                ..
            } => MappingParams {
                ortho_tolerance_deg: *orthogonality_tolerance_deg,
                min_ortho_fraction: *min_qualifying_fraction,
                ..self.options.mapping.clone()
            },
            _ => self.options.mapping.clone(),
        }
    }

    fn compute_mapping(&self, step: &PlanStep) -> Result<Calibrated, String> {
        let StepState::Calibrating(cal) = &self.state else {
            unreachable!()
        };
        let get = |p: Pose| -> &[TrackedPoint] {
            cal.captured
                .iter()
                .find(|(q, _)| *q == p)
                .map(|(_, pts)| pts.as_slice())
                .expect("every pose captured")
        };
        let valid: Vec<bool> = (0..cal.captured[0].1.len())
            .map(|i| cal.captured.iter().all(|(_, pts)| pts[i].tracked))
            .collect();
        let n = to_points(get(Pose::Neutral));
        let u = to_points(get(Pose::Up));
        let params = self.mapping_params_for(&step.kind);
        match &step.kind {
            PlanKind::Calibrate2d { .. } => {
                let r = to_points(get(Pose::Right));
                Mapping2::calibrate(&n, &u, &r, &valid, &params)
                    .map(Calibrated::Two)
                    .map_err(|e| e.to_string())
            }
            _ => {
                let d = to_points(get(Pose::Down));
                Mapping1::calibrate(&n, &u, &d, &valid, &params)
                    .map(Calibrated::One)
                    .map_err(|e| e.to_string())
            }
        }
    }

    fn accept(&mut self) {
        let StepState::Calibrating(cal) = &self.state else {
            unreachable!()
        };
        let Some(Ok(mapping)) = cal.result.clone() else {
            unreachable!("allowed only with a mapping")
        };
        let why = match &mapping {
            Calibrated::One(m) => format!("accepted: {} points calibrated", m.calibrated_points()),
            Calibrated::Two(m) => {
                let (q, a) = m.qualifying();
                match m.joint() {
                    Some(j) => format!(
                        "accepted: joint mapping over {q} of {a} points, up and right motions \
                         {:.0}° apart",
                        j.conditioning().angle_deg
                    ),
                    None => format!("accepted: {q} of {a} points qualify for the right pose"),
                }
            }
        };
        self.updown_px = match &mapping {
            Calibrated::One(_) => {
                let get = |p: Pose| cal.captured.iter().find(|(q, _)| *q == p).map(|c| &c.1);
                match (get(Pose::Up), get(Pose::Down)) {
                    (Some(up), Some(down)) => {
                        let (u, d): (Vec<Point>, Vec<Point>) = up
                            .iter()
                            .zip(down)
                            .filter(|(u, d)| u.tracked && d.tracked)
                            .map(|(u, d)| (Vector2::new(u.x, u.y), Vector2::new(d.x, d.y)))
                            .unzip();
                        metrics::mean_point_distance_px(&u, &d).ok().flatten()
                    }
                    _ => None,
                }
            }
            Calibrated::Two(_) => None,
        };
        let sid = self.step_id();
        self.event(EventKind::Decision, &sid, "accept calibration");
        self.finish_attempt(true, why);
        self.bump_attempts(self.index);
        self.stale_mapping = None;
        self.out.push(Effect::UseMapping(mapping));
        self.advance();
    }

    /// Writes the attempt's rows.
    fn finish_attempt(&mut self, accepted: bool, reason: String) {
        let StepState::Calibrating(cal) = &self.state else {
            return;
        };
        let (placement, motion) = self.calibration_names();
        let n = self
            .attempt_numbers
            .entry((placement.clone(), motion.clone()))
            .or_insert(0);
        *n += 1;
        let attempt = *n;
        let points = cal
            .captured
            .iter()
            .flat_map(|(pose, pts)| {
                pts.iter().enumerate().map(|(i, p)| CalibrationPoint {
                    pose: *pose,
                    point: i as u32,
                    x: p.x,
                    y: p.y,
                    tracked: p.tracked,
                })
            })
            .collect();
        self.out.push(Effect::Calibration(CalibrationAttempt {
            t_s: self.now,
            step: self.step_id(),
            placement,
            motion,
            attempt,
            points,
            accepted,
            reason,
        }));
    }

    // ------------------------------------------------------- time, samples

    fn running(&self) -> Option<&Run> {
        match &self.state {
            StepState::Trial {
                phase: TrialPhase::Running(r),
                ..
            } => Some(r),
            _ => None,
        }
    }

    fn counting_down(&self) -> bool {
        matches!(
            self.state,
            StepState::Trial {
                phase: TrialPhase::Countdown { .. },
                ..
            }
        )
    }

    fn length_s(&self) -> f64 {
        match &self.plan.get(self.index).map(|s| &s.kind) {
            Some(PlanKind::Trial { length_s }) => *length_s,
            Some(PlanKind::Task2d { task, .. }) => self.task(task).duration_s(),
            _ => 0.0,
        }
    }

    fn task(&self, id: &str) -> &Task2d {
        self.protocol
            .two_dof()
            .and_then(|t| t.tasks.iter().find(|k| k.id == id))
            .expect("validated: plan tasks exist")
    }

    /// Moves the clock to `t_s` (never back) and runs what is due: the end
    /// of a countdown, of a trial, of a time-limited practice.
    fn clock(&mut self, t_s: f64) {
        if t_s.is_finite() && t_s > self.now {
            self.now = t_s;
        }
        loop {
            match &self.state {
                StepState::Calibrating(Cal { hold: Some(h), .. }) if self.now >= h.until => {
                    self.finish_hold()
                }
                StepState::Trial {
                    phase: TrialPhase::Countdown { until },
                    ..
                } if self.now >= *until => {
                    let t0 = *until;
                    self.begin_run(t0);
                }
                StepState::Trial {
                    phase: TrialPhase::Running(r),
                    ..
                } if self.now >= r.t0 + self.length_s() => {
                    let end = r.t0 + self.length_s();
                    self.end_run(TrialStatus::Complete, end, String::new());
                }
                StepState::Practising { since } => {
                    let limit = match self.step().kind {
                        PlanKind::Practice { limit_s } | PlanKind::Practice2d { limit_s } => {
                            limit_s
                        }
                        _ => None,
                    };
                    match limit {
                        Some(l) if self.now >= since + l => {
                            let sid = self.step_id();
                            self.event(
                                EventKind::Decision,
                                &sid,
                                format!("practice time limit of {l} s reached"),
                            );
                            self.advance();
                        }
                        _ => break,
                    }
                }
                _ => break,
            }
        }
    }

    fn begin_run(&mut self, t0: f64) {
        let step = self.step().clone();
        let id = match &step.kind {
            PlanKind::Task2d { task, .. } => self.trial_id_2d(Some(task)),
            _ => self.trial_id_1d(&step),
        };
        let run = {
            let r = self.runs.entry(id.clone()).or_insert(0);
            *r += 1;
            *r
        };
        self.out.push(Effect::BeginTrial {
            t_s: t0,
            id: id.clone(),
            run,
        });
        if let StepState::Trial { phase, .. } = &mut self.state {
            *phase = TrialPhase::Running(Run {
                id,
                run,
                t0,
                frames: Vec::new(),
            });
        }
    }

    fn end_run(&mut self, status: TrialStatus, end_t_s: f64, reason: String) {
        let step = self.step().clone();
        let StepState::Trial { phase, completed } = &mut self.state else {
            return;
        };
        let TrialPhase::Running(run) = mem::replace(phase, TrialPhase::Ready) else {
            return;
        };
        if status == TrialStatus::Complete {
            *completed += 1;
            *self.completions.entry(run.id.clone()).or_insert(0) += 1;
        }
        let completed = *completed;
        let is_2d = matches!(step.kind, PlanKind::Task2d { .. });
        let (errors, coverage) = if status != TrialStatus::Complete {
            (None, None)
        } else if is_2d {
            let cursor: Vec<Vector2<f64>> = run
                .frames
                .iter()
                .filter_map(|f| Some(Vector2::new(f.cursor_x?, f.cursor_y?)))
                .collect();
            (
                Some(metrics::trial_errors(&run.frames, &[])),
                metrics::workspace_coverage(&cursor, DEFAULT_COVERAGE_GRID_N).ok(),
            )
        } else {
            let segments: Vec<Segment> = self
                .trajectory
                .segments()
                .iter()
                .map(|s| Segment::new(s.id.clone(), s.start_s, s.end_s))
                .collect();
            (Some(metrics::trial_errors(&run.frames, &segments)), None)
        };
        let trial_of = step.trial.map(|n| {
            let total = self
                .plan
                .iter()
                .filter(|s| {
                    matches!(s.kind, PlanKind::Trial { .. })
                        && s.placement == step.placement
                        && s.motion == step.motion
                })
                .count();
            (n, total as u32)
        });
        self.out.push(Effect::FinishTrial(TrialSummary {
            id: run.id,
            run: run.run,
            trial_of,
            status,
            start_t_s: run.t0,
            end_t_s,
            frames: run.frames.len() as u64,
            errors,
            updown_distance_px: if is_2d { None } else { self.updown_px },
            coverage,
            motion_description: if is_2d {
                String::new()
            } else {
                self.motion_description(&step)
            },
            reason,
        }));
        if status == TrialStatus::Complete {
            let done = match step.kind {
                PlanKind::Task2d { attempts, .. } => !attempts.allows(completed + 1),
                _ => true,
            };
            if done {
                self.advance();
            }
        }
    }

    /// A running trial ends as interrupted (a countdown is called off); the
    /// step stays, so the trial can be redone under a new run number.
    fn interrupt(&mut self, reason: &str) {
        if self.running().is_some() {
            self.end_run(TrialStatus::Interrupted, self.now, reason.to_string());
        } else if let StepState::Trial { phase, .. } = &mut self.state {
            *phase = TrialPhase::Ready;
        }
    }

    fn sample(&mut self, s: Sample) {
        if let Some(p) = &s.points {
            self.newest_points = Some(p.clone());
            if let StepState::Calibrating(Cal { hold: Some(h), .. }) = &mut self.state {
                h.frames.push(p.clone());
            }
        }
        self.newest_cursor = (s.cursor_y, s.cursor_x);
        let Some(step) = self.plan.get(self.index) else {
            return;
        };
        let is_2d = matches!(step.kind, PlanKind::Task2d { .. });
        let task = match &step.kind {
            PlanKind::Task2d { task, .. } => Some(self.task(task).clone()),
            _ => None,
        };
        let StepState::Trial {
            phase: TrialPhase::Running(run),
            ..
        } = &mut self.state
        else {
            return;
        };
        let t = s.t_s - run.t0;
        if t < 0.0 {
            return;
        }
        let row = if is_2d {
            let (tx, ty) = task.expect("2-D task").target_2d(t);
            FrameRow {
                frame: run.frames.len() as u64,
                t_s: t,
                target_y: Some(ty),
                cursor_y: s.cursor_y,
                target_x: Some(tx),
                cursor_x: s.cursor_x,
                points_ok: s.points_ok,
                segment: String::new(),
            }
        } else {
            FrameRow {
                frame: run.frames.len() as u64,
                t_s: t,
                target_y: Some(self.trajectory.target_1d(t)),
                cursor_y: s.cursor_y,
                target_x: None,
                cursor_x: None,
                points_ok: s.points_ok,
                segment: self
                    .trajectory
                    .segment_at(t)
                    .map_or_else(String::new, |g| g.id.clone()),
            }
        };
        run.frames.push(row.clone());
        self.out.push(Effect::Frame(row));
    }

    // ------------------------------------------------------------- views

    /// What the participant's screen shows now.
    fn display(&self) -> Display {
        let rest = || Display::Instruction {
            text: "Please rest while the investigator prepares the next step.".into(),
            countdown: None,
        };
        let Some(step) = self.plan.get(self.index) else {
            return Display::Instruction {
                text: "The session is over. Thank you!".into(),
                countdown: None,
            };
        };
        let (cy, cx) = self.newest_cursor;
        if self.paused && self.running().is_none() {
            return Display::Instruction {
                text: "Paused: take a rest.".into(),
                countdown: None,
            };
        }
        match (&step.kind, &self.state) {
            (PlanKind::Consent, _) => Display::Instruction {
                text: self.protocol.consent_text().trim().to_string(),
                countdown: None,
            },
            (PlanKind::Survey { instrument }, _) => {
                let ins = self.protocol.instrument(instrument).expect("validated");
                Display::Instruction {
                    text: if ins.prompt.is_empty() {
                        ins.title.clone()
                    } else {
                        format!("{}: {}", ins.title, ins.prompt)
                    },
                    countdown: None,
                }
            }
            (PlanKind::Calibrate { poses, .. }, StepState::Calibrating(cal))
            | (PlanKind::Calibrate2d { poses, .. }, StepState::Calibrating(cal)) => {
                self.calibration_display(poses, cal)
            }
            (PlanKind::Practice { .. }, _) => Display::Task1d {
                target_y: None,
                cursor_y: cy,
            },
            (PlanKind::Practice2d { .. }, _) => Display::Task2d {
                target: None,
                cursor: cx.zip(cy),
                path: Vec::new(),
                start: None,
                countdown: None,
            },
            (
                PlanKind::Task2d { task, .. },
                StepState::Trial {
                    phase: TrialPhase::Countdown { until },
                    ..
                },
            ) => {
                // The participant sees where the target will start and the
                // path it will take while the seconds count down.
                let task = self.task(task);
                Display::Task2d {
                    target: None,
                    cursor: cx.zip(cy),
                    path: task.points.clone(),
                    start: task.points.first().copied(),
                    countdown: Some((until - self.now).ceil().max(0.0) as u32),
                }
            }
            (_, StepState::Trial { phase, .. }) => match phase {
                TrialPhase::Ready => Display::Instruction {
                    text: "Get ready to follow the target.".into(),
                    countdown: None,
                },
                TrialPhase::Countdown { until } => Display::Instruction {
                    text: "Get ready to follow the target.".into(),
                    countdown: Some((until - self.now).ceil().max(0.0) as u32),
                },
                TrialPhase::Running(run) => {
                    let t = (self.now - run.t0).max(0.0);
                    match &step.kind {
                        PlanKind::Task2d { task, .. } => {
                            let task = self.task(task);
                            Display::Task2d {
                                target: Some(task.target_2d(t)),
                                cursor: cx.zip(cy),
                                path: task.points.clone(),
                                start: None,
                                countdown: None,
                            }
                        }
                        _ => Display::Task1d {
                            target_y: Some(self.trajectory.target_1d(t)),
                            cursor_y: cy,
                        },
                    }
                }
            },
            _ => rest(),
        }
    }

    /// The names of the current calibration's poses for the participant.
    fn pose_names(&self) -> Vec<(Pose, String)> {
        let Some(step) = self.plan.get(self.index) else {
            return Vec::new();
        };
        let (poses, two_dof) = match &step.kind {
            PlanKind::Calibrate { poses, .. } => (poses, false),
            PlanKind::Calibrate2d { poses, .. } => (poses, true),
            _ => return Vec::new(),
        };
        let motion = self.motion_description(step);
        poses
            .iter()
            .map(|p| (*p, crate::protocol::poses::pose_name(&motion, *p, two_dof)))
            .collect()
    }

    /// A survey step as the participant sees it: the instrument, and the
    /// draft being entered (else the answers recorded so far).
    fn survey_view(&self) -> Option<SurveyView> {
        let step = self.plan.get(self.index)?;
        let PlanKind::Survey { instrument } = &step.kind else {
            return None;
        };
        let ins = self.protocol.instrument(instrument)?;
        let recorded = match &self.state {
            StepState::Answering(a) => a.clone(),
            _ => Answers::new(),
        };
        let (draft, focus) = match &self.draft {
            Some((d, f)) => (Some(d), f.clone()),
            None => (None, None),
        };
        let selected = |id: &str| -> Option<String> {
            match draft {
                Some(d) => d.iter().find(|(k, _)| k == id).map(|(_, v)| v.clone()),
                None => recorded.get(id).cloned(),
            }
        };
        let scale = ins.kind.scale();
        let (kind, items): (SurveyKind, Vec<SurveyItemView>) = match &ins.kind {
            crate::protocol::InstrumentKind::Ranking {
                options,
                allow_never,
                never_label,
            } => (
                SurveyKind::Ranking {
                    never: allow_never.then(|| never_label.clone()),
                },
                options
                    .iter()
                    .map(|o| SurveyItemView {
                        id: o.id.clone(),
                        text: o.label.clone(),
                        min: 1,
                        max: options.len() as i64,
                        anchors: Vec::new(),
                        codes: Vec::new(),
                        selected: selected(&o.id),
                    })
                    .collect(),
            ),
            k => {
                let kind = match k {
                    crate::protocol::InstrumentKind::Sam { .. } => SurveyKind::Sam,
                    crate::protocol::InstrumentKind::FreeText => SurveyKind::Text,
                    crate::protocol::InstrumentKind::Choice { .. } => SurveyKind::Choice,
                    _ => SurveyKind::Scale,
                };
                let choices = match k {
                    crate::protocol::InstrumentKind::Choice { choices, .. } => choices.clone(),
                    _ => Vec::new(),
                };
                (
                    kind,
                    ins.items
                        .iter()
                        .map(|it| SurveyItemView {
                            id: it.id.clone(),
                            text: it.text.clone(),
                            min: scale.map_or(1, |s| s.min),
                            max: scale.map_or(choices.len() as i64, |s| s.max),
                            anchors: if choices.is_empty() {
                                it.anchors.clone()
                            } else {
                                choices.iter().map(|c| c.label.clone()).collect()
                            },
                            codes: choices.iter().map(|c| c.id.clone()).collect(),
                            selected: selected(&it.id),
                        })
                        .collect(),
                )
            }
        };
        let focus = match focus {
            Some(f) => items.iter().position(|i| i.id == f),
            // Nothing entered yet: the first item not answered.
            None => items
                .iter()
                .position(|i| i.selected.is_none())
                .or((!items.is_empty()).then_some(0)),
        };
        Some(SurveyView {
            title: ins.title.clone(),
            prompt: ins.prompt.clone(),
            kind,
            items,
            focus,
        })
    }

    fn calibration_display(&self, poses: &[Pose; 3], cal: &Cal) -> Display {
        let mut points: Vec<DisplayPoint> = Vec::new();
        for (pose, pts) in &cal.captured {
            points.extend(pts.iter().filter(|p| p.tracked).map(|p| DisplayPoint {
                x: p.x,
                y: p.y,
                colour: PointColour::Captured(*pose),
            }));
        }
        let awaiting = poses.get(cal.captured.len()).copied();
        let mut qualifying = None;
        let calib2d = self
            .newest_points
            .as_ref()
            .and_then(|live| self.live_calib2d(cal, live))
            .map(Box::new);
        if let Some(live) = &self.newest_points {
            let mask = self.live_qualification(cal, live);
            if let Some(m) = &mask {
                let available = live.iter().filter(|p| p.tracked).count();
                qualifying = Some((m.iter().filter(|q| **q).count(), available));
            }
            points.extend(live.iter().enumerate().map(|(i, p)| DisplayPoint {
                x: p.x,
                y: p.y,
                colour: match (&mask, p.tracked) {
                    (_, false) => PointColour::Lost,
                    (Some(m), true) if m[i] => PointColour::Qualifying,
                    (Some(_), true) => PointColour::NotQualifying,
                    (None, true) => PointColour::Live,
                },
            }));
        }
        let hold = match &cal.hold {
            Some(h) => Some(HoldCue::Holding {
                pose: h.pose,
                left: (h.until - self.now).ceil().max(1.0) as u32,
            }),
            None => cal.cue.clone(),
        };
        Display::Calibration {
            awaiting,
            points,
            qualifying,
            calib2d,
            hold,
        }
    }

    /// 2-DOF, once neutral and up are captured: the calibration's figures
    /// if it were finished now (`tracking::calib2d`).
    fn live_calib2d(&self, cal: &Cal, live: &[TrackedPoint]) -> Option<Calib2dPreview> {
        let kind = &self.step().kind;
        if !matches!(kind, PlanKind::Calibrate2d { .. }) {
            return None;
        }
        let get = |p: Pose| cal.captured.iter().find(|(q, _)| *q == p).map(|c| &c.1);
        let (n, u) = (get(Pose::Neutral)?, get(Pose::Up)?);
        let r = get(Pose::Right);
        if n.len() != live.len() || u.len() != n.len() || r.is_some_and(|r| r.len() != n.len()) {
            return None;
        }
        let valid: Vec<bool> = (0..n.len())
            .map(|i| n[i].tracked && u[i].tracked && r.is_none_or(|r| r[i].tracked))
            .collect();
        let live_ok: Vec<bool> = live.iter().map(|p| p.tracked).collect();
        let r = r.map(|r| to_points(r));
        Some(Calib2dPreview::compute(
            &to_points(n),
            &to_points(u),
            r.as_deref(),
            &valid,
            &to_points(live),
            &live_ok,
            &self.mapping_params_for(kind),
        ))
    }

    /// 2-DOF, once neutral and up are captured: which live points would
    /// qualify as the right pose now (§III-D, the magenta points).
    fn live_qualification(&self, cal: &Cal, live: &[TrackedPoint]) -> Option<Vec<bool>> {
        let kind = &self.step().kind;
        if !matches!(kind, PlanKind::Calibrate2d { .. }) {
            return None;
        }
        let get = |p: Pose| cal.captured.iter().find(|(q, _)| *q == p).map(|c| &c.1);
        let (n, u) = (get(Pose::Neutral)?, get(Pose::Up)?);
        if n.len() != live.len() {
            return None;
        }
        let valid: Vec<bool> = (0..n.len())
            .map(|i| n[i].tracked && u[i].tracked && live[i].tracked)
            .collect();
        let params = self.mapping_params_for(kind);
        Some(orthogonal_mask(
            &to_points(n),
            &to_points(u),
            &to_points(live),
            &valid,
            &params,
        ))
    }

    fn prompt(&self) -> Prompt {
        let Some(step) = self.plan.get(self.index) else {
            return Prompt {
                step_index: None,
                step_id: String::new(),
                text: match self.outcome {
                    Some(SessionOutcome::Aborted) => "The session was aborted.".into(),
                    _ => "The session is complete.".into(),
                },
                status: String::new(),
                allowed: self.allowed(),
            };
        };
        Prompt {
            step_index: Some(self.index),
            step_id: step.id.clone(),
            text: step.prompt.clone(),
            status: self.status(step),
            allowed: self.allowed(),
        }
    }

    fn status(&self, step: &PlanStep) -> String {
        let s = self.step_status(step);
        match (&self.state, &self.stale_mapping) {
            (StepState::Practising { .. } | StepState::Trial { .. }, Some(why)) => {
                format!("{s}; source lost ({why}): recalibrate before any trial or practice")
            }
            _ => s,
        }
    }

    fn step_status(&self, step: &PlanStep) -> String {
        match &self.state {
            StepState::Answering(a) => {
                let missing = match &step.kind {
                    PlanKind::Intake => answers::missing_intake(self.protocol.intake(), a),
                    PlanKind::Survey { instrument } => answers::missing_survey(
                        self.protocol.instrument(instrument).expect("validated"),
                        a,
                    ),
                    _ => Vec::new(),
                };
                if missing.is_empty() {
                    format!("{} answered; confirm to go on", a.len())
                } else {
                    format!(
                        "{} answered; still required: {}",
                        a.len(),
                        missing.join(", ")
                    )
                }
            }
            StepState::Calibrating(cal) => {
                let used = self.attempts_used.get(&self.index).copied().unwrap_or(0);
                let captured: Vec<&str> = cal.captured.iter().map(|(p, _)| p.id()).collect();
                let mut s = format!(
                    "attempt {} of {}; captured: {}",
                    used + 1,
                    self.max_attempts(self.index),
                    if captured.is_empty() {
                        "none".to_string()
                    } else {
                        captured.join(", ")
                    }
                );
                match (&cal.hold, &cal.cue) {
                    (Some(h), _) => s.push_str(&format!(
                        "; holding {}: {:.0} s",
                        h.pose.id(),
                        (h.until - self.now).ceil().max(1.0)
                    )),
                    (None, Some(HoldCue::Captured(p))) => {
                        s.push_str(&format!("; {} captured from a steady hold", p.id()))
                    }
                    (None, Some(HoldCue::Moved { pose, reason })) => {
                        s.push_str(&format!("; {} not captured: {reason}", pose.id()))
                    }
                    (None, Some(HoldCue::Holding { .. }) | None) => {}
                }
                match &cal.result {
                    Some(Ok(Calibrated::Two(m))) => {
                        s.push_str("; calibration usable");
                        s.push_str(&two_dof_readout(m, &cal.captured));
                    }
                    Some(Ok(_)) => s.push_str("; calibration usable"),
                    Some(Err(e)) => s.push_str(&format!("; cannot be used: {e}")),
                    None => {}
                }
                if let Display::Calibration {
                    qualifying: Some((q, a)),
                    ..
                } = self.display()
                {
                    s.push_str(&format!("; {q} of {a} points qualify now"));
                }
                s
            }
            StepState::Practising { since } => {
                let done = (self.now - since).max(0.0);
                match step.kind {
                    PlanKind::Practice {
                        limit_s: Some(limit),
                    }
                    | PlanKind::Practice2d {
                        limit_s: Some(limit),
                    } => {
                        // Said before the limit ends it (the last 5 s, or
                        // the last third of a short practice).
                        let left = (limit - done).max(0.0);
                        let warn = left <= (limit / 3.0).min(5.0);
                        let mut s = format!("practising: {:.0} of {limit:.0} s", done.floor());
                        if warn {
                            s.push_str(&format!(
                                "; ends by itself in {:.0} s",
                                left.ceil().max(1.0)
                            ));
                        }
                        s
                    }
                    _ => format!("practising for {done:.0} s"),
                }
            }
            StepState::Trial { phase, completed } => match phase {
                TrialPhase::Ready => format!("{completed} complete; ready to start"),
                TrialPhase::Countdown { until } => {
                    format!("starting in {:.0} s", (until - self.now).max(0.0))
                }
                TrialPhase::Running(r) => format!(
                    "run {} running: {:.0} of {:.0} s",
                    r.run,
                    self.now - r.t0,
                    self.length_s()
                ),
            },
            StepState::Waiting => match (&step.kind, step.placement.as_ref()) {
                (PlanKind::ChooseMotion { .. }, Some(p)) => {
                    format!("placement {p}")
                }
                _ => String::new(),
            },
            StepState::Over => String::new(),
        }
    }
}

/// The pose of a hold's frames: each point's mean position (tracked if it
/// was in every frame), and how steady the hold was; or why the hold was
/// not steady (see [`PoseHoldParams`]).
fn steady_pose(
    frames: &[Vec<TrackedPoint>],
    steady_px: f64,
) -> Result<(Vec<TrackedPoint>, String), String> {
    let Some(first) = frames.first() else {
        return Err("no frame from the tracker during the hold".into());
    };
    let n = first.len();
    if frames.iter().any(|f| f.len() != n) {
        return Err("the tracker's points changed during the hold".into());
    }
    let k = frames.len() as f64;
    let mut points = Vec::with_capacity(n);
    let mut excursions = Vec::new();
    for i in 0..n {
        let tracked = frames.iter().all(|f| f[i].tracked);
        if !tracked {
            let last = frames[frames.len() - 1][i];
            points.push(TrackedPoint {
                tracked: false,
                ..last
            });
            continue;
        }
        let x = frames.iter().map(|f| f[i].x).sum::<f64>() / k;
        let y = frames.iter().map(|f| f[i].y).sum::<f64>() / k;
        let far = frames
            .iter()
            .map(|f| (f[i].x - x).hypot(f[i].y - y))
            .fold(0.0, f64::max);
        excursions.push(far);
        points.push(TrackedPoint {
            x,
            y,
            tracked: true,
        });
    }
    if excursions.is_empty() {
        return Err("no point was tracked throughout the hold".into());
    }
    excursions.sort_by(f64::total_cmp);
    let m = excursions.len();
    let median = if m % 2 == 1 {
        excursions[m / 2]
    } else {
        (excursions[m / 2 - 1] + excursions[m / 2]) / 2.0
    };
    if median > steady_px {
        return Err(format!(
            "the participant moved: the points moved {median:.2} px during the hold (median \
             largest distance from their mean), more than the {steady_px} px of a steady hold"
        ));
    }
    Ok((
        points,
        format!(
            "steady hold of {} frames, points within {median:.2} px",
            frames.len()
        ),
    ))
}

fn is_2d_kind(kind: &PlanKind) -> bool {
    matches!(
        kind,
        PlanKind::ChoosePlacement2d { .. }
            | PlanKind::Calibrate2d { .. }
            | PlanKind::Practice2d { .. }
            | PlanKind::Task2d { .. }
    )
}

fn nonempty(s: String, what: &str) -> Result<String, String> {
    let t = s.trim();
    if t.is_empty() {
        Err(what.to_string())
    } else {
        Ok(t.to_string())
    }
}

#[cfg(test)]
mod tests;
