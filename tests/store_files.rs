//! The session folder a store writes: layout, headers, never overwriting,
//! label checks, atomic manifest updates, and reading everything back.

mod support;

use std::fs;

use smg::session::metrics::{trial_errors, Segment};
use smg::session::records::{
    trials_header, CALIBRATIONS_HEADER, EVENTS_HEADER, FRAMES_HEADER, SURVEYS_HEADER,
};
use smg::session::store::{frames_file_name, Manifest};
use smg::session::{
    CalibrationRow, EventKind, EventRow, Label, Pose, SessionStatus, StepRef, Store, StoreError,
    SurveyRow, TrialKey, TrialOutcome, TrialStatus,
};
use support::store::{at, csv_rows, frame, new_session, t0, TempRoot, SEGMENTS};

fn bic() -> TrialKey {
    TrialKey::new("BIC", "prescribed").unwrap()
}

#[test]
fn create_lays_out_the_session_folder_with_headers_and_manifest() {
    let root = TempRoot::new("layout");
    let store = Store::create(root.path(), new_session("P03")).unwrap();
    let dir = root.path().join("sub-P03").join("ses-01");
    assert_eq!(store.dir(), dir);
    for (file, header) in [
        ("events.csv", EVENTS_HEADER),
        ("surveys.csv", SURVEYS_HEADER),
        ("calibrations.csv", CALIBRATIONS_HEADER),
    ] {
        assert_eq!(csv_rows(&dir.join(file))[0], header, "{file}");
    }
    let trials = csv_rows(&dir.join("trials.csv"));
    assert_eq!(trials, vec![trials_header(&SEGMENTS)]);
    assert!(trials[0].contains(&"mae_fast_sine".to_string()));
    assert!(trials[0].contains(&"rmse_rapid".to_string()));

    let m: Manifest = serde_json::from_slice(&fs::read(dir.join("session.json")).unwrap()).unwrap();
    assert_eq!(&m, store.manifest());
    assert_eq!(m.participant.as_str(), "P03");
    assert_eq!(m.session, 1);
    assert_eq!(m.status, SessionStatus::InProgress);
    assert_eq!(m.software.name, "smg");
    assert_eq!(m.software.version, env!("CARGO_PKG_VERSION"));
    assert_eq!(m.protocol.sha256.len(), 64);
    assert_eq!(m.source.roi.unwrap().w, 512);
    assert_eq!(m.tracking["select"]["max_corners"], 60);
    assert_eq!(m.seeds["trajectory"], 7);
    assert_eq!(m.started_at, t0());

    let events = csv_rows(&dir.join("events.csv"));
    assert_eq!(
        events[1],
        ["0", "2025-03-04T10:00:00.000Z", "session_start", "", ""]
    );
}

#[test]
fn sessions_get_the_next_number_and_never_reuse_a_folder() {
    let root = TempRoot::new("sesnum");
    let a = Store::create(root.path(), new_session("P03")).unwrap();
    let b = Store::create(root.path(), new_session("P03")).unwrap();
    assert!(a.dir().ends_with("sub-P03/ses-01"));
    assert!(b.dir().ends_with("sub-P03/ses-02"));
    assert_eq!(b.manifest().session, 2);
    // A folder left by hand (or by a creation cut short) is skipped, not reused.
    fs::create_dir(root.path().join("sub-P03/ses-07")).unwrap();
    let c = Store::create(root.path(), new_session("P03")).unwrap();
    assert!(c.dir().ends_with("sub-P03/ses-08"));
    assert!(fs::read_dir(root.path().join("sub-P03/ses-07"))
        .unwrap()
        .next()
        .is_none());
    // Another participant starts at 1.
    let d = Store::create(root.path(), new_session("P04")).unwrap();
    assert!(d.dir().ends_with("sub-P04/ses-01"));
}

