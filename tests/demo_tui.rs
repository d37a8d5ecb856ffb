//! `smg demo` with a terminal: the real binary in a tmux pane, with
//! `DISPLAY` naming a private Xvfb. The investigator's terminal UI comes up
//! and shows the session going by without a keypress, the participant's
//! display starts on the X display and shows the demo's cursor, the UI
//! closes by itself when the session is over and prints the summary, and
//! the session folder is complete, with each trial's frame-to-screen
//! latency in `trials.csv`. Without an X display (`--display` naming one
//! with no server) the demo still runs in the UI, says it is simulated,
//! and says the display was not started.
//!
//! Skipped, loudly, when tmux or Xvfb is not installed.

mod support;

use support::store::TempRoot;

use support::tui_tmux::Tmux;

use std::path::{Path, PathBuf};
use std::time::Duration;

use support::display::{Shot, Xvfb, SMG};

/// The display's cursor colour (docs/display.md).
const YELLOW: [u8; 3] = [0, 230, 255];

fn tmux_available(test: &str) -> bool {
    let ok = support::tui_tmux::tmux_available();
    if !ok {
        support::skip(test, "tmux is not installed (apt-get install tmux)");
    }
    ok
}

/// Some pixel of the screen (sampled every 4 px) is the cursor's yellow.
fn cursor_on_screen(s: &Shot) -> Result<(), String> {
    for y in (0..s.height).step_by(4) {
        for x in (0..s.width).step_by(4) {
            if s.at(x as f64, y as f64) == YELLOW {
                return Ok(());
            }
        }
    }
    Err("no cursor-yellow pixel on screen".into())
}

fn temp_root(tag: &str) -> TempRoot {
    TempRoot::unmade(&format!("demo-tui-{tag}"))
}

/// The only session folder under `root`.
fn session_dir(root: &Path) -> PathBuf {
    root.join("sub-SIM01").join("ses-01")
}

fn trials(root: &Path) -> Vec<std::collections::BTreeMap<String, String>> {
    smg::sim::read_table(&session_dir(root).join("trials.csv")).unwrap()
}

#[test]
fn the_demo_runs_in_the_terminal_ui_with_the_participants_display() {
    let test = "the_demo_runs_in_the_terminal_ui_with_the_participants_display";
    if !tmux_available(test) {
        return;
    }
    let Some(x) = Xvfb::start(test, 1280, 720) else {
        return;
    };
    let root = temp_root("x");
    let mut t = Tmux::new("x");
    t.start_sized(
        "demo",
        &format!(
            "DISPLAY={} {SMG} demo --protocol protocols/quick.toml --skill skilled --speed 3 --sessions {}",
            x.display,
            root.display()
        ),
        110,
        32,
    );
    // The investigator's UI, live, with the display connected.
    t.wait_up_to(Duration::from_secs(60), "the terminal UI", |s| {
        s.contains("sub-SIM01") && s.contains("points")
    });
    t.wait_up_to(
        Duration::from_secs(60),
        "the display connected in the status line",
        // In full, or abbreviated when the status line is short of room.
        |s| s.contains("display ok") || s.contains("disp ok"),
    );
    // The participant's screen shows the demo's cursor (practice or a
    // trial).
    x.wait_for(
        "the demo's cursor",
        Duration::from_secs(90),
        cursor_on_screen,
    );
    // No key is pressed: the UI closes by itself and prints the summary.
    let end = t.wait_up_to(Duration::from_secs(180), "the demo's end", |s| {
        s.contains("SMG-EXITED")
    });
    assert!(end.contains("SMG-EXITED 0"), "{end}");
    assert!(
        end.contains("terminal UI, participant's display on DISPLAY="),
        "{end}"
    );
    assert!(end.contains("session folder:"), "{end}");
    let rows = trials(&root);
    assert_eq!(rows.len(), 4, "{rows:#?}");
    for r in &rows {
        assert_eq!(r["status"], "complete", "{r:?}");
        assert!(
            r["latency_median_ms"].parse::<f64>().is_ok()
                && r["latency_p99_ms"].parse::<f64>().is_ok(),
            "a trial shown on the display has its latency: {r:?}"
        );
    }
    let m = std::fs::read_to_string(session_dir(&root).join("session.json")).unwrap();
    assert!(m.contains("\"completed\""), "{m}");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn without_an_x_display_the_demo_runs_in_the_ui_and_says_why() {
    let test = "without_an_x_display_the_demo_runs_in_the_ui_and_says_why";
    if !tmux_available(test) {
        return;
    }
    let root = temp_root("nox");
    let mut t = Tmux::new("nox");
    t.start_sized(
        "demo",
        &format!(
            "DISPLAY=:986 {SMG} demo --display :987 --protocol protocols/quick.toml --skill skilled --sessions {}",
            root.display()
        ),
        110,
        32,
    );
    // `--display` as in `smg run` (issue #15 item 20): it names the X
    // display over $DISPLAY; the header says the session is simulated.
    let live = t.wait_up_to(Duration::from_secs(60), "the terminal UI", |s| {
        s.contains("sub-SIM01") && s.contains("points")
    });
    assert!(
        live.lines()
            .any(|l| l.contains("smg demo · SIMULATED · sub-SIM01")),
        "{live}"
    );
    let end = t.wait_up_to(Duration::from_secs(180), "the demo's end", |s| {
        s.contains("SMG-EXITED")
    });
    assert!(end.contains("SMG-EXITED 0"), "{end}");
    assert!(
        end.contains(
            "terminal UI, no participant's display: not started: no X server at DISPLAY=:987"
        ),
        "{end}"
    );
    let rows = trials(&root);
    assert_eq!(rows.len(), 4, "{rows:#?}");
    for r in &rows {
        assert_eq!(r["latency_median_ms"], "", "{r:?}");
    }
    let _ = std::fs::remove_dir_all(&root);
}
