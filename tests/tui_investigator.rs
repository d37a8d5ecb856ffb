//! Issue #15's investigator's-terminal items 6, 8, 9, 11, 12, 15, 16 and
//! the demo's item 20, on the real app over the in-process engine backend
//! (simulated participant and clock) drawn on a `TestBackend`: the setup
//! form's picked cohort and full errors, the intake's range and refusal at
//! the field, titles without internal ids, the practice/pause/note/quit/
//! skip texts, the live trace, the 120x40 layout, NO_COLOR point marks,
//! the session's results at the end, and a newer result replacing an older
//! one. Each assertion fails on the UI as it was before these items.

mod support;

use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent};
use ratatui::style::Modifier;
use ratatui::Terminal;
use smg::tui::app::{App, Modal};
use smg::tui::backend::EngineBackend;
use smg::tui::component::EventState;
use smg::tui::setup::SetupForm;
use smg::tui::style::Theme;
use support::tui::*;

fn at(id: &str) -> App<EngineBackend> {
    let p = protocol("quick.toml");
    let mut a = app(&p);
    walk_to(&mut a, id);
    a
}

fn key(c: KeyCode) -> KeyEvent {
    KeyEvent::from(c)
}

/// The screen without spaces or box lines: a message wrapped mid-word
/// reads as one.
fn squeezed(s: &str) -> String {
    s.chars()
        .filter(|c| !c.is_whitespace() && *c != '│')
        .collect()
}

/// The text of the `┌ confirm` box on screen, its lines joined.
fn confirm_box(s: &str) -> String {
    let lines: Vec<Vec<char>> = s.lines().map(|l| l.chars().collect()).collect();
    let Some((row, col)) = lines.iter().enumerate().find_map(|(i, l)| {
        let t: String = l.iter().collect();
        t.find("┌ confirm").map(|b| (i, t[..b].chars().count()))
    }) else {
        return String::new();
    };
    let mut out = Vec::new();
    for l in &lines[row + 1..] {
        if l.get(col) != Some(&'│') {
            break;
        }
        let inner: String = l[col + 1..].iter().take_while(|c| **c != '│').collect();
        out.push(inner.trim().to_string());
    }
    out.join(" ").trim().to_string()
}

fn setup_text(form: &SetupForm, w: u16, h: u16) -> String {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| form.draw(f, Theme { color: true })).unwrap();
    buffer_text(t.backend().buffer())
}

/// Item 6: the cohort is picked from the protocol's choices, not typed;
/// required fields are marked.
#[test]
fn the_setup_cohort_is_picked_and_required_fields_are_marked() {
    let mut form = SetupForm::new("P01", "protocols/quick.toml", "synthetic");
    // The focus is on the cohort: letters are not taken there.
    let (state, _) = form.event(key(KeyCode::Char('u')));
    assert_eq!(state, EventState::NotConsumed);
    assert_eq!(form.values[1], "");
    let s = setup_text(&form, 80, 24);
    assert!(s.contains("cohort *"), "{s}");
    assert!(s.contains("participant label *"), "{s}");
    assert!(s.contains("1 Spinal cord injury survivor"), "{s}");
    assert!(s.contains("2 Uninjured"), "{s}");
    assert!(s.contains("1-2 pick cohort"), "{s}");
    // 2 picks the second choice and moves on; ← / → change it.
    form.event(key(KeyCode::Char('2')));
    assert_eq!(form.values[1], "uninjured");
    form.event(key(KeyCode::Up));
    form.event(key(KeyCode::Right));
    assert_eq!(form.values[1], "sci");
    let s = setup_text(&form, 80, 24);
    assert!(s.contains("1 Spinal cord injury survivor ✓"), "{s}");
    insta::assert_snapshot!("setup_cohort_picked_80x24", s);
}

/// Item 6: a refusal is never cut off, however long.
#[test]
fn a_long_setup_refusal_is_shown_in_full() {
    let long = format!(
        "protocols/{}/missing.toml",
        "a-very-long-folder-name".repeat(6)
    );
    let mut form = SetupForm::new("P01", &long, "synthetic");
    form.values[2] = "AB".into();
    form.event(key(KeyCode::Enter));
    let e = form.error.clone().expect("a missing protocol is refused");
    assert!(e.chars().count() > 160, "{e}");
    let s = setup_text(&form, 80, 24);
    // Under the form: the message area holds all of it.
    let below = s.split_once("└").map_or("", |(_, b)| b);
    assert!(
        squeezed(below).contains(&squeezed(&e)),
        "the whole refusal {e:?} on screen:\n{s}"
    );
}

