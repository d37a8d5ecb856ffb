//! The `anchored` tracker configuration: what keeps the cursor from drifting
//! through a whole trial, on top of the paper's frame-to-frame Lucas–Kanade.
//!
//! Frame-to-frame LK adds a small error on every frame, which accumulates
//! like a random walk; points on a bright aponeurosis slide along it (the
//! aperture problem) and never come back. Here each frame:
//!
//! 1. frame-to-frame LK from the last accepted positions gives a guess;
//! 2. each point is tracked again directly from the *reference* frame (the
//!    one its points were selected on: the neutral pose), starting from that
//!    guess, so its position carries no accumulated error (`anchor`);
//! 3. a forward–backward check (current → reference, starting where the
//!    anchored point is) rejects points whose match does not lead back to
//!    where they started: a point that slid along an edge fails it;
//! 4. a rejected point is looked for again from where its accepted
//!    neighbours say it should be (their displacement, Gaussian-weighted by
//!    distance); if that passes the check it is re-found, otherwise it is
//!    left out of the cursor on this frame (but kept as a candidate);
//! 5. when too few points pass (the tissue no longer looks like the
//!    reference: strong decorrelation), the frame-to-frame positions are
//!    used as they are, and the quality report says the signal may drift.
//!
//! The cursor is then a robust combination of the per-point terms of eq. (1)
//! (`Aggregate`), smoothed by a One Euro filter (`OneEuro`) whose lag the
//! accuracy bench measures. `quality` reports points in use, lost and
//! re-found, a confidence figure, and warnings.
//!
//! This module calls OpenCV's `calcOpticalFlowPyrLK` on pyramids built with
//! their derivative images (`lk::build_pyramid_with_derivatives`): the
//! reference frame's once, each frame's once although it is tracked from
//! and to several times. It does not change `lk` (the paper path).

use opencv::core::{Mat, Point2f, Size, TermCriteria, TermCriteria_Type, Vector};
use opencv::video;
use serde::{Deserialize, Serialize};

use super::exact::{F32, F64};
use super::lk::build_pyramid_with_derivatives;
use super::mapping::Point;
use super::params::LkParams;

/// How the per-point terms of eq. (1) are combined.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Aggregate {
    /// The paper's plain mean.
    Mean,
    /// The median.
    Median,
    /// The mean of what is left after dropping this fraction of the terms at
    /// each end (0.25: the interquartile mean).
    Trimmed(f64),
}

impl Aggregate {
    /// Combines `values` (not empty).
    pub fn combine(&self, values: &[f64]) -> Option<f64> {
        if values.is_empty() {
            return None;
        }
        match *self {
            Aggregate::Mean => Some(values.iter().sum::<f64>() / values.len() as f64),
            Aggregate::Median => Some(quantile(values, 0.5)),
            Aggregate::Trimmed(f) => {
                let mut v = values.to_vec();
                v.sort_by(f64::total_cmp);
                let k = ((v.len() as f64) * f.clamp(0.0, 0.49)).floor() as usize;
                let kept = &v[k..v.len() - k];
                Some(kept.iter().sum::<f64>() / kept.len() as f64)
            }
        }
    }
}

/// The `q` quantile (linear interpolation) of `values` (not empty).
pub fn quantile(values: &[f64], q: f64) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let pos = q.clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let (i, fr) = (pos.floor() as usize, pos - pos.floor());
    if i + 1 < v.len() {
        v[i] * (1.0 - fr) + v[i + 1] * fr
    } else {
        v[i]
    }
}

/// One Euro filter parameters (Casiez, Roussel & Vogel 2012): a low-pass
/// whose cutoff rises with speed, so that it smooths jitter at rest and lags
/// little during motion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OneEuroParams {
    /// Cutoff at rest, Hz.
    pub min_cutoff_hz: f64,
    /// Cutoff added per unit of speed (cursor fractions per second), Hz.
    pub beta: f64,
    /// Cutoff of the speed estimate, Hz.
    pub d_cutoff_hz: f64,
}

impl Default for OneEuroParams {
    fn default() -> Self {
        // Chosen by `smg bench accuracy --ablation`: against 2 Hz / 8 and
        // 1 Hz / 4 it keeps most of the jitter reduction at rest with a
        // quarter of the lag (README).
        Self {
            min_cutoff_hz: 3.0,
            beta: 30.0,
            d_cutoff_hz: 1.0,
        }
    }
}

