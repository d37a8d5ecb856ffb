//! `RobustParams::multi_reference` (issue #22) on the real isometric
//! recording in `../shared/data/ultrasound/` (neutral at frame 0, up on the
//! plateau at frame 60): with the up pose's frame a reference too, the
//! anchored tracker falls back on frame-to-frame positions on far fewer of
//! the contraction frames than with the neutral frame alone, and keeps the
//! rest, plateau and after-relaxation figures; with the forward–backward
//! tolerance widened with the displacement from the reference
//! (`RobustParams::fb_per_px`), fewer than 10 % of them fall back (issue
//! #22's goal). Skips (printing SKIPPED) where the folder is absent;
//! SMG_ULTRASOUND_DATA points elsewhere.

mod support;

use smg::tracking::accuracy::run_isometric;
use smg::tracking::robust::RobustParams;
use smg::tracking::TrackingParams;

/// The anchored tracker before issue 22: the neutral frame its only
/// reference, a fixed tolerance, no keyframes (`RobustParams::one_reference`).
fn one_reference() -> TrackingParams {
    TrackingParams {
        robust: RobustParams::one_reference(),
        ..TrackingParams::default()
    }
}

#[test]
fn every_pose_a_reference_cuts_the_fallback_on_the_contraction() {
    let Some(dir) = support::ultrasound_dir_or_skip(
        "every_pose_a_reference_cuts_the_fallback_on_the_contraction",
    ) else {
        return;
    };
    let one = run_isometric(&dir, &one_reference()).unwrap();
    let mut p = one_reference();
    p.robust.multi_reference = true;
    let multi = run_isometric(&dir, &p).unwrap();
    eprintln!("one reference: {one:?}");
    eprintln!("every pose a reference: {multi:?}");
    assert_eq!(one.contraction_frames, multi.contraction_frames);
    // One reference loses the plateau (the figure the issue names)...
    assert!(
        one.contraction_fallback * 2 > one.contraction_frames,
        "{one:?}"
    );
    // ...the plateau's own frame as a reference keeps most of it.
    assert!(
        multi.contraction_fallback * 3 < one.contraction_fallback,
        "{} vs {} of {}",
        multi.contraction_fallback,
        one.contraction_fallback,
        one.contraction_frames
    );
    // The accuracy figures are kept.
    assert!(multi.rest > 0.95, "{multi:?}");
    assert!(multi.plateau < 0.15, "{multi:?}");
    assert!((multi.after - multi.rest).abs() < 0.1, "{multi:?}");
    assert!(multi.fb_px < 3.0, "{multi:?}");

    // The tolerance widened by 0.05 px per px of displacement: the frames
    // between the poses, which match neither within 1 px, mostly pass.
    p.robust.fb_per_px = 0.05;
    let wide = run_isometric(&dir, &p).unwrap();
    eprintln!("and fb_per_px 0.05: {wide:?}");
    assert!(
        wide.contraction_fallback * 10 < wide.contraction_frames,
        "{wide:?}"
    );
    assert!(
        wide.contraction_fallback < multi.contraction_fallback,
        "{wide:?}"
    );
    assert!(wide.rest > 0.95, "{wide:?}");
    assert!(wide.plateau < 0.15, "{wide:?}");
    assert!((wide.after - wide.rest).abs() < 0.1, "{wide:?}");
    assert!(wide.fb_px < 3.0, "{wide:?}");
}

/// Issue #22's points in use: with the online keyframes
/// (`RobustParams::keyframes`, their defaults: the neutral frame tried
/// first, then the other poses, then the keyframes, a ring of 8, a
/// keyframe every 3 px) at least 12 of the 18 points are in
/// use on every frame, no contraction frame falls back, and the rest,
/// plateau and after-relaxation figures and the end points are kept. The
/// ablation around it is printed (fallback frames, fewest points in use,
/// rest / plateau / after, end points against the direct track).
#[test]
fn keyframes_keep_twelve_points_in_use_on_the_real_recording() {
    use smg::tracking::robust::KeyframeParams;
    let Some(dir) = support::ultrasound_dir_or_skip(
        "keyframes_keep_twelve_points_in_use_on_the_real_recording",
    ) else {
        return;
    };
    let base = || {
        let mut p = one_reference();
        p.robust.multi_reference = true;
        p.robust.fb_per_px = 0.05;
        p
    };
    let keys = |f: &dyn Fn(&mut KeyframeParams)| {
        let mut p = base();
        let mut k = KeyframeParams::default();
        f(&mut k);
        p.robust.keyframes = Some(k);
        p
    };
    let mut rows = vec![("multi-ref fb/px .05".to_string(), base())];
    rows.push(("+ keys (defaults)".into(), keys(&|_| {})));
    rows.push((
        "+ keys nearest first".into(),
        keys(&|k| {
            k.poses_first = false;
            k.neutral_first = false
        }),
    ));
    rows.push((
        "+ keys nearest pose first".into(),
        keys(&|k| k.neutral_first = false),
    ));
    rows.push(("+ keys ring 4".into(), keys(&|k| k.ring = 4)));
    rows.push(("+ keys 2 px".into(), keys(&|k| k.min_px = 2.0)));
    rows.push(("+ keys 5 px".into(), keys(&|k| k.min_px = 5.0)));
    let mut one = keys(&|_| {});
    one.robust.multi_reference = false;
    rows.push(("one ref fb/px .05 + keys".into(), one));
    let mut nofb = keys(&|_| {});
    nofb.robust.fb_per_px = 0.0;
    rows.push(("multi-ref + keys (fb/px 0)".into(), nofb));
    let mut got = Vec::new();
    for (name, p) in &rows {
        let f = run_isometric(&dir, p).unwrap();
        eprintln!(
            "{name:28} fallback {:3} of {} fewest {:2} (frame {:3}) rest {:.3} plateau {:.3} after {:.3} fb {:.1} px",
            f.contraction_fallback,
            f.contraction_frames,
            f.min_points,
            f.min_points_frame,
            f.rest,
            f.plateau,
            f.after,
            f.fb_px
        );
        got.push(f);
    }
    let (before, f) = (got[0], got[1]);
    // What the anchored default is since issue 22.
    assert_eq!(rows[1].1, TrackingParams::default(), "the default");
    assert!(before.min_points < 12, "{before:?}");
    assert!(f.min_points >= 12, "{f:?}");
    assert!(f.contraction_fallback * 10 < f.contraction_frames, "{f:?}");
    assert!(f.rest > 0.95, "{f:?}");
    assert!(f.plateau < 0.15, "{f:?}");
    assert!((f.after - f.rest).abs() < 0.1, "{f:?}");
    assert!(f.fb_px < 3.0, "{f:?}");
    // Nearest first, the keyframes' chain carries the end points away
    // from the direct track.
    assert!(got[2].fb_px > f.fb_px + 3.0, "{:?}", got[2]);
}
