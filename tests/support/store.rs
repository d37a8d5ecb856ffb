//! Store helpers of the integration tests (`support::store`): a temporary
//! sessions root removed on drop, fixed times, a new session, rows.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};

use chrono::{DateTime, Duration, Utc};
use smg::session::records::parse_wall;
use smg::session::{FrameRow, Label, NewSession, ProtocolRef, Roi, SourceRef, Stamp};

/// A fresh folder under the system temp dir, removed when dropped unless
/// the test failed (so a failure leaves its files to look at).
pub struct TempRoot(pub PathBuf);

impl TempRoot {
    pub fn new(name: &str) -> TempRoot {
        static N: AtomicU32 = AtomicU32::new(0);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos();
        let dir = std::env::temp_dir().join(format!(
            "smg-test-{name}-{}-{nanos}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir).unwrap();
        TempRoot(dir)
    }

    /// A fresh path like [`TempRoot::new`]'s, not made yet: for a test
    /// whose command must make it (or must be seen not to). Removed on drop
    /// as the other.
    pub fn unmade(name: &str) -> TempRoot {
        let r = TempRoot::new(name);
        std::fs::remove_dir(&r.0).unwrap();
        r
    }

    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl std::ops::Deref for TempRoot {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for TempRoot {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for TempRoot {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for TempRoot {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        } else {
            eprintln!("test files kept in {}", self.0.display());
        }
    }
}

pub fn t0() -> DateTime<Utc> {
    parse_wall("2025-03-04T10:00:00.000Z").unwrap()
}

/// `t_s` seconds into the session.
pub fn at(t_s: f64) -> Stamp {
    Stamp {
        t_s,
        wall: t0() + Duration::milliseconds((t_s * 1000.0).round() as i64),
    }
}

pub const SEGMENTS: [&str; 4] = ["stair", "slow_sine", "fast_sine", "rapid"];

pub fn new_session(participant: &str) -> NewSession {
    NewSession {
        participant: Label::new(participant).unwrap(),
        cohort: "sci".into(),
        investigator: "JD".into(),
        protocol: ProtocolRef {
            path: "protocols/paper.toml".into(),
            sha256: "ab".repeat(32),
        },
        source: SourceRef {
            uri: "synthetic:seed=3".into(),
            roi: Some(Roi {
                x: 10,
                y: 20,
                w: 512,
                h: 512,
            }),
        },
        tracking: serde_json::json!({"select": {"max_corners": 60}, "lk": {"win": 21}}),
        seeds: BTreeMap::from([("trajectory".to_string(), 7u64)]),
        trial_segments: SEGMENTS.iter().map(|s| s.to_string()).collect(),
        started_at: t0(),
    }
}

/// A deterministic 1-D frame, so a reader can check every value.
pub fn frame(i: u64) -> FrameRow {
    FrameRow {
        frame: i,
        t_s: i as f64 / 30.0,
        target_y: Some((i % 100) as f64 / 100.0),
        cursor_y: Some((i % 50) as f64 / 50.0),
        target_x: None,
        cursor_x: None,
        points_ok: 30 - (i % 3) as u32,
        segment: SEGMENTS[(i / 900 % 4) as usize].into(),
    }
}

/// Rows of a CSV file (header first), read with the csv crate.
pub fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_path(path)
        .unwrap();
    r.records()
        .map(|rec| rec.unwrap().iter().map(String::from).collect())
        .collect()
}
