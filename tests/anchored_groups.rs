//! The anchored tracker's batch mode with its points in groups on threads
//! of their own (`AnchoredTracker::track_batch`, what `smg track` runs)
//! against the same tracker frame by frame: every frame's positions bit
//! for bit, the same status and the same figures, on the phantom and on a
//! real recording (skipped, saying so, where `../shared/data/ultrasound`
//! is absent), with re-finding, the frame-to-frame fallback and the
//! cheaper chained guesses and the fallback probe exercised, batches following one another and
//! frame-by-frame tracking going on after a batch; and through
//! `pipeline::track_frames` with the figures `smg track` records.

mod support;

use opencv::core::Mat;
use smg::tracking::params::LkParams;
use smg::tracking::pipeline::{track_frames, PyramidTracker};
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

/// Frame by frame (`track`).
fn one_by_one(frames: &[Mat], pts: &[Point], rp: &RobustParams) -> Vec<Step> {
    let mut t = AnchoredTracker::new(&frames[0], pts, &LkParams::default(), rp).unwrap();
    frames[1..]
        .iter()
        .map(|f| {
            let p = bits(t.track(f).unwrap());
            (p, t.ok().to_vec(), t.stats(), t.refound_total())
        })
        .collect()
}

/// In batches of the sizes given (then frame by frame to the end), the
/// points in `groups` groups.
fn batched(
    frames: &[Mat],
    pts: &[Point],
    rp: &RobustParams,
    groups: usize,
    sizes: &[usize],
) -> Vec<Step> {
    let mut t = AnchoredTracker::new(&frames[0], pts, &LkParams::default(), rp).unwrap();
    assert!(t.has_groups_mode());
    let mut out = Vec::new();
    let mut k = 1;
    for &s in sizes {
        let end = (k + s).min(frames.len());
        let batch: Vec<&Mat> = frames[k..end].iter().collect();
        for ((p, ok), st, r) in t.track_batch(&batch, groups).unwrap() {
            out.push((bits(&p), ok, st, r));
        }
        k = end;
    }
    for f in &frames[k..] {
        let p = bits(t.track(f).unwrap());
        out.push((p, t.ok().to_vec(), t.stats(), t.refound_total()));
    }
    out
}

/// Compares the groups with frame by frame; returns the figures summed.
fn compare(frames: &[Mat], rp: &RobustParams, what: &str) -> (usize, usize, usize) {
    let pts = points(&frames[0]);
    let one = one_by_one(frames, &pts, rp);
    let third = frames.len() / 3;
    for (groups, sizes) in [
        (2, vec![frames.len()]),
        (3, vec![third, third]),
        (7, vec![1, third]),
    ] {
        let b = batched(frames, &pts, rp, groups, &sizes);
        assert_eq!(b.len(), one.len(), "{what}: frames");
        for (k, (x, y)) in b.iter().zip(&one).enumerate() {
            assert_eq!(
                x,
                y,
                "{what}: {groups} groups, batches {sizes:?}: frame {}",
                k + 1
            );
        }
    }
    one.iter().fold((0, 0, 0), |(a, r, f), s| {
        (a + s.2.anchored, r + s.2.refound, f + s.2.fallback as usize)
    })
}

#[test]
fn anchored_groups_match_frame_by_frame_on_the_phantom() {
    let frames = load("synthetic:frames=90", None, 90);
    let (anchored, _, _) = compare(&frames, &RobustParams::one_reference(), "phantom");
    assert!(anchored > 89 * 10, "only {anchored} anchored point-frames");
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
            let (_, r, f) = compare(&frames, &rp, &what);
            refound += r;
            fallback += f;
        }
    }
    assert!(
        refound > 0 && fallback > 0,
        "refound {refound}, fallback {fallback}: not exercised"
    );
    // The fallback probe (issue 26): the groups solve the probed points,
    // then the others where the frame could pass.
    for chained in [ChainedGuess::Lk, ChainedGuess::Predict] {
        let rp = RobustParams {
            chained,
            fallback_probe: 3,
            ..strict()
        };
        let (_, _, f) = compare(&frames, &rp, &format!("phantom, {chained:?}, probe 3"));
        assert!(f > 0, "probe: no fallback");
    }
}

#[test]
fn anchored_groups_match_frame_by_frame_on_a_real_recording() {
    let Some(frames) = real_clip(
        "anchored_groups_match_frame_by_frame_on_a_real_recording",
        120,
    ) else {
        return;
    };
    let (anchored, refound, fallback) =
        compare(&frames, &RobustParams::one_reference(), "recording");
    eprintln!("recording: {anchored} anchored, {refound} re-found, {fallback} fallback");
    assert!(anchored > 0, "no point passed the check on any frame");
    let rp = RobustParams {
        chained: ChainedGuess::Predict,
        ..RobustParams::one_reference()
    };
    compare(&frames, &rp, "recording, predict");
    // The tolerance widened with the displacement (issue 22's option): the
    // groups take the same check.
    let rp = RobustParams {
        fb_per_px: 0.05,
        ..RobustParams::one_reference()
    };
    compare(&frames, &rp, "recording, fb_per_px 0.05");
    for chained in [ChainedGuess::Lk, ChainedGuess::Predict] {
        let rp = RobustParams {
            chained,
            fallback_probe: 5,
            ..RobustParams::one_reference()
        };
        compare(&frames, &rp, &format!("recording, {chained:?}, probe 5"));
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
            ..RobustParams::one_reference()
        };
        let (_, r, f) = compare(&frames, &rp, &format!("recording, fb {fb_max_px}"));
        refound += r;
        fallback += f;
    }
    assert!(
        refound > 0 && fallback > 0,
        "refound {refound}, fallback {fallback}: not exercised"
    );
}

/// Records the figures per frame as `smg track` does.
struct Recorder {
    t: PointTracker,
    stats: Vec<(FrameStats, u64)>,
    /// Frames reported by the groups' batch.
    batch: usize,
}

impl PyramidTracker for Recorder {
    fn track_pyramid(
        &mut self,
        pyr: opencv::core::Vector<Mat>,
    ) -> opencv::Result<&[smg::tracking::Point]> {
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
    fn after_batch_frame(&mut self, stats: FrameStats, refound_total: u64) {
        self.stats.push((stats, refound_total));
        self.batch += 1;
    }
}

#[test]
fn track_frames_takes_the_groups_with_every_frames_figures() {
    let frames = load("synthetic:frames=60", None, 60);
    let pts = points(&frames[0]);
    let params = TrackingParams {
        config: TrackerConfig::Anchored,
        robust: strict(),
        ..TrackingParams::default()
    };
    let one = one_by_one(&frames, &pts, &params.robust);
    let mut rec = Recorder {
        t: PointTracker::new(&frames[0], &pts, &params).unwrap(),
        stats: Vec::new(),
        batch: 0,
    };
    let rest: Vec<&Mat> = frames[1..].iter().collect();
    let out = track_frames(&mut rec, &rest, &params.lk).unwrap();
    assert_eq!(out.len(), one.len());
    for (k, ((p, ok), (s, r))) in out.iter().zip(&rec.stats).enumerate() {
        let o = &one[k];
        assert_eq!(
            (&bits(p), ok, s, r),
            (&o.0, &o.1, &o.2, &o.3),
            "frame {}",
            k + 1
        );
    }
    // The groups ran: every frame's figures came from the batch.
    assert_eq!(rec.batch, rest.len());
}
