//! The image pyramid Lucas–Kanade tracks on, built as OpenCV's
//! `buildOpticalFlowPyramid(img, pyr, win, max_level, false,
//! BORDER_REFLECT_101, BORDER_CONSTANT, true)` builds it, bit for bit
//! (tested against it): level 0 is the frame, each further level is
//! `pyrDown` of the one before (the 5x5 binomial filter, integer sums
//! rounded as OpenCV rounds them, edges reflected 101), down to where a
//! level would no longer be larger than the window; every level sits inside
//! a buffer with a reflected border of the window's size, which LK reads
//! when a window crosses the image's edge.
//!
//! Why our own: a pyramid is built for every frame, and OpenCV's `pyrDown`
//! takes about three times the instructions of this one (which the
//! compiler vectorises) on this platform's OpenCV build; the pixels are the
//! same, so the tracking is too. A pyramid of an earlier frame of the same
//! size is built over in place, so a pipeline needs no new memory per frame.

use opencv::core::{Mat, Size, Vector, CV_8UC1};
use opencv::prelude::*;

/// OpenCV's `borderInterpolate` for `BORDER_REFLECT_101`: the index that
/// `p` maps to in `0..len`.
#[inline]
fn reflect101(mut p: i32, len: i32) -> i32 {
    if len == 1 {
        return 0;
    }
    while p < 0 || p >= len {
        p = if p < 0 { -p } else { 2 * len - 2 - p };
    }
    p
}

/// Builds the pyramid of `img` (8-bit, one channel) into `pyr`: what
/// `buildOpticalFlowPyramid` with images only and reflected borders gives.
/// Returns the index of the top level (at most `max_level`).
///
/// The levels already in `pyr` are written over in place where their
/// geometry fits (a pyramid of an earlier frame of the same size), so that a
/// pipeline building a pyramid per frame neither allocates nor clears
/// memory per frame: `pyr` must then be one that nobody else still reads
/// (shallow copies share its pixels).
pub fn build(img: &Mat, win: Size, max_level: i32, pyr: &mut Vector<Mat>) -> opencv::Result<i32> {
    if img.typ() != CV_8UC1 || img.dims() != 2 || img.rows() < 1 || img.cols() < 1 {
        return Err(opencv::Error::new(
            opencv::core::StsBadArg,
            "pyramid: the frame must be a non-empty 8-bit one-channel image",
        ));
    }
    check_window(win, max_level)?;
    let mut old: Vec<Mat> = pyr.iter().collect();
    old.reverse(); // popped from the bottom level up
    pyr.clear();
    pyr.push(level(win, img.size()?, old.pop(), |data, at, w, h| {
        let sstep = img.mat_step()[0];
        let src = img.data();
        for y in 0..h {
            // SAFETY: row y of a CV_8UC1 Mat (ROI or not) starts at
            // data() + y * step and holds cols bytes.
            let row = unsafe { std::slice::from_raw_parts(src.add(y * sstep), w) };
            data[at(y)..at(y) + w].copy_from_slice(row);
        }
        Ok(())
    })?);
    let mut size = img.size()?;
    let mut top = 0;
    let mut vsum = Vec::new();
    while top < max_level {
        let next = Size::new((size.width + 1) / 2, (size.height + 1) / 2);
        if next.width <= win.width || next.height <= win.height {
            break;
        }
        let prev = pyr.get(top as usize)?;
        let m = level(win, next, old.pop(), |data, at, w, h| {
            let (pw, ph) = (prev.cols() as usize, prev.rows() as usize);
            let pstep = prev.mat_step()[0];
            let psrc = prev.data();
            // SAFETY: the previous level is a ROI of its own buffer: rows
            // are pstep bytes apart, each pw bytes long.
            let prow = |y: usize| unsafe { std::slice::from_raw_parts(psrc.add(y * pstep), pw) };
            vsum.resize(pw, 0u16);
            for y in 0..h {
                let sy = |d: i32| reflect101(2 * y as i32 + d, ph as i32) as usize;
                let (r0, r1, r2, r3, r4) = (
                    prow(sy(-2)),
                    prow(sy(-1)),
                    prow(sy(0)),
                    prow(sy(1)),
                    prow(sy(2)),
                );
                vertical(r0, r1, r2, r3, r4, &mut vsum);
                horizontal(&vsum, &mut data[at(y)..at(y) + w]);
            }
            Ok(())
        })?;
        pyr.push(m);
        size = next;
        top += 1;
    }
    Ok(top)
}

fn check_window(win: Size, max_level: i32) -> opencv::Result<()> {
    if win.width <= 2 || win.height <= 2 || max_level < 0 {
        return Err(opencv::Error::new(
            opencv::core::StsBadArg,
            "pyramid: the window must be larger than 2x2 and max_level non-negative",
        ));
    }
    Ok(())
}

/// The whole buffer around `m` if `m` is a level of `size` inside a buffer
/// with a border of the window's size, as `level` makes them.
fn reusable(m: Mat, win: Size, size: Size) -> Option<Mat> {
    if m.typ() != CV_8UC1 || m.size().ok()? != size {
        return None;
    }
    let mut whole = Size::default();
    let mut ofs = opencv::core::Point::default();
    m.locate_roi(&mut whole, &mut ofs).ok()?;
    let fits = ofs == opencv::core::Point::new(win.width, win.height)
        && whole == Size::new(size.width + 2 * win.width, size.height + 2 * win.height);
    if !fits {
        return None;
    }
    let mut m = m;
    m.adjust_roi(win.height, win.height, win.width, win.width)
        .ok()
}

