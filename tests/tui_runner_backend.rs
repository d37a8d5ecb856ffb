//! `RunnerBackend`, the terminal UI's backend over a session runner on its
//! own thread, on the quick protocol with the phantom and the simulated
//! participant (simulated clock, as fast as the CPU allows): refusals come
//! back from `send` with the engine's reason; the trial log the UI shows
//! (finished, interrupted and not-viable trials) is what the session's
//! trials.csv holds, and running trials are followed with their segment and
//! running error; the preview and point counts come through.

mod support;

use std::path::PathBuf;
use std::time::{Duration, Instant};
use support::store::TempRoot;

use smg::session::engine::{Action, SessionOutcome};
use smg::session::records::TrialStatus;
use smg::session::runner::{RunOutcome, RunnerHandle};
use smg::session::store::TRIALS_FILE;
use smg::sim::investigator::SimInvestigator;
use smg::sim::participant::Weakness;
use smg::sim::{new_demo_runner, read_table, DemoConfig};
use smg::tui::backend::SessionBackend;
use smg::tui::runner_backend::RunnerBackend;

const QUICK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/protocols/quick.toml");

fn root(name: &str) -> TempRoot {
    TempRoot::unmade(&format!("rb-{name}"))
}

#[test]
fn a_refused_action_comes_back_with_the_engine_reason_and_an_allowed_one_moves_on() {
    let dir = root("refused");
    let cfg = DemoConfig::new(QUICK, &dir, 5);
    let (runner, protocol) = new_demo_runner(&cfg).unwrap();
    let mut b = RunnerBackend::new(&protocol, RunnerHandle::spawn(runner));
    assert_eq!(b.snapshot().view.prompt.step_id, "consent");
    let err = b.send(Action::StartTrial).unwrap_err();
    assert!(!err.is_empty());
    assert!(err.contains("consent"), "{err}");
    b.poll();
    assert_eq!(b.snapshot().view.prompt.step_id, "consent");
    b.send(Action::Confirm).unwrap();
    let start = Instant::now();
    loop {
        b.poll();
        if b.snapshot().view.prompt.step_id != "consent" {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(10), "consent stays");
        std::thread::sleep(Duration::from_millis(5));
    }
    let s = b.snapshot();
    assert!(s.session_dir.unwrap().contains("sub-SIM01"));
    assert_eq!(b.stop().unwrap(), Some(RunOutcome::Stopped));
    assert_eq!(b.stop().unwrap(), None);
    assert!(b.send(Action::Confirm).is_err(), "a stopped runner refuses");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_trial_log_is_what_trials_csv_holds_and_running_trials_are_followed() {
    let dir = root("walk");
    let mut cfg = DemoConfig::new(QUICK, &dir, 3);
    cfg.preview = true;
    cfg.profile
        .weak
        .insert("EXT.prescribed".into(), Weakness::NotViable);
    let (runner, protocol) = new_demo_runner(&cfg).unwrap();
    let inv = SimInvestigator::new(&protocol, cfg.investigator.clone());
    let handle = RunnerHandle::spawn_with(runner, Some(Box::new(inv)));
    let mut b = RunnerBackend::new(&protocol, handle);

    let start = Instant::now();
    let mut running_seen = 0;
    let mut preview_seen = false;
    let mut points_seen = false;
    while b.runner_snapshot().finished.is_none() {
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "the session does not end"
        );
        b.poll();
        let s = b.snapshot();
        if let (Some(r), Some((id, run))) = (&s.trials.running, &b.runner_snapshot().view.running) {
            // One run number everywhere: the live panel's is the engine's
            // (the per-frame file's), with the elected 2-D placement.
            assert_eq!((&r.id, r.run), (id, *run));
            assert!(!r.id.placement.is_empty(), "{r:?}");
        }
        if let Some(r) = &s.trials.running {
            if r.id.task.is_none() && r.frames > 1 {
                assert!(!r.segment.is_empty(), "a 1-D frame has a segment: {r:?}");
                assert!(r.mae.is_some() && r.rmse.is_some(), "{r:?}");
                assert!(r.t_s >= 0.0 && r.t_s <= 10.5, "{r:?}");
                running_seen += 1;
            }
        }
        if let Some(p) = &s.preview {
            assert!(p.width <= 96 && p.height <= 96 && p.width > 0);
            assert_eq!(p.pixels.len(), p.width * p.height);
            preview_seen = true;
        }
        points_seen |= s.tracker.points_total > 0;
        std::thread::sleep(Duration::from_millis(3));
    }
    b.poll();
    assert_eq!(
        b.runner_snapshot().finished,
        Some(Ok(RunOutcome::Finished(SessionOutcome::Completed)))
    );
    assert!(running_seen > 0, "no running 1-D trial was followed");
    assert!(preview_seen && points_seen);

    let s = b.snapshot();
    let rows = read_table(
        &s.session_dir
            .as_ref()
            .map(PathBuf::from)
            .unwrap()
            .join(TRIALS_FILE),
    )
    .unwrap();
    let (nv, done): (Vec<_>, Vec<_>) = rows.iter().partition(|r| r["status"] == "not_viable");
    assert!(!nv.is_empty(), "EXT is not viable: {rows:?}");
    assert_eq!(s.trials.not_viable.len(), nv.len());
    assert!(s
        .trials
        .not_viable
        .iter()
        .any(|(id, _)| id.placement == "EXT"));
    assert_eq!(s.trials.finished.len(), done.len(), "{rows:?}");
    assert!(s.trials.running.is_none());
    for (t, row) in s.trials.finished.iter().zip(&done) {
        let sum = &t.summary;
        assert_eq!(sum.id.placement, row["placement"]);
        assert_eq!(sum.id.motion, row["motion"]);
        assert_eq!(sum.id.task.as_deref().unwrap_or(""), row["task"]);
        assert_eq!(sum.run, row["run"].parse::<u32>().unwrap());
        assert_eq!(sum.frames.to_string(), row["frames"]);
        if sum.status == TrialStatus::Complete {
            let e = sum.errors.as_ref().unwrap().overall.as_ref().unwrap();
            assert_eq!(e.mae, row["mae"].parse::<f64>().unwrap());
            assert_eq!(e.rmse, row["rmse"].parse::<f64>().unwrap());
        }
    }
    assert!(
        s.trials
            .finished
            .iter()
            .any(|t| t.summary.status == TrialStatus::Complete && t.summary.id.task.is_none()),
        "a complete 1-D trial"
    );
    drop(b);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue #15 item 1: a review page is committed all or nothing. Age 12 is
/// refused at commit; corrected to 34 and committed again, `surveys.csv`
/// holds one `cohort` row and one `age` row, not the refused page's too.
#[test]
fn a_refused_intake_commit_records_nothing_and_the_corrected_one_records_each_item_once() {
    use ratatui::crossterm::event::{KeyCode, KeyEvent};
    use smg::session::store::SURVEYS_FILE;
    use smg::tui::app::App;
    use smg::tui::style::Theme;

    let dir = root("commit");
    let cfg = DemoConfig::new(QUICK, &dir, 5);
    let (runner, protocol) = new_demo_runner(&cfg).unwrap();
    let b = RunnerBackend::new(&protocol, RunnerHandle::spawn(runner));
    let mut app = App::new(b, "SIM01", Some("uninjured".into()), Theme { color: false });
    let wait_for = |app: &mut App<RunnerBackend>, step: &str| {
        let start = Instant::now();
        while app.snap.view.prompt.step_id != step {
            assert!(start.elapsed() < Duration::from_secs(10), "never at {step}");
            app.backend.poll();
            app.refresh();
            std::thread::sleep(Duration::from_millis(5));
        }
    };
    let key = |app: &mut App<RunnerBackend>, k: KeyCode| {
        app.event(KeyEvent::from(k));
    };
    let type_age = |app: &mut App<RunnerBackend>, age: &str| {
        // Focus is on age (the cohort came from setup): Enter types it.
        key(app, KeyCode::Down);
        key(app, KeyCode::Enter);
        for _ in 0..4 {
            key(app, KeyCode::Backspace);
        }
        for c in age.chars() {
            key(app, KeyCode::Char(c));
        }
        key(app, KeyCode::Enter);
        key(app, KeyCode::Char('r'));
        key(app, KeyCode::Enter);
    };
    app.backend.send(Action::Confirm).unwrap();
    wait_for(&mut app, "intake");
    type_age(&mut app, "12");
    // Refused: at the field since issue 15 item 6 (the form shows why), or
    // at the commit; either way the session stays at intake.
    if let Some((is_err, msg)) = app.message.clone() {
        assert!(is_err && msg.contains("12 is outside"), "{msg}");
    }
    assert_eq!(app.snap.view.prompt.step_id, "intake");
    type_age(&mut app, "34");
    wait_for(&mut app, "intake_sam.sam");
    let dir_s = app.snap.session_dir.clone().unwrap();
    assert_eq!(app.backend.stop().unwrap(), Some(RunOutcome::Stopped));
    let rows = read_table(&PathBuf::from(dir_s).join(SURVEYS_FILE)).unwrap();
    let items: Vec<(&str, &str)> = rows
        .iter()
        .map(|r| (r["item"].as_str(), r["response"].as_str()))
        .collect();
    assert_eq!(items, [("cohort", "uninjured"), ("age", "34")], "{rows:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue #14 item 1: the trials the UI shows come from the runner, not from
/// a file the UI reads. A session stopped in the middle of its second trial
/// and resumed: the new runner's very first snapshot holds the first trial,
/// finished, and the second as interrupted, as trials.csv says, and none
/// running.
#[test]
fn a_resumed_runner_publishes_the_trials_the_folder_already_holds() {
    use smg::sim::{resume_demo_runner, run_demo_until};

    let dir = root("resume");
    let cfg = DemoConfig::new(QUICK, &dir, 7);
    let stopped = run_demo_until(&cfg, &mut |r| {
        let s = r.snapshot();
        s.trials.finished.len() == 1 && s.trials.running.as_ref().is_some_and(|t| t.frames > 5)
    })
    .unwrap();
    assert_eq!(stopped.outcome, RunOutcome::Stopped);
    let (runner, _, _) = resume_demo_runner(&stopped.dir, None).unwrap();
    let log = runner.snapshot().trials;
    let rows = read_table(&stopped.dir.join(TRIALS_FILE)).unwrap();
    assert_eq!(rows.len(), 2, "{rows:?}");
    assert_eq!(log.finished.len(), 2, "{log:?}");
    assert!(log.running.is_none());
    for (t, row) in log.finished.iter().zip(&rows) {
        assert_eq!(t.summary.id.placement, row["placement"]);
        assert_eq!(t.summary.id.motion, row["motion"]);
        assert_eq!(
            t.summary.run.to_string(),
            row["run"].trim_start_matches('0')
        );
        assert_eq!(t.summary.status.to_string(), row["status"]);
        assert_eq!(t.summary.frames.to_string(), row["frames"]);
    }
    assert_eq!(log.finished[0].summary.status, TrialStatus::Complete);
    assert_eq!(log.finished[1].summary.status, TrialStatus::Interrupted);
    drop(runner);
    let _ = std::fs::remove_dir_all(&dir);
}
