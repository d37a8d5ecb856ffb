//! The default (`anchored`) tracker on the real isometric recording in
//! `../shared/data/ultrasound/` (neutral at frame 0, up on the contraction
//! plateau at frame 60, down = neutral, so the cursor is 1 at rest): after
//! the muscle relaxes the cursor comes back to within 0.1 of rest, and the
//! tracker's final point positions agree with tracking the last frame
//! directly from the first. The `paper` figures are printed beside it.
//! Skips (printing SKIPPED) where the folder is absent; SMG_ULTRASOUND_DATA
//! points elsewhere.

mod support;

use smg::tracking::accuracy::run_isometric;
use smg::tracking::{TrackerConfig, TrackingParams};

#[test]
fn default_returns_to_rest_after_the_contraction() {
    let Some(dir) =
        support::ultrasound_dir_or_skip("default_returns_to_rest_after_the_contraction")
    else {
        return;
    };
    let paper = run_isometric(&dir, &TrackingParams::for_config(TrackerConfig::Paper)).unwrap();
    let default = run_isometric(&dir, &TrackingParams::default()).unwrap();
    eprintln!("real isometric clip: paper {paper:?}");
    eprintln!("real isometric clip: default {default:?}");
    // It follows the contraction...
    assert!(default.rest > 0.95, "rest {}", default.rest);
    assert!(default.plateau < 0.15, "plateau {}", default.plateau);
    // ...and comes back to rest.
    assert!(
        (default.after - default.rest).abs() < 0.1,
        "after relaxation {} vs rest {}",
        default.after,
        default.rest
    );
    // Its points end where a direct first-to-last track puts them (the
    // paper's slid points do not).
    assert!(default.fb_px < 3.0, "default fb {} px", default.fb_px);
    assert!(
        default.fb_px < paper.fb_px,
        "{} vs paper {}",
        default.fb_px,
        paper.fb_px
    );
    assert!(default.min_points >= 4, "{} points", default.min_points);
}