/// A One Euro filter of one signal.
#[derive(Debug, Clone)]
pub struct OneEuro {
    p: OneEuroParams,
    last: Option<(f64, f64, f64)>, // (t, x, dx)
}

impl OneEuro {
    pub fn new(p: OneEuroParams) -> Self {
        Self { p, last: None }
    }

    fn alpha(cutoff: f64, dt: f64) -> f64 {
        let tau = 1.0 / (std::f64::consts::TAU * cutoff);
        1.0 / (1.0 + tau / dt)
    }

    /// Filters sample `x` at time `t_s`. A sample at or before the last one's
    /// time (or the first) passes through.
    pub fn filter(&mut self, t_s: f64, x: f64) -> f64 {
        let Some((t0, x0, dx0)) = self.last else {
            self.last = Some((t_s, x, 0.0));
            return x;
        };
        let dt = t_s - t0;
        if dt <= 0.0 || !dt.is_finite() {
            self.last = Some((t_s, x, 0.0));
            return x;
        }
        let dx = (x - x0) / dt;
        let a_d = Self::alpha(self.p.d_cutoff_hz, dt);
        let dx_hat = a_d * dx + (1.0 - a_d) * dx0;
        let cutoff = self.p.min_cutoff_hz + self.p.beta * dx_hat.abs();
        let a = Self::alpha(cutoff, dt);
        let x_hat = a * x + (1.0 - a) * x0;
        self.last = Some((t_s, x_hat, dx_hat));
        x_hat
    }

    pub fn reset(&mut self) {
        self.last = None;
    }

    /// What the next output depends on besides the parameters: the last
    /// sample's `[t, x_hat, dx_hat]` (`None` before the first).
    pub fn state(&self) -> Option<[f64; 3]> {
        self.last.map(|(t, x, dx)| [t, x, dx])
    }

    /// Puts the filter in a state [`OneEuro::state`] gave.
    pub fn set_state(&mut self, s: Option<[f64; 3]>) {
        self.last = s.map(|[t, x, dx]| (t, x, dx));
    }
}

/// Parameters of the anchored tracker. Each part can be switched off, which
/// is how the accuracy bench measures what it buys.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustParams {
    /// Re-track every point from the reference frame every frame.
    pub anchor: bool,
    /// Forward–backward check: a point whose backward track lands further
    /// than this from its reference position is rejected, px.
    pub fb_max_px: f64,
    /// Look for rejected points again where their neighbours say.
    pub refind: bool,
    /// Width of the neighbour weighting, px.
    pub neighbour_sigma_px: f64,
    /// Fewest points (and fraction of them) that must pass the check for the
    /// anchored positions to be used; fewer: frame-to-frame positions.
    pub min_anchored: usize,
    pub min_anchored_frac: f64,
    /// How the per-point terms are combined.
    pub aggregate: Aggregate,
    /// The smoothing filter, or none.
    pub filter: Option<OneEuroParams>,
}

impl Default for RobustParams {
    fn default() -> Self {
        Self {
            anchor: true,
            fb_max_px: 1.0,
            refind: true,
            neighbour_sigma_px: 80.0,
            min_anchored: 4,
            min_anchored_frac: 0.3,
            aggregate: Aggregate::Trimmed(0.25),
            filter: Some(OneEuroParams::default()),
        }
    }
}

/// What one frame of the anchored tracker did.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameStats {
    /// Points that passed the forward–backward check against the reference.
    pub anchored: usize,
    /// Of those, found again from their neighbours' motion on this frame.
    pub refound: usize,
    /// Too few passed: frame-to-frame positions were used.
    pub fallback: bool,
}

/// The anchored tracker (see the module docs).
pub struct AnchoredTracker {
    lk: LkParams,
    rp: RobustParams,
    criteria: TermCriteria,
    win: Size,
    size: Size,
    ref_pyr: Vector<Mat>,
    ref_pts: Vector<Point2f>,
    /// The previous frame's pyramid (`None`: the reference is the previous).
    prev_pyr: Option<Vector<Mat>>,
    positions: Vec<Point>,
    ok: Vec<bool>,
    stats: FrameStats,
    refound_total: u64,
    /// The reference frame itself, kept for [`AnchoredTracker::snapshot`].
    reference: GrayFrame,
}

