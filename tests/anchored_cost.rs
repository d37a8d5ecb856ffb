//! The anchored tracker's cheaper options (issue 26) on real frames.
//! The fallback probe (`RobustParams::fallback_probe`) changes the
//! positions only where it sends back a frame that would have left the
//! fallback: every frame before the first such one has the default's
//! positions and status bit for bit, every frame it lets through the
//! default's figures too, and on the real isometric recording it sends
//! back most of the fallback frames (where the full solve is thrown away).
//! And the `"predict"` guess against the `lk` one on both real recordings
//! in `../shared/data/ultrasound` (skipped, saying so, where absent): how
//! far apart their points end up; and that a manifest without the guess
//! reads the `lk` one it ran.

mod support;

use opencv::core::Mat;
use smg::frames::Roi;
use smg::tracking::params::LkParams;
use smg::tracking::robust::{AnchoredTracker, ChainedGuess, FrameStats, RobustParams};
use smg::tracking::Point;
use support::frames::{load, points, real_clip, strict};

type Step = (Vec<Point>, Vec<bool>, FrameStats, bool);

fn selected(first: &Mat) -> Vec<Point> {
    smg::tracking::select::select_points(first, 512, 512, &Default::default())
        .expect("points")
        .points
}

fn run(frames: &[Mat], pts: &[Point], rp: &RobustParams) -> Vec<Step> {
    let mut t = AnchoredTracker::new(&frames[0], pts, &LkParams::default(), rp).unwrap();
    frames[1..]
        .iter()
        .map(|f| {
            let p = t.track(f).unwrap().to_vec();
            (p, t.ok().to_vec(), t.stats(), t.sent_back())
        })
        .collect()
}

fn same(a: &Step, b: &Step) -> bool {
    a.1 == b.1
        && a.0.len() == b.0.len()
        && a.0
            .iter()
            .zip(&b.0)
            .all(|(p, q)| p.x.to_bits() == q.x.to_bits() && p.y.to_bits() == q.y.to_bits())
}

/// Checks the probe of stride `k` against no probe: up to the first frame
/// whose positions differ, the same positions, status and figures except
/// on frames the probe sent back, which fell back without it too; that
/// first frame one it sent back that would have passed. Returns, over the
/// whole run with the probe, the frames it sent back, the frames after a
/// fallback it let through, and its fallback frames.
fn check_probe(frames: &[Mat], pts: &[Point], rp: &RobustParams, k: u32, what: &str) -> [usize; 3] {
    let base = run(frames, pts, rp);
    assert!(
        base.iter().all(|s| !s.3),
        "{what}: sent back without a probe"
    );
    let probed = RobustParams {
        fallback_probe: k,
        ..rp.clone()
    };
    let got = run(frames, pts, &probed);
    let m = pts.len().div_ceil(k as usize);
    let first = (0..base.len()).find(|&f| !same(&base[f], &got[f]));
    for f in 0..first.unwrap_or(base.len()) {
        let (b, g) = (base[f].2, got[f].2);
        if got[f].3 {
            // Only the probed points were solved, too few passed, and the
            // full solve fell back too.
            assert!(f > 0 && got[f - 1].2.fallback, "{what}: frame {}", f + 1);
            assert!(
                g.fallback && g.refound == 0 && g.anchored <= m && b.fallback,
                "{what}: frame {}: {g:?} against {b:?}",
                f + 1
            );
            assert!(b.anchored >= g.anchored, "{what}: {b:?}");
        } else {
            // Not probed, or let through: the same solves.
            assert_eq!(g, b, "{what}: frame {}", f + 1);
        }
    }
    if let Some(f) = first {
        assert!(
            got[f].3 && !base[f].2.fallback,
            "{what}: frame {} differs: {:?} against {:?}",
            f + 1,
            got[f].2,
            base[f].2
        );
    }
    let sent_back = got.iter().filter(|s| s.3).count();
    let let_through = (1..got.len())
        .filter(|&f| got[f - 1].2.fallback && !got[f].3)
        .count();
    let fallback = got.iter().filter(|s| s.2.fallback).count();
    eprintln!(
        "{what}: probe {k}: {sent_back} sent back, {let_through} let through after a fallback, \
         {fallback} fallback of {} frames (without it {}); positions first differ at {:?}",
        got.len(),
        base.iter().filter(|s| s.2.fallback).count(),
        first.map(|f| f + 1)
    );
    [sent_back, let_through, fallback]
}

