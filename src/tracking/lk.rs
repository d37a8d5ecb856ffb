//! Frame-to-frame pyramidal Lucas–Kanade tracking (§III-B, OpenCV
//! `calcOpticalFlowPyrLK`) with per-point status.
//!
//! Each frame's image pyramid is built once (`buildOpticalFlowPyramid`) and
//! kept as the "previous" pyramid for the next frame, where a plain
//! `calcOpticalFlowPyrLK(prev_img, next_img, ...)` call (as in the paper's
//! Python) builds both pyramids on every frame. A point that LK loses, or
//! that leaves the image, stays lost: frame-to-frame flow has no way to find
//! it again. This module neither chooses the points nor maps them to a cursor.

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
    prev_pyramid: Vector<Mat>,
    next_pyramid: Vector<Mat>,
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
            video::calc_optical_flow_pyr_lk(
                &self.prev_pyramid,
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

/// Builds the pyramid (with derivatives) that `track_pyramid` takes.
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
        true,
        BORDER_REFLECT_101,
        BORDER_CONSTANT,
        true,
    )?;
    Ok(())
}
