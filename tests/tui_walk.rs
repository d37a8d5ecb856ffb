//! The real app, driven by key events only, walks the whole quick protocol
//! on the in-process engine backend with simulated time, the way the screen
//! says: each step is done with the keys its help bar lists. At every step
//! the help bar must list exactly the keys the focused component handles.
//! At the end the engine has completed the session and the effects are what
//! the keys asked for: the survey codes typed, the note, the aborted and
//! redone trial, the pause, every trial complete.

mod support;

use ratatui::crossterm::event::KeyCode;
use smg::session::engine::{Action, Effect, HoldCue, SessionOutcome};
use smg::session::records::{EventKind, TrialStatus};
use smg::tui::app::Modal;
use smg::tui::component::EventState;
use smg::tui::forms::ItemKind;
use smg::tui::screens::Screen;
use support::tui::*;

/// The help bar lists this key (so the screen says to press it).
fn listed(app: &smg::tui::app::App<smg::tui::backend::EngineBackend>, k: KeyCode) -> bool {
    app.commands().iter().any(|c| c.keys.matches(k))
}

fn go(app: &mut smg::tui::app::App<smg::tui::backend::EngineBackend>, k: KeyCode) {
    assert!(
        listed(app, k),
        "{k:?} is not on the help bar at {} ({:?})",
        step_id(app),
        app.commands()
            .iter()
            .map(|c| &c.key_label)
            .collect::<Vec<_>>()
    );
    assert_eq!(press(app, k), EventState::Consumed);
}

