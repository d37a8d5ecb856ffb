//! The data tests' way to run smg (tests/data_check.rs, data_report.rs,
//! export_bids.rs, export_redcap.rs, export_unfinished.rs): one command
//! builder for this build's binary, and one headless demo on the quick
//! protocol that makes the session folders they read.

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
