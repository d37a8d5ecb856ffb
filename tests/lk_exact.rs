//! `LkTracker` computes the previous frame's Scharr derivatives only around
//! the points and reuses each frame's pyramid; these tests check that every
//! step gives exactly what a plain `calcOpticalFlowPyrLK(prev_img, next_img,
//! ...)` call (the paper's Python) gives for the same points: positions bit
//! for bit and the same status, on the phantom and on a real recording
//! (skipped, saying so, where `../shared/data/ultrasound` is absent), with
//! points near and past the image edges where the derivative borders matter.

mod support;

use opencv::core::{Mat, Point2f, Size, TermCriteria, TermCriteria_Type, Vector};
use opencv::prelude::*;
use smg::tracking::lk::{scharr_region, LkTracker};
use smg::tracking::params::LkParams;
use smg::tracking::Point;
use support::frames::load;

/// Tracks `frames` with `LkTracker` and, at every step, asks plain OpenCV
/// about the same input points; returns how many point-steps were compared.
fn compare(frames: &[Mat], extra: &[Point]) -> usize {
    compare_with(frames, extra, &LkParams::default())
}

fn compare_with(frames: &[Mat], extra: &[Point], lk: &LkParams) -> usize {
    let sel = smg::tracking::select::select_points(&frames[0], 512, 512, &Default::default())
        .expect("points");
    let mut pts = sel.points.clone();
    pts.extend_from_slice(extra);
    let lk = lk.clone();
    let mut t = LkTracker::new(&frames[0], &pts, &lk).unwrap();
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        lk.max_iterations,
        lk.epsilon,
    )
    .unwrap();
    let win = Size::new(lk.win_size, lk.win_size);
    let mut compared = 0;
    for k in 1..frames.len() {
        let before: Vector<Point2f> = t
            .positions()
            .iter()
            .map(|p| Point2f::new(p.x as f32, p.y as f32))
            .collect();
        let was_ok = t.ok().to_vec();
        let got = t.track(&frames[k]).unwrap().to_vec();
        let mut next = Vector::<Point2f>::new();
        let mut status = Vector::<u8>::new();
        let mut err = Vector::<f32>::new();
        opencv::video::calc_optical_flow_pyr_lk(
            &frames[k - 1],
            &frames[k],
            &before,
            &mut next,
            &mut status,
            &mut err,
            win,
            lk.max_level,
            criteria,
            0,
            lk.min_eig_threshold,
        )
        .unwrap();
        for i in 0..pts.len() {
            if !was_ok[i] {
                continue;
            }
            let q = next.get(i).unwrap();
            let inside = q.x >= 0.0 && q.y >= 0.0 && q.x <= 511.0 && q.y <= 511.0;
            let plain_ok = status.get(i).unwrap() == 1 && inside && q.x.is_finite();
            assert_eq!(t.ok()[i], plain_ok, "frame {k} point {i}: status");
            if plain_ok {
                assert_eq!(
                    (got[i].x, got[i].y),
                    (q.x as f64, q.y as f64),
                    "frame {k} point {i}: position"
                );
                compared += 1;
            }
        }
    }
    compared
}

/// Points in the corners and along the edges, where derivatives are read
/// from the reflected rows and the zero border.
fn edge_points() -> Vec<Point> {
    vec![
        Point::new(1.0, 1.0),
        Point::new(510.5, 3.25),
        Point::new(4.0, 509.0),
        Point::new(508.75, 508.0),
        Point::new(0.0, 256.0),
        Point::new(256.0, 511.0),
        Point::new(11.5, 200.0),
    ]
}

#[test]
fn lk_tracker_matches_plain_opencv_on_the_phantom() {
    let frames = load("synthetic:frames=200", None, 200);
    let n = compare(&frames, &edge_points());
    // ~16 selected points + edge points over 199 steps.
    assert!(n > 199 * 16, "only {n} point-steps compared");
}

type Steps = Vec<(Vec<Point>, Vec<bool>)>;

fn frame_by_frame(frames: &[Mat], pts: &[Point]) -> Steps {
    let mut t = LkTracker::new(&frames[0], pts, &LkParams::default()).unwrap();
    frames[1..]
        .iter()
        .map(|f| (t.track(f).unwrap().to_vec(), t.ok().to_vec()))
        .collect()
}

