//! The live tracker of a session: points selected (§III-B) on the first
//! frame of each calibration attempt, tracked frame to frame with
//! Lucas–Kanade, and mapped to the cursor with the mapping the engine last
//! accepted (`Effect::UseMapping`).
//!
//! One frame in, one [`Sample`] out. It knows nothing about steps beyond
//! "select again now" and "points wanted now"; the runner says both. The
//! tracker configuration (`paper` or the default `anchored`) comes with the
//! tracking parameters; `quality` is the last frame's tracking quality
//! (points in use, lost and re-found, confidence, warning).
//!
//! Beside the cursor it keeps the placement's suitability readout
//! (`tracking::suitability::LiveReadout`, issue 20) over the same points:
//! started when points are selected (with their corner quality on that
//! frame), fed each frame's positions and status, and assessed on a
//! worker thread of its own so that the tracking thread only stores the
//! frame (what a calibration attempt logs is assessed here, once, when
//! asked). It reads the tracker's points and changes nothing the cursor
//! depends on.
//!
//! With `tracking.robust.multi_reference` (issue #22) it keeps the frame
//! each calibration pose was captured on (the runner says when:
//! [`LiveTracker::pose_captured`]) with the points there, and gives them to
//! the `anchored` tracker as further references when the calibration is
//! accepted ([`LiveTracker::use_pose_references`]).

use opencv::core::Mat;
use opencv::prelude::*;

use crate::session::engine::{Calibrated, Sample, TrackedPoint};
use crate::tracking::params::TrackingParams;
use crate::tracking::quality::{FrameFigures, QualityMonitor, QualityMonitorState, TrackQuality};
use crate::tracking::robust::{AnchoredSnapshot, AnchoredState, AnchoredTracker, StateError};
use crate::tracking::select::select_points;
use crate::tracking::suitability::{
    corner_quality, AssessWorker, LiveReadout, Readout, SuitabilityParams,
};
use crate::tracking::tracker::{CursorFilterState, CursorMaker, PointTracker};

/// Everything a live `anchored` tracker's next samples depend on besides
/// the parameters, the mapping and the frames: the point tracker's state
/// with its reference frame, and the cursor filter's state. What a
/// recording saves at a trial's start ([`LiveTracker::state`]) and a replay
/// starts from ([`LiveTracker::resume`]). Cheap to clone: the reference
/// frame is shared.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerState {
    pub tracker: AnchoredSnapshot,
    pub filter: CursorFilterState,
}

/// The saved state an `anchored` replay starts from.
#[derive(Clone, Copy)]
pub struct AnchoredResume<'a> {
    /// The reference frame the points were selected on.
    pub reference: &'a Mat,
    pub tracker: &'a AnchoredState,
    pub filter: &'a CursorFilterState,
    /// The further references' frames (`tracking.robust.multi_reference`),
    /// as many as `tracker.extra_references`.
    pub extra: &'a [Mat],
}

/// Tracking state between frames.
pub struct LiveTracker {
    params: TrackingParams,
    tracker: Option<PointTracker>,
    mapping: Option<Calibrated>,
    cursor: CursorMaker,
    monitor: QualityMonitor,
    quality: Option<TrackQuality>,
    /// Select points on the next frame.
    reselect: bool,
    /// The last selection failure, until a selection succeeds.
    select_error: Option<String>,
    /// Points lost before the tracker was rebuilt by [`LiveTracker::resume`]
    /// (a replay starting mid-session): they stay lost. Empty otherwise.
    lost_at_start: Vec<bool>,
    /// The placement's suitability readout over the current points, and
    /// the motions the participant makes now (1 or 2).
    suitability: Option<LiveReadout>,
    suitability_dof: u8,
    /// The thread the readout is assessed on (off this, the tracking,
    /// thread), started with the first readout.
    suitability_worker: Option<AssessWorker>,
    /// Select again by itself when fewer than half of the points are
    /// still tracked (the attach step: the probe is being moved).
    follow_probe: bool,
    /// `tracking.robust.multi_reference`: the last frame tracked while
    /// points were wanted (a pose may be captured on it), and the poses
    /// captured since the points were selected, each with its frame and
    /// the tracker's positions and status there: further references of
    /// the tracker once the calibration is accepted (issue #22).
    last_image: Option<Mat>,
    pose_frames: Vec<PoseFrame>,
}

