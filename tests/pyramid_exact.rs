//! `tracking::pyramid::build` must give what OpenCV's
//! `buildOpticalFlowPyramid(img, pyr, win, max_level, false,
//! BORDER_REFLECT_101, BORDER_CONSTANT, true)` gives: the same number of
//! levels, the same sizes, the same pixels, and the same reflected border
//! around every level (LK reads it where a window crosses an edge). Checked
//! on phantom frames, a real recording (skipped, saying so, where
//! `../shared/data/ultrasound` is absent), random images of odd and tiny
//! sizes, and a frame that is itself a ROI of a larger image.

mod support;

use opencv::core::{Mat, Point, Size, Vector, BORDER_CONSTANT, BORDER_REFLECT_101, CV_8UC1};
use opencv::prelude::*;
use smg::tracking::pyramid;
use support::frames::load;

/// Every byte of `level` and of the `win`-wide border around it.
fn bordered(level: &Mat, win: Size) -> Vec<u8> {
    let mut whole = Size::default();
    let mut ofs = Point::default();
    level.locate_roi(&mut whole, &mut ofs).unwrap();
    assert!(
        ofs.x >= win.width
            && ofs.y >= win.height
            && ofs.x + level.cols() + win.width <= whole.width
            && ofs.y + level.rows() + win.height <= whole.height,
        "level has no border of the window's size"
    );
    let step = level.mat_step()[0] as isize;
    let base = level.data();
    let mut out = vec![];
    for y in -win.height..level.rows() + win.height {
        for x in -win.width..level.cols() + win.width {
            // SAFETY: inside the parent buffer, checked above.
            out.push(unsafe { *base.offset(y as isize * step + x as isize) });
        }
    }
    out
}

fn compare(img: &Mat, win: Size, max_level: i32, what: &str) {
    compare_into(&mut Vector::new(), img, win, max_level, what);
}

/// As `compare`, building into `ours` (which may hold an older pyramid).
fn compare_into(ours: &mut Vector<Mat>, img: &Mat, win: Size, max_level: i32, what: &str) {
    let mut theirs = Vector::<Mat>::new();
    let top = opencv::video::build_optical_flow_pyramid(
        img,
        &mut theirs,
        win,
        max_level,
        false,
        BORDER_REFLECT_101,
        BORDER_CONSTANT,
        true,
    )
    .unwrap();
    let our_top = pyramid::build(img, win, max_level, ours).unwrap();
    assert_eq!(our_top, top, "{what}: top level");
    assert_eq!(ours.len(), theirs.len(), "{what}: levels");
    for l in 0..ours.len() {
        let (a, b) = (ours.get(l).unwrap(), theirs.get(l).unwrap());
        assert_eq!(
            a.size().unwrap(),
            b.size().unwrap(),
            "{what}: level {l} size"
        );
        let (pa, pb) = (bordered(&a, win), bordered(&b, win));
        let diff = pa.iter().zip(&pb).filter(|(x, y)| x != y).count();
        assert_eq!(
            diff,
            0,
            "{what}: level {l} ({:?}): {diff} pixels differ",
            a.size().unwrap()
        );
    }
}

fn random(rows: i32, cols: i32, seed: u64) -> Mat {
    let mut s = seed;
    let px: Vec<u8> = (0..rows * cols)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 56) as u8
        })
        .collect();
    smg::frames::mat_from_gray(&px, cols, rows).unwrap()
}

#[test]
fn phantom_frames_match_opencv() {
    for (i, f) in load("synthetic:frames=5", None, 5).iter().enumerate() {
        compare(f, Size::new(21, 21), 3, &format!("phantom frame {i}"));
    }
}

