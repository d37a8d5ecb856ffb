//! The whole quick protocol in `smg run`, in tmux, as a new user would do
//! it: the real binary on the synthetic source (the phantom moved by the
//! simulated participant, in real time), keys chosen only from what the
//! screen says — the step box's title, the help bar, a form's hints, the
//! 2-DOF guidance's count of qualifying points. Half-way (in the second
//! placement's calibration) the investigator quits; `smg run --resume`
//! continues at that step and the session is completed to its end. The
//! session folder must then hold every trial, every survey answer, the
//! note, the stop and the resume, and per trial a `frame_stats` event with
//! no frame dropped while the UI redrew.
//!
//! A second test kills the process (SIGKILL, no clean stop) and checks that
//! the resume says the previous process ended without stopping cleanly.
//!
//! Skipped, loudly, only when tmux is not installed.

mod support;

use support::store::TempRoot;

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use support::tui_tmux::*;

/// The pose hold this walk runs with (`--pose-hold`): shorter than the
/// default 3 s to keep the test short; the walk waits for the screen to say
/// how each hold ended either way, and holds again when it says the
/// participant moved. `tests/tui_tmux.rs` runs the default.
const POSE_HOLD_S: &str = "1";

/// Most holds one pose may take (the simulated participant may still be
/// moving into the pose when the first begins).
const MAX_HOLDS_PER_POSE: u32 = 8;

/// Longest wait for a trial (countdown and 10 s of trial) to end.
const TRIAL_WAIT: Duration = Duration::from_secs(60);

/// The help bar: the lines under the step box's bottom border, after the
/// message line.
fn help_bar(s: &str) -> String {
    let lines: Vec<&str> = s.lines().collect();
    let Some(bottom) = lines.iter().rposition(|l| l.starts_with('└')) else {
        return help(s);
    };
    lines[bottom + 1..]
        .iter()
        .skip(1)
        .map(|l| l.trim())
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("  ")
}

/// The help bar's entries, `(key, what)`.
fn entries(bar: &str) -> Vec<(String, String)> {
    bar.split("  ")
        .map(str::trim)
        .filter(|e| !e.is_empty())
        .filter_map(|e| {
            let (k, what) = e.split_once(' ')?;
            Some((k.to_string(), what.to_string()))
        })
        .collect()
}

/// The pose the help bar offers to capture (`c capture up`).
fn pose_to_capture(h: &str) -> Option<String> {
    let rest = h.split("c capture ").nth(1)?;
    Some(rest.split_whitespace().next()?.to_string())
}

/// `right pose: N of M points orthogonal; K (P %) needed`: (N, K).
fn right_pose_guidance(s: &str) -> Option<(u32, u32)> {
    let l = s.lines().find(|l| l.contains("right pose: "))?;
    let rest = l.split("right pose: ").nth(1)?;
    let n = rest.split_whitespace().next()?.parse().ok()?;
    let k = rest
        .split("; ")
        .nth(1)?
        .split_whitespace()
        .next()?
        .parse()
        .ok()?;
    Some((n, k))
}

fn is_braille(c: char) -> bool {
    ('\u{2801}'..='\u{28FF}').contains(&c)
}

/// What one walk saw.
#[derive(Default, Debug)]
struct Seen {
    forms: Vec<String>,
    /// Titles of the trial results shown after each trial.
    results: Vec<String>,
    steps: Vec<String>,
    extras_done: bool,
    /// Holds that captured their pose, and holds the screen said the
    /// participant moved in.
    holds_captured: u32,
    holds_moved: u32,
}

/// Waits until the step on screen is no longer `id` (or the program ended).
fn wait_step_change(t: &Tmux, id: &str) {
    t.wait(&format!("the step after {id}"), |n| {
        n.contains("SMG-EXITED") || step_on_screen(n).is_none_or(|(_, i)| i != id)
    });
}

