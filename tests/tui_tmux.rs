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

mod support;

use support::store::TempRoot;

use support::tui_tmux::*;

#[test]
fn smg_run_records_a_session_in_tmux_quits_half_way_and_resumes_at_the_step() {
    if !tmux_available() {
        support::skip(
            "smg_run_records_a_session_in_tmux",
            "tmux is not installed (apt-get install tmux)",
        );
        return;
    }
    let root = TempRoot::unmade("tui-tmux");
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

    // Consent: the screen says y.
    let s = t.wait("the consent step", |s| {
        step_on_screen(s).is_some_and(|(k, _)| k == "consent")
    });
    assert!(help(&s).contains("y consent is signed"), "{s}");
    // In full ("dropped 0") or abbreviated ("drop 0") on a short line.
    assert!(
        s.contains("dropped 0") || s.contains("drop 0"),
        "dropped frames are shown:\n{s}"
    );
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
    assert!(s.contains("points tracked: "), "{s}");
    // The capture key comes once the engine has the calibration's first
    // tracked points (the tracker's status may show them a frame earlier).
    let s = t.wait("the capture key", |s| help(s).contains("c capture neutral"));
    assert!(help(&s).contains("c capture neutral"), "{s}");
    t.key("c");
    // The default 3 s hold: its countdown, then how it ended.
    t.wait_for("hold: neutral pose, keep still… 3");
    t.wait_for("hold: neutral pose, keep still… 1");
    let s = t.wait_for("captured: neutral");
    assert!(
        s.contains("hold: neutral captured from a steady hold"),
        "{s}"
    );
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
    // The codebook's columns; the attempt left half-way (one pose captured)
    // was never accepted.
    let mut lines = calibrations.lines();
    assert_eq!(
        lines.next(),
        Some(
            smg::session::records::CALIBRATIONS_HEADER
                .join(",")
                .as_str()
        ),
        "calibrations.csv: {calibrations}"
    );
    assert!(
        lines.all(|r| r.split(',').nth(10) != Some("true")),
        "no attempt was accepted before the quit: {calibrations}"
    );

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
