//! The anchored tracker's saved state (`AnchoredTracker::snapshot`, what a
//! recording keeps at a trial's start) puts back a tracker that continues
//! exactly as the original: on the phantom and on a real recording (skipped,
//! saying so, where `../shared/data/ultrasound` is absent), the state taken
//! at several frames goes through JSON, the reference frame through its
//! pixels, and the rebuilt tracker then gives the original's positions,
//! status and figures bit for bit on every later frame. Strict parameters
//! make points fail the check, be re-found and fall back, so those paths
//! are covered too. A state that does not fit is refused naming the field.
//! With further references (`RobustParams::multi_reference`, issue #22)
//! the state lists their points and the rebuilt tracker, given their
//! frames, continues exactly too; without their frames it is refused.

mod support;

use opencv::core::Mat;
use smg::tracking::params::LkParams;
use smg::tracking::robust::{
    AnchoredState, AnchoredTracker, ChainedGuess, FrameStats, RobustParams, StateError,
};
use smg::tracking::tracker::{CursorFilterState, CursorMaker};
use smg::tracking::TrackingParams;
use support::frames::load;

/// One frame's output, exactly.
#[derive(Debug, PartialEq)]
struct Out {
    positions: Vec<(u64, u64)>,
    ok: Vec<bool>,
    stats: FrameStats,
    refound_total: u64,
}

fn out(t: &AnchoredTracker) -> Out {
    Out {
        positions: t
            .positions()
            .iter()
            .map(|p| (p.x.to_bits(), p.y.to_bits()))
            .collect(),
        ok: t.ok().to_vec(),
        stats: t.stats(),
        refound_total: t.refound_total(),
    }
}

/// The tracker rebuilt from `state` (saved after frame `k`, with its
/// reference frame and further references' frames) gives `outs[k]` and then,
/// frame by frame, every later output of the tracker it was saved from.
#[allow(clippy::too_many_arguments)]
fn assert_continues(
    frames: &[Mat],
    outs: &[Out],
    k: usize,
    state: &AnchoredState,
    reference: &Mat,
    extra: &[Mat],
    lk: &LkParams,
    rp: &RobustParams,
) {
    let mut r = AnchoredTracker::from_snapshot_with(
        state,
        reference,
        extra,
        (k > 0).then(|| &frames[k]),
        lk,
        rp,
    )
    .unwrap();
    assert_eq!(out(&r), outs[k], "restored at frame {k}");
    for j in k + 1..frames.len() {
        r.track(&frames[j]).unwrap();
        assert_eq!(out(&r), outs[j], "restored at frame {k}, frame {j}");
    }
}

/// What the paths of the tracker did over the whole run.
#[derive(Debug, Default)]
struct Seen {
    rejected: usize,
    refound: u64,
    fallback: usize,
}

/// Tracks `frames` from frame 0, saving the state after frames `at`; each
/// state (through JSON) rebuilds a tracker that must continue identically.
/// Returns what the run went through.
fn roundtrip(frames: &[Mat], rp: &RobustParams, at: &[usize]) -> Seen {
    let sel = smg::tracking::select::select_points(&frames[0], 512, 512, &Default::default())
        .expect("points");
    let lk = LkParams::default();
    let mut t = AnchoredTracker::new(&frames[0], &sel.points, &lk, rp).unwrap();
    let mut outs = vec![out(&t)];
    let mut saved = Vec::new();
    let mut seen = Seen::default();
    for (k, f) in frames.iter().enumerate() {
        if k > 0 {
            t.track(f).unwrap();
            outs.push(out(&t));
            seen.rejected += t.ok().iter().filter(|o| !**o).count();
            seen.fallback += usize::from(t.stats().fallback);
        }
        if at.contains(&k) {
            let s = t.snapshot();
            let json = serde_json::to_string(&s.state).unwrap();
            let back: AnchoredState = serde_json::from_str(&json).unwrap();
            assert_eq!(back, s.state, "frame {k}: the state through JSON");
            assert_eq!(s.state.previous_is_reference, k == 0);
            let extra: Vec<Mat> = s.extra.iter().map(|g| g.to_mat().unwrap()).collect();
            saved.push((k, back, s.reference.to_mat().unwrap(), extra));
        }
    }
    seen.refound = t.refound_total();
    for (k, state, reference, extra) in saved {
        // With the default's keyframes, the frames of those held then.
        assert_continues(frames, &outs, k, &state, &reference, &extra, &lk, rp);
    }
    seen
}

