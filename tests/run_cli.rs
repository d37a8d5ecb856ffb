//! `smg run --roi`: checked before the terminal is taken over, with one
//! line that names the ROI and the frame size; nothing is created.

mod support;

use std::process::Command;
use support::store::TempRoot;

const BIN: &str = env!("CARGO_BIN_EXE_smg");

fn run(args: &[&str], sessions: &std::path::Path) -> (i32, String) {
    let out = Command::new(BIN)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .arg("run")
        .args(args)
        .arg("--sessions")
        .arg(sessions)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn an_roi_outside_the_frame_or_malformed_is_one_line_and_nothing_is_created() {
    let root = TempRoot::unmade("run-cli");
    let base = ["--protocol", "protocols/quick.toml", "--participant", "R1"];

    let mut args = base.to_vec();
    args.extend(["--roi", "100,0,200,200"]);
    let (code, err) = run(&args, &root);
    assert_eq!(code, 1, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("100,0,200,200") && err.contains("256x256"),
        "names the ROI and the phantom's frame size: {err}"
    );

    // The frame size of a synthetic source given its own size.
    let mut args = base.to_vec();
    args.extend(["--source", "synthetic:size=128x96", "--roi", "0,0,128,100"]);
    let (code, err) = run(&args, &root);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("0,0,128,100") && err.contains("128x96"),
        "{err}"
    );

    let mut args = base.to_vec();
    args.extend(["--roi", "1,2,3"]);
    let (code, err) = run(&args, &root);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("ROI") && err.contains("1,2,3"), "{err}");

    let (code, err) = run(&["--resume", "somewhere", "--roi", "0,0,10,10"], &root);
    assert_eq!(code, 2, "a resumed session keeps its own ROI: {err}");

    assert!(!root.exists(), "nothing was created");
}

/// Issue #21 item 3: without a terminal (`setsid … </dev/null`, `ssh host
/// smg run` without `-t`) the label, the script and the ROI are checked
/// first, then one line says a terminal is needed and how to get one over
/// SSH; no panic, no escape sequence, nothing created.
#[test]
fn without_a_terminal_everything_is_checked_then_one_line() {
    let root = TempRoot::unmade("run-noterm");
    // (Here stdin and stdout are not terminals: `output()` pipes them.)
    let (code, err) = run(
        &[
            "--protocol",
            "protocols/quick.toml",
            "--participant",
            "../x",
        ],
        &root,
    );
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("../x") && !err.contains("terminal"),
        "the label first: {err}"
    );
    let (code, err) = run(
        &[
            "--protocol",
            "protocols/nonesuch.toml",
            "--participant",
            "P1",
        ],
        &root,
    );
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("nonesuch") && !err.contains("needs a terminal"),
        "{err}"
    );

    let (code, err) = run(
        &["--protocol", "protocols/quick.toml", "--participant", "P1"],
        &root,
    );
    assert_eq!(code, 1, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert!(
        err.contains("needs a terminal") && err.contains("ssh -t"),
        "{err}"
    );
    assert!(!err.contains("panicked") && !err.contains('\x1b'), "{err}");
    assert!(!root.exists(), "nothing was created");
}
