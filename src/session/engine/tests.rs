//! Unit tests of the engine's pieces that the walk tests reach only
//! indirectly: answer checking, skip spans and resume points.

use super::answers::{self, Answers};
use super::*;

const QUICK: &str = include_str!("../../../protocols/quick.toml");
const PAPER: &str = include_str!("../../../protocols/paper.toml");

fn paper() -> Protocol {
    Protocol::from_str(PAPER, "paper.toml").unwrap()
}

#[test]
fn sam_answers_must_be_on_the_scale() {
    let p = paper();
    let sam = p.instrument("sam").unwrap();
    let a = Answers::new();
    assert_eq!(
        answers::check_survey(sam, &a, "valence", " 9 ").unwrap(),
        "9"
    );
    let e = answers::check_survey(sam, &a, "valence", "10").unwrap_err();
    assert_eq!(e, "10 is outside the scale 1..=9");
    let e = answers::check_survey(sam, &a, "mood", "5").unwrap_err();
    assert!(e.contains("valence, arousal, dominance"), "{e}");
    assert!(answers::check_survey(sam, &a, "arousal", "calm").is_err());
}

#[test]
fn a_ranking_takes_each_rank_once_and_never_for_any() {
    let p = paper();
    let r = p.instrument("placement_ranking").unwrap();
    let mut a = Answers::new();
    a.insert("BIC".into(), "1".into());
    a.insert("SCM".into(), "never".into());
    let e = answers::check_survey(r, &a, "TRA", "1").unwrap_err();
    assert_eq!(e, "rank 1 is already given to BIC");
    assert_eq!(
        answers::check_survey(r, &a, "TRA", "NEVER").unwrap(),
        "never"
    );
    assert_eq!(answers::check_survey(r, &a, "BIC", "1").unwrap(), "1");
    assert!(answers::check_survey(r, &a, "TRA", "7").is_err());
    assert_eq!(
        answers::missing_survey(r, &a),
        ["TRA", "DEL", "EXT", "FLE"].map(String::from)
    );
}

#[test]
fn injury_fields_apply_only_to_sci_survivors() {
    let p = paper();
    let f = p.intake();
    let mut a = Answers::new();
    a.insert("cohort".into(), "uninjured".into());
    let e = answers::check_intake(f, &a, "injury_level", "C5").unwrap_err();
    assert_eq!(e, "injury_level applies only when cohort is sci");
    assert_eq!(
        answers::missing_intake(f, &a),
        ["age", "sex", "handedness"].map(String::from)
    );
    a.insert("cohort".into(), "sci".into());
    assert!(answers::missing_intake(f, &a).contains(&"injury_level".to_string()));
    assert!(answers::check_intake(f, &a, "age", "17").is_err());
    assert_eq!(answers::check_intake(f, &a, "age", "18").unwrap(), "18");
}

fn engine_at(p: &Protocol, id: &str) -> Engine {
    let i = p.plan().iter().position(|s| s.id == id).unwrap();
    let mut e = Engine::new(p, 1, EngineOptions::default());
    e.enter(i);
    e
}

#[test]
fn skipping_at_attach_leaves_out_the_whole_placement() {
    let p = paper();
    let e = engine_at(&p, "one_dof.SCM.attach");
    assert_eq!(e.plan[e.skip_span()].id, "one_dof.TRA.attach");
}

#[test]
fn skipping_a_calibration_leaves_out_its_trial_only() {
    let p = paper();
    let e = engine_at(&p, "one_dof.BIC.prescribed.trial1.calibrate");
    assert_eq!(
        e.plan[e.skip_span()].id,
        "one_dof.BIC.prescribed.trial2.calibrate"
    );
    let e = engine_at(&p, "one_dof.BIC.prescribed.trial2.trial");
    assert_eq!(e.plan[e.skip_span()].id, "one_dof.BIC.self_selected.choose");
    let e = engine_at(&p, "one_dof.BIC.self_selected.choose");
    assert_eq!(e.plan[e.skip_span()].id, "one_dof.BIC.survey.sam");
}