#[test]
fn batches_in_groups_on_threads_match_frame_by_frame() {
    // `track_batch` splits the points into groups, each tracked through the
    // batch on its own thread while another builds the pyramids (into
    // recycled buffers). Batches of several lengths, with frame-by-frame
    // tracking between them, must give every frame's positions and status
    // exactly as tracking frame by frame does, lost points included.
    let frames = load("synthetic:frames=120", None, 120);
    let sel = smg::tracking::select::select_points(&frames[0], 512, 512, &Default::default())
        .expect("points");
    let mut pts = sel.points.clone();
    pts.extend_from_slice(&edge_points());
    let expected = frame_by_frame(&frames, &pts);
    let last = &expected.last().unwrap().1;
    assert!(last.iter().any(|o| !o) && last.iter().filter(|o| **o).count() > 10);
    for groups in [1, 2, 3, 100] {
        let mut t = LkTracker::new(&frames[0], &pts, &LkParams::default()).unwrap();
        let mut got: Steps = vec![];
        for (a, b, batch) in [
            (1, 2, true),
            (2, 20, true),
            (20, 25, false),
            (25, 80, true),
            (80, 120, true),
        ] {
            if batch {
                let chunk: Vec<&Mat> = frames[a..b].iter().collect();
                got.extend(t.track_batch(&chunk, groups).unwrap());
            } else {
                for f in &frames[a..b] {
                    got.push((t.track(f).unwrap().to_vec(), t.ok().to_vec()));
                }
            }
        }
        assert_eq!(got.len(), expected.len());
        for (k, (g, e)) in got.iter().zip(&expected).enumerate() {
            assert_eq!(g, e, "{groups} groups: frame {}", k + 1);
        }
        assert_eq!(t.positions(), &expected.last().unwrap().0[..]);
    }
}

#[test]
fn a_failed_batch_says_why_and_leaves_the_tracker_where_it_was() {
    let frames = load("synthetic:frames=40", None, 40);
    let sel = smg::tracking::select::select_points(&frames[0], 512, 512, &Default::default())
        .expect("points");
    let expected = frame_by_frame(&frames, &sel.points);
    let small = Mat::new_rows_cols_with_default(300, 200, opencv::core::CV_8UC1, 0.into()).unwrap();
    let color = Mat::new_rows_cols_with_default(512, 512, opencv::core::CV_8UC3, 0.into()).unwrap();
    for (bad, what) in [(&small, "a smaller frame"), (&color, "a colour frame")] {
        let mut t = LkTracker::new(&frames[0], &sel.points, &LkParams::default()).unwrap();
        let first: Vec<&Mat> = frames[1..10].iter().collect();
        t.track_batch(&first, 2).unwrap();
        let mut chunk: Vec<&Mat> = frames[10..30].iter().collect();
        chunk.insert(12, bad);
        let err = t.track_batch(&chunk, 2).expect_err(what);
        assert!(!err.message.contains("ended early"), "{what}: {err}");
        // Nothing of the failed batch stayed: tracking on from frame 10
        // gives what frame-by-frame tracking gives.
        assert_eq!(t.positions(), &expected[8].0[..], "{what}");
        let rest: Vec<&Mat> = frames[10..].iter().collect();
        let got = t.track_batch(&rest, 2).unwrap();
        assert_eq!(&got[..], &expected[9..], "{what}");
    }
}

#[test]
fn other_windows_levels_and_stopping_rules_match_plain_opencv() {
    // Windows narrower than eight columns (no vector blocks), of one block
    // and a tail, of whole blocks, wider ones; no pyramid and deep ones;
    // few iterations and a coarse epsilon; a high eigenvalue threshold,
    // which loses points.
    let frames = load("synthetic:frames=40", None, 40);
    for (win, max_level, iters, eps, min_eig) in [
        (5, 2, 30, 0.01, 1e-4),
        (7, 0, 30, 0.01, 1e-4),
        (9, 3, 30, 0.01, 1e-4),
        (15, 1, 5, 0.1, 1e-4),
        (16, 3, 30, 0.01, 1e-4),
        (31, 4, 30, 0.001, 1e-4),
        (21, 3, 30, 0.01, 5e-3),
    ] {
        let lk = LkParams {
            win_size: win,
            max_level,
            max_iterations: iters,
            epsilon: eps,
            min_eig_threshold: min_eig,
        };
        let n = compare_with(&frames, &edge_points(), &lk);
        assert!(n > 39 * 5, "window {win}: only {n} point-steps compared");
    }
}

