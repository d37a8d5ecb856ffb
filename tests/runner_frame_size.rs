//! The scanner's image size changing mid-trial (a depth change) is a fault
//! of the session, not a stretched image (issue 21, item 7). A real
//! OpenIGTLink sender, pyigtl's server (tests/peers/igtl_server.py, fed
//! live frames on stdin), streams the phantom as the simulated participant
//! moves it, 256x256, in real time; the runner (real clock, recording on,
//! reconnection on) reads it through `igtl://` with the simulated
//! investigator deciding. A second into the first trial the sender's
//! frames become 192x160.
//!
//! Checked: the trial is marked interrupted with the reason naming both
//! sizes; the rows tracked before the change stay on disk and none after
//! it; the investigator is told (the terminal UI's fault line) that the
//! source was lost for the format change and then that it must
//! recalibrate; the source is opened again (a new stream at the new size);
//! the engine requires a new calibration (the investigator's next decision
//! is to recalibrate, and the view is at a calibration step); the session
//! goes on, and stopping it leaves it in progress, resumable, its lock
//! released.

mod support;

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::process::ChildStdin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use smg::frames::synthetic::{SyntheticParams, SyntheticSource};
use smg::frames::{self, FrameSource, SourceUri};
use smg::protocol::Protocol;
use smg::session::engine::{Engine, EngineOptions};
use smg::session::runner::{
    Backoff, ClockMode, Reconnect, Reopen, RunOutcome, Runner, RunnerHandle, RunnerOptions,
    SourceState,
};
use smg::session::store::{Manifest, NewSession, ProtocolRef, SourceRef, Store};
use smg::session::Label;
use smg::sim::investigator::{InvestigatorParams, SimInvestigator};
use smg::sim::participant::{Profile, SimParticipant};
use smg::sim::read_table;
use smg::tracking::params::TrackingParams;
use smg::tui::backend::SessionBackend;
use smg::tui::runner_backend::RunnerBackend;
use support::pyigtl::{live_frame, Peer};
use support::store::TempRoot;

const QUICK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/protocols/quick.toml");
const SIZE: usize = 256;
/// The frame after the change: a crop of the phantom's top left.
const NEW: (usize, usize) = (192, 160);

/// The "scanner": renders the phantom at 30 frames/s of real time as the
/// participant moves it and writes each frame to the sender's stdin, at
/// 256x256 until `deeper` is set, then cropped to 192x160.
struct Camera {
    deeper: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Camera {
    fn start(who: &SimParticipant, mut to_sender: ChildStdin) -> Camera {
        let params = SyntheticParams {
            seed: 5,
            fps: 30.0,
            frames: 1_000_000_000,
            width: SIZE,
            height: SIZE,
            amp: 12.0,
            noise: 6.0,
            dof: 1,
            ..SyntheticParams::default()
        };
        let mut src = SyntheticSource::with_script(params, who.pose_fn());
        let deeper = Arc::new(AtomicBool::new(false));
        let stop = Arc::new(AtomicBool::new(false));
        let (d, s) = (deeper.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            let t0 = Instant::now();
            while !s.load(Ordering::Relaxed) {
                let (_, t, px) = src.next_pixels().expect("endless");
                let due = t0 + Duration::from_secs_f64(t);
                if let Some(w) = due.checked_duration_since(Instant::now()) {
                    std::thread::sleep(w);
                }
                let msg = if d.load(Ordering::Relaxed) {
                    let crop: Vec<u8> = px
                        .chunks(SIZE)
                        .take(NEW.1)
                        .flat_map(|row| row[..NEW.0].iter().copied())
                        .collect();
                    live_frame(NEW.0, NEW.1, &crop)
                } else {
                    live_frame(SIZE, SIZE, px)
                };
                if to_sender.write_all(&msg).is_err() {
                    return;
                }
            }
            // Dropping stdin ends the sender.
        });
        Camera {
            deeper,
            stop,
            thread: Some(thread),
        }
    }
}

