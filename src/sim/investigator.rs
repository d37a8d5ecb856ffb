//! The simulated investigator: steps through the protocol from the engine's
//! view alone (the step, the prompt's allowed actions and status, the
//! participant's display), as a person at the terminal would. It confirms
//! consent and probe placement, answers intake and surveys with plausible
//! answers, chooses motions and the 2-DOF placement, captures each pose once
//! the participant has settled (the guided right pose once enough points
//! qualify) and waits out each pose's hold (settling again when the
//! engine says the participant moved), accepts calibrations or rejects them with a reason (the engine
//! found them unusable, or the up–down distance is too small to control a
//! cursor), lets the participant practise a while, and starts the trials.
//! With `use_suitability` (issue 20) it reads the placement's suitability
//! at each attach step while the participant makes the motion, and moves
//! the probe on "poor" (at most `max_repositions` times) before a
//! calibration is spent.
//!
//! Everything it does is marked simulated by the runner (`simulated` in
//! `surveys.csv`, a mark on its decisions in `events.csv`); it never reads
//! anything the real investigator could not see.

use std::collections::{BTreeMap, VecDeque};

use serde::{Deserialize, Serialize};

use crate::protocol::{Answering, IntakeKind, ItemAnswer, PlanKind, Pose, Protocol};
use crate::rng::Rng;
use crate::session::engine::{
    Action, ActionKind, Display, DisplayPoint, HoldCue, PointColour, Refused, View,
};
use crate::session::runner::{Decision, Investigator, SourceState, Status};
use crate::tracking::suitability::Verdict;

/// The simulated investigator's habits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InvestigatorParams {
    /// Seconds the participant is given to settle into a pose the screen
    /// asks for before its capture (the hold) is started; again after a
    /// hold the engine refused because the participant moved.
    pub settle_s: f64,
    /// Seconds of practice before the investigator moves on (when the
    /// protocol's practice is unbounded).
    pub practice_s: f64,
    /// A 1-DOF calibration whose mean up–down point distance is below this,
    /// px, is rejected: the motion is too small to control a cursor.
    pub min_updown_px: f64,
    /// The guided right pose is captured once enough points qualify, or
    /// after this many seconds anyway (the engine then says why it cannot
    /// be used, and the calibration is rejected).
    pub right_pose_max_wait_s: f64,
    pub seed: u64,
    /// The intake's cohort answer (`None`: the protocol's first choice).
    #[serde(default)]
    pub cohort: Option<String>,
    /// The placement chosen for the 2-DOF phase when the protocol offers
    /// it (`None`, or not offered: the first one offered).
    #[serde(default)]
    pub placement_2d: Option<String>,
    /// Issue 20: at each attach step, ask the participant for the motion a
    /// few times and read the placement's suitability; on "poor", move the
    /// probe (a new attach, [`Decision::Reposition`]) instead of spending
    /// a calibration, at most `max_repositions` times per attach step,
    /// then go on. Off: the probe is declared attached at once.
    #[serde(default)]
    pub use_suitability: bool,
    #[serde(default = "default_max_repositions")]
    pub max_repositions: u32,
    /// Seconds of the participant's motion watched at each probe spot
    /// before its readout is acted on; with no readout after
    /// `attach_max_wait_s` the probe is declared attached anyway.
    #[serde(default = "default_attach_observe_s")]
    pub attach_observe_s: f64,
    #[serde(default = "default_attach_max_wait_s")]
    pub attach_max_wait_s: f64,
}

fn default_max_repositions() -> u32 {
    2
}

fn default_attach_observe_s() -> f64 {
    6.0
}

fn default_attach_max_wait_s() -> f64 {
    20.0
}

impl Default for InvestigatorParams {
    fn default() -> Self {
        InvestigatorParams {
            settle_s: 1.5,
            practice_s: 5.0,
            min_updown_px: 1.0,
            right_pose_max_wait_s: 8.0,
            seed: 1,
            cohort: None,
            placement_2d: None,
            use_suitability: false,
            max_repositions: default_max_repositions(),
            attach_observe_s: default_attach_observe_s(),
            attach_max_wait_s: default_attach_max_wait_s(),
        }
    }
}

/// The simulated investigator. See the module documentation.
pub struct SimInvestigator {
    params: InvestigatorParams,
    protocol: Protocol,
    rng: Rng,
    /// The step being worked on: (index, id), and when it was entered.
    step: Option<(usize, String)>,
    since: f64,
    /// Answers still to give at this step.
    queue: VecDeque<Action>,
    /// The pose the display asks for, since when.
    awaiting: Option<(Pose, f64)>,
    /// After a refusal, wait until this session time before deciding again.
    retry_at: f64,
    /// Why the last action was refused, if it was.
    last_refused: Option<String>,
    /// The newest session time seen.
    now: f64,
    /// At the attach step: probe moves so far, and when the probe was put
    /// at its current spot.
    repositions: u32,
    placed_at: f64,
}

