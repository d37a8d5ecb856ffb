//! Frame-to-frame pyramidal Lucas–Kanade tracking (§III-B, OpenCV
//! `calcOpticalFlowPyrLK`) with per-point status.
//!
//! Each frame's image pyramid is built once (`buildOpticalFlowPyramid`) and
//! kept as the "previous" pyramid for the next frame, where a plain
//! `calcOpticalFlowPyrLK(prev_img, next_img, ...)` call (as in the paper's
//! Python) builds both pyramids on every frame. LK needs the previous
//! image's Scharr derivatives only in the window around each point (they are
//! fixed while the window in the next image moves), so instead of filtering
//! every pyramid level whole, [`scharr_region`] computes them, with OpenCV's
//! own integer arithmetic and borders, only where the points' windows are,
//! into persistent derivative images handed to `calcOpticalFlowPyrLK` as a
//! pyramid "with derivatives". Lucas–Kanade itself is `lkflow`, our copy of
//! OpenCV's solver (the same arithmetic), where the platform has it. The
//! results are those of the plain call, bit for bit (tested), for a
//! fraction of the work. `LkTracker::track_batch` tracks frames already in
//! memory with the points in groups on threads of their own.
//!
//! A point that LK loses, or that leaves the image, stays lost: frame-to-frame
//! flow has no way to find it again. This module neither chooses the points
//! nor maps them to a cursor.

use opencv::core::{
    Mat, Point2f, Size, TermCriteria, TermCriteria_Type, Vector, BORDER_CONSTANT,
    BORDER_REFLECT_101,
};
use opencv::prelude::*;
use opencv::video;
use std::sync::mpsc::sync_channel;

use super::lkflow;
use super::mapping::Point;
use super::params::LkParams;

/// Tracks a fixed set of points through a sequence of frames.
pub struct LkTracker {
    params: LkParams,
    cfg: LkConfig,
    /// The previous frame's pyramid: images only.
    prev_pyramid: Vector<Mat>,
    next_pyramid: Vector<Mat>,
    /// All the points, tracked on the calling thread (`track_batch` splits
    /// them into groups on threads of their own for a batch, then puts
    /// them back here).
    group: LkGroup,
}

/// What every group's step reads besides the pyramids.
#[derive(Clone, Copy)]
struct LkConfig {
    win: Size,
    max_level: i32,
    criteria: TermCriteria,
    min_eig_threshold: f64,
    size: Size,
}

/// One group of points with the buffers its Lucas–Kanade call needs. LK
/// tracks every point on its own (nothing in one point's computation
/// depends on another's), so a point's result does not depend on the group
/// it is in.
struct LkGroup {
    cfg: LkConfig,
    /// `[img0, deriv0, img1, deriv1, ...]` as `calcOpticalFlowPyrLK` takes a
    /// pyramid with derivatives: the images are the previous frame's, the
    /// derivative images (CV_16SC2, zero border of the window size) are
    /// persistent and valid around this group's previous points only.
    prev_with_derivs: Vector<Mat>,
    regions: Vec<(i32, i32, i32, i32)>,
    scratch: ScharrScratch,
    /// Always the positions as f32 (lost points: where last seen).
    prev_pts: Vec<Point2f>,
    next_pts: Vec<Point2f>,
    status_buf: Vec<bool>,
    solver: lkflow::Scratch,
    ok: Vec<bool>,
    positions: Vec<Point>,
}