/// Default parameters (keyframes made and restored), and, on the one
/// reference, stricter ones under which points fail the check, are
/// re-found, and the tracker falls back: every path is covered.
fn all_paths(frames: &[Mat], at: &[usize]) {
    let s = roundtrip(frames, &RobustParams::default(), at);
    eprintln!("the default: {s:?}");
    let mut total = Seen::default();
    for (fb, min, frac) in [(1.0, 4, 0.3), (0.02, 4, 0.9), (0.02, 1, 0.0), (1.0, 1, 0.0)] {
        let rp = RobustParams {
            fb_max_px: fb,
            min_anchored: min,
            min_anchored_frac: frac,
            ..RobustParams::one_reference()
        };
        let s = roundtrip(frames, &rp, at);
        eprintln!("fb_max_px {fb}, min_anchored {min}, min_anchored_frac {frac}: {s:?}");
        total.rejected += s.rejected;
        total.refound += s.refound;
        total.fallback += s.fallback;
    }
    assert!(
        total.rejected > 0,
        "no point ever failed the check: {total:?}"
    );
    assert!(total.refound > 0, "no point was re-found: {total:?}");
    assert!(total.fallback > 0, "never fell back: {total:?}");
}

#[test]
fn a_restored_anchored_tracker_continues_exactly_on_the_phantom() {
    let frames = load("synthetic:frames=160", None, 160);
    all_paths(&frames, &[0, 1, 37, 120]);
}

/// `ChainedGuess::Predict` carries each point's last motion on: the state
/// holds it, and without it the restored tracker would guess otherwise.
#[test]
fn a_restored_predicting_tracker_continues_exactly() {
    let frames = load("synthetic:frames=100", None, 100);
    for (fb, frac) in [(1.0, 0.3), (0.02, 0.9)] {
        let rp = RobustParams {
            chained: ChainedGuess::Predict,
            fb_max_px: fb,
            min_anchored_frac: frac,
            ..RobustParams::default()
        };
        roundtrip(&frames, &rp, &[0, 1, 41]);
    }
    let sel = smg::tracking::select::select_points(&frames[0], 512, 512, &Default::default())
        .expect("points");
    let rp = RobustParams {
        chained: ChainedGuess::Predict,
        ..RobustParams::default()
    };
    let mut t = AnchoredTracker::new(&frames[0], &sel.points, &LkParams::default(), &rp).unwrap();
    t.track(&frames[1]).unwrap();
    t.track(&frames[2]).unwrap();
    let mut state = t.snapshot().state;
    let motion = state.motion.as_ref().expect("the motion is saved");
    assert!(
        motion.iter().any(|m| m[0].0 != 0.0 || m[1].0 != 0.0),
        "no point moved: the test would not tell"
    );
    state.motion.as_mut().unwrap().pop();
    let err = AnchoredTracker::from_snapshot(
        &state,
        &frames[0],
        Some(&frames[2]),
        &LkParams::default(),
        &rp,
    )
    .err()
    .expect("a short motion list is refused");
    assert!(err.to_string().contains("field `motion`"), "{err}");
}

