//! The Lucas–Kanade solver of OpenCV's `calcOpticalFlowPyrLK` (4.x,
//! `LKTrackerInvoker` in `lkpyramid.cpp`, as built for x86-64 with SSE2),
//! the same arithmetic in the same order, so the same numbers bit for bit
//! (tested against OpenCV's call on every step of the phantom and a real
//! recording, `tests/lk_exact.rs`).
//!
//! Why our own: it is most of each frame's work, and OpenCV's call adds
//! per-call costs (argument conversions, buffers, a parallel loop per
//! level) and works the last columns of each window row (21 = 8 + 8 + 5)
//! one pixel at a time. Here the integer part of those columns is done
//! eight at a time too; their sums, which are in floating point and whose
//! rounding depends on order, are still added one by one in OpenCV's order.
//! The window's weights (14-bit fixed point), the bilinear interpolation,
//! the lane-by-lane float accumulators and their reductions, the stopping
//! rules and the bounds checks are OpenCV's.
//!
//! On other platforms the tracker calls OpenCV instead (`available`).

use opencv::core::{Mat, Point2f};
use opencv::prelude::*;

/// One pyramid level of both frames, as `calcOpticalFlowPyrLK` reads it:
/// the previous image, its Scharr derivatives (CV_16SC2) and the next
/// image, each `cols` x `rows` inside a buffer with a border at least the
/// window's size on every side.
pub struct Level<'a> {
    prev: &'a Mat,
    deriv: &'a Mat,
    next: &'a Mat,
    /// The window whose borders were checked.
    win: (i32, i32),
}

impl<'a> Level<'a> {
    /// Checks the geometry (types, sizes, borders) the solver relies on to
    /// read inside the buffers only.
    pub fn new(
        prev: &'a Mat,
        deriv: &'a Mat,
        next: &'a Mat,
        win: (i32, i32),
    ) -> opencv::Result<Self> {
        use opencv::core::{CV_16SC2, CV_8UC1};
        let size = prev.size()?;
        let bad = |what: &str| {
            Err(opencv::Error::new(
                opencv::core::StsBadArg,
                format!("lkflow: {what}"),
            ))
        };
        if prev.typ() != CV_8UC1 || next.typ() != CV_8UC1 || deriv.typ() != CV_16SC2 {
            return bad("images must be CV_8UC1 and derivatives CV_16SC2");
        }
        if next.size()? != size || deriv.size()? != size {
            return bad("the levels of both frames and the derivatives differ in size");
        }
        for m in [prev, deriv, next] {
            let mut whole = opencv::core::Size::default();
            let mut ofs = opencv::core::Point::default();
            m.locate_roi(&mut whole, &mut ofs)?;
            if ofs.x < win.0
                || ofs.y < win.1
                || ofs.x + size.width + win.0 > whole.width
                || ofs.y + size.height + win.1 > whole.height
            {
                return bad("a level has no border of the window's size");
            }
        }
        Ok(Self {
            prev,
            deriv,
            next,
            win,
        })
    }
}

/// The solver's settings, as `calcOpticalFlowPyrLK` derives them.
#[derive(Clone, Copy, Debug)]
pub struct Settings {
    pub win: (i32, i32),
    /// Iterations, clamped to 0..=100.
    pub max_count: i32,
    /// The squared step below which a point has converged.
    pub eps_sq: f64,
    pub min_eig: f32,
}

impl Settings {
    /// From `calcOpticalFlowPyrLK`'s arguments (criteria with both a count
    /// and an epsilon, as the tracker gives them).
    pub fn new(win: (i32, i32), max_count: i32, epsilon: f64, min_eig_threshold: f64) -> Self {
        let eps = epsilon.clamp(0.0, 10.0);
        Self {
            win,
            max_count: max_count.clamp(0, 100),
            eps_sq: eps * eps,
            min_eig: min_eig_threshold as f32,
        }
    }
}

/// Window buffers, reused from point to point.
#[derive(Default)]
pub struct Scratch {
    iwin: Vec<i16>,
    dwin: Vec<i16>,
}

/// Whether this platform has the solver (else use OpenCV's call).
pub const fn available() -> bool {
    cfg!(target_arch = "x86_64")
}

