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
//! Every solve is `lkflow`, the project's copy of OpenCV's
//! `calcOpticalFlowPyrLK` (the same numbers, bit for bit:
//! `tests/anchored_exact.rs` runs this tracker against itself on OpenCV's
//! calls). The reference frame's pyramid and derivatives are computed once
//! per calibration and kept; each frame's pyramid is built once, and its
//! derivatives only around the windows solved from it: the backward check's
//! and the next frame's chained step's, mostly the same ones, computed
//! once. No error figures. It does not change `lk` (the paper path).
//!
//! In a batch (`pipeline::track_frames_split`: `smg track`, the benches) each
//! solve's points are split between the cores (`solve_split`): each
//! point's solve is its own, so the numbers are those of one thread, bit
//! for bit (`tests/anchored_batch.rs`). A live session solves on one.

use opencv::core::{Mat, Point2f, Size, TermCriteria, TermCriteria_Type, Vector};
use opencv::prelude::{MatTrait, VectorToVec};
use opencv::video;
use serde::{Deserialize, Serialize};

use super::exact::{F32, F64};
use super::lk::{build_pyramid_for, build_pyramid_with_derivatives, scharr_regions, ScharrScratch};
use super::lkflow;
use super::mapping::Point;
use super::params::LkParams;
pub use super::params::{Aggregate, ChainedGuess, KeyframeParams, OneEuroParams, RobustParams};

mod keyframes;
mod probe;
mod references;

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

/// What one frame of the anchored tracker did.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameStats {
    /// Points that passed the forward–backward check against the reference
    /// (on a frame the fallback probe sent back, `RobustParams::fallback_probe`:
    /// of the probed points).
    pub anchored: usize,
    /// Of those, found again from their neighbours' motion on this frame.
    pub refound: usize,
    /// Too few passed: frame-to-frame positions were used.
    pub fallback: bool,
}

/// Which Lucas–Kanade does the solving.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Solver {
    /// `lkflow` (the same arithmetic as OpenCV's) where the platform has
    /// it, on our pyramids with derivatives kept per frame; OpenCV's call
    /// elsewhere.
    Own,
    /// OpenCV's `calcOpticalFlowPyrLK` on OpenCV's pyramids with
    /// derivatives, with error figures, as this tracker did before it had
    /// its own: the reference `tests/anchored_exact.rs` compares `Own` with.
    OpenCv,
}

/// One frame as the tracker solves from and to it: its pyramid and, per
/// level, the Scharr derivatives LK reads around the points it starts
/// from. The reference frame's are computed whole, once per calibration;
/// a tracked frame's only around the points solved from it (the backward
/// check's, then the next frame's chained step's, which are mostly the
/// same windows: a window already computed on this frame is not computed
/// again).
struct Frame {
    /// The levels' images (`pyramid::build`: borders reflected).
    pyr: Vector<Mat>,
    /// The same levels, as `Mat` headers sharing `pyr`'s pixels.
    imgs: Vec<Mat>,
    /// Per level: CV_16SC2, inside a zero border of the window's size.
    derivs: Vec<Mat>,
    /// Per level: the regions `(x0, y0, x1, y1)` whose derivatives are
    /// this frame's (`whole`: all of them).
    valid: Vec<Vec<(i32, i32, i32, i32)>>,
    whole: bool,
    /// `Solver::OpenCv`: OpenCV's pyramid with derivatives.
    cv: Option<Vector<Mat>>,
}

impl Frame {
    /// The frame of pyramid `pyr`, with the derivative buffers of `reuse`
    /// where they fit (a frame of the same size that nobody reads any more).
    fn new(
        pyr: Vector<Mat>,
        reuse: Option<Vec<Mat>>,
        win: Size,
        solver: Solver,
        lk: &LkParams,
    ) -> opencv::Result<Self> {
        use opencv::prelude::MatTraitConst;
        let imgs: Vec<Mat> = pyr.iter().collect();
        let sizes = imgs
            .iter()
            .map(|m| m.size())
            .collect::<opencv::Result<Vec<_>>>()?;
        let fits = reuse.as_ref().is_some_and(|d| {
            d.len() == sizes.len() && d.iter().zip(&sizes).all(|(m, s)| m.size().ok() == Some(*s))
        });
        let derivs = match reuse {
            Some(d) if fits => d,
            _ => sizes
                .iter()
                .map(|sz| {
                    Mat::new_rows_cols_with_default(
                        sz.height + 2 * win.height,
                        sz.width + 2 * win.width,
                        opencv::core::CV_16SC2,
                        opencv::core::Scalar::all(0.0),
                    )?
                    .adjust_roi(
                        -win.height,
                        -win.height,
                        -win.width,
                        -win.width,
                    )
                })
                .collect::<opencv::Result<_>>()?,
        };
        let cv = match solver {
            Solver::Own if lkflow::available() => None,
            _ => Some(build_pyramid_with_derivatives(&imgs[0], lk)?),
        };
        Ok(Self {
            valid: vec![Vec::new(); imgs.len()],
            pyr,
            imgs,
            derivs,
            whole: false,
            cv,
        })
    }

