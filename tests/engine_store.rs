//! The engine's effects fit the data store: a minimal runner applies them to
//! a real [`Store`] in a temporary folder while the engine walks the short
//! protocol, the session folder is read back, and a crash mid-trial is
//! resumed with the engine and the store agreeing on the redo's run number.

mod support;

use smg::session::engine::{Action, Effect, Engine, SessionOutcome, TrialId};
use smg::session::records::{EventKind, EventRow, SurveyRow, TrialStatus};
use smg::session::{SessionStatus, StepRef, Store, TrialKey, TrialOutcome, TrialWriter};
use support::engine::*;
use support::store::{at, new_session, TempRoot};

/// What a runner does with effects, minus the screens.
struct Sink {
    store: Store,
    trial: Option<TrialWriter>,
    /// Effects of the driver applied so far.
    applied: usize,
}

fn key(id: &TrialId) -> TrialKey {
    let k = TrialKey::new(&id.placement, &id.motion).unwrap();
    match &id.task {
        Some(t) => k.with_task(t).unwrap(),
        None => k,
    }
}

impl Sink {
    fn new(store: Store) -> Sink {
        Sink {
            store,
            trial: None,
            applied: 0,
        }
    }

    /// Applies the driver's effects not applied yet.
    fn catch_up(&mut self, d: &Driver) {
        let new = d.effects[self.applied..].to_vec();
        self.applied = d.effects.len();
        self.apply(&new);
    }

    fn apply(&mut self, effects: &[Effect]) {
        for e in effects {
            match e {
                Effect::EnterStep { t_s, index, id } => self
                    .store
                    .enter_step(
                        at(*t_s),
                        StepRef {
                            index: *index,
                            id: id.clone(),
                        },
                    )
                    .unwrap(),
                Effect::Event {
                    t_s,
                    kind,
                    step,
                    detail,
                } => self
                    .store
                    .log_event(&EventRow::new(at(*t_s), *kind, step, detail.clone()))
                    .unwrap(),
                Effect::Survey {
                    t_s,
                    step,
                    placement,
                    instrument,
                    item,
                    response,
                } => self
                    .store
                    .log_survey(&SurveyRow {
                        t_s: *t_s,
                        wall_time: at(*t_s).wall,
                        step: step.clone(),
                        placement: placement.clone(),
                        instrument: instrument.clone(),
                        item: item.clone(),
                        response: response.clone(),
                        simulated: true,
                        status: smg::session::records::SurveyStatus::Answered,
                        reason: String::new(),
                    })
                    .unwrap(),
                Effect::Calibration(c) => {
                    for row in c.rows(at(c.t_s).wall) {
                        self.store.log_calibration(&row).unwrap();
                    }
                }
                Effect::BeginTrial { t_s, id, run } => {
                    let w = self.store.begin_trial(key(id), at(*t_s)).unwrap();
                    assert_eq!(w.run(), *run, "engine and store number runs alike");
                    self.trial = Some(w);
                }
                Effect::Frame(row) => self.trial.as_mut().unwrap().write_frame(row).unwrap(),
                Effect::FinishTrial(s) => {
                    let mut o = TrialOutcome::new(s.status, at(s.end_t_s));
                    o.errors = s.errors.clone();
                    o.updown_distance_px = s.updown_distance_px;
                    o.coverage = s.coverage;
                    o.reason = s.reason.clone();
                    let w = self.trial.take().unwrap();
                    assert_eq!(w.frames_written(), s.frames);
                    self.store.finish_trial(w, o).unwrap();
                }
                Effect::NotViable { t_s, id, reason } => {
                    self.store
                        .record_not_viable(&key(id), at(*t_s), reason)
                        .unwrap();
                }
                Effect::TrialSkipped {
                    t_s,
                    id,
                    motion_description,
                    reason,
                } => {
                    self.store
                        .record_skipped(&key(id), at(*t_s), motion_description, reason)
                        .unwrap();
                }
                Effect::SurveySkipped {
                    t_s,
                    step,
                    placement,
                    instrument,
                    item,
                    reason,
                } => self
                    .store
                    .log_survey(&SurveyRow {
                        t_s: *t_s,
                        wall_time: at(*t_s).wall,
                        step: step.clone(),
                        placement: placement.clone(),
                        instrument: instrument.clone(),
                        item: item.clone(),
                        response: String::new(),
                        simulated: true,
                        status: smg::session::records::SurveyStatus::Skipped,
                        reason: reason.clone(),
                    })
                    .unwrap(),
                Effect::SessionEnd { t_s, outcome } => {
                    let status = match outcome {
                        SessionOutcome::Completed => SessionStatus::Completed,
                        SessionOutcome::Aborted => SessionStatus::Aborted,
                    };
                    self.store.finish_session(status, at(*t_s)).unwrap();
                }
                Effect::UseMapping(_) | Effect::PoseCaptured(_) => {}
            }
        }
    }
}