impl AnchoredTracker {
    /// Starts from `first` (the reference frame) with `points` on it.
    pub fn new(
        first: &Mat,
        points: &[Point],
        lk: &LkParams,
        rp: &RobustParams,
    ) -> opencv::Result<Self> {
        use opencv::prelude::MatTraitConst;
        let criteria = TermCriteria::new(
            TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
            lk.max_iterations,
            lk.epsilon,
        )?;
        let ref_pyr = build_pyramid_with_derivatives(first, lk)?;
        let reference = GrayFrame::of(first)?;
        Ok(Self {
            lk: lk.clone(),
            rp: rp.clone(),
            criteria,
            win: Size::new(lk.win_size, lk.win_size),
            size: first.size()?,
            prev_pyr: None,
            ref_pyr,
            ref_pts: points.iter().map(|p| pf(*p)).collect(),
            positions: points.to_vec(),
            ok: vec![true; points.len()],
            stats: FrameStats {
                anchored: points.len(),
                ..FrameStats::default()
            },
            refound_total: 0,
            reference,
        })
    }

    pub fn track(&mut self, next: &Mat) -> opencv::Result<&[Point]> {
        let pyr = build_pyramid_with_derivatives(next, &self.lk)?;
        self.track_pyramid(pyr)
    }

    fn lk(
        &self,
        from: &Vector<Mat>,
        to: &Vector<Mat>,
        pts: &Vector<Point2f>,
        guess: Option<&Vector<Point2f>>,
    ) -> opencv::Result<(Vector<Point2f>, Vector<u8>)> {
        let mut next = guess.cloned().unwrap_or_default();
        let (mut status, mut err) = (Vector::<u8>::new(), Vector::<f32>::new());
        video::calc_optical_flow_pyr_lk(
            from,
            to,
            pts,
            &mut next,
            &mut status,
            &mut err,
            self.win,
            self.lk.max_level,
            self.criteria,
            if guess.is_some() {
                video::OPTFLOW_USE_INITIAL_FLOW
            } else {
                0
            },
            self.lk.min_eig_threshold,
        )?;
        Ok((next, status))
    }

    fn inside(&self, q: Point2f) -> bool {
        let (w, h) = (self.size.width as f32, self.size.height as f32);
        q.x.is_finite()
            && q.y.is_finite()
            && q.x >= 0.0
            && q.y >= 0.0
            && q.x <= w - 1.0
            && q.y <= h - 1.0
    }

    /// Anchored track from the reference starting at `guess`, with the
    /// forward–backward check; per point, the position if it passed.
    fn anchored(
        &self,
        cur: &Vector<Mat>,
        guess: &Vector<Point2f>,
    ) -> opencv::Result<Vec<Option<Point>>> {
        let (a, st_a) = self.lk(&self.ref_pyr, cur, &self.ref_pts, Some(guess))?;
        let (b, st_b) = self.lk(cur, &self.ref_pyr, &a, None)?;
        let mut out = Vec::with_capacity(a.len());
        for i in 0..a.len() {
            let (ai, bi, r) = (a.get(i)?, b.get(i)?, self.ref_pts.get(i)?);
            let fb = ((bi.x - r.x).powi(2) + (bi.y - r.y).powi(2)).sqrt() as f64;
            let pass = st_a.get(i)? != 0
                && st_b.get(i)? != 0
                && self.inside(ai)
                && fb.is_finite()
                && fb <= self.rp.fb_max_px;
            out.push(pass.then(|| Point::new(ai.x as f64, ai.y as f64)));
        }
        Ok(out)
    }

