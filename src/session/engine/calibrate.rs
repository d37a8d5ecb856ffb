//! Calibration steps: poses held and captured, the mapping computed from
//! them, an attempt accepted or rejected (its `calibrations.csv` rows) and
//! the recalibration limit.

use super::*;

impl Engine {
    pub(super) fn calibration_names(&self) -> (String, String) {
        let step = self.step();
        let id = self.trial_id(step);
        (id.placement, id.motion)
    }

    /// The calibrate step that the current practice or trial step goes back
    /// to on Recalibrate / Reposition.
    pub(super) fn calibrate_step_before(&self) -> Option<usize> {
        let cur = self.step();
        self.plan[..self.index].iter().rposition(|s| match s.kind {
            PlanKind::Calibrate { .. } => s.placement == cur.placement && s.motion == cur.motion,
            PlanKind::Calibrate2d { .. } => s.phase == cur.phase,
            PlanKind::Consent
            | PlanKind::Intake
            | PlanKind::Survey { .. }
            | PlanKind::Attach
            | PlanKind::ChooseMotion { .. }
            | PlanKind::Practice { .. }
            | PlanKind::Trial { .. }
            | PlanKind::ChoosePlacement2d { .. }
            | PlanKind::Practice2d { .. }
            | PlanKind::Task2d { .. } => false,
        })
    }

    pub(super) fn max_attempts(&self, index: usize) -> Limit {
        self.plan[index]
            .kind
            .calibration()
            .map_or(Limit::Unbounded, |(_, max)| max)
    }

    pub(super) fn clear_mapping(&mut self) {
        self.updown_px = None;
    }

    pub(super) fn bump_attempts(&mut self, index: usize) -> u32 {
        let n = self.attempts_used.entry(index).or_insert(0);
        *n += 1;
        *n
    }

    /// CapturePose: the hold begins (or, with no hold time, the newest
    /// points are the pose).
    pub(super) fn capture(&mut self, pose: Pose) -> Result<(), String> {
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

    pub(super) fn check_point_count(&self, n: usize) -> Result<(), String> {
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
    pub(super) fn finish_hold(&mut self) {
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
    pub(super) fn take_pose(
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
        let all = step
            .kind
            .calibration()
            .is_some_and(|(poses, _)| cal.captured.len() == poses.len());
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
        self.out.push(Effect::PoseCaptured(pose));
        Ok(())
    }

    /// The mapping of the captured poses, or why there is none.
    /// The mapping thresholds a calibration at a step of `kind` uses: the
    /// options' own, with a 2-DOF step's orthogonality tolerance and
    /// qualifying fraction (§III-D). The runner records a calibration's
    /// reference with these, so they are said here once.
    pub fn mapping_params_for(&self, kind: &PlanKind) -> MappingParams {
        match kind.orthogonality() {
            Some((tolerance_deg, fraction)) => MappingParams {
                ortho_tolerance_deg: tolerance_deg,
                min_ortho_fraction: fraction,
                ..self.options.mapping.clone()
            },
            None => self.options.mapping.clone(),
        }
    }

    pub(super) fn compute_mapping(&self, step: &PlanStep) -> Result<Calibrated, String> {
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
        if step.kind.is_2d() {
            let r = to_points(get(Pose::Right));
            Mapping2::calibrate(&n, &u, &r, &valid, &params)
                .map(Calibrated::Two)
                .map_err(|e| e.to_string())
        } else {
            let d = to_points(get(Pose::Down));
            Mapping1::calibrate(&n, &u, &d, &valid, &params)
                .map(Calibrated::One)
                .map_err(|e| e.to_string())
        }
    }

    pub(super) fn accept(&mut self) {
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
    pub(super) fn finish_attempt(&mut self, accepted: bool, reason: String) {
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
}

/// The pose of a hold's frames: each point's mean position (tracked if it
/// was in every frame), and how steady the hold was; or why the hold was
/// not steady (see [`PoseHoldParams`]).
pub(super) fn steady_pose(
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
