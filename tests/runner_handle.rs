//! The runner on a thread, as the terminal UI drives it: actions in through
//! `RunnerHandle::send`, snapshots (the engine's view, the runner's status
//! with the newest frame) out; refusals show in the status; a stop leaves
//! the session resumable.

#[path = "store_support.rs"]
mod store_support;

use std::time::{Duration, Instant};

use smg::session::engine::{Action, ActionKind, SessionOutcome};
use smg::session::runner::{RunOutcome, RunnerHandle, SourceState};
use smg::session::store::Manifest;
use smg::sim::investigator::SimInvestigator;
use smg::sim::{new_demo_runner, DemoConfig};
use store_support::TempRoot;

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
    assert!(m.current_step.unwrap().id.contains("calibrate"));
}
