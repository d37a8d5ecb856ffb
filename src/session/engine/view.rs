//! What the engine shows: the participant's [`Display`], the
//! investigator's [`Prompt`] with its status line, the survey being
//! answered, and the [`View`] that bundles them for a UI. Nothing here
//! changes the engine.

use super::*;
use crate::protocol::{Answering, InstrumentKind, ItemAnswer};
use crate::tracking::calib2d::Calib2dPreview;
use crate::tracking::mapping::TwoDofMapping;

impl Engine {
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

    /// What the participant's screen shows now.
    pub(super) fn display(&self) -> Display {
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
            (PlanKind::Trial { .. } | PlanKind::Task2d { .. }, StepState::Trial { phase, .. }) => {
                match phase {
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
                        match step.kind.task_2d() {
                            Some(task) => {
                                let task = self.task(task);
                                Display::Task2d {
                                    target: Some(task.target_2d(t)),
                                    cursor: cx.zip(cy),
                                    path: task.points.clone(),
                                    start: None,
                                    countdown: None,
                                }
                            }
                            None => Display::Task1d {
                                target_y: Some(self.trajectory.target_1d(t)),
                                cursor_y: cy,
                            },
                        }
                    }
                }
            }
            (
                PlanKind::Intake
                | PlanKind::Attach
                | PlanKind::ChooseMotion { .. }
                | PlanKind::ChoosePlacement2d { .. }
                | PlanKind::Calibrate { .. }
                | PlanKind::Calibrate2d { .. }
                | PlanKind::Trial { .. }
                | PlanKind::Task2d { .. },
                _,
            ) => rest(),
        }
    }

    /// The names of the current calibration's poses for the participant.
    pub(super) fn pose_names(&self) -> Vec<(Pose, String)> {
        let Some(step) = self.plan.get(self.index) else {
            return Vec::new();
        };
        let Some((poses, _)) = step.kind.calibration() else {
            return Vec::new();
        };
        let two_dof = step.kind.is_2d();
        let motion = self.motion_description(step);
        poses
            .iter()
            .map(|p| (*p, crate::protocol::poses::pose_name(&motion, *p, two_dof)))
            .collect()
    }

    /// A survey step as the participant sees it: the instrument, and the
    /// draft being entered (else the answers recorded so far).
    pub(super) fn survey_view(&self) -> Option<SurveyView> {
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
        let kind = match &ins.kind {
            InstrumentKind::Ranking {
                allow_never,
                never_label,
                ..
            } => SurveyKind::Ranking {
                never: allow_never.then(|| never_label.clone()),
            },
            InstrumentKind::Sam { .. } => SurveyKind::Sam,
            InstrumentKind::FreeText => SurveyKind::Text,
            InstrumentKind::Choice { .. } => SurveyKind::Choice,
            InstrumentKind::Likert { .. } | InstrumentKind::Rating { .. } => SurveyKind::Scale,
        };
        let items: Vec<SurveyItemView> = match ins.kind.answering() {
            Answering::Ranking { options, .. } => options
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
            Answering::Items(each) => {
                let (scale, choices) = match each {
                    ItemAnswer::Scale(s) => (Some(s), &[][..]),
                    ItemAnswer::Choice { choices, .. } => (None, choices),
                    ItemAnswer::Text => (None, &[][..]),
                };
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
                    .collect()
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

    pub(super) fn calibration_display(&self, poses: &[Pose; 3], cal: &Cal) -> Display {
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
        if !kind.is_2d() {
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
    pub(super) fn live_qualification(&self, cal: &Cal, live: &[TrackedPoint]) -> Option<Vec<bool>> {
        let kind = &self.step().kind;
        if !kind.is_2d() {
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

    pub(super) fn prompt(&self) -> Prompt {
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

    pub(super) fn status(&self, step: &PlanStep) -> String {
        let s = self.step_status(step);
        match (&self.state, &self.stale_mapping) {
            (StepState::Practising { .. } | StepState::Trial { .. }, Some(why)) => {
                format!("{s}; source lost ({why}): recalibrate before any trial or practice")
            }
            _ => s,
        }
    }

    pub(super) fn step_status(&self, step: &PlanStep) -> String {
        match &self.state {
            StepState::Answering(a) => {
                let missing = self.missing_answers(&step.kind, a);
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
                    calib2d,
                    ..
                } = self.display()
                {
                    // What the session's mapping needs of the right pose:
                    // the paper's, enough orthogonal points; the joint
                    // mapping, the two motions far enough apart.
                    match calib2d.as_deref() {
                        Some(c) if c.mapping == TwoDofMapping::Joint => {
                            if let Some(angle) = c.angle_deg {
                                s.push_str(&format!(
                                    "; up, right {angle:.0}° apart now ({:.0}° needed)",
                                    c.min_angle_deg
                                ));
                            }
                        }
                        _ => s.push_str(&format!("; {q} of {a} points qualify now")),
                    }
                }
                s
            }
            StepState::Practising { since } => {
                let done = (self.now - since).max(0.0);
                match step.kind.practice_limit_s().flatten() {
                    Some(limit) => {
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
                    None => format!("practising for {done:.0} s"),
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
            StepState::Waiting => match &step.kind {
                PlanKind::ChooseMotion { .. } => step
                    .placement
                    .as_ref()
                    .map_or_else(String::new, |p| format!("placement {p}")),
                PlanKind::Consent
                | PlanKind::Intake
                | PlanKind::Survey { .. }
                | PlanKind::Attach
                | PlanKind::Calibrate { .. }
                | PlanKind::Practice { .. }
                | PlanKind::Trial { .. }
                | PlanKind::ChoosePlacement2d { .. }
                | PlanKind::Calibrate2d { .. }
                | PlanKind::Practice2d { .. }
                | PlanKind::Task2d { .. } => String::new(),
            },
            StepState::Over => String::new(),
        }
    }
}

/// A usable 2-DOF calibration's readout for the investigator: which
/// mapping, its conditioning (joint: the angle between the pooled up and
/// right motions), and where the cursor lands at each captured pose
/// (neutral should be x 0 y 1, up x 0 y 0, right x 1 y 1; the paper's
/// mapping moves y at the right pose by the motions' coupling).
pub(super) fn two_dof_readout(m: &Mapping2, captured: &[(Pose, Vec<TrackedPoint>)]) -> String {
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