/// `calcOpticalFlowPyrLK` without initial flow or error figures on
/// pyramids with derivatives: `levels[l]` is level `l`; `next_pts` and
/// `status` are overwritten, one per point of `prev_pts`. The levels must
/// have been checked for the settings' window.
pub fn calc(
    levels: &[Level],
    prev_pts: &[Point2f],
    next_pts: &mut Vec<Point2f>,
    status: &mut Vec<bool>,
    s: &Settings,
    scratch: &mut Scratch,
) -> opencv::Result<()> {
    calc_from(levels, prev_pts, None, next_pts, status, s, scratch)
}

/// As [`calc`], and with `guess` (one per point) as
/// `OPTFLOW_USE_INITIAL_FLOW` takes `nextPts`: the search at the top level
/// starts at the guess scaled to that level instead of at the point itself.
#[allow(clippy::too_many_arguments)]
pub fn calc_from(
    levels: &[Level],
    prev_pts: &[Point2f],
    guess: Option<&[Point2f]>,
    next_pts: &mut Vec<Point2f>,
    status: &mut Vec<bool>,
    s: &Settings,
    scratch: &mut Scratch,
) -> opencv::Result<()> {
    if guess.is_some_and(|g| g.len() != prev_pts.len()) {
        return Err(opencv::Error::new(
            opencv::core::StsUnmatchedSizes,
            "lkflow: one guess per point",
        ));
    }
    if levels.iter().any(|l| l.win != s.win) {
        return Err(opencv::Error::new(
            opencv::core::StsBadArg,
            "lkflow: the levels were checked for another window",
        ));
    }
    next_pts.clear();
    next_pts.resize(prev_pts.len(), Point2f::new(0.0, 0.0));
    status.clear();
    status.resize(prev_pts.len(), true);
    let Some(max_level) = levels.len().checked_sub(1) else {
        return Ok(());
    };
    let n = (s.win.0 * s.win.1) as usize;
    scratch.iwin.resize(n, 0);
    scratch.dwin.resize(2 * n, 0);
    // OpenCV runs every point through a level before the next level; each
    // point's computation reads nothing of the others, so point by point
    // through all the levels gives the same numbers.
    for (k, &p) in prev_pts.iter().enumerate() {
        for level in (0..=max_level).rev() {
            let scale = (1.0 / (1u32 << level) as f64) as f32;
            let prev = (p.x * scale, p.y * scale);
            let mut next = if level == max_level {
                match guess {
                    // OpenCV: nextPts[ptidx] * (float)(1. / (1 << level)).
                    Some(g) => (g[k].x * scale, g[k].y * scale),
                    None => prev,
                }
            } else {
                (next_pts[k].x * 2.0, next_pts[k].y * 2.0)
            };
            #[cfg(target_arch = "x86_64")]
            {
                // SAFETY: `Level::new` checked the borders the solver reads
                // within (see `solve`).
                let ok = unsafe { solve(&levels[level], s, prev, &mut next, scratch) };
                if !ok && level == 0 {
                    status[k] = false;
                }
            }
            next_pts[k] = Point2f::new(next.0, next.1);
        }
    }
    Ok(())
}

#[inline]
fn cv_round(v: f32) -> i32 {
    // _mm_cvtss_si32 under the default rounding mode: ties to even; out of
    // range or NaN gives i32::MIN.
    if v.is_finite() && v.abs() < 2_147_483_520.0 {
        v.round_ties_even() as i32
    } else {
        i32::MIN
    }
}

#[inline]
fn cv_floor(v: f32) -> i32 {
    let i = cv_round(v);
    if i == i32::MIN {
        return i;
    }
    i - ((v < i as f32) as i32)
}

/// The bilinear weights of a fractional position, 14-bit fixed point.
#[inline]
fn weights(a: f32, b: f32) -> (i32, i32, i32, i32) {
    const W: f32 = (1 << 14) as f32;
    let w00 = cv_round((1.0 - a) * (1.0 - b) * W);
    let w01 = cv_round(a * (1.0 - b) * W);
    let w10 = cv_round((1.0 - a) * b * W);
    (w00, w01, w10, (1 << 14) - w00 - w01 - w10)
}