/// Item 6: at intake a number's digits are taken as typed, the allowed
/// range is shown, and a value outside it is refused at the field.
#[test]
fn intake_takes_digits_as_typed_and_refuses_at_the_field() {
    let mut a = at("intake");
    // The cohort comes from setup; the focus moves to the age.
    press(&mut a, KeyCode::Down);
    let s = render(&a, 80, 24);
    assert!(s.contains("type a number, 18 to 110"), "{s}");
    assert!(s.contains("(required)"), "{s}");
    ch(&mut a, '1');
    ch(&mut a, '2');
    let s = render(&a, 80, 24);
    assert!(s.contains("12▏"), "digits typed at once:\n{s}");
    assert!(s.contains("allowed: 18 to 110"), "{s}");
    press(&mut a, KeyCode::Enter);
    let s = render(&a, 80, 24);
    assert!(
        s.contains("refused: age: 12 is outside 18..=110"),
        "refused at the field:\n{s}"
    );
    insta::assert_snapshot!("intake_refused_at_the_field_80x24", s);
    let Screen::Form(f) = &a.screen else {
        panic!("still the form")
    };
    assert!(!f.draft.contains_key("age"), "a refused value is not kept");
    press(&mut a, KeyCode::Backspace);
    press(&mut a, KeyCode::Backspace);
    type_text(&mut a, "34");
    press(&mut a, KeyCode::Enter);
    let Screen::Form(f) = &a.screen else {
        panic!("still the form")
    };
    assert_eq!(f.draft.get("age").map(String::as_str), Some("34"));
    assert!(f.field_error.is_none());
}

use smg::tui::screens::Screen;

/// Item 8: titles name placement, motion, trial n of N and run, never a
/// plan step id.
#[test]
fn titles_show_placement_motion_trial_and_run_not_ids() {
    let mut a = at("one_dof.BIC.prescribed.trial1.calibrate");
    let s = render(&a, 80, 24);
    assert!(
        s.contains("┌ Calibrate · BIC prescribed · trial 1 of 1 "),
        "{s}"
    );
    walk_to(&mut a, "one_dof.BIC.prescribed.trial1.trial");
    press(&mut a, KeyCode::Enter);
    tick(&mut a, 5.0);
    let s = render(&a, 80, 24);
    assert!(
        s.contains("┌ Trial · BIC prescribed · trial 1 of 1 · run 1 "),
        "{s}"
    );
    assert!(!s.contains("one_dof."), "no internal ids:\n{s}");
    tick(&mut a, 9.0);
    let s = render(&a, 80, 24);
    assert!(
        s.contains("BIC prescribed · trial 1 of 1 · run 1 — complete"),
        "{s}"
    );
    walk_to(&mut a, "two_dof.task.workspace");
    let s = render(&a, 120, 40);
    assert!(s.contains("┌ 2-DOF task · 2-DOF workspace at "), "{s}");
    assert!(s.contains("task 1 of 2"), "{s}");
    assert!(!s.contains("two_dof."), "{s}");
}

/// Item 9: practice counts against its limit and warns before it ends.
#[test]
fn practice_shows_its_limit_and_warns_before_it_ends() {
    let mut a = at("one_dof.BIC.prescribed.trial1.practice");
    tick(&mut a, 1.0);
    let s = render(&a, 80, 24);
    assert!(s.contains("practising: 1 of 5 s"), "{s}");
    assert!(!s.contains("ends by itself"), "{s}");
    tick(&mut a, 3.0);
    let s = render(&a, 80, 24);
    assert!(
        s.contains("practising: 4 of 5 s; ends by itself in 1 s"),
        "{s}"
    );
}

