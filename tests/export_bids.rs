//! `smg export bids` through the real binary, on three sessions `smg demo`
//! makes (quick protocol: participant P01 twice, P02 once): the official
//! BIDS validator (npm `bids-validator`, installed by this test under
//! target/bids-validator) finds 0 errors and only the warnings the README
//! lists (the authors given with `--author`); every trial's frames are
//! there as a `_beh.tsv` with `n/a` for missing values; the intake is in
//! participants.tsv; each phenotype table (one per instrument and session)
//! lists every subject once; the simulated mark is in the description,
//! README, sessions, scans and phenotype tables; the same sessions give the
//! same bytes; an existing output is refused; a damaged session is named
//! and left out unless `--include-damaged`. Unfinished sessions:
//! tests/export_unfinished.rs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod support;

use support::data::smg;

/// The validator's version on npm that runs on Node (the 2.x one is Deno's).
const VALIDATOR: &str = "bids-validator@1.15.0";
/// Warnings the export leaves, each with its reason in README.md
/// (MISSING_SESSION: P02 has one session, P01 two; that is the data).
const KNOWN_WARNINGS: &[&str] = &["MISSING_SESSION"];
const AUTHORS: [&str; 2] = ["A. Researcher", "B. Researcher"];

/// The quick protocol's demo for `participant` with `seed`.
fn demo(root: &Path, participant: &str, seed: &str) {
    support::data::demo(root, &["--participant", participant, "--seed", seed]);
}

fn tree(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    out
}

fn export(root: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["export", "bids", root.to_str().unwrap()];
    args.extend(extra);
    args.extend(["--out", out.to_str().unwrap()]);
    smg(&args)
}

/// The validator's program, installed under target/ if need be; None
/// (after a skip) where node or npm is missing.
fn validator(test: &str) -> Option<PathBuf> {
    if !support::tool_or_skip(test, "node", "--version", "apt-get install nodejs")
        || !support::tool_or_skip(test, "npm", "--version", "apt-get install npm")
    {
        return None;
    }
    let prefix = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bids-validator");
    let bin = prefix.join("node_modules/.bin/bids-validator");
    let version_ok =
        std::fs::read_to_string(prefix.join("node_modules/bids-validator/package.json"))
            .is_ok_and(|p| p.contains("\"version\": \"1.15.0\""));
    if !bin.exists() || !version_ok {
        std::fs::create_dir_all(&prefix).unwrap();
        let o = Command::new("npm")
            .args(["install", "--no-audit", "--no-fund", "--prefix"])
            .arg(&prefix)
            .arg(VALIDATOR)
            .output()
            .unwrap();
        if !o.status.success() {
            support::skip(
                test,
                &format!(
                    "npm install {VALIDATOR} failed: {}",
                    String::from_utf8_lossy(&o.stderr)
                ),
            );
            return None;
        }
    }
    Some(bin)
}

fn rows(text: &str) -> Vec<BTreeMap<String, String>> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split('\t').collect();
    lines
        .map(|l| {
            let cells: Vec<&str> = l.split('\t').collect();
            assert_eq!(cells.len(), header.len(), "{l}");
            header
                .iter()
                .zip(cells)
                .map(|(h, c)| (h.to_string(), c.to_string()))
                .collect()
        })
        .collect()
}