/// The keys every screen has, tried once at the second placement's attach
/// step: help lists every key of the help bar, a note, an abort that is
/// asked to be confirmed (and is not), pause and resume.
fn extras(t: &Tmux, s: &str, id: &str) {
    let bar = help_bar(s);
    let keys = entries(&bar);
    assert!(keys.len() >= 6, "help bar entries: {keys:?} from {bar:?}");
    t.key("?");
    let m = t.wait_for("Esc or ? closes this help");
    for (k, what) in &keys {
        assert!(
            m.lines()
                .any(|l| l.contains(k.as_str()) && l.contains(what.as_str())),
            "the help lists {k} {what}:\n{m}"
        );
    }
    assert!(m.contains("ctrl-c"), "{m}");
    t.key("Escape");
    t.wait("the help to close", |n| !n.contains("Esc or ? closes"));

    assert!(bar.contains("n note"), "{bar}");
    t.key("n");
    t.wait_for("Note (timestamped into events.csv)");
    t.text("gel refreshed before EXT");
    t.key("Enter");
    t.wait("the note modal to close", |n| {
        !n.contains("Note (timestamped")
    });

    assert!(bar.contains("a abort session"), "{bar}");
    t.key("a");
    t.wait_for("Abort the whole session: why?");
    t.text("checking the confirmation");
    t.key("Enter");
    let q = t.wait("the confirmation", |n| help(n).contains("y yes"));
    assert!(help(&q).contains("n no"), "{q}");
    t.key("n");
    let back = t.wait("the step again", |n| {
        help_bar(n).contains("Enter probe attached")
    });
    assert_eq!(step_on_screen(&back).map(|s| s.1).as_deref(), Some(id));

    assert!(bar.contains("p pause"), "{bar}");
    t.key("p");
    t.wait("the pause", |n| help(n).contains("p resume"));
    t.key("p");
    t.wait("the step again", |n| {
        help_bar(n).contains("Enter probe attached")
    });
}