impl Drop for Camera {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn wait_for(what: &str, timeout: Duration, mut ok: impl FnMut() -> bool) {
    let until = Instant::now() + timeout;
    while !ok() {
        assert!(Instant::now() < until, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn events(dir: &Path) -> Vec<BTreeMap<String, String>> {
    read_table(&dir.join("events.csv")).unwrap()
}

#[test]
fn a_frame_size_change_mid_trial_interrupts_it_and_requires_a_new_calibration() {
    let root = TempRoot::new("frame-size");
    let protocol = Protocol::from_file(Path::new(QUICK)).unwrap();
    let tracking = TrackingParams::for_config(smg::tracking::TrackerConfig::Paper);
    let seed = protocol.seed();

    let who = SimParticipant::new(Profile::skilled(5), 0.0);
    let (peer, stdin) = Peer::start_live(&[]);
    let camera = Camera::start(&who, stdin);
    let uri = SourceUri::parse(&format!("igtl://127.0.0.1:{}", peer.port)).unwrap();

    let new = NewSession {
        participant: Label::new("DEPTH01").unwrap(),
        cohort: "sci".into(),
        investigator: "simulated".into(),
        protocol: ProtocolRef::from_file(Path::new(QUICK)).unwrap(),
        source: SourceRef {
            uri: uri.to_string(),
            roi: None,
        },
        tracking: serde_json::to_value(&tracking).unwrap(),
        seeds: BTreeMap::from([("trajectory".to_string(), seed)]),
        trial_segments: protocol.trial_segment_ids(seed),
        started_at: chrono::Utc::now(),
    };
    let store = Store::create(root.path(), new).unwrap();
    let dir = store.dir().to_path_buf();
    let engine = Engine::new(&protocol, seed, EngineOptions::from_tracking(&tracking));
    let open = {
        let uri = uri.clone();
        move || -> Result<Box<dyn FrameSource>, String> {
            frames::open_working(&uri, None, SIZE as i32, SIZE as i32)
                .map(|s| Box::new(s) as Box<dyn FrameSource>)
                .map_err(|e| e.to_string())
        }
    };
    let source = open().unwrap();
    let reopen: Reopen = Box::new(open);
    let options = RunnerOptions {
        clock: ClockMode::Real,
        tracking,
        simulated: true,
        record: true,
        ..RunnerOptions::default()
    };
    let mut runner = Runner::with_reconnect(
        engine,
        store,
        source,
        options,
        Reconnect {
            reopen,
            backoff: Backoff::default(),
        },
    )
    .unwrap();
    let w = who.clone();
    runner.set_view_hook(Box::new(move |v| w.observe(v)));
    let inv = SimInvestigator::new(
        &protocol,
        InvestigatorParams {
            settle_s: 0.5,
            practice_s: 0.5,
            ..InvestigatorParams::default()
        },
    );
    let mut ui = RunnerBackend::new(
        &protocol,
        RunnerHandle::spawn_with(runner, Some(Box::new(inv))),
    );
    let shown: Arc<Mutex<Vec<String>>> = Arc::default();
    let look = |ui: &mut RunnerBackend| {
        ui.poll();
        if let Some(f) = ui.snapshot().source.fault {
            let mut s = shown.lock().unwrap();
            if s.last() != Some(&f) {
                s.push(f);
            }
        }
        let s = ui.runner_snapshot().clone();
        assert!(s.finished.is_none(), "the runner ended: {:?}", s.finished);
        s
    };

    wait_for("the first trial", Duration::from_secs(90), || {
        look(&mut ui);
        events(&dir).iter().any(|e| e["kind"] == "trial_start")
    });
    std::thread::sleep(Duration::from_secs(1));
    camera.deeper.store(true, Ordering::Relaxed);

    // The source is lost for the change, then opened again at the new size.
    wait_for("the reconnection", Duration::from_secs(30), || {
        let s = look(&mut ui).status;
        s.reconnects == 1 && s.source == SourceState::Running
    });
    // The engine sends the investigator back to calibrate.
    wait_for("the recalibration", Duration::from_secs(30), || {
        let s = look(&mut ui);
        s.view.prompt.step_id.ends_with("calibrate")
            && events(&dir)
                .iter()
                .any(|e| e["kind"] == "decision" && e["detail"].starts_with("recalibrate"))
    });
    assert_eq!(ui.stop().unwrap(), Some(RunOutcome::Stopped));
    drop(ui);
    drop(camera);
    let _ = peer.finish();

    let change = format!(
        "the frame format changed mid-stream, from {SIZE}x{SIZE} CV_8UC1 to {}x{} CV_8UC1",
        NEW.0, NEW.1
    );
    // The investigator was told: lost for the change, then recalibrate.
    let shown = shown.lock().unwrap().clone();
    assert!(
        shown
            .iter()
            .any(|f| f.starts_with("source lost: ") && f.contains(&change)),
        "{shown:#?}"
    );
    assert!(
        shown
            .iter()
            .any(|f| f.contains("source reconnected: the tracker lost its points; recalibrate")),
        "{shown:#?}"
    );

    // The trial is marked, with the reason; its rows so far stay.
    let trials = read_table(&dir.join("trials.csv")).unwrap();
    let run1 = trials
        .iter()
        .find(|t| t["placement"] == "BIC" && t["run"] == "01")
        .expect("run 01 row");
    assert_eq!(run1["status"], "interrupted", "{run1:?}");
    assert!(
        run1["reason"].starts_with("source lost: ") && run1["reason"].contains(&change),
        "{run1:?}"
    );
    let rows: usize = run1["frames"].parse().unwrap();
    let text = std::fs::read_to_string(dir.join(&run1["frames_file"])).unwrap();
    assert_eq!(text.lines().count(), rows + 1, "{}", run1["frames_file"]);
    assert!((10..200).contains(&rows), "run 01 kept {rows} rows");

    // Every row was tracked before the fault: none from the new stream.
    let ev = events(&dir);
    let fault = ev
        .iter()
        .find(|e| e["kind"] == "fault" && e["detail"].contains(&change))
        .unwrap_or_else(|| panic!("no fault event naming the change: {ev:#?}"));
    let fault_t: f64 = fault["t_s"].parse().unwrap();
    let frames = read_table(&dir.join(&run1["frames_file"])).unwrap();
    let last_t: f64 = frames.last().unwrap()["t_s"].parse().unwrap();
    assert!(
        last_t <= fault_t,
        "a row at {last_t} s after the fault at {fault_t} s"
    );
    assert!(
        ev.iter()
            .any(|e| e["kind"] == "fault"
                && e["detail"].starts_with(&format!("reconnected to {uri}"))),
        "{ev:#?}"
    );
    // No trial started again before a new calibration.
    let after: Vec<&String> = ev
        .iter()
        .skip_while(|e| !std::ptr::eq(*e, fault))
        .filter(|e| e["kind"] == "decision")
        .map(|e| &e["detail"])
        .collect();
    assert!(
        !after.iter().any(|d| d.starts_with("start trial")),
        "{after:#?}"
    );

    // Stopped, the session stays in progress and resumable, unlocked.
    let m: Manifest =
        serde_json::from_slice(&std::fs::read(dir.join("session.json")).unwrap()).unwrap();
    assert_eq!(serde_json::to_value(m.status).unwrap(), "in_progress");
    assert!(!dir.join(".lock").exists(), "the lock is left");
    assert!(
        ev.last().unwrap()["kind"] == "session_stop",
        "{:?}",
        ev.last()
    );
}
