//! The engine's rules one at a time, on the short protocol
//! (`protocols/quick.toml`) and variants of it: refusals that change
//! nothing, consent first, timed trials and practice, interruptions and
//! redo run numbers, the recalibration limit counted across returns from
//! practice, the guided 2-DOF right pose, skips, aborts, resume, and trial
//! metrics against a hand computation.

mod support;

use smg::protocol::{Pose, Protocol};
use smg::session::engine::{
    Action, ActionKind, Display, Effect, Engine, HoldCue, Input, PointColour, SessionOutcome,
    TrackedPoint, TrialSummary,
};
use smg::session::records::{EventKind, TrialRecord, TrialStatus};
use support::engine::*;

fn quick() -> Protocol {
    protocol("quick.toml")
}

fn events(effects: &[Effect], kind: EventKind) -> Vec<String> {
    effects
        .iter()
        .filter_map(|e| match e {
            Effect::Event {
                kind: k, detail, ..
            } if *k == kind => Some(detail.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn consent_comes_before_anything_else_and_refusals_change_nothing() {
    let p = protocol("paper.toml");
    let mut d = Driver::new(&p);
    assert_eq!(d.step_id(), "consent");
    assert_eq!(
        d.engine.view().prompt.allowed,
        [ActionKind::Confirm, ActionKind::Abort, ActionKind::Note]
    );
    let e = d.refused(Action::StartTrial);
    assert_eq!(
        e.to_string(),
        "start trial refused at step consent: not part of a consent step \
         (allowed now: confirm, abort, note)"
    );
    let e = d.refused(Action::Skip {
        reason: "in a hurry".into(),
    });
    assert!(
        e.reason.contains("consent comes before anything else"),
        "{e}"
    );
    d.refused(Action::CapturePose(Pose::Neutral));
    d.refused(Action::SurveyAnswer {
        item: "cohort".into(),
        value: "sci".into(),
    });
    // A note is always allowed and only logs.
    let out = d.act(Action::Note {
        text: "participant arrived".into(),
    });
    assert_eq!(events(&out, EventKind::Note), ["participant arrived"]);
    assert_eq!(d.step_id(), "consent");
    d.act(Action::Confirm);
    assert_eq!(d.step_id(), "intake");
}

#[test]
fn survey_answers_are_checked_and_required_items_block_confirm() {
    let p = quick();
    let mut d = Driver::new(&p);
    d.advance_to(&p, "intake_sam.sam");
    let e = d.refused(Action::Confirm);
    assert!(
        e.reason
            .contains("required items are not answered yet: valence, arousal, dominance"),
        "{e}"
    );
    let e = d.refused(Action::SurveyAnswer {
        item: "valence".into(),
        value: "0".into(),
    });
    assert_eq!(e.reason, "0 is outside the scale 1..=9");
    let out = d.act(Action::SurveyAnswer {
        item: "valence".into(),
        value: "7".into(),
    });
    assert!(out.iter().any(|e| matches!(e,
        Effect::Survey { instrument, item, response, step, .. }
            if instrument == "sam" && item == "valence" && response == "7" && step == "intake_sam.sam")));
    // Skipping the rest needs a reason, and goes on.
    d.refused(Action::Skip {
        reason: "  ".into(),
    });
    d.act(Action::Skip {
        reason: "participant declined".into(),
    });
    assert_eq!(d.step_id(), "one_dof.BIC.attach");
}

/// quick.toml with a one-second trial of two constant segments.
fn tiny() -> Protocol {
    let text = std::fs::read_to_string(format!(
        "{}/protocols/quick.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let start = text.find("[[one_dof.segment]]").unwrap();
    let end = text.find("[two_dof]").unwrap();
    let segments = r#"[[one_dof.segment]]
id = "first"
kind = "stair"
start_s = 0
end_s = 0.5
levels = [0.5, 0.5]
move_s = 0.1

[[one_dof.segment]]
id = "second"
kind = "stair"
start_s = 0.5
end_s = 1
levels = [0.5, 0.5]
move_s = 0.1

"#;
    let text = format!("{}{segments}{}", &text[..start], &text[end..])
        .replace("trial_length_s = 10", "trial_length_s = 1");
    Protocol::from_str(&text, "tiny.toml").unwrap()
}

#[test]
fn trial_metrics_equal_a_hand_computation() {
    let p = tiny();
    let mut d = Driver::new(&p);
    d.advance_to(&p, "one_dof.BIC.prescribed.trial1.trial");
    d.act(Action::StartTrial);
    let t0 = d.t + COUNTDOWN_S;
    let cursors = [0.5, 0.7, 0.2, 0.5];
    for (k, c) in cursors.iter().enumerate() {
        d.t = t0 + 0.25 * k as f64;
        d.input(Input::Sample(smg::session::engine::Sample {
            t_s: d.t,
            cursor_y: Some(*c),
            cursor_x: None,
            points_ok: 12,
            points: None,
        }));
    }
    let out = d.tick(t0 + 1.0 - d.t);
    let s: TrialSummary = out
        .iter()
        .find_map(|e| match e {
            Effect::FinishTrial(s) => Some(s.clone()),
            _ => None,
        })
        .expect("the trial ends at 1 s");
    let frames: Vec<(f64, f64, String)> = d
        .effects
        .iter()
        .filter_map(|e| match e {
            Effect::Frame(f) => Some((f.t_s, f.target_y.unwrap(), f.segment.clone())),
            _ => None,
        })
        .collect();
    assert_eq!(
        frames,
        [
            (0.0, 0.5, "first".into()),
            (0.25, 0.5, "first".into()),
            (0.5, 0.5, "second".into()),
            (0.75, 0.5, "second".into())
        ]
    );
    // Errors 0, 0.2, 0.3, 0.
    let close = |a: f64, b: f64| assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    let e = s.errors.unwrap();
    let all = e.overall.unwrap();
    assert_eq!(all.samples, 4);
    close(all.mae, 0.5 / 4.0);
    close(all.rmse, (0.13f64 / 4.0).sqrt());
    let first = e.segments[0].stats.unwrap();
    let second = e.segments[1].stats.unwrap();
    assert_eq!((e.segments[0].name.as_str(), first.samples), ("first", 2));
    close(first.mae, 0.1);
    close(first.rmse, (0.04f64 / 2.0).sqrt());
    close(second.mae, 0.15);
    close(second.rmse, (0.09f64 / 2.0).sqrt());
    // Up and down poses are 20 px apart at every point.
    assert_eq!(s.updown_distance_px, Some(20.0));
    assert_eq!((s.start_t_s, s.end_t_s, s.frames), (t0, t0 + 1.0, 4));
    assert_eq!(d.step_id(), "one_dof.BIC.survey.control");
}

#[test]
fn a_trial_runs_its_length_on_the_clock_and_ends_itself() {
    let p = quick();
    let mut d = Driver::new(&p);
    d.advance_to(&p, "one_dof.BIC.prescribed.trial1.trial");
    d.act(Action::StartTrial);
    // The countdown shows on the participant's screen.
    d.tick(1.0);
    assert_eq!(
        d.engine.view().display,
        Display::Instruction {
            text: "Get ready to follow the target.".into(),
            countdown: Some(2)
        }
    );
    d.tick(2.0);
    assert!(d
        .effects
        .iter()
        .any(|e| matches!(e, Effect::BeginTrial { run: 1, .. })));
    assert!(d.engine.view().prompt.allowed == [ActionKind::Abort, ActionKind::Note]);
    let e = d.refused(Action::Confirm);
    assert!(e.reason.contains("a trial is running"), "{e}");
    d.refused(Action::Skip {
        reason: "bored".into(),
    });
    d.tick(9.9);
    assert_eq!(d.step_id(), "one_dof.BIC.prescribed.trial1.trial");
    let out = d.tick(0.2);
    let s = out
        .iter()
        .find_map(|e| match e {
            Effect::FinishTrial(s) => Some(s.clone()),
            _ => None,
        })
        .unwrap();
    assert_eq!(s.status, TrialStatus::Complete);
    assert_eq!(s.end_t_s - s.start_t_s, 10.0);
    assert_eq!(d.step_id(), "one_dof.BIC.survey.control");
}

#[test]
fn a_lost_source_interrupts_the_trial_and_the_redo_is_a_new_run() {
    let p = quick();
    let mut d = Driver::new(&p);
    d.advance_to(&p, "one_dof.BIC.prescribed.trial1.trial");
    let s = d.interrupt_trial(
        2.0,
        Input::SourceLost {
            reason: "igtl disconnected".into(),
        },
    );
    assert_eq!((s.run, s.status), (1, TrialStatus::Interrupted));
    assert_eq!(s.reason, "source lost: igtl disconnected");
    assert!(s.frames > 0 && s.errors.is_none());
    assert_eq!(
        events(&d.effects, EventKind::Fault),
        ["source lost: igtl disconnected"]
    );
    assert_eq!(d.step_id(), "one_dof.BIC.prescribed.trial1.trial");
    // The old calibration belongs to the lost stream: no trial, however
    // the source comes back, until a new calibration is accepted.
    d.sample(Some(0.5), None, Some(points(0.0, 0.0)));
    let e = d.refused(Action::StartTrial);
    assert!(
        e.reason.contains("source was lost (igtl disconnected)")
            && e.reason.contains("recalibrate"),
        "{e}"
    );
    assert!(!e.allowed.contains(&ActionKind::StartTrial));
    assert!(d
        .engine
        .view()
        .prompt
        .status
        .contains("recalibrate before any trial or practice"));
    d.act(Action::Recalibrate);
    assert_eq!(d.step_id(), "one_dof.BIC.prescribed.trial1.calibrate");
    d.default_step(&p);
    // Practice on the new calibration, then the redo.
    assert_eq!(d.step_id(), "one_dof.BIC.prescribed.trial1.practice");
    d.act(Action::Confirm);
    let redo = d.run_trial(|_| (Some(0.5), None));
    assert_eq!((redo.run, redo.status), (2, TrialStatus::Complete));
    assert_eq!(redo.frames, 10 * 32);
}

#[test]
fn a_lost_source_stops_practice_and_voids_poses_captured_before_it() {
    let p = quick();
    let mut d = Driver::new(&p);
    d.advance_to(&p, "one_dof.BIC.prescribed.trial1.practice");
    d.input(Input::SourceLost {
        reason: "frames stopped".into(),
    });
    let e = d.refused(Action::Confirm);
    assert!(e.reason.contains("source was lost (frames stopped)"), "{e}");
    // The practice time limit still ends the step; the trial is refused.
    d.tick(6.0);
    assert_eq!(d.step_id(), "one_dof.BIC.prescribed.trial1.trial");
    let e = d.refused(Action::StartTrial);
    assert!(e.reason.contains("recalibrate"), "{e}");
    d.act(Action::Recalibrate);
    // A pose captured before a second loss is not mixed with later ones.
    d.capture(Pose::Neutral, pose_points(Pose::Neutral));
    let out = d.input(Input::SourceLost {
        reason: "again".into(),
    });
    let voided = out
        .iter()
        .find_map(|e| match e {
            Effect::Calibration(c) => Some(c.clone()),
            _ => None,
        })
        .expect("the attempt's rows");
    assert!(!voided.accepted && voided.reason == "source lost: again");
    assert!(d.engine.view().prompt.status.contains("captured: none"));
    // Not counted against the limit: this is still attempt 2 of 2.
    assert!(
        d.engine.view().prompt.status.starts_with("attempt 2 of 2"),
        "{}",
        d.engine.view().prompt.status
    );
    d.default_step(&p);
    assert_eq!(d.step_id(), "one_dof.BIC.prescribed.trial1.practice");
    d.act(Action::Confirm);
    let s = d.run_trial(|_| (Some(0.5), None));
    assert_eq!((s.run, s.status), (1, TrialStatus::Complete));
}

#[test]
fn an_interrupted_second_two_dof_attempt_can_be_recalibrated_while_the_limit_allows() {
    // quick.toml: 2 attempts per task, 2 recalibrations in 2-DOF (3
    // calibrations in all).
    let p = quick();
    let mut d = Driver::new(&p);
    d.advance_to(&p, "two_dof.task.workspace");
    d.run_trial(|_| (Some(0.5), Some(0.5)));
    let s = d.interrupt_trial(
        1.0,
        Input::SourceLost {
            reason: "cable".into(),
        },
    );
    assert_eq!((s.run, s.status), (2, TrialStatus::Interrupted));
    // After a completion, recalibrating is allowed while the limit is not
    // spent, and counts: calibrations 2 and 3 of 3.
    for attempt in [2, 3] {
        d.act(Action::Recalibrate);
        assert_eq!(d.step_id(), "two_dof.calibrate");
        assert!(
            d.engine
                .view()
                .prompt
                .status
                .starts_with(&format!("attempt {attempt} of 3")),
            "{}",
            d.engine.view().prompt.status
        );
        d.default_step(&p);
        d.act(Action::Confirm);
        assert_eq!(d.step_id(), "two_dof.task.workspace");
    }
    // The task's completed attempt still counts: one more completes it
    // (2 attempts), and with the limit spent a recalibration is refused
    // rather than making a task that has run "not viable".
    assert!(d.engine.view().prompt.status.starts_with("1 complete"));
    let e = d.refused(Action::Recalibrate);
    assert!(
        e.reason
            .contains("recalibration limit is spent (3 of 3 attempts used)"),
        "{e}"
    );
    let s = d.run_trial(|_| (Some(0.5), Some(0.5)));
    assert_eq!((s.run, s.status), (3, TrialStatus::Complete));
    assert_eq!(d.step_id(), "two_dof.task.letter_u");
}

#[test]
fn a_pose_is_captured_from_a_steady_hold_and_refused_when_the_participant_moved() {
    let p = quick();
    let mut d = Driver::with_engine(smg::session::engine::Engine::new(
        &p,
        7,
        smg::session::engine::EngineOptions {
            hold: smg::tracking::params::PoseHoldParams::steady(),
            ..support::engine::options()
        },
    ));
    d.advance_to(&p, "one_dof.BIC.prescribed.trial1.calibrate");
    d.sample(None, None, Some(points(0.0, 0.0)));
    d.act(Action::CapturePose(Pose::Neutral));
    // The countdown: 3 2 1, seen by the participant and the investigator.
    let mut seen = Vec::new();
    while d.holding() {
        if let Display::Calibration {
            hold: Some(HoldCue::Holding { left, .. }),
            ..
        } = d.engine.view().display
        {
            if seen.last() != Some(&left) {
                seen.push(left);
                assert!(
                    d.engine
                        .view()
                        .prompt
                        .status
                        .contains(&format!("holding neutral: {left} s")),
                    "{}",
                    d.engine.view().prompt.status
                );
            }
        }
        // Capturing again while holding is refused.
        if seen.len() == 1 {
            let e = d.refused(Action::CapturePose(Pose::Neutral));
            assert!(e.reason.contains("is being held"), "{e}");
        }
        // Jitter of a tenth of a pixel: steady.
        let j = if (d.t * 32.0) as i64 % 2 == 0 {
            0.1
        } else {
            -0.1
        };
        d.sample(None, None, Some(points(j, 0.0)));
    }
    assert_eq!(seen, [3, 2, 1]);
    let Display::Calibration { hold, awaiting, .. } = d.engine.view().display else {
        panic!()
    };
    assert_eq!(hold, Some(HoldCue::Captured(Pose::Neutral)));
    assert_eq!(awaiting, Some(Pose::Up));
    assert!(d
        .engine
        .view()
        .prompt
        .status
        .contains("neutral captured from a steady hold"));
    // The participant drifts 6 px during the up hold: refused, with why.
    let out = d.hold(Pose::Up, |s| points(0.0, -10.0 + 2.0 * s));
    let why = events(&out, EventKind::Decision);
    assert!(
        why.iter().any(
            |w| w.starts_with("up pose not captured: the participant moved")
                && w.contains("more than the 2 px of a steady hold")
        ),
        "{why:?}"
    );
    let Display::Calibration { hold, awaiting, .. } = d.engine.view().display else {
        panic!()
    };
    assert!(matches!(hold, Some(HoldCue::Moved { pose: Pose::Up, .. })));
    assert_eq!(awaiting, Some(Pose::Up));
    // Held still, the pose is the mean of the hold's frames.
    d.capture(Pose::Up, points(0.0, -10.0));
    d.capture(Pose::Down, points(0.0, 10.0));
    d.act(Action::AcceptCalibration);
    let rows = d
        .effects
        .iter()
        .find_map(|e| match e {
            Effect::Calibration(c) => Some(c.clone()),
            _ => None,
        })
        .unwrap();
    let neutral0 = rows
        .points
        .iter()
        .find(|p| p.pose == Pose::Neutral)
        .unwrap();
    assert!((neutral0.x - 100.0).abs() < 0.01, "{neutral0:?}");
    assert_eq!(d.step_id(), "one_dof.BIC.prescribed.trial1.practice");
}

#[test]
fn practice_with_a_time_limit_ends_on_the_clock() {
    let p = quick();
    let mut d = Driver::new(&p);
    d.advance_to(&p, "one_dof.BIC.prescribed.trial1.practice");
    d.sample(Some(0.3), None, None);
    assert_eq!(
        d.engine.view().display,
        Display::Task1d {
            target_y: None,
            cursor_y: Some(0.3)
        }
    );
    d.tick(4.9 - DT);
    assert_eq!(d.step_id(), "one_dof.BIC.prescribed.trial1.practice");
    d.tick(0.2);
    assert_eq!(d.step_id(), "one_dof.BIC.prescribed.trial1.trial");
    assert!(events(&d.effects, EventKind::Decision)
        .contains(&"practice time limit of 5 s reached".to_string()));
}

#[test]
fn a_degenerate_calibration_cannot_be_accepted_and_a_rejection_needs_a_reason() {
    let p = quick();
    let mut d = Driver::new(&p);
    d.advance_to(&p, "one_dof.BIC.prescribed.trial1.calibrate");
    let e = d.refused(Action::CapturePose(Pose::Neutral));
    assert!(e.reason.contains("no point positions"), "{e}");
    d.capture(Pose::Neutral, points(0.0, 0.0));
    d.sample(None, None, Some(points(0.0, 0.0)));
    let e = d.refused(Action::CapturePose(Pose::Down));
    assert!(e.reason.contains("capture up next, not down"), "{e}");
    d.capture(Pose::Up, points(0.0, 0.0));
    d.capture(Pose::Down, points(0.0, 10.0));
    let e = d.refused(Action::AcceptCalibration);
    assert!(e.reason.contains("degenerate calibration"), "{e}");
    assert!(d.engine.view().prompt.status.contains("cannot be used"));
    let e = d.refused(Action::RejectCalibration { reason: "".into() });
    assert_eq!(e.reason, "a rejection needs a reason");
    d.act(Action::RejectCalibration {
        reason: "no motion".into(),
    });
    let rows: Vec<_> = d
        .effects
        .iter()
        .filter_map(|e| match e {
            Effect::Calibration(c) => Some(c.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(rows.len(), 1);
    assert!(!rows[0].accepted && rows[0].reason == "rejected: no motion");
    assert_eq!(rows[0].points.len(), 36);
    assert_eq!(
        (rows[0].points[12].pose, rows[0].points[12].point),
        (Pose::Up, 0)
    );
    // A second (last) attempt is allowed.
    assert_eq!(d.step_id(), "one_dof.BIC.prescribed.trial1.calibrate");
    assert!(d.engine.view().prompt.status.starts_with("attempt 2 of 2"));
}

#[test]
fn recalibrating_from_practice_counts_against_the_limit() {
    // quick.toml: 1 recalibration, so 2 attempts.
    let p = quick();
    let mut d = Driver::new(&p);
    d.advance_to(&p, "one_dof.BIC.prescribed.trial1.practice");
    d.act(Action::Recalibrate);
    assert_eq!(d.step_id(), "one_dof.BIC.prescribed.trial1.calibrate");
    d.default_step(&p);
    assert_eq!(d.step_id(), "one_dof.BIC.prescribed.trial1.practice");
    let out = d.act(Action::Recalibrate);
    assert!(out.iter().any(|e| matches!(e,
        Effect::NotViable { id, .. } if id.placement == "BIC" && id.motion == "prescribed")));
    assert_eq!(d.step_id(), "one_dof.BIC.survey.control");
    assert!(!d
        .effects
        .iter()
        .any(|e| matches!(e, Effect::BeginTrial { .. })));
    let attempts: Vec<(u32, bool)> = d
        .effects
        .iter()
        .filter_map(|e| match e {
            Effect::Calibration(c) => Some((c.attempt, c.accepted)),
            _ => None,
        })
        .collect();
    assert_eq!(attempts, [(1, true), (2, true)]);
}

/// Twelve points: the first `k` move orthogonally to up for the right pose,
/// the rest along it.
fn right_pose(k: usize) -> Vec<TrackedPoint> {
    let ortho = points(10.0, 0.0);
    let along = points(0.0, 8.0);
    (0..12)
        .map(|i| if i < k { ortho[i] } else { along[i] })
        .collect()
}

#[test]
fn the_right_pose_is_guided_by_qualifying_points_and_needs_half_of_them() {
    let p = quick();
    let mut d = Driver::new(&p);
    d.advance_to(&p, "two_dof.calibrate");
    d.capture(Pose::Neutral, points(0.0, 0.0));
    d.capture(Pose::Up, points(0.0, -10.0));
    d.sample(None, None, Some(right_pose(5)));
    let Display::Calibration {
        awaiting,
        points: shown,
        qualifying,
        ..
    } = d.engine.view().display
    else {
        panic!("calibration display")
    };
    assert_eq!(awaiting, Some(Pose::Right));
    assert_eq!(qualifying, Some((5, 12)));
    let live: Vec<PointColour> = shown
        .iter()
        .map(|p| p.colour)
        .filter(|c| !matches!(c, PointColour::Captured(_)))
        .collect();
    assert_eq!(live[..5], [PointColour::Qualifying; 5]);
    assert_eq!(live[5..], [PointColour::NotQualifying; 7]);
    d.capture(Pose::Right, right_pose(5));
    let e = d.refused(Action::AcceptCalibration);
    assert!(
        e.reason.contains("only 5 of 12 points") && e.reason.contains("6 needed"),
        "{e}"
    );
    // Guided further, the retaken right pose has half the points qualifying.
    d.capture(Pose::Right, right_pose(6));
    let out = d.act(Action::AcceptCalibration);
    assert!(out
        .iter()
        .any(|e| matches!(e, Effect::UseMapping(smg::session::engine::Calibrated::Two(m)) if m.qualifying() == (6, 12))));
    assert_eq!(d.step_id(), "two_dof.practice");
}

#[test]
fn the_joint_mapping_accepts_a_coupled_right_pose_and_reads_out_its_conditioning_per_pose() {
    let p = quick();
    let mut opts = options();
    opts.mapping.two_dof = smg::tracking::mapping::TwoDofMapping::Joint;
    let mut d = Driver::with_engine(smg::session::engine::Engine::new(&p, 7, opts));
    d.advance_to(&p, "two_dof.calibrate");
    d.capture(Pose::Neutral, points(0.0, 0.0));
    d.capture(Pose::Up, points(0.0, -10.0));
    // Only 5 of 12 points orthogonal: the paper's mapping refuses this
    // (the test above); the joint fit tells the motions apart.
    d.capture(Pose::Right, right_pose(5));
    let status = d.engine.view().prompt.status;
    assert!(status.contains("calibration usable"), "{status}");
    // Pooled angle: cos = 7*80 / sqrt(12*100 * (5*100 + 7*64)) -> 58°.
    assert!(
        status.contains("joint mapping, up and right motions 58° apart"),
        "{status}"
    );
    for want in [
        "neutral → x 0.00 y 1.00",
        "up → x 0.00 y 0.00",
        "right → x 1.00 y 1.00",
    ] {
        assert!(status.contains(want), "{want}: {status}");
    }
    let out = d.act(Action::AcceptCalibration);
    assert!(out.iter().any(|e| matches!(e,
        Effect::UseMapping(smg::session::engine::Calibrated::Two(m)) if m.qualifying() == (12, 12))));
    assert_eq!(d.step_id(), "two_dof.practice");
}

#[test]
fn repositioning_is_limited_and_restarts_the_two_dof_calibration() {
    // quick.toml: one repositioning.
    let p = quick();
    let mut d = Driver::new(&p);
    d.advance_to(&p, "two_dof.practice");
    d.act(Action::Reposition);
    assert_eq!(d.step_id(), "two_dof.calibrate");
    let e = d.refused(Action::Reposition);
    assert_eq!(e.reason, "the repositioning limit is reached");
    let e = d.refused(Action::AcceptCalibration);
    assert_eq!(e.reason, "capture every pose first");
}

#[test]
fn two_dof_tasks_end_after_their_attempts() {
    // quick.toml: 2 attempts per task.
    let p = quick();
    let mut d = Driver::new(&p);
    d.advance_to(&p, "two_dof.task.workspace");
    let e = d.refused(Action::Confirm);
    assert!(e.reason.contains("has not run yet"), "{e}");
    d.run_trial(|_| (Some(0.5), Some(0.5)));
    assert_eq!(d.step_id(), "two_dof.task.workspace");
    // The limit is not spent: recalibrating is allowed after a completion.
    assert!(d.engine.allowed().contains(&ActionKind::Recalibrate));
    let s = d.run_trial(|_| (Some(1.0), Some(0.0)));
    assert_eq!((s.run, s.id.task.as_deref()), (2, Some("workspace")));
    assert_eq!(d.step_id(), "two_dof.task.letter_u");
    // At neutral the whole time: no error at the start, and one cell.
    assert_eq!(s.coverage, Some(0.01));
}

#[test]
fn skipping_a_placement_logs_each_of_its_steps() {
    let p = quick();
    let mut d = Driver::new(&p);
    d.advance_to(&p, "one_dof.BIC.attach");
    d.act(Action::Skip {
        reason: "skin irritation".into(),
    });
    assert_eq!(d.step_id(), "one_dof.EXT.attach");
    let skipped = events(&d.effects, EventKind::Decision)
        .into_iter()
        .filter(|e| e == "skipped: skin irritation")
        .count();
    let bic = p
        .plan()
        .iter()
        .filter(|s| s.placement.as_deref() == Some("BIC") && s.phase == "one_dof")
        .count();
    assert_eq!(skipped, bic);
}

#[test]
fn an_abort_outside_a_trial_ends_the_session() {
    let p = quick();
    let mut d = Driver::new(&p);
    d.advance_to(&p, "intake");
    let out = d.act(Action::Abort {
        reason: "participant unwell".into(),
    });
    assert!(out.iter().any(|e| matches!(
        e,
        Effect::SessionEnd {
            outcome: SessionOutcome::Aborted,
            ..
        }
    )));
    assert!(d.engine.is_over());
    let e = d.refused(Action::Confirm);
    assert_eq!(e.reason, "the session is over");
    assert_eq!(e.allowed, [ActionKind::Note]);
}

fn interrupted_record(run: u32) -> TrialRecord {
    TrialRecord {
        participant: "P01".into(),
        session: 1,
        placement: "BIC".into(),
        motion: "prescribed".into(),
        motion_description: String::new(),
        task: String::new(),
        run: Some(run),
        status: TrialStatus::Interrupted,
        started_at: None,
        ended_at: None,
        start_t_s: Some(50.0),
        end_t_s: Some(55.0),
        frames: 100,
        dropped_frames: 0,
        mae: None,
        rmse: None,
        segments: Vec::new(),
        updown_distance_px: None,
        coverage: None,
        latency_median_ms: None,
        latency_p99_ms: None,
        frames_file: String::new(),
        reason: "interrupted".into(),
    }
}

#[test]
fn a_resumed_session_redoes_the_stopped_trial_from_its_calibration_as_a_new_run() {
    let p = quick();
    let plan = p.plan();
    let stopped = plan
        .iter()
        .position(|s| s.id == "one_dof.BIC.prescribed.trial1.trial")
        .unwrap();
    let engine = Engine::resume_at(
        &p,
        7,
        options(),
        stopped,
        100.0,
        &[interrupted_record(1)],
        &[],
    );
    let mut d = Driver::with_engine(engine);
    assert_eq!(d.t, 100.0);
    assert_eq!(d.step_id(), "one_dof.BIC.prescribed.trial1.calibrate");
    assert_eq!(
        events(&d.effects, EventKind::Decision),
        ["resumed at one_dof.BIC.prescribed.trial1.calibrate (stopped at one_dof.BIC.prescribed.trial1.trial, which needs it redone)"]
    );
    d.advance_to(&p, "one_dof.BIC.prescribed.trial1.trial");
    let s = d.run_trial(|_| (Some(0.5), None));
    assert_eq!((s.run, s.status), (2, TrialStatus::Complete));
    assert!(s.start_t_s > 100.0);
}

#[test]
fn a_resumed_survey_step_continues_where_it_stopped() {
    let p = quick();
    let plan = p.plan();
    let at = plan
        .iter()
        .position(|s| s.id == "final.usefulness")
        .unwrap();
    let mut d = Driver::with_engine(Engine::resume_at(&p, 7, options(), at, 10.0, &[], &[]));
    assert_eq!(d.step_id(), "final.usefulness");
    d.answer_all(&p);
    assert!(d.engine.is_over());
}
