//! How the tests run smg: one command builder for this build's binary, the
//! one check of a command-line failure (one line naming what was wrong),
//! and one headless demo on the quick protocol that makes the session
//! folders the data tests (tests/data_check.rs, data_report.rs,
//! export_*.rs) read.

use std::path::Path;
use std::process::{Command, Output};

/// `protocols/quick.toml`, absolute.
pub const QUICK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/protocols/quick.toml");

/// `smg ARGS...` of this build, run in the crate's folder (so a relative
/// `protocols/...` names the repository's), not yet started.
pub fn smg_command(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_smg"));
    c.current_dir(env!("CARGO_MANIFEST_DIR")).args(args);
    c
}

/// `smg ARGS...` run to its end, its output captured.
pub fn smg(args: &[&str]) -> Output {
    smg_command(args).output().expect("run smg")
}

/// `smg demo --headless --protocol protocols/quick.toml --sessions ROOT
/// EXTRA...`, not yet started.
pub fn demo_command(root: &Path, extra: &[&str]) -> Command {
    let mut c = smg_command(&["demo", "--headless", "--protocol", QUICK, "--sessions"]);
    c.arg(root).args(extra);
    c
}

/// [`demo_command`] run to its end; a failure fails the test with the
/// demo's stderr.
pub fn demo(root: &Path, extra: &[&str]) {
    let o = demo_command(root, extra).output().expect("run smg demo");
    assert!(
        o.status.success(),
        "smg demo {extra:?}: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Asserts that `out` is a failure reported as smg reports one: a non-zero
/// exit that is not a panic, and one line on stderr, `smg: …`, containing
/// `want`.
pub fn one_line_error(out: &Output, want: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "exit {:?}, stderr {err}", out.status);
    assert_ne!(out.status.code(), Some(101), "panicked: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err:?}");
    assert!(err.starts_with("smg: "), "{err}");
    assert!(err.contains(want), "want {want:?} in {err:?}");
}