impl LkGroup {
    /// A group of `points` (with their status `ok` and, as f32, `prev_pts`),
    /// with derivative images laid out for the levels of `pyramid`.
    fn new(
        cfg: LkConfig,
        points: &[Point],
        ok: &[bool],
        prev_pts: Vec<Point2f>,
        pyramid: &Vector<Mat>,
    ) -> opencv::Result<Self> {
        // As buildOpticalFlowPyramid lays them out with derivatives: each
        // level's derivative image inside a zero (BORDER_CONSTANT) border of
        // the window size. They are filled where the points are, step by
        // step; the border stays zero.
        let mut prev_with_derivs = Vector::new();
        for img in pyramid.iter() {
            let sz = img.size()?;
            let (bx, by) = (cfg.win.width, cfg.win.height);
            let deriv = Mat::new_rows_cols_with_default(
                sz.height + 2 * by,
                sz.width + 2 * bx,
                opencv::core::CV_16SC2,
                opencv::core::Scalar::all(0.0),
            )?
            .adjust_roi(-by, -by, -bx, -bx)?;
            prev_with_derivs.push(img);
            prev_with_derivs.push(deriv);
        }
        Ok(Self {
            cfg,
            prev_with_derivs,
            regions: Vec::new(),
            scratch: ScharrScratch::default(),
            prev_pts,
            next_pts: Vec::new(),
            status_buf: Vec::new(),
            solver: lkflow::Scratch::default(),
            ok: ok.to_vec(),
            positions: points.to_vec(),
        })
    }

    /// Derivatives of the previous pyramid around this group's points, one
    /// `calcOpticalFlowPyrLK` call, then the points' new positions and
    /// status.
    fn step(&mut self, prev: &Vector<Mat>, next: &Vector<Mat>) -> opencv::Result<()> {
        if self.prev_pts.is_empty() {
            return Ok(());
        }
        if next.len() != prev.len() {
            return Err(opencv::Error::new(
                opencv::core::StsUnmatchedSizes,
                "frame size changed during tracking",
            ));
        }
        let cfg = self.cfg;
        self.fill_derivs(prev)?;
        self.solve(next)?;
        let (w, h) = (cfg.size.width as f32, cfg.size.height as f32);
        for i in 0..self.ok.len() {
            let q = self.next_pts[i];
            let inside = q.x >= 0.0 && q.y >= 0.0 && q.x <= w - 1.0 && q.y <= h - 1.0;
            if self.ok[i] && (!self.status_buf[i] || !inside || !q.x.is_finite()) {
                self.ok[i] = false;
            }
            if self.ok[i] {
                self.positions[i] = Point::new(q.x as f64, q.y as f64);
            } else {
                // A lost point stays where it was last seen; LK keeps
                // being asked about it, harmlessly, so indices stay put.
                let last = self.positions[i];
                self.next_pts[i] = Point2f::new(last.x as f32, last.y as f32);
            }
        }
        std::mem::swap(&mut self.prev_pts, &mut self.next_pts);
        Ok(())
    }

    /// `calcOpticalFlowPyrLK(prev_with_derivs, next, prev_pts)` into
    /// `next_pts` and `status_buf`: our copy of OpenCV's solver where there
    /// is one (the same numbers), else OpenCV's call.
    fn solve(&mut self, next: &Vector<Mat>) -> opencv::Result<()> {
        let cfg = self.cfg;
        let levels = (self.prev_with_derivs.len() / 2)
            .min(next.len())
            .min(cfg.max_level.max(0) as usize + 1);
        if lkflow::available() {
            let win = (cfg.win.width, cfg.win.height);
            let mats: Vec<(Mat, Mat, Mat)> = (0..levels)
                .map(|l| {
                    Ok((
                        self.prev_with_derivs.get(2 * l)?,
                        self.prev_with_derivs.get(2 * l + 1)?,
                        next.get(l)?,
                    ))
                })
                .collect::<opencv::Result<_>>()?;
            let lv = mats
                .iter()
                .map(|(i, d, j)| lkflow::Level::new(i, d, j, win))
                .collect::<opencv::Result<Vec<_>>>()?;
            let settings = lkflow::Settings::new(
                win,
                cfg.criteria.max_count,
                cfg.criteria.epsilon,
                cfg.min_eig_threshold,
            );
            lkflow::calc(
                &lv,
                &self.prev_pts,
                &mut self.next_pts,
                &mut self.status_buf,
                &settings,
                &mut self.solver,
            )?;
            return Ok(());
        }
        let prev: Vector<Point2f> = self.prev_pts.iter().copied().collect();
        let mut nxt = Vector::<Point2f>::new();
        let mut status = Vector::<u8>::new();
        video::calc_optical_flow_pyr_lk(
            &self.prev_with_derivs,
            next,
            &prev,
            &mut nxt,
            &mut status,
            // No error figures: OpenCV would compute each point's mean
            // residual at level 0 (a pass over its window) for nothing.
            // Without them it skips one check too, of a window wholly past
            // the image's edge, which the caller's `inside` catches anyway.
            &mut opencv::core::no_array(),
            cfg.win,
            cfg.max_level,
            cfg.criteria,
            0,
            cfg.min_eig_threshold,
        )?;
        self.next_pts = nxt.to_vec();
        self.status_buf = status.iter().map(|s| s != 0).collect();
        Ok(())
    }

