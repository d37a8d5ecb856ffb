//! `smg run` in tmux, as a new user would run it: the real binary in a
//! 100x30 pane, keys sent with `send-keys`, the screen read back with
//! `capture-pane -p`, and every step taken by what the screen says (the
//! setup form's messages, the help bar, the form's hints). The session is
//! recorded: after the setup form, consent, the intake form and the first
//! survey, the first calibration is reached, a pose is captured, and the
//! investigator quits half-way (q, confirmed). The session folder must hold
//! the manifest (in progress, at that calibration step) and the rows of
//! what was done; `smg run --resume DIR` must then show that same step.
//!
//! Skipped, loudly, only when tmux is not installed.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_smg");
const TIMEOUT: Duration = Duration::from_secs(20);

/// A private tmux server; killed on drop, failure included.
struct Tmux {
    socket: String,
    session: String,
    /// The server's socket file, removed on drop.
    socket_path: Option<PathBuf>,
}

impl Tmux {
    fn cmd(&self, args: &[&str]) -> std::process::Output {
        Command::new("tmux")
            .arg("-L")
            .arg(&self.socket)
            .args(args)
            .output()
            .expect("run tmux")
    }

    /// Starts `shell` in a new detached 100x30 session named `name`, in the
    /// repository's folder. The pane stays after the command ends, with its
    /// exit status printed.
    fn start(&mut self, name: &str, shell: &str) {
        let line = format!("{shell}; echo SMG-EXITED $?; sleep 600");
        let out = self.cmd(&[
            "new-session",
            "-d",
            "-s",
            name,
            "-x",
            "100",
            "-y",
            "30",
            "-c",
            env!("CARGO_MANIFEST_DIR"),
            &line,
        ]);
        assert!(
            out.status.success(),
            "tmux new-session: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        self.session = name.to_string();
        if self.socket_path.is_none() {
            let out = self.cmd(&["display-message", "-p", "-t", name, "#{socket_path}"]);
            let p = String::from_utf8_lossy(&out.stdout).trim().to_string();
            self.socket_path = (!p.is_empty()).then(|| PathBuf::from(p));
        }
    }

    fn screen(&self) -> String {
        let out = self.cmd(&["capture-pane", "-p", "-t", &self.session]);
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// Sends one key (a tmux key name or a single character).
    fn key(&self, k: &str) {
        let out = self.cmd(&["send-keys", "-t", &self.session, k]);
        assert!(out.status.success(), "send-keys {k}");
        // Keep keys apart: tmux would read Escape then a key as Alt-key.
        std::thread::sleep(Duration::from_millis(60));
    }

    fn text(&self, s: &str) {
        let out = self.cmd(&["send-keys", "-t", &self.session, "-l", s]);
        assert!(out.status.success(), "send-keys -l {s}");
        std::thread::sleep(Duration::from_millis(60));
    }

    /// Polls the screen until `pred` holds; panics with the screen after
    /// [`TIMEOUT`].
    fn wait(&self, what: &str, pred: impl Fn(&str) -> bool) -> String {
        let start = Instant::now();
        loop {
            let s = self.screen();
            if pred(&s) {
                return s;
            }
            if start.elapsed() > TIMEOUT {
                panic!("timed out waiting for {what}; the screen:\n{s}");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn wait_for(&self, needle: &str) -> String {
        self.wait(&format!("{needle:?}"), |s| s.contains(needle))
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = self.cmd(&["kill-server"]);
        if let Some(p) = &self.socket_path {
            let _ = std::fs::remove_file(p);
        }
    }
}

fn tmux_available() -> bool {
    Command::new("tmux")
        .arg("-V")
        .output()
        .is_ok_and(|o| o.status.success())
}

/// The id of the step on screen, from its box title `┌ kind: id ─…`.
fn step_on_screen(s: &str) -> Option<(String, String)> {
    s.lines().find_map(|l| {
        let t = l.strip_prefix('┌')?.trim_start();
        let (kind, rest) = t.split_once(": ")?;
        let id = rest.split_whitespace().next()?;
        (!kind.contains(' ')).then(|| (kind.to_string(), id.to_string()))
    })
}

/// The help bar: the last non-empty lines, joined.
fn help(s: &str) -> String {
    let lines: Vec<&str> = s.lines().filter(|l| !l.trim().is_empty()).collect();
    lines[lines.len().saturating_sub(2)..].join("  ")
}

/// One item of a form on screen: its line, whether it has the focus, the
/// value line under it.
struct Item {
    focused: bool,
    value: String,
}

/// The form's items, parsed from the inner box: `▶ id: text` or
/// `  id: text`, each with its value line (`—` when unanswered).
fn items(s: &str) -> Vec<Item> {
    let inner: Vec<String> = s
        .lines()
        .filter_map(|l| l.strip_prefix("││"))
        .map(|l| l.trim_end_matches('│').to_string())
        .collect();
    let mut out = Vec::new();
    for (i, l) in inner.iter().enumerate() {
        let (focused, rest) = if let Some(r) = l.strip_prefix("▶ ") {
            (true, r)
        } else if let Some(r) = l.strip_prefix("  ") {
            (false, r)
        } else {
            continue;
        };
        let is_item = rest.split_once(": ").is_some_and(|(id, _)| {
            !id.is_empty()
                && id
                    .chars()
                    .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        });
        if is_item {
            let value = inner.get(i + 1).map_or("", |v| v.trim()).to_string();
            out.push(Item { focused, value });
        }
    }
    out
}

/// Fills the form on screen by its own hints, reviews it and commits it;
/// returns once the step changed.
fn complete_form(t: &Tmux, step: &str) {
    let start = Instant::now();
    loop {
        assert!(
            start.elapsed() < TIMEOUT * 3,
            "the form {step} is never committed:\n{}",
            t.screen()
        );
        let s = t.screen();
        match step_on_screen(&s) {
            Some((_, id)) if id == step => {}
            _ => return,
        }
        if s.contains("Review:") {
            if s.contains("Still required") {
                t.key("Escape");
            } else {
                assert!(help(&s).contains("Enter"), "no Enter on the review:\n{s}");
                t.key("Enter");
                t.wait("the next step", |n| {
                    step_on_screen(n).is_none_or(|(_, id)| id != step)
                });
            }
            continue;
        }
        let shown = items(&s);
        assert!(!shown.is_empty(), "no form items on screen:\n{s}");
        let focus = shown
            .iter()
            .position(|i| i.focused)
            .unwrap_or_else(|| panic!("no focused item:\n{s}"));
        let Some(todo) = shown.iter().position(|i| i.value.starts_with('—')) else {
            assert!(help(&s).contains("r review"), "no review key:\n{s}");
            t.key("r");
            t.wait_for("Review:");
            continue;
        };
        if todo != focus {
            t.key(if todo > focus { "Down" } else { "Up" });
            t.wait("the focus to move", |n| {
                items_focus(n) != Some(focus) || step_on_screen(n).is_none()
            });
            continue;
        }
        let value = &shown[focus].value;
        let h = help(&s);
        if value.contains("Enter, type a number") {
            t.key("Enter");
            t.text("30");
            t.key("Enter");
        } else if value.contains("Enter, type text") {
            t.key("Enter");
            t.text("none");
            t.key("Enter");
        } else if let Some(n) = digit_range(&h) {
            // The middle of the scale the help bar offers.
            t.text(&n.div_ceil(2).to_string());
        } else {
            panic!("do not know how to answer the focused item:\n{s}");
        }
        t.wait("the answer to show", |n| {
            items(n)
                .get(focus)
                .is_none_or(|i| !i.value.starts_with('—'))
                || items_focus(n) != Some(focus)
        });
    }
}

fn items_focus(s: &str) -> Option<usize> {
    items(s).iter().position(|i| i.focused)
}

/// `1-N answer` or `1-N choose` on the help bar: N.
fn digit_range(h: &str) -> Option<u32> {
    h.split_whitespace()
        .find_map(|w| w.strip_prefix("1-")?.parse::<u32>().ok())
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn smg_run_records_a_session_in_tmux_quits_half_way_and_resumes_at_the_step() {
    if !tmux_available() {
        eprintln!("\n*** SKIPPED smg_run_records_a_session_in_tmux: tmux is not installed ***\n");
        return;
    }
    let root: PathBuf = std::env::temp_dir().join(format!("smg-tui-tmux-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let mut t = Tmux {
        socket: format!("smgtest{}", std::process::id()),
        session: String::new(),
        socket_path: None,
    };
    t.start(
        "run",
        &format!(
            "{BIN} run --protocol protocols/quick.toml --participant T1 --sessions {}",
            root.display()
        ),
    );

    // Setup: Enter says what each missing field needs.
    let s = t.wait_for("start session");
    assert!(s.contains("participant label") && s.contains("T1"), "{s}");
    t.key("Enter");
    let s = t.wait_for("cohort: one of ");
    let cohort = s
        .lines()
        .find_map(|l| l.split("cohort: one of ").nth(1))
        .and_then(|r| r.split([',', ' ']).next())
        .unwrap()
        .to_string();
    t.text(&cohort);
    t.key("Enter");
    t.wait_for("investigator initials: 1 to 4 letters");
    t.text("AB");
    t.key("Enter");

    // Consent: the screen says y.
    let s = t.wait("the consent step", |s| {
        step_on_screen(s).is_some_and(|(k, _)| k == "consent")
    });
    assert!(help(&s).contains("y consent is signed"), "{s}");
    assert!(s.contains("dropped 0"), "dropped frames are shown:\n{s}");
    t.key("y");

    // Forms (intake, then surveys) until the probe is attached.
    let mut forms = Vec::new();
    let calibrate = loop {
        let s = t.wait("a step", |s| {
            step_on_screen(s).is_some_and(|(k, _)| k != "consent")
        });
        let (kind, id) = step_on_screen(&s).unwrap();
        match kind.as_str() {
            "intake" | "survey" => {
                complete_form(&t, &id);
                forms.push(id);
            }
            "attach" => {
                assert!(help(&s).contains("Enter probe attached"), "{s}");
                t.key("Enter");
                t.wait("the step after attach", |n| {
                    step_on_screen(n).is_some_and(|(_, i)| i != id)
                });
            }
            "calibrate" => break id,
            other => panic!("unexpected step {other} before the first calibration:\n{s}"),
        }
    };
    assert!(
        forms.iter().any(|f| f == "intake"),
        "the intake form came first: {forms:?}"
    );
    assert!(forms.len() >= 2, "a survey too: {forms:?}");

    // The first calibration: live points, capture the neutral pose.
    let s = t.wait("points tracked", |s| {
        s.lines()
            .any(|l| l.contains("points tracked: ") && !l.contains("points tracked: 0 "))
    });
    assert!(help(&s).contains("c capture neutral"), "{s}");
    t.key("c");
    let s = t.wait_for("captured: neutral");
    assert!(help(&s).contains("c capture up"), "{s}");

    // Quit half-way, confirmed.
    assert!(help(&s).contains("q quit"), "{s}");
    t.key("q");
    t.wait_for("Quit now?");
    t.key("y");
    let s = t.wait_for("SMG-EXITED");
    assert!(s.contains("SMG-EXITED 0"), "smg run failed:\n{s}");
    assert!(s.contains("continue with: smg run --resume"), "{s}");

    // The session folder.
    let dir = root.join("sub-T1").join("ses-01");
    let manifest: serde_json::Value =
        serde_json::from_str(&read(&dir.join("session.json"))).unwrap();
    assert_eq!(manifest["status"], "in_progress", "{manifest:#}");
    assert_eq!(manifest["participant"], "T1");
    assert_eq!(manifest["investigator"], "AB");
    assert_eq!(manifest["cohort"], cohort.as_str());
    let text = manifest.to_string();
    assert!(text.contains(&calibrate), "current step in {manifest:#}");
    assert!(
        manifest["source"]["uri"]
            .as_str()
            .unwrap()
            .starts_with("synthetic:"),
        "{manifest:#}"
    );
    assert_eq!(
        manifest["protocol"]["sha256"].as_str().unwrap().len(),
        64,
        "{manifest:#}"
    );
    assert!(manifest["tracking"].is_object(), "{manifest:#}");
    let events = read(&dir.join("events.csv"));
    let rows: Vec<&str> = events.lines().skip(1).collect();
    assert!(rows.len() >= 5, "events.csv: {events}");
    assert!(
        rows.iter().any(|r| r.contains(&calibrate)),
        "the calibration step is in events.csv: {events}"
    );
    assert!(
        rows.iter().any(|r| r.contains("consent")),
        "consent is in events.csv: {events}"
    );
    let surveys = read(&dir.join("surveys.csv"));
    assert!(
        surveys
            .lines()
            .any(|l| l.contains("age") && l.contains("30")),
        "the intake's age is in surveys.csv: {surveys}"
    );
    let calibrations = read(&dir.join("calibrations.csv"));
    assert!(calibrations.lines().next().is_some(), "calibrations.csv");

    // Resume: the same step.
    t.start("resume", &format!("{BIN} run --resume {}", dir.display()));
    let s = t.wait("the step it stopped at", |s| step_on_screen(s).is_some());
    let (kind, id) = step_on_screen(&s).unwrap();
    assert_eq!(
        (kind.as_str(), id.as_str()),
        ("calibrate", calibrate.as_str()),
        "{s}"
    );
    assert!(s.contains("sub-T1"), "{s}");
    let s = t.wait_for("c capture neutral");
    t.key("q");
    t.wait_for("Quit now?");
    t.key("y");
    let end = t.wait_for("SMG-EXITED");
    assert!(end.contains("SMG-EXITED 0"), "{s}\n{end}");
    let after: serde_json::Value = serde_json::from_str(&read(&dir.join("session.json"))).unwrap();
    assert_eq!(after["status"], "in_progress");
    drop(t);
    let _ = std::fs::remove_dir_all(&root);
}
