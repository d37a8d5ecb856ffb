//! Either tracker configuration behind one interface: `PointTracker` moves
//! the points frame by frame, `CursorMaker` turns them into the cursor with
//! a calibrated mapping. `paper` is exactly `lk::LkTracker` and the
//! mappings' own `cursor` (eq. (1), plain mean, no filter); `anchored` is
//! `robust::AnchoredTracker`, a robust combination and a One Euro filter.

use opencv::core::{Mat, Vector};

use super::lk::LkTracker;
use super::mapping::{clamp01, Mapping1, Mapping2, Point, Sample1, Sample2};
use super::params::{TrackerConfig, TrackingParams};
use serde::{Deserialize, Serialize};

use super::exact::F64;
use super::robust::{quantile, AnchoredSnapshot, AnchoredTracker, FrameStats, OneEuro, StateError};

/// The points' tracker of a configuration. One per session, long-lived:
/// the variants' difference in size costs nothing worth a box.
#[allow(clippy::large_enum_variant)]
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

    /// The anchored tracker's whole state (`None` for paper, whose state is
    /// its points and the previous frame).
    pub fn snapshot(&self) -> Option<AnchoredSnapshot> {
        match self {
            PointTracker::Paper(_) => None,
            PointTracker::Anchored(t) => Some(t.snapshot()),
        }
    }

    /// Adds a calibration pose's frame as a further reference (the anchored
    /// tracker with `multi_reference`; nothing otherwise).
    pub fn add_reference(
        &mut self,
        frame: &Mat,
        points: &[Point],
        ok: &[bool],
    ) -> opencv::Result<()> {
        match self {
            PointTracker::Anchored(t) if t.multi_reference() => t.add_reference(frame, points, ok),
            _ => Ok(()),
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

/// The state of a [`CursorMaker`]'s One Euro filters: per filter, its last
/// sample's `[t_s, value, speed]` (`None` before its first sample, or when
/// the configuration has no filter), written exactly. The session time
/// `t_s` matters: the filter's step is the difference of two of them.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CursorFilterState {
    pub y: Option<[F64; 3]>,
    pub x: Option<[F64; 3]>,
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

    /// What the filters' next outputs depend on.
    pub fn filter_state(&self) -> CursorFilterState {
        let of = |f: &Option<OneEuro>| f.as_ref().and_then(OneEuro::state).map(|s| s.map(F64));
        CursorFilterState {
            y: of(&self.fy),
            x: of(&self.fx),
        }
    }

    /// Puts the filters in the state [`CursorMaker::filter_state`] gave.
    pub fn restore_filter(&mut self, s: &CursorFilterState) -> Result<(), StateError> {
        for (field, f, v) in [("y", &mut self.fy, &s.y), ("x", &mut self.fx, &s.x)] {
            match (f, v) {
                (Some(f), v) => f.set_state(v.map(|s| s.map(|x| x.0))),
                (None, None) => {}
                (None, Some(_)) => {
                    return Err(StateError::Invalid {
                        field: field.into(),
                        what: "a filter state, but the tracking parameters have no filter".into(),
                    })
                }
            }
        }
        Ok(())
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
        if m.joint().is_some() {
            // The joint fit is itself the robust combination; only filter.
            let s = m.cursor(positions, ok)?;
            return Some(self.filter2(t_s, s.raw_y, s.raw_x, s.points_ok));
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

impl CursorMaker {
    /// The filtered 2-DOF sample from raw axis values.
    fn filter2(&mut self, t_s: f64, ry: f64, rx: f64, points_ok: usize) -> Sample2 {
        let raw_y = match &mut self.fy {
            Some(f) => f.filter(t_s, ry),
            None => ry,
        };
        let raw_x = match &mut self.fx {
            Some(f) => f.filter(t_s, rx),
            None => rx,
        };
        Sample2 {
            cursor_x: clamp01(raw_x),
            cursor_y: clamp01(raw_y),
            raw_x,
            raw_y,
            points_ok,
        }
    }
}