#[test]
fn skipping_the_two_dof_choice_keeps_the_final_surveys() {
    let p = Protocol::from_str(QUICK, "quick.toml").unwrap();
    let e = engine_at(&p, "two_dof.choose");
    assert_eq!(e.plan[e.skip_span()].id, "final.placement_ranking");
}

#[test]
fn a_resumed_trial_restarts_at_its_calibration() {
    let p = paper();
    let plan = p.plan();
    let e = Engine::new(&p, 1, EngineOptions::default());
    let at = |id: &str| plan.iter().position(|s| s.id == id).unwrap();
    assert_eq!(
        e.restart_point(at("one_dof.DEL.self_selected.trial2.trial")),
        at("one_dof.DEL.self_selected.trial2.calibrate")
    );
    assert_eq!(
        e.restart_point(at("one_dof.DEL.survey.sam")),
        at("one_dof.DEL.survey.sam")
    );
    assert_eq!(
        e.restart_point(at("two_dof.task.letter_u")),
        at("two_dof.choose")
    );
}

#[test]
fn points_from_a_lost_source_are_never_captured() {
    let p = paper();
    let mut e = engine_at(&p, "one_dof.BIC.prescribed.trial1.calibrate");
    let pts = vec![
        TrackedPoint {
            x: 10.0,
            y: 20.0,
            tracked: true,
        };
        8
    ];
    e.handle(Input::Sample(Sample {
        t_s: 1.0,
        cursor_y: None,
        cursor_x: None,
        points_ok: 8,
        points: Some(pts),
    }))
    .unwrap();
    assert!(e
        .allowed()
        .contains(&ActionKind::CapturePose(Pose::Neutral)));
    e.handle(Input::SourceLost {
        reason: "igtl://scanner: connection closed".into(),
    })
    .unwrap();
    let r = e
        .handle(Input::Action(Action::CapturePose(Pose::Neutral)))
        .unwrap_err();
    assert!(r.reason.contains("no point positions"), "{r}");
}

#[test]
fn a_self_selected_motion_is_described_and_survives_a_resume() {
    let p = paper();
    let step_of = |e: &Engine, id: &str| {
        let i = e.plan.iter().position(|s| s.id == id).unwrap();
        e.plan[i].clone()
    };
    // Prescribed: the protocol's motion for the placement.
    let e = engine_at(&p, "one_dof.BIC.prescribed.trial1.trial");
    let bic = p.placement("BIC").unwrap().prescribed.clone();
    assert!(!bic.is_empty());
    assert_eq!(
        e.motion_description(&step_of(&e, "one_dof.BIC.prescribed.trial1.trial")),
        bic
    );
    // Self-selected: the choice, once made; the decision event carries it.
    let mut e = engine_at(&p, "one_dof.BIC.self_selected.choose");
    let trial = step_of(&e, "one_dof.BIC.self_selected.trial1.trial");
    assert_eq!(e.motion_description(&trial), "");
    let choice = p.placement("BIC").unwrap().self_selected[0].clone();
    e.act(Action::Choose {
        value: choice.clone(),
    })
    .unwrap();
    assert_eq!(e.motion_description(&trial), choice);
    let events: Vec<EventRow> = e
        .take_effects()
        .into_iter()
        .filter_map(|f| match f {
            Effect::Event {
                kind,
                step,
                detail,
                t_s,
            } => Some(EventRow::new(
                crate::session::records::Stamp {
                    t_s,
                    wall: chrono::Utc::now(),
                },
                kind,
                &step,
                // As a simulated investigator's decision is stored.
                format!("{detail}{SIMULATED_MARK}"),
            )),
            _ => None,
        })
        .collect();
    // A new process resumed at that trial knows it only from the events.
    let plan = p.plan();
    let at = plan
        .iter()
        .position(|s| s.id == "one_dof.BIC.self_selected.trial1.trial")
        .unwrap();
    let mut r = Engine::resume_at(&p, 1, EngineOptions::default(), at, 100.0, &[], &[]);
    assert_eq!(r.motion_description(&trial), "");
    r.restore_choices(&events);
    assert_eq!(r.motion_description(&trial), choice);
}