/// Further references (the phantom's frames furthest up and down, as a
/// calibration's poses, with the points where the tracker had them): the
/// saved state lists their points, and with their frames the rebuilt
/// tracker continues exactly; without them, or with one too few, the
/// state is refused naming `extra_references`.
#[test]
fn a_restored_multi_reference_tracker_continues_exactly() {
    let frames = load("synthetic:frames=120,amp=30", None, 120);
    let sel = smg::tracking::select::select_points(&frames[0], 512, 512, &Default::default())
        .expect("points");
    let lk = LkParams::default();
    let rp = RobustParams {
        multi_reference: true,
        fb_per_px: 0.05,
        keyframes: None,
        ..RobustParams::default()
    };
    // A first pass finds the frames furthest up and down.
    let mut pass = AnchoredTracker::new(&frames[0], &sel.points, &lk, &rp).unwrap();
    let mut seen = Vec::new();
    for f in &frames[1..] {
        pass.track(f).unwrap();
        let dy: f64 = pass
            .positions()
            .iter()
            .zip(&sel.points)
            .map(|(p, q)| p.y - q.y)
            .sum::<f64>()
            / sel.points.len() as f64;
        seen.push((dy, pass.positions().to_vec(), pass.ok().to_vec()));
    }
    let hi = (0..seen.len())
        .max_by(|&a, &b| seen[a].0.total_cmp(&seen[b].0))
        .unwrap();
    let lo = (0..seen.len())
        .min_by(|&a, &b| seen[a].0.total_cmp(&seen[b].0))
        .unwrap();
    eprintln!(
        "up {} px at {hi}, down {} px at {lo}",
        seen[hi].0, seen[lo].0
    );
    assert!(seen[hi].0 - seen[lo].0 > 10.0, "the phantom hardly moved");
    let mut t = AnchoredTracker::new(&frames[0], &sel.points, &lk, &rp).unwrap();
    let extra: Vec<Mat> = [hi, lo].iter().map(|&k| frames[k + 1].clone()).collect();
    for (&k, f) in [hi, lo].iter().zip(&extra) {
        t.add_reference(f, &seen[k].1, &seen[k].2).unwrap();
    }
    let mut outs = vec![out(&t)];
    let mut saved = Vec::new();
    for (k, f) in frames.iter().enumerate().skip(1) {
        t.track(f).unwrap();
        outs.push(out(&t));
        if [1, 50, 90].contains(&k) {
            let s = t.snapshot();
            assert_eq!(s.extra.len(), 2);
            assert_eq!(s.state.extra_references.len(), 2);
            let back: AnchoredState =
                serde_json::from_str(&serde_json::to_string(&s.state).unwrap()).unwrap();
            assert_eq!(back, s.state, "frame {k}: the state through JSON");
            let frames_back: Vec<Mat> = s.extra.iter().map(|g| g.to_mat().unwrap()).collect();
            saved.push((k, back, frames_back));
        }
    }
    for (k, state, extra_back) in &saved {
        assert_continues(&frames, &outs, *k, state, &frames[0], extra_back, &lk, &rp);
    }
    // The references matter: restored without them, the tracker differs.
    let (k, state, extra_back) = &saved[1];
    let mut bare = state.clone();
    bare.extra_references.clear();
    let mut r =
        AnchoredTracker::from_snapshot(&bare, &frames[0], Some(&frames[*k]), &lk, &rp).unwrap();
    let differs = (k + 1..frames.len()).any(|j| {
        r.track(&frames[j]).unwrap();
        out(&r) != outs[j]
    });
    assert!(differs, "the further references were never used");
    for given in [&extra_back[..0], &extra_back[..1]] {
        let err = AnchoredTracker::from_snapshot_with(
            state,
            &frames[0],
            given,
            Some(&frames[*k]),
            &lk,
            &rp,
        )
        .err()
        .expect("references without their frames are refused");
        assert!(
            err.to_string().contains("field `extra_references`"),
            "{err}"
        );
    }
}

#[test]
fn a_restored_anchored_tracker_continues_exactly_on_a_real_recording() {
    let Some(frames) = support::frames::real_clip(
        "a_restored_anchored_tracker_continues_exactly_on_a_real_recording",
        120,
    ) else {
        return;
    };
    assert!(frames.len() >= 100);
    all_paths(&frames, &[0, 45, 90]);
}