/// One level of `size` in a buffer with a border of the window's size (the
/// buffer of `reuse` where it fits, else a new one): `fill(data, row_start,
/// w, h)` writes the pixels, the border is then
/// reflected; returns the view of the level inside the buffer.
fn level(
    win: Size,
    size: Size,
    reuse: Option<Mat>,
    fill: impl FnOnce(&mut [u8], &dyn Fn(usize) -> usize, usize, usize) -> opencv::Result<()>,
) -> opencv::Result<Mat> {
    let (bx, by) = (win.width, win.height);
    let mut buf = match reuse.and_then(|m| reusable(m, win, size)) {
        Some(buf) => buf,
        None => Mat::new_rows_cols_with_default(
            size.height + 2 * by,
            size.width + 2 * bx,
            CV_8UC1,
            0.into(),
        )?,
    };
    let stride = buf.mat_step()[0];
    let (w, h) = (size.width as usize, size.height as usize);
    {
        let data = buf.data_bytes_mut()?;
        let at = |y: usize| (y + by as usize) * stride + bx as usize;
        fill(data, &at, w, h)?;
        fill_border(data, stride, w, h, bx as usize, by as usize);
    }
    buf.adjust_roi(-by, -by, -bx, -bx)
}

/// Column sums `r0 + 4 r1 + 6 r2 + 4 r3 + r4` (at most 16 * 255).
#[inline]
fn vertical(r0: &[u8], r1: &[u8], r2: &[u8], r3: &[u8], r4: &[u8], out: &mut [u16]) {
    let n = out.len();
    let (r0, r1, r2, r3, r4) = (&r0[..n], &r1[..n], &r2[..n], &r3[..n], &r4[..n]);
    for x in 0..n {
        out[x] = r0[x] as u16 + 4 * (r1[x] as u16 + r3[x] as u16) + 6 * r2[x] as u16 + r4[x] as u16;
    }
}

/// One destination row from the column sums: the same taps across, edges
/// reflected 101, rounded as OpenCV's `FixPtCast<uchar, 8>`.
#[inline]
fn horizontal(v: &[u16], out: &mut [u8]) {
    let (sw, dw) = (v.len() as i32, out.len());
    let tap = |x: usize| -> u8 {
        let s = |d: i32| v[reflect101(2 * x as i32 + d, sw) as usize] as u32;
        ((s(-2) + 4 * (s(-1) + s(1)) + 6 * s(0) + s(2) + 128) >> 8) as u8
    };
    // Interior: 2x - 2 >= 0 and 2x + 2 < sw.
    let lo = 1.min(dw);
    let hi = if sw >= 3 {
        (((sw - 3) / 2 + 1) as usize).clamp(lo, dw)
    } else {
        lo
    };
    for (x, o) in out.iter_mut().enumerate().take(lo) {
        *o = tap(x);
    }
    if hi > lo {
        let src = &v[2 * lo - 2..2 * hi + 1];
        for (k, o) in out[lo..hi].iter_mut().enumerate() {
            let s = &src[2 * k..2 * k + 5];
            let sum = s[0] as u32 + 4 * (s[1] as u32 + s[3] as u32) + 6 * s[2] as u32 + s[4] as u32;
            *o = ((sum + 128) >> 8) as u8;
        }
    }
    for (x, o) in out.iter_mut().enumerate().skip(hi) {
        *o = tap(x);
    }
}

/// Fills the border (`bx` columns, `by` rows each side) of the image at
/// (`bx`, `by`) in `data` by reflecting it (101), as `copyMakeBorder` with
/// `BORDER_REFLECT_101 | BORDER_ISOLATED`.
fn fill_border(data: &mut [u8], stride: usize, w: usize, h: usize, bx: usize, by: usize) {
    let (wi, hi) = (w as i32, h as i32);
    for y in by..by + h {
        let row = &mut data[y * stride..y * stride + w + 2 * bx];
        if w > bx + 1 {
            // Every reflected column is inside the row: mirror images of
            // the first and last columns but one.
            let (left, rest) = row.split_at_mut(bx);
            for (k, l) in left.iter_mut().enumerate() {
                *l = rest[bx - k];
            }
            let (inner, right) = row.split_at_mut(bx + w);
            for (k, r) in right.iter_mut().enumerate() {
                *r = inner[bx + w - 2 - k];
            }
            continue;
        }
        for k in 0..bx {
            let d = k as i32 - bx as i32;
            row[k] = row[bx + reflect101(d, wi) as usize];
            let d = wi + k as i32;
            row[bx + w + k] = row[bx + reflect101(d, wi) as usize];
        }
    }
    for k in 0..by {
        let top = by + reflect101(k as i32 - by as i32, hi) as usize;
        data.copy_within(top * stride..top * stride + w + 2 * bx, k * stride);
        let bot = by + reflect101(hi + k as i32, hi) as usize;
        let dst = (by + h + k) * stride;
        data.copy_within(bot * stride..bot * stride + w + 2 * bx, dst);
    }
}