/// Follows the screen until the session is over and left (q), or, with
/// `quit_in`, until that calibration step has its first pose captured, then
/// quits (q, confirmed). Returns once `smg run` has exited.
fn walk(t: &Tmux, quit_in: Option<&str>, seen: &mut Seen) {
    let deadline = Instant::now() + Duration::from_secs(300);
    let mut tries: BTreeMap<String, u32> = BTreeMap::new();
    loop {
        let s = t.screen();
        assert!(
            Instant::now() < deadline,
            "the walk takes too long; the screen:\n{s}"
        );
        if s.contains("SMG-EXITED") {
            panic!("smg run ended before the walk did:\n{s}");
        }
        let h = help(&s);
        if h.trim_end().ends_with("Enter continue") {
            // A trial's result: a chart of target and cursor, errors.
            let title = s
                .lines()
                .find(|l| l.starts_with('┌') && l.contains(" run "))
                .unwrap_or_else(|| panic!("a result title:\n{s}"))
                .trim_matches(|c: char| c == '┌' || c == '─' || c.is_whitespace())
                .to_string();
            assert!(
                s.chars().filter(|c| is_braille(*c)).count() > 20,
                "the result's chart shows target and cursor:\n{s}"
            );
            assert!(s.contains("mean abs err"), "{s}");
            seen.results.push(title);
            t.key("Enter");
            t.wait("the result to close", |n| {
                !help(n).trim_end().ends_with("Enter continue")
            });
            continue;
        }
        let Some((kind, id)) = step_on_screen(&s) else {
            std::thread::sleep(Duration::from_millis(50));
            continue;
        };
        if seen.steps.last() != Some(&id) {
            seen.steps.push(id.clone());
        }
        let bar = help_bar(&s);
        match kind.as_str() {
            "consent" => {
                assert!(bar.contains("y consent is signed"), "{s}");
                t.key("y");
                wait_step_change(t, &id);
            }
            "intake" | "survey" => {
                complete_form(t, &id);
                seen.forms.push(id);
            }
            "attach" => {
                assert!(bar.contains("Enter probe attached"), "{s}");
                if quit_in.is_some() && id.contains("EXT") && !seen.extras_done {
                    extras(t, &s, &id);
                    seen.extras_done = true;
                }
                t.key("Enter");
                wait_step_change(t, &id);
            }
            "calibrate" | "calibrate_2d" => {
                if s.contains("keep still") {
                    // A hold is on (its countdown): nothing to press.
                    t.wait("the hold to end", |n| !n.contains("keep still"));
                } else if let Some(pose) = pose_to_capture(&bar) {
                    if quit_in == Some(id.as_str()) && pose != "neutral" {
                        assert!(bar.contains("q quit"), "{s}");
                        t.key("q");
                        t.wait_for("Quit now?");
                        t.key("y");
                        let end = t.wait_for("SMG-EXITED");
                        assert!(end.contains("SMG-EXITED 0"), "{end}");
                        assert!(end.contains("continue with: smg run --resume"), "{end}");
                        return;
                    }
                    if pose == "right" {
                        // 2-DOF guidance: capture once the screen counts
                        // enough qualifying points.
                        t.wait("enough qualifying points", |n| {
                            right_pose_guidance(n).is_some_and(|(got, need)| got >= need)
                        });
                    }
                    // Capture, then wait for the screen to say how the
                    // hold ended (no sleeping on the participant: a hold
                    // that saw them still moving says so, and is held again).
                    t.key("c");
                    let captured = format!("hold: {pose} captured");
                    let moved = format!("hold: {pose} not captured");
                    let end = t.wait(&format!("the {pose} hold to end"), |n| {
                        n.contains(&captured) || n.contains(&moved) || step_on_screen(n).is_none()
                    });
                    if end.contains(&moved) {
                        seen.holds_moved += 1;
                        *tries.entry(format!("{id} {pose}")).or_default() += 1;
                        let k = tries[&format!("{id} {pose}")];
                        assert!(
                            k < MAX_HOLDS_PER_POSE,
                            "{k} holds of {pose} refused:\n{end}"
                        );
                    } else {
                        seen.holds_captured += 1;
                    }
                } else if bar.contains("Enter accept") {
                    t.key("Enter");
                    wait_step_change(t, &id);
                } else if bar.contains("x reject") {
                    // The screen says the calibration cannot be used.
                    t.key("x");
                    t.wait("the reason prompt", |n| help(n).contains("Enter ok"));
                    t.text("not usable");
                    t.key("Enter");
                    std::thread::sleep(Duration::from_millis(300));
                } else {
                    std::thread::sleep(Duration::from_millis(50));
                }
            }
            "practice" | "practice_2d" => {
                assert!(bar.contains("Enter control adequate"), "{s}");
                t.key("Enter");
                wait_step_change(t, &id);
            }
            "choose_placement_2d" => {
                assert!(digit_range(&bar).is_some(), "{s}");
                t.key("1");
                wait_step_change(t, &id);
            }
            "trial" | "task_2d" => {
                if bar.contains("d task done") {
                    t.key("d");
                    wait_step_change(t, &id);
                } else if bar.contains("Enter start trial") {
                    t.key("Enter");
                    t.wait("the trial to start", |n| {
                        !help_bar(n).contains("Enter start trial")
                    });
                    // The countdown, then the trial: the gauge names the
                    // segment and the time left; the result follows.
                    t.wait_up_to(TRIAL_WAIT, "the trial's result", |n| {
                        help(n).trim_end().ends_with("Enter continue")
                    });
                } else {
                    std::thread::sleep(Duration::from_millis(50));
                }
            }
            "end" => {
                assert!(s.contains("The session is complete."), "{s}");
                assert!(bar.contains("q quit"), "{s}");
                t.key("q");
                let end = t.wait_for("SMG-EXITED");
                assert!(end.contains("SMG-EXITED 0"), "{end}");
                assert!(end.contains("(session over)"), "{end}");
                return;
            }
            other => panic!("a step this walk does not know: {other}:\n{s}"),
        }
    }
}

/// Fills the setup form by its messages (cohort, initials) and starts.
fn setup(t: &Tmux) {
    t.wait_for("start session");
    t.key("Enter");
    let s = t.wait_for("cohort: one of ");
    let cohort = s
        .lines()
        .find_map(|l| l.split("cohort: one of ").nth(1))
        .and_then(|r| r.split([',', ' ', ';']).next())
        .unwrap()
        .to_string();
    // The cohort is picked, not typed (issue #15 item 6): letters do
    // nothing there, 1 picks the first choice.
    t.text(&cohort);
    t.key("Enter");
    t.wait_for("cohort: one of ");
    t.text("1");
    t.key("Enter");
    t.wait_for("investigator initials: 1 to 4 letters");
    t.text("AB");
    t.key("Enter");
}