#[test]
fn the_fallback_probe_changes_only_a_return_from_fallback_on_the_phantom() {
    let frames = load("synthetic:frames=90", None, 90);
    // With points near the edges, which fail the check.
    let pts = points(&frames[0]);
    let (mut sent, mut through) = (0, 0);
    for (fb_max_px, min_anchored_frac) in [(0.02, 0.6), (0.05, 0.3), (0.1, 0.9)] {
        let rp = RobustParams {
            fb_max_px,
            min_anchored_frac,
            ..strict()
        };
        for k in [3, 5] {
            let [s, t, _] = check_probe(&frames, &pts, &rp, k, &format!("phantom, fb {fb_max_px}"));
            sent += s;
            through += t;
        }
    }
    // The phantom's frames pass the probe (sending back is the real
    // recording's test).
    assert!(
        through > 0,
        "sent back {sent}, let through {through}: not exercised"
    );
}

#[test]
fn the_fallback_probe_sends_back_most_fallback_frames_of_the_real_recording() {
    let test = "the_fallback_probe_sends_back_most_fallback_frames_of_the_real_recording";
    let Some(frames) = real_clip(test, 400) else {
        return;
    };
    let pts = selected(&frames[0]);
    let base = run(&frames, &pts, &RobustParams::one_reference());
    let line: Vec<String> = base
        .iter()
        .map(|s| {
            format!(
                "{}{}{}",
                s.2.anchored,
                if s.2.refound > 0 {
                    format!("+{}", s.2.refound)
                } else {
                    String::new()
                },
                if s.2.fallback { "F" } else { "" }
            )
        })
        .collect();
    eprintln!(
        "recording, {} points, per frame anchored[+refound][F]: {}",
        pts.len(),
        line.join(" ")
    );
    for k in [3, 5] {
        let [sent, _, fallback] = check_probe(
            &frames,
            &pts,
            &RobustParams::one_reference(),
            k,
            "recording",
        );
        assert!(
            fallback > base.len() / 2,
            "{fallback} fallback frames of {}",
            base.len()
        );
        assert!(
            2 * sent > fallback,
            "probe {k}: {sent} of {fallback} fallback frames sent back"
        );
    }
}