    /// Puts the previous pyramid's images into `prev_with_derivs` and
    /// computes their derivatives around every previous point of the group
    /// at every level (lost points too: LK is still asked about them).
    fn fill_derivs(&mut self, prev_pyramid: &Vector<Mat>) -> opencv::Result<()> {
        let win = self.cfg.win;
        let half = (win.width - 1) as f32 * 0.5;
        if self.prev_with_derivs.len() != 2 * prev_pyramid.len() {
            return Err(opencv::Error::new(
                opencv::core::StsUnmatchedSizes,
                "frame size changed during tracking",
            ));
        }
        for level in 0..prev_pyramid.len() {
            let img = prev_pyramid.get(level)?;
            let mut deriv = self.prev_with_derivs.get(2 * level + 1)?;
            if deriv.size()? != img.size()? {
                return Err(opencv::Error::new(
                    opencv::core::StsUnmatchedSizes,
                    "frame size changed during tracking",
                ));
            }
            // As LKTrackerInvoker: the window's top-left corner at this level
            // is floor(pt / 2^level - half); it reads win+1 pixels from there
            // (bilinear). One pixel more each side covers rounding.
            let scale = (1.0 / (1u32 << level) as f64) as f32;
            self.regions.clear();
            for p in self.prev_pts.iter() {
                let x0 = (p.x * scale - half).floor() as i32 - 1;
                let y0 = (p.y * scale - half).floor() as i32 - 1;
                let (x1, y1) = (x0 + win.width + 3, y0 + win.height + 3);
                self.regions.push((x0, y0, x1, y1));
            }
            scharr_regions(&img, &mut deriv, &self.regions, &mut self.scratch)?;
            self.prev_with_derivs.set(2 * level, img)?;
        }
        Ok(())
    }
}

/// Per frame of a batch: every point's position and status.
pub type BatchFrame = (Vec<Point>, Vec<bool>);

impl LkTracker {
    /// Starts tracking `points` from `first`, an 8-bit grayscale frame.
    pub fn new(first: &Mat, points: &[Point], params: &LkParams) -> opencv::Result<Self> {
        let criteria = TermCriteria::new(
            TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
            params.max_iterations,
            params.epsilon,
        )?;
        let cfg = LkConfig {
            win: Size::new(params.win_size, params.win_size),
            max_level: params.max_level,
            criteria,
            min_eig_threshold: params.min_eig_threshold,
            size: first.size()?,
        };
        let mut prev_pyramid = Vector::new();
        build_pyramid(first, &mut prev_pyramid, cfg.win, params.max_level)?;
        let ok = vec![true; points.len()];
        let prev_pts = points
            .iter()
            .map(|p| Point2f::new(p.x as f32, p.y as f32))
            .collect();
        let group = LkGroup::new(cfg, points, &ok, prev_pts, &prev_pyramid)?;
        Ok(Self {
            params: params.clone(),
            cfg,
            prev_pyramid,
            next_pyramid: Vector::new(),
            group,
        })
    }

    /// Tracks the points into `next` and returns their positions; see `ok`
    /// for which are still tracked.
    pub fn track(&mut self, next: &Mat) -> opencv::Result<&[Point]> {
        let mut pyr = std::mem::take(&mut self.next_pyramid);
        build_pyramid(next, &mut pyr, self.cfg.win, self.params.max_level)?;
        self.track_pyramid(pyr)
    }