/// A captured pose's frame, with the points where the tracker had them.
struct PoseFrame {
    pose: String,
    image: Mat,
    positions: Vec<crate::tracking::mapping::Point>,
    ok: Vec<bool>,
}

/// What one frame gave.
pub struct Tracked {
    pub sample: Sample,
    /// A selection failed on this frame (the message), to be logged once.
    pub select_failed: Option<String>,
    /// Points were (re)selected on this frame.
    pub selected: bool,
}

impl LiveTracker {
    pub fn new(params: TrackingParams) -> LiveTracker {
        LiveTracker {
            cursor: CursorMaker::new(&params),
            params,
            tracker: None,
            mapping: None,
            monitor: QualityMonitor::new(),
            quality: None,
            reselect: false,
            select_error: None,
            lost_at_start: Vec::new(),
            suitability: None,
            suitability_dof: 1,
            suitability_worker: None,
            follow_probe: false,
            last_image: None,
            pose_frames: Vec::new(),
        }
    }

    /// A tracker in the state a live one was in after `first`: tracking
    /// `points` (those not `tracked` stay lost) with `mapping`. What a
    /// replay starts a recorded trial from; with no points nothing is
    /// tracked. The `anchored` configuration needs its saved state
    /// (`anchored`, with `first` the last frame it tracked); `paper` needs
    /// only the points.
    pub fn resume(
        params: TrackingParams,
        first: &Mat,
        points: &[TrackedPoint],
        anchored: Option<AnchoredResume<'_>>,
        mapping: Option<Calibrated>,
    ) -> Result<LiveTracker, StateError> {
        let mut t = LiveTracker::new(params);
        if !points.is_empty() {
            let pos: Vec<crate::tracking::mapping::Point> = points
                .iter()
                .map(|p| crate::tracking::mapping::Point::new(p.x, p.y))
                .collect();
            match (t.params.config, anchored) {
                (crate::tracking::TrackerConfig::Paper, _) => {
                    t.tracker = Some(PointTracker::new(first, &pos, &t.params)?);
                    if points.iter().any(|p| !p.tracked) {
                        t.lost_at_start = points.iter().map(|p| !p.tracked).collect();
                    }
                }
                (crate::tracking::TrackerConfig::Anchored, Some(a)) => {
                    if a.tracker.positions.len() != points.len() {
                        return Err(StateError::Invalid {
                            field: "points".into(),
                            what: format!(
                                "{} points, but the anchored state has {}",
                                points.len(),
                                a.tracker.positions.len()
                            ),
                        });
                    }
                    t.tracker = Some(PointTracker::Anchored(
                        AnchoredTracker::from_snapshot_with(
                            a.tracker,
                            a.reference,
                            a.extra,
                            Some(first),
                            &t.params.lk,
                            &t.params.robust,
                        )
                        .map_err(|e| e.within("anchored.tracker."))?,
                    ));
                    t.cursor
                        .restore_filter(a.filter)
                        .map_err(|e| e.within("anchored.cursor_filter."))?;
                }
                (config, None) => {
                    return Err(StateError::Invalid {
                        field: "anchored".into(),
                        what: format!(
                            "missing: the tracker configuration `{config}` carries its reference \
                             frame, point status and filter state across the trial's start, and \
                             replay needs them"
                        ),
                    });
                }
            }
        }
        t.mapping = mapping;
        Ok(t)
    }

    /// The state to save at a recorded trial's start: `Some` when the
    /// `anchored` configuration is tracking points (the `paper` one's state
    /// is its points and the previous frame).
    pub fn state(&self) -> Option<TrackerState> {
        Some(TrackerState {
            tracker: self.tracker.as_ref()?.snapshot()?,
            filter: self.cursor.filter_state(),
        })
    }

