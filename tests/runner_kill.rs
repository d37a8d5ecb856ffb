//! Issue 3's crash criterion through the real runner: `smg demo` paced at
//! real time is killed with SIGKILL in the middle of a trial; every row on
//! disk is readable CSV and none is lost beyond the last fraction of a
//! second; `smg demo --resume DIR` then continues at that trial's step, keeps
//! the interrupted trial (marked so in trials.csv), redoes it under the next
//! run number and completes the session.

mod support;

use std::fs;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use chrono::Utc;
use smg::session::records::{parse_wall, FrameRow};
use smg::session::store::Manifest;
use smg::sim::read_table;
use support::data::smg_command;
use support::store::TempRoot;

const FIRST: &str = "sub-SIM01_ses-01_place-BIC_motion-prescribed_run-01_frames.csv";
const REDO: &str = "sub-SIM01_ses-01_place-BIC_motion-prescribed_run-02_frames.csv";

/// Complete data lines of a per-frame file (a cut last line left out).
fn frame_lines(path: &Path) -> (Vec<String>, bool) {
    let text = fs::read_to_string(path).unwrap();
    let cut = !text.ends_with('\n');
    let mut lines: Vec<String> = text.lines().skip(1).map(String::from).collect();
    if cut {
        lines.pop();
    }
    (lines, cut)
}

fn parse(line: &str) -> FrameRow {
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_reader(line.as_bytes());
    r.deserialize().next().unwrap().unwrap()
}

#[test]
fn sigkill_mid_trial_keeps_every_row_and_resume_redoes_the_trial() {
    let root = TempRoot::new("runner-kill");
    let dir: PathBuf = root.path().join("sub-SIM01").join("ses-01");
    let mut child = smg_command(&[])
        .args(["demo", "--headless", "--protocol", "protocols/quick.toml"])
        .args(["--skill", "skilled"])
        .args(["--speed", "1", "--seed", "4", "--sessions"])
        .arg(root.path())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    // Wait for the first trial to be 3 s in (about 90 rows written).
    let file = dir.join(FIRST);
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        assert!(Instant::now() < deadline, "the trial never started");
        assert!(child.try_wait().unwrap().is_none(), "the demo ended early");
        if file.exists() && frame_lines(&file).0.len() >= 90 {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // While it runs, a second process cannot open the session: refused
    // with the owner named, and nothing is written.
    let events_before = fs::read(dir.join("events.csv")).unwrap();
    let second = smg_command(&[])
        .args(["demo", "--headless", "--resume"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        !second.status.success(),
        "a second process opened the session"
    );
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(
        err.contains("open in another process") && err.contains(&format!("pid {}", child.id())),
        "{err}"
    );
    let events_now = fs::read(dir.join("events.csv")).unwrap();
    assert!(
        events_now.starts_with(&events_before)
            && !String::from_utf8_lossy(&events_now).contains("session_resume"),
        "the refused process wrote to events.csv"
    );

    child.kill().unwrap();
    let killed_at = Utc::now();
    let status = child.wait().unwrap();
    assert_eq!(status.signal(), Some(9), "died of SIGKILL: {status:?}");
    let before = fs::read(&file).unwrap();

    // Every complete row is readable and in order.
    let (lines, _cut) = frame_lines(&file);
    let rows: Vec<FrameRow> = lines.iter().map(|l| parse(l)).collect();
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.frame, i as u64);
        assert!(r.target_y.is_some() && r.cursor_y.is_some());
    }
    // The rows reach as far as the kill, less a fraction of a second.
    let events = read_table(&dir.join("events.csv")).unwrap();
    let start = events
        .iter()
        .find(|e| e["kind"] == "trial_start" && e["detail"] == FIRST)
        .expect("trial_start event");
    let started = parse_wall(&start["wall_time"]).unwrap();
    let elapsed = (killed_at - started).num_milliseconds() as f64 / 1e3;
    let last = rows.last().unwrap().t_s;
    eprintln!("killed {elapsed:.3} s into the trial; last row on disk at {last:.3} s");
    assert!(
        last >= elapsed - 0.5,
        "rows up to {last} s on disk, killed at {elapsed} s"
    );

    // Resume to the end.
    let out = smg_command(&[])
        .args(["demo", "--headless", "--resume"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "resume failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("headless"), "{stdout}");
    let m: Manifest = serde_json::from_slice(&fs::read(dir.join("session.json")).unwrap()).unwrap();
    assert_eq!(serde_json::to_value(m.status).unwrap(), "completed");
    assert_eq!(m.resumes.len(), 1);
    // The interrupted trial is kept, byte for byte, and marked.
    assert_eq!(fs::read(&file).unwrap(), before);
    let trials = read_table(&dir.join("trials.csv")).unwrap();
    let bic: Vec<(String, String, String)> = trials
        .iter()
        .filter(|t| t["placement"] == "BIC" && t["task"].is_empty())
        .map(|t| {
            (
                t["run"].clone(),
                t["status"].clone(),
                t["frames_file"].clone(),
            )
        })
        .collect();
    assert_eq!(
        bic,
        [
            ("01".into(), "interrupted".into(), FIRST.into()),
            ("02".into(), "complete".into(), REDO.into()),
        ]
    );
    assert!(dir.join(REDO).exists());
    // The resumed session went back to the trial's calibration.
    let events = read_table(&dir.join("events.csv")).unwrap();
    assert!(events.iter().any(|e| e["kind"] == "decision"
        && e["detail"].contains("resumed at one_dof.BIC.prescribed.trial1.calibrate")));
    // The killed process's lock was found stale and taken over, and said so;
    // the finished process removed its own.
    assert!(
        events.iter().any(|e| e["kind"] == "fault"
            && e["detail"].contains(&format!("pid {}", child.id()))
            && e["detail"].contains("ended without closing it")),
        "no stale-lock event"
    );
    assert!(!dir.join(".lock").exists(), "lock left behind");
}
