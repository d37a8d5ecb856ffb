//! Walking the plan: which actions a step allows now and why another is
//! refused, entering a step (its [`StepState`]), skipping a run of steps
//! with the rows that say so, a combination that is not viable, and where
//! a resumed session restarts.

use super::*;

impl Engine {
    /// Where a resumed session restarts when it stopped at `index`.
    pub(super) fn restart_point(&self, index: usize) -> usize {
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
            PlanKind::Consent
            | PlanKind::Intake
            | PlanKind::Survey { .. }
            | PlanKind::Attach
            | PlanKind::ChooseMotion { .. }
            | PlanKind::Calibrate { .. }
            | PlanKind::ChoosePlacement2d { .. } => index,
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
            (PlanKind::Intake | PlanKind::Survey { .. }, StepState::Answering(a)) => {
                v.push(ActionKind::SurveyAnswer);
                if self.missing_answers(&step.kind, a).is_empty() {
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
            // A state that is not the kind's (never entered so): nothing
            // but abort and notes.
            (
                PlanKind::Intake
                | PlanKind::Survey { .. }
                | PlanKind::Calibrate { .. }
                | PlanKind::Calibrate2d { .. }
                | PlanKind::Trial { .. }
                | PlanKind::Task2d { .. },
                _,
            ) => {}
        }
        v.push(ActionKind::Abort);
        v.push(ActionKind::Note);
        v
    }

    /// Whether the calibrate step the current step goes back to has an
    /// attempt left under the protocol's recalibration limit (attempts =
    /// the first calibration plus the recalibrations, accepted or not).
    pub(super) fn recalibration_left(&self) -> bool {
        self.calibrate_step_before().is_some_and(|cal| {
            let used = self.attempts_used.get(&cal).copied().unwrap_or(0);
            self.max_attempts(cal).allows(used + 1)
        })
    }

    pub(super) fn can_reposition(&self, step: &PlanStep) -> bool {
        let Some(max) = self.max_repositionings() else {
            return false;
        };
        repositionable(&step.kind) && max.allows(self.repositionings + 1)
    }

    /// The 2-DOF calibration's repositioning limit; `None` in a plan
    /// without a 2-DOF phase.
    pub(super) fn max_repositionings(&self) -> Option<Limit> {
        self.plan.iter().find_map(|s| match s.kind {
            PlanKind::Calibrate2d {
                max_repositionings, ..
            } => Some(max_repositionings),
            PlanKind::Consent
            | PlanKind::Intake
            | PlanKind::Survey { .. }
            | PlanKind::Attach
            | PlanKind::ChooseMotion { .. }
            | PlanKind::Calibrate { .. }
            | PlanKind::Practice { .. }
            | PlanKind::Trial { .. }
            | PlanKind::ChoosePlacement2d { .. }
            | PlanKind::Practice2d { .. }
            | PlanKind::Task2d { .. } => None,
        })
    }

    /// The required items of an intake or survey step not answered yet in
    /// `a` (none at any other step).
    pub(super) fn missing_answers(&self, kind: &PlanKind, a: &Answers) -> Vec<String> {
        match kind {
            PlanKind::Intake => answers::missing_intake(self.protocol.intake(), a),
            PlanKind::Survey { instrument } => {
                answers::missing_survey(self.protocol.instrument(instrument).expect("validated"), a)
            }
            PlanKind::Consent
            | PlanKind::Attach
            | PlanKind::ChooseMotion { .. }
            | PlanKind::Calibrate { .. }
            | PlanKind::Practice { .. }
            | PlanKind::Trial { .. }
            | PlanKind::ChoosePlacement2d { .. }
            | PlanKind::Calibrate2d { .. }
            | PlanKind::Practice2d { .. }
            | PlanKind::Task2d { .. } => Vec::new(),
        }
    }

    pub(super) fn why_not(&self, kind: ActionKind) -> String {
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
                    let poses = step.kind.calibration().map_or(&[][..], |(p, _)| &p[..]);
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
                let missing = self.missing_answers(&step.kind, a);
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
                if repositionable(&step.kind) {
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
    pub(super) fn stale_reason(&self) -> String {
        format!(
            "the source was lost ({}): the tracker's points and the calibration belong to the \
             old stream; recalibrate on the new one first",
            self.stale_mapping.as_deref().unwrap_or_default()
        )
    }

    pub(super) fn enter(&mut self, index: usize) {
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
            PlanKind::Task2d { .. } => StepState::Trial {
                phase: TrialPhase::Ready,
                completed: self
                    .completions
                    .get(&self.trial_id(step))
                    .copied()
                    .unwrap_or(0),
            },
            PlanKind::Consent
            | PlanKind::Attach
            | PlanKind::ChooseMotion { .. }
            | PlanKind::ChoosePlacement2d { .. } => StepState::Waiting,
        };
    }

    pub(super) fn advance(&mut self) {
        self.enter(self.index + 1);
    }

    /// Leaves out the steps `self.index..to`, each with an event saying why,
    /// and enters `to`.
    /// Leave out steps `index..to`, each with a decision event. With
    /// `rows`, a skipped trial gets its `trials.csv` row and a skipped
    /// survey's unanswered items their `surveys.csv` rows (status
    /// `skipped`), so merged tables show what was left out and why; a
    /// not-viable combination has its own row instead.
    pub(super) fn skip_to(&mut self, to: usize, why: &str, rows: bool) {
        for i in self.index..to {
            let id = self.plan[i].id.clone();
            self.event(EventKind::Decision, &id, format!("skipped: {why}"));
            if rows {
                self.skipped_rows(i, why);
            }
        }
        self.enter(to);
    }

    pub(super) fn skipped_rows(&mut self, i: usize, why: &str) {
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
                let id = self.trial_id(&step);
                let motion_description = self.motion_description(&step);
                self.out.push(Effect::TrialSkipped {
                    t_s: self.now,
                    id,
                    motion_description,
                    reason: why.to_string(),
                });
                Vec::new()
            }
            PlanKind::Task2d { .. } => {
                let mut id = self.trial_id(&step);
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
            PlanKind::Consent
            | PlanKind::Attach
            | PlanKind::ChooseMotion { .. }
            | PlanKind::Calibrate { .. }
            | PlanKind::Practice { .. }
            | PlanKind::ChoosePlacement2d { .. }
            | PlanKind::Calibrate2d { .. }
            | PlanKind::Practice2d { .. } => Vec::new(),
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
    pub(super) fn skip_span(&self) -> usize {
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
                PlanKind::Consent
                | PlanKind::Intake
                | PlanKind::Survey { .. }
                | PlanKind::Task2d { .. } => false,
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
    pub(super) fn not_viable(&mut self, reason: String) {
        let cur = self.step().clone();
        let (id, end) = if cur.kind.is_2d() {
            let end = self.index
                + self.plan[self.index..]
                    .iter()
                    .take_while(|s| {
                        s.phase == cur.phase && !matches!(s.kind, PlanKind::Survey { .. })
                    })
                    .count();
            // The 2-DOF phase as a whole, whichever task it stopped at.
            let phase = TrialId {
                task: None,
                ..self.trial_id(&cur)
            };
            (phase, end)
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
            (self.trial_id(&cur), end)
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
    pub(super) fn motion_description(&self, step: &PlanStep) -> String {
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
}

/// Whether the probe may be repositioned at a step of `kind`: the 2-DOF
/// steps from its calibration on (the 1-D phase recalibrates instead).
fn repositionable(kind: &PlanKind) -> bool {
    match kind {
        PlanKind::Calibrate2d { .. } | PlanKind::Practice2d { .. } | PlanKind::Task2d { .. } => {
            true
        }
        PlanKind::Consent
        | PlanKind::Intake
        | PlanKind::Survey { .. }
        | PlanKind::Attach
        | PlanKind::ChooseMotion { .. }
        | PlanKind::Calibrate { .. }
        | PlanKind::Practice { .. }
        | PlanKind::Trial { .. }
        | PlanKind::ChoosePlacement2d { .. } => false,
    }
}