/// The median over the points tracked by both of their distance, px.
fn median_distance(a: &Step, b: &Step) -> f64 {
    let mut d: Vec<f64> = (0..a.0.len())
        .filter(|&i| a.1[i] && b.1[i])
        .map(|i| (a.0[i] - b.0[i]).norm())
        .collect();
    if d.is_empty() {
        return f64::NAN;
    }
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

#[test]
fn the_predict_guess_tracks_the_real_recordings_as_the_lk_guess_does() {
    let test = "the_predict_guess_tracks_the_real_recordings_as_the_lk_guess_does";
    let Some(dir) = support::ultrasound_dir_or_skip(test) else {
        return;
    };
    for clip in [
        "drazan2019_mg_isometric_max_01_push_01.mp4",
        "drazan2019_mg_passive_ROM_01_push_01.mp4",
    ] {
        let path = dir.join(clip);
        if !path.exists() {
            support::skip(test, &format!("{} not found", path.display()));
            return;
        }
        let roi = Roi::parse("210,43,727,578").unwrap();
        let frames = load(&format!("video:{}", path.display()), Some(roi), 2000);
        let pts = selected(&frames[0]);
        let lk = run(&frames, &pts, &RobustParams::one_reference());
        let rp = RobustParams {
            chained: ChainedGuess::Predict,
            ..RobustParams::one_reference()
        };
        let pr = run(&frames, &pts, &rp);
        let d: Vec<f64> = lk
            .iter()
            .zip(&pr)
            .map(|(a, b)| median_distance(a, b))
            .collect();
        let worst = d
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max);
        let count = |s: &[Step], f: &dyn Fn(&Step) -> bool| s.iter().filter(|x| f(x)).count();
        let identical = lk.iter().zip(&pr).filter(|(a, b)| same(a, b)).count();
        let ok = |s: &[Step]| {
            s.iter()
                .map(|x| x.1.iter().filter(|o| **o).count())
                .min()
                .unwrap_or(0)
        };
        eprintln!(
            "{clip}: {} frames, {} points; lk {} fallback, fewest in use {}; predict {} fallback, \
             fewest in use {}; {identical} frames identical; median point distance last {:.3} px, \
             worst {worst:.3} px",
            lk.len(),
            pts.len(),
            count(&lk, &|s| s.2.fallback),
            ok(&lk),
            count(&pr, &|s| s.2.fallback),
            ok(&pr),
            d.last().copied().unwrap_or(f64::NAN),
        );
        assert_eq!(lk.len(), pr.len());
        assert!(ok(&pr) > 0, "{clip}: predict lost every point on a frame");
    }
}

/// `"predict"` is the default, but what a manifest without the field (or
/// without `robust`) ran is the `lk` guess, and it reads so: old sessions
/// replay as they were tracked. The probe off is not written.
#[test]
fn manifests_without_the_guess_read_the_lk_guess() {
    use smg::tracking::TrackingParams;
    let p = TrackingParams::default();
    assert_eq!(p.robust.chained, ChainedGuess::Predict);
    assert_eq!(p.robust.fallback_probe, 0);
    assert_eq!(p.robust.guess_levels, 0);
    let mut v = serde_json::to_value(&p).unwrap();
    assert_eq!(v["robust"]["chained"], "predict");
    assert!(v["robust"].get("fallback_probe").is_none(), "{v}");
    assert!(v["robust"].get("guess_levels").is_none(), "{v}");
    v["robust"].as_object_mut().unwrap().remove("chained");
    let old: TrackingParams = serde_json::from_value(v.clone()).unwrap();
    assert_eq!(old.robust.chained, ChainedGuess::Lk);
    v.as_object_mut().unwrap().remove("robust");
    let older: TrackingParams = serde_json::from_value(v).unwrap();
    assert_eq!(older.robust, RobustParams::before_predict());
    assert_eq!(older.robust.chained, ChainedGuess::Lk);
    // Nor issue 22's references, on by default since: the neutral frame
    // the only reference, as they ran.
    assert!(!older.robust.multi_reference);
    assert_eq!(older.robust.fb_per_px, 0.0);
    assert_eq!(older.robust.keyframes, None);
    let mut v = serde_json::to_value(&p).unwrap();
    for k in ["multi_reference", "fb_per_px", "keyframes"] {
        assert!(v["robust"].get(k).is_some(), "{k} written: {v}");
        v["robust"].as_object_mut().unwrap().remove(k);
    }
    let before_22: TrackingParams = serde_json::from_value(v).unwrap();
    assert_eq!(
        before_22.robust,
        RobustParams {
            chained: ChainedGuess::Predict,
            ..RobustParams::one_reference()
        }
    );
    let probe = RobustParams {
        fallback_probe: 3,
        ..RobustParams::one_reference()
    };
    let back: RobustParams = serde_json::from_value(serde_json::to_value(&probe).unwrap()).unwrap();
    assert_eq!(back, probe);
    let finest = RobustParams {
        guess_levels: 1,
        ..RobustParams::default()
    };
    let v = serde_json::to_value(&finest).unwrap();
    assert_eq!(v["guess_levels"], 1);
    let back: RobustParams = serde_json::from_value(v).unwrap();
    assert_eq!(back, finest);
}
