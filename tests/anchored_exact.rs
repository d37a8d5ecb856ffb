//! The anchored tracker solves with `lkflow` (our copy of OpenCV's LK) on
//! its own pyramids, the reference frame's derivatives kept and each
//! frame's computed only around the windows solved from it; these tests
//! check it against the same tracker on OpenCV's calls and pyramids
//! (`Solver::OpenCv`, what it was before): every frame's positions bit for
//! bit, the same status and the same figures, on the phantom and on a real
//! recording (skipped, saying so, where `../shared/data/ultrasound` is
//! absent), with the re-finding and the frame-to-frame fallback exercised;
//! and the batch (`pipeline::track_frames`) against frame by frame.

mod support;

use opencv::core::Mat;
use smg::tracking::params::LkParams;
use smg::tracking::pipeline::track_frames;
use smg::tracking::robust::{AnchoredTracker, ChainedGuess, FrameStats, RobustParams, Solver};
use smg::tracking::tracker::PointTracker;
use smg::tracking::{TrackerConfig, TrackingParams};
use support::frames::{load, points, real_clip, strict};

/// Tracks `frames` both ways; returns the figures summed over the frames.
fn compare(frames: &[Mat], rp: &RobustParams, what: &str) -> (usize, usize, usize) {
    let pts = points(&frames[0]);
    let lk = LkParams::default();
    let mut own = AnchoredTracker::new(&frames[0], &pts, &lk, rp).unwrap();
    let mut cv = AnchoredTracker::with_solver(&frames[0], &pts, &lk, rp, Solver::OpenCv).unwrap();
    let (mut anchored, mut refound, mut fallback) = (0, 0, 0);
    for (k, f) in frames.iter().enumerate().skip(1) {
        let a = own.track(f).unwrap().to_vec();
        let b = cv.track(f).unwrap().to_vec();
        for i in 0..pts.len() {
            assert_eq!(
                (a[i].x.to_bits(), a[i].y.to_bits()),
                (b[i].x.to_bits(), b[i].y.to_bits()),
                "{what}: frame {k} point {i}: {:?} vs OpenCV's {:?}",
                a[i],
                b[i]
            );
        }
        assert_eq!(own.ok(), cv.ok(), "{what}: frame {k}: status");
        assert_eq!(own.stats(), cv.stats(), "{what}: frame {k}: figures");
        let s: FrameStats = own.stats();
        anchored += s.anchored;
        refound += s.refound;
        fallback += s.fallback as usize;
    }
    (anchored, refound, fallback)
}

#[test]
fn anchored_on_lkflow_matches_opencv_on_the_phantom() {
    let frames = load("synthetic:frames=150", None, 150);
    let (anchored, _, _) = compare(&frames, &RobustParams::default(), "phantom");
    assert!(anchored > 149 * 10, "only {anchored} anchored point-frames");
    let (_, refound, fallback) = compare(&frames, &strict(), "phantom, strict");
    assert!(
        refound > 0 && fallback > 0,
        "refound {refound}, fallback {fallback}: not exercised"
    );
}

/// The guesses (`ChainedGuess`): the chained solve on fewer levels is
/// OpenCV's call with a lower `maxLevel`, bit for bit; `Lk` (the default
/// before issue 26) on every level; with `Predict` (the default) the
/// chained solve is made only on a fallback frame, and that one too
/// matches OpenCV's.
#[test]
fn cheaper_chained_guesses_match_opencv_on_the_phantom() {
    let frames = load("synthetic:frames=100", None, 100);
    let mut refound_all = 0;
    for chained in [
        ChainedGuess::Levels(1),
        ChainedGuess::Levels(2),
        ChainedGuess::Lk,
        ChainedGuess::Predict,
    ] {
        let what = format!("phantom, {chained:?}");
        let rp = RobustParams {
            chained,
            ..RobustParams::default()
        };
        let (anchored, _, _) = compare(&frames, &rp, &what);
        assert!(
            anchored > 99 * 10,
            "{what}: only {anchored} anchored point-frames"
        );
        // Checks of several strictness, so that points are re-found on
        // some frames and too few pass on others.
        let (mut refound, mut fallback) = (0, 0);
        for (fb_max_px, min_anchored_frac) in [(0.02, 0.6), (0.05, 0.3), (0.1, 0.9)] {
            let rp = RobustParams {
                chained,
                fb_max_px,
                min_anchored_frac,
                ..strict()
            };
            let (_, r, f) = compare(&frames, &rp, &format!("{what}, fb {fb_max_px}"));
            refound += r;
            fallback += f;
        }
        assert!(fallback > 0, "{what}: no fallback frame: not exercised");
        refound_all += refound;
    }
    // Re-finding starts from the neighbours, not from the guess: the same
    // code whichever guess, exercised by some of them.
    assert!(refound_all > 0, "no point re-found with any cheaper guess");
}

#[test]
fn anchored_on_lkflow_matches_opencv_on_a_real_recording() {
    let Some(frames) = real_clip("anchored_on_lkflow_matches_opencv_on_a_real_recording", 120)
    else {
        return;
    };
    // The contraction decorrelates the tissue from the reference: few
    // points pass the check here, so the fallback is what is compared most.
    let (anchored, _, fallback) = compare(&frames, &RobustParams::default(), "recording");
    eprintln!("recording: {anchored} anchored point-frames, {fallback} fallback frames");
    assert!(anchored > 0, "no point passed the check on any frame");
    let (_, refound, fallback) = compare(&frames, &strict(), "recording, strict");
    assert!(
        refound > 0 || fallback > 0,
        "neither re-finding nor fallback exercised"
    );
}

#[test]
fn anchored_batch_matches_frame_by_frame() {
    let frames = load("synthetic:frames=120", None, 120);
    let pts = points(&frames[0]);
    let params = TrackingParams {
        config: TrackerConfig::Anchored,
        robust: strict(),
        ..TrackingParams::default()
    };
    let mut t = PointTracker::new(&frames[0], &pts, &params).unwrap();
    let one: Vec<_> = frames[1..]
        .iter()
        .map(|f| (t.track(f).unwrap().to_vec(), t.ok().to_vec()))
        .collect();
    let mut b = PointTracker::new(&frames[0], &pts, &params).unwrap();
    let rest: Vec<&Mat> = frames[1..].iter().collect();
    let batch = track_frames(&mut b, &rest, &params.lk).unwrap();
    assert_eq!(batch, one);
}
