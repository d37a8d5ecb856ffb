//! The codebook and the data dictionary stay in step with what the store
//! writes: every column of every file is documented, and the REDCap data
//! dictionary is well formed.

use std::collections::BTreeSet;

use smg::session::recording::VIDEO_INDEX_HEADER;
use smg::session::records::{
    trials_header, CALIBRATIONS_HEADER, EVENTS_HEADER, FRAMES_HEADER, SURVEYS_HEADER,
};

const CODEBOOK: &str = include_str!("../docs/codebook.md");
const DICTIONARY: &str = include_str!("../docs/data_dictionary.csv");

/// The `| column |` names of the table under the heading that mentions `file`.
fn documented_columns(file: &str) -> BTreeSet<String> {
    let start = CODEBOOK
        .lines()
        .position(|l| l.starts_with("## ") && l.contains(file))
        .unwrap_or_else(|| panic!("no section for {file}"));
    CODEBOOK
        .lines()
        .skip(start + 1)
        .take_while(|l| !l.starts_with("## "))
        .filter_map(|l| l.strip_prefix("| `"))
        .flat_map(|l| {
            let cell = l.split(" |").next().unwrap();
            cell.split(", ")
                .map(|c| c.trim_matches('`').to_string())
                .collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn codebook_documents_every_column() {
    for (file, header) in [
        ("events.csv", EVENTS_HEADER),
        ("surveys.csv", SURVEYS_HEADER),
        ("calibrations.csv", CALIBRATIONS_HEADER),
        ("Per-frame files", FRAMES_HEADER),
        ("_frames_video.csv", VIDEO_INDEX_HEADER),
    ] {
        let doc = documented_columns(file);
        for col in header {
            assert!(
                doc.contains(*col),
                "{file}: column {col} is not in docs/codebook.md"
            );
        }
    }
    let doc = documented_columns("trials.csv");
    for col in trials_header(&["SEG"]) {
        let col = col.replace("SEG", "<segment>");
        assert!(
            doc.contains(&col),
            "trials.csv: column {col} is not in docs/codebook.md"
        );
    }
}

#[test]
fn data_dictionary_is_redcap_shaped() {
    let mut r = csv::Reader::from_reader(DICTIONARY.as_bytes());
    let header = r.headers().unwrap().clone();
    assert_eq!(header.len(), 18);
    assert_eq!(&header[0], "Variable / Field Name");
    assert_eq!(&header[5], "Choices, Calculations, OR Slider Labels");
    let mut names = BTreeSet::new();
    let mut rows = Vec::new();
    for rec in r.records() {
        let rec = rec.unwrap();
        let name = rec[0].to_string();
        assert!(
            name.len() <= 26
                && name.starts_with(|c: char| c.is_ascii_lowercase())
                && name
                    .bytes()
                    .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_'),
            "REDCap variable name {name:?}"
        );
        assert!(names.insert(name.clone()), "duplicate variable {name}");
        let ftype = &rec[3];
        assert!(
            ["text", "notes", "radio", "dropdown"].contains(&ftype),
            "{name}: field type {ftype}"
        );
        if ftype == "radio" || ftype == "dropdown" {
            assert!(!rec[5].is_empty(), "{name} has no choices");
        }
        rows.push(rec);
    }
    assert_eq!(&rows[0][0], "record_id", "REDCap wants the record id first");
    let choices = |n: &str| rows.iter().find(|r| &r[0] == n).unwrap()[5].to_string();
    let codes = |n: &str| -> Vec<String> {
        choices(n)
            .split(" | ")
            .map(|c| c.split(", ").next().unwrap().to_string())
            .collect()
    };
    let nine: Vec<String> = (1..=9).map(|i| i.to_string()).collect();
    for sam in ["sam_valence", "sam_arousal", "sam_dominance"] {
        assert_eq!(codes(sam), nine, "{sam}");
    }
    for l in [
        "likert_comfort",
        "likert_control",
        "likert_fatigue",
        "usefulness_robotic",
    ] {
        assert_eq!(codes(l), ["1", "2", "3", "4", "5"], "{l}");
    }
    for p in ["bic", "scm", "tra", "del", "ext", "fle"] {
        assert_eq!(
            codes(&format!("rank_{p}")),
            ["1", "2", "3", "4", "5", "6", "never"]
        );
    }
    for intake in [
        "cohort",
        "age",
        "sex",
        "handedness",
        "injury_level",
        "years_since_injury",
    ] {
        assert!(names.contains(intake), "intake field {intake}");
    }
    assert!(
        !names.iter().any(|n| n.contains("name")),
        "no names are collected"
    );
}

/// Every `events.csv` kind, by an exhaustive match (a new kind fails to
/// compile here until it is listed, and then until it is documented).
fn all_event_kinds() -> Vec<smg::session::records::EventKind> {
    use smg::session::records::EventKind::{self, *};
    let all = vec![
        SessionStart,
        SessionResume,
        SessionStop,
        SessionEnd,
        FrameStats,
        Step,
        Decision,
        Note,
        Fault,
        TrialStart,
        TrialEnd,
        TrialInterrupted,
        NotViable,
        ClockSync,
        SourceCheck,
        Quality,
        Suitability,
        Storage,
    ];
    for k in &all {
        match k {
            EventKind::SessionStart
            | SessionResume
            | SessionStop
            | SessionEnd
            | FrameStats
            | Step
            | Decision
            | Note
            | Fault
            | TrialStart
            | TrialEnd
            | TrialInterrupted
            | NotViable
            | ClockSync
            | SourceCheck
            | Quality
            | Suitability => {}
            Storage => {}
        }
    }
    all
}

#[test]
fn codebook_documents_every_event_kind() {
    let start = CODEBOOK
        .find("## events.csv")
        .expect("an events.csv section");
    let section = &CODEBOOK[start..];
    let section = &section[..section[3..].find("\n## ").map_or(section.len(), |i| i + 3)];
    for k in all_event_kinds() {
        let code = serde_json::to_value(k).unwrap();
        let code = code.as_str().unwrap();
        assert!(
            section.contains(&format!("`{code}`")),
            "events.csv kind `{code}` is not in docs/codebook.md"
        );
    }
}