    /// As `track`, with the next frame's pyramid already built by
    /// `build_pyramid_for` (on another thread, say): the pyramid is kept as
    /// the previous one for the frame after, and then `track` builds a later
    /// frame's pyramid into its buffers, so it must be one nobody else reads.
    pub fn track_pyramid(&mut self, next_pyramid: Vector<Mat>) -> opencv::Result<&[Point]> {
        self.next_pyramid = next_pyramid;
        if !self.group.positions.is_empty() {
            if self.next_pyramid.len() != self.prev_pyramid.len() {
                return Err(opencv::Error::new(
                    opencv::core::StsUnmatchedSizes,
                    "frame size changed during tracking",
                ));
            }
            self.group.step(&self.prev_pyramid, &self.next_pyramid)?;
        }
        // The pyramid just used is the previous one for the next frame.
        std::mem::swap(&mut self.prev_pyramid, &mut self.next_pyramid);
        Ok(&self.group.positions)
    }

    /// Tracks the points through `frames`, in order, as `track` on each
    /// would, bit for bit, and returns every frame's positions and status;
    /// the tracker then goes on from the last frame.
    ///
    /// For frames already in memory (offline tracking, a replay). The
    /// points are split into `groups` groups, each tracked through the
    /// whole batch on a thread of its own, while one more thread builds
    /// each frame's pyramid once and hands it (shared, read only) to every
    /// group. No group waits for another: a group needs only the pyramids,
    /// so on a machine with as many cores as groups the work of all threads
    /// spreads over the cores without a hand-off per frame. LK tracks every
    /// point on its own, so the grouping changes no number.
    pub fn track_batch(
        &mut self,
        frames: &[&Mat],
        groups: usize,
    ) -> opencv::Result<Vec<BatchFrame>> {
        if frames.is_empty() {
            return Ok(Vec::new());
        }
        let len = self.group.positions.len();
        if len == 0 {
            // Nothing to track; the pyramids still move on as in `track`.
            let mut out = Vec::with_capacity(frames.len());
            for f in frames {
                self.track(f)?;
                out.push((Vec::new(), Vec::new()));
            }
            return Ok(out);
        }
        let n = groups.clamp(1, len);
        let range = |g: usize| (g * len / n)..((g + 1) * len / n);
        let mut parts = Vec::with_capacity(n);
        for g in 0..n {
            let r = range(g);
            let pts = self.group.prev_pts[r.clone()].to_vec();
            parts.push(LkGroup::new(
                self.cfg,
                &self.group.positions[r.clone()],
                &self.group.ok[r],
                pts,
                &self.prev_pyramid,
            )?);
        }
        let shallow = |v: &Vector<Mat>| -> Vector<Mat> { v.iter().collect() };
        let (win, max_level) = (self.cfg.win, self.params.max_level);
        // A few frames of pyramids ahead of the slowest group at most.
        const AHEAD: usize = 4;
        type GroupResult = opencv::Result<(LkGroup, Vec<BatchFrame>, Vector<Mat>)>;
        let (built, results): (opencv::Result<()>, Vec<GroupResult>) = std::thread::scope(|s| {
            let mut senders = Vec::with_capacity(n);
            let mut handles = Vec::with_capacity(n);
            // Each group hands back its copy of a pyramid it is done with
            // (frame k's, once it has tracked into frame k + 1); when all
            // have, the producer builds a later frame's pyramid in its
            // buffers. (A group still holds the images of its last previous
            // pyramid in `prev_with_derivs`, but reads them only after its
            // next `fill_derivs` has put the new ones there.)
            let (back_tx, back_rx) = std::sync::mpsc::channel::<(usize, Vector<Mat>)>();
            for mut group in parts {
                let (tx, rx) = sync_channel::<(usize, Vector<Mat>)>(AHEAD);
                senders.push(tx);
                let mut prev = (0, shallow(&self.prev_pyramid));
                let back = back_tx.clone();
                handles.push(s.spawn(move || -> GroupResult {
                    let mut out = Vec::with_capacity(frames.len());
                    for _ in 0..frames.len() {
                        let next = rx
                            .recv()
                            .map_err(|_| opencv::Error::new(opencv::core::StsError, ENDED_EARLY))?;
                        group.step(&prev.1, &next.1)?;
                        out.push((group.positions.clone(), group.ok.clone()));
                        let done = std::mem::replace(&mut prev, next);
                        // The tracker's own previous pyramid (0) is not
                        // reused: it stays valid if the batch fails.
                        if done.0 > 0 {
                            let _ = back.send(done);
                        }
                    }
                    Ok((group, out, prev.1))
                }));
            }
            drop(back_tx);
            let producer = s.spawn(move || -> opencv::Result<()> {
                let mut returned: std::collections::HashMap<usize, (Vector<Mat>, usize)> =
                    Default::default();
                let mut free: Vec<Vector<Mat>> = Vec::new();
                for (i, f) in frames.iter().enumerate() {
                    for (id, pyr) in back_rx.try_iter() {
                        let e = returned.entry(id).or_insert((pyr, 0));
                        e.1 += 1;
                        if e.1 == n {
                            // Every other copy is gone: the pixels are ours.
                            free.extend(returned.remove(&id).map(|e| e.0));
                        }
                    }
                    let mut pyr = free.pop().unwrap_or_default();
                    build_pyramid(f, &mut pyr, win, max_level)?;
                    for tx in &senders {
                        if tx.send((i + 1, shallow(&pyr))).is_err() {
                            // That group has failed; it says why.
                            return Ok(());
                        }
                    }
                }
                Ok(())
            });
            let results = handles
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|_| Err(thread_panicked())))
                .collect();
            let built = producer.join().unwrap_or_else(|_| Err(thread_panicked()));
            (built, results)
        });
        built?;
        let mut done = Vec::with_capacity(n);
        let mut errors = Vec::new();
        for r in results {
            match r {
                Ok(d) => done.push(d),
                Err(e) => errors.push(e),
            }
        }
        if !errors.is_empty() {
            // A group whose pyramids stopped coming only echoes another
            // group's failure: report the cause.
            let cause = errors.iter().position(|e| !e.message.contains(ENDED_EARLY));
            return Err(errors.swap_remove(cause.unwrap_or(0)));
        }
        let mut out: Vec<BatchFrame> = (0..frames.len())
            .map(|_| (Vec::with_capacity(len), Vec::with_capacity(len)))
            .collect();
        let mut prev_pts = Vec::with_capacity(len);
        let mut last = Vector::new();
        for (group, frames_g, prev) in done {
            for (o, (p, k)) in out.iter_mut().zip(frames_g) {
                o.0.extend_from_slice(&p);
                o.1.extend_from_slice(&k);
            }
            prev_pts.extend_from_slice(&group.prev_pts);
            last = prev;
        }
        let (positions, ok) = out.last().cloned().expect("frames is not empty");
        self.group.prev_pts = prev_pts;
        self.group.positions = positions;
        self.group.ok = ok;
        self.prev_pyramid = last;
        Ok(out)
    }

    /// Per point: still tracked.
    pub fn ok(&self) -> &[bool] {
        &self.group.ok
    }

    /// Current positions (the last known position for lost points).
    pub fn positions(&self) -> &[Point] {
        &self.group.positions
    }

    /// Points still tracked.
    pub fn points_ok(&self) -> usize {
        self.group.ok.iter().filter(|o| **o).count()
    }
}