/// Item 9: pause says how long it has lasted; a note is confirmed; the
/// quit dialog names the real folder.
#[test]
fn pause_note_and_quit_say_what_happened() {
    let mut a = at("one_dof.BIC.attach");
    ch(&mut a, 'p');
    tick(&mut a, 42.0);
    let s = render(&a, 80, 24);
    assert!(s.contains("paused for 42 s"), "{s}");
    ch(&mut a, 'p');
    ch(&mut a, 'n');
    type_text(&mut a, "participant coughed");
    press(&mut a, KeyCode::Enter);
    let s = render(&a, 80, 24);
    assert!(
        s.contains("note saved to events.csv at") && s.contains("participant coughed"),
        "{s}"
    );
    ch(&mut a, 'q');
    a.snap.session_dir = Some("sessions/sub-P01/ses-01".into());
    let s = render(&a, 80, 24);
    assert!(
        confirm_box(&s).ends_with("continue later with smg run --resume sessions/sub-P01/ses-01"),
        "{s}"
    );
    assert!(!s.contains("--resume DIR"), "{s}");
}

/// Item 9: a skip at calibration says, before it is confirmed, that it also
/// skips that combination's practice and trial.
#[test]
fn a_skip_at_calibration_says_what_else_it_skips() {
    let mut a = at("one_dof.BIC.prescribed.trial1.calibrate");
    ch(&mut a, 's');
    type_text(&mut a, "no signal");
    press(&mut a, KeyCode::Enter);
    let s = render(&a, 80, 24);
    assert_eq!(
        confirm_box(&s),
        "Skip this calibration, and also the practice and trial 1 of BIC prescribed that \
         follow (no signal)?",
        "{s}"
    );
    insta::assert_snapshot!("skip_at_calibration_80x24", s);
    assert_eq!(step_id(&a), "one_dof.BIC.prescribed.trial1.calibrate");
    ch(&mut a, 'y');
    assert!(
        !step_id(&a).starts_with("one_dof.BIC.prescribed.trial1"),
        "calibration, practice and trial skipped; at {}",
        step_id(&a)
    );
}

/// Braille cells (the charts' dots) in the screen's lines `rows`.
fn braille_in(s: &str, rows: std::ops::Range<usize>) -> usize {
    s.lines()
        .skip(rows.start)
        .take(rows.len())
        .flat_map(|l| l.chars())
        .filter(|c| ('\u{2801}'..='\u{28FF}').contains(c))
        .count()
}

/// Items 11 and 12: the live trace beside the countdown at 80x24; at
/// 120x40 a wider mini screen and the trace under the overview.
#[test]
fn a_running_trial_shows_a_live_trace() {
    let mut a = at("one_dof.BIC.prescribed.trial1.trial");
    press(&mut a, KeyCode::Enter);
    tick(&mut a, 3.0 + 6.0);
    let s = render(&a, 80, 24);
    assert!(s.contains("last 8 s: target line, cursor dots"), "{s}");
    assert!(braille_in(&s, 0..24) > 10, "target and cursor drawn:\n{s}");
    assert!(s.contains("left"), "the countdown stays:\n{s}");
    insta::assert_snapshot!("trial_trace_80x24", s);
    let s = render(&a, 120, 40);
    assert!(s.contains("last 8 s: target line, cursor dots"), "{s}");
    assert!(braille_in(&s, 0..40) > 20, "{s}");
    // The mini screen: at least 30 columns (it was 19).
    let top = s.lines().find(|l| l.contains("┌ screen ")).unwrap();
    let start = top.find("┌ screen ").unwrap();
    let width = top[start..].chars().take_while(|c| *c != '┐').count();
    assert!(width >= 30, "mini screen {width} columns:\n{s}");
    insta::assert_snapshot!("trial_trace_120x40", s);
}

/// Item 12: at 120x40 the calibration preview uses the main column.
#[test]
fn the_preview_is_larger_at_120_columns() {
    let mut a = at("one_dof.BIC.prescribed.trial1.calibrate");
    tick(&mut a, 0.25);
    let width = |w: u16, h: u16| {
        let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
        t.draw(|f| a.draw(f)).unwrap();
        let buf = t.backend().buffer();
        (0..h)
            .map(|y| (0..w).filter(|&x| buf[(x, y)].symbol() == "▀").count())
            .max()
            .unwrap()
    };
    let (small, large) = (width(80, 24), width(120, 40));
    assert!(small >= 20, "80x24 keeps a usable preview: {small}");
    assert!(large >= 56, "120x40 preview {large} columns wide");
    let s = render(&a, 120, 40);
    assert!(s.contains("points tracked: 12 of 12"), "{s}");
    assert!(s.contains("Placements"), "{s}");
}

