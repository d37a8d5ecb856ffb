//! The shipped scripts (`protocols/*.toml`) check clean, and `paper.toml`
//! is the seed paper's study (§IV, table I): six placements in order, two
//! motions x two 2-minute trials, recalibration limit 3, the surveys and
//! the 2-DOF phase, flattened into the step order an engine walks.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use smg::protocol::{
    check, InstrumentKind, IntakeKind, Limit, MotionKind, PlanKind, Pose, Protocol, StepKind,
    TaskKind,
};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn shipped() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("protocols"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

fn paper() -> Protocol {
    Protocol::from_file(root().join("protocols/paper.toml")).unwrap()
}

#[test]
fn every_shipped_protocol_checks_clean() {
    let paths = shipped();
    assert!(paths.len() >= 2, "paper.toml and quick.toml at least");
    let mut out = Vec::new();
    let ok = check(&paths, &mut out);
    let out = String::from_utf8(out).unwrap();
    assert!(ok, "{out}");
    assert_eq!(out.lines().count(), paths.len());
    for (line, path) in out.lines().zip(&paths) {
        assert_eq!(line, format!("{}: ok", path.display()));
    }
}

#[test]
fn paper_has_the_six_placements_of_table_one_in_order() {
    let p = paper();
    let ids: Vec<&str> = p.placements().iter().map(|p| p.id.as_str()).collect();
    assert_eq!(ids, ["BIC", "SCM", "TRA", "DEL", "EXT", "FLE"]);
    let bic = p.placement("BIC").unwrap();
    assert_eq!(bic.location, "biceps");
    assert_eq!(bic.prescribed, "elbow flexion / extension");
    assert!(bic
        .self_selected
        .contains(&"shoulder internal / external rotation".to_string()));
    assert!(p.placements().iter().all(|pl| pl.allow_other));
    assert_eq!(p.placement("TRA").unwrap().self_selected.len(), 3);
}

#[test]
fn paper_runs_two_motions_by_two_trials_of_two_minutes_with_three_recalibrations() {
    let p = paper();
    let o = p.one_dof();
    assert_eq!(
        o.motions,
        [MotionKind::Prescribed, MotionKind::SelfSelected]
    );
    assert_eq!(o.trials_per_motion, 2);
    assert_eq!(o.trial_length_s, 120.0);
    assert_eq!(o.recalibration_limit, Limit::AtMost(3));
    assert_eq!(o.practice_limit_s, None, "practice is unbounded");
    assert!(o.calibrate_each_trial);

    let plan = p.plan();
    for pl in p.placements() {
        for m in [MotionKind::Prescribed, MotionKind::SelfSelected] {
            let trials: Vec<_> = plan
                .iter()
                .filter(|s| s.placement.as_deref() == Some(&pl.id) && s.motion == Some(m))
                .filter(|s| matches!(s.kind, PlanKind::Trial { length_s } if length_s == 120.0))
                .collect();
            assert_eq!(trials.len(), 2, "{} {m}", pl.id);
            let cals = plan
                .iter()
                .filter(|s| s.placement.as_deref() == Some(&pl.id) && s.motion == Some(m))
                .filter(|s| {
                    matches!(s.kind, PlanKind::Calibrate { max_attempts, poses }
                        if max_attempts == Limit::AtMost(4) && poses == [Pose::Neutral, Pose::Up, Pose::Down])
                })
                .count();
            assert_eq!(cals, 2, "each trial has its own calibration");
        }
    }
}

#[test]
fn paper_trial_has_the_four_segments_in_order() {
    let p = paper();
    let kinds: Vec<&str> = p.one_dof().segments.iter().map(|s| s.kind.name()).collect();
    assert_eq!(kinds, ["stair", "sine", "sine", "rapid"]);
    let t = p.trajectory_1d(p.seed());
    assert_eq!(t.segment_at(0.0).unwrap().id, "stair");
    assert_eq!(t.segment_at(45.0).unwrap().id, "slow_sine");
    assert_eq!(t.segment_at(75.0).unwrap().id, "fast_sine");
    assert_eq!(t.segment_at(119.9).unwrap().id, "rapid");
}

#[test]
fn paper_surveys_are_the_ones_the_paper_names() {
    let p = paper();
    let sam = p.instrument("sam").unwrap();
    assert_eq!(
        sam.kind,
        InstrumentKind::Sam {
            scale: sam.kind.scale().unwrap()
        }
    );
    assert_eq!(sam.kind.scale().map(|s| (s.min, s.max)), Some((1, 9)));
    let dims: Vec<&str> = sam.items.iter().map(|i| i.id.as_str()).collect();
    assert_eq!(dims, ["valence", "arousal", "dominance"]);
    assert!(sam.items.iter().all(|i| i.anchors.len() == 2));

    let likert = p.instrument("placement_likert").unwrap();
    let items: Vec<&str> = likert.items.iter().map(|i| i.id.as_str()).collect();
    assert_eq!(items, ["comfort", "control", "fatigue"]);

    match &p.instrument("placement_ranking").unwrap().kind {
        InstrumentKind::Ranking {
            options,
            allow_never,
            ..
        } => {
            assert!(allow_never);
            let ids: Vec<&str> = options.iter().map(|o| o.id.as_str()).collect();
            assert_eq!(ids, ["BIC", "SCM", "TRA", "DEL", "EXT", "FLE"]);
        }
        k => panic!("ranking expected, got {k:?}"),
    }
    let useful = p.instrument("usefulness").unwrap();
    assert!(
        matches!(useful.kind, InstrumentKind::Rating { scale } if (scale.min, scale.max) == (1, 5))
    );

    let after = &p.one_dof().after_placement;
    assert_eq!(after[0], "sam");
    assert!(after.contains(&"placement_likert".to_string()));
    assert!(after.contains(&"motion_preference".to_string()));
    assert!(after
        .iter()
        .any(|id| matches!(p.instrument(id).unwrap().kind, InstrumentKind::FreeText)));
}

#[test]
fn paper_intake_asks_injury_details_only_of_sci_survivors_and_no_names() {
    let p = paper();
    let ids: Vec<&str> = p.intake().iter().map(|f| f.id.as_str()).collect();
    for needed in [
        "cohort",
        "age",
        "sex",
        "handedness",
        "injury_level",
        "years_since_injury",
    ] {
        assert!(ids.contains(&needed), "{needed}");
    }
    assert!(!ids.iter().any(|id| id.contains("name")));
    let cohort = &p.intake()[0];
    match &cohort.kind {
        IntakeKind::Choice { choices } => {
            let c: Vec<&str> = choices.iter().map(|c| c.id.as_str()).collect();
            assert_eq!(c, ["sci", "uninjured"]);
        }
        k => panic!("{k:?}"),
    }
    for f in p.intake().iter().filter(|f| f.id.contains("injury")) {
        let cond = f.only_if.as_ref().expect("injury fields are conditional");
        assert_eq!(
            (cond.field.as_str(), cond.equals.as_str()),
            ("cohort", "sci")
        );
    }
    assert!(!p.consent_text().trim().is_empty());
}

#[test]
fn paper_two_dof_phase_matches_section_four_d() {
    let p = paper();
    let t = p.two_dof().unwrap();
    assert_eq!(t.placements.len(), 6, "any placement may be elected");
    assert_eq!(t.recalibration_limit, Limit::Unbounded);
    assert_eq!(t.repositioning_limit, Limit::Unbounded);
    assert_eq!(t.practice_limit_s, None);
    assert_eq!(t.orthogonality_tolerance_deg, 30.0);
    assert_eq!(t.min_qualifying_fraction, 0.5);
    let kinds: Vec<&str> = t.tasks.iter().map(|t| t.kind.name()).collect();
    assert_eq!(kinds, ["workspace", "letter_u"]);
    assert!(t.tasks.iter().all(|t| t.attempts == Limit::Unbounded));
    assert!(matches!(t.tasks[0].kind, TaskKind::Workspace { .. }));
}

#[test]
fn paper_plan_walks_consent_intake_placements_two_dof_final_in_order() {
    let p = paper();
    let steps: Vec<_> = p.steps().iter().map(|s| s.kind.clone()).collect();
    assert_eq!(steps[0], StepKind::Consent);
    assert_eq!(steps[1], StepKind::Intake);
    let plan = p.plan();
    let ids: HashSet<&str> = plan.iter().map(|s| s.id.as_str()).collect();
    assert_eq!(ids.len(), plan.len(), "plan step ids are unique");
    assert!(plan.iter().enumerate().all(|(i, s)| s.index == i));
    assert!(plan
        .iter()
        .all(|s| !s.prompt.trim().is_empty() && !s.prompt.contains('{')));

    let kinds: Vec<&str> = plan.iter().map(|s| s.kind.name()).collect();
    assert_eq!(&kinds[..3], ["consent", "intake", "survey"]);
    assert_eq!(kinds.last(), Some(&"survey"));

    // The placements' steps appear in table I order, each placement's block
    // contiguous.
    let mut order: Vec<&str> = Vec::new();
    for s in &plan {
        if let Some(pl) = s.placement.as_deref() {
            if order.last() != Some(&pl) {
                order.push(pl);
            }
        }
    }
    assert_eq!(order, ["BIC", "SCM", "TRA", "DEL", "EXT", "FLE"]);

    // Within one placement: attach, prescribed x2 (calibrate, practice,
    // trial), choose self-selected, self-selected x2, then the surveys.
    let bic: Vec<String> = plan
        .iter()
        .filter(|s| s.placement.as_deref() == Some("BIC"))
        .map(|s| match s.motion {
            Some(m) => format!("{}:{}", s.kind.name(), m.id()),
            None => s.kind.name().to_string(),
        })
        .collect();
    let expected = [
        "attach",
        "calibrate:prescribed",
        "practice:prescribed",
        "trial:prescribed",
        "calibrate:prescribed",
        "practice:prescribed",
        "trial:prescribed",
        "choose_motion:self_selected",
        "calibrate:self_selected",
        "practice:self_selected",
        "trial:self_selected",
        "calibrate:self_selected",
        "practice:self_selected",
        "trial:self_selected",
        "survey",
        "survey",
        "survey",
        "survey",
    ];
    assert_eq!(bic, expected);

    // SCM's note (no talking) reaches the investigator at its trials.
    let scm_trial = plan
        .iter()
        .find(|s| s.placement.as_deref() == Some("SCM") && s.kind.name() == "trial")
        .unwrap();
    assert!(
        scm_trial.prompt.contains("not to talk"),
        "{}",
        scm_trial.prompt
    );

    // 2-DOF after all placements, final ranking last but one or later.
    let first_2d = kinds
        .iter()
        .position(|k| *k == "choose_placement_2d")
        .unwrap();
    let last_1d = kinds.iter().rposition(|k| *k == "trial").unwrap();
    assert!(first_2d > last_1d);
    assert_eq!(
        &kinds[first_2d..first_2d + 5],
        [
            "choose_placement_2d",
            "calibrate_2d",
            "practice_2d",
            "task_2d",
            "task_2d"
        ]
    );
    let ranking = plan
        .iter()
        .position(|s| s.id == "final.placement_ranking")
        .unwrap();
    assert!(ranking > first_2d);

    // 6 placements x 2 motions x 2 trials.
    assert_eq!(kinds.iter().filter(|k| **k == "trial").count(), 24);
}

#[test]
fn step_ids_are_stable_and_readable() {
    let plan = paper().plan();
    let ids: Vec<&str> = plan.iter().map(|s| s.id.as_str()).collect();
    for id in [
        "consent",
        "intake",
        "intake_sam.sam",
        "one_dof.BIC.attach",
        "one_dof.BIC.prescribed.trial1.calibrate",
        "one_dof.BIC.prescribed.trial2.trial",
        "one_dof.FLE.self_selected.choose",
        "one_dof.FLE.survey.sam",
        "two_dof.choose",
        "two_dof.task.letter_u",
        "final.usefulness",
    ] {
        assert!(ids.contains(&id), "{id} missing from {ids:?}");
    }
}

#[test]
fn quick_is_short_but_has_every_phase() {
    let q = Protocol::from_file(root().join("protocols/quick.toml")).unwrap();
    assert!(q.placements().len() <= 2);
    assert_eq!(q.one_dof().motions.len(), 1);
    assert_eq!(q.one_dof().trials_per_motion, 1);
    assert!(q.one_dof().trial_length_s <= 15.0);
    assert!(q.two_dof().is_some());
    let kinds: HashSet<&str> = q.plan().iter().map(|s| s.kind.name()).collect();
    for k in [
        "consent",
        "intake",
        "survey",
        "attach",
        "calibrate",
        "practice",
        "trial",
        "calibrate_2d",
        "task_2d",
    ] {
        assert!(kinds.contains(k), "{k}");
    }
    let total_2d: f64 = q
        .two_dof()
        .unwrap()
        .tasks
        .iter()
        .map(|t| t.duration_s())
        .sum();
    assert!(total_2d < 30.0, "{total_2d}");
}

#[test]
fn sha256_is_of_the_exact_source_text() {
    let path = root().join("protocols/quick.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let a = Protocol::from_file(&path).unwrap();
    let b = Protocol::from_str(&text, "x").unwrap();
    assert_eq!(a.sha256_hex(), b.sha256_hex());
    assert_eq!(a.sha256_hex().len(), 64);
    assert!(a
        .sha256_hex()
        .chars()
        .all(|c| c.is_ascii_hexdigit() && !c.is_ascii_uppercase()));
    // One added comment changes the hash: it is over the text, not the model.
    let c = Protocol::from_str(&format!("{text}\n# edited\n"), "x").unwrap();
    assert_ne!(a.sha256_hex(), c.sha256_hex());
    assert_eq!(a.name(), path.display().to_string());
    let _ = Path::new(a.name());
}
