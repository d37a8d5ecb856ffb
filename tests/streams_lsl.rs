//! `smg demo --lsl` against a real LSL peer: pylsl from PyPI, in a virtual
//! environment the test creates once under `target/pylsl-venv`; the liblsl
//! its wheel bundles is also the one smg loads (`SMG_LIBLSL`). The inlet
//! (tests/peers/lsl_inlet.py) resolves both outlets by name and receives
//! every sample of a quick-protocol demo: one per tracked frame, those
//! during the trials equal (as float32) to the per-frame CSVs' rows, the
//! markers equal to `events.csv`'s rows, timestamps increasing. Without
//! python3's venv or PyPI the test skips (fails under SMG_REQUIRE_ALL=1).

mod support;

use support::store::TempRoot;

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use support::streams::*;

const TEST: &str = "streams_lsl";

/// The peers resolve smg's outlets by name (`smg_control`, `smg_markers`):
/// two tests streaming at once would each see the other's. One at a time.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// The venv's python with pylsl, and pylsl's liblsl; created on first use.
fn venv() -> Result<(PathBuf, PathBuf), String> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/pylsl-venv");
    let py = dir.join("bin/python");
    let lib = |py: &Path| -> Option<PathBuf> {
        let o = Command::new(py)
            .args([
                "-c",
                "import os, pylsl; print(os.path.join(os.path.dirname(pylsl.__file__), 'lib', 'liblsl.so'))",
            ])
            .output()
            .ok()?;
        let p = PathBuf::from(String::from_utf8_lossy(&o.stdout).trim());
        (o.status.success() && p.exists()).then_some(p)
    };
    if let Some(l) = lib(&py) {
        return Ok((py, l));
    }
    let run = |cmd: &mut Command, what: &str| -> Result<(), String> {
        let o = cmd
            .output()
            .map_err(|e| format!("{what}: cannot run it: {e}"))?;
        if o.status.success() {
            Ok(())
        } else {
            Err(format!(
                "{what} failed ({}): {}",
                o.status,
                String::from_utf8_lossy(&o.stderr)
                    .lines()
                    .last()
                    .unwrap_or("")
            ))
        }
    };
    let _ = std::fs::remove_dir_all(&dir);
    run(
        Command::new("python3").args(["-m", "venv"]).arg(&dir),
        "python3 -m venv target/pylsl-venv (Debian: apt-get install python3-venv)",
    )?;
    run(
        Command::new(dir.join("bin/pip")).args([
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "pylsl>=1.16,<2",
        ]),
        "pip install pylsl (into target/pylsl-venv; needs PyPI)",
    )?;
    lib(&py)
        .map(|l| (py, l))
        .ok_or_else(|| "target/pylsl-venv: pylsl has no bundled liblsl.so".to_string())
}

