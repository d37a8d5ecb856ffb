//! Shared driver for the tmux tests of `smg run`: a private tmux server,
//! keys sent with `send-keys`, the screen read back with `capture-pane -p`,
//! and readers of what the screen says (the step box's title, the help
//! bar, a form's items) so that a test acts only on what is shown.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

pub const BIN: &str = env!("CARGO_BIN_EXE_smg");
pub const TIMEOUT: Duration = Duration::from_secs(20);

/// A private tmux server; killed on drop, failure included.
pub struct Tmux {
    pub socket: String,
    pub session: String,
    /// The server's socket file, removed on drop.
    pub socket_path: Option<PathBuf>,
}

impl Tmux {
    /// A tmux server of this test process's own, named by `tag`.
    pub fn new(tag: &str) -> Tmux {
        Tmux {
            socket: format!("smg{tag}{}", std::process::id()),
            session: String::new(),
            socket_path: None,
        }
    }

    pub fn cmd(&self, args: &[&str]) -> std::process::Output {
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
    pub fn start(&mut self, name: &str, shell: &str) {
        self.start_sized(name, shell, 100, 30)
    }

    /// [`Tmux::start`] in a pane of `cols` x `rows`.
    pub fn start_sized(&mut self, name: &str, shell: &str, cols: u16, rows: u16) {
        let line = format!("{shell}; echo SMG-EXITED $?; sleep 600");
        let (cols, rows) = (cols.to_string(), rows.to_string());
        let out = self.cmd(&[
            "new-session",
            "-d",
            "-s",
            name,
            "-x",
            &cols,
            "-y",
            &rows,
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

    pub fn screen(&self) -> String {
        let out = self.cmd(&["capture-pane", "-p", "-t", &self.session]);
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// Sends one key (a tmux key name or a single character).
    pub fn key(&self, k: &str) {
        let out = self.cmd(&["send-keys", "-t", &self.session, k]);
        assert!(out.status.success(), "send-keys {k}");
        // Keep keys apart: tmux would read Escape then a key as Alt-key.
        std::thread::sleep(Duration::from_millis(60));
    }

    pub fn text(&self, s: &str) {
        let out = self.cmd(&["send-keys", "-t", &self.session, "-l", s]);
        assert!(out.status.success(), "send-keys -l {s}");
        std::thread::sleep(Duration::from_millis(60));
    }

    /// Polls the screen until `pred` holds; panics with the screen after
    /// [`TIMEOUT`].
    pub fn wait(&self, what: &str, pred: impl Fn(&str) -> bool) -> String {
        self.wait_up_to(TIMEOUT, what, pred)
    }

    /// As [`Tmux::wait`], for up to `timeout`.
    pub fn wait_up_to(&self, timeout: Duration, what: &str, pred: impl Fn(&str) -> bool) -> String {
        let start = Instant::now();
        loop {
            let s = self.screen();
            if pred(&s) {
                return s;
            }
            if start.elapsed() > timeout {
                panic!("timed out waiting for {what}; the screen:\n{s}");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    pub fn wait_for(&self, needle: &str) -> String {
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

pub fn tmux_available() -> bool {
    Command::new("tmux")
        .arg("-V")
        .output()
        .is_ok_and(|o| o.status.success())
}

/// The step on screen as (kind, plan step id), from the header's
/// `step i/N` (or `ended`) looked up in `protocols/quick.toml`'s plan, the
/// protocol every tmux test walks: the screens show no internal ids
/// (issue #15 item 8), so the test names the step from the plan the way
/// the UI numbers it.
pub fn step_on_screen(s: &str) -> Option<(String, String)> {
    static PLAN: std::sync::OnceLock<Vec<(String, String)>> = std::sync::OnceLock::new();
    let plan = PLAN.get_or_init(|| {
        smg::protocol::Protocol::from_file(format!(
            "{}/protocols/quick.toml",
            env!("CARGO_MANIFEST_DIR")
        ))
        .expect("protocols/quick.toml")
        .plan()
        .iter()
        .map(|p| (p.kind.name().to_string(), p.id.clone()))
        .collect()
    });
    let header = s.lines().find(|l| l.contains(" · sub-"))?;
    if header.contains(" · ended") {
        // The end screen says so in its box.
        return s
            .contains("The session is complete.")
            .then(|| ("end".to_string(), "end".to_string()));
    }
    let i = header.split(" · ").find_map(|part| {
        let (i, n) = part.trim().strip_prefix("step ")?.split_once('/')?;
        (n.trim().parse::<usize>().ok()? == plan.len()).then_some(i.parse::<usize>().ok()?)
    })?;
    // The body must be a step's box (not the setup form or a modal alone).
    s.lines().any(|l| l.starts_with('┌')).then_some(())?;
    plan.get(i.checked_sub(1)?).cloned()
}

/// The help bar: the last non-empty lines, joined.
pub fn help(s: &str) -> String {
    let lines: Vec<&str> = s.lines().filter(|l| !l.trim().is_empty()).collect();
    lines[lines.len().saturating_sub(2)..].join("  ")
}

/// One item of a form on screen: its line, whether it has the focus, the
/// value line under it.
pub struct Item {
    pub focused: bool,
    pub value: String,
}

/// The form's items, parsed from the inner box: `▶ id: text` or
/// `  id: text`, each with its value line (`—` when unanswered), the
/// first line under it indented by four spaces.
pub fn items(s: &str) -> Vec<Item> {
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
            !id.is_empty() && id.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        });
        if is_item {
            // The value line is the next one indented by four spaces: a
            // long question wraps (its `(required)` mark too) before it.
            let value = inner[i + 1..]
                .iter()
                .find(|v| v.starts_with("    "))
                .map_or("", |v| v.trim())
                .to_string();
            out.push(Item { focused, value });
        }
    }
    out
}

/// Fills the form on screen by its own hints, reviews it and commits it;
/// returns once the step changed.
pub fn complete_form(t: &Tmux, step: &str) {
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
        if value.contains("type a number") {
            t.key("Enter");
            t.text("30");
            t.key("Enter");
        } else if value.contains("Enter, type text") {
            t.key("Enter");
            t.text("none");
            t.key("Enter");
        } else if h.contains(" rank") {
            // A ranking: the items in the order shown, 1 first.
            t.text(&(focus + 1).to_string());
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

pub fn items_focus(s: &str) -> Option<usize> {
    items(s).iter().position(|i| i.focused)
}

/// `1-N answer` or `1-N choose` on the help bar: N.
pub fn digit_range(h: &str) -> Option<u32> {
    h.split_whitespace()
        .find_map(|w| w.strip_prefix("1-")?.parse::<u32>().ok())
}

pub fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}