const ENDED_EARLY: &str = "pyramid thread ended early";

fn thread_panicked() -> opencv::Error {
    opencv::Error::new(opencv::core::StsError, "a tracking thread panicked")
}

/// Builds the pyramid with OpenCV's derivative images of every level
/// (`[img0, deriv0, img1, deriv1, ...]`), for callers of
/// `calcOpticalFlowPyrLK` that use one frame as the "previous" image several
/// times (the anchored tracker): the derivatives are then computed once,
/// not inside every call.
pub fn build_pyramid_with_derivatives(img: &Mat, params: &LkParams) -> opencv::Result<Vector<Mat>> {
    let mut pyr = Vector::new();
    video::build_optical_flow_pyramid(
        img,
        &mut pyr,
        Size::new(params.win_size, params.win_size),
        params.max_level,
        true,
        BORDER_REFLECT_101,
        BORDER_CONSTANT,
        true,
    )?;
    Ok(pyr)
}

/// Builds the pyramid (images only) that `track_pyramid` takes.
pub fn build_pyramid_for(img: &Mat, params: &LkParams) -> opencv::Result<Vector<Mat>> {
    let mut pyr = Vector::new();
    let win = Size::new(params.win_size, params.win_size);
    build_pyramid(img, &mut pyr, win, params.max_level)?;
    Ok(pyr)
}