#[test]
fn a_repeated_trial_gets_the_next_run_and_leaves_the_first_untouched() {
    let root = TempRoot::new("runs");
    let mut store = Store::create(root.path(), new_session("P03")).unwrap();
    let mut t1 = store.begin_trial(bic(), at(10.0)).unwrap();
    assert_eq!(t1.run(), 1);
    assert_eq!(
        t1.file_name(),
        "sub-P03_ses-01_place-BIC_motion-prescribed_run-01_frames.csv"
    );
    for i in 0..5 {
        t1.write_frame(&frame(i)).unwrap();
    }
    let first_path = t1.path().to_path_buf();
    store
        .finish_trial(t1, TrialOutcome::new(TrialStatus::Complete, at(20.0)))
        .unwrap();
    let first_bytes = fs::read(&first_path).unwrap();

    let mut t2 = store.begin_trial(bic(), at(30.0)).unwrap();
    assert_eq!(t2.run(), 2);
    assert!(t2.file_name().ends_with("_run-02_frames.csv"));
    t2.write_frame(&frame(0)).unwrap();
    assert_eq!(fs::read(&first_path).unwrap(), first_bytes);

    // Other keys count their own runs; a task is part of the key.
    let other = store
        .begin_trial(TrialKey::new("BIC", "selfselected").unwrap(), at(40.0))
        .unwrap();
    assert_eq!(other.run(), 1);
    let u = store
        .begin_trial(bic().with_task("letterU").unwrap(), at(41.0))
        .unwrap();
    assert_eq!(u.run(), 1);
    assert!(u.file_name().contains("_task-letterU_run-01"));
}

#[test]
fn a_frames_file_already_on_disk_is_never_overwritten() {
    let root = TempRoot::new("nooverwrite");
    let mut store = Store::create(root.path(), new_session("P03")).unwrap();
    let p = Label::new("P03").unwrap();
    // e.g. copied back by a data manager; run 1 and 3 exist
    for run in [1, 3] {
        fs::write(
            store.dir().join(frames_file_name(&p, 1, &bic(), run)),
            "precious\n",
        )
        .unwrap();
    }
    let t = store.begin_trial(bic(), at(1.0)).unwrap();
    assert_eq!(t.run(), 4);
    for run in [1, 3] {
        let f = store.dir().join(frames_file_name(&p, 1, &bic(), run));
        assert_eq!(fs::read_to_string(f).unwrap(), "precious\n");
    }
}

#[test]
fn labels_that_could_leave_the_sessions_root_are_refused_with_the_rule() {
    for bad in [
        "../x",
        "",
        "P 03",
        "P03/..",
        "Pé",
        "..",
        "a.b",
        &"x".repeat(33),
    ] {
        let e = Label::new(bad).unwrap_err().to_string();
        assert!(e.contains("ASCII letters and digits"), "{bad:?}: {e}");
        if !bad.is_empty() {
            assert!(
                e.contains(&format!("{bad:?}")),
                "the message names the label: {e}"
            );
        }
        // Each part of a trial key is checked as a label, with that reason.
        for e in [
            TrialKey::new(bad, "prescribed").unwrap_err(),
            TrialKey::new("BIC", bad).unwrap_err(),
            bic().with_task(bad).unwrap_err(),
        ] {
            assert!(
                e.to_string().contains("ASCII letters and digits"),
                "{bad:?}: {e}"
            );
        }
    }
    // Labels are validated even when they come from a file.
    let json = r#""../../etc""#;
    let e = serde_json::from_str::<Label>(json).unwrap_err().to_string();
    assert!(e.contains("ASCII letters and digits"), "{e}");
}

#[test]
fn every_row_is_on_disk_as_soon_as_it_is_written() {
    let root = TempRoot::new("flush");
    let mut store = Store::create(root.path(), new_session("P03")).unwrap();
    let mut t = store.begin_trial(bic(), at(1.0)).unwrap();
    for i in 0..3 {
        t.write_frame(&frame(i)).unwrap();
        // read by another handle, without any sync or drop
        let rows = csv_rows(t.path());
        assert_eq!(rows.len(), 2 + i as usize);
        assert_eq!(rows[1 + i as usize][0], i.to_string());
    }
    store
        .log_event(&EventRow::new(
            at(2.0),
            EventKind::Note,
            "bic",
            "participant sneezed",
        ))
        .unwrap();
    let ev = csv_rows(&store.dir().join("events.csv"));
    assert_eq!(ev.last().unwrap()[4], "participant sneezed");
}