/// Item 15: without colour the point letters are reversed, bold cells.
#[test]
fn no_color_marks_the_point_letters() {
    let p = protocol("quick.toml");
    let mut a = app_with(&p, false);
    walk_to(&mut a, "one_dof.BIC.prescribed.trial1.calibrate");
    tick(&mut a, 0.25);
    capture(&mut a);
    tick(&mut a, 0.25);
    let mut t = Terminal::new(TestBackend::new(80, 24)).unwrap();
    t.draw(|f| a.draw(f)).unwrap();
    let buf = t.backend().buffer();
    let points: Vec<_> = buf
        .content()
        .iter()
        .filter(|c| matches!(c.symbol(), "n" | "@"))
        .filter(|c| c.modifier.contains(Modifier::REVERSED | Modifier::BOLD))
        .collect();
    assert!(points.len() >= 12, "{} marked point cells", points.len());
    // The texture's characters stay plain.
    assert!(buf
        .content()
        .iter()
        .filter(|c| matches!(c.symbol(), "#" | "%" | "*"))
        .all(|c| !c.modifier.contains(Modifier::REVERSED)));
}

/// Item 16: the end screen shows the session's results.
#[test]
fn the_end_shows_the_sessions_results() {
    let p = protocol("quick.toml");
    let mut a = app(&p);
    walk_to(&mut a, "one_dof.EXT.attach");
    ch(&mut a, 's');
    type_text(&mut a, "participant tired");
    press(&mut a, KeyCode::Enter);
    ch(&mut a, 'y');
    while a.snap.view.outcome.is_none() {
        advance_one(&mut a);
    }
    if a.modal.is_some() {
        press(&mut a, KeyCode::Enter);
    }
    let s = render(&a, 80, 24);
    assert!(s.contains("results · error in % of the screen"), "{s}");
    let bic = s
        .lines()
        .find(|l| l.contains("BIC prescribed"))
        .unwrap_or_else(|| panic!("{s}"));
    assert!(bic.contains("1 complete") && bic.contains('%'), "{bic}");
    let ext = s
        .lines()
        .find(|l| l.contains("EXT prescribed"))
        .unwrap_or_else(|| panic!("{s}"));
    assert!(
        ext.contains("skipped") && ext.contains("participant tired"),
        "{ext}"
    );
    insta::assert_snapshot!("over_results_80x24", s);
}

/// Item 20: a newer result replaces an older one still shown (the demo's
/// investigator does not press keys), so no result chart is empty.
#[test]
fn a_newer_result_replaces_an_older_one() {
    let mut a = at("one_dof.BIC.prescribed.trial1.trial");
    press(&mut a, KeyCode::Enter);
    tick(&mut a, 3.0 + 11.0);
    assert_eq!(a.modal, Some(Modal::Result(0)));
    walk_to(&mut a, "one_dof.EXT.prescribed.trial1.trial");
    press(&mut a, KeyCode::Enter);
    // The first result is still up when the second trial ends.
    a.modal = Some(Modal::Result(0));
    tick(&mut a, 3.0 + 11.0);
    assert_eq!(a.modal, Some(Modal::Result(1)));
    let s = render(&a, 80, 24);
    assert!(s.contains("EXT prescribed · trial 1 of 1 · run 1"), "{s}");
    assert!(braille_in(&s, 0..24) > 20, "a chart with its trace:\n{s}");
}

/// Item 20: a simulated session's header says so, and its quit dialog
/// names `smg demo --resume`.
#[test]
fn a_simulated_session_says_so() {
    let mut a = at("consent");
    a.simulated = true;
    let s = render(&a, 80, 24);
    assert!(
        s.lines().next().unwrap().contains("smg demo · SIMULATED"),
        "{s}"
    );
    ch(&mut a, 'q');
    a.snap.session_dir = Some("sessions/sub-SIM01/ses-01".into());
    let s = render(&a, 80, 24);
    assert!(
        confirm_box(&s).ends_with("smg demo --resume sessions/sub-SIM01/ses-01"),
        "{s}"
    );
}
