//! The anchored tracker's batch (`pipeline::track_frames_split`, what
//! `smg track` and replays run: frame by frame inside a pool, the next
//! frame's pyramid and the pieces of each solve on whichever thread is
//! free) against the same tracker frame by frame on one thread: every
//! frame's positions bit for bit, the same status and the same figures, on
//! the phantom and on a real recording (skipped, saying so, where
//! `../shared/data/ultrasound` is absent). With the default (every
//! calibration pose a reference, keyframes), the one-reference tracker of
//! before issue 22, re-finding, the frame-to-frame fallback, the chained
//! guesses and the fallback probe exercised; pools of 2 and 3 threads;
//! batches following one another and frame-by-frame tracking going on
//! after a batch; and through `pipeline::track_frames` with the figures
//! `smg track` records.

mod support;

use opencv::core::Mat;
use smg::tracking::params::LkParams;
use smg::tracking::pipeline::{batch_pool, track_frames, track_frames_split, PyramidTracker};
use smg::tracking::robust::{AnchoredTracker, ChainedGuess, FrameStats, RobustParams};
use smg::tracking::tracker::PointTracker;
use smg::tracking::{Point, TrackerConfig, TrackingParams};
use support::frames::{load, points, real_clip, strict};

type Step = (Vec<u64>, Vec<bool>, FrameStats, u64);

fn bits(p: &[Point]) -> Vec<u64> {
    p.iter()
        .flat_map(|p| [p.x.to_bits(), p.y.to_bits()])
        .collect()
}

/// A further reference for every tracker of a comparison: a frame and the
/// points on it (`AnchoredTracker::add_reference`).
type Pose<'a> = (&'a Mat, Vec<Point>, Vec<bool>);

fn tracker(frames: &[Mat], pts: &[Point], rp: &RobustParams, poses: &[Pose]) -> AnchoredTracker {
    let mut t = AnchoredTracker::new(&frames[0], pts, &LkParams::default(), rp).unwrap();
    for (f, p, ok) in poses {
        t.add_reference(f, p, ok).unwrap();
    }
    t
}

fn step(t: &AnchoredTracker) -> Step {
    (
        bits(t.positions()),
        t.ok().to_vec(),
        t.stats(),
        t.refound_total(),
    )
}

/// Frame by frame (`track`), on this thread.
fn one_by_one(frames: &[Mat], pts: &[Point], rp: &RobustParams, poses: &[Pose]) -> Vec<Step> {
    let mut t = tracker(frames, pts, rp, poses);
    frames[1..]
        .iter()
        .map(|f| {
            t.track(f).unwrap();
            step(&t)
        })
        .collect()
}

/// Records each frame's figures after it, as `smg track` does.
struct Recorder {
    t: AnchoredTracker,
    out: Vec<Step>,
}

impl PyramidTracker for Recorder {
    fn track_pyramid(&mut self, pyr: opencv::core::Vector<Mat>) -> opencv::Result<&[Point]> {
        self.t.track_pyramid(pyr)
    }
    fn ok(&self) -> &[bool] {
        self.t.ok()
    }
    fn after_frame(&mut self) {
        self.out.push(step(&self.t));
    }
    fn anchored(&mut self) -> Option<&mut AnchoredTracker> {
        Some(&mut self.t)
    }
}

/// In batches of the sizes given on a pool of `threads` (then frame by
/// frame to the end, on this thread).
fn batched(
    frames: &[Mat],
    pts: &[Point],
    rp: &RobustParams,
    poses: &[Pose],
    threads: usize,
    sizes: &[usize],
) -> Vec<Step> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let mut rec = Recorder {
        t: tracker(frames, pts, rp, poses),
        out: Vec::new(),
    };
    let mut k = 1;
    for &s in sizes {
        let end = (k + s).min(frames.len());
        let batch: Vec<&Mat> = frames[k..end].iter().collect();
        let before = rec.out.len();
        let got = track_frames_split(&mut rec, &batch, &LkParams::default(), &pool).unwrap();
        // What the batch returns is what the tracker had after each frame.
        assert_eq!(got.len(), batch.len());
        for ((p, ok), s) in got.iter().zip(&rec.out[before..]) {
            assert_eq!((&bits(p), ok), (&s.0, &s.1));
        }
        k = end;
    }
    for f in &frames[k..] {
        rec.t.track(f).unwrap();
        rec.after_frame();
    }
    rec.out
}

