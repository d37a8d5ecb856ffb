//! `smg check` and `smg collect` on real demo sessions (the quick protocol,
//! two simulated participants, one recorded) and on damaged copies of them:
//! a cut CSV, a deleted per-frame file, a stray file, a stale lock, a
//! changed protocol copy, a symlink out of the root.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Output;

mod support;

use support::data::{demo, smg};

fn text(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for e in fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let t = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &t);
        } else {
            fs::copy(e.path(), t).unwrap();
        }
    }
}

fn ses(root: &Path, p: &str) -> PathBuf {
    root.join(format!("sub-{p}")).join("ses-01")
}

fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    for e in fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(snapshot(&p));
        } else if let Ok(b) = fs::read(&p) {
            out.push((p, b));
        }
    }
    out.sort();
    out
}

#[test]
fn check_and_collect_real_and_damaged_sessions() {
    let tmp = support::TempDir::new("data-check");
    let root = tmp.0.join("sessions");
    for (p, seed, record) in [("P01", "1", false), ("P02", "2", true)] {
        let mut args = vec!["--participant", p, "--seed", seed];
        if record {
            args.push("--record");
        }
        demo(&root, &args);
    }
    let before = snapshot(&root);

    // Clean: one ok line per session, the closing counts, exit 0.
    let o = smg(&["check", root.to_str().unwrap()]);
    let out = text(&o);
    assert_eq!(o.status.code(), Some(0), "{out}");
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 3, "{out}");
    assert_eq!(
        lines[0],
        "sub-P01/ses-01: ok — 4 trials, 0 skipped, 0 not viable"
    );
    assert!(
        lines[1].starts_with("sub-P02/ses-01: ok — 4 trials"),
        "{out}"
    );
    assert!(
        lines[2].starts_with("checked 2 session(s): 2 ok, 0 with problems, 0 in progress; 0 problem(s); 1 protocol version(s)"),
        "{out}"
    );
    // One ses-* folder is accepted too. (`--deep` runs `smg replay`'s
    // check, tested in tests/replay_demo.rs; left out here for time.)
    let p2 = ses(&root, "P02");
    let o = smg(&["check", p2.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(text(&o).starts_with("sub-P02/ses-01: ok"));

    // Collect twice: byte-identical, and never over an existing dataset.
    let d1 = tmp.0.join("ds1");
    let d2 = tmp.0.join("ds2");
    for d in [&d1, &d2] {
        let o = smg(&[
            "collect",
            root.to_str().unwrap(),
            "--out",
            d.to_str().unwrap(),
        ]);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let names = [
        "participants.csv",
        "trials.csv",
        "surveys.csv",
        "calibrations.csv",
        "dictionary.md",
    ];
    for n in names {
        assert_eq!(
            fs::read(d1.join(n)).unwrap(),
            fs::read(d2.join(n)).unwrap(),
            "{n}"
        );
    }
    let trials = fs::read_to_string(d1.join("trials.csv")).unwrap();
    assert_eq!(trials.lines().count(), 1 + 8, "{trials}");
    let participants = fs::read_to_string(d1.join("participants.csv")).unwrap();
    assert!(participants.starts_with("participant,cohort,sessions,intake_cohort,intake_age"));
    assert_eq!(participants.lines().count(), 3);
    // Every answer of both sessions, with the protocol's item text.
    let surveys = fs::read_to_string(d1.join("surveys.csv")).unwrap();
    let source_answers: usize = ["P01", "P02"]
        .iter()
        .map(|p| {
            fs::read_to_string(ses(&root, p).join("surveys.csv"))
                .unwrap()
                .lines()
                .count()
                - 1
        })
        .sum();
    assert_eq!(surveys.lines().count() - 1, source_answers);
    assert!(surveys.contains("How unhappy or happy do you feel?"));
    // Every dictionary column is a column of its table and back.
    let dict = fs::read_to_string(d1.join("dictionary.md")).unwrap();
    for n in &names[..4] {
        let header = fs::read_to_string(d1.join(n)).unwrap();
        let header = header.lines().next().unwrap();
        for col in header.split(',') {
            let named = dict.contains(&format!("`{col}`"))
                || ["mae_", "rmse_", "intake_"]
                    .iter()
                    .any(|p| col.starts_with(p));
            assert!(named, "{n}: column {col} is not in dictionary.md");
        }
    }
    let o = smg(&[
        "collect",
        root.to_str().unwrap(),
        "--out",
        d1.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("never overwritten"));
    assert_eq!(
        snapshot(&root),
        before,
        "check and collect wrote into the sessions"
    );

    // Damaged copies.
    let bad = tmp.0.join("damaged");
    copy_dir(&root, &bad);
    let b1 = ses(&bad, "P01");
    let b2 = ses(&bad, "P02");
    let ev = b1.join("events.csv");
    let len = fs::metadata(&ev).unwrap().len();
    let f = fs::OpenOptions::new().write(true).open(&ev).unwrap();
    f.set_len(len - 10).unwrap();
    let frames = fs::read_dir(&b2)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .find(|n| n.contains("place-EXT") && n.ends_with("_frames.csv"))
        .unwrap();
    fs::remove_file(b2.join(&frames)).unwrap();
    fs::write(b2.join("notes.txt"), "x").unwrap();
    // A recorded trial's further reference (a calibration pose's frame or
    // a keyframe, `…_reference_<K>.png`) lost, and one that is not its.
    let extra = fs::read_dir(&b2)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .find(|n| n.contains("place-BIC") && n.ends_with("_reference_1.png"))
        .expect("the recorded demo's trials carry further references");
    fs::remove_file(b2.join(&extra)).unwrap();
    let foreign = extra.replace("_reference_1.png", "_reference_99.png");
    fs::write(b2.join(&foreign), "x").unwrap();
    let host = fs::read_to_string("/proc/sys/kernel/hostname").unwrap();
    fs::write(
        b1.join(".lock"),
        format!(
            "host={}\npid=999999999\nstart_ticks=1\nsince=x\n",
            host.trim()
        ),
    )
    .unwrap();
    let mut p = fs::read_to_string(b2.join("protocol.toml")).unwrap();
    p.push_str("# changed\n");
    fs::write(b2.join("protocol.toml"), p).unwrap();
    std::os::unix::fs::symlink(root.join("sub-P01"), bad.join("sub-P09")).unwrap();
    let o = smg(&["check", bad.to_str().unwrap()]);
    let out = text(&o);
    assert_eq!(o.status.code(), Some(1), "{out}");
    let events_lines = fs::read_to_string(&ev).unwrap().lines().count();
    for want in [
        "sub-P09: a symlink, not followed".to_string(),
        format!("sub-P01/ses-01: events.csv line {events_lines}: a cut last row"),
        "sub-P01/ses-01: .lock: stale".to_string(),
        format!("sub-P02/ses-01: {frames}: missing (trials.csv line 3)"),
        "sub-P02/ses-01: notes.txt: no part of smg writes this".to_string(),
        format!("sub-P02/ses-01: {extra}: missing (named by "),
        format!("sub-P02/ses-01: {foreign}: no part of smg writes this"),
        "sub-P02/ses-01: protocol.toml: sha256 ".to_string(),
    ] {
        assert!(out.contains(&want), "no {want:?} in:\n{out}");
    }
    assert!(
        out.lines()
            .last()
            .unwrap()
            .starts_with("checked 2 session(s): 0 ok, 2 with problems"),
        "{out}"
    );

    // Collect leaves the damaged sessions out, by name, unless told.
    let d3 = tmp.0.join("ds3");
    let o = smg(&[
        "collect",
        bad.to_str().unwrap(),
        "--out",
        d3.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("left out: sub-P01/ses-01"));
    assert!(!d3.exists());
    let o = smg(&[
        "collect",
        b2.to_str().unwrap(),
        "--out",
        d3.to_str().unwrap(),
        "--include-damaged",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(text(&o).contains("included although damaged: sub-P02/ses-01"));

    // Nothing to check: exit 2.
    let o = smg(&["check", tmp.0.join("nothing").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
}

/// A protocol author's own step ids: collect finds where the probe was
/// attached (and which combination a step belongs to) by the steps' kinds
/// in the session's protocol copy, not by the ids `one_dof`/`two_dof` the
/// shipped scripts happen to use. The same demo under renamed phases
/// collects to the same attach-to-calibration times, none empty.
#[test]
fn collect_finds_the_attach_steps_whatever_the_script_calls_its_phases() {
    let tmp = support::TempDir::new("data-phase-ids");
    let quick = fs::read_to_string(support::data::QUICK).unwrap();
    let renamed = quick
        .replace("id = \"one_dof\"\n", "id = \"arm_phase\"\n")
        .replace("id = \"two_dof\"\n", "id = \"joint_phase\"\n");
    assert_ne!(renamed, quick, "the quick protocol's phase ids moved");
    let script = tmp.0.join("renamed.toml");
    fs::write(&script, &renamed).unwrap();
    let times = |protocol: &Path, name: &str| -> Vec<(String, String, String)> {
        let root = tmp.0.join(name);
        let o = support::data::smg_command(&["demo", "--headless", "--seed", "4", "--protocol"])
            .arg(protocol)
            .arg("--sessions")
            .arg(&root)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let out = tmp.0.join(format!("{name}-ds"));
        let o = smg(&[
            "collect",
            root.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", text(&o));
        let mut r = csv::Reader::from_path(out.join("trials.csv")).unwrap();
        let h = r.headers().unwrap().clone();
        let col = |n: &str| h.iter().position(|c| c == n).unwrap();
        let (pl, mo, at) = (
            col("placement"),
            col("motion"),
            col("attach_to_calibration_s"),
        );
        r.records()
            .map(|row| {
                let row = row.unwrap();
                (
                    row[pl].to_string(),
                    row[mo].to_string(),
                    row[at].to_string(),
                )
            })
            .collect()
    };
    let shipped = times(Path::new(support::data::QUICK), "shipped");
    let own = times(&script, "own");
    assert!(shipped.iter().any(|(_, m, _)| m == "twoDof"), "{shipped:?}");
    for (pl, mo, at) in &own {
        let t: f64 = at.parse().unwrap_or_else(|_| panic!("{pl} {mo}: {at:?}"));
        assert!(t > 0.0, "{pl} {mo}: {t}");
    }
    assert_eq!(own, shipped);
}
