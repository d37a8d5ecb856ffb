//! Frame sources behind one interface, named by URI (docs/architecture.md, Conventions): the built-in
//! phantom (`synthetic`), recorded files and image sequences (`video:`),
//! frame grabbers and cameras (`capture:`); and the preprocessing every
//! source shares: grayscale 8-bit, an optional ROI crop, a resize to the
//! working size.
//!
//! A source reports its end and its faults as values (`SourceEvent`), never
//! as panics: one bad frame is skipped and counted, a disconnect ends the
//! stream, and the caller decides what the session does about it. Tracking
//! is not this module's business.

pub mod check;
pub mod igtl;
pub mod live_check;
pub mod paced;
pub mod phantom;
pub mod synthetic;
pub mod uri;
pub mod video;

use std::fmt;

use opencv::core::{Mat, Rect, Size, CV_8UC1};
use opencv::imgproc;
use opencv::prelude::*;

pub use paced::Paced;
pub use synthetic::SyntheticSource;
pub use uri::SourceUri;

/// One grayscale 8-bit frame at the working size.
#[derive(Debug)]
pub struct Frame {
    /// Index in the source, from 0, counting every frame the source produced
    /// (including ones later dropped), so gaps are visible.
    pub index: u64,
    /// Seconds since the source started: simulated for `synthetic`, from the
    /// container's frame rate for files, monotonic clock for live sources.
    pub t_s: f64,
    pub image: Mat,
}

/// What can go wrong with a source.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// One frame could not be used; the stream goes on.
    BadFrame,
    /// The stream is gone (device unplugged, connection closed).
    Disconnected,
    /// The source cannot work as configured (ROI outside the frame, a file
    /// that is not a video); retrying will not help.
    Config,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Fault {
    pub kind: FaultKind,
    pub message: String,
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

/// The result of asking a source for its next frame.
#[derive(Debug)]
pub enum SourceEvent {
    Frame(Frame),
    /// The source has no more frames (end of file, synthetic length).
    End,
    Fault(Fault),
}

/// Anything that yields frames.
pub trait FrameSource: Send {
    fn next_event(&mut self) -> SourceEvent;
    /// What this source is, for logs and messages.
    fn describe(&self) -> String;
    /// Frames per second the source claims, if it knows.
    fn fps(&self) -> Option<f64>;
    /// Pixel spacing of the last frame delivered, mm per px along x
    /// (columns) and y (rows), if the source knows it (OpenIGTLink does).
    fn spacing_mm(&self) -> Option<(f64, f64)> {
        None
    }
}

/// Region of interest in source pixels: x, y, width, height (x, y >= 0 and
/// w, h > 0 as [`Roi::parse`] checks; the session manifest stores it as is).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Roi {
    pub x: i32,
    pub y: i32,
    pub w: i32,
    pub h: i32,
}

impl Roi {
    pub fn parse(s: &str) -> Result<Self, String> {
        let v: Vec<i32> = s
            .split(',')
            .map(|t| t.trim().parse::<i32>())
            .collect::<Result<_, _>>()
            .map_err(|_| format!("ROI {s:?}: expected x,y,w,h as four whole numbers"))?;
        match v[..] {
            [x, y, w, h] if x >= 0 && y >= 0 && w > 0 && h > 0 => Ok(Roi { x, y, w, h }),
            [_, _, _, _] => Err(format!("ROI {s:?}: x and y must be >= 0 and w, h > 0")),
            _ => Err(format!("ROI {s:?}: expected x,y,w,h as four whole numbers")),
        }
    }

    /// Checks the ROI lies inside a frame of the given size.
    pub fn check_inside(&self, width: i32, height: i32) -> Result<(), String> {
        if self.x + self.w > width || self.y + self.h > height {
            Err(format!(
                "ROI {self} reaches outside the {width}x{height} source frame"
            ))
        } else {
            Ok(())
        }
    }
}

impl fmt::Display for Roi {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{},{},{},{}", self.x, self.y, self.w, self.h)
    }
}

/// Working image size: width x height.
pub fn parse_size(s: &str) -> Result<(i32, i32), String> {
    s.split_once('x')
        .and_then(|(w, h)| Some((w.parse::<i32>().ok()?, h.parse::<i32>().ok()?)))
        .filter(|(w, h)| (32..=4096).contains(w) && (32..=4096).contains(h))
        .ok_or_else(|| format!("size {s:?}: expected WxH, each from 32 to 4096"))
}

/// Converts a raw source image to grayscale 8-bit, crops the ROI and resizes
/// to the working size.
#[derive(Debug, Clone)]
pub struct Preprocess {
    pub roi: Option<Roi>,
    pub size: Size,
}

impl Preprocess {
    pub fn new(roi: Option<Roi>, width: i32, height: i32) -> Self {
        Self {
            roi,
            size: Size::new(width, height),
        }
    }

