//! Either tracker configuration behind one interface: `PointTracker` moves
//! the points frame by frame, `CursorMaker` turns them into the cursor with
//! a calibrated mapping. `paper` is exactly `lk::LkTracker` and the
//! mappings' own `cursor` (eq. (1), plain mean, no filter); `anchored` is
//! `robust::AnchoredTracker`, a robust combination and a One Euro filter.

use opencv::core::{Mat, Vector};

use super::lk::LkTracker;
use super::mapping::{clamp01, Mapping1, Mapping2, Point, Sample1, Sample2};
use super::params::{TrackerConfig, TrackingParams};
use super::robust::{quantile, AnchoredTracker, FrameStats, OneEuro};

/// The points' tracker of a configuration.
pub enum PointTracker {
    Paper(LkTracker),
    Anchored(AnchoredTracker),
}

impl PointTracker {
    /// Starts tracking `points` from `first` (the reference frame).
    pub fn new(first: &Mat, points: &[Point], params: &TrackingParams) -> opencv::Result<Self> {
        Ok(match params.config {
            TrackerConfig::Paper => PointTracker::Paper(LkTracker::new(first, points, &params.lk)?),
            TrackerConfig::Anchored => PointTracker::Anchored(AnchoredTracker::new(
                first,
                points,
                &params.lk,
                &params.robust,
            )?),
        })
    }

    pub fn track(&mut self, next: &Mat) -> opencv::Result<&[Point]> {
        match self {
            PointTracker::Paper(t) => t.track(next),
            PointTracker::Anchored(t) => t.track(next),
        }
    }

    /// As `track`, with the pyramid built by `lk::build_pyramid_for`.
    pub fn track_pyramid(&mut self, pyr: Vector<Mat>) -> opencv::Result<&[Point]> {
        match self {
            PointTracker::Paper(t) => t.track_pyramid(pyr),
            PointTracker::Anchored(t) => t.track_pyramid(pyr),
        }
    }

    pub fn positions(&self) -> &[Point] {
        match self {
            PointTracker::Paper(t) => t.positions(),
            PointTracker::Anchored(t) => t.positions(),
        }
    }

    pub fn ok(&self) -> &[bool] {
        match self {
            PointTracker::Paper(t) => t.ok(),
            PointTracker::Anchored(t) => t.ok(),
        }
    }

    pub fn points_ok(&self) -> usize {
        match self {
            PointTracker::Paper(t) => t.points_ok(),
            PointTracker::Anchored(t) => t.points_ok(),
        }
    }

    /// The anchored tracker's figures for the last frame (`None` for paper).
    pub fn stats(&self) -> Option<FrameStats> {
        match self {
            PointTracker::Paper(_) => None,
            PointTracker::Anchored(t) => Some(t.stats()),
        }
    }

    /// Points re-found since the start (always 0 for paper: it never does).
    pub fn refound_total(&self) -> u64 {
        match self {
            PointTracker::Paper(_) => 0,
            PointTracker::Anchored(t) => t.refound_total(),
        }
    }
}

/// The cursor from tracked points, per configuration, with the spread of
/// the per-point terms (for the quality figures).
#[derive(Debug, Clone)]
pub struct CursorMaker {
    params: TrackingParams,
    fy: Option<OneEuro>,
    fx: Option<OneEuro>,
    /// Interquartile range of the last frame's per-point `cursor_y` terms.
    pub spread: f64,
}

impl CursorMaker {
    pub fn new(params: &TrackingParams) -> Self {
        let f = match params.config {
            TrackerConfig::Paper => None,
            TrackerConfig::Anchored => params.robust.filter.map(OneEuro::new),
        };
        Self {
            params: params.clone(),
            fy: f.clone(),
            fx: f,
            spread: 0.0,
        }
    }

    /// Forgets the filter's history (a new calibration).
    pub fn reset(&mut self) {
        for f in [&mut self.fy, &mut self.fx].into_iter().flatten() {
            f.reset();
        }
    }

    fn combine(&self, terms: &[f64]) -> Option<f64> {
        self.params.robust.aggregate.combine(terms)
    }

    fn spread_of(terms: &[f64]) -> f64 {
        if terms.len() < 2 {
            0.0
        } else {
            quantile(terms, 0.75) - quantile(terms, 0.25)
        }
    }

    /// 1-DOF cursor at session time `t_s`.
    pub fn cursor1(
        &mut self,
        m: &Mapping1,
        t_s: f64,
        positions: &[Point],
        ok: &[bool],
    ) -> Option<Sample1> {
        let terms = m.fractions(positions, ok);
        self.spread = Self::spread_of(&terms);
        if self.params.config == TrackerConfig::Paper {
            return m.cursor(positions, ok);
        }
        let raw = self.combine(&terms)?;
        let raw_y = match &mut self.fy {
            Some(f) => f.filter(t_s, raw),
            None => raw,
        };
        Some(Sample1 {
            cursor_y: clamp01(raw_y),
            raw_y,
            points_ok: terms.len(),
        })
    }

    /// 2-DOF cursor at session time `t_s`.
    pub fn cursor2(
        &mut self,
        m: &Mapping2,
        t_s: f64,
        positions: &[Point],
        ok: &[bool],
    ) -> Option<Sample2> {
        let (ty, tx) = m.fractions(positions, ok);
        self.spread = Self::spread_of(&ty).max(Self::spread_of(&tx));
        if self.params.config == TrackerConfig::Paper {
            return m.cursor(positions, ok);
        }
        let (ry, rx) = (self.combine(&ty)?, self.combine(&tx)?);
        let raw_y = match &mut self.fy {
            Some(f) => f.filter(t_s, ry),
            None => ry,
        };
        let raw_x = match &mut self.fx {
            Some(f) => f.filter(t_s, rx),
            None => rx,
        };
        Some(Sample2 {
            cursor_x: clamp01(raw_x),
            cursor_y: clamp01(raw_y),
            raw_x,
            raw_y,
            points_ok: ty.len(),
        })
    }
}