    /// As `track`, with the frame's pyramid built by
    /// `build_pyramid_with_derivatives` (or `build_pyramid_for`: the same
    /// numbers, with the derivatives computed inside each LK call).
    pub fn track_pyramid(&mut self, cur: Vector<Mat>) -> opencv::Result<&[Point]> {
        let n = self.positions.len();
        if n == 0 {
            self.prev_pyr = Some(cur);
            return Ok(&self.positions);
        }
        let prev: Vector<Point2f> = self.positions.iter().map(|p| pf(*p)).collect();
        let (f, st_f) = self.lk(
            self.prev_pyr.as_ref().unwrap_or(&self.ref_pyr),
            &cur,
            &prev,
            None,
        )?;
        let mut f2f: Vec<Option<Point>> = Vec::with_capacity(n);
        for i in 0..n {
            let q = f.get(i)?;
            f2f.push(
                (st_f.get(i)? != 0 && self.inside(q)).then(|| Point::new(q.x as f64, q.y as f64)),
            );
        }
        let mut stats = FrameStats::default();
        if !self.rp.anchor {
            // Frame-to-frame only (the paper's motion, with re-tracking of
            // points it lost from their last position).
            for (i, f) in f2f.iter().enumerate() {
                if let Some(p) = f {
                    self.positions[i] = *p;
                }
                self.ok[i] = f.is_some();
            }
        } else {
            let guess: Vector<Point2f> = (0..n)
                .map(|i| pf(f2f[i].unwrap_or(self.positions[i])))
                .collect();
            let mut acc = self.anchored(&cur, &guess)?;
            let mut refound = vec![false; n];
            let passed = acc.iter().flatten().count();
            if self.rp.refind && passed >= self.rp.min_anchored && passed < n {
                let refs: Vec<Point> = self.ref_pts.iter().map(pt).collect();
                let guess2: Vector<Point2f> = (0..n)
                    .map(|i| match acc[i] {
                        Some(p) => pf(p),
                        None => pf(neighbour_guess(&refs, &acc, i, self.rp.neighbour_sigma_px)),
                    })
                    .collect();
                let again = self.anchored(&cur, &guess2)?;
                for i in 0..n {
                    if acc[i].is_none() && again[i].is_some() {
                        acc[i] = again[i];
                        refound[i] = true;
                    }
                }
            }
            let passed = acc.iter().flatten().count();
            let enough = passed >= self.rp.min_anchored
                && passed as f64 >= self.rp.min_anchored_frac * n as f64;
            stats.anchored = passed;
            stats.refound = refound.iter().filter(|r| **r).count();
            if enough {
                let refs: Vec<Point> = self.ref_pts.iter().map(pt).collect();
                for i in 0..n {
                    match acc[i] {
                        Some(p) => {
                            self.positions[i] = p;
                            self.ok[i] = true;
                        }
                        None => {
                            // Left out now; next frame starts from where
                            // its neighbours say it is.
                            self.positions[i] =
                                neighbour_guess(&refs, &acc, i, self.rp.neighbour_sigma_px);
                            self.ok[i] = false;
                        }
                    }
                }
            } else {
                stats.fallback = true;
                for (i, f) in f2f.iter().enumerate() {
                    if let Some(p) = f {
                        self.positions[i] = *p;
                    }
                    self.ok[i] = f.is_some();
                }
            }
        }
        self.refound_total += stats.refound as u64;
        self.stats = stats;
        self.prev_pyr = Some(cur);
        Ok(&self.positions)
    }

    pub fn positions(&self) -> &[Point] {
        &self.positions
    }
    pub fn ok(&self) -> &[bool] {
        &self.ok
    }
    pub fn points_ok(&self) -> usize {
        self.ok.iter().filter(|o| **o).count()
    }
    /// The last frame's figures.
    pub fn stats(&self) -> FrameStats {
        self.stats
    }
    /// Points re-found since the start.
    pub fn refound_total(&self) -> u64 {
        self.refound_total
    }
}

/// A frame's pixels, shared: cheap to clone.
#[derive(Debug, Clone, PartialEq)]
pub struct GrayFrame {
    pub width: i32,
    pub height: i32,
    /// OpenCV's type of the frame (`CV_8UC1` for the working frames).
    pub typ: i32,
    /// Row by row, no padding.
    pub pixels: std::sync::Arc<[u8]>,
}

impl GrayFrame {
    /// The frame as a new `Mat`.
    pub fn to_mat(&self) -> opencv::Result<Mat> {
        use opencv::prelude::MatTraitManual;
        let mut m = Mat::new_rows_cols_with_default(
            self.height,
            self.width,
            self.typ,
            opencv::core::Scalar::all(0.0),
        )?;
        let dst = m.data_bytes_mut()?;
        if dst.len() != self.pixels.len() {
            return Err(opencv::Error::new(
                opencv::core::StsUnmatchedSizes,
                format!(
                    "{} bytes of pixels for a {}x{} frame of type {} ({} bytes)",
                    self.pixels.len(),
                    self.width,
                    self.height,
                    self.typ,
                    dst.len()
                ),
            ));
        }
        dst.copy_from_slice(&self.pixels);
        Ok(m)
    }
}

impl GrayFrame {
    /// A copy of `m`'s pixels.
    pub fn of(m: &Mat) -> opencv::Result<GrayFrame> {
        use opencv::prelude::{MatTraitConst, MatTraitConstManual};
        let pixels: std::sync::Arc<[u8]> = if m.is_continuous() {
            m.data_bytes()?.into()
        } else {
            m.try_clone()?.data_bytes()?.into()
        };
        Ok(GrayFrame {
            width: m.cols(),
            height: m.rows(),
            typ: m.typ(),
            pixels,
        })
    }
}