    pub fn apply(&self, raw: &Mat) -> Result<Mat, Fault> {
        let fault = |kind, message: String| Fault { kind, message };
        if raw.empty() {
            return Err(fault(FaultKind::BadFrame, "empty frame".into()));
        }
        let cv = |e: opencv::Error| fault(FaultKind::BadFrame, format!("bad frame: {e}"));
        let gray = match raw.channels() {
            1 if raw.typ() == CV_8UC1 => raw.clone(),
            1 => {
                // 16-bit or float scalar images: scale to 8 bits by range.
                let mut out = Mat::default();
                opencv::core::normalize(
                    raw,
                    &mut out,
                    0.0,
                    255.0,
                    opencv::core::NORM_MINMAX,
                    CV_8UC1,
                    &opencv::core::no_array(),
                )
                .map_err(cv)?;
                out
            }
            3 | 4 => {
                let mut out = Mat::default();
                let code = if raw.channels() == 3 {
                    imgproc::COLOR_BGR2GRAY
                } else {
                    imgproc::COLOR_BGRA2GRAY
                };
                imgproc::cvt_color(raw, &mut out, code, 0).map_err(cv)?;
                out
            }
            n => return Err(fault(FaultKind::BadFrame, format!("{n}-channel frame"))),
        };
        let cropped = match self.roi {
            Some(r) => {
                r.check_inside(gray.cols(), gray.rows())
                    .map_err(|m| fault(FaultKind::Config, m))?;
                Mat::roi(&gray, Rect::new(r.x, r.y, r.w, r.h))
                    .map_err(cv)?
                    .try_clone()
                    .map_err(cv)?
            }
            None => gray,
        };
        if cropped.size().map_err(cv)? == self.size {
            return Ok(cropped);
        }
        let shrinking = cropped.cols() >= self.size.width && cropped.rows() >= self.size.height;
        let mut out = Mat::default();
        imgproc::resize(
            &cropped,
            &mut out,
            self.size,
            0.0,
            0.0,
            if shrinking {
                imgproc::INTER_AREA
            } else {
                imgproc::INTER_LINEAR
            },
        )
        .map_err(cv)?;
        Ok(out)
    }
}

/// A source with its preprocessing applied: what the tracker consumes.
///
/// A raw frame whose size or pixel type differs from the stream's first
/// frame is not stretched to the working size: the tracker's points and
/// any calibration belong to the old geometry, so the stream ends there with
/// a `Disconnected` fault naming the change (a session marks its trial and
/// requires a new calibration, as for any lost source; a reconnection
/// starts afresh with the new size).
pub struct WorkingSource {
    inner: Box<dyn FrameSource>,
    pre: Preprocess,
    /// Size of the last raw frame (width, height), to rescale the spacing.
    raw_size: Option<(i32, i32)>,
    /// The first raw frame's (width, height, OpenCV type).
    format: Option<(i32, i32, i32)>,
    /// The format changed: the stream is over.
    changed: Option<Fault>,
}

impl WorkingSource {
    pub fn new(inner: Box<dyn FrameSource>, pre: Preprocess) -> Self {
        Self {
            inner,
            pre,
            raw_size: None,
            format: None,
            changed: None,
        }
    }
    pub fn preprocess(&self) -> &Preprocess {
        &self.pre
    }
}

impl FrameSource for WorkingSource {
    fn next_event(&mut self) -> SourceEvent {
        if let Some(f) = &self.changed {
            return SourceEvent::Fault(f.clone());
        }
        match self.inner.next_event() {
            SourceEvent::Frame(f) => {
                let now = (f.image.cols(), f.image.rows(), f.image.typ());
                let first = *self.format.get_or_insert(now);
                if now != first {
                    let type_name =
                        |t: i32| opencv::core::type_to_string(t).unwrap_or_else(|_| t.to_string());
                    let fault = Fault {
                        kind: FaultKind::Disconnected,
                        message: format!(
                            "{} frame {}: the frame format changed mid-stream, from {}x{} {} to \
                             {}x{} {}; not stretched: what was tracked and calibrated belongs to \
                             the old one",
                            self.inner.describe(),
                            f.index,
                            first.0,
                            first.1,
                            type_name(first.2),
                            now.0,
                            now.1,
                            type_name(now.2)
                        ),
                    };
                    self.changed = Some(fault.clone());
                    return SourceEvent::Fault(fault);
                }
                self.raw_size = Some((f.image.cols(), f.image.rows()));
                match self.pre.apply(&f.image) {
                    Ok(image) => SourceEvent::Frame(Frame { image, ..f }),
                    Err(mut fault) => {
                        fault.message = format!("frame {}: {}", f.index, fault.message);
                        SourceEvent::Fault(fault)
                    }
                }
            }
            other => other,
        }
    }
    fn describe(&self) -> String {
        self.inner.describe()
    }
    fn fps(&self) -> Option<f64> {
        self.inner.fps()
    }
    /// The inner source's spacing, rescaled by the resize to the working
    /// size (the ROI crop does not change it).
    fn spacing_mm(&self) -> Option<(f64, f64)> {
        let (sx, sy) = self.inner.spacing_mm()?;
        let (w, h) = match (self.pre.roi, self.raw_size) {
            (Some(r), _) => (r.w, r.h),
            (None, Some(size)) => size,
            (None, None) => return Some((sx, sy)),
        };
        Some((
            sx * w as f64 / self.pre.size.width as f64,
            sy * h as f64 / self.pre.size.height as f64,
        ))
    }
}

