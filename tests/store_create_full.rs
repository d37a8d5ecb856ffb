//! A session folder is made whole or not at all (issue 21, item 9): the
//! real `smg demo` binary, run where every write past 1 KiB fails (the
//! file-size limit of `ulimit -f`, with SIGXFSZ ignored, so a write fails
//! with EFBIG as it would with ENOSPC on a full disk) while the new
//! session's `session.json` is written, stops with one line naming the
//! file and its cause once, and leaves no `ses-01` behind (before, it left
//! the CSV headers and a scratch manifest without `session.json`, and the
//! next session became `ses-02`).

mod support;

use std::process::Command;

use support::store::TempRoot;

#[test]
fn a_write_failing_while_the_session_folder_is_made_leaves_nothing_half_made() {
    let root = TempRoot::new("create-full");
    let script = format!(
        "trap '' XFSZ; ulimit -f 2 && exec '{}' demo --protocol protocols/quick.toml \
         --headless --sessions '{}'",
        env!("CARGO_BIN_EXE_smg"),
        root.path().display()
    );
    let o = Command::new("sh")
        .arg("-c")
        .arg(&script)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let line = err
        .lines()
        .find(|l| l.starts_with("smg: "))
        .unwrap_or_else(|| panic!("no error line: {err}"));
    assert!(line.contains("session.json"), "{line}");
    assert_eq!(line.matches("File too large").count(), 1, "{line}");
    let sub = root.path().join("sub-SIM01");
    let left: Vec<String> = std::fs::read_dir(&sub)
        .map(|d| {
            d.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    assert!(
        left.is_empty(),
        "left behind in {}: {left:?}",
        sub.display()
    );
}

/// A participant folder inside the sessions folder that is a symlink to
/// somewhere else is not followed (issue 21, item 11): `smg demo` refuses
/// in one line naming the link and its target, and writes nothing there.
#[test]
fn a_symlinked_participant_folder_is_refused_and_nothing_lands_outside() {
    let root = TempRoot::new("symlink-sub");
    let sessions = root.path().join("sessions");
    let elsewhere = root.path().join("elsewhere");
    std::fs::create_dir_all(&sessions).unwrap();
    std::fs::create_dir_all(&elsewhere).unwrap();
    std::os::unix::fs::symlink(&elsewhere, sessions.join("sub-SIM01")).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_smg"))
        .args([
            "demo",
            "--protocol",
            "protocols/quick.toml",
            "--headless",
            "--sessions",
        ])
        .arg(&sessions)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("sub-SIM01: a symlink (to ") && err.contains("elsewhere"),
        "{err}"
    );
    assert_eq!(std::fs::read_dir(&elsewhere).unwrap().count(), 0);
}