    /// The derivatives of every level, whole (the reference frame).
    fn derive_all(&mut self, scratch: &mut ScharrScratch) -> opencv::Result<()> {
        use opencv::prelude::MatTraitConst;
        if self.cv.is_none() {
            for (img, d) in self.imgs.iter().zip(self.derivs.iter_mut()) {
                scharr_regions(img, d, &[(0, 0, img.cols(), img.rows())], scratch)?;
            }
        }
        self.whole = true;
        Ok(())
    }

    /// The derivatives around windows starting from `pts` at each of the
    /// first `levels` levels, where this frame does not have them yet.
    fn derive_around(
        &mut self,
        pts: &[Point2f],
        win: Size,
        levels: usize,
        regions: &mut Vec<(i32, i32, i32, i32)>,
        scratch: &mut ScharrScratch,
    ) -> opencv::Result<()> {
        if self.whole || self.cv.is_some() {
            return Ok(());
        }
        let (hx, hy) = ((win.width - 1) as f32 * 0.5, (win.height - 1) as f32 * 0.5);
        for level in 0..levels.min(self.imgs.len()) {
            // As LKTrackerInvoker (and `LkTracker`): the window's corner at
            // this level is floor(pt / 2^level - half); it reads win + 1
            // pixels from there (bilinear); one more each side.
            let scale = (1.0 / (1u32 << level) as f64) as f32;
            regions.clear();
            let valid = &self.valid[level];
            for p in pts {
                let x0 = (p.x * scale - hx).floor() as i32 - 1;
                let y0 = (p.y * scale - hy).floor() as i32 - 1;
                let r = (x0, y0, x0 + win.width + 3, y0 + win.height + 3);
                let inside =
                    |v: &(i32, i32, i32, i32)| v.0 <= r.0 && v.1 <= r.1 && v.2 >= r.2 && v.3 >= r.3;
                if !valid.iter().any(inside) && !regions.iter().any(inside) {
                    regions.push(r);
                }
            }
            if !regions.is_empty() {
                scharr_regions(&self.imgs[level], &mut self.derivs[level], regions, scratch)?;
                self.valid[level].extend_from_slice(regions);
            }
        }
        Ok(())
    }

    /// The pyramid's buffers and the derivative buffers, for a later frame.
    fn into_buffers(self) -> (Vector<Mat>, Vec<Mat>) {
        drop(self.imgs);
        (self.pyr, self.derivs)
    }
}

/// Buffers reused from solve to solve and frame to frame.
#[derive(Default)]
struct Work {
    solver: lkflow::Scratch,
    /// Split each solve's points between the threads of the rayon pool
    /// the caller runs in (`solve_split`; `AnchoredTracker::set_parallel`:
    /// batches only).
    parallel: bool,
    scharr: ScharrScratch,
    regions: Vec<(i32, i32, i32, i32)>,
    /// A retired frame's pyramid and derivative buffers.
    spare: Option<(Vector<Mat>, Vec<Mat>)>,
}

/// The anchored tracker (see the module docs).
pub struct AnchoredTracker {
    lk: LkParams,
    rp: RobustParams,
    solver: Solver,
    criteria: TermCriteria,
    win: Size,
    size: Size,
    reference_frame: Frame,
    ref_pts: Vec<Point2f>,
    /// The previous frame (`None`: the reference is the previous).
    prev: Option<Frame>,
    positions: Vec<Point>,
    ok: Vec<bool>,
    stats: FrameStats,
    refound_total: u64,
    /// The reference frame itself, kept for [`AnchoredTracker::snapshot`].
    reference: GrayFrame,
    work: Work,
    /// The other calibration poses' frames (`RobustParams::multi_reference`).
    extra: Vec<Reference>,
    /// Each point's motion on the last frame (`ChainedGuess::Predict`).
    motion: Vec<Point>,
    /// The fallback probe sent the last frame back (`probe`).
    sent_back: bool,
}

/// A calibration pose's frame as a further reference: its pyramid and
/// derivatives (whole, once), and where each point is on it (`None`: not
/// tracked there, never solved from it).
struct Reference {
    frame: Frame,
    pts: Vec<Option<Point2f>>,
    /// The frame itself, kept for [`AnchoredTracker::snapshot`].
    gray: GrayFrame,
    /// A keyframe (`RobustParams::keyframes`), not a calibration pose's:
    /// keyframes come after the poses in `AnchoredTracker::extra`.
    keyframe: bool,
}

