//! `smg run`'s setup screen checks a live source before the session folder
//! is made (issue #23): against a real sender, pyigtl's OpenIGTLink server
//! (tests/peers/igtl_server.py), and against a port nobody listens on.
//!
//! - In tmux, the real binary: the figures of `smg source check` and the
//!   verdict are on screen while no session folder exists; an `ok` source
//!   starts the session (which connects again and records the check as a
//!   `source_check` event); a dead port is `failed`, sends the investigator
//!   back to the form with the reason, and leaving then makes no folder.
//! - On a ratatui TestBackend, the setup screen itself: a sender at 20 Hz
//!   for a 30 Hz protocol is `degraded`, drawn with its rate, and may still
//!   be started.
//!
//! The tmux tests skip, loudly, only when tmux is not installed.

mod support;

use std::path::{Path, PathBuf};

use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent};
use ratatui::Terminal;
use smg::tui::setup::{SetupForm, SetupScreen};
use smg::tui::style::Theme;
use support::pyigtl::Peer;
use support::tui_tmux::*;

/// 30 distinct 64x48 frames for the peer to cycle through.
fn frames_file(dir: &Path) -> PathBuf {
    let p = dir.join("frames.raw");
    let px: Vec<u8> = (0..30 * 64 * 48).map(|i| (i * 7 % 251) as u8).collect();
    std::fs::write(&p, px).unwrap();
    p
}

/// A streaming peer at `rate` frames/s that takes the next client when one
/// leaves (the check's connection, then the session's).
fn peer(dir: &Path, rate: &str) -> Peer {
    Peer::start(
        &frames_file(dir),
        64,
        48,
        &[
            "--pace",
            "--rate",
            rate,
            "--count",
            "1000000",
            "--stamp-wall",
            "--serve-again",
        ],
    )
}

/// Starts `smg run` on `source` in tmux and fills the form (cohort and
/// initials); returns once Enter was pressed on the valid form.
fn run_and_fill(t: &mut Tmux, root: &Path, source: &str) {
    t.start(
        "run",
        &format!(
            "{BIN} run --protocol protocols/quick.toml --participant T1 --no-display \
             --sessions {} --source {source} --check-seconds 2",
            root.display()
        ),
    );
    t.wait_for("start session");
    // The focus is on the cohort (the participant was given); it is
    // picked: 1 is the first choice, and the focus moves on.
    t.text("1");
    t.text("AB");
    t.key("Enter");
}

/// The number after `key: ` on its line of the check's report.
fn figure(screen: &str, key: &str) -> String {
    screen
        .lines()
        .find_map(|l| {
            let i = l.find(&format!("{key}: "))?;
            Some(
                l[i + key.len() + 2..]
                    .trim_end_matches('│')
                    .trim()
                    .to_string(),
            )
        })
        .unwrap_or_else(|| panic!("no {key:?} on the screen:\n{screen}"))
}

#[test]
fn setup_checks_a_pyigtl_sender_shows_its_figures_then_starts_the_session() {
    let test = "setup_checks_a_pyigtl_sender";
    if !tmux_available() {
        support::skip(test, "tmux is not installed (apt-get install tmux)");
        return;
    }
    let tmp = support::TempDir::new("setup-check-ok");
    let root = tmp.path().join("sessions");
    let peer = peer(tmp.path(), "30");
    let mut t = Tmux::new("chk");
    run_and_fill(&mut t, &root, &format!("igtl://127.0.0.1:{}", peer.port));

    let s = t.wait_for("source=ok");
    // The check's figures, while no session folder exists.
    assert!(!root.exists(), "a folder before the session starts:\n{s}");
    assert!(s.contains("source check"), "{s}");
    let rate: f64 = figure(&s, "rate")
        .split(' ')
        .next()
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("rate on:\n{s}"));
    assert!((rate - 30.0).abs() <= 0.6, "rate {rate} Hz:\n{s}");
    assert_eq!(figure(&s, "frame"), "64x48 uint8", "{s}");
    assert_eq!(figure(&s, "device"), "Image_Reference", "{s}");
    assert_eq!(figure(&s, "rejected"), "0", "{s}");
    assert!(figure(&s, "gaps").starts_with("0 "), "{s}");
    let frames: u64 = figure(&s, "frames")
        .split(' ')
        .next()
        .and_then(|v| v.parse().ok())
        .unwrap();
    assert!((50..=70).contains(&frames), "2 s at 30 Hz: {frames}\n{s}");
    assert!(s.contains("Enter start session"), "{s}");

    // Enter: the session starts, on a connection of its own.
    t.key("Enter");
    let s = t.wait("the consent step", |s| {
        step_on_screen(s).is_some_and(|(k, _)| k == "consent")
    });
    t.key("q");
    t.wait_for("Quit now?");
    t.key("y");
    let s2 = t.wait_for("SMG-EXITED");
    assert!(s2.contains("SMG-EXITED 0"), "{s}\n{s2}");

    let dir = root.join("sub-T1").join("ses-01");
    let manifest = std::fs::read_to_string(dir.join("session.json")).unwrap();
    assert!(
        manifest.contains(&format!("\"igtl://127.0.0.1:{}\"", peer.port)),
        "{manifest}"
    );
    let events = std::fs::read_to_string(dir.join("events.csv")).unwrap();
    let check = events
        .lines()
        .find(|l| l.contains(",source_check,"))
        .unwrap_or_else(|| panic!("no source_check event:\n{events}"));
    assert!(
        check.contains(r#"source=ok reason="""#) && check.contains(&format!("frames={frames} ")),
        "{check}"
    );
    // The session itself received frames from the same sender.
    assert!(
        events.lines().any(|l| l.contains(",frame_stats,")),
        "{events}"
    );
}