#[test]
fn a_pylsl_inlet_receives_every_sample_and_marker_of_a_demo() {
    let _one = one_at_a_time();
    let (py, liblsl) = match venv() {
        Ok(v) => v,
        Err(why) => return skip_or_fail(TEST, &why),
    };
    let root = TempRoot::unmade("streams-lsl");
    let mut inlet = Command::new(&py)
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/lsl_inlet.py"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_smg"))
        .env("SMG_LIBLSL", &liblsl)
        .args(["demo", "--headless", "--protocol", "protocols/quick.toml"])
        .arg("--sessions")
        .arg(&root)
        .args(["--lsl", "--lsl-wait", "30"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    writeln!(inlet.stdin.take().unwrap(), "END").unwrap();
    let lines: Vec<String> = BufReader::new(inlet.stdout.take().unwrap())
        .lines()
        .map(Result::unwrap)
        .collect();
    assert!(inlet.wait().unwrap().success(), "{lines:?}");
    assert_eq!(
        lines.first().map(String::as_str),
        Some("READY"),
        "{lines:?}"
    );
    let got: serde_json::Value = serde_json::from_str(lines.last().unwrap()).unwrap();

    let dir = session_dir(&root);
    let events = events(&dir);
    let ses = dir.file_name().unwrap().to_str().unwrap();

    // The signal stream's description.
    let info = &got["control"]["info"];
    assert_eq!(info["type"], "Control");
    assert_eq!(info["nominal_srate"], 30.0);
    assert_eq!(info["channel_count"], 6, "quick.toml has 2-DOF tasks");
    assert_eq!(
        info["labels"],
        serde_json::json!([
            "cursor_y",
            "cursor_x",
            "target_y",
            "target_x",
            "points_in_use",
            "confidence"
        ])
    );
    assert_eq!(
        info["units"],
        serde_json::json!([
            "screen_fraction",
            "screen_fraction",
            "screen_fraction",
            "screen_fraction",
            "count",
            "fraction"
        ])
    );
    assert_eq!(info["participant"], "SIM01");
    assert_eq!(info["session"], ses);
    assert_eq!(info["source_id"], format!("smg-sub-SIM01-{ses}-control"));
    assert_eq!(got["markers"]["info"]["type"], "Markers");

    // Every tracked frame, timestamps increasing.
    let samples = got["control"]["samples"].as_array().unwrap();
    let tracked = run_stat(&events, "frames_tracked");
    assert_eq!(run_stat(&events, "lsl_dropped"), 0);
    assert_eq!(
        samples.len() as u64,
        tracked,
        "one sample per tracked frame"
    );
    let f = |x: &serde_json::Value| x.as_f64().map_or(f32::NAN, |v| v as f32);
    let mut last = f64::NEG_INFINITY;
    let mut in_trials = Vec::new();
    for s in samples {
        let t = s[0].as_f64().unwrap();
        assert!(t > last, "timestamps increase: {t} after {last}");
        last = t;
        let v: Vec<f32> = s[1].as_array().unwrap().iter().map(f).collect();
        if !v[2].is_nan() {
            // target_y, cursor_y, target_x, cursor_x, points_ok
            in_trials.push([v[2], v[0], v[3], v[1], v[4]]);
        }
    }
    let rows = frame_rows(&dir, &events);
    assert!(rows.len() > 500, "{} rows", rows.len());
    assert_eq!(in_trials.len(), rows.len(), "samples with a target = rows");
    for (i, (a, b)) in in_trials.iter().zip(&rows).enumerate() {
        let same32 = |x: f32, y: f64| (x.is_nan() && y.is_nan()) || x == y as f32;
        assert!(
            a.iter().zip(b).all(|(x, y)| same32(*x, *y)),
            "row {i}: sample {a:?} vs csv {b:?}"
        );
    }

    // The markers are events.csv's rows, in order, stamped increasingly.
    let markers = got["markers"]["samples"].as_array().unwrap();
    assert_eq!(markers.len(), events.len());
    let mut last = f64::NEG_INFINITY;
    for (m, e) in markers.iter().zip(&events) {
        let t = m[0].as_f64().unwrap();
        assert!(t >= last);
        last = t;
        let v: serde_json::Value = serde_json::from_str(m[1][0].as_str().unwrap()).unwrap();
        assert_eq!(v["kind"], e.kind.as_str());
        assert_eq!(v["step"], e.step.as_str());
        assert_eq!(v["detail"], e.detail.as_str());
        assert!((v["t_s"].as_f64().unwrap() - e.t_s).abs() < 1e-9);
    }
    let sync = events.iter().find(|e| e.kind == "clock_sync").unwrap();
    assert!(
        sync.detail.starts_with("clock=lsl lsl_s="),
        "{}",
        sync.detail
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn without_liblsl_lsl_is_one_line_before_anything_is_made() {
    let root = TempRoot::unmade("streams-nolsl");
    let out = Command::new(env!("CARGO_BIN_EXE_smg"))
        .env("SMG_LIBLSL", "/nonexistent/liblsl.so")
        .args(["demo", "--headless", "--protocol", "protocols/quick.toml"])
        .arg("--sessions")
        .arg(&root)
        .arg("--lsl")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains("SMG_LIBLSL=/nonexistent/liblsl.so") && err.contains("pip install pylsl"),
        "{err}"
    );
    assert!(
        !root.exists(),
        "no session folder without the streams asked for"
    );
}

/// The inlet peer, started; `finish` ends it and returns its JSON.
struct Inlet(std::process::Child);

impl Inlet {
    fn start(py: &Path) -> Inlet {
        Inlet(
            Command::new(py)
                .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/lsl_inlet.py"))
                .stdin(Stdio::piped())
                .stdout(Stdio::piped())
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        )
    }
    fn finish(mut self) -> serde_json::Value {
        writeln!(self.0.stdin.take().unwrap(), "END").unwrap();
        let lines: Vec<String> = BufReader::new(self.0.stdout.take().unwrap())
            .lines()
            .map(Result::unwrap)
            .collect();
        assert!(self.0.wait().unwrap().success(), "{lines:?}");
        assert_eq!(
            lines.first().map(String::as_str),
            Some("READY"),
            "{lines:?}"
        );
        serde_json::from_str(lines.last().unwrap()).unwrap()
    }
}

impl Drop for Inlet {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A demo stopped mid-trial (SIGTERM) and resumed: both processes publish
/// the same `source_id`s, so LabRecorder re-attaches to the resumed
/// streams, and each writes its own `clock_sync` event, the second after
/// the `session_resume`.
#[test]
fn a_resumed_demo_keeps_its_source_ids_and_logs_a_second_clock_sync() {
    let _one = one_at_a_time();
    let (py, liblsl) = match venv() {
        Ok(v) => v,
        Err(why) => return skip_or_fail("streams_lsl_resume", &why),
    };
    let root = TempRoot::unmade("streams-lsl-res");
    let dir = root.join("sub-SIM01").join("ses-01");
    let first = dir.join("sub-SIM01_ses-01_place-BIC_motion-prescribed_run-01_frames.csv");
    let rows = |p: &Path| std::fs::read_to_string(p).map_or(0, |t| t.lines().count());

    let inlet = Inlet::start(&py);
    let mut demo = Command::new(env!("CARGO_BIN_EXE_smg"))
        .env("SMG_LIBLSL", &liblsl)
        .args(["demo", "--headless", "--protocol", "protocols/quick.toml"])
        .args(["--speed", "3", "--lsl", "--lsl-wait", "30", "--sessions"])
        .arg(&root)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while rows(&first) < 30 {
        assert!(
            std::time::Instant::now() < deadline,
            "the trial never started"
        );
        assert!(demo.try_wait().unwrap().is_none(), "the demo ended early");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let st = Command::new("kill")
        .args(["-s", "TERM", &demo.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    assert_eq!(demo.wait().unwrap().code(), Some(143));
    let before = inlet.finish();

    let inlet = Inlet::start(&py);
    let out = Command::new(env!("CARGO_BIN_EXE_smg"))
        .env("SMG_LIBLSL", &liblsl)
        .args([
            "demo",
            "--headless",
            "--lsl",
            "--lsl-wait",
            "30",
            "--resume",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let after = inlet.finish();

    for stream in ["control", "markers"] {
        let id = &before[stream]["info"]["source_id"];
        assert_eq!(id, &format!("smg-sub-SIM01-ses-01-{stream}"), "{before}");
        assert_eq!(&after[stream]["info"]["source_id"], id, "{after}");
    }
    // The resumed process streamed the rest: samples and its own markers.
    assert!(!after["control"]["samples"].as_array().unwrap().is_empty());

    let events = events(&dir);
    let syncs: Vec<usize> = (0..events.len())
        .filter(|&i| events[i].kind == "clock_sync")
        .collect();
    assert_eq!(syncs.len(), 2, "one clock_sync per process: {events:?}");
    let resume = events
        .iter()
        .position(|e| e.kind == "session_resume")
        .unwrap();
    assert!(syncs[0] < resume && resume < syncs[1], "{events:?}");
    for &i in &syncs {
        let d = &events[i].detail;
        let session_t: f64 = d
            .split("session_t_s=")
            .nth(1)
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{d}"));
        assert!(d.starts_with("clock=lsl lsl_s="), "{d}");
        assert!(
            (session_t - events[i].t_s).abs() < 1e-3,
            "{d} at {}",
            events[i].t_s
        );
    }
    // The resumed process's markers start at its own events: the
    // session_resume row is among them, with the second clock_sync.
    let markers: Vec<serde_json::Value> = after["markers"]["samples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| serde_json::from_str(m[1][0].as_str().unwrap()).unwrap())
        .collect();
    assert!(
        markers.iter().any(|m| m["kind"] == "session_resume"),
        "{markers:?}"
    );
    assert!(
        markers.iter().any(|m| m["kind"] == "clock_sync"),
        "{markers:?}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// As `smg run` streams (the session clock is the monotonic clock, frames
/// read on the source's own thread), each LSL sample's timestamp, mapped
/// to session time through the run's `clock_sync` event, is the arrival
/// time its per-frame row records (trial start + `t_s`) within 1 ms. A
/// real-clock runner on the paced phantom with the simulated investigator,
/// stopped three seconds into the first trial.
#[test]
fn lsl_timestamps_are_the_frames_arrival_times_within_1_ms() {
    use smg::frames::synthetic::{SyntheticParams, SyntheticSource};
    use smg::frames::{FrameSource, Paced, SyntheticFrames};
    use smg::protocol::Protocol;
    use smg::session::engine::{Engine, EngineOptions};
    use smg::session::runner::{ClockMode, Runner, RunnerHandle, RunnerOptions};
    use smg::session::store::{NewSession, ProtocolRef, SourceRef, Store};
    use smg::session::Label;
    use smg::sim::investigator::{InvestigatorParams, SimInvestigator};
    use smg::sim::participant::{Profile, SimParticipant};
    use smg::tracking::params::TrackingParams;
    use std::time::{Duration, Instant};

    let _one = one_at_a_time();
    let (py, liblsl) = match venv() {
        Ok(v) => v,
        Err(why) => return skip_or_fail("streams_lsl_arrival", &why),
    };
    let root = TempRoot::unmade("streams-lsl-arr");
    std::fs::create_dir_all(&root).unwrap();
    let quick = Path::new(env!("CARGO_MANIFEST_DIR")).join("protocols/quick.toml");
    let protocol = Protocol::from_file(&quick).unwrap();
    let tracking = TrackingParams::default();
    let seed = protocol.seed();
    let new = NewSession {
        participant: Label::new("ARR01").unwrap(),
        cohort: "sci".into(),
        investigator: "simulated".into(),
        protocol: ProtocolRef::from_file(&quick).unwrap(),
        source: SourceRef {
            uri: "synthetic".into(),
            roi: None,
        },
        tracking: serde_json::to_value(&tracking).unwrap(),
        seeds: std::collections::BTreeMap::from([("trajectory".to_string(), seed)]),
        trial_segments: protocol.trial_segment_ids(seed),
        started_at: chrono::Utc::now(),
    };
    let store = Store::create(&root, new).unwrap();
    let dir = store.dir().to_path_buf();
    let engine = Engine::new(&protocol, seed, EngineOptions::from_tracking(&tracking));
    let params = SyntheticParams::parse("size=256x256,frames=1000000000,amp=12").unwrap();
    let who = SimParticipant::new(Profile::skilled(params.seed), 0.0);
    let source = Paced::new(Box::new(SyntheticFrames(SyntheticSource::with_script(
        params,
        who.pose_fn(),
    ))) as Box<dyn FrameSource>);
    let options = RunnerOptions {
        clock: ClockMode::Real,
        tracking,
        simulated: true,
        ..RunnerOptions::default()
    };
    let mut runner = Runner::new(engine, store, Box::new(source), options).unwrap();
    runner.set_view_hook(Box::new(move |v| who.observe(v)));

    let inlet = Inlet::start(&py);
    std::env::set_var("SMG_LIBLSL", &liblsl);
    let outputs = smg::cli::streams::StreamArgs {
        lsl: true,
        lsl_wait: 30.0,
        udp: None,
    }
    .load()
    .unwrap();
    outputs.attach(&mut runner).unwrap();
    let investigator = SimInvestigator::new(&protocol, InvestigatorParams::default());
    let handle = RunnerHandle::spawn_with(runner, Some(Box::new(investigator)));
    let deadline = Instant::now() + Duration::from_secs(120);
    // Three seconds into the first trial is enough frames.
    let rows = || {
        events(&dir)
            .iter()
            .find(|e| e.kind == "trial_start")
            .and_then(|e| std::fs::read_to_string(dir.join(&e.detail)).ok())
            .map_or(0, |t| t.lines().count())
    };
    while rows() < 90 {
        assert!(Instant::now() < deadline, "no trial: {:?}", events(&dir));
        assert!(!handle.is_finished(), "the runner ended early");
        std::thread::sleep(Duration::from_millis(50));
    }
    handle.stop();
    handle.join().unwrap();
    let got = inlet.finish();

    let events = events(&dir);
    let sync = events.iter().find(|e| e.kind == "clock_sync").unwrap();
    let field = |k: &str| -> f64 {
        sync.detail
            .split(' ')
            .find_map(|kv| kv.strip_prefix(&format!("{k}=")))
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{k} in {}", sync.detail))
    };
    let (lsl_s, session_t_s) = (field("lsl_s"), field("session_t_s"));
    let start = events.iter().find(|e| e.kind == "trial_start").unwrap();
    let mut r = csv::Reader::from_path(dir.join(&start.detail)).unwrap();
    let t_col = r
        .headers()
        .unwrap()
        .iter()
        .position(|c| c == "t_s")
        .unwrap();
    let arrivals: Vec<f64> = r
        .records()
        .map(|rec| start.t_s + rec.unwrap()[t_col].parse::<f64>().unwrap())
        .collect();
    assert!(arrivals.len() >= 89, "{} rows", arrivals.len());
    // The samples of the first trial: those with a target, in order.
    let stamps: Vec<f64> = got["control"]["samples"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| !s[1][2].is_null())
        .map(|s| s[0].as_f64().unwrap() - lsl_s + session_t_s)
        .collect();
    // The stop may fall between a row and its sample: the last one at most.
    assert!(
        stamps.len() + 1 >= arrivals.len() && stamps.len() <= arrivals.len(),
        "{} samples with a target, {} rows",
        stamps.len(),
        arrivals.len()
    );
    let worst = stamps
        .iter()
        .zip(&arrivals)
        .map(|(s, a)| (s - a).abs())
        .fold(0.0, f64::max);
    eprintln!(
        "LSL timestamp vs arrival: worst {:.4} ms over {} frames",
        worst * 1e3,
        stamps.len()
    );
    assert!(
        worst < 1e-3,
        "LSL timestamp vs arrival in the per-frame file: worst {:.3} ms",
        worst * 1e3
    );
    let _ = std::fs::remove_dir_all(&root);
}