/// One solve's output: positions and status per point.
type Solved = (Vec<Point2f>, Vec<bool>);

impl AnchoredTracker {
    /// Starts from `first` (the reference frame) with `points` on it.
    pub fn new(
        first: &Mat,
        points: &[Point],
        lk: &LkParams,
        rp: &RobustParams,
    ) -> opencv::Result<Self> {
        Self::with_solver(first, points, lk, rp, Solver::Own)
    }

    /// As `new`, solving with `solver` (`Solver::OpenCv`: the reference the
    /// exactness test compares with).
    pub fn with_solver(
        first: &Mat,
        points: &[Point],
        lk: &LkParams,
        rp: &RobustParams,
        solver: Solver,
    ) -> opencv::Result<Self> {
        use opencv::prelude::MatTraitConst;
        let criteria = TermCriteria::new(
            TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
            lk.max_iterations,
            lk.epsilon,
        )?;
        let win = Size::new(lk.win_size, lk.win_size);
        let mut work = Work::default();
        let mut reference_frame = Frame::new(build_pyramid_for(first, lk)?, None, win, solver, lk)?;
        reference_frame.derive_all(&mut work.scharr)?;
        let reference = GrayFrame::of(first)?;
        Ok(Self {
            lk: lk.clone(),
            rp: rp.clone(),
            solver,
            criteria,
            win,
            size: first.size()?,
            prev: None,
            reference_frame,
            ref_pts: points.iter().map(|p| pf(*p)).collect(),
            positions: points.to_vec(),
            ok: vec![true; points.len()],
            stats: FrameStats {
                anchored: points.len(),
                ..FrameStats::default()
            },
            refound_total: 0,
            reference,
            work,
            extra: Vec::new(),
            motion: vec![Point::new(0.0, 0.0); points.len()],
            sent_back: false,
        })
    }

    /// Adds `frame`, a calibration pose's, as a further reference with the
    /// points at `points` on it (those not `ok` are not solved from it).
    /// Used only when `RobustParams::multi_reference` is on.
    pub fn add_reference(
        &mut self,
        frame: &Mat,
        points: &[Point],
        ok: &[bool],
    ) -> opencv::Result<()> {
        let pts = points
            .iter()
            .zip(ok)
            .map(|(p, ok)| ok.then(|| pf(*p)))
            .collect();
        self.push_reference(frame, pts, false)
    }

    /// Whether each solve's points are split between two threads of the
    /// rayon pool the caller tracks in (`pipeline::track_frames` sets it
    /// for a batch; the same numbers, bit for bit). Off by default: a live
    /// session tracks on one thread.
    pub fn set_parallel(&mut self, on: bool) {
        self.work.parallel = on;
    }

    /// A retired frame's pyramid buffers (empty when there are none), for
    /// the caller to build a later frame's pyramid into
    /// (`lk::build_pyramid_into`) and give to `track_pyramid`: nobody reads
    /// them any more (the frame before the previous one). As `track` does.
    pub fn take_spare_pyramid(&mut self) -> Vector<Mat> {
        self.work
            .spare
            .as_mut()
            .map(|s| std::mem::take(&mut s.0))
            .unwrap_or_default()
    }

    /// Whether this tracker uses further references.
    pub fn multi_reference(&self) -> bool {
        self.rp.multi_reference
    }

    /// Further references held.
    pub fn extra_references(&self) -> usize {
        self.extra.len()
    }

    /// Anchored track of points `idx` from reference `r` (0: the primary,
    /// `k`: `extra[k - 1]`) starting at `guess`, with the forward–backward
    /// check; per point of `idx`, the position if it passed.
    fn anchored_from(
        &mut self,
        r: usize,
        cur: &mut Frame,
        idx: &[usize],
        guess: &[Point2f],
        levels: usize,
    ) -> opencv::Result<Vec<Option<Point>>> {
        let cfg = (&self.lk, self.criteria, self.win);
        let (frame, pts): (&mut Frame, Vec<Point2f>) = if r == 0 {
            (
                &mut self.reference_frame,
                idx.iter().map(|&i| self.ref_pts[i]).collect(),
            )
        } else {
            let e = &mut self.extra[r - 1];
            (
                &mut e.frame,
                idx.iter()
                    .map(|&i| e.pts[i].expect("only valid points"))
                    .collect(),
            )
        };
        let g: Vec<Point2f> = idx.iter().map(|&i| guess[i]).collect();
        let (a, st_a) =
            Self::solve_levels(&mut self.work, cfg, frame, cur, &pts, Some(&g), levels)?;
        let size = self.size;
        let fwd = forward_passed(&a, &st_a, |q| inside_image(size, q));
        let b = Self::backward(&mut self.work, cfg, cur, frame, &a, &fwd)?;
        Ok(fb_checked(&self.rp, &pts, &a, &b))
    }

