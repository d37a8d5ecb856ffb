//! Recording and replay end to end, as the binary runs them: `smg demo
//! --record` on the quick protocol leaves a lossless recording beside every
//! trial's per-frame file, and `smg replay` on that folder reproduces every
//! logged cursor value exactly (compared here bit for bit, independently of
//! the replay's own verdict), with the `paper` tracker and with the
//! `anchored` default (whose saved state is used: a changed filter time
//! changes the replay). A changed value in a per-frame file is reported as
//! a mismatch (exit 1); a session without recordings, an unknown trial, a
//! damaged saved state, a missing reference frame, or an `anchored` trial
//! recorded in the first format (without the state) is an error naming the
//! file and field (exit 2). A first-format `paper` recording still replays.
//! The tracking quality warnings logged during trials (`quality` events)
//! are replayed on the same frames, from the monitor's saved timers; with
//! the timers cleared a trial that began mid-condition differs.
//! Replay writes nothing.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use smg::session::recording::{checksum_lines, read_checksums, recording_names, TrackerStart};
use smg::session::replay::{replay_session, Verdict};
use smg::session::store::PROTOCOL_COPY_FILE;
use smg::sim::participant::Profile;
use smg::sim::{run_demo, DemoConfig};
use support::data::smg;
use support::store::{csv_rows, TempRoot};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn text(o: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn demo(root: &Path, record: bool) -> PathBuf {
    demo_with(root, record, "paper")
}

fn demo_with(root: &Path, record: bool, tracker: &str) -> PathBuf {
    let mut args = vec![
        "demo",
        "--protocol",
        "protocols/quick.toml",
        "--skill",
        "skilled",
        "--headless",
        "--tracker",
        tracker,
        "--sessions",
        root.to_str().unwrap(),
    ];
    if record {
        args.push("--record");
    }
    let o = smg(&args);
    assert!(o.status.success(), "{}", text(&o));
    root.join("sub-SIM01").join("ses-01")
}

fn listing(dir: &Path) -> Vec<(String, u64)> {
    let mut v: Vec<(String, u64)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                e.metadata().unwrap().len(),
            )
        })
        .collect();
    v.sort();
    v
}

fn frames_files(dir: &Path) -> Vec<String> {
    listing(dir)
        .into_iter()
        .map(|(n, _)| n)
        .filter(|n| n.ends_with("_frames.csv"))
        .collect()
}

/// Column `name` of a per-frame file, as written.
fn column(path: &Path, name: &str) -> Vec<String> {
    let rows = csv_rows(path);
    let k = rows[0].iter().position(|h| h == name).unwrap();
    rows[1..].iter().map(|r| r[k].clone()).collect()
}

/// The offline signal of every trial, compared with the logged columns
/// here, bit for bit.
fn assert_every_trial_matches_bit_for_bit(dir: &Path) {
    let replays = replay_session(dir, None).unwrap();
    assert_eq!(replays.len(), 4);
    for r in &replays {
        assert_eq!(r.verdict, Verdict::Identical, "{}", r.summary());
        let path = dir.join(format!("{}_frames.csv", r.id));
        let frame = column(&path, "frame");
        let cy = column(&path, "cursor_y");
        let cx = column(&path, "cursor_x");
        assert!(frame.len() > 100, "{}: {} rows", r.id, frame.len());
        assert_eq!(r.signal.len(), frame.len(), "{}", r.id);
        let mut with_cursor = 0;
        for (k, (f, v)) in r.signal.iter().enumerate() {
            assert_eq!(frame[k], f.to_string());
            let logged_y: Option<f64> = (!cy[k].is_empty()).then(|| cy[k].parse().unwrap());
            let logged_x: Option<f64> = (!cx[k].is_empty()).then(|| cx[k].parse().unwrap());
            assert_eq!(
                logged_y.map(f64::to_bits),
                v.cursor_y.map(f64::to_bits),
                "{} frame {f}",
                r.id
            );
            assert_eq!(
                logged_x.map(f64::to_bits),
                v.cursor_x.map(f64::to_bits),
                "{} frame {f}",
                r.id
            );
            with_cursor += usize::from(v.cursor_y.is_some());
        }
        assert!(
            with_cursor > frame.len() * 9 / 10,
            "{}: the cursor moved",
            r.id
        );
    }
}

