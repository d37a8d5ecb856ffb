//! The engine walks the whole paper protocol (`protocols/paper.toml`) on a
//! simulated clock with scripted investigator actions and synthetic tracker
//! samples, and the effects are checked: every plan step in order, the 24
//! one-DOF trials (two per placement and motion), survey row counts, the
//! recalibration limit turning a motion not viable, an interrupted trial
//! redone under a new run number, and the 2-DOF phase.

mod support;

use std::collections::BTreeMap;

use smg::protocol::{MotionKind, PlanKind, Pose, Protocol};
use smg::session::engine::{Action, Effect, Input, TrialId};
use smg::session::records::{EventKind, TrialStatus};
use support::engine::*;

/// What the scripted investigator does differently from the plain walk.
#[derive(Default)]
struct Script {
    /// Reject every calibration of this placement and motion.
    reject_all: Option<(&'static str, MotionKind)>,
    /// Abort this trial step's first run halfway.
    abort_trial: Option<&'static str>,
}

fn walk(p: &Protocol, script: &Script) -> Driver {
    let mut d = Driver::new(p);
    let mut guard = 0;
    while !d.engine.is_over() {
        guard += 1;
        assert!(guard < 10_000, "the walk does not end");
        let step = d.step();
        match &step.kind {
            PlanKind::Consent | PlanKind::Attach => {
                d.act(Action::Confirm);
            }
            PlanKind::Intake | PlanKind::Survey { .. } => d.answer_all(p),
            PlanKind::ChooseMotion { choices, .. } => {
                d.act(Action::Choose {
                    value: choices[0].clone(),
                });
            }
            PlanKind::Calibrate { .. } => {
                d.calibrate_1d();
                let this = (step.placement.as_deref().unwrap(), step.motion.unwrap());
                if script.reject_all == Some(this) {
                    d.act(Action::RejectCalibration {
                        reason: "cursor does not follow".into(),
                    });
                } else {
                    d.act(Action::AcceptCalibration);
                }
            }
            PlanKind::Practice { .. } | PlanKind::Practice2d { .. } => {
                for _ in 0..64 {
                    d.sample(Some(0.4), Some(0.3), None);
                }
                d.act(Action::Confirm);
            }
            PlanKind::Trial { .. } => {
                if script.abort_trial == Some(step.id.as_str())
                    && !d
                        .finished_trials()
                        .iter()
                        .any(|s| s.status == TrialStatus::Interrupted)
                {
                    let s = d.interrupt_trial(
                        60.0,
                        Input::Action(Action::Abort {
                            reason: "participant coughed".into(),
                        }),
                    );
                    assert_eq!(s.status, TrialStatus::Interrupted);
                    assert_eq!(d.step_id(), step.id, "the trial stays to be redone");
                } else {
                    let s = d.run_trial(|_| (Some(0.5), None));
                    assert_eq!(s.status, TrialStatus::Complete);
                }
            }
            PlanKind::ChoosePlacement2d { choices } => {
                d.act(Action::Choose {
                    value: choices[0].clone(),
                });
            }
            PlanKind::Calibrate2d { .. } => {
                d.capture(Pose::Neutral, points(0.0, 0.0));
                d.capture(Pose::Up, points(0.0, -10.0));
                // First a right pose along the up motion: no point qualifies.
                d.capture(Pose::Right, points(0.0, 8.0));
                let e = d.refused(Action::AcceptCalibration);
                assert!(e.reason.contains("right pose: only 0 of 12 points"), "{e}");
                // Retaken orthogonally: all qualify.
                d.capture(Pose::Right, points(10.0, 0.0));
                d.act(Action::AcceptCalibration);
            }
            PlanKind::Task2d { .. } => {
                let s = d.run_trial(|_| (Some(0.5), Some(0.5)));
                assert_eq!(s.status, TrialStatus::Complete);
                // Unlimited attempts: the investigator says when it is done.
                d.act(Action::Confirm);
            }
        }
    }
    d
}

/// Step ids in the order they were first entered or skipped.
fn first_visits(effects: &[Effect]) -> Vec<String> {
    let mut seen = Vec::new();
    for e in effects {
        let id = match e {
            Effect::EnterStep { id, .. } => id,
            Effect::Event {
                kind: EventKind::Decision,
                step,
                detail,
                ..
            } if detail.starts_with("skipped: ") => step,
            _ => continue,
        };
        if !seen.contains(id) {
            seen.push(id.clone());
        }
    }
    seen
}

fn survey_counts(effects: &[Effect]) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for e in effects {
        if let Effect::Survey { instrument, .. } = e {
            *m.entry(instrument.clone()).or_insert(0) += 1;
        }
    }
    m
}