#[test]
fn the_quick_protocol_is_completed_with_the_keyboard_alone() {
    let p = protocol("quick.toml");
    let mut app = app(&p);
    let mut aborted_once = false;
    let mut noted = false;
    let mut paused = false;
    let mut holds = 0;
    let mut guard = 0;
    while app.snap.view.outcome.is_none() {
        guard += 1;
        assert!(guard < 500, "the walk does not end; at {}", step_id(&app));
        assert_help_matches_keys(&app);
        if let Some(Modal::Result(_)) = app.modal {
            go(&mut app, KeyCode::Enter);
            continue;
        }
        let screen = app.screen.clone();
        match screen {
            Screen::Consent => {
                // A note first, typed through the note box.
                go(&mut app, KeyCode::Char('n'));
                assert_help_matches_keys(&app);
                type_text(&mut app, "participant seated, probe gel ready");
                go(&mut app, KeyCode::Enter);
                noted = true;
                go(&mut app, KeyCode::Char('y'));
            }
            Screen::Form(form) => {
                if form.in_review() {
                    go(&mut app, KeyCode::Enter);
                    continue;
                }
                if form.missing().is_empty() {
                    go(&mut app, KeyCode::Char('r'));
                    assert_help_matches_keys(&app);
                    continue;
                }
                let item = form.focused().unwrap().clone();
                if form.draft.contains_key(&item.id) {
                    go(&mut app, KeyCode::Down);
                    continue;
                }
                match &item.kind {
                    ItemKind::Scale { max, .. } => {
                        // SAM: valence 7, arousal 3, dominance 5; others max.
                        let v = match item.id.as_str() {
                            "valence" => '7',
                            "arousal" => '3',
                            "dominance" => '5',
                            _ => char::from(b'0' + *max as u8),
                        };
                        go(&mut app, KeyCode::Char(v));
                    }
                    ItemKind::Choice { .. } => go(&mut app, KeyCode::Char('1')),
                    ItemKind::Rank { .. } => {
                        if item.id == "BIC" {
                            go(&mut app, KeyCode::Char('1'));
                        } else {
                            go(&mut app, KeyCode::Char('x'));
                        }
                    }
                    ItemKind::Text { .. } => {
                        go(&mut app, KeyCode::Enter);
                        assert_help_matches_keys(&app);
                        type_text(&mut app, "34");
                        go(&mut app, KeyCode::Enter);
                    }
                }
            }
            Screen::Attach => go(&mut app, KeyCode::Enter),
            Screen::Choose => go(&mut app, KeyCode::Char('1')),
            Screen::Calibrate => {
                tick(&mut app, 0.25);
                if listed(&app, KeyCode::Char('c')) {
                    go(&mut app, KeyCode::Char('c'));
                    // The pose is held (the default 3 s): no capture and no
                    // accept on the help bar until the screen says it ended.
                    assert!(holding(&app), "a hold after c at {}", step_id(&app));
                    assert!(!listed(&app, KeyCode::Char('c')) && !listed(&app, KeyCode::Enter));
                    assert_help_matches_keys(&app);
                    holds += 1;
                    assert!(
                        matches!(wait_out_hold(&mut app), Some(HoldCue::Captured(_))),
                        "the steady hold captured the pose at {}",
                        step_id(&app)
                    );
                } else {
                    go(&mut app, KeyCode::Enter);
                }
            }
            Screen::Practice => {
                tick(&mut app, 1.0);
                if !paused {
                    go(&mut app, KeyCode::Char('p'));
                    assert_help_matches_keys(&app);
                    tick(&mut app, 2.0);
                    go(&mut app, KeyCode::Char('p'));
                    paused = true;
                }
                go(&mut app, KeyCode::Enter);
            }
            Screen::Trial => {
                if listed(&app, KeyCode::Char('d')) {
                    // One attempt of a 2-D task is enough here.
                    go(&mut app, KeyCode::Char('d'));
                } else if listed(&app, KeyCode::Enter) {
                    go(&mut app, KeyCode::Enter);
                    if !aborted_once {
                        // Abort the first trial halfway: reason, then y.
                        tick(&mut app, 5.0);
                        assert_help_matches_keys(&app);
                        go(&mut app, KeyCode::Char('a'));
                        type_text(&mut app, "participant coughed");
                        go(&mut app, KeyCode::Enter);
                        assert!(matches!(app.modal, Some(Modal::Confirm { .. })));
                        assert_help_matches_keys(&app);
                        go(&mut app, KeyCode::Char('y'));
                        aborted_once = true;
                    }
                } else {
                    tick(&mut app, 0.5);
                }
            }
            Screen::Over => unreachable!("outcome is set when over"),
        }
    }
    assert!(noted && paused && aborted_once);
    // Three calibrations (BIC, EXT, 2-DOF) of three held poses each.
    assert_eq!(holds, 9);
    assert_eq!(app.snap.view.outcome, Some(SessionOutcome::Completed));
    assert!(app.backend.engine().is_over());
    assert!(matches!(app.screen, Screen::Over));
    assert_help_matches_keys(&app);
    go(&mut app, KeyCode::Char('q'));
    assert!(app.quit);

    let effects = &app.backend.effects;
    // Every plan step was entered, in order.
    let entered: Vec<&str> = effects
        .iter()
        .filter_map(|e| match e {
            Effect::EnterStep { id, .. } => Some(id.as_str()),
            _ => None,
        })
        .collect();
    let mut plan_ids: Vec<String> = p.plan().into_iter().map(|s| s.id).collect();
    plan_ids.dedup();
    let mut seen: Vec<&str> = entered.clone();
    seen.dedup();
    assert_eq!(
        seen,
        plan_ids.iter().map(String::as_str).collect::<Vec<_>>()
    );
    // The surveys recorded what was typed.
    let survey = |ins: &str, item: &str| -> Vec<String> {
        effects
            .iter()
            .filter_map(|e| match e {
                Effect::Survey {
                    instrument,
                    item: i,
                    response,
                    ..
                } if instrument == ins && i == item => Some(response.clone()),
                _ => None,
            })
            .collect()
    };
    assert_eq!(survey("sam", "valence"), ["7"]);
    assert_eq!(survey("sam", "arousal"), ["3"]);
    assert_eq!(survey("sam", "dominance"), ["5"]);
    assert_eq!(survey("intake", "cohort"), ["uninjured"]);
    assert_eq!(survey("intake", "age"), ["34"]);
    assert!(survey("intake", "injury_level").is_empty());
    assert_eq!(survey("control", "control"), ["5", "5"]);
    assert_eq!(survey("placement_ranking", "BIC"), ["1"]);
    assert_eq!(survey("placement_ranking", "EXT"), ["never"]);
    assert_eq!(survey("usefulness", "robotic_assistance"), ["5"]);
    // The note, the pause and the trial abort reached events.csv rows.
    let events: Vec<(EventKind, String)> = effects
        .iter()
        .filter_map(|e| match e {
            Effect::Event { kind, detail, .. } => Some((*kind, detail.clone())),
            _ => None,
        })
        .collect();
    assert!(events.contains(&(
        EventKind::Note,
        "participant seated, probe gel ready".into()
    )));
    assert!(events.contains(&(EventKind::Note, "pause: rest break".into())));
    assert!(events
        .iter()
        .any(|(k, d)| *k == EventKind::Note && d.starts_with("pause ended after 2 s")));
    assert!(events.contains(&(
        EventKind::Decision,
        "abort trial: participant coughed".into()
    )));
    assert!(events.contains(&(EventKind::Decision, "consent confirmed".into())));
    // Trials: the aborted one interrupted and redone as run 2; all others
    // complete (2 one-DOF trials, 2 tasks).
    let finished: Vec<_> = effects
        .iter()
        .filter_map(|e| match e {
            Effect::FinishTrial(s) => Some(s.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(finished[0].status, TrialStatus::Interrupted);
    assert_eq!(finished[0].reason, "aborted: participant coughed");
    assert_eq!(
        (finished[1].id.clone(), finished[1].run),
        (finished[0].id.clone(), 2)
    );
    assert_eq!(
        finished
            .iter()
            .filter(|s| s.status == TrialStatus::Complete)
            .count(),
        4
    );
    // The actions sent are exactly the keys' requests, none refused.
    let actions = &app.backend.actions;
    assert_eq!(actions.iter().filter(|a| **a == Action::Confirm).count(), 14, "consent, intake, SAM, 2 attach, 2 practice, 2 control, 2-D practice, 2 tasks done, ranking, usefulness");
    assert!(actions.contains(&Action::Abort {
        reason: "participant coughed".into()
    }));
    assert!(
        app.message.as_ref().is_none_or(|(err, _)| !err),
        "{:?}",
        app.message
    );
}
