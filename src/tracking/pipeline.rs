//! Batch tracking of frames already in memory, on several threads, with the
//! same numbers as tracking frame by frame (tested). The paper's plain
//! tracker splits its points into groups, one per core, each tracked
//! through the whole batch on its own thread while another thread builds
//! each frame's pyramid once for all of them (`LkTracker::track_batch`).
//! The anchored tracker is tracked frame by frame inside a pool of one
//! thread per core (`track_frames_split`): the next frame's pyramid and the
//! pieces of each of its solves (`AnchoredTracker::set_parallel`) go to
//! whichever thread is free. Other trackers take a pyramid thread and a
//! tracking thread (`track_frames_staged`). For offline tracking (`smg
//! track`, the accuracy benches); a live session, and `smg replay` after
//! it, track each frame as it arrives, on one thread.

use std::sync::mpsc::sync_channel;

use opencv::core::Mat;

use opencv::core::Vector;

use super::lk::{build_pyramid_for, build_pyramid_into, BatchFrame, LkTracker};
use super::mapping::Point;
use super::params::LkParams;
use super::robust::AnchoredTracker;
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
    /// then splits its solves between the cores (`track_frames_split`).
    /// None by default.
    fn anchored(&mut self) -> Option<&mut AnchoredTracker> {
        None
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
pub fn track_frames<T: PyramidTracker + Send>(
    tracker: &mut T,
    frames: &[&Mat],
    params: &LkParams,
) -> opencv::Result<Vec<BatchFrame>> {
    if frames.is_empty() {
        return Ok(Vec::new());
    }
    // OpenCV's own worker pool is left as it is here: changing it is
    // process-wide, and a change while another thread is inside one of
    // OpenCV's parallel loops crashes that thread (TBB's arena is torn
    // down under it: seen in tests/anchored_exact.rs). A batch command
    // that wants the cores for these threads calls `batch_owns_the_cores`
    // once at its start.
    let result = if let Some(lk) = tracker.plain_lk() {
        let groups = std::thread::available_parallelism().map_or(1, |n| n.get());
        lk.track_batch(frames, groups).inspect(|out| {
            for _ in out {
                tracker.after_frame();
            }
        })
    } else if let Some(pool) = tracker.anchored().and(batch_pool()) {
        track_frames_split(tracker, frames, params, pool)
    } else {
        track_frames_staged(tracker, frames, params)
    };
    result
}

/// The pool of the anchored tracker's batches (`track_frames_split`; one
/// thread per core): `None` on a machine of one core, or where its threads
/// cannot be started.
pub fn batch_pool() -> Option<&'static rayon::ThreadPool> {
    static POOL: std::sync::OnceLock<Option<rayon::ThreadPool>> = std::sync::OnceLock::new();
    POOL.get_or_init(|| {
        let n = std::thread::available_parallelism().map_or(1, |n| n.get());
        (n >= 2)
            .then(|| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .thread_name(|i| format!("smg-solve-{i}"))
                    .build()
                    .ok()
            })
            .flatten()
    })
    .as_ref()
}

/// For a process that only tracks in batches (`smg track`): OpenCV's own
/// worker threads set to one, so that they do not compete with the
/// batch's threads for the cores. Process-wide: call it at the start, while
/// no other thread uses OpenCV.
pub fn batch_owns_the_cores() -> opencv::Result<()> {
    opencv::core::set_num_threads(1)
}

/// The anchored tracker frame by frame inside `pool`: while this thread
/// tracks a frame, the next frame's pyramid is built by whichever of the
/// pool's threads takes it up first (this one, after the frame, if nobody
/// did), and each of the frame's solves is split between them the same
/// way (`AnchoredTracker::set_parallel`). On a machine of two cores both
/// stay busy with no third thread competing for them. The same numbers as
/// frame by frame, bit for bit (`tests/anchored_batch.rs`); a tracker other
/// than the anchored one is tracked the same way, its solves unsplit.
pub fn track_frames_split<T: PyramidTracker + Send>(
    tracker: &mut T,
    frames: &[&Mat],
    params: &LkParams,
    pool: &rayon::ThreadPool,
) -> opencv::Result<Vec<BatchFrame>> {
    let parallel = |t: &mut T, on: bool| {
        if let Some(a) = t.anchored() {
            a.set_parallel(on);
        }
    };
    // Each frame's pyramid goes into the buffers of one the tracker has
    // retired (the frame before the previous one), which nobody reads.
    let spare = |t: &mut T| {
        t.anchored()
            .map(|a| a.take_spare_pyramid())
            .unwrap_or_default()
    };
    parallel(tracker, true);
    let out = pool.install(|| {
        let mut out = Vec::with_capacity(frames.len());
        let mut next = match frames.first() {
            Some(f) => Some(build_pyramid_into(f, params, spare(tracker))?),
            None => None,
        };
        for i in 0..frames.len() {
            let pyr = next.take().expect("built for this frame");
            let buffers = spare(tracker);
            let (tracked, built) = rayon::join(
                || -> opencv::Result<BatchFrame> {
                    let p = tracker.track_pyramid(pyr)?.to_vec();
                    Ok((p, tracker.ok().to_vec()))
                },
                || {
                    frames
                        .get(i + 1)
                        .map(|f| build_pyramid_into(f, params, buffers))
                        .transpose()
                },
            );
            out.push(tracked?);
            tracker.after_frame();
            next = built?;
        }
        Ok(out)
    });
    parallel(tracker, false);
    out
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