fn one_dof_complete(d: &Driver) -> BTreeMap<(String, String), usize> {
    let mut m = BTreeMap::new();
    for s in d.finished_trials() {
        if s.id.task.is_none() && s.status == TrialStatus::Complete {
            *m.entry((s.id.placement, s.id.motion)).or_insert(0) += 1;
        }
    }
    m
}

#[test]
fn the_whole_paper_protocol_is_walked_in_plan_order() {
    let p = protocol("paper.toml");
    let plan = p.plan();
    let d = walk(
        &p,
        &Script {
            abort_trial: Some("one_dof.BIC.prescribed.trial1.trial"),
            ..Script::default()
        },
    );
    let ids: Vec<String> = plan.iter().map(|s| s.id.clone()).collect();
    assert_eq!(first_visits(&d.effects), ids);
    assert!(matches!(d.effects.last(), Some(Effect::SessionEnd { .. })));
    assert!(d.effects.iter().any(|e| matches!(
        e,
        Effect::SessionEnd {
            outcome: smg::session::engine::SessionOutcome::Completed,
            ..
        }
    )));

    // 24 one-DOF trials, two per placement and motion.
    let per_motion = one_dof_complete(&d);
    assert_eq!(per_motion.len(), 12, "{per_motion:?}");
    assert!(per_motion.values().all(|n| *n == 2), "{per_motion:?}");
    assert_eq!(per_motion.values().sum::<usize>(), 24);
    assert!(per_motion.contains_key(&("SCM".into(), "selfSelected".into())));

    // Each complete trial ran its 2 minutes at 32 Hz, frame by frame.
    for s in d.finished_trials() {
        if s.id.task.is_none() && s.status == TrialStatus::Complete {
            assert_eq!(s.frames, 120 * 32, "{s:?}");
            assert_eq!(s.end_t_s - s.start_t_s, 120.0);
            assert_eq!(s.updown_distance_px, Some(20.0));
            let e = s.errors.as_ref().unwrap();
            let names: Vec<&str> = e.segments.iter().map(|g| g.name.as_str()).collect();
            assert_eq!(names, ["stair", "slow_sine", "fast_sine", "rapid"]);
            assert_eq!(e.overall.unwrap().samples, 3840);
        }
    }

    // The aborted trial is kept as interrupted, and its redo is run 2.
    let bic: Vec<(u32, TrialStatus)> = d
        .finished_trials()
        .into_iter()
        .filter(|s| s.id.placement == "BIC" && s.id.motion == "prescribed")
        .map(|s| (s.run, s.status))
        .collect();
    assert_eq!(
        bic,
        [
            (1, TrialStatus::Interrupted),
            (2, TrialStatus::Complete),
            (3, TrialStatus::Complete)
        ]
    );
    let begun: Vec<u32> = d
        .effects
        .iter()
        .filter_map(|e| match e {
            Effect::BeginTrial { id, run, .. }
                if id.placement == "BIC" && id.motion == "prescribed" =>
            {
                Some(*run)
            }
            _ => None,
        })
        .collect();
    assert_eq!(begun, [1, 2, 3]);

    // Surveys: intake (8 fields for an SCI survivor), the baseline SAM, four
    // instruments after each of the six placements, and the final three.
    let counts = survey_counts(&d.effects);
    let expected: BTreeMap<String, usize> = [
        ("intake", 8),
        ("sam", 3 + 6 * 3),
        ("placement_likert", 6 * 3),
        ("motion_preference", 6),
        ("placement_comments", 6 * 2),
        ("placement_ranking", 6),
        ("usefulness", 1),
        ("final_comments", 1),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    assert_eq!(counts, expected);

    // 2-DOF: both tasks once, with coverage (a still cursor visits 1 of 100
    // cells).
    let tasks: Vec<TrialId> = d
        .finished_trials()
        .into_iter()
        .filter(|s| s.id.task.is_some())
        .map(|s| {
            assert_eq!(s.coverage, Some(0.01));
            s.id
        })
        .collect();
    let names: Vec<Option<String>> = tasks.iter().map(|t| t.task.clone()).collect();
    assert_eq!(
        names,
        [Some("workspace".to_string()), Some("letterU".to_string())]
    );
    assert!(tasks
        .iter()
        .all(|t| t.motion == "twoDof" && t.placement == "BIC"));

    // Every calibration attempt was written with its per-point positions.
    let attempts: Vec<_> = d
        .effects
        .iter()
        .filter_map(|e| match e {
            Effect::Calibration(c) => Some(c),
            _ => None,
        })
        .collect();
    assert_eq!(attempts.len(), 24 + 1);
    assert!(attempts.iter().all(|a| a.accepted && a.points.len() == 36));
    // Numbered per placement and motion across its two trials.
    let bic_attempts: Vec<u32> = attempts
        .iter()
        .filter(|a| a.placement == "BIC" && a.motion == "prescribed")
        .map(|a| a.attempt)
        .collect();
    assert_eq!(bic_attempts, [1, 2]);
}

#[test]
fn a_motion_rejected_four_times_is_not_viable_and_its_trials_are_skipped() {
    let p = protocol("paper.toml");
    let d = walk(
        &p,
        &Script {
            reject_all: Some(("SCM", MotionKind::Prescribed)),
            ..Script::default()
        },
    );
    // 3 recalibrations after the first: 4 attempts, all rejected, then done.
    let scm: Vec<(u32, bool)> = d
        .effects
        .iter()
        .filter_map(|e| match e {
            Effect::Calibration(c) if c.placement == "SCM" && c.motion == "prescribed" => {
                Some((c.attempt, c.accepted))
            }
            _ => None,
        })
        .collect();
    assert_eq!(scm, [(1, false), (2, false), (3, false), (4, false)]);
    let not_viable: Vec<&TrialId> = d
        .effects
        .iter()
        .filter_map(|e| match e {
            Effect::NotViable { id, .. } => Some(id),
            _ => None,
        })
        .collect();
    assert_eq!(
        not_viable,
        [&TrialId {
            placement: "SCM".into(),
            motion: "prescribed".into(),
            task: None
        }]
    );
    // Its remaining steps (practice, both trials, and trial 2's calibration)
    // are skipped as not viable, never entered.
    let skipped: Vec<&str> = d
        .effects
        .iter()
        .filter_map(|e| match e {
            Effect::Event { step, detail, .. } if detail.starts_with("skipped: not viable") => {
                Some(step.as_str())
            }
            _ => None,
        })
        .collect();
    assert_eq!(
        skipped,
        [
            "one_dof.SCM.prescribed.trial1.calibrate",
            "one_dof.SCM.prescribed.trial1.practice",
            "one_dof.SCM.prescribed.trial1.trial",
            "one_dof.SCM.prescribed.trial2.calibrate",
            "one_dof.SCM.prescribed.trial2.practice",
            "one_dof.SCM.prescribed.trial2.trial",
        ]
    );
    let entered: Vec<&str> = d
        .effects
        .iter()
        .filter_map(|e| match e {
            Effect::EnterStep { id, .. } => Some(id.as_str()),
            _ => None,
        })
        .collect();
    assert_eq!(
        entered
            .iter()
            .filter(|id| **id == "one_dof.SCM.prescribed.trial1.calibrate")
            .count(),
        4,
        "each attempt starts the calibration step afresh"
    );
    assert!(!entered.contains(&"one_dof.SCM.prescribed.trial1.trial"));
    assert!(!entered.contains(&"one_dof.SCM.prescribed.trial2.calibrate"));
    // The walk goes on: the self-selected motion and the SCM surveys run.
    let per_motion = one_dof_complete(&d);
    assert_eq!(per_motion.values().sum::<usize>(), 22);
    assert!(!per_motion.contains_key(&("SCM".into(), "prescribed".into())));
    assert_eq!(per_motion[&("SCM".into(), "selfSelected".into())], 2);
    assert!(entered.contains(&"one_dof.SCM.survey.sam"));
}