#[test]
fn the_cursor_filter_state_puts_the_filter_back_exactly() {
    // The filters' state through JSON: a rebuilt cursor maker continues the
    // original's outputs bit for bit (t_s in session time, as live).
    use smg::tracking::mapping::{Mapping1, MappingParams, Point};
    let params = TrackingParams::default();
    let neutral: Vec<Point> = (0..8).map(|i| Point::new(40.0 * i as f64, 100.0)).collect();
    let up: Vec<Point> = neutral
        .iter()
        .map(|p| Point::new(p.x, p.y - 20.0))
        .collect();
    let down: Vec<Point> = neutral
        .iter()
        .map(|p| Point::new(p.x, p.y + 20.0))
        .collect();
    let valid = vec![true; 8];
    let m = Mapping1::calibrate(&neutral, &up, &down, &valid, &MappingParams::default()).unwrap();
    let at = |k: usize| -> Vec<Point> {
        let dy = 15.0 * (k as f64 * 0.21).sin() + 0.3 * ((k * 7919) % 13) as f64;
        neutral.iter().map(|p| Point::new(p.x, p.y - dy)).collect()
    };
    let t = |k: usize| 1234.5678 + k as f64 / 29.97;
    let mut a = CursorMaker::new(&params);
    let mut outs = Vec::new();
    let mut saved = None;
    for k in 0..90 {
        if k == 40 {
            let s = a.filter_state();
            assert!(s.y.is_some() && s.x.is_none(), "{s:?}");
            saved = Some(serde_json::to_string(&s).unwrap());
        }
        outs.push(a.cursor1(&m, t(k), &at(k), &valid).unwrap().raw_y.to_bits());
    }
    let s: CursorFilterState = serde_json::from_str(&saved.unwrap()).unwrap();
    let mut b = CursorMaker::new(&params);
    b.restore_filter(&s).unwrap();
    for (k, want) in outs.iter().enumerate().skip(40) {
        let got = b.cursor1(&m, t(k), &at(k), &valid).unwrap().raw_y.to_bits();
        assert_eq!(got, *want, "frame {k}");
    }
    // Without the state the filter starts afresh and the output differs.
    let mut c = CursorMaker::new(&params);
    assert_ne!(
        c.cursor1(&m, t(40), &at(40), &valid)
            .unwrap()
            .raw_y
            .to_bits(),
        outs[40]
    );
    // A filter state where the parameters have none is refused by name.
    let mut p = params.clone();
    p.robust.filter = None;
    let e = CursorMaker::new(&p).restore_filter(&s).unwrap_err();
    assert!(e.to_string().contains("field `y`"), "{e}");
}

#[test]
fn a_state_that_does_not_fit_is_refused_naming_the_field() {
    let frames = load("synthetic:frames=3", None, 3);
    let sel = smg::tracking::select::select_points(&frames[0], 512, 512, &Default::default())
        .expect("points");
    let (lk, rp) = (LkParams::default(), RobustParams::default());
    let mut t = AnchoredTracker::new(&frames[0], &sel.points, &lk, &rp).unwrap();
    t.track(&frames[1]).unwrap();
    let s = t.snapshot();
    let reference = s.reference.to_mat().unwrap();
    let err = |st: &AnchoredState, prev: Option<&Mat>| -> String {
        match AnchoredTracker::from_snapshot(st, &reference, prev, &lk, &rp) {
            Err(e @ StateError::Invalid { .. }) => e.to_string(),
            Err(e) => panic!("not a field error: {e}"),
            Ok(_) => panic!("accepted"),
        }
    };
    let mut st = s.state.clone();
    st.ok.pop();
    assert!(err(&st, Some(&frames[1])).contains("field `ok`"));
    let mut st = s.state.clone();
    st.positions.push(st.positions[0]);
    assert!(err(&st, Some(&frames[1])).contains("field `positions`"));
    let mut st = s.state.clone();
    st.stats.anchored = st.reference_points.len() + 1;
    assert!(err(&st, Some(&frames[1])).contains("field `stats`"));
    assert!(err(&s.state, None).contains("field `previous_is_reference`"));
    // Missing and mistyped fields in the JSON name the field too.
    let mut v = serde_json::to_value(&s.state).unwrap();
    v.as_object_mut().unwrap().remove("refound_total");
    let e = serde_json::from_value::<AnchoredState>(v).unwrap_err();
    assert!(
        e.to_string().contains("missing field `refound_total`"),
        "{e}"
    );
    let mut v = serde_json::to_value(&s.state).unwrap();
    v["positions"][0][0] = serde_json::json!(1.5);
    assert!(serde_json::from_value::<AnchoredState>(v).is_err());
}