    /// The backward check's solve from `cur` to `frame` for the points
    /// `a[k]` whose forward solve can pass (`fwd`, `forward_passed`): per
    /// point, where it came back to (`None`: not solved, or lost). The
    /// others fail the check whatever their backward track, so theirs is
    /// not made (each point's solve is its own: the rest come out the same).
    fn backward(
        work: &mut Work,
        cfg: (&LkParams, TermCriteria, Size),
        cur: &mut Frame,
        frame: &Frame,
        a: &[Point2f],
        fwd: &[usize],
    ) -> opencv::Result<Vec<Option<Point2f>>> {
        let mut out = vec![None; a.len()];
        if fwd.is_empty() {
            return Ok(out);
        }
        let from: Vec<Point2f> = fwd.iter().map(|&k| a[k]).collect();
        let (b, st_b) = Self::solve(work, cfg, cur, frame, &from, None)?;
        for (j, &k) in fwd.iter().enumerate() {
            out[k] = st_b[j].then_some(b[j]);
        }
        Ok(out)
    }

    /// The references in the order they are tried: nearest first, by the
    /// median distance from `guess` of the points on them.
    fn reference_order(&self, guess: &[Point2f]) -> Vec<usize> {
        let d = |pts: &mut dyn Iterator<Item = Option<Point2f>>| -> f64 {
            let v: Vec<f64> = pts
                .zip(guess)
                .filter_map(|(p, g)| p.map(|p| ((p.x - g.x).hypot(p.y - g.y)) as f64))
                .collect();
            if v.is_empty() {
                f64::INFINITY
            } else {
                quantile(&v, 0.5)
            }
        };
        let mut ds = vec![(d(&mut self.ref_pts.iter().map(|p| Some(*p))), 0usize)];
        for (k, e) in self.extra.iter().enumerate() {
            ds.push((d(&mut e.pts.iter().copied()), k + 1));
        }
        if self.rp.keyframes.is_some_and(|k| k.poses_first) {
            // Keyframes after every pose (`KeyframeParams::poses_first`).
            for (d, r) in &mut ds {
                if *r > 0 && self.extra[*r - 1].keyframe {
                    *d += 1e9;
                }
            }
        }
        if self.rp.keyframes.is_some_and(|k| k.neutral_first) {
            ds[0].0 = f64::NEG_INFINITY;
        }
        ds.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        ds.into_iter().map(|(_, r)| r).collect()
    }

    /// The one-reference anchored track with re-finding (the default).
    fn anchored_single(
        &mut self,
        cur: &mut Frame,
        guess: &[Point2f],
        refs: &[Point],
    ) -> opencv::Result<(Vec<Option<Point>>, Vec<bool>)> {
        let first = self.rp.guess_levels();
        let n = guess.len();
        let mut acc = match self.rp.probe_stride(self.stats.fallback) {
            None => self.anchored_from(0, cur, &(0..n).collect::<Vec<_>>(), guess, first)?,
            Some(k) => {
                // The fallback probe (`probe`): every k-th point first.
                let (probed, rest): (Vec<usize>, Vec<usize>) =
                    (0..n).partition(|&i| probe::probed(i, k));
                let mut acc = vec![None; n];
                for (&i, a) in probed
                    .iter()
                    .zip(self.anchored_from(0, cur, &probed, guess, first)?)
                {
                    acc[i] = a;
                }
                let passed = acc.iter().flatten().count();
                if !self.rp.probe_could_pass(passed, probed.len(), n) {
                    self.sent_back = true;
                    return Ok((acc, vec![false; n]));
                }
                if !rest.is_empty() {
                    for (&i, a) in rest
                        .iter()
                        .zip(self.anchored_from(0, cur, &rest, guess, first)?)
                    {
                        acc[i] = a;
                    }
                }
                acc
            }
        };
        let mut refound = vec![false; n];
        let passed = acc.iter().flatten().count();
        if self.rp.refind && passed >= self.rp.min_anchored && passed < n {
            let guess2: Vec<Point2f> = (0..n)
                .map(|i| match acc[i] {
                    Some(p) => pf(p),
                    None => pf(neighbour_guess(refs, &acc, i, self.rp.neighbour_sigma_px)),
                })
                .collect();
            // Only the rejected points are solved again: each point's
            // solve is its own (LK's arithmetic per point does not depend
            // on the others), so the passed ones would come out as they
            // are, and are not used anyway.
            let failed: Vec<usize> = (0..n).filter(|&i| acc[i].is_none()).collect();
            let again = self.anchored_from(0, cur, &failed, &guess2, usize::MAX)?;
            for (&i, g) in failed.iter().zip(again) {
                if g.is_some() {
                    acc[i] = g;
                    refound[i] = true;
                }
            }
        }
        Ok((acc, refound))
    }