/// Everything the anchored tracker's next outputs depend on besides its
/// parameters, its reference frame and the previous frame: saved at a
/// recorded trial's start (`<stem>_tracker.json`, `anchored.tracker`) and
/// put back by [`AnchoredTracker::from_snapshot`]. Floating-point values are
/// written exactly ([`super::exact`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnchoredState {
    /// The points on the reference frame, `[x, y]` px, as the tracker holds
    /// them (32-bit: OpenCV's).
    pub reference_points: Vec<[F32; 2]>,
    /// Each point's last position `[x, y]`, px: where the next frame's
    /// frame-to-frame track starts from.
    pub positions: Vec<[F64; 2]>,
    /// Per point: passed (in the cursor) on the last frame.
    pub ok: Vec<bool>,
    /// No frame has been tracked since the reference: it is also the
    /// previous frame (otherwise the previous frame is the recording's start
    /// frame).
    pub previous_is_reference: bool,
    /// The last frame's figures.
    pub stats: FrameStats,
    /// Points re-found since the reference.
    pub refound_total: u64,
}

/// An anchored tracker's state with its reference frame.
#[derive(Debug, Clone, PartialEq)]
pub struct AnchoredSnapshot {
    pub reference: GrayFrame,
    pub state: AnchoredState,
}

/// Why a saved state cannot be put back.
#[derive(Debug, thiserror::Error)]
pub enum StateError {
    /// A field of the saved state is inconsistent (`field` as in the JSON).
    #[error("field `{field}`: {what}")]
    Invalid { field: String, what: String },
    #[error(transparent)]
    OpenCv(#[from] opencv::Error),
}

impl StateError {
    /// The same error with `prefix` before the field's name (where the
    /// state sits in a larger file).
    pub fn within(self, prefix: &str) -> StateError {
        match self {
            StateError::Invalid { field, what } => StateError::Invalid {
                field: format!("{prefix}{field}"),
                what,
            },
            e => e,
        }
    }
}

impl AnchoredTracker {
    /// The tracker's whole state (the reference frame shared, not copied).
    pub fn snapshot(&self) -> AnchoredSnapshot {
        AnchoredSnapshot {
            reference: self.reference.clone(),
            state: AnchoredState {
                reference_points: self.ref_pts.iter().map(|p| [F32(p.x), F32(p.y)]).collect(),
                positions: self
                    .positions
                    .iter()
                    .map(|p| [F64(p.x), F64(p.y)])
                    .collect(),
                ok: self.ok.clone(),
                previous_is_reference: self.prev_pyr.is_none(),
                stats: self.stats,
                refound_total: self.refound_total,
            },
        }
    }