/// As `build_pyramid_for`, into the buffers of `pyr` where they fit (a
/// pyramid of an earlier frame of the same size that nobody reads any
/// more: `pyramid::build`).
pub fn build_pyramid_into(
    img: &Mat,
    params: &LkParams,
    mut pyr: Vector<Mat>,
) -> opencv::Result<Vector<Mat>> {
    let win = Size::new(params.win_size, params.win_size);
    build_pyramid(img, &mut pyr, win, params.max_level)?;
    Ok(pyr)
}

fn build_pyramid(
    img: &Mat,
    pyr: &mut Vector<Mat>,
    win: Size,
    max_level: i32,
) -> opencv::Result<()> {
    // OpenCV's buildOpticalFlowPyramid (images only, reflected borders), bit
    // for bit, in fewer instructions.
    super::pyramid::build(img, win, max_level, pyr)?;
    Ok(())
}

/// OpenCV's `calcSharrDeriv` (lkpyramid.cpp) restricted to the pixels
/// `[x0, x1) x [y0, y1)` (clipped to the image): `dst` (CV_16SC2, the size
/// of `src`, CV_8UC1) gets `(dx, dy)` of the 3x3 Scharr filter, unscaled,
/// with the image reflected (101) at its edges, exactly as OpenCV computes
/// them (integers, no rounding).
pub fn scharr_region(
    src: &Mat,
    dst: &mut Mat,
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
) -> opencv::Result<()> {
    scharr_regions(src, dst, &[(x0, y0, x1, y1)], &mut ScharrScratch::default())
}

/// Reusable buffers of [`scharr_regions`].
#[derive(Default)]
pub struct ScharrScratch {
    t0: Vec<i16>,
    t1: Vec<i16>,
    spans: Vec<(i32, i32)>,
    clipped: Vec<(i32, i32, i32, i32)>,
    active: Vec<(i32, i32, i32, i32)>,
}

/// [`scharr_region`] over the union of `regions` (`(x0, y0, x1, y1)`,
/// half-open): each pixel is computed once, row by row, over the merged
/// spans of the regions that cover the row.
pub fn scharr_regions(
    src: &Mat,
    dst: &mut Mat,
    regions: &[(i32, i32, i32, i32)],
    scratch: &mut ScharrScratch,
) -> opencv::Result<()> {
    use opencv::core::{CV_16SC2, CV_8UC1};
    let (rows, cols) = (src.rows(), src.cols());
    if src.typ() != CV_8UC1 || dst.typ() != CV_16SC2 || dst.rows() != rows || dst.cols() != cols {
        return Err(opencv::Error::new(
            opencv::core::StsBadArg,
            "scharr_regions: src must be CV_8UC1 and dst CV_16SC2 of the same size",
        ));
    }
    let sstep = src.mat_step()[0];
    let dstep = dst.mat_step()[0];
    let sdata = src.data();
    let ddata = dst.data_mut();
    if sdata.is_null() || ddata.is_null() || rows == 0 || cols == 0 {
        return Ok(());
    }
    let ScharrScratch {
        t0,
        t1,
        spans,
        clipped,
        active,
    } = scratch;
    clipped.clear();
    clipped.extend(
        regions
            .iter()
            .map(|&(x0, y0, x1, y1)| (x0.max(0), y0.max(0), x1.min(cols), y1.min(rows)))
            .filter(|&(x0, y0, x1, y1)| x0 < x1 && y0 < y1),
    );
    if clipped.is_empty() {
        return Ok(());
    }
    // Sweep the rows top to bottom with the regions that cover each.
    clipped.sort_unstable_by_key(|r| r.1);
    active.clear();
    let mut next = 0;
    let bottom = clipped.iter().map(|r| r.3).max().unwrap_or(0);
    t0.resize(cols as usize + 2, 0);
    t1.resize(cols as usize + 2, 0);
    let reflect = |i: i32, n: i32| -> i32 {
        if i < 0 {
            (n > 1) as i32
        } else if i >= n {
            if n > 1 {
                n - 2
            } else {
                0
            }
        } else {
            i
        }
    };
    let mut y = clipped[0].1;
    while y < bottom {
        active.retain(|r| r.3 > y);
        while next < clipped.len() && clipped[next].1 <= y {
            active.push(clipped[next]);
            next += 1;
        }
        if active.is_empty() {
            // A gap between regions: jump to the next one.
            match clipped.get(next) {
                Some(r) => {
                    y = r.1;
                    continue;
                }
                None => break,
            }
        }
        spans.clear();
        spans.extend(active.iter().map(|r| (r.0, r.2)));
        spans.sort_unstable();
        // SAFETY: the three source rows are reflected into 0..rows and the
        // destination row is y < rows; `data()` points at row 0 of each
        // (ROI) matrix and rows are `step` bytes apart; every column index
        // below is inside 0..cols.
        let (r0, r1, r2, d) = unsafe {
            let c = cols as usize;
            (
                std::slice::from_raw_parts(sdata.add(reflect(y - 1, rows) as usize * sstep), c),
                std::slice::from_raw_parts(sdata.add(y as usize * sstep), c),
                std::slice::from_raw_parts(sdata.add(reflect(y + 1, rows) as usize * sstep), c),
                std::slice::from_raw_parts_mut(ddata.add(y as usize * dstep) as *mut i16, 2 * c),
            )
        };
        let mut k = 0;
        while k < spans.len() {
            let (a, mut b) = spans[k];
            k += 1;
            while k < spans.len() && spans[k].0 <= b {
                b = b.max(spans[k].1);
                k += 1;
            }
            scharr_span(r0, r1, r2, d, a, b, t0, t1);
        }
        y += 1;
    }
    Ok(())
}