    /// Every calibration pose a reference: each point from the nearest
    /// reference that has it, then those that failed from the next, and
    /// so on; then re-finding from the nearest, as `step` does with one.
    fn anchored_multi(
        &mut self,
        cur: &mut Frame,
        guess: &[Point2f],
    ) -> opencv::Result<(Vec<Option<Point>>, Vec<bool>)> {
        let n = guess.len();
        let order = self.reference_order(guess);
        let has = |t: &Self, r: usize, i: usize| r == 0 || t.extra[r - 1].pts[i].is_some();
        let mut acc: Vec<Option<Point>> = vec![None; n];
        // Each point from the references in `order` until one passes, for
        // the points `take` picks.
        let through = |t: &mut Self,
                       cur: &mut Frame,
                       acc: &mut Vec<Option<Point>>,
                       take: &dyn Fn(usize) -> bool|
         -> opencv::Result<()> {
            for &r in &order {
                let idx: Vec<usize> = (0..n)
                    .filter(|&i| take(i) && acc[i].is_none() && has(t, r, i))
                    .collect();
                if idx.is_empty() {
                    continue;
                }
                let got = t.anchored_from(r, cur, &idx, guess, t.rp.guess_levels())?;
                for (&i, g) in idx.iter().zip(got) {
                    acc[i] = g;
                }
            }
            Ok(())
        };
        match self.rp.probe_stride(self.stats.fallback) {
            None => through(self, cur, &mut acc, &|_| true)?,
            Some(k) => {
                // The fallback probe (`probe`): every k-th point first, each
                // through the references as it would be with the others.
                through(self, cur, &mut acc, &|i| probe::probed(i, k))?;
                let probed = (0..n).filter(|&i| probe::probed(i, k)).count();
                let passed = acc.iter().flatten().count();
                if !self.rp.probe_could_pass(passed, probed, n) {
                    self.sent_back = true;
                    return Ok((acc, vec![false; n]));
                }
                through(self, cur, &mut acc, &|i| !probe::probed(i, k))?;
            }
        }
        let mut refound = vec![false; n];
        let passed = acc.iter().flatten().count();
        if self.rp.refind && passed >= self.rp.min_anchored && passed < n {
            let refs: Vec<Point> = self.ref_pts.iter().copied().map(pt).collect();
            let near = order[0];
            let idx: Vec<usize> = (0..n)
                .filter(|&i| acc[i].is_none() && has(self, near, i))
                .collect();
            let guess2: Vec<Point2f> = (0..n)
                .map(|i| match acc[i] {
                    Some(p) => pf(p),
                    None => pf(neighbour_guess(&refs, &acc, i, self.rp.neighbour_sigma_px)),
                })
                .collect();
            let again = self.anchored_from(near, cur, &idx, &guess2, usize::MAX)?;
            for (&i, g) in idx.iter().zip(again) {
                if g.is_some() {
                    acc[i] = g;
                    refound[i] = true;
                }
            }
        }
        Ok((acc, refound))
    }

    /// Tracks the points into `next`: its pyramid is built into a retired
    /// frame's buffers.
    pub fn track(&mut self, next: &Mat) -> opencv::Result<&[Point]> {
        let mut pyr = self.take_spare_pyramid();
        super::pyramid::build(next, self.win, self.lk.max_level, &mut pyr)?;
        self.track_pyramid(pyr)
    }

    /// LK from `from` to `to` for `pts` (starting at `guess` where given):
    /// positions and status. No error figures: nothing reads them (OpenCV
    /// clears a point's status with them when its final window lies wholly
    /// past the image's edge; such a point fails `inside` or the
    /// forward–backward distance anyway).
    #[allow(clippy::too_many_arguments)]
    fn solve(
        work: &mut Work,
        solver_cfg: (&LkParams, TermCriteria, Size),
        from: &mut Frame,
        to: &Frame,
        pts: &[Point2f],
        guess: Option<&[Point2f]>,
    ) -> opencv::Result<Solved> {
        Self::solve_levels(work, solver_cfg, from, to, pts, guess, usize::MAX)
    }

    /// As `solve`, on the finest `max_levels` levels at most.
    #[allow(clippy::too_many_arguments)]
    fn solve_levels(
        work: &mut Work,
        solver_cfg: (&LkParams, TermCriteria, Size),
        from: &mut Frame,
        to: &Frame,
        pts: &[Point2f],
        guess: Option<&[Point2f]>,
        max_levels: usize,
    ) -> opencv::Result<Solved> {
        let (lk, criteria, win) = solver_cfg;
        if let (Some(a), Some(b)) = (&from.cv, &to.cv) {
            let mut lk = lk.clone();
            let top = i32::try_from(max_levels.max(1) - 1).unwrap_or(i32::MAX);
            lk.max_level = lk.max_level.min(top);
            return opencv_lk(a, b, pts, guess, &lk, criteria, win);
        }
        let levels = solve_levels_of(from, to, lk, max_levels);
        from.derive_around(pts, win, levels, &mut work.regions, &mut work.scharr)?;
        solve_split(
            &mut work.solver,
            work.parallel,
            solver_cfg,
            from,
            to,
            pts,
            guess,
            levels,
        )
    }

