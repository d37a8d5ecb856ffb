//! The setup form's refusal reasons are shown whole, on one logical line
//! (issue 21, item 10): a 300-character participant label's reason is
//! wrapped, never cut, at 80 and at 40 columns; a protocol file that does
//! not parse is named with its line and column, in one line, its cause once.
//! Drawn on a ratatui TestBackend with the real form.

mod support;

use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent};
use ratatui::Terminal;
use smg::tui::setup::SetupForm;
use smg::tui::style::Theme;
use support::tui::buffer_text;

fn enter(form: &mut SetupForm) {
    let (_, done) = form.event(KeyEvent::from(KeyCode::Enter));
    assert!(done.is_none(), "the form was accepted");
}

/// The screen's rows, trimmed, as one line of words.
fn screen_words(form: &SetupForm, w: u16, h: u16) -> (String, String) {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| form.draw(f, Theme { color: false })).unwrap();
    let screen = buffer_text(t.backend().buffer());
    let words = screen.split_whitespace().collect::<Vec<_>>().join(" ");
    (screen, words)
}

fn words(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[test]
fn a_long_labels_reason_is_wrapped_whole_never_cut() {
    let long = "P".repeat(300);
    let mut form = SetupForm::new(&long, "protocols/quick.toml", "synthetic");
    form.values[1] = "uninjured".into();
    form.values[2] = "AB".into();
    enter(&mut form);
    let why = form.error.clone().expect("the label is refused");
    assert!(why.starts_with("participant label: label \""), "{why}");
    assert!(why.contains("is 300 characters long"), "{why}");
    assert!(
        why.ends_with("ASCII letters and digits (A-Z, a-z, 0-9)"),
        "{why}"
    );
    assert!(!why.contains('\n'), "{why:?}");
    for (w, h) in [(80, 24), (40, 24)] {
        let (screen, shown) = screen_words(&form, w, h);
        assert!(
            shown.contains(&words(&why)),
            "at {w}x{h} the reason is not shown whole:\n{why}\n{screen}"
        );
        // The key bar stays at the bottom, whole: it wraps at 40 columns
        // (issue 15 item 7), so its last key ends the screen.
        let last = screen.lines().last().unwrap_or_default();
        assert!(last.contains("Esc leave"), "{w}x{h}:\n{screen}");
        let bar: Vec<&str> = screen.lines().rev().take(3).collect();
        assert!(bar.concat().contains("Bksp delete"), "{w}x{h}:\n{screen}");
    }
}

#[test]
fn a_protocol_that_does_not_parse_is_one_line_naming_file_line_and_column() {
    let dir = support::TempDir::new("setup-msg");
    let bad = dir.path().join("broken.toml");
    std::fs::write(&bad, "[protocol]\nid = \"x\"\ntitle = \n").unwrap();
    let mut form = SetupForm::new("P01", bad.to_str().unwrap(), "synthetic");
    form.values[1] = "uninjured".into();
    form.values[2] = "AB".into();
    enter(&mut form);
    let why = form.error.clone().expect("the protocol is refused");
    assert!(
        why.starts_with(&format!("{}:3:", bad.display())),
        "not FILE:LINE:COLUMN: {why}"
    );
    assert!(!why.contains('\n'), "{why:?}");
    // Its cause once: no part of the message repeated after a ": ".
    let parts: Vec<&str> = why.split(": ").collect();
    for (i, p) in parts.iter().enumerate() {
        assert!(
            p.len() < 8 || !parts[i + 1..].contains(p),
            "{p:?} repeated in {why}"
        );
    }
    let (screen, shown) = screen_words(&form, 80, 24);
    assert!(shown.contains(&words(&why)), "{why}\n{screen}");

    // A protocol file that is not there: the path and the OS's reason, once.
    let gone = dir.path().join("gone.toml");
    form.values[3] = gone.display().to_string();
    enter(&mut form);
    let why = form.error.clone().unwrap();
    assert_eq!(
        why,
        format!(
            "{}: cannot read protocol: No such file or directory (os error 2)",
            gone.display()
        )
    );
}