#[test]
fn a_pyramid_built_over_an_older_one_matches_opencv() {
    // The buffers of an earlier frame's pyramid are written over in place
    // (same geometry) or replaced (another size): either way, nothing of
    // the older frame may show, borders included.
    let win = Size::new(21, 21);
    let frames = load("synthetic:frames=3", None, 3);
    let mut ours = Vector::<Mat>::new();
    compare_into(&mut ours, &random(512, 512, 7), win, 3, "first, fresh");
    let before: Vec<usize> = ours.iter().map(|m| m.data() as usize).collect();
    for (i, f) in frames.iter().enumerate() {
        compare_into(
            &mut ours,
            f,
            win,
            3,
            &format!("phantom frame {i} over an older one"),
        );
    }
    let after: Vec<usize> = ours.iter().map(|m| m.data() as usize).collect();
    assert_eq!(before, after, "the buffers were not reused");
    compare_into(
        &mut ours,
        &random(301, 97, 8),
        win,
        3,
        "another size over it",
    );
    compare_into(
        &mut ours,
        &random(97, 301, 9),
        Size::new(15, 15),
        4,
        "another window",
    );
    compare_into(&mut ours, &frames[0], win, 2, "fewer levels");
    compare_into(&mut ours, &frames[1], win, 3, "more levels again");
}

#[test]
fn real_recording_matches_opencv() {
    let Some(frames) = support::frames::real_clip("real_recording_matches_opencv", 4) else {
        return;
    };
    for (i, f) in frames.iter().enumerate() {
        compare(f, Size::new(21, 21), 3, &format!("clip frame {i}"));
    }
}

#[test]
fn odd_and_small_sizes_match_opencv() {
    let cases = [
        (512, 512, 21, 3),
        (511, 300, 21, 3),
        (301, 97, 21, 3),
        (97, 301, 15, 4),
        (60, 50, 21, 3), // stops after level 1: 15x13 is not above the window
        (23, 40, 21, 3), // level 0 only
        (5, 7, 3, 2),    // borders wider than the image reflect repeatedly
        (1, 9, 3, 1),
        (64, 64, 21, 0),
        (200, 120, 7, 6),
    ];
    for (k, &(rows, cols, win, max_level)) in cases.iter().enumerate() {
        let img = random(rows, cols, k as u64 + 1);
        compare(
            &img,
            Size::new(win, win),
            max_level,
            &format!("{rows}x{cols} win {win} max {max_level}"),
        );
    }
}

#[test]
fn a_roi_frame_matches_opencv() {
    // A frame that is a view into a larger image: only its own pixels count.
    let mut big = random(300, 400, 99);
    // Rows 11..214 and columns 37..294 of the 400x300 image.
    let view = big.adjust_roi(-11, -86, -37, -106).unwrap();
    assert_eq!(view.size().unwrap(), Size::new(257, 203));
    let (mut whole, mut ofs) = (Size::default(), Point::default());
    view.locate_roi(&mut whole, &mut ofs).unwrap();
    assert_eq!((whole, ofs), (Size::new(400, 300), Point::new(37, 11)));
    compare(&view, Size::new(21, 21), 3, "ROI frame");
}

#[test]
fn bad_frames_are_errors() {
    let mut pyr = Vector::<Mat>::new();
    let empty = Mat::default();
    let why = |img: &Mat, win: Size, levels: i32, pyr: &mut Vector<Mat>| {
        pyramid::build(img, win, levels, pyr).unwrap_err().message
    };
    let frame = "the frame must be a non-empty 8-bit one-channel image";
    let window = "the window must be larger than 2x2 and max_level non-negative";
    assert!(why(&empty, Size::new(21, 21), 3, &mut pyr).contains(frame));
    let color = Mat::new_rows_cols_with_default(10, 10, opencv::core::CV_8UC3, 0.into()).unwrap();
    assert!(why(&color, Size::new(21, 21), 3, &mut pyr).contains(frame));
    let gray = Mat::new_rows_cols_with_default(10, 10, CV_8UC1, 0.into()).unwrap();
    assert!(why(&gray, Size::new(2, 21), 3, &mut pyr).contains(window));
    assert!(why(&gray, Size::new(21, 21), -1, &mut pyr).contains(window));
    // The same frame with good settings builds: the refusals were for cause.
    assert!(pyramid::build(&gray, Size::new(21, 21), 3, &mut pyr).is_ok());
}
