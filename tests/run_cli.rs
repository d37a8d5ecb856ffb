//! `smg run --roi`: checked before the terminal is taken over, with one
//! line that names the ROI and the frame size; nothing is created.

use std::process::Command;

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
    let root = std::env::temp_dir().join(format!("smg-run-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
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