#[test]
fn finish_trial_writes_its_row_with_metrics_per_segment() {
    let root = TempRoot::new("trialrow");
    let mut store = Store::create(root.path(), new_session("P03")).unwrap();
    store
        .enter_step(
            at(5.0),
            StepRef {
                index: 4,
                id: "BIC.prescribed.trial1".into(),
            },
        )
        .unwrap();
    let mut t = store.begin_trial(bic(), at(10.0)).unwrap();
    let frames: Vec<_> = (0..60).map(frame).collect();
    for f in &frames {
        t.write_frame(f).unwrap();
    }
    let segs = [
        Segment::new("stair", 0.0, 1.0),
        Segment::new("slow_sine", 1.0, 2.0),
    ];
    let errors = trial_errors(&frames, &segs);
    let mut outcome = TrialOutcome::new(TrialStatus::Complete, at(12.0));
    outcome.errors = Some(errors.clone());
    outcome.updown_distance_px = Some(12.25);
    outcome.dropped_frames = 2;
    let rec = store.finish_trial(t, outcome).unwrap();
    assert_eq!(rec.frames, 60);
    assert_eq!(rec.run, Some(1));

    let rows = csv_rows(&store.dir().join("trials.csv"));
    assert_eq!(rows.len(), 2);
    let h = &rows[0];
    let cell = |name: &str| rows[1][h.iter().position(|c| c == name).unwrap()].clone();
    assert_eq!(cell("participant"), "P03");
    assert_eq!(cell("session"), "01");
    assert_eq!(cell("placement"), "BIC");
    assert_eq!(cell("motion"), "prescribed");
    assert_eq!(cell("run"), "01");
    assert_eq!(cell("status"), "complete");
    assert_eq!(cell("started_at"), "2025-03-04T10:00:10.000Z");
    assert_eq!(cell("ended_at"), "2025-03-04T10:00:12.000Z");
    assert_eq!(cell("frames"), "60");
    assert_eq!(cell("dropped_frames"), "2");
    let overall = errors.overall.unwrap();
    assert_eq!(cell("mae").parse::<f64>().unwrap(), overall.mae);
    assert_eq!(cell("rmse").parse::<f64>().unwrap(), overall.rmse);
    assert_eq!(
        cell("mae_slow_sine").parse::<f64>().unwrap(),
        errors.segments[1].stats.unwrap().mae
    );
    // segments of the session the trial did not report stay empty
    assert_eq!(cell("mae_rapid"), "");
    assert_eq!(cell("updown_distance_px"), "12.25");
    assert_eq!(cell("latency_median_ms"), "");
    assert_eq!(cell("frames_file"), rec.frames_file);

    let ev = csv_rows(&store.dir().join("events.csv"));
    let kinds: Vec<&str> = ev.iter().map(|r| r[2].as_str()).collect();
    assert_eq!(
        kinds,
        ["kind", "session_start", "step", "trial_start", "trial_end"]
    );
    assert_eq!(
        ev[3][3], "BIC.prescribed.trial1",
        "events carry the current step"
    );
    assert_eq!(ev[3][4], rec.frames_file);
}

#[test]
fn metrics_for_a_segment_the_session_lacks_are_an_error_naming_it() {
    let root = TempRoot::new("unknownseg");
    let mut store = Store::create(root.path(), new_session("P03")).unwrap();
    let t = store.begin_trial(bic(), at(1.0)).unwrap();
    let mut o = TrialOutcome::new(TrialStatus::Complete, at(2.0));
    o.errors = Some(trial_errors::<smg::session::FrameRow>(
        &[],
        &[Segment::new("zigzag", 0.0, 1.0)],
    ));
    let e = store.finish_trial(t, o).unwrap_err();
    assert!(matches!(&e, StoreError::UnknownSegment { name, .. } if name == "zigzag"));
    assert!(
        e.to_string().contains("stair, slow_sine, fast_sine, rapid"),
        "{e}"
    );
}

#[test]
fn not_viable_and_session_end_are_recorded() {
    let root = TempRoot::new("notviable");
    let mut store = Store::create(root.path(), new_session("P03")).unwrap();
    let key = TrialKey::new("SCM", "prescribed").unwrap();
    let rec = store
        .record_not_viable(&key, at(100.0), "3 recalibrations without adequate control")
        .unwrap();
    assert_eq!(rec.status, TrialStatus::NotViable);
    assert_eq!(rec.run, None);
    store
        .finish_session(SessionStatus::Completed, at(200.0))
        .unwrap();

    let rows = csv_rows(&store.dir().join("trials.csv"));
    assert_eq!(rows[1][7], "not_viable");
    assert_eq!(rows[1][6], "", "no run for a combination never run");
    assert_eq!(
        rows[1].last().unwrap(),
        "3 recalibrations without adequate control"
    );
    let ev = csv_rows(&store.dir().join("events.csv"));
    assert_eq!(ev[2][2], "not_viable");
    assert!(ev[2][4].starts_with("place-SCM motion-prescribed: 3 recal"));
    assert_eq!(ev[3][2..5], ["session_end", "", "completed"]);
    let m = store.manifest();
    assert_eq!(m.status, SessionStatus::Completed);
    assert_eq!(m.ended_at, Some(at(200.0).wall));
}

