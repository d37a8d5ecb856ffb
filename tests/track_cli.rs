//! `smg track`'s bad arguments: each is one line on stderr naming what was
//! wrong, a non-zero exit, never a panic, and no file left behind. Also the
//! rule that `--out` never overwrites.

mod support;

use support::data::{one_line_error, smg, smg_command};
use support::store::TempRoot;

const SHORT: &str = "synthetic:frames=200,size=256x256";

#[test]
fn frame_index_past_the_end() {
    let out = smg(&[
        "track",
        SHORT,
        "--neutral",
        "30",
        "--up",
        "90",
        "--down",
        "500",
    ]);
    one_line_error(
        &out,
        "--down 500 is past the end of the source (200 frames, 0 to 199)",
    );
}

#[test]
fn roi_outside_the_frame() {
    let out = smg(&[
        "track",
        SHORT,
        "--roi",
        "200,0,100,100",
        "--neutral",
        "30",
        "--up",
        "90",
        "--down",
        "150",
    ]);
    one_line_error(
        &out,
        "ROI 200,0,100,100 reaches outside the 256x256 source frame",
    );
}

#[test]
fn malformed_roi_and_uri() {
    one_line_error(
        &smg(&[
            "track",
            SHORT,
            "--roi",
            "1,2,3",
            "--neutral",
            "0",
            "--up",
            "1",
            "--down",
            "2",
        ]),
        "x,y,w,h",
    );
    one_line_error(
        &smg(&[
            "track",
            "webcam",
            "--neutral",
            "0",
            "--up",
            "1",
            "--down",
            "2",
        ]),
        "unknown kind of source",
    );
    one_line_error(
        &smg(&["track", SHORT, "--neutral", "0", "--up", "1"]),
        "--down",
    );
    one_line_error(
        &smg(&[
            "track",
            SHORT,
            "--neutral",
            "0",
            "--up",
            "1",
            "--down",
            "2",
            "--right",
            "3",
        ]),
        "cannot be used with",
    );
}

#[test]
fn unreadable_files() {
    one_line_error(
        &smg(&[
            "track",
            "video:/nonexistent/clip.mp4",
            "--neutral",
            "0",
            "--up",
            "1",
            "--down",
            "2",
        ]),
        "/nonexistent/clip.mp4: cannot read",
    );
    let d_root = TempRoot::new("cli-garbage");
    let d = d_root.path();
    let f = d.join("notes.mp4");
    std::fs::write(&f, b"this is not a video").unwrap();
    let uri = format!("video:{}", f.display());
    one_line_error(
        &smg(&["track", &uri, "--neutral", "0", "--up", "1", "--down", "2"]),
        "not a video",
    );
    let empty_root = TempRoot::new("cli-empty");
    let empty = empty_root.path();
    let uri = format!("video:{}", empty.display());
    one_line_error(
        &smg(&["track", &uri, "--neutral", "0", "--up", "1", "--down", "2"]),
        "holds no images",
    );
}

#[test]
fn too_few_trackable_points() {
    // Uniform grey frames: no corners at all.
    let d_root = TempRoot::new("cli-blank");
    let d = d_root.path();
    for i in 0..5 {
        let m = opencv::core::Mat::new_rows_cols_with_default(
            100,
            100,
            opencv::core::CV_8UC1,
            opencv::core::Scalar::all(90.0),
        )
        .unwrap();
        assert!(opencv::imgcodecs::imwrite(
            d.join(format!("{i:03}.png")).to_str().unwrap(),
            &m,
            &Default::default()
        )
        .unwrap());
    }
    let uri = format!("video:{}", d.display());
    let out = smg(&["track", &uri, "--neutral", "0", "--up", "1", "--down", "2"]);
    one_line_error(&out, "too few trackable points");
    // The cause once, not repeated after itself (issue 21).
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.matches("too few trackable points").count(), 1, "{err}");
}

/// A truncated PNG: the error names the file (issue 21).
#[test]
fn a_truncated_png_is_named() {
    let d_root = TempRoot::new("cli-cut-png");
    let d = d_root.path();
    let mut m = opencv::core::Mat::new_rows_cols_with_default(
        64,
        64,
        opencv::core::CV_8UC1,
        opencv::core::Scalar::all(0.0),
    )
    .unwrap();
    use opencv::prelude::*;
    for (k, b) in m.data_bytes_mut().unwrap().iter_mut().enumerate() {
        *b = (k * 7919 % 251) as u8;
    }
    let f = d.join("frame.png");
    assert!(opencv::imgcodecs::imwrite(f.to_str().unwrap(), &m, &Default::default()).unwrap());
    let bytes = std::fs::read(&f).unwrap();
    std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
    let uri = format!("video:{}", f.display());
    let out = smg(&["track", &uri, "--neutral", "0", "--up", "1", "--down", "2"]);
    one_line_error(&out, &f.display().to_string());
}