#[test]
fn replay_of_a_recorded_demo_reproduces_every_logged_cursor_value() {
    let root = TempRoot::new("replay");
    let dir = demo(root.path(), true);

    // Provenance: the protocol script itself is in the folder.
    assert_eq!(
        std::fs::read(dir.join(PROTOCOL_COPY_FILE)).unwrap(),
        std::fs::read(Path::new(ROOT).join("protocols/quick.toml")).unwrap()
    );

    let files = frames_files(&dir);
    assert_eq!(files.len(), 4, "{files:?}");
    for f in &files {
        let n = recording_names(f).unwrap();
        let start: TrackerStart =
            serde_json::from_slice(&std::fs::read(dir.join(&n.tracker)).unwrap()).unwrap();
        assert!(start.start_frame && !start.points.is_empty(), "{f}");
        assert!(start.calibration.is_some(), "{f}: the trial had a mapping");
        // One index row per trial row, plus the start frame.
        let rows = csv_rows(&dir.join(f)).len() - 1;
        let index = csv_rows(&dir.join(&n.index)).len() - 1;
        assert_eq!(index, rows + 1, "{f}");
        assert!(std::fs::metadata(dir.join(&n.video)).unwrap().len() > 0);
    }

    let before = listing(&dir);
    let o = smg(&["replay", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(out.matches(": identical:").count(), 4, "{out}");
    assert!(
        out.contains("replayed=4 differ=0 incomplete=0 not_recorded=0"),
        "{out}"
    );
    assert_eq!(
        listing(&dir),
        before,
        "replay wrote into the session folder"
    );

    assert_every_trial_matches_bit_for_bit(&dir);

    // One logged value changed in the last digits: reported, exit 1.
    let bic = files
        .iter()
        .find(|f| f.contains("place-BIC_motion-prescribed"))
        .unwrap();
    let path = dir.join(bic);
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
    // Signed as written (else it is damage: tests/replay_damage.rs).
    resign(&dir, bic);
    let o = smg(&[
        "replay",
        dir.to_str().unwrap(),
        "--trial",
        "place-BIC_motion-prescribed_run-01",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("MISMATCH: 1 of 300"), "{out}");
    assert!(out.contains("first at frame 10"), "{out}");
    assert!(String::from_utf8_lossy(&o.stderr).contains("bug to report"));

    // An unknown trial names the ones there are.
    let o = smg(&["replay", dir.to_str().unwrap(), "--trial", "run-09"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("no trial \"run-09\"") && err.contains("place-EXT"),
        "{err}"
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));

    // A recording in the first format (no session_t_s column) still
    // replays with the paper tracker.
    let ext = files
        .iter()
        .find(|f| f.contains("place-EXT_motion-prescribed"))
        .unwrap();
    let n = recording_names(ext).unwrap();
    to_format_1(&dir, &n.tracker, &n.index);
    let o = smg(&[
        "replay",
        dir.to_str().unwrap(),
        "--trial",
        "place-EXT_motion-prescribed_run-01",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains(": identical: 300 of 300"),
        "{}",
        text(&o)
    );
}

/// Rewrites a trial's checksums file for its files as they are now.
fn resign(dir: &Path, frames_file: &str) {
    let sums = dir.join(recording_names(frames_file).unwrap().checksums);
    let files: Vec<String> = read_checksums(&sums)
        .unwrap()
        .into_iter()
        .map(|(f, _)| f)
        .collect();
    std::fs::write(&sums, checksum_lines(dir, &files).unwrap()).unwrap();
}

/// Rewrites a trial's recording as the first format wrote it: format 1,
/// no `anchored`, no `session_t_s` column, no checksums file.
fn to_format_1(dir: &Path, tracker: &str, index: &str) {
    let stem = tracker.strip_suffix("_tracker.json").unwrap();
    let _ = std::fs::remove_file(dir.join(format!("{stem}_checksums.sha256")));
    let path = dir.join(tracker);
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    v["format"] = "smg-tracker-start-1".into();
    v.as_object_mut().unwrap().remove("anchored");
    std::fs::write(&path, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
    let path = dir.join(index);
    let rows = csv_rows(&path);
    assert_eq!(rows[0].last().unwrap(), "session_t_s");
    let mut w = csv::Writer::from_path(&path).unwrap();
    for r in &rows {
        w.write_record(&r[..r.len() - 1]).unwrap();
    }
    w.flush().unwrap();
}

#[test]
fn a_demo_without_record_has_nothing_to_replay() {
    let root = TempRoot::new("replay-none");
    let dir = demo(root.path(), false);
    assert!(listing(&dir).iter().all(|(n, _)| !n.ends_with(".mkv")));
    let o = smg(&["replay", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(out.matches(": not recorded").count(), 4, "{out}");
    assert!(String::from_utf8_lossy(&o.stderr).contains("no recorded trial"));
}

#[test]
fn a_recording_cut_short_by_a_killed_process_replays_as_far_as_it_goes() {
    let root = TempRoot::new("replay-killed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_smg"))
        .args([
            "demo",
            "--protocol",
            "protocols/quick.toml",
            "--skill",
            "skilled",
            "--headless",
            "--record",
            "--tracker",
            "paper",
            "--speed",
            "4",
            "--sessions",
            root.path().to_str().unwrap(),
        ])
        .current_dir(ROOT)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let dir = root.path().join("sub-SIM01").join("ses-01");
    let until = std::time::Instant::now() + std::time::Duration::from_secs(120);
    let rows = || -> usize {
        frames_files(&dir)
            .first()
            .map_or(0, |f| csv_rows(&dir.join(f)).len().saturating_sub(1))
    };
    while !dir.exists() || rows() < 60 {
        assert!(std::time::Instant::now() < until, "no trial rows");
        assert!(child.try_wait().unwrap().is_none(), "the demo ended early");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL, mid-trial
    child.wait().unwrap();
    let o = smg(&["replay", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("differ=0"), "{out}");
    assert!(
        out.contains(": incomplete:") || out.contains(": identical:"),
        "{out}"
    );
    let r = replay_session(&dir, None).unwrap();
    assert_eq!(r.len(), 1);
    assert!(r[0].compared >= 30, "{}", r[0].summary());
    assert_eq!(r[0].mismatches, 0, "{}", r[0].summary());
}

#[test]
fn replay_of_an_anchored_demo_reproduces_every_logged_cursor_value() {
    let root = TempRoot::new("replay-anchored");
    let dir = demo_with(root.path(), true, "anchored");
    let files = frames_files(&dir);
    assert_eq!(files.len(), 4, "{files:?}");
    for f in &files {
        let n = recording_names(f).unwrap();
        let start: TrackerStart =
            serde_json::from_slice(&std::fs::read(dir.join(&n.tracker)).unwrap()).unwrap();
        assert_eq!(start.format, "smg-tracker-start-2");
        let a = start.anchored.as_ref().expect("the anchored state");
        assert_eq!(a.reference_file, n.reference);
        assert_eq!(a.tracker.positions.len(), start.points.len(), "{f}");
        assert!(a.cursor_filter.y.is_some(), "{f}: the filter had run");
        let png = opencv::imgcodecs::imread(
            dir.join(&n.reference).to_str().unwrap(),
            opencv::imgcodecs::IMREAD_UNCHANGED,
        )
        .unwrap();
        use opencv::prelude::MatTraitConst;
        assert_eq!((png.cols(), png.rows()), (start.width, start.height));
        assert_eq!(png.typ(), opencv::core::CV_8UC1);
    }
    let before = listing(&dir);
    let o = smg(&["replay", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(out.matches(": identical:").count(), 4, "{out}");
    assert_eq!(
        listing(&dir),
        before,
        "replay wrote into the session folder"
    );
    assert_every_trial_matches_bit_for_bit(&dir);

    // Each change below is made to one trial and undone after.
    let bic = files
        .iter()
        .find(|f| f.contains("place-BIC_motion-prescribed"))
        .unwrap();
    let n = recording_names(bic).unwrap();
    let tracker_path = dir.join(&n.tracker);
    let original = std::fs::read(&tracker_path).unwrap();
    // The files are edited below as a recording made before checksums
    // were kept (else each edit is damage: tests/replay_damage.rs).
    std::fs::remove_file(dir.join(&n.checksums)).unwrap();
    let replay_bic = || {
        smg(&[
            "replay",
            dir.to_str().unwrap(),
            "--trial",
            "place-BIC_motion-prescribed_run-01",
        ])
    };
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v: serde_json::Value = serde_json::from_slice(&original).unwrap();
        f(&mut v);
        std::fs::write(&tracker_path, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
    };
    let error_naming = |o: &Output, what: &[&str]| {
        assert_eq!(o.status.code(), Some(2), "{}", text(o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("cannot replay"), "{}", text(o));
        for w in what {
            assert!(err.contains(w), "{w:?} not in: {}", text(o));
        }
    };

    // The saved state is what the replay starts from: the filter's last
    // time moved by a millisecond gives other cursor values (exit 1).
    edit(&|v| {
        let t: f64 = v["anchored"]["cursor_filter"]["y"][0]
            .as_str()
            .unwrap()
            .parse()
            .unwrap();
        v["anchored"]["cursor_filter"]["y"][0] = format!("{:?}", t - 1e-3).into();
    });
    let o = replay_bic();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("MISMATCH"));

    // A field missing, a list of the wrong length, an unreadable number:
    // errors naming the file and the field.
    edit(&|v| {
        v["anchored"]["tracker"]
            .as_object_mut()
            .unwrap()
            .remove("ok");
    });
    error_naming(&replay_bic(), &[&n.tracker, "missing field `ok`"]);
    edit(&|v| {
        v["anchored"]["tracker"]["ok"].as_array_mut().unwrap().pop();
    });
    error_naming(&replay_bic(), &[&n.tracker, "field `anchored.tracker.ok`"]);
    edit(&|v| {
        v["anchored"]["tracker"]["positions"][0][1] = "twelve".into();
    });
    error_naming(&replay_bic(), &[&n.tracker, "\"twelve\" is not a 64-bit"]);
    edit(&|v| {
        v.as_object_mut().unwrap().remove("anchored");
    });
    error_naming(&replay_bic(), &[&n.tracker, "field `anchored`", "missing"]);
    edit(&|v| {
        v["anchored"]["reference_file"] = "../elsewhere.png".into();
    });
    error_naming(&replay_bic(), &[&n.tracker, "anchored.reference_file"]);
    std::fs::write(&tracker_path, &original).unwrap();

    // The reference frame missing, or not the recording's size.
    let png = dir.join(&n.reference);
    let png_bytes = std::fs::read(&png).unwrap();
    std::fs::remove_file(&png).unwrap();
    error_naming(&replay_bic(), &[&n.reference, "cannot read"]);
    let small = opencv::core::Mat::new_rows_cols_with_default(
        8,
        8,
        opencv::core::CV_8UC1,
        opencv::core::Scalar::all(0.0),
    )
    .unwrap();
    opencv::imgcodecs::imwrite(png.to_str().unwrap(), &small, &opencv::core::Vector::new())
        .unwrap();
    error_naming(&replay_bic(), &[&n.reference, "8x8"]);
    std::fs::write(&png, &png_bytes).unwrap();

    // An anchored trial recorded in the first format (before the state was
    // saved) is refused with the reason; the others still replay.
    to_format_1(&dir, &n.tracker, &n.index);
    error_naming(
        &replay_bic(),
        &[&n.tracker, "smg-tracker-start-1", "cannot be replayed"],
    );
    let o = smg(&[
        "replay",
        dir.to_str().unwrap(),
        "--trial",
        "place-EXT_motion-prescribed_run-01",
    ]);
    assert!(o.status.success(), "{}", text(&o));
}

/// The quality events of `file` in the session's events.csv.
fn quality_events(dir: &Path, file: &str) -> Vec<String> {
    let rows = csv_rows(&dir.join("events.csv"));
    let col = |name: &str| rows[0].iter().position(|h| h == name).unwrap();
    let (kind, detail) = (col("kind"), col("detail"));
    rows[1..]
        .iter()
        .filter(|r| r[kind] == "quality" && r[detail].starts_with(&format!("{file} frame ")))
        .map(|r| r[detail].clone())
        .collect()
}

#[test]
fn replay_restores_the_quality_monitor_and_warns_on_the_same_frames() {
    // A noisy image of small motions, tracked by `paper`: the points
    // disagree, so the quality monitor warns during the trials, and a
    // condition that began before a trial is already lasting at its start
    // (the trial's first frame warns at once).
    let root = TempRoot::new("replay-quality");
    let mut cfg = DemoConfig::new(format!("{ROOT}/protocols/quick.toml"), root.path(), 5);
    cfg.profile = Profile::skilled(5);
    cfg.record = true;
    cfg.noise = 40.0;
    cfg.amp_px = 3.0;
    cfg.tracker = smg::tracking::TrackerConfig::Paper;
    cfg.pose_hold_s = 1.0;
    let report = run_demo(&cfg).unwrap();
    let dir = report.dir.clone();
    let files = frames_files(&dir);
    let mut fired = 0;
    // Trials whose first frame already warns of a lasting condition.
    let mut carried = Vec::new();
    for f in &files {
        let q = quality_events(&dir, f);
        fired += q.len();
        let start: TrackerStart = serde_json::from_str(
            &std::fs::read_to_string(dir.join(recording_names(f).unwrap().tracker)).unwrap(),
        )
        .unwrap();
        let saved = start.quality.expect("the monitor's timers are saved");
        let lasting = [": drifting:", ": false_saturation:"];
        if q.first().is_some_and(|e| {
            e.starts_with(&format!("{f} frame 0: ")) && lasting.iter().any(|w| e.contains(w))
        }) {
            assert!(
                saved.drifting_since.is_some() || saved.saturated_since.is_some(),
                "{f} warns at its first frame, so a timer was running: {saved:?}"
            );
            carried.push(f.clone());
        }
    }
    assert!(fired > 0, "no quality warning fired in {}", dir.display());
    assert!(
        !carried.is_empty(),
        "no trial began mid-condition in {}",
        dir.display()
    );
    let replays = replay_session(&dir, None).unwrap();
    for r in &replays {
        assert_eq!(r.verdict, Verdict::Identical, "{}", r.summary());
        assert!(
            r.summary().contains("quality warning changes"),
            "{}",
            r.summary()
        );
    }
    let changes: u64 = replays.iter().filter_map(|r| r.warnings_compared).sum();
    assert_eq!(changes as usize, fired, "every logged change was replayed");
    // Without the saved timers the replay warns late: with them cleared,
    // a trial that began mid-condition is a mismatch, named as such.
    for f in &carried {
        let path = dir.join(recording_names(f).unwrap().tracker);
        let text = std::fs::read_to_string(&path).unwrap();
        let mut start: TrackerStart = serde_json::from_str(&text).unwrap();
        start.quality = Some(Default::default());
        std::fs::remove_file(&path).unwrap();
        std::fs::write(&path, serde_json::to_string(&start).unwrap()).unwrap();
        // An edit, not damage: the sums are signed again for the new file.
        resign(&dir, f);
        let stem = f.trim_end_matches("_frames.csv");
        let r = &replay_session(&dir, Some(stem)).unwrap()[0];
        assert_eq!(r.verdict, Verdict::Differs, "{}", r.summary());
        assert!(
            r.summary()
                .contains("quality warnings differ: logged drifting at frame 0")
                || r.summary()
                    .contains("quality warnings differ: logged false_saturation at frame 0"),
            "{}",
            r.summary()
        );
        std::fs::remove_file(&path).unwrap();
        std::fs::write(&path, text).unwrap();
        resign(&dir, f);
        let r = &replay_session(&dir, Some(stem)).unwrap()[0];
        assert_eq!(r.verdict, Verdict::Identical, "{}", r.summary());
    }
}

#[test]
fn replay_of_a_demo_with_every_pose_a_reference_reproduces_every_logged_cursor_value() {
    // `tracking.robust.multi_reference` (issue #22): the live tracker takes
    // the accepted calibration's pose frames as further references, and
    // each trial's recording carries them (their frames beside the
    // reference frame, their points in the saved state).
    let root = TempRoot::new("replay-multi-ref");
    let mut cfg = DemoConfig::new(format!("{ROOT}/protocols/quick.toml"), root.path(), 5);
    cfg.profile = Profile::skilled(5);
    cfg.record = true;
    cfg.tracker = smg::tracking::TrackerConfig::Anchored;
    cfg.multi_reference = true;
    let dir = run_demo(&cfg).unwrap().dir;
    let files = frames_files(&dir);
    assert_eq!(files.len(), 4, "{files:?}");
    for f in &files {
        let n = recording_names(f).unwrap();
        let start: TrackerStart =
            serde_json::from_slice(&std::fs::read(dir.join(&n.tracker)).unwrap()).unwrap();
        assert!(start.tracking.robust.multi_reference, "{f}");
        let a = start.anchored.as_ref().expect("the anchored state");
        // Neutral, up and down: one further reference each (then the
        // keyframes held at the trial's start, by default since issue 22).
        let keys = a.tracker.keyframes;
        assert_eq!(a.extra_reference_files.len(), 3 + keys, "{f}");
        assert_eq!(a.tracker.extra_references.len(), 3 + keys, "{f}");
        for (file, pts) in a
            .extra_reference_files
            .iter()
            .zip(&a.tracker.extra_references)
        {
            assert!(dir.join(file).is_file(), "{file}");
            assert_eq!(pts.len(), start.points.len(), "{file}");
            assert!(pts.iter().any(Option::is_some), "{file}");
        }
    }
    assert_every_trial_matches_bit_for_bit(&dir);

    // The further references are part of the recording: a trial whose
    // reference frames are gone (as in a recording made before checksums
    // were kept, else it is damage) is not replayed without them.
    let n = recording_names(&files[0]).unwrap();
    let start: TrackerStart =
        serde_json::from_slice(&std::fs::read(dir.join(&n.tracker)).unwrap()).unwrap();
    for f in &start.anchored.as_ref().unwrap().extra_reference_files {
        std::fs::remove_file(dir.join(f)).unwrap();
    }
    std::fs::remove_file(dir.join(&n.checksums)).unwrap();
    let id = files[0].strip_suffix("_frames.csv").unwrap();
    let err = format!("{:#}", replay_session(&dir, None).unwrap_err());
    eprintln!("without its further references: {err}");
    assert!(err.contains(id), "{err}");
    let first = &start.anchored.as_ref().unwrap().extra_reference_files[0];
    assert!(err.contains(first.as_str()), "{err}");
}

#[test]
fn replay_of_a_demo_with_keyframes_reproduces_every_logged_cursor_value() {
    // `tracking.robust.keyframes` (issue #22): the live tracker makes
    // keyframes from the frames it tracks; those it holds at a trial's
    // start are in the recording beside the poses' (further references,
    // `keyframes` counting them), the later ones the replay makes again
    // from the same frames.
    let root = TempRoot::new("replay-keyframes");
    let mut cfg = DemoConfig::new(format!("{ROOT}/protocols/quick.toml"), root.path(), 5);
    cfg.profile = Profile::skilled(5);
    cfg.record = true;
    cfg.tracker = smg::tracking::TrackerConfig::Anchored;
    cfg.multi_reference = true;
    cfg.keyframes = true;
    let dir = run_demo(&cfg).unwrap().dir;
    let files = frames_files(&dir);
    assert_eq!(files.len(), 4, "{files:?}");
    let mut keyframes = 0;
    for f in &files {
        let n = recording_names(f).unwrap();
        let start: TrackerStart =
            serde_json::from_slice(&std::fs::read(dir.join(&n.tracker)).unwrap()).unwrap();
        assert!(start.tracking.robust.keyframes.is_some(), "{f}");
        let a = start.anchored.as_ref().expect("the anchored state");
        let k = a.tracker.keyframes;
        // The three poses' references, then the keyframes.
        assert_eq!(a.extra_reference_files.len(), 3 + k, "{f}");
        assert_eq!(a.tracker.extra_references.len(), 3 + k, "{f}");
        for file in &a.extra_reference_files {
            assert!(dir.join(file).is_file(), "{file}");
        }
        keyframes += k;
    }
    assert!(keyframes > 0, "no trial started with a keyframe held");
    assert_every_trial_matches_bit_for_bit(&dir);
}
