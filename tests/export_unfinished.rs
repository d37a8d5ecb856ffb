//! Issue #17, "bad input as for `smg collect`": an unfinished session is
//! never exported as if complete. Through the real binary: P02's demo
//! session ends; P01's runs at real time. While P01's demo holds its lock,
//! `smg export bids` and `smg export redcap` name it ("in progress") and
//! leave it out. Stopped by SIGTERM (its `session.json` stays
//! `in_progress`, no process holds it), it is named again ("in_progress but
//! no process holds it") and left out; with `--include-damaged` it is taken
//! and marked: `session_status` in_progress in its `_sessions.tsv` and
//! phenotype rows and a README warning (BIDS), `visit_status` in_progress on
//! its visit instance (REDCap, which still passes every field's check).

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use smg::dataset::redcap::{check_import, Dictionary};

mod support;

use support::data::{demo, demo_command, smg};

fn tsv(text: &str) -> Vec<BTreeMap<String, String>> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split('\t').collect();
    lines
        .map(|l| {
            header
                .iter()
                .map(|h| h.to_string())
                .zip(l.split('\t').map(str::to_string))
                .collect()
        })
        .collect()
}

fn csv_rows(text: &str) -> Vec<BTreeMap<String, String>> {
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let h = r.headers().unwrap().clone();
    r.records()
        .map(|rec| {
            h.iter()
                .zip(rec.unwrap().iter())
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect()
        })
        .collect()
}

/// `smg export KIND ROOT --out OUT [extra]`: (success, stderr).
fn export(kind: &str, root: &Path, out: &Path, extra: &[&str]) -> (bool, String) {
    let mut args = vec![
        "export",
        kind,
        root.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    let o = smg(&args);
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn an_unfinished_session_is_left_out_or_marked_never_exported_as_complete() {
    let tmp = support::TempDir::new("unfinished");
    let root = tmp.path().join("sessions");
    demo(&root, &["--participant", "P02", "--seed", "2"]);

    // P01 at real time: it answers the intake and the SAM at once, then
    // calibrates and tracks for a minute.
    let mut child = demo_command(
        &root,
        &["--participant", "P01", "--seed", "1", "--speed", "1"],
    )
    .stdout(Stdio::null())
    .stderr(Stdio::null())
    .spawn()
    .unwrap();
    let dir = root.join("sub-P01/ses-01");
    let deadline = Instant::now() + Duration::from_secs(60);
    while !std::fs::read_to_string(dir.join("surveys.csv"))
        .is_ok_and(|t| t.contains(",sam,dominance,"))
    {
        assert!(Instant::now() < deadline, "P01's SAM never came");
        assert!(child.try_wait().unwrap().is_none(), "the demo ended early");
        std::thread::sleep(Duration::from_millis(20));
    }

    // Being written: named, left out of both exports.
    let live_b = tmp.path().join("live_bids");
    let live_r = tmp.path().join("live.csv");
    let (ok_b, err_b) = export("bids", &root, &live_b, &[]);
    let (ok_r, err_r) = export("redcap", &root, &live_r, &[]);
    let still_running = child.try_wait().unwrap().is_none();
    let st = Command::new("kill")
        .args(["-s", "TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let code = child.wait().unwrap().code();
    assert_eq!(code, Some(143), "the demo stops on SIGTERM");
    assert!(still_running, "the demo ended before the exports were done");
    for (ok, err) in [(ok_b, &err_b), (ok_r, &err_r)] {
        assert!(ok, "{err}");
        assert!(
            err.contains("sub-P01/ses-01: in progress (a running smg holds its lock); left out"),
            "{err}"
        );
    }
    assert!(!live_b.join("sub-P01").exists());
    assert!(live_b.join("sub-P02/ses-01").is_dir());
    let live = std::fs::read_to_string(&live_r).unwrap();
    assert!(
        csv_rows(&live).iter().all(|r| r["record_id"] == "P02"),
        "{live}"
    );

    // Stopped before its end: named (what `smg check` says), left out.
    let manifest = std::fs::read_to_string(dir.join("session.json")).unwrap();
    assert!(manifest.contains("\"in_progress\""), "{manifest}");
    assert!(!dir.join(".lock").exists());
    for kind in ["bids", "redcap"] {
        let out = tmp.path().join(format!("stopped_{kind}"));
        let (ok, err) = export(kind, &root, &out, &[]);
        assert!(ok, "{err}");
        assert!(
            err.contains("sub-P01/ses-01: damaged or unfinished")
                && err.contains("in_progress but no process holds it")
                && err.contains("left out (--include-damaged takes it)"),
            "{kind}: {err}"
        );
    }
    assert!(!tmp.path().join("stopped_bids/sub-P01").exists());

    // Asked for: taken, and marked wherever its data goes.
    let b = tmp.path().join("bids");
    let (ok, err) = export("bids", &root, &b, &["--include-damaged"]);
    assert!(ok, "{err}");
    assert!(
        err.contains("sub-P01/ses-01: damaged or unfinished")
            && err.contains("included, marked in_progress"),
        "{err}"
    );
    let read = |p: &str| std::fs::read_to_string(b.join(p)).unwrap();
    let ses = tsv(&read("sub-P01/sub-P01_sessions.tsv"));
    assert_eq!(ses[0]["session_status"], "in_progress");
    assert_eq!(
        tsv(&read("sub-P02/sub-P02_sessions.tsv"))[0]["session_status"],
        "completed"
    );
    let readme = read("README");
    assert!(
        readme.contains("WARNING: UNFINISHED SESSIONS: sub-P01/ses-01 did not end"),
        "{readme}"
    );
    let sam = tsv(&read("phenotype/sam_ses-01.tsv"));
    assert_eq!(sam[0]["participant_id"], "sub-P01");
    assert_eq!(sam[0]["session_status"], "in_progress");
    assert!(sam[0]["valence"].parse::<u32>().is_ok(), "{sam:?}");
    assert_eq!(sam[1]["session_status"], "completed");

    let r = tmp.path().join("redcap.csv");
    let (ok, err) = export("redcap", &root, &r, &["--include-damaged"]);
    assert!(ok, "{err}");
    assert!(err.contains("included, marked in_progress"), "{err}");
    let text = std::fs::read_to_string(&r).unwrap();
    assert_eq!(
        check_import(&Dictionary::builtin(), &text),
        Vec::<String>::new()
    );
    let rows = csv_rows(&text);
    let visit = |p: &str| {
        rows.iter()
            .find(|r| r["record_id"] == p && r["redcap_repeat_instrument"] == "visit")
            .unwrap_or_else(|| panic!("{p} has no visit: {text}"))
    };
    assert_eq!(visit("P01")["visit_status"], "in_progress");
    assert_eq!(visit("P02")["visit_status"], "completed");
    // Its answers so far are there, beside the mark.
    assert!(rows.iter().any(|r| r["record_id"] == "P01"
        && r["redcap_repeat_instrument"] == "sam"
        && r["sam_session"] == "1"
        && !r["sam_valence"].is_empty()));
}
