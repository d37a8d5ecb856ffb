//! Shared driver for the TUI tests: the real app on the in-process engine
//! backend (simulated participant, simulated clock), keys by name, screen
//! text from a fixed-size `TestBackend` with times masked.
#![allow(dead_code)]

use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::Terminal;
use smg::protocol::Protocol;
use smg::session::engine::{Display, EngineOptions, HoldCue};
use smg::tui::app::App;
use smg::tui::backend::EngineBackend;
use smg::tui::component::EventState;
use smg::tui::style::Theme;

pub fn protocol(name: &str) -> Protocol {
    Protocol::from_file(format!("{}/protocols/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

pub fn app_with(p: &Protocol, color: bool) -> App<EngineBackend> {
    let options = EngineOptions {
        countdown_s: 3.0,
        ..EngineOptions::default()
    };
    App::new(
        EngineBackend::new(p, 7, options),
        "P01",
        Some("uninjured".into()),
        Theme { color },
    )
}

pub fn app(p: &Protocol) -> App<EngineBackend> {
    app_with(p, true)
}

pub fn press(app: &mut App<EngineBackend>, code: KeyCode) -> EventState {
    app.event(KeyEvent::new(code, KeyModifiers::NONE))
}

pub fn ch(app: &mut App<EngineBackend>, c: char) -> EventState {
    press(app, KeyCode::Char(c))
}

pub fn type_text(app: &mut App<EngineBackend>, text: &str) {
    for c in text.chars() {
        assert_eq!(ch(app, c), EventState::Consumed, "typing {c:?}");
    }
}

/// Simulated seconds pass: the participant and tracker run, the app reads
/// the new snapshot.
pub fn tick(app: &mut App<EngineBackend>, seconds: f64) {
    app.backend.advance(seconds);
    app.refresh();
}

pub fn step_id(app: &App<EngineBackend>) -> String {
    app.snap.view.prompt.step_id.clone()
}

/// The screen as text, `w` x `h`, with clock times masked.
pub fn render(app: &App<EngineBackend>, w: u16, h: u16) -> String {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| app.draw(f)).unwrap();
    buffer_text(t.backend().buffer())
}

pub fn buffer_text(buf: &ratatui::buffer::Buffer) -> String {
    let mut out = String::new();
    for y in 0..buf.area.height {
        let mut line = String::new();
        for x in 0..buf.area.width {
            line.push_str(buf[(x, y)].symbol());
        }
        out.push_str(line.trim_end());
        out.push('\n');
    }
    mask_times(&out)
}

/// `H:MM:SS` clock readings become `[time]`, so snapshots do not depend on
/// how long a simulated step took.
pub fn mask_times(s: &str) -> String {
    let b: Vec<char> = s.chars().collect();
    let mut out = String::new();
    let mut i = 0;
    while i < b.len() {
        let d = |k: usize| b.get(k).is_some_and(|c| c.is_ascii_digit());
        let start_ok = i == 0 || !b[i - 1].is_ascii_digit();
        if start_ok && d(i) {
            let mut j = i;
            while d(j) {
                j += 1;
            }
            if b.get(j) == Some(&':')
                && d(j + 1)
                && d(j + 2)
                && b.get(j + 3) == Some(&':')
                && d(j + 4)
                && d(j + 5)
            {
                out.push_str("[time]");
                i = j + 6;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    out
}

/// Every key the tests try against the help bar.
pub fn candidate_keys() -> Vec<KeyCode> {
    let mut v: Vec<KeyCode> = (' '..='~').map(KeyCode::Char).collect();
    v.extend([
        KeyCode::Enter,
        KeyCode::Esc,
        KeyCode::Tab,
        KeyCode::Backspace,
        KeyCode::Up,
        KeyCode::Down,
        KeyCode::Left,
        KeyCode::Right,
        KeyCode::F(1),
        KeyCode::Delete,
        KeyCode::Home,
    ]);
    v
}

/// The keys the focused component consumes (each tried on a copy of the
/// app) and the keys its help bar lists; they must be the same.
pub fn consumed_and_listed(app: &App<EngineBackend>) -> (Vec<KeyCode>, Vec<KeyCode>) {
    let cmds = app.commands();
    let mut consumed = Vec::new();
    let mut listed = Vec::new();
    for k in candidate_keys() {
        let mut copy = app.clone();
        if press(&mut copy, k) == EventState::Consumed {
            consumed.push(k);
        }
        if cmds.iter().any(|c| c.keys.matches(k)) {
            listed.push(k);
        }
    }
    (consumed, listed)
}

pub fn assert_help_matches_keys(app: &App<EngineBackend>) {
    let (consumed, listed) = consumed_and_listed(app);
    assert_eq!(
        consumed,
        listed,
        "at {} ({}, modal {:?}): keys handled vs listed in the help bar",
        step_id(app),
        app.screen.name(),
        app.modal
    );
}

/// The pose hold's cue in the calibration display (what the screen's
/// `hold:` line and the participant's display show), if any.
pub fn hold_cue(app: &App<EngineBackend>) -> Option<HoldCue> {
    match &app.snap.view.display {
        Display::Calibration { hold, .. } => hold.clone(),
        _ => None,
    }
}

/// A pose is being held: its countdown is on screen.
pub fn holding(app: &App<EngineBackend>) -> bool {
    matches!(hold_cue(app), Some(HoldCue::Holding { .. }))
}

/// Waits out a pose hold the way an investigator does: simulated time
/// passes in small steps while the screen shows the countdown, until it
/// says how the hold ended. Returns that cue (`None` when no hold was on:
/// a session without a hold time captures at once).
pub fn wait_out_hold(app: &mut App<EngineBackend>) -> Option<HoldCue> {
    let mut steps = 0;
    while holding(app) {
        assert!(
            render(app, 80, 24).contains("keep still"),
            "the hold's countdown is on screen:\n{}",
            render(app, 80, 24)
        );
        steps += 1;
        assert!(steps < 400, "the hold never ends at {}", step_id(app));
        tick(app, 0.125);
    }
    hold_cue(app)
}

/// `c`, then the hold waited out: the pose captured from a steady hold.
pub fn capture(app: &mut App<EngineBackend>) {
    let pose = match &app.snap.view.display {
        Display::Calibration { awaiting, .. } => *awaiting,
        _ => None,
    };
    assert_eq!(ch(app, 'c'), EventState::Consumed, "c at {}", step_id(app));
    match wait_out_hold(app) {
        Some(HoldCue::Captured(p)) => {
            if let Some(want) = pose {
                assert_eq!(p, want, "captured the pose asked for");
            }
        }
        None => {}
        other => panic!("the hold ended {other:?} at {}", step_id(app)),
    }
}

/// One plain move by the keys the screen lists (answer, capture, accept,
/// start, dismiss), as an investigator following the screen would.
pub fn advance_one(app: &mut App<EngineBackend>) {
    use smg::tui::app::Modal;
    use smg::tui::forms::ItemKind;
    use smg::tui::screens::Screen;
    if let Some(Modal::Result(_)) = app.modal {
        press(app, KeyCode::Enter);
        return;
    }
    let listed =
        |app: &App<EngineBackend>, k: KeyCode| app.commands().iter().any(|c| c.keys.matches(k));
    match app.screen.clone() {
        Screen::Consent => {
            ch(app, 'y');
        }
        Screen::Form(form) => {
            if form.in_review() {
                press(app, KeyCode::Enter);
            } else if form.missing().is_empty() {
                ch(app, 'r');
            } else {
                let item = form.focused().unwrap().clone();
                if form.draft.contains_key(&item.id) {
                    press(app, KeyCode::Down);
                    return;
                }
                match item.kind {
                    ItemKind::Scale { min, .. } => ch(app, char::from(b'0' + min as u8 + 1)),
                    ItemKind::Choice { .. } => ch(app, '1'),
                    ItemKind::Rank { .. } => ch(app, if item.id == "BIC" { '1' } else { 'x' }),
                    ItemKind::Text { .. } => {
                        press(app, KeyCode::Enter);
                        type_text(app, "40");
                        press(app, KeyCode::Enter)
                    }
                };
            }
        }
        Screen::Attach => {
            press(app, KeyCode::Enter);
        }
        Screen::Choose => {
            ch(app, '1');
        }
        Screen::Calibrate => {
            if holding(app) {
                wait_out_hold(app);
                return;
            }
            tick(app, 0.25);
            if listed(app, KeyCode::Char('c')) {
                ch(app, 'c');
                wait_out_hold(app);
            } else {
                press(app, KeyCode::Enter);
            }
        }
        Screen::Practice => {
            tick(app, 1.0);
            press(app, KeyCode::Enter);
        }
        Screen::Trial => {
            if listed(app, KeyCode::Char('d')) {
                ch(app, 'd');
            } else if listed(app, KeyCode::Enter) {
                press(app, KeyCode::Enter);
            } else {
                tick(app, 0.5);
            }
        }
        Screen::Over => {}
    }
}

/// Plain moves until the current step is `id`.
pub fn walk_to(app: &mut App<EngineBackend>, id: &str) {
    let mut guard = 0;
    while step_id(app) != id || app.modal.is_some() {
        guard += 1;
        assert!(guard < 1000, "never reached {id}; at {}", step_id(app));
        assert!(
            app.snap.view.outcome.is_none(),
            "passed the end looking for {id}"
        );
        advance_one(app);
    }
}
