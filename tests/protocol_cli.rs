//! `smg protocol check` through the real binary: `ok` per valid file, the
//! expected error (with its line) per invalid one, and the exit status.

use std::path::PathBuf;
use std::process::Command;

mod support;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn shipped_scripts_check_ok() {
    let out = Command::new(env!("CARGO_BIN_EXE_smg"))
        .current_dir(root())
        .args([
            "protocol",
            "check",
            "protocols/paper.toml",
            "protocols/quick.toml",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert_eq!(
        String::from_utf8(out.stdout).unwrap(),
        "protocols/paper.toml: ok\nprotocols/quick.toml: ok\n"
    );
}

#[test]
fn every_invalid_script_fails_with_its_expected_error() {
    let (_dir, files) = support::invalid_protocols();
    assert!(files.len() >= 10);
    for f in &files {
        let expected = std::fs::read_to_string(f.with_extension("expected")).unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_smg"))
            .args(["protocol", "check"])
            .arg(f)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert_eq!(out.status.code(), Some(1), "{}: {text}", f.display());
        assert!(
            text.contains(expected.trim()),
            "{}: expected {:?} in {text}",
            f.display(),
            expected.trim()
        );
    }
    // A mix of valid and invalid still fails, and reports the valid one ok.
    let out = Command::new(env!("CARGO_BIN_EXE_smg"))
        .current_dir(root())
        .args(["protocol", "check", "protocols/quick.toml"])
        .arg(&files[0])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("protocols/quick.toml: ok\n"));
}