/// Compares the batch with frame by frame; returns the figures summed
/// (anchored point-frames, re-found, fallback frames) and the further
/// references held at the end.
fn compare(
    frames: &[Mat],
    rp: &RobustParams,
    poses: &[Pose],
    what: &str,
) -> (usize, usize, usize, usize) {
    let pts = points(&frames[0]);
    let one = one_by_one(frames, &pts, rp, poses);
    let third = frames.len() / 3;
    for (threads, sizes) in [
        (2, vec![frames.len()]),
        (3, vec![third, third]),
        (2, vec![1, third]),
    ] {
        let b = batched(frames, &pts, rp, poses, threads, &sizes);
        assert_eq!(b.len(), one.len(), "{what}: frames");
        for (k, (x, y)) in b.iter().zip(&one).enumerate() {
            assert_eq!(
                x,
                y,
                "{what}: {threads} threads, batches {sizes:?}: frame {}",
                k + 1
            );
        }
    }
    let mut t = tracker(frames, &pts, rp, poses);
    for f in &frames[1..] {
        t.track(f).unwrap();
    }
    let (a, r, f) = one.iter().fold((0, 0, 0), |(a, r, f), s| {
        (a + s.2.anchored, r + s.2.refound, f + s.2.fallback as usize)
    });
    (a, r, f, t.extra_references())
}

/// The phantom's up pose (frame 90, mid-hold) as a further reference, the
/// points where the one-reference tracker has them there.
fn up_pose(frames: &[Mat]) -> Pose<'_> {
    let pts = points(&frames[0]);
    let mut t = tracker(frames, &pts, &RobustParams::one_reference(), &[]);
    for f in &frames[1..=90] {
        t.track(f).unwrap();
    }
    (&frames[90], t.positions().to_vec(), t.ok().to_vec())
}

#[test]
fn the_default_batch_matches_frame_by_frame_on_the_phantom() {
    let frames = load("synthetic:frames=150", None, 150);
    let pose = [up_pose(&frames)];
    let (anchored, _, _, extra) = compare(&frames, &RobustParams::default(), &pose, "default");
    assert!(anchored > 149 * 10, "only {anchored} anchored point-frames");
    assert!(
        extra > 1,
        "no keyframe was made ({extra} further references)"
    );
    // Without the pose, keyframes only (as the throughput bench runs it).
    compare(&frames, &RobustParams::default(), &[], "default, no pose");
    // The anchored solve on the finest level only (`guess_levels`).
    let rp = RobustParams {
        guess_levels: 1,
        ..RobustParams::default()
    };
    compare(&frames, &rp, &pose, "default, guess on one level");
    // The fallback probe on the default: strict enough to fall back.
    let rp = RobustParams {
        fallback_probe: 3,
        fb_max_px: 0.01,
        fb_per_px: 0.0,
        min_anchored_frac: 0.9,
        ..RobustParams::default()
    };
    let (_, _, fallback, _) = compare(&frames, &rp, &pose, "default, probe 3");
    assert!(fallback > 0, "probe: no fallback");
}

#[test]
fn the_one_reference_batch_matches_frame_by_frame_on_the_phantom() {
    let frames = load("synthetic:frames=90", None, 90);
    let (mut refound, mut fallback) = (0, 0);
    for chained in [
        ChainedGuess::Lk,
        ChainedGuess::Levels(1),
        ChainedGuess::Predict,
    ] {
        for (fb_max_px, min_anchored_frac) in [(0.02, 0.6), (0.05, 0.3), (0.1, 0.9)] {
            let rp = RobustParams {
                chained,
                fb_max_px,
                min_anchored_frac,
                ..strict()
            };
            let what = format!("phantom, {chained:?}, fb {fb_max_px}");
            let (_, r, f, _) = compare(&frames, &rp, &[], &what);
            refound += r;
            fallback += f;
        }
    }
    assert!(
        refound > 0 && fallback > 0,
        "refound {refound}, fallback {fallback}: not exercised"
    );
    for chained in [ChainedGuess::Lk, ChainedGuess::Predict] {
        let rp = RobustParams {
            chained,
            fallback_probe: 3,
            ..strict()
        };
        let (_, _, f, _) = compare(&frames, &rp, &[], &format!("phantom, {chained:?}, probe 3"));
        assert!(f > 0, "probe: no fallback");
    }
}