#[test]
fn three_demo_sessions_of_two_participants_export_as_a_bids_dataset_the_validator_accepts() {
    const TEST: &str =
        "three_demo_sessions_of_two_participants_export_as_a_bids_dataset_the_validator_accepts";
    let tmp = support::TempDir::new("bids");
    let root = tmp.path().join("sessions");
    std::thread::scope(|s| {
        s.spawn(|| {
            demo(&root, "P01", "1");
            demo(&root, "P01", "3"); // ses-02, other answers
        });
        s.spawn(|| demo(&root, "P02", "2"));
    });
    // A rest break between P01's first two trials, as the terminal UI's
    // pause key logs it (two notes; the demo never pauses).
    let ev = root.join("sub-P01/ses-01/events.csv");
    let mut text = std::fs::read_to_string(&ev).unwrap();
    text.push_str("23,2026-01-01T00:00:23.000Z,note,rest,pause: rest break\n");
    text.push_str("30.5,2026-01-01T00:00:30.500Z,note,rest,pause ended after 8 s\n");
    std::fs::write(&ev, text).unwrap();
    let authors = ["--author", AUTHORS[0], "--author", AUTHORS[1]];
    let a = tmp.path().join("a");
    let r = export(&root, &a, &authors);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let read = |p: &str| std::fs::read_to_string(a.join(p)).unwrap();

    // Description, README and tables carry the simulated mark.
    let desc: serde_json::Value = serde_json::from_str(&read("dataset_description.json")).unwrap();
    assert_eq!(desc["BIDSVersion"], smg::dataset::bids::BIDS_VERSION);
    assert_eq!(desc["DatasetType"], "raw");
    assert_eq!(desc["GeneratedBy"][0]["Name"], "smg");
    assert_eq!(desc["GeneratedBy"][0]["Version"], env!("CARGO_PKG_VERSION"));
    assert!(desc["Name"].as_str().unwrap().starts_with("SIMULATED"));
    assert_eq!(desc["Authors"], serde_json::json!(AUTHORS));
    assert!(read("README").starts_with("WARNING: SIMULATED DATA"));
    let parts = rows(&read("participants.tsv"));
    assert_eq!(parts.len(), 2);
    assert_eq!(parts[0]["participant_id"], "sub-P01");
    assert_eq!(parts[1]["participant_id"], "sub-P02");
    assert!(parts.iter().all(|p| p["simulated"] == "true"));
    assert!(parts.iter().all(|p| p["age"].parse::<u32>().is_ok()));
    let pj: serde_json::Value = serde_json::from_str(&read("participants.json")).unwrap();
    assert_eq!(pj["cohort"]["Levels"]["sci"], "Spinal cord injury survivor");
    let participant_columns: Vec<&String> = parts[0].keys().collect();
    for (sub, n) in [("P01", 2), ("P02", 1)] {
        let ses = rows(&read(&format!("sub-{sub}/sub-{sub}_sessions.tsv")));
        assert_eq!(ses.len(), n);
        // BIDS: _sessions.tsv columns differ from participants.tsv's.
        for c in ses[0].keys() {
            assert!(!participant_columns.contains(&c), "{sub}: {c} in both");
        }
        for (k, row) in ses.iter().enumerate() {
            let id = format!("ses-{:02}", k + 1);
            assert_eq!(row["session_id"], id);
            assert_eq!(row["session_simulated"], "true");
            assert_eq!(row["session_status"], "completed");
            assert_eq!(row["protocol_id"], "quick");
            assert_eq!(row["protocol_sha256"].len(), 64);
            assert!(row["source"].starts_with("synthetic:"));
            let scans = rows(&read(&format!("sub-{sub}/{id}/sub-{sub}_{id}_scans.tsv")));
            assert!(scans.len() >= 7, "{sub} {id}: {scans:?}");
            assert!(scans.iter().all(|s| s["simulated"] == "true"));
            for s in &scans {
                assert!(a
                    .join(format!("sub-{sub}/{id}"))
                    .join(&s["filename"])
                    .is_file());
            }
        }
    }

    // Every trial of trials.csv is a _beh.tsv with all its frames; the
    // 1-D trials have n/a for the x columns.
    let session = smg::session::folder::SessionFolder::open(&root.join("sub-P01/ses-01")).unwrap();
    assert!(session.trials.rows.len() >= 3);
    let mut one_d = 0;
    for t in session.trials.values() {
        let stem = format!(
            "sub-P01/ses-01/beh/sub-P01_ses-01_task-{}_acq-{}_run-{:02}",
            smg::dataset::bids::task_label(t),
            t.placement,
            t.run.unwrap()
        );
        let beh = rows(&read(&format!("{stem}_beh.tsv")));
        assert_eq!(beh.len() as u64, t.frames, "{stem}");
        let side: serde_json::Value =
            serde_json::from_str(&read(&format!("{stem}_beh.json"))).unwrap();
        for c in beh[0].keys() {
            assert!(
                side[c]["Description"].is_string(),
                "{stem}: {c} undescribed"
            );
        }
        assert_eq!(side["t_s"]["Units"], "s");
        assert_eq!(side["SessionProvenance"]["Simulated"], true);
        assert_eq!(
            side["SessionProvenance"]["Tracking"],
            session.manifest.tracking
        );
        let ev = rows(&read(&format!("{stem}_events.tsv")));
        if t.task.is_empty() {
            one_d += 1;
            assert!(beh
                .iter()
                .all(|r| r["target_x"] == "n/a" && r["cursor_x"] == "n/a"));
            let segs: Vec<&str> = ev
                .iter()
                .filter(|e| e["trial_type"] == "segment")
                .map(|e| e["detail"].as_str())
                .collect();
            assert_eq!(segs, ["stair", "slow_sine", "fast_sine", "rapid"]);
        }
    }
    assert_eq!(one_d, 2);
    let sev = rows(&read(
        "sub-P01/ses-01/beh/sub-P01_ses-01_task-session_events.tsv",
    ));
    assert!(
        sev.iter()
            .filter(|e| e["trial_type"] == "calibration_pose")
            .count()
            >= 6
    );
    assert!(sev.iter().any(|e| e["trial_type"] == "note"));
    let pauses: Vec<_> = sev.iter().filter(|e| e["trial_type"] == "pause").collect();
    assert_eq!(pauses.len(), 1, "{pauses:?}");
    assert_eq!(pauses[0]["onset"], "23");
    assert_eq!(pauses[0]["duration"], "7.5");

    // Surveys: one table per instrument and session, each listing every
    // subject exactly once (BIDS 1.11.1: participant_id is the index).
    let mut tables = 0;
    for e in std::fs::read_dir(a.join("phenotype")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "tsv") {
            tables += 1;
            let t = rows(&std::fs::read_to_string(&p).unwrap());
            let ids: Vec<&str> = t.iter().map(|r| r["participant_id"].as_str()).collect();
            assert_eq!(ids, ["sub-P01", "sub-P02"], "{}", p.display());
            assert!(t.iter().all(|r| r["simulated"] == "true"));
        }
    }
    assert!(tables >= 4, "{tables} phenotype tables");
    let sam1 = rows(&read("phenotype/sam_ses-01.tsv"));
    assert_eq!(sam1[0]["session_id"], "ses-01");
    assert_eq!(sam1[1]["session_id"], "ses-01");
    assert!(sam1.iter().all(|r| r["valence"].parse::<u32>().is_ok()));
    let sam2 = rows(&read("phenotype/sam_ses-02.tsv"));
    assert_eq!(sam2[0]["session_id"], "ses-02");
    assert_eq!(sam2[0]["session_status"], "completed");
    assert!(sam2[0]["valence"].parse::<u32>().is_ok());
    // P02 has no second session: a row of n/a.
    assert_eq!(sam2[1]["session_id"], "n/a");
    assert_eq!(sam2[1]["valence"], "n/a");
    let control: serde_json::Value =
        serde_json::from_str(&read("phenotype/control_ses-01.json")).unwrap();
    assert_eq!(
        control["BIC_control"]["Description"],
        "About placement BIC: I could control the cursor well with this placement."
    );
    assert_eq!(control["BIC_control"]["Levels"]["5"], "5 (strongly agree)");

    // Same input, same bytes; an existing output is refused.
    let b = tmp.path().join("b");
    assert!(export(&root, &b, &authors).status.success());
    assert_eq!(tree(&a), tree(&b));
    let again = export(&root, &a, &[]);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("exists"));

    // The official validator: 0 errors, only the known warnings.
    if let Some(bin) = validator(TEST) {
        let o = Command::new(&bin).arg("--json").arg(&a).output().unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        let v: serde_json::Value = serde_json::from_str(text.trim()).unwrap_or_else(|e| {
            panic!(
                "validator output is not JSON ({e}): {text} {}",
                String::from_utf8_lossy(&o.stderr)
            )
        });
        let errors = v["issues"]["errors"].as_array().unwrap();
        assert!(errors.is_empty(), "validator errors: {errors:#?}");
        for w in v["issues"]["warnings"].as_array().unwrap() {
            let key = w["key"].as_str().unwrap();
            assert!(KNOWN_WARNINGS.contains(&key), "unlisted warning: {w:#}");
        }
        assert_eq!(v["summary"]["subjects"].as_array().unwrap().len(), 2);
        assert_eq!(v["summary"]["sessions"].as_array().unwrap().len(), 2);
    }

    // A damaged session is named and left out, unless asked for.
    let events = root.join("sub-P02/ses-01/events.csv");
    let mut text = std::fs::read_to_string(&events).unwrap();
    text.push_str("not,a,row\n");
    std::fs::write(&events, text).unwrap();
    let c = tmp.path().join("c");
    let r = export(&root, &c, &[]);
    assert!(r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("sub-P02/ses-01: damaged") && err.contains("left out"),
        "{err}"
    );
    assert!(!c.join("sub-P02").exists());
    // Without --author there is no Authors key (the validator's NO_AUTHORS
    // warning: README.md).
    let desc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(c.join("dataset_description.json")).unwrap())
            .unwrap();
    assert!(desc.get("Authors").is_none(), "{desc}");
    assert_eq!(
        rows(&std::fs::read_to_string(c.join("participants.tsv")).unwrap()).len(),
        1
    );
    let d = tmp.path().join("d");
    assert!(export(&root, &d, &["--include-damaged"]).status.success());
    assert!(d.join("sub-P02/ses-01/beh").is_dir());
}
