//! Reopening a session after its process ended: cut last rows are reported
//! and kept, unfinished trials are recorded as interrupted, and the session
//! goes on where it stopped.

mod support;

use std::fs::{self, OpenOptions};
use std::io::Write;
use std::path::Path;

use smg::session::store::Manifest;
use smg::session::{
    DamagedRange, EventKind, EventRow, StepRef, Store, StoreError, TrialKey, TrialOutcome,
    TrialStatus,
};
use support::store::{at, csv_rows, frame, new_session, t0, TempRoot};

fn append(path: &Path, bytes: &[u8]) {
    OpenOptions::new()
        .append(true)
        .open(path)
        .unwrap()
        .write_all(bytes)
        .unwrap();
}

fn bic() -> TrialKey {
    TrialKey::new("BIC", "prescribed").unwrap()
}

fn now() -> chrono::DateTime<chrono::Utc> {
    t0() + chrono::Duration::seconds(600)
}

fn session_with_notes(root: &TempRoot, notes: usize) -> std::path::PathBuf {
    let mut store = Store::create(root.path(), new_session("P03")).unwrap();
    store
        .enter_step(
            at(1.0),
            StepRef {
                index: 3,
                id: "BIC.prescribed.calibrate".into(),
            },
        )
        .unwrap();
    for i in 0..notes {
        store
            .log_event(&EventRow::new(
                at(2.0 + i as f64),
                EventKind::Note,
                "s",
                format!("note {i}"),
            ))
            .unwrap();
    }
    store.dir().to_path_buf()
}

#[test]
fn resume_continues_at_the_current_step() {
    let root = TempRoot::new("step");
    let dir = session_with_notes(&root, 2);
    let r = Store::open_existing_at(&dir, now()).unwrap();
    assert_eq!(
        r.current_step,
        Some(StepRef {
            index: 3,
            id: "BIC.prescribed.calibrate".into()
        })
    );
    assert_eq!(r.events.len(), 4, "session_start, step, 2 notes");
    let m = r.store.manifest();
    assert_eq!(m.resumes, vec![now()]);
    let ev = csv_rows(&dir.join("events.csv"));
    let last = ev.last().unwrap();
    assert_eq!(last[2], "session_resume");
    assert_eq!(
        last[0], "600",
        "seconds since session start by the wall clock"
    );
    assert_eq!(last[3], "BIC.prescribed.calibrate");
}

#[test]
fn a_cut_last_row_is_reported_kept_and_left_out() {
    let root = TempRoot::new("cut");
    let dir = session_with_notes(&root, 3);
    let events = dir.join("events.csv");
    let intact = fs::read(&events).unwrap();
    // A crash in the middle of a row, inside a quoted note.
    let cut = b"5.5,2025-03-04T10:00:05.500Z,note,s,\"half a no";
    append(&events, cut);

    let r = Store::open_existing_at(&dir, now()).unwrap();
    assert_eq!(r.events.len(), 5, "the cut row is not data");
    assert_eq!(r.events[4].detail, "note 2");
    assert_eq!(
        r.damaged,
        vec![DamagedRange {
            file: "events.csv".into(),
            offset: intact.len() as u64,
            len: cut.len() as u64 + 1,
            line: 7,
            found_at: now(),
        }]
    );
    assert_eq!(r.store.manifest().damaged, r.damaged);
    // The bytes are still there, now on a line of their own.
    let after = fs::read(&events).unwrap();
    assert_eq!(&after[..intact.len()], &intact[..]);
    assert_eq!(&after[intact.len()..intact.len() + cut.len()], cut);
    assert_eq!(after[intact.len() + cut.len()], b'\n');

    // New rows land after it and read back, with the fault logged.
    let mut store = r.store;
    store
        .log_event(&EventRow::new(
            at(700.0),
            EventKind::Note,
            "s",
            "after the crash",
        ))
        .unwrap();
    drop(store);
    let r2 = Store::open_existing_at(&dir, now()).unwrap();
    assert!(r2.damaged.is_empty(), "already known, not found again");
    let details: Vec<&str> = r2.events.iter().map(|e| e.detail.as_str()).collect();
    assert!(details.contains(&"after the crash"), "{details:?}");
    let fault = r2
        .events
        .iter()
        .find(|e| e.kind == EventKind::Fault)
        .unwrap();
    assert!(
        fault.detail.contains("events.csv at line 7"),
        "{}",
        fault.detail
    );
    assert!(!details.iter().any(|d| d.contains("half a no")));
}

