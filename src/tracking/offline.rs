//! Offline tracking of a whole source (`smg track`): points are selected on
//! the first frame and tracked through every frame; the calibration poses
//! are the tracked positions at the frame indices given; then every frame's
//! cursor is computed with eq. (1) (1-DOF) or its 2-DOF form.
//!
//! Two passes because the calibration frames may come after frames whose
//! cursor is wanted; positions are kept per frame (30 points x a few
//! thousand frames is small). Only selection and tracking are timed:
//! decoding and preprocessing are not, so `fps` is the tracker's own rate.

use std::time::{Duration, Instant};

use opencv::prelude::*;

use super::mapping::{CalibrationError, Mapping1, Mapping2, Point};
use super::params::TrackingParams;
use super::pipeline::{track_frames, PyramidTracker};
use super::quality::{FrameFigures, QualityMonitor, TrackQuality};
use super::robust::FrameStats;
use super::select::{select_points, SelectError, Selection};
use super::tracker::{CursorMaker, PointTracker};
use crate::frames::{Fault, FaultKind, FrameSource, SourceEvent};

/// Frames decoded ahead of tracking (about 64 MiB at 512x512).
const CHUNK: usize = 256;

/// The frames at which the calibration poses are held.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CalibrationFrames {
    pub neutral: u64,
    pub up: u64,
    pub second: SecondPose,
}

/// 1-DOF takes a down pose, 2-DOF a right pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SecondPose {
    Down(u64),
    Right(u64),
}

/// One output row: a frame's cursor (`None` where no point is usable).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub frame: u64,
    pub t_s: f64,
    pub cursor_y: Option<f64>,
    /// 2-DOF only.
    pub cursor_x: Option<f64>,
    pub points_ok: usize,
}

#[derive(Debug)]
pub struct TrackOutput {
    pub rows: Vec<Row>,
    pub selection: Selection,
    /// Time spent selecting and tracking (decode excluded).
    pub tracking_time: Duration,
    /// Frames the source could not deliver (skipped, counted).
    pub bad_frames: Vec<(u64, String)>,
    /// Points with a calibration, out of those selected.
    pub calibrated_points: usize,
    /// Mean neutral-to-up distance of the calibrated points, px.
    pub mean_span_px: f64,
    pub dof: u8,
    /// Per frame, per point: positions (kept for tests and replays).
    pub positions: Vec<Vec<Point>>,
    pub ok: Vec<Vec<bool>>,
    /// Per frame: the quality figures the investigator would see.
    pub quality: Vec<TrackQuality>,
    /// Per frame: the uncapped cursor (`raw_y`), where there is one.
    pub raw_y: Vec<Option<f64>>,
    /// Per frame: the anchored tracker's figures (`None` for `paper`).
    pub stats: Vec<Option<FrameStats>>,
}

/// Records the anchored tracker's figures frame by frame.
struct Recorder<'a> {
    t: &'a mut PointTracker,
    stats: &'a mut Vec<(Option<FrameStats>, u64)>,
}

impl PyramidTracker for Recorder<'_> {
    fn track_pyramid(
        &mut self,
        pyr: opencv::core::Vector<opencv::core::Mat>,
    ) -> opencv::Result<&[Point]> {
        self.t.track_pyramid(pyr)
    }
    fn ok(&self) -> &[bool] {
        self.t.ok()
    }
    fn after_frame(&mut self) {
        self.stats.push((self.t.stats(), self.t.refound_total()));
    }
    fn plain_lk(&mut self) -> Option<&mut crate::tracking::lk::LkTracker> {
        self.t.plain_lk()
    }
    fn anchored(&mut self) -> Option<&mut crate::tracking::robust::AnchoredTracker> {
        self.t.anchored()
    }
}

