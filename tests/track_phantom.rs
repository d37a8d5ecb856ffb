//! `smg track` on the built-in phantom, against the cursor an ideal tracker
//! would give (the phantom's deformation is known exactly): the real binary
//! for 1-DOF, the library's `track_source` (the same code) for 2-DOF, where
//! the ideal cursor needs the selected points.

mod support;

use support::data::smg_command;

use smg::frames::phantom::Pose;
use smg::frames::synthetic::{
    default_calibration_frames, default_script, SyntheticParams, FREE_MOTION_START_S,
};
use smg::frames::{SyntheticFrames, SyntheticSource};
use smg::tracking::mapping::{Mapping2, Point};
use smg::tracking::offline::{track_source, CalibrationFrames, SecondPose};
use smg::tracking::TrackingParams;

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("smg-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_file(&d);
    d
}

/// Mean absolute difference over rows whose time lies in [t0, t1).
fn mae(rows: &[(f64, f64, f64)], t0: f64, t1: f64) -> f64 {
    let sel: Vec<_> = rows.iter().filter(|r| r.0 >= t0 && r.0 < t1).collect();
    assert!(!sel.is_empty());
    sel.iter().map(|r| (r.1 - r.2).abs()).sum::<f64>() / sel.len() as f64
}

#[test]
fn one_dof_phantom_tracks_within_two_percent_of_the_ideal_cursor() {
    let out = tmp("phantom1.csv");
    let params = SyntheticParams::default(); // 1800... overridden below
    let frames = 3600u64; // 2 minutes at 30 Hz
    let [n, u, d, _] = default_calibration_frames(params.fps);
    let uri = format!("synthetic:seed={},frames={frames}", params.seed);
    let res = smg_command(&[])
        .args([
            "track",
            &uri,
            "--neutral",
            &n.to_string(),
            "--up",
            &u.to_string(),
        ])
        .args(["--down", &d.to_string(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        res.status.success(),
        "{}",
        String::from_utf8_lossy(&res.stderr)
    );
    let stdout = String::from_utf8(res.stdout).unwrap();
    let last = stdout.lines().last().unwrap();
    assert!(
        last.starts_with(&format!("frames={frames} seconds=")) && last.contains(" fps="),
        "{last}"
    );

    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("frame,t_s,cursor_y,points_ok"));
    // The phantom's displacement is linear in p and neutral, up and down are
    // p = 0, -1, +1: for an ideal tracker every point's eq. (1) ratio is
    // (p + 1) / 2, so that is the ideal cursor.
    let script = default_script(params.seed, 1, frames as f64 / params.fps);
    let rows: Vec<(f64, f64, f64)> = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let t: f64 = f[1].parse().unwrap();
            let frame: u64 = f[0].parse().unwrap();
            let ideal = ((script(frame as f64 / params.fps).p + 1.0) / 2.0).clamp(0.0, 1.0);
            (t, f[2].parse().unwrap(), ideal)
        })
        .collect();
    assert_eq!(rows.len(), frames as usize);
    let first20 = mae(&rows, FREE_MOTION_START_S, FREE_MOTION_START_S + 20.0);
    let full = mae(&rows, FREE_MOTION_START_S, 1e9);
    let last10pct = mae(&rows, 108.0, 120.0);
    eprintln!(
        "phantom 1-DOF, paper tracker: MAE {:.4} over the 20 s after calibration, {:.4} over 2 min, {:.4} over the last 12 s",
        first20, full, last10pct
    );
    assert!(
        first20 < 0.02,
        "MAE {first20} over the 20 s after calibration"
    );
    // The tracker must actually follow: an idle cursor would be far off.
    let idle = rows
        .iter()
        .filter(|r| r.0 >= 10.0 && r.0 < 30.0)
        .map(|r| (0.5 - r.2).abs())
        .sum::<f64>()
        / rows.iter().filter(|r| r.0 >= 10.0 && r.0 < 30.0).count() as f64;
    assert!(idle > 0.15, "the test trajectory hardly moves: {idle}");
    std::fs::remove_file(&out).unwrap();
}