#[test]
fn a_cut_row_recorded_but_not_yet_terminated_is_terminated_on_the_next_open() {
    let root = TempRoot::new("pending");
    let dir = session_with_notes(&root, 1);
    let surveys = dir.join("surveys.csv");
    let len = fs::metadata(&surveys).unwrap().len();
    let cut = b"9.0,2025-03-04T10:00:09.000Z,BIC.survey,BIC,sam,val";
    append(&surveys, cut);
    // As if the process died after writing the manifest, before the newline.
    let mpath = dir.join("session.json");
    let mut m: Manifest = serde_json::from_slice(&fs::read(&mpath).unwrap()).unwrap();
    m.damaged.push(DamagedRange {
        file: "surveys.csv".into(),
        offset: len,
        len: cut.len() as u64 + 1,
        line: 2,
        found_at: t0(),
    });
    fs::write(&mpath, serde_json::to_vec(&m).unwrap()).unwrap();

    let r = Store::open_existing_at(&dir, now()).unwrap();
    assert!(r.damaged.is_empty());
    assert!(r.surveys.is_empty());
    assert!(fs::read(&surveys).unwrap().ends_with(b"val\n"));
}

#[test]
fn a_damaged_row_in_the_middle_is_an_error_with_its_line() {
    let root = TempRoot::new("middle");
    let dir = session_with_notes(&root, 1);
    append(
        &dir.join("events.csv"),
        b"not,a,valid,row\n3.0,2025-03-04T10:00:03.000Z,note,s,x\n",
    );
    let e = Store::open_existing_at(&dir, now()).err().unwrap();
    match &e {
        StoreError::BadRow { path, line, .. } => {
            assert!(path.ends_with("events.csv"));
            assert_eq!(
                *line, 5,
                "header, session_start, step, note, then the bad row"
            );
        }
        other => panic!("{other}"),
    }
    assert!(e.to_string().contains("events.csv, line 5"), "{e}");
}

#[test]
fn a_folder_without_manifest_is_a_clear_error() {
    let root = TempRoot::new("nomanifest");
    let e = Store::open_existing(root.path()).err().unwrap();
    let msg = e.to_string();
    assert!(
        msg.contains("session.json") && msg.contains("not a session folder"),
        "{msg}"
    );
}

#[test]
fn an_unfinished_trial_is_marked_interrupted_and_the_redo_gets_the_next_run() {
    let root = TempRoot::new("interrupted");
    let mut store = Store::create(root.path(), new_session("P03")).unwrap();
    store
        .enter_step(
            at(50.0),
            StepRef {
                index: 9,
                id: "BIC.prescribed.trial2".into(),
            },
        )
        .unwrap();
    // one complete trial first
    let mut t = store.begin_trial(bic(), at(60.0)).unwrap();
    t.write_frame(&frame(0)).unwrap();
    store
        .finish_trial(t, TrialOutcome::new(TrialStatus::Complete, at(61.0)))
        .unwrap();
    // then one the process never finishes
    let mut t = store.begin_trial(bic(), at(100.0)).unwrap();
    for i in 0..10 {
        t.write_frame(&frame(i)).unwrap();
    }
    let frames_path = t.path().to_path_buf();
    append(&frames_path, b"10,0.33333,0.1,0.2,,,3"); // cut mid-row
    let frames_before = fs::read(&frames_path).unwrap();
    let dir = store.dir().to_path_buf();
    drop(t);
    drop(store);

    let r = Store::open_existing_at(&dir, now()).unwrap();
    assert_eq!(r.current_step.unwrap().id, "BIC.prescribed.trial2");
    assert_eq!(r.interrupted.len(), 1);
    let it = &r.interrupted[0];
    assert_eq!(it.status, TrialStatus::Interrupted);
    assert_eq!(it.run, Some(2));
    assert_eq!(it.frames, 10, "the cut frame is not counted");
    assert_eq!(it.start_t_s, Some(100.0));
    assert_eq!(it.started_at, Some(at(100.0).wall));
    let last_t = 9.0 / 30.0;
    assert!((it.end_t_s.unwrap() - (100.0 + last_t)).abs() < 1e-9);
    assert_eq!(
        it.frames_file,
        "sub-P03_ses-01_place-BIC_motion-prescribed_run-02_frames.csv"
    );
    assert_eq!(r.trials.len(), 2);
    assert_eq!(r.trials[0].status, TrialStatus::Complete);
    assert_eq!(r.damaged.len(), 1);
    assert_eq!(r.damaged[0].file, it.frames_file);
    assert_eq!(r.damaged[0].line, 12);
    // The per-frame file stays exactly as it was.
    assert_eq!(fs::read(&frames_path).unwrap(), frames_before);

    let rows = csv_rows(&dir.join("trials.csv"));
    assert_eq!(rows.len(), 3);
    assert_eq!(rows[2][7], "interrupted");
    let ev = csv_rows(&dir.join("events.csv"));
    let kinds: Vec<&str> = ev.iter().skip(1).map(|r| r[2].as_str()).collect();
    assert_eq!(
        kinds,
        [
            "session_start",
            "step",
            "trial_start",
            "trial_end",
            "trial_start",
            "session_resume",
            "fault",
            "trial_interrupted"
        ]
    );

    // The redo.
    let mut store = r.store;
    let redo = store.begin_trial(bic(), at(700.0)).unwrap();
    assert_eq!(redo.run(), 3);
    drop(redo);
    drop(store);
    // Opening again: the interrupted trial is known, the new unfinished one is found.
    let r2 = Store::open_existing_at(&dir, now()).unwrap();
    assert_eq!(r2.interrupted.len(), 1);
    assert_eq!(r2.interrupted[0].run, Some(3));
    assert_eq!(r2.interrupted[0].frames, 0);
    assert_eq!(
        r2.trials.len(),
        3,
        "complete, interrupted run 2, interrupted run 3"
    );
}