impl SimInvestigator {
    pub fn new(protocol: &Protocol, params: InvestigatorParams) -> SimInvestigator {
        SimInvestigator {
            rng: Rng::new(params.seed ^ 0x1257_1CA7_0B5E),
            params,
            protocol: protocol.clone(),
            step: None,
            since: 0.0,
            queue: VecDeque::new(),
            awaiting: None,
            retry_at: f64::NEG_INFINITY,
            last_refused: None,
            now: 0.0,
            repositions: 0,
            placed_at: 0.0,
        }
    }

    fn pick(&mut self, lo: i64, hi: i64) -> i64 {
        lo + (self.rng.uniform() * (hi - lo + 1) as f64) as i64
    }

    fn intake_answers(&mut self) -> Vec<Action> {
        let mut given: BTreeMap<String, String> = BTreeMap::new();
        let mut out = Vec::new();
        for f in self.protocol.intake().to_vec() {
            if let Some(c) = &f.only_if {
                if given.get(&c.field) != Some(&c.equals) {
                    continue;
                }
            }
            let v = match &f.kind {
                // The study's first cohort (SCI survivors) unless told otherwise.
                IntakeKind::Choice { choices } if f.id == "cohort" => self
                    .params
                    .cohort
                    .clone()
                    .filter(|c| choices.iter().any(|x| &x.id == c))
                    .unwrap_or_else(|| choices[0].id.clone()),
                IntakeKind::Choice { choices } => {
                    let i = self.pick(0, choices.len() as i64 - 1) as usize;
                    choices[i].id.clone()
                }
                IntakeKind::Integer { min, max } => {
                    let lo = min.unwrap_or(0).max(25);
                    let hi = max.unwrap_or(100).min(60).max(lo);
                    self.pick(lo, hi).to_string()
                }
                IntakeKind::Number { min, max } => {
                    let lo = min.unwrap_or(0.0).max(1.0);
                    let hi = max.unwrap_or(100.0).min(20.0).max(lo);
                    format!("{:.1}", lo + (hi - lo) * self.rng.uniform())
                }
                IntakeKind::Text if f.id.contains("injury") => "C5 incomplete (simulated)".into(),
                IntakeKind::Text => "none (simulated)".into(),
            };
            given.insert(f.id.clone(), v.clone());
            out.push(Action::SurveyAnswer {
                item: f.id.clone(),
                value: v,
            });
        }
        out
    }

    fn survey_answers(&mut self, instrument: &str) -> Vec<Action> {
        let Some(ins) = self.protocol.instrument(instrument).cloned() else {
            return Vec::new();
        };
        let answer = |item: &str, value: String| Action::SurveyAnswer {
            item: item.to_string(),
            value,
        };
        match ins.kind.answering() {
            Answering::Ranking {
                options,
                allow_never,
                ..
            } => {
                // A shuffled ranking; the last option is "never" half the
                // time, as some participants said of some placements.
                let mut order: Vec<usize> = (0..options.len()).collect();
                for i in (1..order.len()).rev() {
                    let j = self.pick(0, i as i64) as usize;
                    order.swap(i, j);
                }
                let never = allow_never && self.rng.uniform() < 0.5;
                order
                    .iter()
                    .enumerate()
                    .map(|(rank, &o)| {
                        let v = if never && rank + 1 == options.len() {
                            "never".to_string()
                        } else {
                            (rank + 1).to_string()
                        };
                        answer(&options[o].id, v)
                    })
                    .collect()
            }
            Answering::Items(each) => ins
                .items
                .iter()
                .map(|it| {
                    let v = match each {
                        ItemAnswer::Text => {
                            const SAID: [&str; 4] = [
                                "comfortable; the cursor followed well (simulated)",
                                "a little tiring after the second trial (simulated)",
                                "hard to hold still at the top (simulated)",
                                "fine (simulated)",
                            ];
                            SAID[self.pick(0, 3) as usize].to_string()
                        }
                        ItemAnswer::Choice { choices, .. } => {
                            let i = self.pick(0, choices.len() as i64 - 1) as usize;
                            choices[i].id.clone()
                        }
                        ItemAnswer::Scale(s) => {
                            // The upper middle of the scale: mildly positive.
                            let mid = (s.min + s.max) / 2;
                            self.pick(mid, (mid + 2).min(s.max)).to_string()
                        }
                    };
                    answer(&it.id, v)
                })
                .collect(),
        }
    }