/// A frame grabber that is not there: smg's own line, and nothing of
/// OpenCV's (its GStreamer and V4L2 backends log `[ WARN:…]` lines unless
/// told not to before they are loaded, issue 21). Skipped where
/// /dev/video99 exists.
#[test]
fn a_missing_capture_device_is_one_line_without_opencvs_warnings() {
    if std::path::Path::new("/dev/video99").exists() {
        eprintln!("SKIPPED a_missing_capture_device: /dev/video99 exists here");
        return;
    }
    let out = smg_command(&[])
        .args([
            "track",
            "capture:99",
            "--neutral",
            "0",
            "--up",
            "1",
            "--down",
            "2",
        ])
        .env_remove("OPENCV_LOG_LEVEL")
        .env_remove("OPENCV_VIDEOIO_DEBUG")
        .env_remove("GST_DEBUG")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("WARN"), "{err}");
    one_line_error(&out, "smg: capture:99: no such device");
}

#[test]
fn degenerate_calibration_up_equals_neutral() {
    let out = smg(&[
        "track",
        SHORT,
        "--neutral",
        "30",
        "--up",
        "31",
        "--down",
        "150",
    ]);
    one_line_error(&out, "degenerate calibration");
}

#[test]
fn two_dof_right_pose_not_orthogonal() {
    // The 1-DOF script never moves q: its "down" frame as a right pose moves
    // the points along their up direction, not across it.
    let out = smg(&[
        "track",
        SHORT,
        "--neutral",
        "30",
        "--up",
        "90",
        "--right",
        "150",
    ]);
    // The default (anchored, joint mapping) refuses because the two
    // motions cannot be told apart; the paper's mapping because too few
    // points moved within 30° of orthogonal.
    one_line_error(
        &out,
        "right pose: the up and right motions cannot be told apart",
    );
    let out = smg(&[
        "track",
        SHORT,
        "--tracker",
        "paper",
        "--neutral",
        "30",
        "--up",
        "90",
        "--right",
        "150",
    ]);
    one_line_error(&out, "right pose: only");
}

#[test]
fn out_never_overwrites_and_failures_leave_no_file() {
    let d_root = TempRoot::new("cli-out");
    let d = d_root.path();
    let f = d.join("rows.csv");
    std::fs::write(&f, "precious\n").unwrap();
    let out = smg(&[
        "track",
        SHORT,
        "--neutral",
        "30",
        "--up",
        "90",
        "--down",
        "150",
        "--out",
        f.to_str().unwrap(),
    ]);
    one_line_error(&out, "exists; smg never overwrites data");
    assert_eq!(std::fs::read_to_string(&f).unwrap(), "precious\n");
    let g = d.join("new.csv");
    let out = smg(&[
        "track",
        SHORT,
        "--neutral",
        "30",
        "--up",
        "90",
        "--down",
        "999",
        "--out",
        g.to_str().unwrap(),
    ]);
    one_line_error(&out, "past the end");
    assert!(!g.exists(), "a failed run left {g:?}");
}

#[test]
fn rows_to_stdout_end_with_the_summary_line() {
    let out = smg(&[
        "track",
        SHORT,
        "--neutral",
        "30",
        "--up",
        "90",
        "--down",
        "150",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = s.lines().collect();
    assert_eq!(lines[0], "frame,t_s,cursor_y,points_ok");
    assert_eq!(lines.len(), 1 + 200 + 1);
    assert!(lines[1].starts_with("0,0,"), "{}", lines[1]);
    let last = lines.last().unwrap();
    let parts: Vec<&str> = last.split(' ').collect();
    assert_eq!(parts.len(), 3, "{last}");
    assert_eq!(parts[0], "frames=200");
    let secs: f64 = parts[1].strip_prefix("seconds=").unwrap().parse().unwrap();
    let fps: f64 = parts[2].strip_prefix("fps=").unwrap().parse().unwrap();
    assert!(
        secs > 0.0 && (fps - 200.0 / secs).abs() / fps < 0.01,
        "{last}"
    );
}
