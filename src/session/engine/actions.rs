//! What each investigator [`Action`] does once it is allowed: the one
//! place an action changes the engine ([`Engine::act`]), and survey or
//! intake answers checked as a batch.

use super::*;

impl Engine {
    pub(super) fn act(&mut self, action: Action) -> Result<(), String> {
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
                    PlanKind::Intake
                    | PlanKind::Survey { .. }
                    | PlanKind::ChooseMotion { .. }
                    | PlanKind::Calibrate { .. }
                    | PlanKind::Trial { .. }
                    | PlanKind::ChoosePlacement2d { .. }
                    | PlanKind::Calibrate2d { .. } => "confirmed".to_string(),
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
                    PlanKind::Consent
                    | PlanKind::Intake
                    | PlanKind::Survey { .. }
                    | PlanKind::Attach
                    | PlanKind::Calibrate { .. }
                    | PlanKind::Practice { .. }
                    | PlanKind::Trial { .. }
                    | PlanKind::Calibrate2d { .. }
                    | PlanKind::Practice2d { .. }
                    | PlanKind::Task2d { .. } => {
                        return Err(format!("a {} step has nothing to choose", step.kind.name()))
                    }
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

    /// Checks every answer against the step's answers so far plus the
    /// earlier ones of this batch, then records them all, or none.
    pub(super) fn answer(&mut self, sid: &str, batch: Vec<(String, String)>) -> Result<(), String> {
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
                PlanKind::Consent
                | PlanKind::Attach
                | PlanKind::ChooseMotion { .. }
                | PlanKind::Calibrate { .. }
                | PlanKind::Practice { .. }
                | PlanKind::Trial { .. }
                | PlanKind::ChoosePlacement2d { .. }
                | PlanKind::Calibrate2d { .. }
                | PlanKind::Practice2d { .. }
                | PlanKind::Task2d { .. } => {
                    return Err(format!(
                        "a {} step has no items to answer",
                        step.kind.name()
                    ))
                }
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
}

pub(super) fn nonempty(s: String, what: &str) -> Result<String, String> {
    let t = s.trim();
    if t.is_empty() {
        Err(what.to_string())
    } else {
        Ok(t.to_string())
    }
}
