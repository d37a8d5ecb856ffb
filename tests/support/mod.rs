//! Shared by the integration tests (a module tree under `tests/support/`,
//! included with `mod support;` or, from another support file,
//! `#[path = "support/mod.rs"]`; not a test target of its own).
//!
//! [`skip`] is the one way a test skips for a missing tool or data folder:
//! it says so on stderr (`SKIPPED <test>: <why>`) and the test returns, as
//! in a user's own clone; with `SMG_REQUIRE_ALL=1` (which `scripts/test`
//! sets after installing every tool, and CI has `../shared/`) it fails the
//! test instead, so nothing is skipped unseen.
#![allow(dead_code)]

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