/// One point at one level: `LKTrackerInvoker`'s body. Returns false where
/// OpenCV clears the point's status at level 0 (window outside the image,
/// too small an eigenvalue, a step out of the image).
///
/// # Safety
/// The level's buffers have borders of at least the window's size, so
/// that the reads at window corners in `[-win, size - 1]` plus one pixel
/// (bilinear) stay inside them; corners outside that range are refused
/// before anything is read.
#[cfg(target_arch = "x86_64")]
unsafe fn solve(
    l: &Level,
    s: &Settings,
    prev: (f32, f32),
    next: &mut (f32, f32),
    scratch: &mut Scratch,
) -> bool {
    use std::arch::x86_64::*;
    const W_BITS1: i32 = 14;
    const FLT_SCALE: f32 = 1.0 / (1 << 20) as f32;
    let (ww, wh) = s.win;
    let (cols, rows) = (l.prev.cols(), l.prev.rows());
    let half = ((ww - 1) as f32 * 0.5, (wh - 1) as f32 * 0.5);
    let pp = (prev.0 - half.0, prev.1 - half.1);
    let (ipx, ipy) = (cv_floor(pp.0), cv_floor(pp.1));
    if ipx < -ww || ipx >= cols || ipy < -wh || ipy >= rows {
        return false;
    }
    let istep = l.prev.mat_step()[0] as isize;
    let dstep = (l.deriv.mat_step()[0] / 2) as isize;
    let jstep = l.next.mat_step()[0] as isize;
    let ibase = l.prev.data();
    let dbase = l.deriv.data() as *const i16;
    let jbase = l.next.data();

    let (w00, w01, w10, w11) = weights(pp.0 - ipx as f32, pp.1 - ipy as f32);
    let w = ww as usize;
    let iwin = scratch.iwin.as_mut_ptr();
    let dwin = scratch.dwin.as_mut_ptr();

    let mut qw0 = _mm_set_epi16(
        w01 as i16, w00 as i16, w01 as i16, w00 as i16, w01 as i16, w00 as i16, w01 as i16,
        w00 as i16,
    );
    let mut qw1 = _mm_set_epi16(
        w11 as i16, w10 as i16, w11 as i16, w10 as i16, w11 as i16, w10 as i16, w11 as i16,
        w10 as i16,
    );
    let qdelta_d = _mm_set1_epi32(1 << (W_BITS1 - 1));
    let qdelta = _mm_set1_epi32(1 << (W_BITS1 - 5 - 1));
    let z = _mm_setzero_si128();
    let lo16 = _mm_set1_epi32(0xffff);
    // Four i32 sums as floats into `dst[o..o + 4]`.
    let put = |dst: &mut [f32; 8], o: usize, v: __m128i| {
        _mm_storeu_ps(dst.as_mut_ptr().add(o), _mm_cvtepi32_ps(v));
    };
    let mut qa11 = _mm_setzero_ps();
    let mut qa12 = _mm_setzero_ps();
    let mut qa22 = _mm_setzero_ps();
    let (mut ia11, mut ia12, mut ia22) = (0f32, 0f32, 0f32);

    // Interpolated derivatives of four pixels (Ix Iy Ix Iy ...) from the
    // derivative rows at `d`, as OpenCV packs them.
    let deriv4 = |d: *const i16, qw0: __m128i, qw1: __m128i| -> __m128i {
        let v00 = _mm_loadu_si128(d as *const __m128i);
        let v01 = _mm_loadu_si128(d.add(2) as *const __m128i);
        let v10 = _mm_loadu_si128(d.offset(dstep) as *const __m128i);
        let v11 = _mm_loadu_si128(d.offset(dstep + 2) as *const __m128i);
        let t00 = _mm_unpacklo_epi16(v00, v01);
        let t01 = _mm_unpackhi_epi16(v00, v01);
        let t10 = _mm_unpacklo_epi16(v10, v11);
        let t11 = _mm_unpackhi_epi16(v10, v11);
        let t0 = _mm_add_epi32(
            _mm_add_epi32(_mm_madd_epi16(t00, qw0), qdelta_d),
            _mm_madd_epi16(t10, qw1),
        );
        let t1 = _mm_add_epi32(
            _mm_add_epi32(_mm_madd_epi16(t01, qw0), qdelta_d),
            _mm_madd_epi16(t11, qw1),
        );
        _mm_packs_epi32(_mm_srai_epi32(t0, W_BITS1), _mm_srai_epi32(t1, W_BITS1))
    };
    // Eight pixels of an 8-bit image interpolated (scaled by 32), as i16.
    let interp8 = |p: *const u8, step: isize, qw0: __m128i, qw1: __m128i| -> __m128i {
        let v00 = _mm_unpacklo_epi8(_mm_loadl_epi64(p as *const __m128i), z);
        let v01 = _mm_unpacklo_epi8(_mm_loadl_epi64(p.add(1) as *const __m128i), z);
        let v10 = _mm_unpacklo_epi8(_mm_loadl_epi64(p.offset(step) as *const __m128i), z);
        let v11 = _mm_unpacklo_epi8(_mm_loadl_epi64(p.offset(step + 1) as *const __m128i), z);
        let t00 = _mm_unpacklo_epi16(v00, v01);
        let t01 = _mm_unpackhi_epi16(v00, v01);
        let t10 = _mm_unpacklo_epi16(v10, v11);
        let t11 = _mm_unpackhi_epi16(v10, v11);
        let t0 = _mm_add_epi32(
            _mm_add_epi32(_mm_madd_epi16(t00, qw0), qdelta),
            _mm_madd_epi16(t10, qw1),
        );
        let t1 = _mm_add_epi32(
            _mm_add_epi32(_mm_madd_epi16(t01, qw0), qdelta),
            _mm_madd_epi16(t11, qw1),
        );
        _mm_packs_epi32(
            _mm_srai_epi32(t0, W_BITS1 - 5),
            _mm_srai_epi32(t1, W_BITS1 - 5),
        )
    };
    // (Ix0..Ix3) and (Iy0..Iy3) as floats from packed Ix Iy pairs: OpenCV's
    // two interleave_pairs and an expand.
    let split = |v: __m128i| -> (__m128, __m128) {
        let a = _mm_shufflehi_epi16(_mm_shufflelo_epi16(v, 0b11_01_10_00), 0b11_01_10_00);
        let a = _mm_shuffle_epi32(a, 0b11_01_10_00);
        let lo = _mm_srai_epi32(_mm_unpacklo_epi16(a, a), 16);
        let hi = _mm_srai_epi32(_mm_unpackhi_epi16(a, a), 16);
        (_mm_cvtepi32_ps(lo), _mm_cvtepi32_ps(hi))
    };

    for y in 0..wh as isize {
        let src = ibase.offset((y + ipy as isize) * istep + ipx as isize);
        let dsrc = dbase.offset((y + ipy as isize) * dstep + 2 * ipx as isize);
        let irow = iwin.add(y as usize * w);
        let drow = dwin.add(2 * y as usize * w);
        let mut x = 0usize;
        while x + 8 <= w {
            _mm_storeu_si128(
                irow.add(x) as *mut __m128i,
                interp8(src.add(x), istep, qw0, qw1),
            );
            for half in 0..2 {
                let d = deriv4(dsrc.add(2 * x + 8 * half), qw0, qw1);
                _mm_storeu_si128(drow.add(2 * x + 8 * half) as *mut __m128i, d);
                let (fx, fy) = split(d);
                qa22 = _mm_add_ps(_mm_mul_ps(fy, fy), qa22);
                qa12 = _mm_add_ps(_mm_mul_ps(fx, fy), qa12);
                qa11 = _mm_add_ps(_mm_mul_ps(fx, fx), qa11);
            }
            x += 8;
        }
        if x < w && w >= 8 {
            // The last columns (5 of 21) eight at a time, ending at the
            // window's edge: the pixels before them are computed again, to
            // the same values; the products are added one by one, in
            // OpenCV's order, to its scalar sums.
            let x0 = w - 8;
            _mm_storeu_si128(
                irow.add(x0) as *mut __m128i,
                interp8(src.add(x0), istep, qw0, qw1),
            );
            let mut xx = [0f32; 8];
            let mut xy = [0f32; 8];
            let mut yy = [0f32; 8];
            for half in 0..2 {
                let d = deriv4(dsrc.add(2 * x0 + 8 * half), qw0, qw1);
                _mm_storeu_si128(drow.add(2 * x0 + 8 * half) as *mut __m128i, d);
                let vx = _mm_and_si128(d, lo16);
                let vy = _mm_andnot_si128(lo16, d);
                let swapped =
                    _mm_shufflehi_epi16(_mm_shufflelo_epi16(d, 0b10_11_00_01), 0b10_11_00_01);
                let o = 4 * half;
                put(&mut xx, o, _mm_madd_epi16(vx, vx));
                put(&mut xy, o, _mm_madd_epi16(vx, swapped));
                put(&mut yy, o, _mm_madd_epi16(vy, vy));
            }
            for k in x - x0..8 {
                ia11 += xx[k];
                ia12 += xy[k];
                ia22 += yy[k];
            }
            x = w;
        }
        while x < w {
            let p = src.add(x);
            let ival = (*p as i32 * w00
                + *p.add(1) as i32 * w01
                + *p.offset(istep) as i32 * w10
                + *p.offset(istep + 1) as i32 * w11
                + (1 << (W_BITS1 - 5 - 1)))
                >> (W_BITS1 - 5);
            let d = dsrc.add(2 * x);
            let at = |o: isize| *d.offset(o) as i32;
            let ixval = (at(0) * w00
                + at(2) * w01
                + at(dstep) * w10
                + at(dstep + 2) * w11
                + (1 << (W_BITS1 - 1)))
                >> W_BITS1;
            let iyval = (at(1) * w00
                + at(3) * w01
                + at(dstep + 1) * w10
                + at(dstep + 3) * w11
                + (1 << (W_BITS1 - 1)))
                >> W_BITS1;
            *irow.add(x) = ival as i16;
            *drow.add(2 * x) = ixval as i16;
            *drow.add(2 * x + 1) = iyval as i16;
            ia11 += (ixval * ixval) as f32;
            ia12 += (ixval * iyval) as f32;
            ia22 += (iyval * iyval) as f32;
            x += 1;
        }
    }
    ia11 += reduce_sum(qa11);
    ia12 += reduce_sum(qa12);
    ia22 += reduce_sum(qa22);
    let a11 = ia11 * FLT_SCALE;
    let a12 = ia12 * FLT_SCALE;
    let a22 = ia22 * FLT_SCALE;
    let det = a11 * a22 - a12 * a12;
    let min_eig =
        (a22 + a11 - ((a11 - a22) * (a11 - a22) + 4.0 * a12 * a12).sqrt()) / (2 * ww * wh) as f32;
    if min_eig < s.min_eig || det < f32::EPSILON {
        return false;
    }
    let inv = 1.0 / det;

    let mut np = (next.0 - half.0, next.1 - half.1);
    let mut prev_delta = (0f32, 0f32);
    let (cols_j, rows_j) = (l.next.cols(), l.next.rows());
    for j in 0..s.max_count {
        let (inx, iny) = (cv_floor(np.0), cv_floor(np.1));
        if inx < -ww || inx >= cols_j || iny < -wh || iny >= rows_j {
            return false;
        }
        let (w00, w01, w10, w11) = weights(np.0 - inx as f32, np.1 - iny as f32);
        qw0 = _mm_set_epi16(
            w01 as i16, w00 as i16, w01 as i16, w00 as i16, w01 as i16, w00 as i16, w01 as i16,
            w00 as i16,
        );
        qw1 = _mm_set_epi16(
            w11 as i16, w10 as i16, w11 as i16, w10 as i16, w11 as i16, w10 as i16, w11 as i16,
            w10 as i16,
        );
        let mut qb0 = _mm_setzero_ps();
        let mut qb1 = _mm_setzero_ps();
        let (mut ib1, mut ib2) = (0f32, 0f32);
        for y in 0..wh as isize {
            let jrow = jbase.offset((y + iny as isize) * jstep + inx as isize);
            let irow = iwin.add(y as usize * w);
            let drow = dwin.add(2 * y as usize * w);
            let mut x = 0usize;
            while x + 8 <= w {
                let i0 = _mm_loadu_si128(irow.add(x) as *const __m128i);
                let diff0 = _mm_subs_epi16(interp8(jrow.add(x), jstep, qw0, qw1), i0);
                let diff2 = _mm_unpacklo_epi16(diff0, diff0);
                let diff1 = _mm_unpackhi_epi16(diff0, diff0);
                let v00 = _mm_loadu_si128(drow.add(2 * x) as *const __m128i);
                let v01 = _mm_loadu_si128(drow.add(2 * x + 8) as *const __m128i);
                let v10 = _mm_unpacklo_epi16(v00, v01);
                let v11 = _mm_unpackhi_epi16(v00, v01);
                let e0 = _mm_unpacklo_epi16(diff2, diff1);
                let e1 = _mm_unpackhi_epi16(diff2, diff1);
                qb0 = _mm_add_ps(qb0, _mm_cvtepi32_ps(_mm_madd_epi16(e0, v10)));
                qb1 = _mm_add_ps(qb1, _mm_cvtepi32_ps(_mm_madd_epi16(e1, v11)));
                x += 8;
            }
            if x < w && w >= 8 {
                // The last columns eight at a time (as in the patch above);
                // the sums one by one in OpenCV's order.
                let x0 = w - 8;
                let i0 = _mm_loadu_si128(irow.add(x0) as *const __m128i);
                let diff = _mm_subs_epi16(interp8(jrow.add(x0), jstep, qw0, qw1), i0);
                let mut bx = [0f32; 8];
                let mut by = [0f32; 8];
                for half in 0..2 {
                    let d = _mm_loadu_si128(drow.add(2 * x0 + 8 * half) as *const __m128i);
                    let (ex, ey) = if half == 0 {
                        (_mm_unpacklo_epi16(diff, z), _mm_unpacklo_epi16(z, diff))
                    } else {
                        (_mm_unpackhi_epi16(diff, z), _mm_unpackhi_epi16(z, diff))
                    };
                    let o = 4 * half;
                    put(&mut bx, o, _mm_madd_epi16(ex, d));
                    put(&mut by, o, _mm_madd_epi16(ey, d));
                }
                for k in x - x0..8 {
                    ib1 += bx[k];
                    ib2 += by[k];
                }
                x = w;
            }
            while x < w {
                let p = jrow.add(x);
                let diff = ((*p as i32 * w00
                    + *p.add(1) as i32 * w01
                    + *p.offset(jstep) as i32 * w10
                    + *p.offset(jstep + 1) as i32 * w11
                    + (1 << (W_BITS1 - 5 - 1)))
                    >> (W_BITS1 - 5))
                    - *irow.add(x) as i32;
                ib1 += (diff * *drow.add(2 * x) as i32) as f32;
                ib2 += (diff * *drow.add(2 * x + 1) as i32) as f32;
                x += 1;
            }
        }
        // OpenCV: interleave_pairs(qb0 + qb1), then the low and the high
        // pair each summed with two zeros.
        let mut sum = [0f32; 4];
        _mm_storeu_ps(sum.as_mut_ptr(), _mm_add_ps(qb0, qb1));
        ib1 += reduce_sum(_mm_set_ps(0.0, 0.0, sum[2], sum[0]));
        ib2 += reduce_sum(_mm_set_ps(0.0, 0.0, sum[3], sum[1]));
        let b1 = ib1 * FLT_SCALE;
        let b2 = ib2 * FLT_SCALE;
        let delta = ((a12 * b2 - a22 * b1) * inv, (a12 * b1 - a11 * b2) * inv);
        np = (np.0 + delta.0, np.1 + delta.1);
        *next = (np.0 + half.0, np.1 + half.1);
        if delta.0 as f64 * delta.0 as f64 + delta.1 as f64 * delta.1 as f64 <= s.eps_sq {
            break;
        }
        if j > 0
            && ((delta.0 + prev_delta.0).abs() as f64) < 0.01
            && ((delta.1 + prev_delta.1).abs() as f64) < 0.01
        {
            *next = (next.0 - delta.0 * 0.5, next.1 - delta.1 * 0.5);
            break;
        }
        prev_delta = delta;
    }
    true
}

/// OpenCV's `v_reduce_sum` for four floats with SSE2: (a0 + a2) + (a1 + a3).
#[cfg(target_arch = "x86_64")]
#[inline]
unsafe fn reduce_sum(v: std::arch::x86_64::__m128) -> f32 {
    use std::arch::x86_64::*;
    let v = _mm_add_ps(v, _mm_castsi128_ps(_mm_srli_si128(_mm_castps_si128(v), 8)));
    let v = _mm_add_ps(v, _mm_castsi128_ps(_mm_srli_si128(_mm_castps_si128(v), 4)));
    _mm_cvtss_f32(v)
}