#[test]
fn rows_read_back_exactly_including_awkward_text() {
    let root = TempRoot::new("roundtrip");
    let mut store = Store::create(root.path(), new_session("P03")).unwrap();
    let note = EventRow::new(
        at(1.5),
        EventKind::Note,
        "intake",
        "said \"super fun\", then:\nlaughed",
    );
    store.log_event(&note).unwrap();
    let survey = SurveyRow {
        t_s: 2.25,
        wall_time: at(2.25).wall,
        step: "BIC.survey".into(),
        placement: "BIC".into(),
        instrument: "free".into(),
        item: "comments".into(),
        response: "tape itched, a bit;\r\n\"ok\" otherwise".into(),
        simulated: true,
        status: smg::session::records::SurveyStatus::Answered,
        reason: String::new(),
    };
    store.log_survey(&survey).unwrap();
    let cal = CalibrationRow {
        t_s: 3.0,
        wall_time: at(3.0).wall,
        placement: "BIC".into(),
        motion: "prescribed".into(),
        attempt: 2,
        pose: Pose::Down,
        point: 17,
        x: 255.125,
        y: 301.5,
        tracked: false,
        accepted: false,
        reason: "participant felt no control".into(),
        suitability: Some(smg::tracking::suitability::Verdict::Marginal),
        suitability_reason: Some(smg::tracking::suitability::Reason::Motion),
        suitability_frames: Some(210),
        suitability_points: Some(18),
        suitability_trackable: Some(16),
        suitability_corner_quality: Some(6.25),
        suitability_amplitude_px: Some(3.5),
        suitability_jitter_px: Some(0.125),
        suitability_snr: Some(28.0),
        suitability_coherence: Some(0.9375),
        suitability_sliding: Some(0.0625),
        suitability_separability: None,
    };
    store.log_calibration(&cal).unwrap();
    let dir = store.dir().to_path_buf();
    drop(store);
    let r = Store::open_existing(&dir).unwrap();
    assert_eq!(r.events[1], note);
    assert_eq!(r.surveys, vec![survey]);
    assert_eq!(r.calibrations, vec![cal]);
    assert!(r.damaged.is_empty());
    assert!(r.interrupted.is_empty());
}

#[test]
fn a_file_with_another_header_is_refused_not_appended_to() {
    let root = TempRoot::new("header");
    let store = Store::create(root.path(), new_session("P03")).unwrap();
    let dir = store.dir().to_path_buf();
    drop(store);
    let path = dir.join("surveys.csv");
    fs::write(
        &path,
        "t_s,wall_time,step,instrument,item,response\n1,x,s,sam,valence,5\n",
    )
    .unwrap();
    let before = fs::read(&path).unwrap();
    let e = Store::open_existing(&dir).err().unwrap();
    match &e {
        StoreError::HeaderMismatch {
            path: p,
            found,
            expected,
        } => {
            assert_eq!(p, &path);
            assert!(!found.contains("placement"));
            assert!(expected.contains("placement"));
        }
        other => panic!("{other}"),
    }
    assert!(e.to_string().contains("surveys.csv"), "{e}");
    assert_eq!(fs::read(&path).unwrap(), before, "nothing appended");
}

#[test]
fn trials_header_must_match_the_sessions_segments() {
    let root = TempRoot::new("trialhdr");
    let store = Store::create(root.path(), new_session("P03")).unwrap();
    let dir = store.dir().to_path_buf();
    drop(store);
    // The manifest now claims other segments than trials.csv was made with.
    let mpath = dir.join("session.json");
    let mut m: Manifest = serde_json::from_slice(&fs::read(&mpath).unwrap()).unwrap();
    m.trial_segments.pop();
    fs::write(&mpath, serde_json::to_vec(&m).unwrap()).unwrap();
    let e = Store::open_existing(&dir).err().unwrap();
    assert!(
        matches!(&e, StoreError::HeaderMismatch { path, .. } if path.ends_with("trials.csv")),
        "{e}"
    );
}