/// Online keyframes (`RobustParams::keyframes`, issue #22): the keyframes
/// held when the state is taken are in it as further references (their
/// frames in the snapshot, `keyframes` counting them), so the rebuilt
/// tracker holds the same ones, makes the same later ones from the same
/// frames, and continues exactly; restored without them it differs.
#[test]
fn a_restored_keyframe_tracker_continues_exactly() {
    use smg::tracking::robust::KeyframeParams;
    let frames = load("synthetic:frames=120,amp=30", None, 120);
    let sel = smg::tracking::select::select_points(&frames[0], 512, 512, &Default::default())
        .expect("points");
    let lk = LkParams::default();
    let rp = RobustParams {
        fb_per_px: 0.05,
        // Nearest first: on this clean phantom every point passes from the
        // neutral frame, which poses-first would always try first.
        keyframes: Some(KeyframeParams {
            ring: 2,
            poses_first: false,
            neutral_first: false,
            ..KeyframeParams::default()
        }),
        ..RobustParams::default()
    };
    let mut t = AnchoredTracker::new(&frames[0], &sel.points, &lk, &rp).unwrap();
    let mut outs = vec![out(&t)];
    let mut saved = Vec::new();
    let mut most = 0;
    for (k, f) in frames.iter().enumerate().skip(1) {
        t.track(f).unwrap();
        most = most.max(t.keyframes());
        outs.push(out(&t));
        if [1, 40, 70, 100].contains(&k) {
            let s = t.snapshot();
            assert_eq!(s.extra.len(), t.keyframes(), "frame {k}");
            assert_eq!(s.state.keyframes, t.keyframes(), "frame {k}");
            let back: AnchoredState =
                serde_json::from_str(&serde_json::to_string(&s.state).unwrap()).unwrap();
            assert_eq!(back, s.state, "frame {k}: the state through JSON");
            let frames_back: Vec<Mat> = s.extra.iter().map(|g| g.to_mat().unwrap()).collect();
            saved.push((k, back, frames_back));
        }
    }
    // The ring is bounded, and was used.
    assert_eq!(most, 2, "keyframes held at most");
    assert!(saved.iter().any(|s| s.1.keyframes > 0));
    for (k, state, extra_back) in &saved {
        assert_continues(&frames, &outs, *k, state, &frames[0], extra_back, &lk, &rp);
    }
    // Restored without its keyframes, the tracker differs.
    let (k, state, extra_back) = saved.iter().find(|s| s.1.keyframes > 0).unwrap();
    let mut bare = state.clone();
    bare.extra_references.clear();
    bare.keyframes = 0;
    let mut r =
        AnchoredTracker::from_snapshot(&bare, &frames[0], Some(&frames[*k]), &lk, &rp).unwrap();
    let differs = (k + 1..frames.len()).any(|j| {
        r.track(&frames[j]).unwrap();
        out(&r) != outs[j]
    });
    assert!(differs, "the keyframes changed nothing");
    // A count of keyframes past the references held is refused by name.
    let mut wrong = state.clone();
    wrong.keyframes = wrong.extra_references.len() + 1;
    let err = AnchoredTracker::from_snapshot_with(
        &wrong,
        &frames[0],
        extra_back,
        Some(&frames[*k]),
        &lk,
        &rp,
    )
    .err()
    .expect("refused");
    assert!(err.to_string().contains("keyframes"), "{err}");
}
