//! Trials and time: trial ids, the clock (countdowns, timed trials,
//! practice limits), a run begun and ended with its summary, and the
//! tracker's samples turned into per-frame rows.

use super::*;

impl Engine {
    /// See [`View::combination`].
    pub(super) fn combination(&self) -> Option<TrialId> {
        let step = self.plan.get(self.index)?;
        let named = if step.kind.is_2d() {
            self.placement_2d.is_some()
        } else {
            step.placement.is_some() && step.motion.is_some()
        };
        named.then(|| self.trial_id(step))
    }

    /// The trial id of `step` in this session ([`TrialId::of_step`] with
    /// the 2-DOF placement chosen so far).
    pub(super) fn trial_id(&self, step: &PlanStep) -> TrialId {
        TrialId::of_step(step, self.placement_2d.as_deref())
    }

    pub(super) fn running(&self) -> Option<&Run> {
        match &self.state {
            StepState::Trial {
                phase: TrialPhase::Running(r),
                ..
            } => Some(r),
            _ => None,
        }
    }

    pub(super) fn counting_down(&self) -> bool {
        matches!(
            self.state,
            StepState::Trial {
                phase: TrialPhase::Countdown { .. },
                ..
            }
        )
    }

    pub(super) fn length_s(&self) -> f64 {
        self.plan
            .get(self.index)
            .map_or(0.0, |s| self.protocol.trial_length_s(&s.kind))
    }

    pub(super) fn task(&self, id: &str) -> &Task2d {
        self.protocol
            .two_dof()
            .and_then(|t| t.tasks.iter().find(|k| k.id == id))
            .expect("validated: plan tasks exist")
    }

    /// Moves the clock to `t_s` (never back) and runs what is due: the end
    /// of a countdown, of a trial, of a time-limited practice.
    pub(super) fn clock(&mut self, t_s: f64) {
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
                    let limit = self.step().kind.practice_limit_s().flatten();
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

    pub(super) fn begin_run(&mut self, t0: f64) {
        let step = self.step().clone();
        let id = self.trial_id(&step);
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

    pub(super) fn end_run(&mut self, status: TrialStatus, end_t_s: f64, reason: String) {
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
                PlanKind::Consent
                | PlanKind::Intake
                | PlanKind::Survey { .. }
                | PlanKind::Attach
                | PlanKind::ChooseMotion { .. }
                | PlanKind::Calibrate { .. }
                | PlanKind::Practice { .. }
                | PlanKind::Trial { .. }
                | PlanKind::ChoosePlacement2d { .. }
                | PlanKind::Calibrate2d { .. }
                | PlanKind::Practice2d { .. } => true,
            };
            if done {
                self.advance();
            }
        }
    }

    /// A running trial ends as interrupted (a countdown is called off); the
    /// step stays, so the trial can be redone under a new run number.
    pub(super) fn interrupt(&mut self, reason: &str) {
        if self.running().is_some() {
            self.end_run(TrialStatus::Interrupted, self.now, reason.to_string());
        } else if let StepState::Trial { phase, .. } = &mut self.state {
            *phase = TrialPhase::Ready;
        }
    }

    pub(super) fn sample(&mut self, s: Sample) {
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
        let task = step.kind.task_2d().map(|t| self.task(t).clone());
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
}