    fn enter(&mut self, view: &View) {
        let step = view.step.as_ref().expect("a step");
        self.step = Some((step.index, step.id.clone()));
        self.since = view.t_s;
        self.awaiting = None;
        self.repositions = 0;
        self.placed_at = view.t_s;
        self.queue = match &step.kind {
            PlanKind::Intake => self.intake_answers().into(),
            PlanKind::Survey { instrument } => self.survey_answers(instrument).into(),
            PlanKind::Consent
            | PlanKind::Attach
            | PlanKind::ChooseMotion { .. }
            | PlanKind::Calibrate { .. }
            | PlanKind::Practice { .. }
            | PlanKind::Trial { .. }
            | PlanKind::ChoosePlacement2d { .. }
            | PlanKind::Calibrate2d { .. }
            | PlanKind::Practice2d { .. }
            | PlanKind::Task2d { .. } => VecDeque::new(),
        };
    }

    /// The attach step with the suitability readout (issue 20): watch the
    /// motion for `attach_observe_s` at each spot, move the probe on
    /// "poor" (up to `max_repositions` times), else declare it attached.
    fn attach(&mut self, t: f64, status: &Status) -> Decision {
        let watched = t - self.placed_at;
        match &status.suitability {
            Some(r) if watched >= self.params.attach_observe_s => {
                if r.verdict == Verdict::Poor && self.repositions < self.params.max_repositions {
                    self.repositions += 1;
                    self.placed_at = t;
                    Decision::Reposition
                } else {
                    Decision::Act(Action::Confirm)
                }
            }
            _ if watched >= self.params.attach_max_wait_s => Decision::Act(Action::Confirm),
            _ => Decision::Wait,
        }
    }

    /// Probe moves at the current attach step.
    pub fn repositions(&self) -> u32 {
        self.repositions
    }

    fn calibrate(&mut self, view: &View, allowed: &[ActionKind], two_dof: Option<f64>) -> Decision {
        let Display::Calibration {
            awaiting,
            points,
            qualifying,
            hold,
            ..
        } = &view.display
        else {
            return Decision::Wait;
        };
        if matches!(hold, Some(HoldCue::Holding { .. })) {
            // The participant holds the pose; the engine captures it (or
            // says they moved) when the hold is over.
            return Decision::Wait;
        }
        let t = view.t_s;
        match awaiting {
            Some(pose) => {
                let since = match self.awaiting {
                    Some((p, s)) if p == *pose => s,
                    _ => {
                        self.awaiting = Some((*pose, t));
                        t
                    }
                };
                if t - since < self.params.settle_s
                    || !allowed.contains(&ActionKind::CapturePose(*pose))
                {
                    return Decision::Wait;
                }
                if let (Pose::Right, Some(min)) = (pose, two_dof) {
                    let enough =
                        qualifying.is_some_and(|(q, a)| a > 0 && q as f64 >= min * a as f64);
                    if !enough && t - since < self.params.right_pose_max_wait_s {
                        return Decision::Wait;
                    }
                }
                // Settle again after the hold, whichever way it ended (a
                // refused hold is the same pose asked for again).
                self.awaiting = None;
                Decision::Act(Action::CapturePose(*pose))
            }
            None => {
                self.awaiting = None;
                if allowed.contains(&ActionKind::AcceptCalibration) {
                    if two_dof.is_none() {
                        if let Some(d) = updown_distance_px(points) {
                            if d < self.params.min_updown_px {
                                return Decision::Act(Action::RejectCalibration {
                                    reason: format!(
                                        "the up-down distance is {d:.2} px, below {} px: \
                                         the motion is too small to control the cursor",
                                        self.params.min_updown_px
                                    ),
                                });
                            }
                        }
                    }
                    Decision::Act(Action::AcceptCalibration)
                } else if allowed.contains(&ActionKind::RejectCalibration) {
                    let why = view
                        .prompt
                        .status
                        .split_once("cannot be used: ")
                        .map_or("the calibration cannot be used", |(_, w)| w)
                        .split("; ")
                        .next()
                        .unwrap_or_default()
                        .to_string();
                    Decision::Act(Action::RejectCalibration { reason: why })
                } else {
                    Decision::Wait
                }
            }
        }
    }
}