#[test]
fn a_trial_cut_while_its_header_was_written_is_interrupted_with_no_frames() {
    let root = TempRoot::new("cuthdr");
    let store = Store::create(root.path(), new_session("P03")).unwrap();
    let dir = store.dir().to_path_buf();
    drop(store);
    let name = "sub-P03_ses-01_place-TRA_motion-prescribed_run-01_frames.csv";
    fs::write(dir.join(name), "frame,t_s,targ").unwrap();
    let r = Store::open_existing_at(&dir, now()).unwrap();
    assert_eq!(r.interrupted.len(), 1);
    let it = &r.interrupted[0];
    assert_eq!(
        (it.placement.as_str(), it.frames, it.started_at),
        ("TRA", 0, None)
    );
    assert_eq!(
        fs::read_to_string(dir.join(name)).unwrap(),
        "frame,t_s,targ"
    );
}

#[test]
fn the_resume_says_where_it_continues_and_whether_the_last_process_stopped_cleanly() {
    // Killed: no session_stop after the start.
    let root = TempRoot::new("unclean");
    let dir = session_with_notes(&root, 1);
    let r = Store::open_existing_at(&dir, now()).unwrap();
    let detail = r
        .store
        .manifest()
        .current_step
        .as_ref()
        .map(|s| s.id.clone())
        .unwrap();
    assert_eq!(detail, "BIC.prescribed.calibrate");
    let ev = csv_rows(&dir.join("events.csv"));
    let last = ev.last().unwrap();
    assert_eq!(last[2], "session_resume");
    assert!(
        last[4].contains("continues at step 4 (BIC.prescribed.calibrate)"),
        "{last:?}"
    );
    assert!(
        last[4].contains("ended without stopping cleanly")
            && last[4].contains("its last event: note at 2.000 s"),
        "{last:?}"
    );
    drop(r);

    // Stopped cleanly this time: a session_stop after the resume.
    let mut r = Store::open_existing_at(&dir, now() + chrono::Duration::seconds(60)).unwrap();
    let ev = csv_rows(&dir.join("events.csv"));
    assert!(
        ev.last().unwrap()[4].contains("ended without stopping cleanly"),
        "the first resume's process did not stop either: {:?}",
        ev.last()
    );
    r.store
        .log_event(&EventRow::new(
            at(700.0),
            EventKind::SessionStop,
            "BIC.prescribed.calibrate",
            "stopped at step 4",
        ))
        .unwrap();
    drop(r);
    let _r = Store::open_existing_at(&dir, now() + chrono::Duration::seconds(120)).unwrap();
    let ev = csv_rows(&dir.join("events.csv"));
    let last = ev.last().unwrap();
    assert_eq!(last[2], "session_resume");
    assert!(
        last[4].contains(
            "the previous process stopped cleanly at 700.000 s in step BIC.prescribed.calibrate"
        ),
        "{last:?}"
    );
}

/// Issue #15 item 4: a trial found unfinished on resume says which way the
/// previous process left it: stopped cleanly by the investigator (with the
/// stop's reason from `events.csv`), or ended without stopping.
#[test]
fn an_unfinished_trial_says_whether_the_session_was_stopped_cleanly_or_the_process_ended() {
    for clean in [true, false] {
        let root = TempRoot::new(if clean { "stop-clean" } else { "stop-killed" });
        let mut store = Store::create(root.path(), new_session("P04")).unwrap();
        let mut t = store.begin_trial(bic(), at(100.0)).unwrap();
        for i in 0..5 {
            t.write_frame(&frame(i)).unwrap();
        }
        if clean {
            store
                .log_event(&EventRow::new(
                    at(101.0),
                    EventKind::SessionStop,
                    "BIC.prescribed.trial1",
                    "stopped at step 9 (BIC.prescribed.trial1): the investigator quit (q); \
                     the session stays in progress",
                ))
                .unwrap();
        }
        let dir = store.dir().to_path_buf();
        drop(t);
        drop(store);
        let r = Store::open_existing_at(&dir, now()).unwrap();
        let reason = &r.interrupted[0].reason;
        if clean {
            assert_eq!(
                reason,
                "the session was stopped cleanly during the trial (the investigator quit (q)); \
                 its row was written on resume"
            );
        } else {
            assert!(
                reason.contains("without stopping cleanly")
                    && !reason.contains("stopped cleanly during"),
                "{reason}"
            );
        }
    }
}