    fn inside(&self, q: Point2f) -> bool {
        inside_image(self.size, q)
    }

    /// As `track`, with the frame's pyramid built by `lk::build_pyramid_for`
    /// (images only); the tracker keeps it as the previous frame, and
    /// builds a later frame's pyramid into its buffers, so nobody else may
    /// still read it.
    pub fn track_pyramid(&mut self, pyr: Vector<Mat>) -> opencv::Result<&[Point]> {
        use opencv::prelude::MatTraitConst;
        if pyr.len() != self.reference_frame.imgs.len() || pyr.get(0)?.size()? != self.size {
            return Err(opencv::Error::new(
                opencv::core::StsUnmatchedSizes,
                "frame size changed during tracking",
            ));
        }
        let reuse = self.work.spare.take().map(|s| s.1);
        let mut cur = Frame::new(pyr, reuse, self.win, self.solver, &self.lk)?;
        let result = self.step(&mut cur);
        // The frame before is retired: its buffers serve a later frame.
        if let Some(old) = self.prev.replace(cur) {
            self.work.spare = Some(old.into_buffers());
        }
        result?;
        Ok(&self.positions)
    }

    fn step(&mut self, cur: &mut Frame) -> opencv::Result<()> {
        let n = self.positions.len();
        if n == 0 {
            return Ok(());
        }
        let predict = self.rp.anchor && self.rp.chained == ChainedGuess::Predict;
        let before = if predict {
            self.positions.clone()
        } else {
            Vec::new()
        };
        let mut f2f = if predict {
            None
        } else {
            Some(self.chained(cur)?)
        };
        let mut stats = FrameStats::default();
        self.sent_back = false;
        if !self.rp.anchor {
            // Frame-to-frame only (the paper's motion, with re-tracking of
            // points it lost from their last position).
            let f2f = f2f.as_ref().expect("solved unless predicting");
            for (i, f) in f2f.iter().enumerate() {
                if let Some(p) = f {
                    self.positions[i] = *p;
                }
                self.ok[i] = f.is_some();
            }
        } else {
            let guess: Vec<Point2f> = match &f2f {
                Some(f2f) => (0..n)
                    .map(|i| pf(f2f[i].unwrap_or(self.positions[i])))
                    .collect(),
                None => (0..n)
                    .map(|i| {
                        let (p, m) = (self.positions[i], self.motion[i]);
                        pf(Point::new(p.x + m.x, p.y + m.y))
                    })
                    .collect(),
            };
            let refs: Vec<Point> = self.ref_pts.iter().copied().map(pt).collect();
            let (acc, refound) = if (self.rp.multi_reference || self.rp.keyframes.is_some())
                && !self.extra.is_empty()
            {
                self.anchored_multi(cur, &guess)?
            } else {
                self.anchored_single(cur, &guess, &refs)?
            };
            let passed = acc.iter().flatten().count();
            let enough = passed >= self.rp.min_anchored
                && passed as f64 >= self.rp.min_anchored_frac * n as f64;
            stats.anchored = passed;
            stats.refound = refound.iter().filter(|r| **r).count();
            if enough {
                if self.rp.keyframes.is_some() {
                    self.keep_keyframe(cur, &acc)?;
                }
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
                if f2f.is_none() {
                    f2f = Some(self.chained(cur)?);
                }
                let f2f = f2f.as_ref().expect("solved just now");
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
        if predict {
            for (m, (p, b)) in self
                .motion
                .iter_mut()
                .zip(self.positions.iter().zip(&before))
            {
                *m = Point::new(p.x - b.x, p.y - b.y);
            }
        }
        Ok(())
    }

    /// The frame-to-frame track from the previous frame into `cur` (step 1;
    /// `ChainedGuess::Levels`: on the finest levels only): per point, its
    /// position if it was tracked and is inside the image.
    fn chained(&mut self, cur: &Frame) -> opencv::Result<Vec<Option<Point>>> {
        let prev: Vec<Point2f> = self.positions.iter().map(|p| pf(*p)).collect();
        let cfg = (&self.lk, self.criteria, self.win);
        let levels = match self.rp.chained {
            ChainedGuess::Levels(n) if self.rp.anchor => n as usize,
            _ => usize::MAX,
        };
        let from = self.prev.as_mut().unwrap_or(&mut self.reference_frame);
        let (f, st_f) = Self::solve_levels(&mut self.work, cfg, from, cur, &prev, None, levels)?;
        Ok((0..prev.len())
            .map(|i| (st_f[i] && self.inside(f[i])).then(|| pt(f[i])))
            .collect())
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
    /// Whether the fallback probe (`RobustParams::fallback_probe`) sent
    /// the last frame back to the frame-to-frame positions, only the
    /// probed points solved from the reference.
    pub fn sent_back(&self) -> bool {
        self.sent_back
    }
    /// Points re-found since the start.
    pub fn refound_total(&self) -> u64 {
        self.refound_total
    }
}

/// The points of a forward solve from a reference (`a`, `st`) that can
/// pass the check: tracked, and inside the image. Only these are solved
/// back (`AnchoredTracker::backward`).
fn forward_passed(a: &[Point2f], st: &[bool], inside: impl Fn(Point2f) -> bool) -> Vec<usize> {
    (0..a.len()).filter(|&k| st[k] && inside(a[k])).collect()
}

/// Whether `q` is a position inside an image of `size` (finite, within
/// the first and the last pixel's centre).
fn inside_image(size: Size, q: Point2f) -> bool {
    let (w, h) = (size.width as f32, size.height as f32);
    q.x.is_finite()
        && q.y.is_finite()
        && q.x >= 0.0
        && q.y >= 0.0
        && q.x <= w - 1.0
        && q.y <= h - 1.0
}

/// The forward–backward check (step 3): per point solved from `from[k]`
/// to `a[k]` and back to `b[k]` (`None`: not solved back, or lost), the
/// position if it came back within the tolerance.
fn fb_checked(
    rp: &RobustParams,
    from: &[Point2f],
    a: &[Point2f],
    b: &[Option<Point2f>],
) -> Vec<Option<Point>> {
    (0..a.len())
        .map(|k| {
            let (ak, rk) = (a[k], from[k]);
            let pass = b[k].is_some_and(|bk| {
                let fb = ((bk.x - rk.x).powi(2) + (bk.y - rk.y).powi(2)).sqrt() as f64;
                fb.is_finite() && fb <= rp.fb_tolerance(rk, ak)
            });
            pass.then(|| Point::new(ak.x as f64, ak.y as f64))
        })
        .collect()
}

/// The levels a solve from `from` to `to` uses (`max_levels` at most).
fn solve_levels_of(from: &Frame, to: &Frame, lk: &LkParams, max_levels: usize) -> usize {
    from.imgs
        .len()
        .min(to.imgs.len())
        .min(lk.max_level.max(0) as usize + 1)
        .min(max_levels.max(1))
}

/// `lkflow` from `from` to `to` on the finest `levels` levels, `from`'s
/// derivatives being there already around `pts` (`Frame::derive_around`).
fn solve_derived(
    scratch: &mut lkflow::Scratch,
    solver_cfg: (&LkParams, TermCriteria, Size),
    from: &Frame,
    to: &Frame,
    pts: &[Point2f],
    guess: Option<&[Point2f]>,
    levels: usize,
) -> opencv::Result<Solved> {
    let (lk, criteria, win) = solver_cfg;
    let w = (win.width, win.height);
    let lv = (0..levels)
        .map(|l| lkflow::Level::new(&from.imgs[l], &from.derivs[l], &to.imgs[l], w))
        .collect::<opencv::Result<Vec<_>>>()?;
    let s = lkflow::Settings::new(
        w,
        criteria.max_count,
        criteria.epsilon,
        lk.min_eig_threshold,
    );
    let (mut next, mut status) = (Vec::new(), Vec::new());
    lkflow::calc_from(&lv, pts, guess, &mut next, &mut status, &s, scratch)?;
    Ok((next, status))
}

/// Points below which a solve is not split (`solve_split`): the hand-over
/// to another thread costs about what a few points' solves do.
const MIN_SPLIT: usize = 6;

/// As `solve_derived`; when `parallel` (`Work::parallel`) and inside a
/// rayon pool, the points are halved, and halved again down to fewer than
/// `MIN_SPLIT`, each second half left for another of the pool's threads to
/// take up while this one solves the first (or for this one after its
/// own, if nobody did): a thread busy elsewhere for part of the solve (the
/// next frame's pyramid) still takes its share of what is left. Each
/// point's solve reads nothing of the others, so the pieces put together
/// are, bit for bit, the whole solved at once.
#[allow(clippy::too_many_arguments)]
fn solve_split(
    scratch: &mut lkflow::Scratch,
    parallel: bool,
    solver_cfg: (&LkParams, TermCriteria, Size),
    from: &Frame,
    to: &Frame,
    pts: &[Point2f],
    guess: Option<&[Point2f]>,
    levels: usize,
) -> opencv::Result<Solved> {
    if !parallel || pts.len() < MIN_SPLIT || rayon::current_thread_index().is_none() {
        return solve_derived(scratch, solver_cfg, from, to, pts, guess, levels);
    }
    let h = pts.len() / 2;
    let (g1, g2) = match guess {
        Some(g) => (Some(&g[..h]), Some(&g[h..])),
        None => (None, None),
    };
    let (a, b) = rayon::join(
        || solve_split(scratch, true, solver_cfg, from, to, &pts[..h], g1, levels),
        || {
            let mut own = lkflow::Scratch::default();
            solve_split(&mut own, true, solver_cfg, from, to, &pts[h..], g2, levels)
        },
    );
    let ((mut next, mut status), (next2, status2)) = (a?, b?);
    next.extend(next2);
    status.extend(status2);
    Ok((next, status))
}

/// OpenCV's `calcOpticalFlowPyrLK` on pyramids with derivatives, with
/// error figures (`Solver::OpenCv`).
fn opencv_lk(
    from: &Vector<Mat>,
    to: &Vector<Mat>,
    pts: &[Point2f],
    guess: Option<&[Point2f]>,
    lk: &LkParams,
    criteria: TermCriteria,
    win: Size,
) -> opencv::Result<Solved> {
    let pts: Vector<Point2f> = pts.iter().copied().collect();
    let mut next: Vector<Point2f> = guess
        .map(|g| g.iter().copied().collect())
        .unwrap_or_default();
    let (mut status, mut err) = (Vector::<u8>::new(), Vector::<f32>::new());
    video::calc_optical_flow_pyr_lk(
        from,
        to,
        &pts,
        &mut next,
        &mut status,
        &mut err,
        win,
        lk.max_level,
        criteria,
        if guess.is_some() {
            video::OPTFLOW_USE_INITIAL_FLOW
        } else {
            0
        },
        lk.min_eig_threshold,
    )?;
    Ok((next.to_vec(), status.iter().map(|s| s != 0).collect()))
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
    /// `ChainedGuess::Predict` only: each point's motion on the last
    /// frame `[dx, dy]`, px (absent otherwise, and in states written before
    /// it existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion: Option<Vec<[F64; 2]>>,
    /// `RobustParams::multi_reference` only: per further reference (the
    /// other calibration poses' frames, saved beside the reference frame),
    /// per point, its position `[x, y]` on that frame, or `null` where it
    /// is not solved from it. Absent when there are none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub extra_references: Vec<Vec<Option<[F32; 2]>>>,
    /// `RobustParams::keyframes` only: how many of `extra_references`, the
    /// last ones, are keyframes made while tracking (the rest are
    /// calibration poses'). Absent when none.
    #[serde(default, skip_serializing_if = "is_zero_count")]
    pub keyframes: usize,
}

fn is_zero_count(n: &usize) -> bool {
    *n == 0
}

/// An anchored tracker's state with its reference frame.
#[derive(Debug, Clone, PartialEq)]
pub struct AnchoredSnapshot {
    pub reference: GrayFrame,
    pub state: AnchoredState,
    /// The further references' frames (`RobustParams::multi_reference`),
    /// in the order of `state.extra_references`.
    pub extra: Vec<GrayFrame>,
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
                previous_is_reference: self.prev.is_none(),
                stats: self.stats,
                refound_total: self.refound_total,
                motion: (self.rp.chained == ChainedGuess::Predict)
                    .then(|| self.motion.iter().map(|p| [F64(p.x), F64(p.y)]).collect()),
                extra_references: self.saved_references(),
                keyframes: self.keyframes(),
            },
            extra: self.extra.iter().map(|r| r.gray.clone()).collect(),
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
        Self::from_snapshot_with(state, reference, &[], previous, lk, rp)
    }

    /// As `from_snapshot`, with `extra` the further references' frames
    /// (`AnchoredSnapshot::extra`; as many as `state.extra_references`).
    pub fn from_snapshot_with(
        state: &AnchoredState,
        reference: &Mat,
        extra: &[Mat],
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
                Some(build_pyramid_for(p, lk)?)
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
        t.motion = match &state.motion {
            Some(m) if m.len() != n => {
                return bad(
                    "motion",
                    format!("{} entries for {n} reference points", m.len()),
                )
            }
            Some(m) => m.iter().map(|[x, y]| Point::new(x.0, y.0)).collect(),
            None => vec![Point::new(0.0, 0.0); n],
        };
        t.stats = state.stats;
        t.refound_total = state.refound_total;
        t.restore_references(state, extra)?;
        if let Some(pyr) = previous {
            t.prev = Some(Frame::new(pyr, None, t.win, t.solver, lk)?);
        }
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