/// Walks with `d`, applying every new effect to `sink`, until `stop` says so.
fn run(d: &mut Driver, sink: &mut Sink, stop: impl Fn(&Driver) -> bool) {
    let p = protocol("quick.toml");
    loop {
        sink.catch_up(d);
        if d.engine.is_over() || stop(d) {
            return;
        }
        d.default_step(&p);
    }
}

#[test]
fn a_walk_of_the_short_protocol_lands_in_the_store_file_by_file() {
    let root = TempRoot::new("engine-walk");
    let p = protocol("quick.toml");
    let store = Store::create(root.path(), new_session("P01")).unwrap();
    let dir = store.dir().to_path_buf();
    let mut sink = Sink::new(store);
    let mut d = Driver::new(&p);
    run(&mut d, &mut sink, |_| false);
    drop(sink);

    let r = Store::open_existing(&dir).unwrap();
    assert_eq!(r.store.manifest().status, SessionStatus::Completed);
    // Every plan step has its step event, in order.
    let steps: Vec<String> = r
        .events
        .iter()
        .filter(|e| e.kind == EventKind::Step)
        .map(|e| e.detail.clone())
        .collect();
    let ids: Vec<String> = p.plan().into_iter().map(|s| s.id).collect();
    assert_eq!(steps, ids);
    // Two placements x one trial, then the two 2-D tasks once each.
    let trials: Vec<(String, String, Option<u32>, TrialStatus)> = r
        .trials
        .iter()
        .map(|t| (t.placement.clone(), t.task.clone(), t.run, t.status))
        .collect();
    let c = TrialStatus::Complete;
    assert_eq!(
        trials,
        [
            ("BIC".into(), "".into(), Some(1), c),
            ("EXT".into(), "".into(), Some(1), c),
            ("BIC".into(), "workspace".into(), Some(1), c),
            ("BIC".into(), "letterU".into(), Some(1), c),
        ]
    );
    let first = &r.trials[0];
    assert_eq!(first.frames, 10 * 32);
    assert_eq!(first.updown_distance_px, Some(20.0));
    assert!(first.mae.is_some() && first.segments.iter().all(|s| s.mae.is_some()));
    assert!(r.trials[2].coverage.is_some());
    // Every answer is a row.
    let plan_surveys = r.surveys.len();
    let effect_surveys = d
        .effects
        .iter()
        .filter(|e| matches!(e, Effect::Survey { .. }))
        .count();
    assert_eq!(plan_surveys, effect_surveys);
    assert!(r
        .surveys
        .iter()
        .any(|s| s.instrument == "placement_ranking"));
    // Three calibrations (BIC, EXT, 2-DOF), 3 poses x 12 points each.
    assert_eq!(r.calibrations.len(), 3 * 36);
    assert!(r.calibrations.iter().all(|c| c.accepted));
}