    /// The tracker [`AnchoredTracker::snapshot`] was taken of, with
    /// `reference` its reference frame and `previous` the last frame it
    /// tracked (`None` only when `state.previous_is_reference`). Tracking
    /// the same frames next gives the same positions, bit for bit.
    pub fn from_snapshot(
        state: &AnchoredState,
        reference: &Mat,
        previous: Option<&Mat>,
        lk: &LkParams,
        rp: &RobustParams,
    ) -> Result<Self, StateError> {
        use opencv::prelude::MatTraitConst;
        let n = state.reference_points.len();
        let bad = |field: &str, what: String| {
            Err(StateError::Invalid {
                field: field.to_string(),
                what,
            })
        };
        if state.positions.len() != n {
            return bad(
                "positions",
                format!(
                    "{} positions for {n} reference points",
                    state.positions.len()
                ),
            );
        }
        if state.ok.len() != n {
            return bad(
                "ok",
                format!("{} entries for {n} reference points", state.ok.len()),
            );
        }
        if state.stats.anchored > n || state.stats.refound > state.stats.anchored {
            return bad(
                "stats",
                format!(
                    "{} anchored and {} re-found of {n} points",
                    state.stats.anchored, state.stats.refound
                ),
            );
        }
        if state
            .reference_points
            .iter()
            .flatten()
            .any(|v| !v.0.is_finite())
        {
            return bad("reference_points", "a value is not finite".into());
        }
        let previous = match (state.previous_is_reference, previous) {
            (true, _) => None,
            (false, None) => {
                return bad(
                    "previous_is_reference",
                    "false, but there is no previous frame to track from".into(),
                )
            }
            (false, Some(p)) => {
                if p.size()? != reference.size()? || p.typ() != reference.typ() {
                    return bad(
                        "previous_is_reference",
                        format!(
                            "the previous frame ({}x{}) does not match the reference ({}x{})",
                            p.cols(),
                            p.rows(),
                            reference.cols(),
                            reference.rows()
                        ),
                    );
                }
                Some(build_pyramid_with_derivatives(p, lk)?)
            }
        };
        let mut t = AnchoredTracker::new(reference, &[], lk, rp)?;
        t.ref_pts = state
            .reference_points
            .iter()
            .map(|[x, y]| Point2f::new(x.0, y.0))
            .collect();
        t.positions = state
            .positions
            .iter()
            .map(|[x, y]| Point::new(x.0, y.0))
            .collect();
        t.ok = state.ok.clone();
        t.stats = state.stats;
        t.refound_total = state.refound_total;
        t.prev_pyr = previous;
        Ok(t)
    }
}

fn pf(p: Point) -> Point2f {
    Point2f::new(p.x as f32, p.y as f32)
}
fn pt(p: Point2f) -> Point {
    Point::new(p.x as f64, p.y as f64)
}

/// Where point `i` (reference position `refs[i]`) should be, from the
/// displacements of the points that have a position: Gaussian-weighted by
/// their reference distance from it. Its reference position when none has.
pub fn neighbour_guess(refs: &[Point], found: &[Option<Point>], i: usize, sigma: f64) -> Point {
    let (mut sw, mut d) = (0.0, Point::zeros());
    for (j, f) in found.iter().enumerate() {
        if let (Some(p), true) = (f, j != i) {
            let r2 = (refs[j] - refs[i]).norm_squared();
            let w = (-0.5 * r2 / (sigma * sigma)).exp().max(1e-12);
            sw += w;
            d += (p - refs[j]) * w;
        }
    }
    if sw > 0.0 {
        refs[i] + d / sw
    } else {
        refs[i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aggregates() {
        let v = [0.1, 0.2, 0.3, 0.4, 5.0];
        assert!((Aggregate::Mean.combine(&v).unwrap() - 1.2).abs() < 1e-12);
        assert!((Aggregate::Median.combine(&v).unwrap() - 0.3).abs() < 1e-12);
        // 25 % of 5 is 1 dropped at each end: mean of 0.2, 0.3, 0.4.
        assert!((Aggregate::Trimmed(0.25).combine(&v).unwrap() - 0.3).abs() < 1e-12);
        assert_eq!(Aggregate::Median.combine(&[]), None);
        assert!((quantile(&[1.0, 2.0], 0.5) - 1.5).abs() < 1e-12);
    }

    #[test]
    fn one_euro_smooths_at_rest_and_follows_a_ramp_closely() {
        let mut f = OneEuro::new(OneEuroParams::default());
        let mut rng = crate::frames::phantom::Rng::new(3);
        let (mut raw_var, mut out_var) = (0.0, 0.0);
        for k in 0..300 {
            let x = 0.5 + 0.01 * rng.normal();
            let y = f.filter(k as f64 / 30.0, x);
            if k > 30 {
                raw_var += (x - 0.5f64).powi(2);
                out_var += (y - 0.5f64).powi(2);
            }
        }
        assert!(out_var < 0.5 * raw_var, "{out_var} vs {raw_var}");
        // A ramp of 2 screen heights a second: the output trails by at most
        // about one frame (1/15 of the screen) once the filter is moving.
        let mut f = OneEuro::new(OneEuroParams::default());
        let mut worst: f64 = 0.0;
        for k in 0..30 {
            let t = k as f64 / 30.0;
            let y = f.filter(t, 2.0 * t);
            if k > 10 {
                worst = worst.max(2.0 * t - y);
            }
        }
        assert!(worst < 2.0 / 30.0 * 1.05, "lag {worst}");
    }

    #[test]
    fn neighbour_guess_carries_the_neighbours_motion() {
        let refs = [
            Point::new(0., 0.),
            Point::new(10., 0.),
            Point::new(500., 0.),
        ];
        let found = [None, Some(Point::new(10., 5.)), Some(Point::new(500., 50.))];
        let g = neighbour_guess(&refs, &found, 0, 20.0);
        assert!((g.y - 5.0).abs() < 1e-6, "{g:?}");
    }
}