#[test]
fn segment_ids_that_cannot_name_a_column_are_refused() {
    let root = TempRoot::new("segid");
    for bad in ["", "mae,x", "a b", "s\"q", "dup"] {
        let mut s = new_session("P03");
        s.trial_segments = vec!["dup".into(), bad.into()];
        let e = Store::create(root.path(), s).err().unwrap();
        assert!(
            matches!(&e, StoreError::BadSegmentId { name, .. } if name == bad),
            "{e}"
        );
        assert!(e.to_string().contains("letters, digits and '_'"), "{e}");
    }
    assert!(!root.path().join("sub-P03").exists(), "nothing created");
}

#[test]
fn protocol_ids_name_files_in_camel_case() {
    let root = TempRoot::new("camel");
    let mut store = Store::create(root.path(), new_session("P03")).unwrap();
    let key = TrialKey {
        placement: Label::from_id("SCM").unwrap(),
        motion: Label::from_id("self_selected").unwrap(),
        task: Some(Label::from_id("letter_u").unwrap()),
    };
    let t = store.begin_trial(key, at(1.0)).unwrap();
    assert_eq!(
        t.file_name(),
        "sub-P03_ses-01_place-SCM_motion-selfSelected_task-letterU_run-01_frames.csv"
    );
}

#[test]
fn manifest_updates_are_atomic_for_a_concurrent_reader() {
    let root = TempRoot::new("atomic");
    let mut store = Store::create(root.path(), new_session("P03")).unwrap();
    let path = store.dir().join("session.json");
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let reader = {
        let (path, stop) = (path.clone(), stop.clone());
        std::thread::spawn(move || {
            let (mut reads, mut last) = (0u32, None);
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let bytes = fs::read(&path).expect("session.json always exists");
                let m: Manifest = serde_json::from_slice(&bytes).unwrap_or_else(|e| {
                    panic!(
                        "partial manifest ({e}): {}",
                        String::from_utf8_lossy(&bytes)
                    )
                });
                let idx = m.current_step.map(|s| s.index);
                assert!(idx >= last, "steps only move forward");
                last = idx;
                reads += 1;
            }
            reads
        })
    };
    for i in 0..300 {
        store
            .enter_step(
                at(i as f64),
                StepRef {
                    index: i,
                    id: format!("step{i}"),
                },
            )
            .unwrap();
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let reads = reader.join().unwrap();
    assert!(reads > 0);
    let m: Manifest = serde_json::from_slice(&fs::read(&path).unwrap()).unwrap();
    assert_eq!(m.current_step.unwrap().id, "step299");
}

#[test]
fn a_leftover_temporary_manifest_does_not_matter() {
    let root = TempRoot::new("tmpleft");
    let mut store = Store::create(root.path(), new_session("P03")).unwrap();
    // what a crash in the middle of writing the temporary file leaves
    fs::write(
        store.dir().join(".session.json.tmp"),
        "{\"format\": \"smg-ses",
    )
    .unwrap();
    let dir = store.dir().to_path_buf();
    let r = Store::open_existing(&dir).unwrap();
    assert_eq!(r.current_step, None);
    store = r.store;
    store
        .enter_step(
            at(1.0),
            StepRef {
                index: 1,
                id: "consent".into(),
            },
        )
        .unwrap();
    let m: Manifest = serde_json::from_slice(&fs::read(dir.join("session.json")).unwrap()).unwrap();
    assert_eq!(m.current_step.unwrap().id, "consent");
}

#[test]
fn frames_header_is_the_documented_one() {
    let root = TempRoot::new("frameshdr");
    let mut store = Store::create(root.path(), new_session("P03")).unwrap();
    let mut t = store.begin_trial(bic(), at(1.0)).unwrap();
    let mut two_d = frame(0);
    two_d.target_x = Some(0.5);
    two_d.cursor_x = Some(0.25);
    t.write_frame(&frame(1)).unwrap();
    t.write_frame(&two_d).unwrap();
    let rows = csv_rows(t.path());
    assert_eq!(rows[0], FRAMES_HEADER);
    assert_eq!(
        rows[0],
        [
            "frame",
            "t_s",
            "target_y",
            "cursor_y",
            "target_x",
            "cursor_x",
            "points_ok",
            "segment"
        ]
    );
    // 1-D: empty x cells
    assert_eq!(
        rows[1],
        [
            "1",
            &(1.0f64 / 30.0).to_string(),
            "0.01",
            "0.02",
            "",
            "",
            "29",
            "stair"
        ]
    );
    assert_eq!(rows[2][4..6], ["0.5", "0.25"]);
}
