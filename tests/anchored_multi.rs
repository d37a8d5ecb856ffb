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
use smg::tracking::TrackingParams;

#[test]
fn every_pose_a_reference_cuts_the_fallback_on_the_contraction() {
    let Some(dir) = support::ultrasound_dir_or_skip(
        "every_pose_a_reference_cuts_the_fallback_on_the_contraction",
    ) else {
        return;
    };
    let one = run_isometric(&dir, &TrackingParams::default()).unwrap();
    let mut p = TrackingParams::default();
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