/// One row's span `[a, b)` of `calcSharrDeriv`: the vertical pass over
/// columns `a-1 ..= b` (reflected at the edges) into `t0`/`t1` (indexed by
/// column + 1), then the horizontal pass into `d` (interleaved dx, dy).
#[allow(clippy::too_many_arguments)]
#[inline]
fn scharr_span(
    r0: &[u8],
    r1: &[u8],
    r2: &[u8],
    d: &mut [i16],
    a: i32,
    b: i32,
    t0: &mut [i16],
    t1: &mut [i16],
) {
    let cols = r1.len() as i32;
    let lo = (a - 1).max(0) as usize;
    let hi = (b + 1).min(cols) as usize;
    // Slices of one length, so the loop has no bounds checks and
    // vectorises.
    let n = hi - lo;
    let (p, q, m) = (&r0[lo..hi], &r2[lo..hi], &r1[lo..hi]);
    let (o0, o1) = (&mut t0[lo + 1..hi + 1], &mut t1[lo + 1..hi + 1]);
    let (p, q, m, o0, o1) = (&p[..n], &q[..n], &m[..n], &mut o0[..n], &mut o1[..n]);
    let done = simd::vertical(p, q, m, o0, o1);
    for k in done..n {
        let (p, q, m) = (p[k] as i16, q[k] as i16, m[k] as i16);
        o0[k] = (p + q) * 3 + m * 10;
        o1[k] = q - p;
    }
    // Reflect-101 columns -1 and cols (OpenCV: trow[-1] = trow[1],
    // trow[cols] = trow[cols-2]; a single column is its own neighbour).
    if a == 0 {
        let j = if cols > 1 { 2 } else { 1 };
        t0[0] = t0[j];
        t1[0] = t1[j];
    }
    if b == cols {
        let j = if cols > 1 { cols as usize - 1 } else { 1 };
        t0[cols as usize + 1] = t0[j];
        t1[cols as usize + 1] = t1[j];
    }
    let (a, b) = (a as usize, b as usize);
    // Column x is at index x + 1; its neighbours at x and x + 2.
    let n = b - a;
    let (l0, r0) = (&t0[a..a + n], &t0[a + 2..a + 2 + n]);
    let (l1, c1, r1) = (&t1[a..a + n], &t1[a + 1..a + 1 + n], &t1[a + 2..a + 2 + n]);
    let out = &mut d[2 * a..2 * b];
    let done = simd::horizontal(l0, r0, l1, c1, r1, out);
    for k in done..n {
        out[2 * k] = r0[k] - l0[k];
        out[2 * k + 1] = (r1[k] + l1[k]) * 3 + c1[k] * 10;
    }
}