impl TrackOutput {
    pub fn frames(&self) -> usize {
        self.rows.len()
    }
    pub fn fps(&self) -> f64 {
        self.rows.len() as f64 / self.tracking_time.as_secs_f64().max(1e-9)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    #[error("source: {0}")]
    Source(Fault),
    #[error("the source delivered no frames")]
    Empty,
    #[error("{0}")]
    Select(#[from] SelectError),
    #[error("--{flag} {frame} is past the end of the source ({frames} frames, 0 to {last})", last = frames.saturating_sub(1))]
    PastEnd {
        flag: &'static str,
        frame: u64,
        frames: u64,
    },
    #[error("--{flag} {frame}: that frame could not be read ({why})")]
    UnreadableCalibrationFrame {
        flag: &'static str,
        frame: u64,
        why: String,
    },
    #[error("calibration (neutral {neutral}, up {up}, {second_name} {second}): {err}")]
    Calibration {
        neutral: u64,
        up: u64,
        second_name: &'static str,
        second: u64,
        err: CalibrationError,
    },
    #[error("tracking failed at frame {frame}: {err}")]
    OpenCv { frame: u64, err: opencv::Error },
    /// The accuracy bench's ideal cursor (the phantom's own motion of the
    /// selected points) cannot be calibrated: the sequence's tissue does
    /// not move enough between the poses (`amp` near 0), so nothing can be
    /// scored against it.
    #[error(
        "the phantom's ideal cursor cannot be calibrated from the points' true motion, so there \
         is nothing to score against (its tissue moves too little between the poses: raise \
         `amp`): {0}"
    )]
    IdealCalibration(CalibrationError),
}

/// Frames kept to re-track the calibration sequence with every reference
/// (`MultiReference`): about 240 MiB at 512x512.
const PREFIX_LIMIT: usize = 900;

/// `RobustParams::multi_reference` offline: the frames of the calibration
/// poses become further references of the anchored tracker as they are
/// reached (with the positions tracked there, which the calibration uses),
/// as a live session's captures would; once the last is reached, the
/// frames up to it are tracked again from the start with every reference,
/// so that the whole source is tracked as a session's trials are, with the
/// calibration done (the frames up to the last pose are kept for that,
/// when there are at most `PREFIX_LIMIT` of them; otherwise those before
/// each pose keep the fewer references they were tracked with).
struct MultiReference {
    /// The calibration poses' frame indices still to be reached.
    pending: Vec<u64>,
    /// Those reached: (index into the per-frame vectors).
    reached: Vec<usize>,
    /// The frames so far, while the last pose is still to come.
    prefix: Option<Vec<opencv::core::Mat>>,
}

impl MultiReference {
    fn new(cal: CalibrationFrames, params: &TrackingParams) -> Self {
        let on = params.config == super::params::TrackerConfig::Anchored
            && params.robust.multi_reference;
        let second = match cal.second {
            SecondPose::Down(f) | SecondPose::Right(f) => f,
        };
        let mut pending = if on {
            vec![cal.neutral, cal.up, second]
        } else {
            Vec::new()
        };
        pending.sort_unstable();
        pending.dedup();
        let keep = pending
            .last()
            .is_some_and(|&last| last < PREFIX_LIMIT as u64);
        Self {
            pending,
            reached: Vec::new(),
            prefix: keep.then(Vec::new),
        }
    }

    fn is_reference(&self, index: u64) -> bool {
        self.pending.contains(&index)
    }

    /// After a chunk is tracked: keeps its frames while the last pose is to
    /// come; makes a pose's frame (the chunk's last) a reference; after
    /// the last pose, tracks the frames so far again with every reference.
    fn after_chunk(
        &mut self,
        chunk: &[crate::frames::Frame],
        tracker: &mut Option<PointTracker>,
        positions: &mut [Vec<Point>],
        oks: &mut [Vec<bool>],
        stats: &mut [(Option<FrameStats>, u64)],
        params: &TrackingParams,
    ) -> opencv::Result<()> {
        let (Some(last), Some(t)) = (chunk.last(), tracker.as_mut()) else {
            return Ok(());
        };
        if self.pending.is_empty() {
            return Ok(());
        }
        if let Some(prefix) = &mut self.prefix {
            prefix.extend(chunk.iter().map(|f| f.image.clone()));
        }
        let k = positions.len() - 1;
        if !self.pending.contains(&last.index) {
            return Ok(());
        }
        self.pending.retain(|&i| i != last.index);
        if k > 0 {
            self.reached.push(k);
            t.add_reference(&last.image, &positions[k], &oks[k])?;
        }
        if !self.pending.is_empty() {
            return Ok(());
        }
        let Some(prefix) = self.prefix.take() else {
            return Ok(());
        };
        // Again from the start, with every reference.
        let mut again = PointTracker::new(&prefix[0], &positions[0], params)?;
        for &r in &self.reached {
            again.add_reference(&prefix[r], &positions[r], &oks[r])?;
        }
        let mut st = Vec::with_capacity(prefix.len());
        let images: Vec<&opencv::core::Mat> = prefix[1..].iter().collect();
        let mut rec = Recorder {
            t: &mut again,
            stats: &mut st,
        };
        let tracked = track_frames(&mut rec, &images, &params.lk)?;
        for (j, ((p, ok), s)) in tracked.into_iter().zip(st).enumerate() {
            positions[j + 1] = p;
            oks[j + 1] = ok;
            stats[j + 1] = s;
        }
        *tracker = Some(again);
        Ok(())
    }
}

