//! Batch tracking of frames already in memory, on several threads, with the
//! same numbers as tracking frame by frame (tested). The paper's plain
//! tracker splits its points into groups, one per core, each tracked
//! through the whole batch on its own thread while another thread builds
//! each frame's pyramid once for all of them (`LkTracker::track_batch`);
//! the anchored tracker splits them into groups too, which meet between a
//! frame's solves (`AnchoredTracker::track_batch`); other trackers take a
//! pyramid thread and a tracking thread. For offline
//! tracking and replays; a live session tracks each frame as it arrives.

use std::sync::mpsc::sync_channel;

use opencv::core::Mat;

use opencv::core::Vector;

use super::lk::{build_pyramid_for, BatchFrame, LkTracker};
use super::mapping::Point;
use super::params::LkParams;
use super::robust::{AnchoredTracker, FrameStats};
use super::tracker::PointTracker;

/// A tracker that takes each frame as a pyramid from `build_pyramid_for`.
pub trait PyramidTracker {
    fn track_pyramid(&mut self, pyr: Vector<Mat>) -> opencv::Result<&[Point]>;
    fn ok(&self) -> &[bool];
    /// Called after each frame (the anchored tracker's figures are read
    /// here); nothing by default.
    fn after_frame(&mut self) {}
    /// The plain frame-to-frame tracker inside, if that is what it is:
    /// `track_frames` then tracks its points in groups on threads of their
    /// own (`LkTracker::track_batch`). None by default.
    fn plain_lk(&mut self) -> Option<&mut LkTracker> {
        None
    }
    /// The anchored tracker inside, if that is what it is: `track_frames`
    /// then tracks its points in groups on threads of their own where it
    /// can (`AnchoredTracker::track_batch`). None by default.
    fn anchored(&mut self) -> Option<&mut AnchoredTracker> {
        None
    }
    /// After each frame of a batch the anchored tracker tracked in groups,
    /// with that frame's figures and the points re-found so far (the
    /// tracker's own `stats` are the last frame's by then); `after_frame`
    /// by default.
    fn after_batch_frame(&mut self, _stats: FrameStats, _refound_total: u64) {
        self.after_frame();
    }
}

impl PyramidTracker for LkTracker {
    fn track_pyramid(&mut self, pyr: Vector<Mat>) -> opencv::Result<&[Point]> {
        LkTracker::track_pyramid(self, pyr)
    }
    fn ok(&self) -> &[bool] {
        LkTracker::ok(self)
    }
    fn plain_lk(&mut self) -> Option<&mut LkTracker> {
        Some(self)
    }
}

impl PyramidTracker for PointTracker {
    fn track_pyramid(&mut self, pyr: Vector<Mat>) -> opencv::Result<&[Point]> {
        PointTracker::track_pyramid(self, pyr)
    }
    fn ok(&self) -> &[bool] {
        PointTracker::ok(self)
    }
    fn plain_lk(&mut self) -> Option<&mut LkTracker> {
        match self {
            PointTracker::Paper(t) => Some(t),
            PointTracker::Anchored(_) => None,
        }
    }
    fn anchored(&mut self) -> Option<&mut AnchoredTracker> {
        match self {
            PointTracker::Paper(_) => None,
            PointTracker::Anchored(t) => Some(t),
        }
    }
}

/// Tracks `tracker`'s points through `frames` in order; returns, per frame,
/// the positions and the per-point status.
pub fn track_frames<T: PyramidTracker>(
    tracker: &mut T,
    frames: &[&Mat],
    params: &LkParams,
) -> opencv::Result<Vec<BatchFrame>> {
    if frames.is_empty() {
        return Ok(Vec::new());
    }
    // These threads keep the cores busy; OpenCV's own worker threads would
    // only compete.
    let threads = opencv::core::get_num_threads()?;
    opencv::core::set_num_threads(1)?;
    let result = if let Some(lk) = tracker.plain_lk() {
        let groups = std::thread::available_parallelism().map_or(1, |n| n.get());
        lk.track_batch(frames, groups).inspect(|out| {
            for _ in out {
                tracker.after_frame();
            }
        })
    } else if let Some(a) = tracker.anchored().filter(|a| a.has_groups_mode()) {
        let groups = std::thread::available_parallelism().map_or(1, |n| n.get());
        a.track_batch(frames, groups).map(|out| {
            out.into_iter()
                .map(|(frame, stats, refound_total)| {
                    tracker.after_batch_frame(stats, refound_total);
                    frame
                })
                .collect()
        })
    } else {
        track_frames_staged(tracker, frames, params)
    };
    opencv::core::set_num_threads(threads)?;
    result
}

/// One thread builds pyramids, the other tracks (OpenCV's own threads as
/// the caller set them): how `track_frames` tracks all but the plain
/// tracker.
pub fn track_frames_staged<T: PyramidTracker>(
    tracker: &mut T,
    frames: &[&Mat],
    params: &LkParams,
) -> opencv::Result<Vec<BatchFrame>> {
    let mut out = Vec::with_capacity(frames.len());
    std::thread::scope(|s| -> opencv::Result<()> {
        let (tx, rx) = sync_channel(2);
        s.spawn(move || {
            for f in frames {
                let pyr = build_pyramid_for(f, params);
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
    })?;
    Ok(out)
}