#[test]
fn setup_check_of_a_dead_port_fails_goes_back_to_the_form_and_makes_no_folder() {
    let test = "setup_check_of_a_dead_port";
    if !tmux_available() {
        support::skip(test, "tmux is not installed (apt-get install tmux)");
        return;
    }
    let tmp = support::TempDir::new("setup-check-dead");
    let root = tmp.path().join("sessions");
    // A port that was free a moment ago: nothing listens there.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let uri = format!("igtl://127.0.0.1:{port}");
    let mut t = Tmux::new("dead");
    run_and_fill(&mut t, &root, &uri);

    let s = t.wait_for("source=failed");
    assert!(
        s.contains(&format!(
            r#"source=failed reason="no frame received: {uri}: cannot connect"#
        )),
        "{s}"
    );
    assert_eq!(figure(&s, "frames"), "0 in 0.00 s", "{s}");
    assert!(s.contains("Enter back to the form"), "{s}");
    assert!(!s.contains("start session"), "{s}");
    assert!(!root.exists(), "{s}");

    // Back to the form, which names the source and why.
    t.key("Enter");
    let s = t.wait_for("fix the source");
    assert!(
        s.contains(&format!("source {uri}: failed: no frame received")),
        "{s}"
    );
    assert!(s.contains("start session") && s.contains("▶ source"), "{s}");
    // Leaving: nothing was made.
    t.key("Escape");
    let s = t.wait_for("SMG-EXITED");
    assert!(s.contains("SMG-EXITED 0"), "{s}");
    assert!(!root.exists(), "a folder for a source that failed:\n{s}");
}

#[test]
fn setup_screen_degrades_a_20_hz_sender_for_a_30_hz_protocol_and_may_start() {
    let tmp = support::TempDir::new("setup-check-slow");
    let peer = peer(tmp.path(), "20");
    let source = format!("igtl://127.0.0.1:{}", peer.port);
    let mut form = SetupForm::new("P01", "protocols/quick.toml", &source);
    form.values[1] = "uninjured".into();
    form.values[2] = "AB".into();
    let mut screen = SetupScreen::new(form, None, 2.0);
    let (_, done) = screen.event(KeyEvent::from(KeyCode::Enter));
    assert!(done.is_none(), "a live source is checked first");
    assert!(screen.busy());
    let start = std::time::Instant::now();
    while screen.busy() {
        assert!(start.elapsed().as_secs() < 20, "the check never ends");
        std::thread::sleep(std::time::Duration::from_millis(20));
        screen.tick();
    }
    let mut term = Terminal::new(TestBackend::new(100, 30)).unwrap();
    term.draw(|f| screen.draw(f, Theme { color: false }))
        .unwrap();
    let s = support::tui::buffer_text(term.backend().buffer());
    assert!(
        s.contains("source=degraded reason=\"")
            && s.contains(" Hz delivered, below the protocol's 30 Hz"),
        "{s}"
    );
    let rate: f64 = figure(&s, "rate")
        .split(' ')
        .next()
        .and_then(|v| v.parse().ok())
        .unwrap();
    assert!((rate - 20.0).abs() <= 0.4, "rate {rate}:\n{s}");
    assert!(s.contains("Enter start session anyway"), "{s}");
    // r checks again; Esc while it runs is back to the form, no error.
    screen.event(KeyEvent::from(KeyCode::Char('r')));
    assert!(screen.busy());
    screen.event(KeyEvent::from(KeyCode::Esc));
    assert!(screen.check.is_none() && screen.form.error.is_none());
    // Enter on the form checks again; this time it is started.
    screen.event(KeyEvent::from(KeyCode::Enter));
    while screen.busy() {
        assert!(start.elapsed().as_secs() < 30, "the check never ends");
        std::thread::sleep(std::time::Duration::from_millis(20));
        screen.tick();
    }
    let (_, done) = screen.event(KeyEvent::from(KeyCode::Enter));
    let done = done.unwrap().unwrap();
    assert_eq!(done.values.source, source);
    let check = done.check.unwrap();
    assert_eq!(check.verdict.word(), "degraded");
    assert_eq!(check.figures.size, Some((64, 48)));
}
