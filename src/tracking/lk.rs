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
//! pyramid "with derivatives". The results are those of the plain call, bit
//! for bit (tested), for a fraction of the filtering.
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

use super::mapping::Point;
use super::params::LkParams;

/// Tracks a fixed set of points through a sequence of frames.
pub struct LkTracker {
    params: LkParams,
    criteria: TermCriteria,
    win: Size,
    /// The previous frame's pyramid: images only.
    prev_pyramid: Vector<Mat>,
    next_pyramid: Vector<Mat>,
    /// `[img0, deriv0, img1, deriv1, ...]` as `calcOpticalFlowPyrLK` takes a
    /// pyramid with derivatives: the images are the previous frame's, the
    /// derivative images (CV_16SC2, zero border of the window size) are
    /// persistent and valid around the previous points only.
    prev_with_derivs: Vector<Mat>,
    regions: Vec<(i32, i32, i32, i32)>,
    scratch: ScharrScratch,
    prev_pts: Vector<Point2f>,
    next_pts: Vector<Point2f>,
    status_buf: Vector<u8>,
    err_buf: Vector<f32>,
    ok: Vec<bool>,
    positions: Vec<Point>,
    size: Size,
}

impl LkTracker {
    /// Starts tracking `points` from `first`, an 8-bit grayscale frame.
    pub fn new(first: &Mat, points: &[Point], params: &LkParams) -> opencv::Result<Self> {
        let criteria = TermCriteria::new(
            TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
            params.max_iterations,
            params.epsilon,
        )?;
        let win = Size::new(params.win_size, params.win_size);
        let mut t = Self {
            params: params.clone(),
            criteria,
            win,
            prev_pyramid: Vector::new(),
            next_pyramid: Vector::new(),
            prev_with_derivs: Vector::new(),
            regions: Vec::new(),
            scratch: ScharrScratch::default(),
            prev_pts: points
                .iter()
                .map(|p| Point2f::new(p.x as f32, p.y as f32))
                .collect(),
            next_pts: Vector::new(),
            status_buf: Vector::new(),
            err_buf: Vector::new(),
            ok: vec![true; points.len()],
            positions: points.to_vec(),
            size: first.size()?,
        };
        build_pyramid(first, &mut t.prev_pyramid, t.win, params.max_level)?;
        // OpenCV lays out the derivative images (sizes, borders) once; from
        // then on they are refilled where the points are.
        video::build_optical_flow_pyramid(
            first,
            &mut t.prev_with_derivs,
            t.win,
            params.max_level,
            true,
            BORDER_REFLECT_101,
            BORDER_CONSTANT,
            true,
        )?;
        if t.prev_with_derivs.len() != 2 * t.prev_pyramid.len() {
            return Err(opencv::Error::new(
                opencv::core::StsError,
                "pyramid with derivatives does not match the image pyramid",
            ));
        }
        Ok(t)
    }

    /// Tracks the points into `next` and returns their positions; see `ok`
    /// for which are still tracked.
    pub fn track(&mut self, next: &Mat) -> opencv::Result<&[Point]> {
        let mut pyr = std::mem::take(&mut self.next_pyramid);
        build_pyramid(next, &mut pyr, self.win, self.params.max_level)?;
        self.track_pyramid(pyr)
    }

    /// As `track`, with the next frame's pyramid already built by
    /// `build_pyramid_for` (on another thread, say): the pyramid is kept as
    /// the previous one for the frame after.
    pub fn track_pyramid(&mut self, next_pyramid: Vector<Mat>) -> opencv::Result<&[Point]> {
        self.next_pyramid = next_pyramid;
        if !self.prev_pts.is_empty() {
            if self.next_pyramid.len() != self.prev_pyramid.len() {
                return Err(opencv::Error::new(
                    opencv::core::StsUnmatchedSizes,
                    "frame size changed during tracking",
                ));
            }
            self.fill_derivs()?;
            video::calc_optical_flow_pyr_lk(
                &self.prev_with_derivs,
                &self.next_pyramid,
                &self.prev_pts,
                &mut self.next_pts,
                &mut self.status_buf,
                &mut self.err_buf,
                self.win,
                self.params.max_level,
                self.criteria,
                0,
                self.params.min_eig_threshold,
            )?;
            let (w, h) = (self.size.width as f32, self.size.height as f32);
            for i in 0..self.ok.len() {
                let q = self.next_pts.get(i)?;
                let inside = q.x >= 0.0 && q.y >= 0.0 && q.x <= w - 1.0 && q.y <= h - 1.0;
                if self.ok[i] && (self.status_buf.get(i)? == 0 || !inside || !q.x.is_finite()) {
                    self.ok[i] = false;
                }
                if self.ok[i] {
                    self.positions[i] = Point::new(q.x as f64, q.y as f64);
                } else {
                    // A lost point stays where it was last seen; LK keeps
                    // being asked about it, harmlessly, so indices stay put.
                    let last = self.positions[i];
                    self.next_pts
                        .set(i, Point2f::new(last.x as f32, last.y as f32))?;
                }
            }
            std::mem::swap(&mut self.prev_pts, &mut self.next_pts);
        }
        // The pyramid just used is the previous one for the next frame.
        std::mem::swap(&mut self.prev_pyramid, &mut self.next_pyramid);
        Ok(&self.positions)
    }

    /// Puts the previous pyramid's images into `prev_with_derivs` and
    /// computes their derivatives around every previous point at every level
    /// (lost points too: LK is still asked about them).
    fn fill_derivs(&mut self) -> opencv::Result<()> {
        let half = (self.win.width - 1) as f32 * 0.5;
        for level in 0..self.prev_pyramid.len() {
            let img = self.prev_pyramid.get(level)?;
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
                let (x1, y1) = (x0 + self.win.width + 3, y0 + self.win.height + 3);
                self.regions.push((x0, y0, x1, y1));
            }
            scharr_regions(&img, &mut deriv, &self.regions, &mut self.scratch)?;
            self.prev_with_derivs.set(2 * level, img)?;
        }
        Ok(())
    }

    /// Per point: still tracked.
    pub fn ok(&self) -> &[bool] {
        &self.ok
    }

    /// Current positions (the last known position for lost points).
    pub fn positions(&self) -> &[Point] {
        &self.positions
    }

    /// Points still tracked.
    pub fn points_ok(&self) -> usize {
        self.ok.iter().filter(|o| **o).count()
    }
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

fn build_pyramid(
    img: &Mat,
    pyr: &mut Vector<Mat>,
    win: Size,
    max_level: i32,
) -> opencv::Result<()> {
    video::build_optical_flow_pyramid(
        img,
        pyr,
        win,
        max_level,
        false,
        BORDER_REFLECT_101,
        BORDER_CONSTANT,
        true,
    )?;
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
    for (((o0, o1), (&p, &q)), &m) in t0[lo + 1..hi + 1]
        .iter_mut()
        .zip(t1[lo + 1..hi + 1].iter_mut())
        .zip(r0[lo..hi].iter().zip(&r2[lo..hi]))
        .zip(&r1[lo..hi])
    {
        let (p, q, m) = (p as i16, q as i16, m as i16);
        *o0 = (p + q) * 3 + m * 10;
        *o1 = q - p;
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
    for (x, out) in (a..b).zip(d[2 * a..2 * b].chunks_exact_mut(2)) {
        // Column x is at index x + 1; its neighbours at x and x + 2.
        out[0] = t0[x + 2] - t0[x];
        out[1] = (t1[x + 2] + t1[x]) * 3 + t1[x + 1] * 10;
    }
}
