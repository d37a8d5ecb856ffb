//! Shared by the stream tests (tests/streams_lsl.rs, tests/streams_udp.rs):
//! a finished quick-protocol demo's files read back: the events, the
//! per-frame rows of its trials in the order they ran, and the frames the
//! run tracked.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// One `events.csv` row's fields.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub t_s: f64,
    pub kind: String,
    pub step: String,
    pub detail: String,
}

/// One per-frame row: target_y, cursor_y, target_x, cursor_x, points_ok
/// (NaN for an empty cell).
pub type Row = [f64; 5];

pub fn session_dir(root: &Path) -> PathBuf {
    let sub = std::fs::read_dir(root)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    std::fs::read_dir(sub)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path()
}

pub fn events(dir: &Path) -> Vec<Event> {
    let mut r = csv::Reader::from_path(dir.join("events.csv")).unwrap();
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            Event {
                t_s: rec[0].parse().unwrap(),
                kind: rec[2].to_string(),
                step: rec[3].to_string(),
                detail: rec[4].to_string(),
            }
        })
        .collect()
}

fn cell(s: &str) -> f64 {
    if s.is_empty() {
        f64::NAN
    } else {
        s.parse().unwrap()
    }
}

/// Every trial's per-frame rows, trials in the order they started.
pub fn frame_rows(dir: &Path, events: &[Event]) -> Vec<Row> {
    let mut rows = Vec::new();
    for e in events.iter().filter(|e| e.kind == "trial_start") {
        let mut r = csv::Reader::from_path(dir.join(&e.detail)).unwrap();
        let h = r.headers().unwrap().clone();
        let col = |n: &str| h.iter().position(|c| c == n).unwrap();
        let cols = ["target_y", "cursor_y", "target_x", "cursor_x", "points_ok"].map(col);
        for rec in r.records() {
            let rec = rec.unwrap();
            rows.push(cols.map(|c| cell(&rec[c])));
        }
    }
    rows
}

/// The value of `key=` in the run's `frame_stats` event.
pub fn run_stat(events: &[Event], key: &str) -> u64 {
    let e = events
        .iter()
        .rfind(|e| e.kind == "frame_stats" && e.detail.starts_with("scope=run"))
        .expect("a scope=run frame_stats event");
    e.detail
        .split(' ')
        .find_map(|kv| kv.strip_prefix(&format!("{key}=")))
        .unwrap_or_else(|| panic!("no {key} in {}", e.detail))
        .parse()
        .unwrap()
}

/// Equal, NaN equal to NaN.
pub fn same(a: f64, b: f64) -> bool {
    (a.is_nan() && b.is_nan()) || a == b
}

/// A tool the test needs is missing: fail under SMG_REQUIRE_ALL=1, else
/// skip visibly.
pub fn skip_or_fail(test: &str, why: &str) {
    if std::env::var("SMG_REQUIRE_ALL").as_deref() == Ok("1") {
        panic!("{test}: {why} (SMG_REQUIRE_ALL=1)");
    }
    eprintln!("SKIPPED {test}: {why}");
}
