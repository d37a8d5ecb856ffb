//! The 2-DOF mappings on the real recordings in `../shared/data/ultrasound/`
//! (issue 19): each holds one motion (an isometric contraction, a passive
//! range of motion), so a second motion is looked for in its point
//! displacements (their SVD modes, `tracking::accuracy2d::real_second_motion`)
//! and both 2-DOF mappings are calibrated with the frame furthest along the
//! second mode as the right pose. Skips through `support::skip` where the
//! folder is absent.

mod support;

use smg::frames::{Roi, SourceUri};
use smg::tracking::accuracy::{ISOMETRIC_CLIP, ISOMETRIC_ROI};
use smg::tracking::accuracy2d::real_second_motion;
use smg::tracking::TrackingParams;

const PASSIVE_CLIP: &str = "drazan2019_mg_passive_ROM_01_push_01.mp4";

#[test]
fn the_real_clips_hold_one_motion_and_the_joint_mapping_says_so() {
    let Some(dir) = support::ultrasound_dir_or_skip(
        "the_real_clips_hold_one_motion_and_the_joint_mapping_says_so",
    ) else {
        return;
    };
    for clip in [ISOMETRIC_CLIP, PASSIVE_CLIP] {
        let path = dir.join(clip);
        let uri = SourceUri::parse(&format!("video:{}", path.display())).unwrap();
        let roi = Roi::parse(ISOMETRIC_ROI).unwrap();
        let r = real_second_motion(&uri, Some(roi), &TrackingParams::default()).unwrap();
        eprintln!("{clip}: {r:?}");
        // One motion: the second mode holds a few per mille of the
        // displacement energy (measured 0.4 % in both).
        assert!(r.second_share < 0.05, "{clip}: {r:?}");
        assert!(r.points >= 4, "{clip}: {r:?}");
        // The paper's mapping refuses the frame furthest along the second
        // mode as a right pose: no point moves orthogonally enough.
        let why = r.paper.as_ref().expect_err("paper refuses");
        assert!(why.contains("orthogonal"), "{clip}: {why}");
        // The joint mapping's conditioning says how close the two are
        // (measured 27° and 18°; the phantom's two motions are 67–86°
        // apart), refusing only under its 10°.
        match &r.joint {
            Ok(angle) => assert!(*angle < 45.0, "{clip}: {r:?}"),
            Err(e) => assert!(e.contains("cannot be told apart"), "{clip}: {e}"),
        }
    }
}
