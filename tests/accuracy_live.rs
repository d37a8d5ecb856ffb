//! Tracking quality through the live tracker a session runs
//! (`LiveTracker`): on the phantom it reports the points in use and a high
//! confidence, no warning; when the image stops looking like the tissue the
//! points were selected on (another tissue entirely: not the participant's
//! motion) it warns within a second or two, for either configuration.

use smg::frames::phantom::Phantom;
use smg::frames::synthetic::{default_calibration_frames, SyntheticParams};
use smg::frames::{mat_from_gray, SyntheticSource};
use smg::session::engine::Calibrated;
use smg::session::runner::LiveTracker;
use smg::tracking::mapping::{Mapping1, Point};
use smg::tracking::{TrackerConfig, TrackingParams};

fn run(config: TrackerConfig) {
    let params = SyntheticParams {
        frames: 420,
        ..SyntheticParams::default()
    };
    let (w, h) = (params.width as i32, params.height as i32);
    let mut src = SyntheticSource::new(params.clone());
    let mut live = LiveTracker::new(TrackingParams::for_config(config));
    live.reselect();
    let [n, u, d, _] = default_calibration_frames(params.fps);
    let mut poses: Vec<Vec<Point>> = vec![];
    let mut last = None;
    while let Some((i, t, px)) = src.next_pixels() {
        let img = mat_from_gray(px, w, h).unwrap();
        let tr = live.frame(&img, t, true).unwrap();
        if [n, u, d].contains(&i) {
            poses.push(
                tr.sample
                    .points
                    .unwrap()
                    .iter()
                    .map(|p| Point::new(p.x, p.y))
                    .collect(),
            );
            if poses.len() == 3 {
                let valid = vec![true; poses[0].len()];
                let m = Mapping1::calibrate(
                    &poses[0],
                    &poses[1],
                    &poses[2],
                    &valid,
                    &Default::default(),
                )
                .unwrap();
                live.set_mapping(Calibrated::One(m));
            }
        }
        last = Some(t);
    }
    let q = live.quality().expect("quality once points are tracked");
    eprintln!("{config}: on the phantom {q:?}");
    assert!(q.points_total >= 10, "{q:?}");
    assert!(q.points_used as f64 >= 0.8 * q.points_total as f64, "{q:?}");
    assert!(q.confidence > 0.5, "{q:?}");
    assert_eq!(q.warning, None, "{q:?}");
    assert_eq!(q.anchored.is_some(), config == TrackerConfig::Anchored);
    // Another tissue: the points no longer match anything they were on.
    let other = Phantom::new(
        SyntheticParams {
            seed: 99,
            ..params.clone()
        }
        .phantom_params(),
    );
    let mut buf = vec![];
    let mut warned_at = None;
    let t0 = last.unwrap();
    for k in 1..=90u64 {
        let t = t0 + k as f64 / 30.0;
        let pose = smg::frames::phantom::Pose {
            p: 0.3 * (k as f64 / 7.0).sin(),
            q: 0.0,
        };
        other.render(pose, 1000 + k, &mut buf);
        live.frame(&mat_from_gray(&buf, w, h).unwrap(), t, false)
            .unwrap();
        if warned_at.is_none() && live.quality().unwrap().warning.is_some() {
            warned_at = Some(k);
        }
    }
    let q = live.quality().unwrap();
    eprintln!("{config}: on another tissue {q:?}, warned after {warned_at:?} frames");
    assert!(warned_at.is_some_and(|k| k <= 75), "no warning: {q:?}");
    assert!(q.confidence < 0.5, "{q:?}");
}

#[test]
fn anchored_quality_and_warning() {
    run(TrackerConfig::Anchored);
}

#[test]
fn paper_quality_and_warning() {
    run(TrackerConfig::Paper);
}
