//! `smg export redcap` through the real binary, on sessions `smg demo`
//! makes: the import file has `record_id` first and the dictionary's field
//! names exactly, every value passes its field (type, choices, min and max:
//! `dataset::redcap::check_import`), the surveys of every placement are
//! there as repeating instances, each session is a `visit` instance with
//! its date and start in REDCap's import format (`YYYY-MM-DD`,
//! `YYYY-MM-DD HH:MM:SS`), its status and simulated mark, every SAM
//! carries its session and date, the same sessions give the same bytes, an
//! existing output is refused, and a damaged session is named and left out
//! unless `--include-damaged`.

use std::collections::BTreeMap;
use std::path::Path;

use smg::dataset::redcap::{check_import, import_columns, Dictionary};

mod support;

use support::data::smg;

/// The quick protocol's demo for `participant` with `seed`.
fn demo(root: &Path, participant: &str, seed: &str) {
    support::data::demo(root, &["--participant", participant, "--seed", seed]);
}

fn rows(text: &str) -> Vec<BTreeMap<String, String>> {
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

#[test]
fn two_participants_export_as_redcap_records_with_valid_values() {
    let tmp = support::TempDir::new("redcap");
    let root = tmp.path().join("sessions");
    std::thread::scope(|s| {
        s.spawn(|| demo(&root, "P01", "1"));
        s.spawn(|| demo(&root, "P02", "2"));
    });
    let out_a = tmp.path().join("a.csv");
    let r = smg(&[
        "export",
        "redcap",
        root.to_str().unwrap(),
        "--out",
        out_a.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    // quick's own placement instrument is not in the paper's dictionary:
    // said, not silently dropped.
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("not in the import file") && err.contains("control."),
        "{err}"
    );
    let text = std::fs::read_to_string(&out_a).unwrap();
    let dict = Dictionary::builtin();

    // Columns: record_id first, the repeat pair, then the dictionary's names.
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    assert_eq!(header, import_columns(&dict));
    assert_eq!(header[0], "record_id");
    assert_eq!(check_import(&dict, &text), Vec::<String>::new());

    let rows = rows(&text);
    let base: Vec<_> = rows
        .iter()
        .filter(|r| r["redcap_repeat_instrument"].is_empty())
        .collect();
    assert_eq!(
        base.iter()
            .map(|r| r["record_id"].as_str())
            .collect::<Vec<_>>(),
        ["P01", "P02"]
    );
    for b in &base {
        // The intake's answers and the final ranking are on the base row.
        assert!(!b["age"].is_empty() && !b["cohort"].is_empty(), "{b:?}");
        assert!(!b["usefulness_robotic"].is_empty(), "{b:?}");
    }
    // The SAM, a repeating instrument: numbered instances from 1, each with
    // its timepoint (quick gives it at intake).
    for p in ["P01", "P02"] {
        let sam: Vec<_> = rows
            .iter()
            .filter(|r| r["record_id"] == p && r["redcap_repeat_instrument"] == "sam")
            .collect();
        assert!(!sam.is_empty(), "{p}: {rows:?}");
        let inst: Vec<&str> = sam
            .iter()
            .map(|r| r["redcap_repeat_instance"].as_str())
            .collect();
        let want: Vec<String> = (1..=sam.len()).map(|i| i.to_string()).collect();
        assert_eq!(inst, want);
        assert!(sam.iter().all(|r| !r["sam_valence"].is_empty()));
        assert!(
            sam.iter().any(|r| r["sam_timepoint"] == "intake"),
            "{sam:?}"
        );
    }
    // One visit per session: its number, date and start as session.json
    // has them, in REDCap's import format; its status; simulated.
    for p in ["P01", "P02"] {
        let m: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(root.join(format!("sub-{p}/ses-01/session.json"))).unwrap(),
        )
        .unwrap();
        let started = m["started_at"].as_str().unwrap(); // 2026-12-16T18:35:14.600Z
        let visits: Vec<_> = rows
            .iter()
            .filter(|r| r["record_id"] == p && r["redcap_repeat_instrument"] == "visit")
            .collect();
        assert_eq!(visits.len(), 1, "{p}: {visits:?}");
        let v = visits[0];
        assert_eq!(v["redcap_repeat_instance"], "1");
        assert_eq!(v["visit_session"], "1");
        assert_eq!(v["visit_date"], started[..10]);
        assert_eq!(v["visit_start"], started[..19].replace('T', " "));
        assert_eq!(v["visit_status"], "completed");
        assert_eq!(v["visit_simulated"], "1");
        assert_eq!(
            v["visit_protocol_sha256"],
            m["protocol"]["sha256"].as_str().unwrap()
        );
        // The SAM's date is its first answer's (quick gives one SAM).
        let surveys =
            std::fs::read_to_string(root.join(format!("sub-{p}/ses-01/surveys.csv"))).unwrap();
        let answered = surveys
            .lines()
            .find(|l| l.contains(",sam,valence,"))
            .and_then(|l| l.split(',').nth(1))
            .unwrap();
        for sam in rows
            .iter()
            .filter(|r| r["record_id"] == p && r["redcap_repeat_instrument"] == "sam")
        {
            assert_eq!(sam["sam_session"], "1");
            assert_eq!(sam["sam_date"], answered[..10], "{sam:?}");
        }
    }

    // The surveys' answers are the session's: one surveys.csv value, carried.
    let surveys = std::fs::read_to_string(root.join("sub-P01/ses-01/surveys.csv")).unwrap();
    let age = surveys
        .lines()
        .find(|l| l.contains(",intake,age,"))
        .and_then(|l| l.split(',').nth(6))
        .unwrap()
        .to_string();
    assert_eq!(base[0]["age"], age);

    // Same sessions, same bytes; an existing file is refused.
    let out_b = tmp.path().join("b.csv");
    let r = smg(&[
        "export",
        "redcap",
        root.to_str().unwrap(),
        "--out",
        out_b.to_str().unwrap(),
    ]);
    assert!(r.status.success());
    assert_eq!(
        std::fs::read(&out_a).unwrap(),
        std::fs::read(&out_b).unwrap()
    );
    let r = smg(&[
        "export",
        "redcap",
        root.to_str().unwrap(),
        "--out",
        out_a.to_str().unwrap(),
    ]);
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("exists; smg never overwrites"), "{err}");
    assert_eq!(
        std::fs::read(&out_a).unwrap(),
        std::fs::read(&out_b).unwrap()
    );

    // A damaged session (its surveys cut mid-row) is named and left out.
    let cut = root.join("sub-P02/ses-01/surveys.csv");
    let mut bytes = std::fs::read(&cut).unwrap();
    bytes.truncate(bytes.len() - 7);
    std::fs::write(&cut, &bytes).unwrap();
    let out_c = tmp.path().join("c.csv");
    let r = smg(&[
        "export",
        "redcap",
        root.to_str().unwrap(),
        "--out",
        out_c.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("sub-P02/ses-01: damaged") && err.contains("left out"),
        "{err}"
    );
    let c = std::fs::read_to_string(&out_c).unwrap();
    assert!(!c.contains("\r\nP02,"), "P02 left out:\n{c}");
    let out_d = tmp.path().join("d.csv");
    let r = smg(&[
        "export",
        "redcap",
        root.to_str().unwrap(),
        "--out",
        out_d.to_str().unwrap(),
        "--include-damaged",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(std::fs::read_to_string(&out_d)
        .unwrap()
        .contains("\r\nP02,"));
}

#[test]
fn nothing_to_export_is_one_line_and_a_failure() {
    let tmp = support::TempDir::new("redcap-empty");
    let out = tmp.path().join("x.csv");
    let r = smg(&[
        "export",
        "redcap",
        tmp.path().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("no session folder under"), "{err}");
    assert!(!out.exists());
}
