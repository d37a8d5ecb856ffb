//! A session survives its scanner's sender going away mid-trial. A real
//! OpenIGTLink sender on loopback (IMAGE messages over TCP, like PlusServer)
//! streams the phantom, moved by the simulated participant, in real time;
//! the runner (real clock, recording on) reads it through `igtl://`, with
//! the simulated investigator deciding. The sender is killed (its sockets
//! closed abruptly) two seconds into the first trial, and restarted on the
//! same port after the runner's first reconnection attempt has failed.
//!
//! Checked: the run goes on (no error, it stops only when asked), the trial
//! is marked interrupted with the reason in `trials.csv` and `events.csv`,
//! its rows stay, the status told the investigator it was reconnecting,
//! the terminal UI showed the loss, the reconnecting and the need to
//! recalibrate, every reconnection attempt is an event, the source is opened again by
//! its URI, and the trial is redone as run 02 after a new calibration and
//! completes; both runs' recordings replay to their logged cursor exactly.
//! An investigator who tries to start the trial right after the reconnect
//! is refused by the engine (the mapping belongs to the lost stream).

mod support;

use std::collections::BTreeMap;
use std::io::Write;
use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use smg::frames::igtl::decode::encode::{message, timestamp, ImageSpec};
use smg::frames::synthetic::{SyntheticParams, SyntheticSource};
use smg::frames::{self, FrameSource, SourceUri};
use smg::protocol::PlanKind;
use smg::protocol::Protocol;
use smg::session::engine::{Action, ActionKind, Refused, View};
use smg::session::engine::{Engine, EngineOptions};
use smg::session::replay::{replay_session, Verdict};
use smg::session::runner::{
    Backoff, ClockMode, Decision, Investigator, Reconnect, Reopen, RunOutcome, Runner,
    RunnerHandle, RunnerOptions, Snapshot, SourceState, Status,
};
use smg::session::store::{NewSession, ProtocolRef, SourceRef, Store};
use smg::session::Label;
use smg::sim::investigator::{InvestigatorParams, SimInvestigator};
use smg::sim::participant::{Profile, SimParticipant};
use smg::sim::read_table;
use smg::tracking::params::TrackingParams;
use smg::tui::backend::SessionBackend;
use smg::tui::runner_backend::RunnerBackend;
use support::store::TempRoot;

const QUICK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/protocols/quick.toml");
const SIZE: usize = 256;

type Latest = Arc<Mutex<Option<(u64, f64, Vec<u8>)>>>;