#[test]
fn lk_tracker_matches_plain_opencv_on_a_real_recording() {
    let Some(frames) =
        support::frames::real_clip("lk_tracker_matches_plain_opencv_on_a_real_recording", 150)
    else {
        return;
    };
    assert!(frames.len() >= 100);
    let n = compare(&frames, &edge_points());
    assert!(n > (frames.len() - 1) * 10, "only {n} point-steps compared");
}

#[test]
fn scharr_region_equals_opencvs_derivatives_everywhere() {
    // The whole image through scharr_region equals buildOpticalFlowPyramid's
    // derivative level 0 (OpenCV's calcSharrDeriv), edges included.
    let frames = load("synthetic:frames=2", None, 1);
    let img = &frames[0];
    let mut pyr = Vector::<Mat>::new();
    opencv::video::build_optical_flow_pyramid(
        img,
        &mut pyr,
        Size::new(21, 21),
        0,
        true,
        opencv::core::BORDER_REFLECT_101,
        opencv::core::BORDER_CONSTANT,
        true,
    )
    .unwrap();
    let reference = pyr.get(1).unwrap();
    let mut mine = Mat::new_rows_cols_with_default(
        512,
        512,
        opencv::core::CV_16SC2,
        opencv::core::Scalar::all(7.0),
    )
    .unwrap();
    // In pieces, overlapping and past the edges.
    for (x0, y0, x1, y1) in [
        (-5, -5, 300, 260),
        (290, -1, 600, 270),
        (-3, 250, 260, 520),
        (250, 255, 512, 512),
    ] {
        scharr_region(img, &mut mine, x0, y0, x1, y1).unwrap();
    }
    let mut diff = 0;
    let mut nonzero = 0;
    for y in 0..512 {
        let a = reference.at_row::<opencv::core::Vec2s>(y).unwrap();
        let b = mine.at_row::<opencv::core::Vec2s>(y).unwrap();
        for x in 0..512 {
            if a[x] != b[x] {
                diff += 1;
            }
            if a[x][0] != 0 {
                nonzero += 1;
            }
        }
    }
    assert_eq!(diff, 0, "pixels differing from OpenCV's derivatives");
    assert!(nonzero > 100_000, "derivatives are mostly zero: {nonzero}");
}

#[test]
fn the_solver_refuses_levels_it_could_read_outside_of() {
    // `lkflow` reads the window's border unchecked, so it takes only levels
    // whose borders were checked for the window it is asked to use.
    use smg::tracking::lkflow::{calc, Level, Scratch, Settings};
    let frames = load("synthetic:frames=2", None, 2);
    let win = Size::new(21, 21);
    let (mut a, mut b) = (Vector::<Mat>::new(), Vector::<Mat>::new());
    smg::tracking::pyramid::build(&frames[0], win, 0, &mut a).unwrap();
    smg::tracking::pyramid::build(&frames[1], win, 0, &mut b).unwrap();
    let (prev, next) = (a.get(0).unwrap(), b.get(0).unwrap());
    let deriv =
        Mat::new_rows_cols_with_default(512 + 42, 512 + 42, opencv::core::CV_16SC2, 0.into())
            .unwrap()
            .adjust_roi(-21, -21, -21, -21)
            .unwrap();
    // No border at all: refused.
    let bare = frames[0].clone();
    let err = Level::new(&bare, &deriv, &next, (21, 21))
        .err()
        .expect("no border");
    assert!(err.message.contains("border"), "{err}");
    // A border for 21 px, a solver asked for 31: refused; for 21: solved.
    let level = Level::new(&prev, &deriv, &next, (21, 21)).unwrap();
    let pts = [Point2f::new(256.0, 256.0)];
    let (mut out, mut status) = (vec![], vec![]);
    let wide = Settings::new((31, 31), 30, 0.01, 1e-4);
    let err = calc(
        &[level],
        &pts,
        &mut out,
        &mut status,
        &wide,
        &mut Scratch::default(),
    )
    .expect_err("another window");
    assert!(err.message.contains("another window"), "{err}");
    let level = Level::new(&prev, &deriv, &next, (21, 21)).unwrap();
    let fits = Settings::new((21, 21), 30, 0.01, 1e-4);
    calc(
        &[level],
        &pts,
        &mut out,
        &mut status,
        &fits,
        &mut Scratch::default(),
    )
    .unwrap();
    assert_eq!(status.len(), 1);
}
