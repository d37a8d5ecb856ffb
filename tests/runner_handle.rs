//! The runner on a thread, as the terminal UI drives it: actions in through
//! `RunnerHandle::send`, snapshots (the engine's view, the runner's status
//! with the newest frame) out; refusals show in the status; a stop leaves
//! the session resumable.

mod support;

use std::time::{Duration, Instant};

use smg::session::engine::{Action, ActionKind, SessionOutcome};
use smg::session::runner::{RunOutcome, RunnerHandle, SourceState};
use smg::session::store::Manifest;
use smg::sim::investigator::SimInvestigator;
use smg::sim::{new_demo_runner, DemoConfig};
use support::store::TempRoot;

const QUICK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/protocols/quick.toml");

fn wait_for(
    handle: &RunnerHandle,
    what: &str,
    ok: impl Fn(&smg::session::runner::Snapshot) -> bool,
) {
    let deadline = Instant::now() + Duration::from_secs(120);
    while !ok(&handle.snapshot()) {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn a_handle_runs_the_session_on_a_thread_and_reports_snapshots() {
    let root = TempRoot::new("runner-handle");
    let mut cfg = DemoConfig::new(QUICK, root.path(), 2);
    cfg.preview = true;
    let (runner, protocol) = new_demo_runner(&cfg).unwrap();
    let inv = SimInvestigator::new(&protocol, cfg.investigator.clone());
    let handle = RunnerHandle::spawn_with(runner, Some(Box::new(inv)));
    // A skip without a reason is refused wherever it lands.
    assert!(handle.send(Action::Skip { reason: " ".into() }));
    wait_for(&handle, "frames with a preview", |s| {
        s.status.frames > 10 && s.status.preview.is_some()
    });
    let snap = handle.snapshot();
    let p = snap.status.preview.as_ref().unwrap();
    assert_eq!((p.width, p.height, p.pixels.len()), (256, 256, 256 * 256));
    assert_eq!(snap.status.source, SourceState::Running);
    assert!(snap.status.source_name.starts_with("synthetic:"));
    wait_for(&handle, "the end", |s| s.finished.is_some());
    let snap = handle.snapshot();
    assert_eq!(
        snap.finished,
        Some(Ok(RunOutcome::Finished(SessionOutcome::Completed)))
    );
    assert_eq!(snap.view.outcome, Some(SessionOutcome::Completed));
    let refused = snap.status.last_refused.expect("the skip was refused");
    assert_eq!(refused.action, ActionKind::Skip);
    assert!(snap.status.refusals >= 1);
    assert!(snap.status.frames > 1000);
    assert_eq!(
        handle.join().unwrap(),
        RunOutcome::Finished(SessionOutcome::Completed)
    );
}

#[test]
fn stopping_a_handle_leaves_the_session_in_progress() {
    let root = TempRoot::new("runner-stop");
    let cfg = DemoConfig::new(QUICK, root.path(), 2);
    let (runner, protocol) = new_demo_runner(&cfg).unwrap();
    let dir = runner.store().dir().to_path_buf();
    let inv = SimInvestigator::new(&protocol, cfg.investigator.clone());
    let handle = RunnerHandle::spawn_with(runner, Some(Box::new(inv)));
    wait_for(&handle, "a calibration", |s| {
        s.view.prompt.step_id.ends_with("calibrate") && s.status.points_selected > 0
    });
    handle.stop();
    assert_eq!(handle.join().unwrap(), RunOutcome::Stopped);
    let m: Manifest =
        serde_json::from_slice(&std::fs::read(dir.join("session.json")).unwrap()).unwrap();
    assert_eq!(serde_json::to_value(m.status).unwrap(), "in_progress");
    let step = m.current_step.unwrap().id;
    assert!(step.contains("calibrate"));
    // The stop is an event, after the run's frame counts.
    let events = std::fs::read_to_string(dir.join("events.csv")).unwrap();
    let rows: Vec<&str> = events.lines().collect();
    let n = rows.len();
    assert!(
        rows[n - 2].contains(",frame_stats,") && rows[n - 2].contains("scope=run"),
        "{events}"
    );
    assert!(rows[n - 2].contains("frames_dropped=0"), "{events}");
    assert!(
        !rows[n - 2].contains("ui_redraws"),
        "no UI, no redraw figures: {events}"
    );
    assert!(rows[n - 1].contains(",session_stop,"), "{events}");
    assert!(
        rows[n - 1].contains(&step) && rows[n - 1].contains("stop requested"),
        "{events}"
    );
}

#[test]
fn every_trial_and_the_session_end_have_their_frame_counts() {
    let root = TempRoot::new("runner-stats");
    let cfg = DemoConfig::new(QUICK, root.path(), 4);
    let (runner, protocol) = new_demo_runner(&cfg).unwrap();
    let dir = runner.store().dir().to_path_buf();
    let inv = SimInvestigator::new(&protocol, cfg.investigator.clone());
    let handle = RunnerHandle::spawn_with(runner, Some(Box::new(inv)));
    assert!(matches!(handle.join().unwrap(), RunOutcome::Finished(_)));
    let mut rd = csv::Reader::from_path(dir.join("events.csv")).unwrap();
    let rows: Vec<csv::StringRecord> = rd.records().map(Result::unwrap).collect();
    let kinds: Vec<&str> = rows.iter().map(|r| &r[2]).collect();
    let stats: Vec<&csv::StringRecord> = rows.iter().filter(|r| &r[2] == "frame_stats").collect();
    let trial_ends: Vec<&csv::StringRecord> =
        rows.iter().filter(|r| &r[2] == "trial_end").collect();
    assert!(!trial_ends.is_empty());
    for end in &trial_ends {
        let file = end[4].split(':').next().unwrap();
        let s = stats
            .iter()
            .find(|s| s[4].contains(&format!("scope=trial file={file} ")))
            .unwrap_or_else(|| panic!("frame_stats for {file}: {kinds:?}"));
        // Simulated clock, inline source: every frame received is tracked.
        let pairs: std::collections::BTreeMap<&str, &str> = s[4]
            .split_whitespace()
            .filter_map(|kv| kv.split_once('='))
            .collect();
        assert_eq!(
            pairs["frames_received"], pairs["frames_tracked"],
            "{:?}",
            &s[4]
        );
        assert_eq!(pairs["frames_dropped"], "0");
        let frames: u64 = pairs["frames_tracked"].parse().unwrap();
        let seconds: f64 = pairs["seconds"].parse().unwrap();
        assert!(frames > 0 && seconds > 0.0, "{:?}", &s[4]);
    }
    // The run's counts come just before the session's end.
    let end = kinds.iter().rposition(|k| *k == "session_end").unwrap();
    assert_eq!(kinds[end - 1], "frame_stats");
    assert!(
        rows[end - 1][4].starts_with("scope=run "),
        "{:?}",
        &rows[end - 1][4]
    );
    assert!(
        !kinds.contains(&"session_stop"),
        "a finished run does not stop"
    );
}

/// A runner that stops on an error publishes it in the last snapshot as
/// one line, each cause once (issue 21, item 10), the same line the
/// command line prints for the error `join` returns: here a per-frame file
/// of the first trial that something other than this session left in its
/// folder (nothing is overwritten, so the store takes run 02 and the
/// runner stops rather than number the trial wrongly).
#[test]
fn a_runner_error_is_published_as_one_line() {
    let root = TempRoot::new("runner-error");
    let cfg = DemoConfig::new(QUICK, root.path(), 2);
    let (runner, protocol) = new_demo_runner(&cfg).unwrap();
    let dir = runner.store().dir().to_path_buf();
    let ses = dir.file_name().unwrap().to_string_lossy().into_owned();
    let sub = dir
        .parent()
        .unwrap()
        .file_name()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    let squatter = dir.join(format!(
        "{sub}_{ses}_place-BIC_motion-prescribed_run-01_frames.csv"
    ));
    std::fs::write(&squatter, "not this session's\n").unwrap();
    let inv = SimInvestigator::new(&protocol, cfg.investigator.clone());
    let handle = RunnerHandle::spawn_with(runner, Some(Box::new(inv)));
    wait_for(&handle, "the runner's end", |s| s.finished.is_some());
    let shown = match handle.snapshot().finished {
        Some(Err(e)) => e,
        other => panic!("expected an error, got {other:?}"),
    };
    let err = handle.join().expect_err("the runner stopped on an error");
    assert_eq!(shown, smg::session::error_line::one_line(&err));
    assert!(!shown.contains('\n'), "{shown:?}");
    assert!(
        shown.starts_with(
            "session data: the engine numbers this trial run 1 but the store's next run is 2"
        ),
        "{shown}"
    );
    assert_eq!(shown.matches("run 1").count(), 1, "{shown}");
    // The squatter is untouched.
    assert_eq!(
        std::fs::read_to_string(&squatter).unwrap(),
        "not this session's\n"
    );
}
