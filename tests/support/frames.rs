//! Frames for the exactness tests: a source read into memory at the working
//! size, and the real recording in `../shared/data/ultrasound` (or
//! `SMG_ULTRASOUND_DATA`), which a test skips, saying so, where it is
//! absent; the points the anchored exactness tests track on them, and the
//! strict check that makes their points be re-found and fall back.

use opencv::core::Mat;
use smg::frames::{open_working, FrameSource, Roi, SourceEvent, SourceUri};
use smg::tracking::robust::RobustParams;
use smg::tracking::Point;

/// The points selected on `first` (512x512), plus four near the edges,
/// where the windows read borders.
pub fn points(first: &Mat) -> Vec<Point> {
    let mut pts = smg::tracking::select::select_points(first, 512, 512, &Default::default())
        .expect("points")
        .points;
    // Near the edges, where the windows read borders.
    pts.extend([
        Point::new(1.0, 1.0),
        Point::new(510.5, 3.25),
        Point::new(4.0, 509.0),
        Point::new(11.5, 200.0),
    ]);
    pts
}

/// A check strict enough that points fail it and are looked for again, and
/// on some frames too few pass.
pub fn strict() -> RobustParams {
    RobustParams {
        fb_max_px: 0.02,
        min_anchored_frac: 0.6,
        ..RobustParams::one_reference()
    }
}

/// Up to `limit` frames of `uri` (cropped to `roi`) at 512x512.
pub fn load(uri: &str, roi: Option<Roi>, limit: usize) -> Vec<Mat> {
    let mut src = open_working(&SourceUri::parse(uri).unwrap(), roi, 512, 512).unwrap();
    let mut v = vec![];
    while v.len() < limit {
        match src.next_event() {
            SourceEvent::Frame(f) => v.push(f.image),
            SourceEvent::End => break,
            SourceEvent::Fault(f) => panic!("{f}"),
        }
    }
    v
}

/// Up to `limit` frames of the isometric contraction clip in its muscle
/// ROI, or None (with a SKIPPED line naming `test`) where it is absent.
pub fn real_clip(test: &str, limit: usize) -> Option<Vec<Mat>> {
    let dir = crate::support::ultrasound_dir_or_skip(test)?;
    let clip = dir.join("drazan2019_mg_isometric_max_01_push_01.mp4");
    if !clip.exists() {
        crate::support::skip(test, &format!("{} not found", clip.display()));
        return None;
    }
    let roi = Roi::parse("210,43,727,578").unwrap();
    Some(load(&format!("video:{}", clip.display()), Some(roi), limit))
}
