//! A session process really killed with SIGKILL in the middle of a trial,
//! and in the middle of manifest updates: every row it had written is on
//! disk and readable, the manifest is whole, and the session resumes with
//! the trial marked interrupted and a new run for the redo.
//!
//! The writer is this test binary itself, re-executed with an environment
//! variable that makes `child_writer` (ignored in normal runs) write rows
//! until it is killed, acknowledging each row on stdout once `write_frame`
//! (or `enter_step`) has returned.

mod support;

use std::fs;
use std::io::{BufRead, BufReader};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use smg::session::store::Manifest;
use smg::session::{FrameRow, StepRef, Store, TrialKey, TrialStatus};
use support::store::{at, frame, new_session, TempRoot};

const CHILD_ENV: &str = "SMG_STORE_KILL_CHILD";

fn tra() -> TrialKey {
    TrialKey::new("TRA", "prescribed").unwrap()
}

/// The writer process. Does nothing unless started by a test below.
#[test]
#[ignore = "the child process of the SIGKILL tests, which run it themselves"]
fn child_writer() {
    let Ok(spec) = std::env::var(CHILD_ENV) else {
        return;
    };
    let (mode, root) = spec.split_once(':').unwrap();
    let mut store = Store::create(Path::new(root), new_session("P07")).unwrap();
    // The harness has printed `test child_writer ... ` without a newline.
    println!("\nDIR {}", store.dir().display());
    match mode {
        "frames" => {
            store
                .enter_step(
                    at(1.0),
                    StepRef {
                        index: 5,
                        id: "TRA.prescribed.trial1".into(),
                    },
                )
                .unwrap();
            let mut t = store.begin_trial(tra(), at(2.0)).unwrap();
            for i in 0.. {
                t.write_frame(&frame(i)).unwrap();
                println!("ACK {i}");
                std::thread::sleep(Duration::from_micros(300));
            }
        }
        "manifest" => {
            for i in 0.. {
                store
                    .enter_step(
                        at(i as f64),
                        StepRef {
                            index: i,
                            id: format!("step{i}"),
                        },
                    )
                    .unwrap();
                println!("ACK {i}");
            }
        }
        other => panic!("unknown mode {other}"),
    }
}

/// Run the child in `mode`, kill it with SIGKILL once it has acknowledged
/// `acks` rows, and return its session folder, the last acknowledged row
/// read before the kill, and the last the child had acknowledged when it
/// died (it does not wait for the reader, so it may be further on).
fn run_and_kill(mode: &str, root: &Path, acks: u64) -> (PathBuf, u64, u64) {
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "child_writer",
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, format!("{mode}:{}", root.display()))
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let (mut dir, mut last) = (None, None);
    let deadline = Instant::now() + Duration::from_secs(60);
    for line in lines.by_ref() {
        let line = line.unwrap();
        if let Some(d) = line.strip_prefix("DIR ") {
            dir = Some(PathBuf::from(d));
        } else if let Some(n) = line.strip_prefix("ACK ") {
            let n: u64 = n.parse().unwrap();
            last = Some(n);
            if n + 1 >= acks {
                break;
            }
        }
        assert!(Instant::now() < deadline, "child too slow");
    }
    // Command::kill sends SIGKILL on Unix: no destructor, no flush runs.
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert_eq!(
        status.signal(),
        Some(9),
        "the child died of SIGKILL: {status:?}"
    );
    let last = last.expect("child acknowledged rows");
    // What it printed after the line read last, up to its death.
    let mut printed = last;
    for line in lines.map_while(Result::ok) {
        if let Some(n) = line.strip_prefix("ACK ").and_then(|n| n.parse().ok()) {
            printed = printed.max(n);
        }
    }
    (dir.expect("child printed its folder"), last, printed)
}

fn csv_line(row: &FrameRow) -> String {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.serialize(row).unwrap();
    String::from_utf8(w.into_inner().unwrap()).unwrap()
}

#[test]
fn sigkill_mid_trial_loses_no_acknowledged_row_and_resumes() {
    let root = TempRoot::new("kill-frames");
    let (dir, last_ack, _) = run_and_kill("frames", root.path(), 400);
    let name = "sub-P07_ses-01_place-TRA_motion-prescribed_run-01_frames.csv";
    let text = fs::read_to_string(dir.join(name)).unwrap();

    // Every complete line is exactly the row the child wrote, in order; a
    // cut row (if the kill landed inside a write) can only be the last.
    let (complete, rest) = text.split_at(text.rfind('\n').unwrap() + 1);
    let mut lines = complete.lines();
    assert_eq!(
        lines.next().unwrap(),
        smg::session::records::FRAMES_HEADER.join(",")
    );
    let mut n = 0u64;
    for (i, line) in lines.enumerate() {
        assert_eq!(format!("{line}\n"), csv_line(&frame(i as u64)), "row {i}");
        n += 1;
    }
    assert!(
        n > last_ack,
        "acknowledged rows 0..={last_ack} must be on disk, found {n}"
    );
    assert!(csv_line(&frame(n)).starts_with(rest), "cut row {rest:?}");

    let r = Store::open_existing(&dir).unwrap();
    assert_eq!(r.current_step.as_ref().unwrap().id, "TRA.prescribed.trial1");
    assert_eq!(r.interrupted.len(), 1);
    let it = &r.interrupted[0];
    assert_eq!(it.status, TrialStatus::Interrupted);
    assert_eq!(
        (it.frames_file.as_str(), it.run, it.frames),
        (name, Some(1), n)
    );
    assert_eq!(it.start_t_s, Some(2.0));
    assert_eq!(r.damaged.len(), usize::from(!rest.is_empty()));
    // The interrupted trial is in trials.csv; the redo gets run 2.
    let trials = support::store::csv_rows(&dir.join("trials.csv"));
    assert_eq!(trials.len(), 2);
    assert_eq!(trials[1][7], "interrupted");
    let mut store = r.store;
    let redo = store.begin_trial(tra(), at(1000.0)).unwrap();
    assert_eq!(redo.run(), 2);
    assert_eq!(
        fs::read_to_string(dir.join(name)).unwrap(),
        text,
        "kept as it was"
    );
}

#[test]
fn sigkill_during_manifest_updates_leaves_a_whole_manifest() {
    let root = TempRoot::new("kill-manifest");
    for (k, acks) in [37u64, 150, 301].into_iter().enumerate() {
        let (dir, last_ack, printed) = run_and_kill("manifest", root.path(), acks);
        assert!(dir.ends_with(format!("ses-{:02}", k + 1)));
        let bytes = fs::read(dir.join("session.json")).unwrap();
        let m: Manifest = serde_json::from_slice(&bytes).unwrap_or_else(|e| {
            panic!(
                "manifest not whole ({e}): {}",
                String::from_utf8_lossy(&bytes)
            )
        });
        let step = m.current_step.unwrap().index as u64;
        // Every acknowledged update is there (the child may have gone on
        // after the acknowledgement read last); at most the one it was
        // writing when it died, after the last it acknowledged.
        assert!(
            step >= last_ack && step <= printed + 1,
            "step {step}, last ack read {last_ack}, last printed {printed}"
        );
        let r = Store::open_existing(&dir).unwrap();
        assert_eq!(r.current_step.unwrap().index as u64, step);
    }
}
