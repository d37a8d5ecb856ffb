//! Shared by the integration tests: one module tree under `tests/support/`,
//! included by every test that needs it with `mod support;` (cargo builds
//! no test target of its own from a sub-folder). Its parts: `store` (temp
//! sessions roots, store rows), `engine`, `tui` (TestBackend drivers),
//! `tui_tmux` (the one tmux driver), `display` (Xvfb), `frames`, `pyigtl`
//! and `streams` (test peers), `data` (the `smg()` builder and the demo of
//! the data-manager tests), `patch` (invalid protocol fixtures).
//!
//! [`skip`] is the one way a test skips for a missing tool or data folder:
//! it says so on stderr (`SKIPPED <test>: <why>`) and the test returns, as
//! in a user's own clone; with `SMG_REQUIRE_ALL=1` (which `scripts/test`
//! sets after installing every tool, and CI has `../shared/`) it fails the
//! test instead, so nothing is skipped unseen.
#![allow(dead_code)]

pub mod display;
pub mod engine;
pub mod frames;
pub mod pyigtl;
pub mod store;
pub mod streams;
pub mod tui;
pub mod tui_tmux;

use std::path::PathBuf;

/// Whether every test must run (`SMG_REQUIRE_ALL=1`).
pub fn require_all() -> bool {
    std::env::var_os("SMG_REQUIRE_ALL").is_some_and(|v| v == "1")
}

/// Skips `test` for `why`, or fails it under `SMG_REQUIRE_ALL=1`.
pub fn skip(test: &str, why: &str) {
    if require_all() {
        panic!(
            "{test} cannot run: {why}; SMG_REQUIRE_ALL=1 says every test must \
             (scripts/test installs every tool, and ../shared/ holds the data)"
        );
    }
    eprintln!("SKIPPED {test}: {why}");
}

/// The real recordings: `SMG_ULTRASOUND_DATA`, else `../shared/data/ultrasound`
/// beside the checkout; None where it is not a folder.
pub fn ultrasound_dir() -> Option<PathBuf> {
    let d = std::env::var_os("SMG_ULTRASOUND_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/ultrasound")
        });
    d.is_dir().then_some(d)
}

/// The recordings folder, or a skip of `test` (a failure under
/// `SMG_REQUIRE_ALL=1`) naming where it was looked for.
pub fn ultrasound_dir_or_skip(test: &str) -> Option<PathBuf> {
    let d = ultrasound_dir();
    if d.is_none() {
        skip(
            test,
            "the recordings folder ../shared/data/ultrasound (or SMG_ULTRASOUND_DATA) is not there",
        );
    }
    d
}

/// Whether `program` runs (`program arg` exits 0), else a skip of `test`.
pub fn tool_or_skip(test: &str, program: &str, arg: &str, install: &str) -> bool {
    let ok = std::process::Command::new(program)
        .arg(arg)
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        skip(test, &format!("{program} is not installed ({install})"));
    }
    ok
}

pub mod data;
pub mod patch;

/// A folder of the test's own under the system temp folder, removed when
/// dropped (also when the test fails, so reruns start clean).
pub struct TempDir(pub PathBuf);

impl TempDir {
    /// A new, empty folder named after `what`, this process and a counter.
    pub fn new(what: &str) -> TempDir {
        use std::sync::atomic::{AtomicU32, Ordering};
        static N: AtomicU32 = AtomicU32::new(0);
        let dir = std::env::temp_dir().join(format!(
            "smg-{what}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
    pub fn path(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The invalid protocol fixtures written out: `protocols/quick.toml` with
/// each `tests/protocols/invalid/NAME.patch` applied, as `NAME.toml` in a
/// temp folder (with its `NAME.expected` beside it), sorted by name. A patch
/// that no longer applies fails the test, naming it. A fixture no patch can
/// hold (bytes that are not UTF-8) is a `NAME.toml` of its own, copied.
pub fn invalid_protocols() -> (TempDir, Vec<PathBuf>) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let quick = std::fs::read_to_string(root.join("protocols/quick.toml")).unwrap();
    let src = root.join("tests/protocols/invalid");
    let dir = TempDir::new("invalid-protocols");
    let mut out = vec![];
    let mut names: Vec<PathBuf> = std::fs::read_dir(&src)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "patch"))
        .collect();
    names.sort();
    for p in names {
        let patch = std::fs::read_to_string(&p).unwrap();
        let text = patch::apply(&quick, &patch).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let stem = p.file_stem().unwrap();
        let toml = dir.path().join(stem).with_extension("toml");
        std::fs::write(&toml, text).unwrap();
        if let Ok(e) = std::fs::read(p.with_extension("expected")) {
            std::fs::write(toml.with_extension("expected"), e).unwrap();
        }
        out.push(toml);
    }
    (dir, out)
}
