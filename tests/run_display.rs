//! The session runner with the real participant's display under a private
//! Xvfb: the quick protocol's simulated session, the runner feeding a
//! `smg display` child that the display client started. Every trial's
//! `trials.csv` row carries its frame-to-screen latency; the display child
//! killed in the middle of the first trial neither stops the trial nor
//! loses a frame or a row, the picture comes back on the restarted child,
//! and the investigator's restart (the `D` key's call) brings it back
//! again. Without a display the latency cells stay empty.
//!
//! Skipped, loudly, when Xvfb is not installed.

mod support;

use support::store::TempRoot;

use std::sync::Arc;
use std::time::{Duration, Instant};

use smg::display::{DisplayClient, DisplayFeed, SpawnOptions};
use smg::session::engine::{Display, SessionOutcome};
use smg::session::runner::{RunOutcome, RunnerHandle};
use smg::session::store::TRIALS_FILE;
use smg::sim::investigator::SimInvestigator;
use smg::sim::{new_demo_runner, read_table, DemoConfig};
use support::display::{kill_pid, Shot, Xvfb, SMG};

const QUICK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/protocols/quick.toml");
const T: Duration = Duration::from_secs(20);
/// The 1-D track's grey (docs/display.md).
const TRACK: [u8; 3] = [70, 70, 70];

/// The 1-D task is on screen: most of the track's centre column (1280x720)
/// is the track's grey (the target ring and cursor cover a few of the
/// points sampled).
fn task_1d_shown(s: &Shot) -> Result<(), String> {
    let m = 0.06 * 720.0;
    let ys: Vec<f64> = (0..24).map(|i| m + 5.0 + i as f64 * 26.0).collect();
    let grey = ys.iter().filter(|&&y| s.at(640.0, y) == TRACK).count();
    if grey * 2 >= ys.len() {
        Ok(())
    } else {
        Err(format!(
            "{grey} of {} track points are track grey",
            ys.len()
        ))
    }
}

fn no_task_1d(s: &Shot) -> Result<(), String> {
    match task_1d_shown(s) {
        Ok(()) => Err("the 1-D task is still on screen".into()),
        Err(_) => Ok(()),
    }
}

fn in_trial(h: &RunnerHandle) -> bool {
    matches!(
        h.snapshot().view.display,
        Display::Task1d {
            target_y: Some(_),
            ..
        }
    )
}

fn wait(what: &str, timeout: Duration, ok: impl Fn() -> bool) {
    let end = Instant::now() + timeout;
    while !ok() {
        assert!(Instant::now() < end, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn trials_log_latency_and_a_display_killed_mid_trial_loses_nothing_and_comes_back() {
    let Some(x) = Xvfb::start("runner_with_display", 1280, 720) else {
        return;
    };
    let root = TempRoot::unmade("run-display");
    let mut cfg = DemoConfig::new(QUICK, &root, 5);
    // 1.5 times real time: 45 display states a second, a 10 s trial in
    // under 7 s, time enough for a new display process to come up in it.
    cfg.speed = Some(1.5);
    let (mut runner, protocol) = new_demo_runner(&cfg).unwrap();
    let dir = runner.store().dir().to_path_buf();
    let client = Arc::new(DisplayClient::spawn(SpawnOptions {
        program: SMG.into(),
        x_display: Some(x.display.clone()),
        screen: None,
        linger_s: None,
    }));
    client
        .wait_connected(T)
        .unwrap_or_else(|s| panic!("the display never came up: {s}"));
    runner
        .add_sink(Box::new(DisplayFeed::new(client.clone())))
        .unwrap();
    let inv = SimInvestigator::new(&protocol, cfg.investigator.clone());
    let h = RunnerHandle::spawn_with(runner, Some(Box::new(inv)));

    // The first trial runs and is on the participant's screen.
    wait("the first trial", Duration::from_secs(120), || in_trial(&h));
    x.wait_for("the 1-D task on screen", T, task_1d_shown);
    let first = h.snapshot().view.step.unwrap().id;

    // The display dies mid-trial.
    let pid = client.child_pid().expect("a display child runs");
    kill_pid(pid);
    x.wait_for("the screen empty after the kill", T, no_task_1d);
    // The client starts a new child; the picture comes back while the same
    // trial still runs.
    x.wait_for(
        "the picture back on the restarted display",
        T,
        task_1d_shown,
    );
    assert_ne!(client.child_pid(), Some(pid));
    assert!(client.counters().starts >= 2, "{:?}", client.counters());
    assert_eq!(
        h.snapshot().view.step.unwrap().id,
        first,
        "the trial went on through the display's death"
    );

    // The investigator's restart (the D key): a new child, the picture back.
    let before = client.counters().starts;
    client.restart();
    wait("the restarted display", T, || {
        client.counters().starts > before && client.status().is_connected()
    });
    x.wait_for("the picture after the investigator's restart", T, |s| {
        if in_trial(&h) {
            task_1d_shown(s)
        } else {
            Ok(())
        }
    });

    let outcome = h.join().unwrap();
    assert_eq!(outcome, RunOutcome::Finished(SessionOutcome::Completed));
    let trials = read_table(&dir.join(TRIALS_FILE)).unwrap();
    // No row lost: the quick protocol's two 1-D and two 2-D trials, all
    // complete, the 1-D ones with every frame of their 10 s at 30 fps.
    assert_eq!(trials.len(), 4, "{trials:#?}");
    for t in &trials {
        assert_eq!(t["status"], "complete", "{t:?}");
        let median: f64 = t["latency_median_ms"]
            .parse()
            .unwrap_or_else(|_| panic!("latency_median_ms in {t:?}"));
        let p99: f64 = t["latency_p99_ms"]
            .parse()
            .unwrap_or_else(|_| panic!("latency_p99_ms in {t:?}"));
        assert!(0.0 < median && median <= p99 && p99 < 2000.0, "{t:?}");
        println!(
            "{} {} {}: latency median {median:.1} ms, p99 {p99:.1} ms",
            t["placement"], t["motion"], t["task"]
        );
    }
    for t in trials.iter().filter(|t| t["task"].is_empty()) {
        assert_eq!(t["frames"], "300", "{t:?}");
    }
    drop(client);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn without_a_display_the_latency_cells_are_empty() {
    let root = TempRoot::unmade("run-nodisplay");
    let cfg = DemoConfig::new(QUICK, &root, 5);
    let r = smg::sim::run_demo(&cfg).unwrap();
    assert!(!r.trials.is_empty());
    for t in &r.trials {
        assert_eq!(t["latency_median_ms"], "", "{t:?}");
        assert_eq!(t["latency_p99_ms"], "", "{t:?}");
    }
    let _ = std::fs::remove_dir_all(&root);
}
