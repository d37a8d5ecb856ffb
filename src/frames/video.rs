//! Recorded and live sources through OpenCV: video files and printf-style
//! image sequences (`frames/%03d.png`) through `VideoCapture`, a folder of
//! images read in name order (for sequences with gaps in their numbering),
//! and frame grabbers or cameras (`capture:N`).
//!
//! Opening fails with a message that names the path and why; reading reports
//! the end of a file as `End` and a device that stops answering as a
//! `Disconnected` fault. No preprocessing here (see `Preprocess`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use opencv::core::Mat;
use opencv::imgcodecs;
use opencv::prelude::*;
use opencv::videoio::{self, VideoCapture};

use super::{Fault, FaultKind, Frame, FrameSource, OpenError, SourceEvent};

enum Kind {
    /// A file or an image-sequence pattern; timestamps from the frame rate.
    File { fps: f64 },
    /// A live device; timestamps from the monotonic clock.
    Live { started: Instant, failures: u32 },
    /// A folder of still images in name order.
    Folder { files: Vec<PathBuf>, fps: f64 },
}

pub struct VideoSource {
    cap: Option<VideoCapture>,
    kind: Kind,
    what: String,
    index: u64,
}

/// Image files OpenCV reads, by extension.
const IMAGE_EXTENSIONS: &[&str] = &["png", "jpg", "jpeg", "bmp", "tif", "tiff", "pgm", "ppm"];

/// Frames per second assumed for a folder of images or a file that does not
/// say (the seed paper's scanner rate).
pub const DEFAULT_FPS: f64 = 30.0;

impl VideoSource {
    /// A video file, an image-sequence pattern, or a folder of images.
    pub fn open_path(path: &Path) -> Result<Self, OpenError> {
        let what = format!("video:{}", path.display());
        if path.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(path)
                .map_err(|e| {
                    OpenError::Open(format!("{}: cannot list the folder: {e}", path.display()))
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                        IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str())
                    })
                })
                .collect();
            files.sort();
            if files.is_empty() {
                return Err(OpenError::Open(format!(
                    "{}: the folder holds no images ({})",
                    path.display(),
                    IMAGE_EXTENSIONS.join(", ")
                )));
            }
            return Ok(Self {
                cap: None,
                kind: Kind::Folder {
                    files,
                    fps: DEFAULT_FPS,
                },
                what,
                index: 0,
            });
        }
        let is_pattern = path.to_string_lossy().contains('%');
        if !is_pattern {
            match std::fs::File::open(path) {
                Ok(_) => {}
                Err(e) => {
                    return Err(OpenError::Open(format!(
                        "{}: cannot read: {e}",
                        path.display()
                    )))
                }
            }
        }
        // FFmpeg for files (as OpenCV's Python wheels use), OpenCV's own
        // reader for printf-style image sequences.
        let api = if is_pattern {
            videoio::CAP_IMAGES
        } else {
            videoio::CAP_FFMPEG
        };
        let cap = VideoCapture::from_file(path.as_os_str(), api)
            .map_err(|e| OpenError::Open(format!("{}: {e}", path.display())))?;
        if !cap.is_opened().unwrap_or(false) {
            return Err(OpenError::Open(format!(
                "{}: not a video or image sequence OpenCV can decode",
                path.display()
            )));
        }
        let fps = cap.get(videoio::CAP_PROP_FPS).unwrap_or(0.0);
        let fps = if fps.is_finite() && fps > 0.0 {
            fps
        } else {
            DEFAULT_FPS
        };
        Ok(Self {
            cap: Some(cap),
            kind: Kind::File { fps },
            what,
            index: 0,
        })
    }

    /// A frame grabber or camera, by device number.
    pub fn open_capture(n: i32) -> Result<Self, OpenError> {
        let cap = VideoCapture::new(n, videoio::CAP_ANY)
            .map_err(|e| OpenError::Open(format!("capture:{n}: {e}")))?;
        if !cap.is_opened().unwrap_or(false) {
            return Err(OpenError::Open(format!(
                "capture:{n}: no such device, or it is busy (is /dev/video{n} there and free?)"
            )));
        }
        Ok(Self {
            cap: Some(cap),
            kind: Kind::Live {
                started: Instant::now(),
                failures: 0,
            },
            what: format!("capture:{n}"),
            index: 0,
        })
    }
}

impl FrameSource for VideoSource {
    fn next_event(&mut self) -> SourceEvent {
        let index = self.index;
        match &mut self.kind {
            Kind::Folder { files, fps } => {
                let Some(path) = files.get(index as usize) else {
                    return SourceEvent::End;
                };
                self.index += 1;
                match imgcodecs::imread(path.as_os_str(), imgcodecs::IMREAD_UNCHANGED) {
                    Ok(m) if !m.empty() => SourceEvent::Frame(Frame {
                        index,
                        t_s: index as f64 / *fps,
                        image: m,
                    }),
                    Ok(_) | Err(_) => SourceEvent::Fault(Fault {
                        kind: FaultKind::BadFrame,
                        message: format!(
                            "frame {index}: {} is not a readable image",
                            path.display()
                        ),
                    }),
                }
            }
            Kind::File { fps } => {
                let fps = *fps;
                let cap = self.cap.as_mut().expect("file sources hold a capture");
                let mut m = Mat::default();
                match cap.read(&mut m) {
                    Ok(true) if !m.empty() => {
                        self.index += 1;
                        SourceEvent::Frame(Frame {
                            index,
                            t_s: index as f64 / fps,
                            image: m,
                        })
                    }
                    Ok(_) => SourceEvent::End,
                    Err(e) => {
                        self.index += 1;
                        SourceEvent::Fault(Fault {
                            kind: FaultKind::BadFrame,
                            message: format!("frame {index}: {e}"),
                        })
                    }
                }
            }
            Kind::Live { started, failures } => {
                let cap = self.cap.as_mut().expect("live sources hold a capture");
                let mut m = Mat::default();
                match cap.read(&mut m) {
                    Ok(true) if !m.empty() => {
                        *failures = 0;
                        self.index += 1;
                        SourceEvent::Frame(Frame {
                            index,
                            t_s: started.elapsed().as_secs_f64(),
                            image: m,
                        })
                    }
                    other => {
                        *failures += 1;
                        // A few misses are a bad frame; many in a row, a lost device.
                        let kind = if *failures >= 30 {
                            FaultKind::Disconnected
                        } else {
                            FaultKind::BadFrame
                        };
                        let why = match other {
                            Err(e) => e.to_string(),
                            _ => "no frame from the device".to_string(),
                        };
                        SourceEvent::Fault(Fault {
                            kind,
                            message: format!("{}: {why}", self.what),
                        })
                    }
                }
            }
        }
    }

    fn describe(&self) -> String {
        self.what.clone()
    }

    fn fps(&self) -> Option<f64> {
        match &self.kind {
            Kind::File { fps } | Kind::Folder { fps, .. } => Some(*fps),
            Kind::Live { .. } => self
                .cap
                .as_ref()
                .and_then(|c| c.get(videoio::CAP_PROP_FPS).ok())
                .filter(|f| *f > 0.0),
        }
    }
}