/// Mean distance between the points captured at the up and the down pose,
/// px (paired in order when both poses kept the same points, else between
/// the two clouds' centres).
pub fn updown_distance_px(points: &[DisplayPoint]) -> Option<f64> {
    let at = |pose: Pose| -> Vec<(f64, f64)> {
        points
            .iter()
            .filter(|p| p.colour == PointColour::Captured(pose))
            .map(|p| (p.x, p.y))
            .collect()
    };
    let (up, down) = (at(Pose::Up), at(Pose::Down));
    if up.is_empty() || down.is_empty() {
        return None;
    }
    let dist = |a: (f64, f64), b: (f64, f64)| ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt();
    if up.len() == down.len() {
        Some(up.iter().zip(&down).map(|(u, d)| dist(*u, *d)).sum::<f64>() / up.len() as f64)
    } else {
        let centre = |v: &[(f64, f64)]| {
            let n = v.len() as f64;
            (
                v.iter().map(|p| p.0).sum::<f64>() / n,
                v.iter().map(|p| p.1).sum::<f64>() / n,
            )
        };
        Some(dist(centre(&up), centre(&down)))
    }
}

impl Investigator for SimInvestigator {
    fn decide(&mut self, view: &View, status: &Status) -> Decision {
        let Some(step) = &view.step else {
            return Decision::Wait;
        };
        self.now = view.t_s;
        if self.step.as_ref() != Some(&(step.index, step.id.clone())) {
            self.enter(view);
        }
        if view.t_s < self.retry_at {
            return Decision::Wait;
        }
        let allowed = view.prompt.allowed.clone();
        let t = view.t_s;
        match &step.kind {
            PlanKind::Attach if self.params.use_suitability => self.attach(t, status),
            PlanKind::Consent | PlanKind::Attach => Decision::Act(Action::Confirm),
            PlanKind::Intake | PlanKind::Survey { .. } => match self.queue.pop_front() {
                Some(a) => Decision::Act(a),
                None => Decision::Act(Action::Confirm),
            },
            PlanKind::ChooseMotion {
                choices,
                allow_other,
            } => {
                let value = if choices.is_empty() && *allow_other {
                    "own choice (simulated)".to_string()
                } else {
                    let i = self.pick(0, choices.len() as i64 - 1) as usize;
                    choices[i].clone()
                };
                Decision::Act(Action::Choose { value })
            }
            PlanKind::ChoosePlacement2d { choices } => Decision::Act(Action::Choose {
                value: self
                    .params
                    .placement_2d
                    .clone()
                    .filter(|p| choices.iter().any(|c| c.eq_ignore_ascii_case(p)))
                    .unwrap_or_else(|| choices[0].clone()),
            }),
            PlanKind::Calibrate { .. } => self.calibrate(view, &allowed, None),
            PlanKind::Calibrate2d {
                min_qualifying_fraction,
                ..
            } => self.calibrate(view, &allowed, Some(*min_qualifying_fraction)),
            PlanKind::Practice { .. } | PlanKind::Practice2d { .. }
                if !allowed.contains(&ActionKind::Confirm)
                    && allowed.contains(&ActionKind::Recalibrate) =>
            {
                // The engine refuses practice on a stale mapping (the
                // source was lost): calibrate again on the new stream.
                Decision::Act(Action::Recalibrate)
            }
            PlanKind::Practice { .. } | PlanKind::Practice2d { .. } => {
                if t - self.since >= self.params.practice_s {
                    Decision::Act(Action::Confirm)
                } else {
                    Decision::Wait
                }
            }
            PlanKind::Trial { .. } | PlanKind::Task2d { .. }
                if status.source == SourceState::Running
                    && !allowed.contains(&ActionKind::StartTrial)
                    && allowed.contains(&ActionKind::Recalibrate) =>
            {
                // The engine refuses trials on a stale mapping (the source
                // was lost and came back): calibrate on the new stream.
                Decision::Act(Action::Recalibrate)
            }
            PlanKind::Trial { .. } => {
                if allowed.contains(&ActionKind::StartTrial) {
                    Decision::Act(Action::StartTrial)
                } else {
                    Decision::Wait
                }
            }
            PlanKind::Task2d { .. } => {
                if allowed.contains(&ActionKind::Confirm) {
                    Decision::Act(Action::Confirm)
                } else if allowed.contains(&ActionKind::StartTrial) {
                    Decision::Act(Action::StartTrial)
                } else {
                    Decision::Wait
                }
            }
        }
    }

    fn refused(&mut self, r: &Refused) {
        // Look again a moment later (the participant may need to settle).
        self.last_refused = Some(r.to_string());
        self.retry_at = self.now + 0.5;
        self.awaiting = None;
    }
}

impl SimInvestigator {
    /// Why the last action was refused, if one was.
    pub fn last_refused(&self) -> Option<&str> {
        self.last_refused.as_deref()
    }
}