/// Tracks `source` to its end and maps every frame to the cursor.
pub fn track_source(
    source: &mut dyn FrameSource,
    cal: CalibrationFrames,
    params: &TrackingParams,
    max_frames: Option<u64>,
) -> Result<TrackOutput, TrackError> {
    let mut bad_frames = Vec::new();
    let mut frame_ids: Vec<(u64, f64)> = Vec::new();
    let mut positions: Vec<Vec<Point>> = Vec::new();
    let mut oks: Vec<Vec<bool>> = Vec::new();
    let mut tracker: Option<PointTracker> = None;
    let mut stats: Vec<(Option<FrameStats>, u64)> = Vec::new();
    let mut selection = None;
    let mut busy = Duration::ZERO;
    let mut last_index = None;
    let mut ended = false;
    let mut multi = MultiReference::new(cal, params);
    // Frames are decoded a chunk at a time (untimed), then tracked on two
    // threads (`pipeline`, timed): decoding stays out of the figure, and
    // memory stays bounded however long the source.
    while !ended {
        let mut chunk = Vec::with_capacity(CHUNK);
        while chunk.len() < CHUNK {
            if max_frames.is_some_and(|m| (frame_ids.len() + chunk.len()) as u64 >= m) {
                ended = true;
                break;
            }
            match source.next_event() {
                SourceEvent::Frame(f) => {
                    last_index = Some(f.index);
                    let reference = multi.is_reference(f.index);
                    chunk.push(f);
                    if reference {
                        // A calibration pose's frame ends the chunk: it
                        // becomes a reference before the next is tracked.
                        break;
                    }
                }
                SourceEvent::End => {
                    ended = true;
                    break;
                }
                SourceEvent::Fault(f) if f.kind == FaultKind::BadFrame => {
                    let index = last_index.map_or(0, |i: u64| i + 1);
                    last_index = Some(index);
                    bad_frames.push((index, f.message));
                }
                SourceEvent::Fault(f) => return Err(TrackError::Source(f)),
            }
        }
        let mut rest = &chunk[..];
        let t0 = Instant::now();
        if tracker.is_none() {
            let Some(first) = chunk.first() else { break };
            let (w, h) = (first.image.cols(), first.image.rows());
            let sel = select_points(&first.image, w, h, &params.select)?;
            let t = PointTracker::new(&first.image, &sel.points, params).map_err(|err| {
                TrackError::OpenCv {
                    frame: first.index,
                    err,
                }
            })?;
            positions.push(sel.points.clone());
            oks.push(vec![true; sel.points.len()]);
            frame_ids.push((first.index, first.t_s));
            stats.push((t.stats(), 0));
            selection = Some(sel);
            tracker = Some(t);
            rest = &chunk[1..];
        }
        let t = tracker.as_mut().expect("set above");
        let images: Vec<&opencv::core::Mat> = rest.iter().map(|f| &f.image).collect();
        let mut rec = Recorder {
            t,
            stats: &mut stats,
        };
        let tracked =
            track_frames(&mut rec, &images, &params.lk).map_err(|err| TrackError::OpenCv {
                frame: rest.first().map_or(0, |f| f.index),
                err,
            })?;
        for (f, (p, ok)) in rest.iter().zip(tracked) {
            positions.push(p);
            oks.push(ok);
            frame_ids.push((f.index, f.t_s));
        }
        multi
            .after_chunk(
                &chunk,
                &mut tracker,
                &mut positions,
                &mut oks,
                &mut stats,
                params,
            )
            .map_err(|err| TrackError::OpenCv {
                frame: chunk.last().map_or(0, |f| f.index),
                err,
            })?;
        busy += t0.elapsed();
    }
    let selection = selection.ok_or(TrackError::Empty)?;
    let total = last_index.map_or(0, |i| i + 1);
    let find = |flag: &'static str, frame: u64| -> Result<usize, TrackError> {
        if let Ok(k) = frame_ids.binary_search_by_key(&frame, |(i, _)| *i) {
            return Ok(k);
        }
        if frame >= total {
            return Err(TrackError::PastEnd {
                flag,
                frame,
                frames: total,
            });
        }
        let why = bad_frames.iter().find(|(i, _)| *i == frame).map_or_else(
            || "not delivered by the source".to_string(),
            |(_, w)| w.clone(),
        );
        Err(TrackError::UnreadableCalibrationFrame { flag, frame, why })
    };
    let kn = find("neutral", cal.neutral)?;
    let ku = find("up", cal.up)?;
    let (second_name, second) = match cal.second {
        SecondPose::Down(f) => ("down", f),
        SecondPose::Right(f) => ("right", f),
    };
    let ks = find(second_name, second)?;
    let n = selection.points.len();
    let valid: Vec<bool> = (0..n)
        .map(|i| oks[kn][i] && oks[ku][i] && oks[ks][i])
        .collect();
    let cal_err = |err| TrackError::Calibration {
        neutral: cal.neutral,
        up: cal.up,
        second_name,
        second,
        err,
    };
    let mut rows = Vec::with_capacity(frame_ids.len());
    let mut quality = Vec::with_capacity(frame_ids.len());
    let mut raws = Vec::with_capacity(frame_ids.len());
    let mut maker = CursorMaker::new(params);
    let mut monitor = QualityMonitor::new();
    let mut assess = |k: usize, t_s: f64, used: usize, raw: Option<f64>, spread: f64| {
        let (st, refound_total) = stats.get(k).copied().unwrap_or((None, 0));
        monitor.update(&FrameFigures {
            t_s,
            points_total: n,
            points_used: used,
            stats: st,
            refound_total,
            raw,
            spread,
        })
    };
    let (calibrated_points, mean_span_px, dof);
    match cal.second {
        SecondPose::Down(_) => {
            let m = Mapping1::calibrate(
                &positions[kn],
                &positions[ku],
                &positions[ks],
                &valid,
                &params.mapping,
            )
            .map_err(cal_err)?;
            calibrated_points = m.calibrated_points();
            mean_span_px = m.mean_span_px();
            dof = 1;
            for (k, &(frame, t_s)) in frame_ids.iter().enumerate() {
                let s = maker.cursor1(&m, t_s, &positions[k], &oks[k]);
                let used = s.map_or(0, |s| s.points_ok);
                quality.push(assess(k, t_s, used, s.map(|s| s.raw_y), maker.spread));
                raws.push(s.map(|s| s.raw_y));
                rows.push(Row {
                    frame,
                    t_s,
                    cursor_y: s.map(|s| s.cursor_y),
                    cursor_x: None,
                    points_ok: used,
                });
            }
        }
        SecondPose::Right(_) => {
            let m = Mapping2::calibrate(
                &positions[kn],
                &positions[ku],
                &positions[ks],
                &valid,
                &params.mapping,
            )
            .map_err(cal_err)?;
            calibrated_points = m.qualifying().0;
            mean_span_px = (0..n)
                .filter(|i| valid[*i])
                .map(|i| (positions[ku][i] - positions[kn][i]).norm())
                .sum::<f64>()
                / valid.iter().filter(|v| **v).count().max(1) as f64;
            dof = 2;
            for (k, &(frame, t_s)) in frame_ids.iter().enumerate() {
                let s = maker.cursor2(&m, t_s, &positions[k], &oks[k]);
                let used = s.map_or(0, |s| s.points_ok);
                // The further of the two axes from [0, 1].
                let raw = s.map(|s| {
                    let off = |v: f64| (v - v.clamp(0.0, 1.0)).abs();
                    if off(s.raw_x) > off(s.raw_y) {
                        s.raw_x
                    } else {
                        s.raw_y
                    }
                });
                quality.push(assess(k, t_s, used, raw, maker.spread));
                raws.push(s.map(|s| s.raw_y));
                rows.push(Row {
                    frame,
                    t_s,
                    cursor_y: s.map(|s| s.cursor_y),
                    cursor_x: s.map(|s| s.cursor_x),
                    points_ok: used,
                });
            }
        }
    }
    Ok(TrackOutput {
        rows,
        selection,
        tracking_time: busy,
        bad_frames,
        calibrated_points,
        mean_span_px,
        dof,
        positions,
        ok: oks,
        quality,
        raw_y: raws,
        stats: stats.iter().map(|s| s.0).collect(),
    })
}