#[test]
fn the_batch_matches_frame_by_frame_on_a_real_recording() {
    let Some(frames) = real_clip("the_batch_matches_frame_by_frame_on_a_real_recording", 120)
    else {
        return;
    };
    let (anchored, refound, fallback, extra) =
        compare(&frames, &RobustParams::default(), &[], "recording");
    eprintln!(
        "recording: {anchored} anchored, {refound} re-found, {fallback} fallback, \
         {extra} further references"
    );
    assert!(anchored > 0, "no point passed the check on any frame");
    for rp in [
        RobustParams {
            fallback_probe: 5,
            ..RobustParams::default()
        },
        RobustParams {
            chained: ChainedGuess::Predict,
            ..RobustParams::one_reference()
        },
        RobustParams {
            chained: ChainedGuess::Lk,
            fallback_probe: 5,
            ..RobustParams::one_reference()
        },
    ] {
        compare(&frames, &rp, &[], &format!("recording, {rp:?}"));
    }
    // Few points pass the default check during the contraction: looser
    // ones, so that points are re-found on some frames.
    let (mut refound, mut fallback) = (0, 0);
    for (fb_max_px, min_anchored, min_anchored_frac) in
        [(0.02, 4, 0.6), (1.0, 2, 0.1), (3.0, 2, 0.1), (8.0, 1, 0.05)]
    {
        let rp = RobustParams {
            fb_max_px,
            min_anchored,
            min_anchored_frac,
            ..RobustParams::default()
        };
        let (_, r, f, _) = compare(&frames, &rp, &[], &format!("recording, fb {fb_max_px}"));
        refound += r;
        fallback += f;
    }
    assert!(
        refound > 0 && fallback > 0,
        "refound {refound}, fallback {fallback}: not exercised"
    );
}

/// `smg track`'s path: `track_frames` on the default tracker behind
/// `PointTracker`, with each frame's figures read after it.
struct TrackRecorder {
    t: PointTracker,
    stats: Vec<(FrameStats, u64)>,
}

impl PyramidTracker for TrackRecorder {
    fn track_pyramid(&mut self, pyr: opencv::core::Vector<Mat>) -> opencv::Result<&[Point]> {
        self.t.track_pyramid(pyr)
    }
    fn ok(&self) -> &[bool] {
        self.t.ok()
    }
    fn after_frame(&mut self) {
        let s = self.t.stats().expect("anchored");
        let r = match &self.t {
            PointTracker::Anchored(a) => a.refound_total(),
            PointTracker::Paper(_) => 0,
        };
        self.stats.push((s, r));
    }
    fn anchored(&mut self) -> Option<&mut AnchoredTracker> {
        self.t.anchored()
    }
}

#[test]
fn track_frames_splits_the_default_with_every_frames_figures() {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if cores < 2 {
        support::skip(
            "track_frames_splits_the_default_with_every_frames_figures",
            "one core: track_frames has no pool to split the solves on",
        );
        return;
    }
    assert!(batch_pool().is_some(), "{cores} cores but no pool");
    let frames = load("synthetic:frames=60", None, 60);
    let pts = points(&frames[0]);
    let params = TrackingParams {
        config: TrackerConfig::Anchored,
        ..TrackingParams::default()
    };
    let one = one_by_one(&frames, &pts, &params.robust, &[]);
    let mut rec = TrackRecorder {
        t: PointTracker::new(&frames[0], &pts, &params).unwrap(),
        stats: Vec::new(),
    };
    let rest: Vec<&Mat> = frames[1..].iter().collect();
    let out = track_frames(&mut rec, &rest, &params.lk).unwrap();
    assert_eq!(out.len(), one.len());
    assert_eq!(rec.stats.len(), one.len());
    for (k, ((p, ok), (s, r))) in out.iter().zip(&rec.stats).enumerate() {
        let o = &one[k];
        assert_eq!(
            (&bits(p), ok, s, r),
            (&o.0, &o.1, &o.2, &o.3),
            "frame {}",
            k + 1
        );
    }
}