/// The two passes of `scharr_span` eight columns at a time with SSE2 (part
/// of every x86-64 CPU), as OpenCV's own `calcSharrDeriv` does them: the
/// same integer operations, so the same values. Each returns how many
/// columns it did; the caller does the rest one by one.
#[cfg(target_arch = "x86_64")]
mod simd {
    use std::arch::x86_64::*;

    pub fn vertical(p: &[u8], q: &[u8], m: &[u8], o0: &mut [i16], o1: &mut [i16]) -> usize {
        let n = p
            .len()
            .min(q.len())
            .min(m.len())
            .min(o0.len())
            .min(o1.len());
        let full = n / 8 * 8;
        // SAFETY: SSE2 is in the x86-64 baseline; every load and store is
        // of 8 bytes or 8 i16 at k < full <= the length of each slice.
        unsafe {
            let zero = _mm_setzero_si128();
            let (c3, c10) = (_mm_set1_epi16(3), _mm_set1_epi16(10));
            let mut k = 0;
            while k < full {
                let a =
                    _mm_unpacklo_epi8(_mm_loadl_epi64(p.as_ptr().add(k) as *const __m128i), zero);
                let b =
                    _mm_unpacklo_epi8(_mm_loadl_epi64(q.as_ptr().add(k) as *const __m128i), zero);
                let c =
                    _mm_unpacklo_epi8(_mm_loadl_epi64(m.as_ptr().add(k) as *const __m128i), zero);
                let s = _mm_add_epi16(
                    _mm_mullo_epi16(_mm_add_epi16(a, b), c3),
                    _mm_mullo_epi16(c, c10),
                );
                _mm_storeu_si128(o0.as_mut_ptr().add(k) as *mut __m128i, s);
                _mm_storeu_si128(o1.as_mut_ptr().add(k) as *mut __m128i, _mm_sub_epi16(b, a));
                k += 8;
            }
        }
        full
    }

    pub fn horizontal(
        l0: &[i16],
        r0: &[i16],
        l1: &[i16],
        c1: &[i16],
        r1: &[i16],
        out: &mut [i16],
    ) -> usize {
        let n = l0
            .len()
            .min(r0.len())
            .min(l1.len())
            .min(c1.len())
            .min(r1.len())
            .min(out.len() / 2);
        let full = n / 8 * 8;
        // SAFETY: as above; the stores are of 16 i16 at 2k < 2 full <=
        // out.len().
        unsafe {
            let (c3, c10) = (_mm_set1_epi16(3), _mm_set1_epi16(10));
            let ld = |s: &[i16], k: usize| _mm_loadu_si128(s.as_ptr().add(k) as *const __m128i);
            let mut k = 0;
            while k < full {
                let dx = _mm_sub_epi16(ld(r0, k), ld(l0, k));
                let dy = _mm_add_epi16(
                    _mm_mullo_epi16(_mm_add_epi16(ld(r1, k), ld(l1, k)), c3),
                    _mm_mullo_epi16(ld(c1, k), c10),
                );
                let o = out.as_mut_ptr().add(2 * k) as *mut __m128i;
                _mm_storeu_si128(o, _mm_unpacklo_epi16(dx, dy));
                _mm_storeu_si128(o.add(1), _mm_unpackhi_epi16(dx, dy));
                k += 8;
            }
        }
        full
    }
}

/// Elsewhere the caller's loops do every column.
#[cfg(not(target_arch = "x86_64"))]
mod simd {
    pub fn vertical(_: &[u8], _: &[u8], _: &[u8], _: &mut [i16], _: &mut [i16]) -> usize {
        0
    }
    pub fn horizontal(
        _: &[i16],
        _: &[i16],
        _: &[i16],
        _: &[i16],
        _: &[i16],
        _: &mut [i16],
    ) -> usize {
        0
    }
}