/// The "scanner": renders the phantom at 30 frames/s of real time, as the
/// participant moves it, whether anyone is connected or not.
struct Camera {
    latest: Latest,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Camera {
    fn start(who: &SimParticipant) -> Camera {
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
        let latest: Latest = Arc::new(Mutex::new(None));
        let stop = Arc::new(AtomicBool::new(false));
        let (l, s) = (latest.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            let t0 = Instant::now();
            while !s.load(Ordering::Relaxed) {
                let (i, t, px) = src.next_pixels().expect("endless");
                let due = t0 + Duration::from_secs_f64(t);
                if let Some(d) = due.checked_duration_since(Instant::now()) {
                    std::thread::sleep(d);
                }
                *l.lock().unwrap() = Some((i, t, px.to_vec()));
            }
        });
        Camera {
            latest,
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

/// The OpenIGTLink sender: one client, the newest frame as an IMAGE
/// message whenever there is a new one. Killing it closes its sockets.
struct Sender {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<u64>>,
}

impl Sender {
    fn start(listener: TcpListener, latest: Latest) -> Sender {
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let thread = std::thread::spawn(move || {
            listener.set_nonblocking(true).unwrap();
            let mut stream: TcpStream = loop {
                if s.load(Ordering::Relaxed) {
                    return 0;
                }
                match listener.accept() {
                    Ok((c, _)) => break c,
                    Err(_) => std::thread::sleep(Duration::from_millis(10)),
                }
            };
            stream.set_nonblocking(false).unwrap();
            let mut last = None;
            let mut sent = 0;
            while !s.load(Ordering::Relaxed) {
                let frame = latest.lock().unwrap().clone();
                match frame {
                    Some((i, t, px)) if last != Some(i) => {
                        last = Some(i);
                        let img = ImageSpec::gray8(SIZE as u16, SIZE as u16, px);
                        let msg = message(
                            2,
                            "IMAGE",
                            "Image_Reference",
                            timestamp(1_700_000_000.0 + t),
                            &img.content(),
                            &[],
                        );
                        if stream.write_all(&msg).is_err() {
                            break;
                        }
                        sent += 1;
                    }
                    _ => std::thread::sleep(Duration::from_millis(3)),
                }
            }
            sent
            // The stream and the listener close here, abruptly.
        });
        Sender {
            stop,
            thread: Some(thread),
        }
    }

    /// Kills the sender; returns the frames it sent.
    fn kill(mut self) -> u64 {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().unwrap().join().unwrap()
    }
}

impl Drop for Sender {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The simulated investigator, except that right after the reconnect, at
/// the interrupted trial, it tries to start the trial before anything
/// else: the engine must refuse (the mapping belongs to the lost stream).
struct Impatient {
    inner: SimInvestigator,
    tried: bool,
    refusal: Arc<Mutex<Option<String>>>,
}

impl Investigator for Impatient {
    fn decide(&mut self, view: &View, status: &Status) -> Decision {
        let at_trial = matches!(
            view.step.as_ref().map(|s| &s.kind),
            Some(PlanKind::Trial { .. })
        );
        if !self.tried
            && at_trial
            && status.reconnects >= 1
            && status.source == SourceState::Running
        {
            self.tried = true;
            return Decision::Act(Action::StartTrial);
        }
        self.inner.decide(view, status)
    }

    fn refused(&mut self, r: &Refused) {
        if r.action == ActionKind::StartTrial {
            *self.refusal.lock().unwrap() = Some(r.to_string());
        }
        self.inner.refused(r);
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
fn killing_the_sender_mid_trial_interrupts_it_and_the_session_reconnects_and_redoes_it() {
    let root = TempRoot::new("reconnect");
    let protocol = Protocol::from_file(Path::new(QUICK)).unwrap();
    // Both runs are replayed below: exact for the paper's tracker.
    let tracking = TrackingParams::for_config(smg::tracking::TrackerConfig::Paper);
    let seed = protocol.seed();

    let who = SimParticipant::new(Profile::skilled(5), 0.0);
    let camera = Camera::start(&who);
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let sender = Sender::start(listener, camera.latest.clone());
    let uri = SourceUri::parse(&format!("igtl://127.0.0.1:{port}")).unwrap();

    let new = NewSession {
        participant: Label::new("REC01").unwrap(),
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
    let refusal = Arc::new(Mutex::new(None));
    let inv = Impatient {
        inner: SimInvestigator::new(&protocol, InvestigatorParams::default()),
        tried: false,
        refusal: refusal.clone(),
    };
    // The terminal UI's backend over the runner: what the investigator
    // sees (its fault line) is collected on every look.
    let mut ui = RunnerBackend::new(
        &protocol,
        RunnerHandle::spawn_with(runner, Some(Box::new(inv))),
    );
    let mut shown: Vec<String> = Vec::new();
    let mut look = |ui: &mut RunnerBackend| -> Snapshot {
        ui.poll();
        if let Some(f) = ui.snapshot().source.fault {
            if shown.last() != Some(&f) {
                shown.push(f);
            }
        }
        let s = ui.runner_snapshot().clone();
        assert!(s.finished.is_none(), "the runner ended: {:?}", s.finished);
        s
    };

    // The first trial runs for two seconds; then the sender is killed.
    wait_for("the first trial", Duration::from_secs(120), || {
        look(&mut ui);
        events(&dir).iter().any(|e| e["kind"] == "trial_start")
    });
    std::thread::sleep(Duration::from_secs(2));
    let sent = sender.kill();
    assert!(sent > 100, "{sent} frames sent before the kill");

    // The investigator is told: the status says lost, and reconnecting.
    let mut told = String::new();
    wait_for(
        "a failed reconnection attempt",
        Duration::from_secs(30),
        || {
            let s = look(&mut ui).status;
            if let SourceState::Lost(why) = &s.source {
                told = why.clone();
            }
            s.reconnect_attempts >= 1
        },
    );
    assert!(
        told.contains("reconnecting: attempt 1 failed"),
        "status while lost: {told:?}"
    );

    // The sender comes back on the same port; the runner reconnects.
    let listener = TcpListener::bind(("127.0.0.1", port)).unwrap();
    let sender = Sender::start(listener, camera.latest.clone());
    wait_for("the reconnection", Duration::from_secs(30), || {
        let s = look(&mut ui).status;
        s.reconnects == 1 && s.source == SourceState::Running
    });

    // The trial is redone as run 02, after a new calibration.
    let trials = || read_table(&dir.join("trials.csv")).unwrap();
    wait_for(
        "run 02 of the first trial",
        Duration::from_secs(150),
        || {
            look(&mut ui);
            trials()
                .iter()
                .any(|t| t["placement"] == "BIC" && t["run"] == "02" && t["status"] == "complete")
        },
    );
    assert_eq!(ui.stop().unwrap(), Some(RunOutcome::Stopped));
    // The UI said the source was lost, that it was reconnecting, and then
    // that the tracker needs a new calibration.
    let said = |what: &str| shown.iter().any(|f| f.contains(what));
    // A killed sender reads either as an error or as the stream's end,
    // depending on when the kernel closes the socket; both name the source.
    assert!(
        shown
            .iter()
            .any(|f| f.starts_with("source lost: ") && f.contains("igtl://127.0.0.1:")),
        "{shown:#?}"
    );
    assert!(said("reconnecting: attempt 1 failed"), "{shown:#?}");
    assert!(
        said("source reconnected: the tracker lost its points; recalibrate"),
        "{shown:#?}"
    );
    drop(sender);
    drop(camera);

    let t = trials();
    let run1 = t
        .iter()
        .find(|t| t["placement"] == "BIC" && t["run"] == "01")
        .expect("run 01 row");
    assert_eq!(run1["status"], "interrupted");
    assert!(run1["reason"].starts_with("source lost: "), "{run1:?}");
    let rows1: usize = run1["frames"].parse().unwrap();
    assert!((30..300).contains(&rows1), "run 01 kept {rows1} rows");
    // The rows already written stay.
    let f1 = dir.join(&run1["frames_file"]);
    assert_eq!(
        std::fs::read_to_string(&f1).unwrap().lines().count(),
        rows1 + 1
    );

    let ev = events(&dir);
    let details = |kind: &str| -> Vec<String> {
        ev.iter()
            .filter(|e| e["kind"] == kind)
            .map(|e| e["detail"].clone())
            .collect()
    };
    let faults = details("fault");
    assert!(
        faults
            .iter()
            .any(|d| d.starts_with("source lost: ") && d.contains("igtl://127.0.0.1:")),
        "{faults:#?}"
    );
    let failed: Vec<&String> = faults
        .iter()
        .filter(|d| d.starts_with("reconnect attempt "))
        .collect();
    assert!(!failed.is_empty(), "{faults:#?}");
    assert!(
        failed[0].starts_with(&format!(
            "reconnect attempt 1 to igtl://127.0.0.1:{port} failed:"
        )) && failed[0].ends_with("next attempt in 1.0 s"),
        "{}",
        failed[0]
    );
    let back: Vec<&String> = faults
        .iter()
        .filter(|d| d.starts_with("reconnected to igtl://"))
        .collect();
    assert_eq!(back.len(), 1, "{faults:#?}");
    assert!(
        back[0].contains(&format!("at attempt {}", failed.len() + 1)),
        "{}",
        back[0]
    );
    assert!(details("trial_end")
        .iter()
        .any(|d| d.ends_with("_run-01_frames.csv: interrupted")));
    assert!(details("decision")
        .iter()
        .any(|d| d.starts_with("recalibrate")));
    // The engine, not only the UI, refused a trial on the old mapping.
    let refused = refusal.lock().unwrap().clone().expect("StartTrial refused");
    assert!(
        refused.contains("start trial refused")
            && refused.contains("the source was lost")
            && refused.contains("recalibrate"),
        "{refused}"
    );
    // Only one start of the first trial before the new calibration was
    // accepted: run 01's.
    let decisions: Vec<&String> = ev
        .iter()
        .filter(|e| e["kind"] == "decision")
        .map(|e| &e["detail"])
        .collect();
    let recal = decisions
        .iter()
        .position(|d| d.starts_with("recalibrate"))
        .unwrap();
    let accepted = recal
        + decisions[recal..]
            .iter()
            .position(|d| d.starts_with("accept calibration"))
            .expect("a new calibration accepted");
    let starts_before = decisions[..accepted]
        .iter()
        .filter(|d| d.starts_with("start trial"))
        .count();
    assert_eq!(starts_before, 1, "{decisions:#?}");

    // Both runs were recorded, and replay to their logged cursor exactly.
    for run in ["run-01", "run-02"] {
        let r = replay_session(&dir, Some(&format!("place-BIC_motion-prescribed_{run}"))).unwrap();
        assert_eq!(r.len(), 1);
        assert_eq!(r[0].verdict, Verdict::Identical, "{}", r[0].summary());
        assert!(r[0].compared > 20, "{}", r[0].summary());
    }
}