#[test]
fn a_crash_mid_trial_resumes_with_the_redo_under_the_stores_next_run() {
    let root = TempRoot::new("engine-crash");
    let p = protocol("quick.toml");
    let store = Store::create(root.path(), new_session("P02")).unwrap();
    let dir = store.dir().to_path_buf();
    let mut sink = Sink::new(store);
    let mut d = Driver::new(&p);
    run(&mut d, &mut sink, |d| {
        d.step_id() == "one_dof.EXT.prescribed.trial1.trial"
    });
    // Half a trial, then the process dies (no FinishTrial ever arrives).
    d.act(Action::StartTrial);
    for _ in 0..(5 * 32) {
        d.sample(Some(0.5), None, None);
    }
    sink.catch_up(&d);
    let stopped_at = d.engine.step_index();
    let t = d.t;
    drop(sink);
    drop(d);

    let r = Store::open_existing(&dir).unwrap();
    assert_eq!(r.current_step.as_ref().unwrap().index, stopped_at);
    assert_eq!(r.interrupted.len(), 1);
    assert_eq!(r.interrupted[0].run, Some(1));
    let engine = Engine::resume_at(
        &p,
        7,
        options(),
        r.current_step.unwrap().index,
        t + 60.0,
        &r.trials,
        &r.calibrations,
    );
    let mut d = Driver::with_engine(engine);
    assert_eq!(d.step_id(), "one_dof.EXT.prescribed.trial1.calibrate");
    let mut sink = Sink::new(r.store);
    run(&mut d, &mut sink, |d| {
        d.step_id() == "one_dof.EXT.survey.control"
    });
    let redo: Vec<_> = d
        .finished_trials()
        .into_iter()
        .map(|s| (s.id.placement, s.run, s.status))
        .collect();
    assert_eq!(redo, [("EXT".to_string(), 2, TrialStatus::Complete)]);
    // Calibration attempts go on counting after the crash.
    let attempts: Vec<u32> = d
        .effects
        .iter()
        .filter_map(|e| match e {
            Effect::Calibration(c) => Some(c.attempt),
            _ => None,
        })
        .collect();
    assert_eq!(attempts, [2]);
}

/// Issue #15 item 3: what a skip leaves out has rows, so a merge of
/// `trials.csv` / `surveys.csv` files shows it: a skipped trial is a
/// `trials.csv` row with status `skipped` and the reason (no run, no
/// frames); a survey skipped part way gets `skipped` rows for the items not
/// answered, after its answered ones.
#[test]
fn skipped_trials_and_survey_items_get_rows_with_the_reason() {
    let root = TempRoot::new("engine-skips");
    let p = protocol("quick.toml");
    let store = Store::create(root.path(), new_session("P02")).unwrap();
    let dir = store.dir().to_path_buf();
    let mut sink = Sink::new(store);
    let mut d = Driver::new(&p);
    run(&mut d, &mut sink, |d| d.step_id() == "intake_sam.sam");
    d.act(Action::SurveyAnswer {
        item: "valence".into(),
        value: "6".into(),
    });
    d.act(Action::Skip {
        reason: "participant tired".into(),
    });
    run(&mut d, &mut sink, |d| {
        d.step_id() == "one_dof.BIC.prescribed.trial1.trial"
    });
    d.act(Action::Skip {
        reason: "BIC cramp".into(),
    });
    run(&mut d, &mut sink, |_| false);
    drop(sink);

    let r = Store::open_existing(&dir).unwrap();
    let sam: Vec<(&str, &str, &str, &str)> = r
        .surveys
        .iter()
        .filter(|s| s.step == "intake_sam.sam")
        .map(|s| {
            (
                s.item.as_str(),
                s.response.as_str(),
                match s.status {
                    smg::session::records::SurveyStatus::Answered => "answered",
                    smg::session::records::SurveyStatus::Skipped => "skipped",
                },
                s.reason.as_str(),
            )
        })
        .collect();
    assert_eq!(
        sam,
        [
            ("valence", "6", "answered", ""),
            ("arousal", "", "skipped", "participant tired"),
            ("dominance", "", "skipped", "participant tired"),
        ]
    );
    let bic: Vec<_> = r
        .trials
        .iter()
        .filter(|t| t.placement == "BIC" && t.task.is_empty())
        .collect();
    assert_eq!(bic.len(), 1, "{bic:?}");
    assert_eq!(bic[0].status, TrialStatus::Skipped);
    assert_eq!(bic[0].reason, "BIC cramp");
    assert_eq!(bic[0].run, None);
    assert_eq!(bic[0].frames, 0);
    assert_eq!(bic[0].motion, "prescribed");
    assert!(!bic[0].motion_description.is_empty(), "{:?}", bic[0]);
    // The file's own text says `skipped`.
    let text = std::fs::read_to_string(dir.join("trials.csv")).unwrap();
    assert!(text.contains(",skipped,"), "{text}");
}