fn csv(p: &Path) -> Vec<BTreeMap<String, String>> {
    let mut rd = csv::Reader::from_path(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    rd.records()
        .map(|r| {
            let r = r.unwrap();
            header
                .iter()
                .cloned()
                .zip(r.iter().map(String::from))
                .collect()
        })
        .collect()
}

/// The `key=value` pairs of a `frame_stats` detail.
fn pairs(detail: &str) -> BTreeMap<String, String> {
    detail
        .split_whitespace()
        .filter_map(|kv| kv.split_once('='))
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

fn temp_root(name: &str) -> TempRoot {
    TempRoot::unmade(name)
}

#[test]
fn the_quick_protocol_is_completed_in_tmux_by_the_screen_with_a_quit_and_resume_half_way() {
    if !tmux_available() {
        support::skip(
            "the_quick_protocol_in_tmux",
            "tmux is not installed (apt-get install tmux)",
        );
        return;
    }
    let started = Instant::now();
    let root = temp_root("tmux-full");
    let mut t = Tmux::new("full");
    t.start(
        "run",
        &format!(
            "{BIN} run --protocol protocols/quick.toml --participant W1 --roi 8,8,240,240 \
             --pose-hold {POSE_HOLD_S} --sessions {}",
            root.display()
        ),
    );
    setup(&t);
    let quit_step = "one_dof.EXT.prescribed.trial1.calibrate";
    let mut first = Seen::default();
    walk(&t, Some(quit_step), &mut first);
    assert!(first.extras_done, "{first:?}");
    assert_eq!(
        first.results.len(),
        1,
        "one trial before the quit: {first:?}"
    );

    let dir = root.join("sub-W1").join("ses-01");
    let m: serde_json::Value = serde_json::from_str(&read(&dir.join("session.json"))).unwrap();
    assert_eq!(m["status"], "in_progress", "{m:#}");
    assert_eq!(m["current_step"]["id"], quit_step, "{m:#}");
    assert_eq!(
        m["source"]["roi"],
        serde_json::json!({"x": 8, "y": 8, "w": 240, "h": 240}),
        "{m:#}"
    );

    // Resume: the same step, a fresh attempt; then to the end.
    t.start("resume", &format!("{BIN} run --resume {}", dir.display()));
    let s = t.wait("the step it stopped at", |s| step_on_screen(s).is_some());
    assert_eq!(
        step_on_screen(&s).map(|(_, id)| id).as_deref(),
        Some(quit_step),
        "{s}"
    );
    let mut second = Seen::default();
    walk(&t, None, &mut second);
    drop(t);
    eprintln!(
        "the walk took {:.0} s; results: {:?} then {:?}",
        started.elapsed().as_secs_f64(),
        first.results,
        second.results
    );
    assert_eq!(second.steps.first().map(String::as_str), Some(quit_step));
    // Every pose was captured from a hold the screen showed: BIC's three
    // and EXT's neutral before the quit, EXT's three and the 2-DOF's three
    // after the resume (the resumed session keeps its 1 s hold).
    assert!(first.holds_captured >= 4, "{first:?}");
    assert!(second.holds_captured >= 6, "{second:?}");
    assert!(
        second.results.iter().any(|r| r.contains("workspace"))
            && second.results.iter().any(|r| r.contains("letterU")),
        "the 2-DOF tasks' results: {second:?}"
    );

    // The session folder.
    let m: serde_json::Value = serde_json::from_str(&read(&dir.join("session.json"))).unwrap();
    assert_eq!(m["status"], "completed", "{m:#}");
    assert_eq!(m["resumes"].as_array().map(Vec::len), Some(1), "{m:#}");

    let trials = csv(&dir.join("trials.csv"));
    let complete: Vec<_> = trials
        .iter()
        .filter(|r| r["status"] == "complete")
        .collect();
    assert_eq!(
        complete.len(),
        first.results.len() + second.results.len(),
        "a trials.csv row per trial shown: {trials:#?}"
    );
    let kinds: Vec<(String, String, String)> = complete
        .iter()
        .map(|r| {
            (
                r["placement"].clone(),
                r["motion"].clone(),
                r["task"].clone(),
            )
        })
        .collect();
    for want in [
        ("BIC", "prescribed", ""),
        ("EXT", "prescribed", ""),
        ("", "twoDof", "workspace"),
        ("", "twoDof", "letterU"),
    ] {
        assert!(
            kinds
                .iter()
                .any(|(p, mo, ta)| (want.0.is_empty() || p == want.0)
                    && mo == want.1
                    && ta == want.2),
            "{want:?} in {kinds:?}"
        );
    }
    for r in &complete {
        let frames: u64 = r["frames"].parse().unwrap();
        assert!(frames > 0, "{r:?}");
        let per_frame = read(&dir.join(&r["frames_file"]));
        assert_eq!(per_frame.lines().count() as u64, frames + 1, "{r:?}");
        assert!(!r["mae"].is_empty(), "{r:?}");
        assert_eq!(r["dropped_frames"], "0", "{r:?}");
    }

    let surveys = csv(&dir.join("surveys.csv"));
    let answered = |instrument: &str| {
        surveys
            .iter()
            .filter(|r| r["instrument"] == instrument)
            .count()
    };
    assert!(answered("intake") >= 2, "{surveys:#?}");
    assert_eq!(answered("sam"), 3, "{surveys:#?}");
    assert_eq!(answered("control"), 2, "after each placement: {surveys:#?}");
    assert_eq!(answered("placement_ranking"), 2, "{surveys:#?}");
    assert_eq!(answered("usefulness"), 1, "{surveys:#?}");
    assert!(surveys.iter().all(|r| r["simulated"] == "false"));

    let events = csv(&dir.join("events.csv"));
    let of = |kind: &str| -> Vec<&BTreeMap<String, String>> {
        events.iter().filter(|e| e["kind"] == kind).collect()
    };
    assert!(
        of("note")
            .iter()
            .any(|e| e["detail"] == "gel refreshed before EXT"),
        "{events:#?}"
    );
    assert!(
        !events
            .iter()
            .any(|e| e["detail"].contains("checking the confirmation")),
        "the abort was not confirmed, so nothing was aborted"
    );
    let stops = of("session_stop");
    assert_eq!(stops.len(), 1, "{events:#?}");
    assert_eq!(stops[0]["step"], quit_step);
    assert!(stops[0]["detail"].contains(quit_step), "{:?}", stops[0]);
    let resumes = of("session_resume");
    assert_eq!(resumes.len(), 1);
    let d = &resumes[0]["detail"];
    assert!(
        d.contains(&format!("({quit_step})")) && d.contains("continues at step"),
        "{d}"
    );
    assert!(d.contains("stopped cleanly"), "{d}");
    assert_eq!(of("session_end").len(), 1);

    // Rendering never stalls tracking: per trial, no frame dropped while
    // the UI redrew.
    let stats = of("frame_stats");
    let trial_stats: Vec<BTreeMap<String, String>> = stats
        .iter()
        .map(|e| pairs(&e["detail"]))
        .filter(|p| p.get("scope").map(String::as_str) == Some("trial"))
        .collect();
    for r in &complete {
        let p = trial_stats
            .iter()
            .find(|p| p.get("file") == Some(&r["frames_file"]))
            .unwrap_or_else(|| panic!("frame_stats for {}: {stats:#?}", r["frames_file"]));
        let num = |k: &str| -> f64 { p[k].parse().unwrap_or_else(|_| panic!("{k} in {p:?}")) };
        assert_eq!(num("frames_dropped"), 0.0, "{p:?}");
        assert_eq!(num("bad_frames"), 0.0, "{p:?}");
        let frames: f64 = r["frames"].parse().unwrap();
        assert!(num("frames_tracked") >= frames - 1.0, "{p:?} vs {r:?}");
        assert!(num("frames_received") >= num("frames_tracked"), "{p:?}");
        assert!(
            num("ui_redraws") > 0.0,
            "the UI drew during the trial: {p:?}"
        );
        // The UI redraws at about 30 per second; a loaded machine slows it,
        // but a UI that stalled would show (near) none.
        assert!(num("ui_redraw_hz") >= 5.0, "{p:?}");
    }
    let runs: Vec<BTreeMap<String, String>> = stats
        .iter()
        .map(|e| pairs(&e["detail"]))
        .filter(|p| p.get("scope").map(String::as_str) == Some("run"))
        .collect();
    assert_eq!(runs.len(), 2, "one per process (stop, end): {stats:#?}");
    for p in &runs {
        assert_eq!(p["frames_dropped"], "0", "{p:?}");
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// The pid of the program running in the pane (the shell's child).
fn program_pid(t: &Tmux) -> u32 {
    let out = t.cmd(&["display-message", "-p", "-t", &t.session, "#{pane_pid}"]);
    let shell = String::from_utf8_lossy(&out.stdout).trim().to_string();
    let children = std::fs::read_to_string(format!("/proc/{shell}/task/{shell}/children"))
        .unwrap_or_else(|e| panic!("children of the pane's shell {shell}: {e}"));
    children
        .split_whitespace()
        .next()
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("no program under the pane's shell {shell}"))
}

#[test]
fn a_killed_session_resumes_saying_its_process_did_not_stop_cleanly() {
    if !tmux_available() {
        support::skip(
            "a_killed_session_resumes",
            "tmux is not installed (apt-get install tmux)",
        );
        return;
    }
    let root = temp_root("tmux-kill");
    let mut t = Tmux::new("kill");
    t.start(
        "run",
        &format!(
            "{BIN} run --protocol protocols/quick.toml --participant K1 --sessions {}",
            root.display()
        ),
    );
    setup(&t);
    t.wait("the consent step", |s| {
        step_on_screen(s).is_some_and(|(k, _)| k == "consent")
    });
    t.key("y");
    t.wait("the intake", |s| {
        step_on_screen(s).is_some_and(|(k, _)| k == "intake")
    });
    let pid = program_pid(&t);
    let killed = std::process::Command::new("kill")
        .args(["-KILL", &pid.to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    t.wait_for("SMG-EXITED");
    let dir = root.join("sub-K1").join("ses-01");

    t.start("resume", &format!("{BIN} run --resume {}", dir.display()));
    let s = t.wait("the step it stopped at", |s| step_on_screen(s).is_some());
    assert_eq!(
        step_on_screen(&s).map(|(k, _)| k).as_deref(),
        Some("intake"),
        "{s}"
    );
    t.key("q");
    t.wait_for("Quit now?");
    t.key("y");
    let end = t.wait_for("SMG-EXITED");
    assert!(end.contains("SMG-EXITED 0"), "{end}");
    drop(t);

    let events = csv(&dir.join("events.csv"));
    let resume = events
        .iter()
        .find(|e| e["kind"] == "session_resume")
        .unwrap_or_else(|| panic!("{events:#?}"));
    let d = &resume["detail"];
    assert!(d.contains("ended without stopping cleanly"), "{d}");
    assert!(d.contains("continues at step 2 (intake)"), "{d}");
    // The resumed process stopped cleanly: its stop is the last event.
    let last = events.last().unwrap();
    assert_eq!(last["kind"], "session_stop", "{events:#?}");
    assert_eq!(last["step"], "intake");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_source_that_ends_is_shown_as_a_fault_not_hidden() {
    if !tmux_available() {
        support::skip(
            "a_source_that_ends_is_shown",
            "tmux is not installed (apt-get install tmux)",
        );
        return;
    }
    let root = temp_root("tmux-fault");
    let mut t = Tmux::new("fault");
    // 3 s of frames, then the source ends (as a probe unplugged would).
    t.start(
        "run",
        &format!(
            "{BIN} run --protocol protocols/quick.toml --participant F1 \
             --source synthetic:frames=90 --sessions {}",
            root.display()
        ),
    );
    setup(&t);
    let s = t.wait_up_to(Duration::from_secs(30), "the fault", |s| {
        s.contains("SOURCE FAULT: source lost")
    });
    // The status line wraps where it likes: compare the words.
    let words = s.split_whitespace().collect::<Vec<_>>().join(" ");
    assert!(words.contains("the source ended"), "{s}");
    t.key("q");
    t.wait_for("Quit now?");
    t.key("y");
    let end = t.wait_for("SMG-EXITED");
    drop(t);
    assert!(end.contains("continue with: smg run --resume"), "{end}");
    let dir = root.join("sub-F1").join("ses-01");
    let events = read(&dir.join("events.csv"));
    assert!(
        events
            .lines()
            .any(|l| l.contains(",fault,") && l.contains("source lost")),
        "{events}"
    );
    let _ = std::fs::remove_dir_all(&root);
}