    /// Per point: tracked now.
    fn ok_now<'a>(&self, t: &'a PointTracker) -> std::borrow::Cow<'a, [bool]> {
        if self.lost_at_start.is_empty() {
            std::borrow::Cow::Borrowed(t.ok())
        } else {
            std::borrow::Cow::Owned(
                t.ok()
                    .iter()
                    .zip(&self.lost_at_start)
                    .map(|(ok, lost)| *ok && !lost)
                    .collect(),
            )
        }
    }

    pub fn params(&self) -> &TrackingParams {
        &self.params
    }

    /// A calibration attempt starts: new points on the next frame, and the
    /// old mapping (which names the old points) is dropped.
    pub fn reselect(&mut self) {
        self.reselect = true;
        self.mapping = None;
        self.lost_at_start.clear();
        self.pose_frames.clear();
    }

    /// Pose `pose` was captured on the frame tracked last: with
    /// `tracking.robust.multi_reference` its frame and the points there
    /// are kept (a pose captured again replaces its frame), to become
    /// further references when the calibration is accepted.
    pub fn pose_captured(&mut self, pose: &str) -> opencv::Result<()> {
        let (Some(image), Some(t)) = (&self.last_image, &self.tracker) else {
            return Ok(());
        };
        let frame = PoseFrame {
            pose: pose.to_string(),
            image: image.try_clone()?,
            positions: t.positions().to_vec(),
            ok: self.ok_now(t).into_owned(),
        };
        self.pose_frames.retain(|p| p.pose != pose);
        self.pose_frames.push(frame);
        Ok(())
    }

    /// The calibration is accepted: the captured poses' frames become the
    /// tracker's further references (`tracking.robust.multi_reference`;
    /// nothing otherwise), and are not kept here any more.
    pub fn use_pose_references(&mut self) -> opencv::Result<()> {
        let frames = std::mem::take(&mut self.pose_frames);
        self.last_image = None;
        let Some(t) = &mut self.tracker else {
            return Ok(());
        };
        for p in &frames {
            t.add_reference(&p.image, &p.positions, &p.ok)?;
        }
        Ok(())
    }

    /// The next selection's readout is for `dof` motions (the current
    /// readout's too, from its next frame).
    pub fn set_suitability_dof(&mut self, dof: u8) {
        self.suitability_dof = dof.clamp(1, 2);
    }

    /// Whether points are selected again by themselves whenever fewer than
    /// half are still tracked (on while the probe is being attached).
    pub fn set_follow_probe(&mut self, on: bool) {
        self.follow_probe = on;
    }

    /// The placement's suitability readout, once enough frames are in.
    pub fn suitability(&self) -> Option<&Readout> {
        self.suitability.as_ref().and_then(LiveReadout::readout)
    }

    /// The readout over every frame since the selection, assessed now
    /// (what a calibration attempt logs).
    pub fn suitability_now(&self) -> Option<Readout> {
        self.suitability.as_ref().and_then(LiveReadout::readout_now)
    }

    pub fn set_mapping(&mut self, m: Calibrated) {
        self.mapping = Some(m);
        self.cursor.reset();
    }

    /// The source is gone: nothing is tracked any more.
    pub fn lose(&mut self) {
        self.tracker = None;
        self.mapping = None;
        self.lost_at_start.clear();
        self.quality = None;
        self.suitability = None;
        self.last_image = None;
        self.pose_frames.clear();
    }

    /// The last frame's tracking quality (`None` before points are tracked).
    pub fn quality(&self) -> Option<TrackQuality> {
        self.quality
    }

    /// The quality monitor's timers (a recording saves them at a trial's
    /// start).
    pub fn quality_state(&self) -> QualityMonitorState {
        self.monitor.state()
    }

    /// Sets the quality monitor's timers (a replay, from a recording).
    pub fn restore_quality(&mut self, s: &QualityMonitorState) {
        self.monitor = QualityMonitor::from_state(s);
    }

    pub fn has_mapping(&self) -> bool {
        self.mapping.is_some()
    }

    /// (tracked, selected) points now.
    pub fn point_counts(&self) -> (usize, usize) {
        self.tracker.as_ref().map_or((0, 0), |t| {
            (
                self.ok_now(t).iter().filter(|o| **o).count(),
                t.positions().len(),
            )
        })
    }

    /// Current point positions with their status.
    pub fn points(&self) -> Vec<TrackedPoint> {
        self.tracker.as_ref().map_or_else(Vec::new, |t| {
            t.positions()
                .iter()
                .zip(self.ok_now(t).iter())
                .map(|(p, ok)| TrackedPoint {
                    x: p.x,
                    y: p.y,
                    tracked: *ok,
                })
                .collect()
        })
    }

    /// Tracks `image` (8-bit grayscale, the working size) at session time
    /// `t_s`; `want_points` puts the point positions in the sample (a pose
    /// capture needs them).
    pub fn frame(
        &mut self,
        image: &Mat,
        t_s: f64,
        want_points: bool,
    ) -> Result<Tracked, opencv::Error> {
        let mut select_failed = None;
        let mut selected = false;
        if self.follow_probe && !self.reselect {
            let (ok, all) = self.point_counts();
            if all > 0 && 2 * ok < all {
                self.reselect = true;
            }
        }
        if self.reselect {
            let (w, h) = (image.cols(), image.rows());
            match select_points(image, w, h, &self.params.select) {
                Ok(sel) => {
                    self.tracker = Some(PointTracker::new(image, &sel.points, &self.params)?);
                    let readout = LiveReadout::new(
                        sel.points.clone(),
                        corner_quality(image, &sel.points)?,
                        self.suitability_dof,
                        SuitabilityParams::default(),
                    );
                    if self.suitability_worker.is_none() {
                        // Without a thread (none to be had), on this one.
                        self.suitability_worker = AssessWorker::spawn().ok();
                    }
                    self.suitability = Some(match &self.suitability_worker {
                        Some(w) => readout.with_worker(w),
                        None => readout,
                    });
                    self.monitor = QualityMonitor::new();
                    self.reselect = false;
                    self.select_error = None;
                    selected = true;
                }
                Err(e) => {
                    let msg = e.to_string();
                    if self.select_error.as_deref() != Some(msg.as_str()) {
                        select_failed = Some(msg.clone());
                    }
                    self.select_error = Some(msg);
                    self.tracker = None;
                    self.suitability = None;
                }
            }
        } else if let Some(t) = &mut self.tracker {
            t.track(image)?;
            if let Some(s) = &mut self.suitability {
                let ok = if self.lost_at_start.is_empty() {
                    std::borrow::Cow::Borrowed(t.ok())
                } else {
                    std::borrow::Cow::Owned(
                        t.ok()
                            .iter()
                            .zip(&self.lost_at_start)
                            .map(|(ok, lost)| *ok && !lost)
                            .collect(),
                    )
                };
                s.push(t.positions(), &ok);
            }
        }
        if want_points
            && self.params.robust.multi_reference
            && matches!(self.tracker, Some(PointTracker::Anchored(_)))
        {
            // Into the last one's buffer where it fits.
            match &mut self.last_image {
                Some(m) if m.size()? == image.size()? && m.typ() == image.typ() => {
                    image.copy_to(m)?
                }
                _ => self.last_image = Some(image.try_clone()?),
            }
        }
        let (mut cursor_y, mut cursor_x, mut points_ok) = (None, None, 0u32);
        let mut raw = None;
        self.cursor.spread = 0.0;
        if let Some(t) = &self.tracker {
            let ok = self.ok_now(t);
            points_ok = ok.iter().filter(|o| **o).count() as u32;
            match &self.mapping {
                Some(Calibrated::One(m)) => {
                    if let Some(s) = self.cursor.cursor1(m, t_s, t.positions(), &ok) {
                        cursor_y = Some(s.cursor_y);
                        points_ok = s.points_ok as u32;
                        raw = Some(s.raw_y);
                    } else {
                        points_ok = 0;
                    }
                }
                Some(Calibrated::Two(m)) => {
                    if let Some(s) = self.cursor.cursor2(m, t_s, t.positions(), &ok) {
                        cursor_y = Some(s.cursor_y);
                        cursor_x = Some(s.cursor_x);
                        points_ok = s.points_ok as u32;
                        let off = |v: f64| (v - v.clamp(0.0, 1.0)).abs();
                        raw = Some(if off(s.raw_x) > off(s.raw_y) {
                            s.raw_x
                        } else {
                            s.raw_y
                        });
                    } else {
                        points_ok = 0;
                    }
                }
                None => {}
            }
            self.quality = Some(self.monitor.update(&FrameFigures {
                t_s,
                points_total: t.positions().len(),
                points_used: points_ok as usize,
                stats: t.stats(),
                refound_total: t.refound_total(),
                raw,
                spread: self.cursor.spread,
            }));
        } else {
            self.quality = None;
        }
        let points = (want_points && self.tracker.is_some()).then(|| self.points());
        Ok(Tracked {
            sample: Sample {
                t_s,
                cursor_y,
                cursor_x,
                points_ok,
                points,
            },
            select_failed,
            selected,
        })
    }
}