#[test]
fn two_dof_phantom_tracks_the_ideal_cursor() {
    let params = SyntheticParams {
        dof: 2,
        frames: 900,
        ..SyntheticParams::default()
    };
    let [n, u, _, r] = default_calibration_frames(params.fps);
    let script = default_script(params.seed, 2, 30.0);
    let src = SyntheticSource::with_script(params.clone(), script.clone());
    let phantom = src.phantom().clone();
    let mut frames = SyntheticFrames(src);
    let cal = CalibrationFrames {
        neutral: n,
        up: u,
        second: SecondPose::Right(r),
    };
    let out = track_source(&mut frames, cal, &TrackingParams::default(), None).unwrap();
    assert_eq!(out.dof, 2);
    // Ideal: the selected points (tissue at rest in frame 0) moved exactly.
    let pts = &out.selection.points;
    let truth = |frame: u64| -> Vec<Point> {
        let pose: Pose = script(frame as f64 / params.fps);
        pts.iter()
            .map(|p| {
                let (x, y) = phantom.forward((p.x, p.y), pose);
                Point::new(x, y)
            })
            .collect()
    };
    let all = vec![true; pts.len()];
    let ideal = Mapping2::calibrate(
        &truth(n),
        &truth(u),
        &truth(r),
        &all,
        &TrackingParams::default().mapping,
    )
    .unwrap();
    let (mut ex, mut ey, mut count, mut spread) = (0.0, 0.0, 0, 0.0);
    for row in out.rows.iter().filter(|r| r.t_s >= FREE_MOTION_START_S) {
        let s = ideal.cursor(&truth(row.frame), &all).unwrap();
        ex += (row.cursor_x.unwrap() - s.cursor_x).abs();
        ey += (row.cursor_y.unwrap() - s.cursor_y).abs();
        spread += (s.cursor_x - 0.5).abs();
        count += 1;
    }
    let (ex, ey) = (ex / count as f64, ey / count as f64);
    eprintln!("phantom 2-DOF, paper tracker: MAE x {ex:.4}, y {ey:.4} over 20 s");
    assert!(ex < 0.03 && ey < 0.03, "MAE x {ex}, y {ey}");
    assert!(
        spread / count as f64 > 0.1,
        "the 2-D trajectory hardly moves in x"
    );
}

#[test]
fn pipelined_tracking_gives_the_same_numbers_as_frame_by_frame() {
    use smg::frames::{FrameSource, SourceEvent};
    use smg::tracking::lk::LkTracker;
    use smg::tracking::params::LkParams;
    let p = SyntheticParams {
        frames: 120,
        ..SyntheticParams::default()
    };
    let mut src = SyntheticFrames(SyntheticSource::new(p));
    let mut frames = vec![];
    while let SourceEvent::Frame(f) = src.next_event() {
        frames.push(f.image);
    }
    let sel =
        smg::tracking::select::select_points(&frames[0], 512, 512, &Default::default()).unwrap();
    let lk = LkParams::default();
    let mut a = LkTracker::new(&frames[0], &sel.points, &lk).unwrap();
    let seq: Vec<Vec<Point>> = frames[1..]
        .iter()
        .map(|f| a.track(f).unwrap().to_vec())
        .collect();
    let mut b = LkTracker::new(&frames[0], &sel.points, &lk).unwrap();
    let rest: Vec<&opencv::core::Mat> = frames[1..].iter().collect();
    let piped = smg::tracking::pipeline::track_frames(&mut b, &rest, &lk).unwrap();
    assert_eq!(piped.len(), seq.len());
    for (k, (s, (p, _))) in seq.iter().zip(&piped).enumerate() {
        assert_eq!(s, p, "frame {}", k + 1);
    }
    assert_eq!(a.ok(), b.ok());
    // And the points did move: the test is not comparing constants.
    assert!((seq[100][0] - sel.points[0]).norm() > 1.0);
}