/// Why a source could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    #[error("{0}")]
    Uri(#[from] uri::UriError),
    #[error("{0}")]
    Open(String),
}

/// Opens the source a URI names (without preprocessing).
pub fn open(uri: &SourceUri) -> Result<Box<dyn FrameSource>, OpenError> {
    match uri {
        SourceUri::Synthetic(p) => Ok(Box::new(SyntheticFrames(SyntheticSource::new(p.clone())))),
        SourceUri::Video(path) => Ok(Box::new(video::VideoSource::open_path(path)?)),
        SourceUri::Capture(n) => Ok(Box::new(video::VideoSource::open_capture(*n)?)),
        SourceUri::Igtl { host, port } => Ok(Box::new(igtl::IgtlSource::connect(
            host,
            *port,
            igtl::IgtlConfig::default(),
        )?)),
    }
}

/// Opens a source and applies ROI and resize to the working size.
pub fn open_working(
    uri: &SourceUri,
    roi: Option<Roi>,
    width: i32,
    height: i32,
) -> Result<WorkingSource, OpenError> {
    Ok(WorkingSource::new(
        open(uri)?,
        Preprocess::new(roi, width, height),
    ))
}

/// Wraps the phantom as a `FrameSource` of OpenCV images.
pub struct SyntheticFrames(pub SyntheticSource);

impl FrameSource for SyntheticFrames {
    fn next_event(&mut self) -> SourceEvent {
        let (w, h) = (self.0.params().width as i32, self.0.params().height as i32);
        match self.0.next_pixels() {
            None => SourceEvent::End,
            Some((index, t_s, px)) => match mat_from_gray(px, w, h) {
                Ok(image) => SourceEvent::Frame(Frame { index, t_s, image }),
                Err(e) => SourceEvent::Fault(Fault {
                    kind: FaultKind::BadFrame,
                    message: format!("frame {index}: {e}"),
                }),
            },
        }
    }
    fn describe(&self) -> String {
        format!("synthetic:{}", self.0.params().to_query())
    }
    fn fps(&self) -> Option<f64> {
        Some(self.0.params().fps)
    }
}

/// Copies 8-bit grayscale pixels into a new `Mat`.
pub fn mat_from_gray(px: &[u8], width: i32, height: i32) -> opencv::Result<Mat> {
    let mut m = Mat::new_rows_cols_with_default(height, width, CV_8UC1, 0.into())?;
    m.data_bytes_mut()?.copy_from_slice(px);
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roi_parse_and_check() {
        let r = Roi::parse("210,43,727,578").unwrap();
        assert_eq!(
            r,
            Roi {
                x: 210,
                y: 43,
                w: 727,
                h: 578
            }
        );
        assert!(r.check_inside(1148, 624).is_ok());
        let e = r.check_inside(640, 480).unwrap_err();
        assert!(e.contains("outside the 640x480"), "{e}");
        assert!(Roi::parse("1,2,3").is_err());
        assert!(Roi::parse("1,2,0,4").is_err());
        assert!(Roi::parse("a,b,c,d").is_err());
    }

    #[test]
    fn preprocess_crops_and_resizes_color_frames() {
        let raw = Mat::new_rows_cols_with_default(
            100,
            200,
            opencv::core::CV_8UC3,
            opencv::core::Scalar::new(10.0, 20.0, 30.0, 0.0),
        )
        .unwrap();
        let pre = Preprocess::new(
            Some(Roi {
                x: 10,
                y: 10,
                w: 50,
                h: 40,
            }),
            64,
            64,
        );
        let out = pre.apply(&raw).unwrap();
        assert_eq!((out.cols(), out.rows(), out.channels()), (64, 64, 1));
        let bad = Preprocess::new(
            Some(Roi {
                x: 190,
                y: 0,
                w: 50,
                h: 40,
            }),
            64,
            64,
        );
        assert_eq!(bad.apply(&raw).unwrap_err().kind, FaultKind::Config);
        assert_eq!(
            pre.apply(&Mat::default()).unwrap_err().kind,
            FaultKind::BadFrame
        );
    }

    #[test]
    fn synthetic_source_ends_as_a_value() {
        let p = SyntheticParams::parse("frames=3,size=64x64").unwrap();
        let mut s = open(&SourceUri::Synthetic(p)).unwrap();
        let mut n = 0;
        loop {
            match s.next_event() {
                SourceEvent::Frame(f) => {
                    assert_eq!(f.index, n);
                    assert!((f.t_s - n as f64 / 30.0).abs() < 1e-12);
                    n += 1;
                }
                SourceEvent::End => break,
                SourceEvent::Fault(f) => panic!("{f}"),
            }
        }
        assert_eq!(n, 3);
    }

    use super::synthetic::SyntheticParams;
}
