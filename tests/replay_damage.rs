//! `smg replay` tells a damaged file from a real mismatch (issue 21, item
//! 5), on a real `smg demo --record` session: each trial's files are
//! checked against the sha256 sums written when it closed
//! (`…_checksums.sha256`, which `sha256sum -c` accepts too), and a trial
//! that `trials.csv` calls complete whose video, video index or per-frame
//! file was cut is `DAMAGED`, naming the file, exit 2, never "incomplete"
//! (exit 0) nor a "bug" mismatch (exit 1); also for recordings without the
//! sums file (made before it). A flipped byte in the video is damage too.
//! A value that differs while every file is as written stays a mismatch
//! (exit 1). Each damage is undone after; the restored folder replays
//! identical.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use smg::session::recording::{checksum_lines, read_checksums, recording_names};
use support::data::smg;
use support::store::{csv_rows, TempRoot};

const TRIAL: &str = "place-BIC_motion-prescribed_run-01";
const STEM: &str = "sub-SIM01_ses-01_place-BIC_motion-prescribed_run-01";

fn text(o: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn demo(root: &Path) -> PathBuf {
    let o = smg(&[
        "demo",
        "--protocol",
        "protocols/quick.toml",
        "--skill",
        "skilled",
        "--headless",
        "--tracker",
        "paper",
        "--record",
        "--sessions",
        root.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    root.join("sub-SIM01").join("ses-01")
}

fn replay(dir: &Path) -> Output {
    smg(&["replay", dir.to_str().unwrap(), "--trial", TRIAL])
}

/// Exit 2, the trial `DAMAGED`, naming `file`, and no "bug" claimed.
fn assert_damaged(o: &Output, file: &str, case: &str) {
    let out = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{case}: {}", text(o));
    assert!(
        out.contains(&format!("{STEM}: DAMAGED: {file}: ")),
        "{case}: {}",
        text(o)
    );
    assert!(out.contains("damaged=1"), "{case}: {}", text(o));
    assert!(!err.contains("bug"), "{case}: {}", text(o));
    assert!(err.contains("damaged file"), "{case}: {}", text(o));
}

/// Keeps the first `keep(len)` bytes of `path`.
fn cut(path: &Path, keep: impl Fn(usize) -> usize) {
    let b = std::fs::read(path).unwrap();
    std::fs::write(path, &b[..keep(b.len())]).unwrap();
}

#[test]
fn replay_tells_a_damaged_file_from_a_mismatch() {
    let root = TempRoot::new("replay-damage");
    let dir = demo(root.path());
    let frames_file = format!("{STEM}_frames.csv");
    let n = recording_names(&frames_file).unwrap();

    // Every trial closed with its sums file, covering its files; the
    // standard tool agrees with it.
    for e in std::fs::read_dir(&dir).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        if let Some(stem) = name.strip_suffix("_frames.csv") {
            let sums = read_checksums(&dir.join(format!("{stem}_checksums.sha256")))
                .unwrap_or_else(|e| panic!("{stem}: {e}"));
            let files: Vec<&str> = sums.iter().map(|(f, _)| f.as_str()).collect();
            for suffix in [
                "_frames.csv",
                "_frames.mkv",
                "_frames_video.csv",
                "_tracker.json",
            ] {
                assert!(
                    files.contains(&format!("{stem}{suffix}").as_str()),
                    "{files:?}"
                );
            }
        }
    }
    if Command::new("sha256sum").arg("--version").output().is_ok() {
        let o = Command::new("sha256sum")
            .arg("-c")
            .arg(&n.checksums)
            .current_dir(&dir)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", text(&o));
    }
    let o = replay(&dir);
    assert!(o.status.success(), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains(": identical: 300 of 300"));

    let saved: Vec<(PathBuf, Vec<u8>)> = [&frames_file, &n.video, &n.index, &n.checksums]
        .iter()
        .map(|f| (dir.join(f), std::fs::read(dir.join(f)).unwrap()))
        .collect();
    let restore = || {
        for (p, b) in &saved {
            std::fs::write(p, b).unwrap();
        }
    };
    let sums = dir.join(&n.checksums);

    // Cut files, with the sums file and without it (a recording made
    // before sums were kept): both are damage, named.
    for with_sums in [true, false] {
        let case = |what: &str| format!("{what}, sums file {with_sums}");
        let prepare = || {
            restore();
            if !with_sums {
                std::fs::remove_file(&sums).unwrap();
            }
        };
        prepare();
        cut(&dir.join(&n.video), |l| l / 2);
        assert_damaged(&replay(&dir), &n.video, &case("the video cut in half"));
        prepare();
        cut(&dir.join(&n.index), |l| l / 2);
        assert_damaged(
            &replay(&dir),
            &n.index,
            &case("the video index cut in half"),
        );
        prepare();
        cut(&dir.join(&frames_file), |l| l / 2);
        assert_damaged(
            &replay(&dir),
            &frames_file,
            &case("the per-frame file cut in half"),
        );
        prepare();
        // Whole rows gone, no cut row: fewer rows than trials.csv counts.
        let rows = csv_rows(&dir.join(&frames_file));
        let mut w = csv::Writer::from_path(dir.join(&frames_file)).unwrap();
        for r in &rows[..rows.len() - 40] {
            w.write_record(r).unwrap();
        }
        w.flush().unwrap();
        drop(w);
        assert_damaged(
            &replay(&dir),
            &frames_file,
            &case("the per-frame file's last 40 rows gone"),
        );
    }

    // One flipped byte in the middle of the video: its sum differs.
    restore();
    let mut b = std::fs::read(dir.join(&n.video)).unwrap();
    let k = b.len() / 2;
    b[k] ^= 0x5a;
    std::fs::write(dir.join(&n.video), &b).unwrap();
    let o = replay(&dir);
    assert_damaged(&o, &n.video, "a flipped byte in the video");
    assert!(
        String::from_utf8_lossy(&o.stdout).contains(&n.checksums),
        "{}",
        text(&o)
    );

    // A logged value that differs while every file is as written (the sums
    // match): a real mismatch, a bug to report.
    restore();
    let path = dir.join(&frames_file);
    let mut rows = csv_rows(&path);
    let k = rows[0].iter().position(|h| h == "cursor_y").unwrap();
    let v: f64 = rows[11][k].parse().unwrap();
    rows[11][k] = (v + 1e-12).to_string();
    let mut w = csv::Writer::from_path(&path).unwrap();
    for r in &rows {
        w.write_record(r).unwrap();
    }
    w.flush().unwrap();
    drop(w);
    // Unsigned, it is damage...
    assert_damaged(
        &replay(&dir),
        &frames_file,
        "a value changed after the trial",
    );
    // ...signed as written, a mismatch.
    let files: Vec<String> = read_checksums(&sums)
        .unwrap()
        .into_iter()
        .map(|(f, _)| f)
        .collect();
    std::fs::write(&sums, checksum_lines(&dir, &files).unwrap()).unwrap();
    let o = replay(&dir);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("MISMATCH: 1 of 300"));
    assert!(String::from_utf8_lossy(&o.stderr).contains("bug to report"));

    restore();
    let o = smg(&["replay", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stdout)
            .contains("differ=0 incomplete=0 not_recorded=0 damaged=0"),
        "{}",
        text(&o)
    );

    // The session's own logs are read by the one session-folder reader: a
    // row of calibrations.csv that does not parse gives no verdict (exit 2)
    // naming the file and its line, not a silent skip of the checks.
    let cal = dir.join("calibrations.csv");
    let saved_cal = std::fs::read(&cal).unwrap();
    let mut rows = csv_rows(&cal);
    let k = rows[0].iter().position(|h| h == "x").unwrap();
    rows[3][k] = "not-a-number".into();
    let mut w = csv::Writer::from_path(&cal).unwrap();
    for r in &rows {
        w.write_record(r).unwrap();
    }
    w.flush().unwrap();
    drop(w);
    let o = replay(&dir);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("calibrations.csv line 4"), "{}", text(&o));
    std::fs::write(&cal, &saved_cal).unwrap();

    // A manifest the reader cannot read: exit 2 naming session.json.
    let manifest = dir.join("session.json");
    let saved_manifest = std::fs::read(&manifest).unwrap();
    std::fs::write(&manifest, b"{\"format\": \"smg-session-0\"").unwrap();
    let o = replay(&dir);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("session.json"),
        "{}",
        text(&o)
    );
    std::fs::write(&manifest, &saved_manifest).unwrap();
    assert!(replay(&dir).status.success());
}
