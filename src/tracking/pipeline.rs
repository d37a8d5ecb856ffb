//! Batch tracking of frames already in memory on two threads: one builds
//! each frame's image pyramid while the other runs
//! Lucas–Kanade on the previous one. The same numbers as `LkTracker::track`
//! frame by frame, by construction (the same OpenCV calls on the same
//! inputs); only the work is overlapped. For offline tracking and replays;
//! a live session tracks each frame as it arrives.

use std::sync::mpsc::sync_channel;

use opencv::core::Mat;

use opencv::core::Vector;

use super::lk::{build_pyramid_for, build_pyramid_with_derivatives, LkTracker};
use super::mapping::Point;
use super::params::LkParams;
use super::tracker::PointTracker;

/// A tracker that takes each frame as a pyramid from `build_pyramid_for`.
pub trait PyramidTracker {
    fn track_pyramid(&mut self, pyr: Vector<Mat>) -> opencv::Result<&[Point]>;
    fn ok(&self) -> &[bool];
    /// Called after each frame (the anchored tracker's figures are read
    /// here); nothing by default.
    fn after_frame(&mut self) {}
    /// The pyramids it takes carry derivative images
    /// (`build_pyramid_with_derivatives`); images only by default.
    fn wants_derivatives(&self) -> bool {
        false
    }
    /// Tracks its points in `n` groups on as many threads from now on, with
    /// the same results; returns the number it used before. Ignored (1) by
    /// default.
    fn set_threads(&mut self, _n: usize) -> opencv::Result<usize> {
        Ok(1)
    }
}

impl PyramidTracker for LkTracker {
    fn track_pyramid(&mut self, pyr: Vector<Mat>) -> opencv::Result<&[Point]> {
        LkTracker::track_pyramid(self, pyr)
    }
    fn ok(&self) -> &[bool] {
        LkTracker::ok(self)
    }
    fn set_threads(&mut self, n: usize) -> opencv::Result<usize> {
        let before = self.groups();
        self.set_groups(n)?;
        Ok(before)
    }
}

impl PyramidTracker for PointTracker {
    fn track_pyramid(&mut self, pyr: Vector<Mat>) -> opencv::Result<&[Point]> {
        PointTracker::track_pyramid(self, pyr)
    }
    fn ok(&self) -> &[bool] {
        PointTracker::ok(self)
    }
    fn wants_derivatives(&self) -> bool {
        matches!(self, PointTracker::Anchored(_))
    }
    fn set_threads(&mut self, n: usize) -> opencv::Result<usize> {
        match self {
            PointTracker::Paper(t) => PyramidTracker::set_threads(t, n),
            PointTracker::Anchored(_) => Ok(1),
        }
    }
}

/// Tracks `tracker`'s points through `frames` in order; returns, per frame,
/// the positions and the per-point status.
pub fn track_frames<T: PyramidTracker>(
    tracker: &mut T,
    frames: &[&Mat],
    params: &LkParams,
) -> opencv::Result<Vec<(Vec<Point>, Vec<bool>)>> {
    let mut out = Vec::with_capacity(frames.len());
    if frames.is_empty() {
        return Ok(out);
    }
    // One thread builds pyramids, the other tracks: each stage keeps one
    // core busy, and OpenCV's own worker threads would only compete. (The
    // points could also be tracked in groups on more threads,
    // `set_threads`; on two cores the hand-offs cost more than they give.)
    let threads = opencv::core::get_num_threads()?;
    opencv::core::set_num_threads(1)?;
    let groups_before = match tracker.set_threads(1) {
        Ok(n) => n,
        Err(e) => {
            opencv::core::set_num_threads(threads)?;
            return Err(e);
        }
    };
    let derivs = tracker.wants_derivatives();
    let result = std::thread::scope(|s| -> opencv::Result<()> {
        let (tx, rx) = sync_channel(2);
        s.spawn(move || {
            for f in frames {
                let pyr = if derivs {
                    build_pyramid_with_derivatives(f, params)
                } else {
                    build_pyramid_for(f, params)
                };
                let failed = pyr.is_err();
                if tx.send(pyr).is_err() || failed {
                    break;
                }
            }
        });
        for _ in frames {
            let pyr = rx.recv().map_err(|_| {
                opencv::Error::new(opencv::core::StsError, "pyramid thread ended early")
            })??;
            let p = tracker.track_pyramid(pyr)?.to_vec();
            out.push((p, tracker.ok().to_vec()));
            tracker.after_frame();
        }
        Ok(())
    });
    opencv::core::set_num_threads(threads)?;
    tracker.set_threads(groups_before)?;
    result.map(|_| out)
}
