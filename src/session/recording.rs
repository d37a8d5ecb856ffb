//! Lossless recordings of trials, so any trial can be tracked again offline
//! (`smg replay`, [`crate::session::replay`]).
//!
//! Beside a trial's per-frame file `<stem>_frames.csv` the runner writes:
//!
//! - `<stem>_frames.mkv`: the frames the tracker saw (8-bit grayscale at the
//!   working size, after ROI and resize), FFV1 in Matroska through OpenCV's
//!   FFmpeg backend: lossless, so a replay tracks the very same pixels.
//!   Video frame 0 is the *start frame*: the last frame tracked before the
//!   trial began (the tracker's previous frame when the trial's first frame
//!   arrived); video frame `k >= 1` is the trial's frame row `k - 1`.
//! - `<stem>_frames_video.csv`: one row per video frame (`video_frame`,
//!   `frame` — the per-frame file's `frame`, empty for the start frame —,
//!   `t_s` since the trial start, `source_frame`, `source_t_s`, and
//!   `session_t_s`, the session time the tracker was given, exactly: the
//!   One Euro filter's step is a difference of two of them), appended as
//!   each frame is encoded.
//! - `<stem>_tracker.json` ([`TrackerStart`]): the tracker's state at the
//!   start frame (point positions and status), which calibration attempt
//!   the mapping came from (its rows are in `calibrations.csv`), the mapping
//!   thresholds, and every tracking parameter. With the `anchored` tracker
//!   also its whole state ([`AnchoredStart`]: reference points, positions,
//!   status, last frame's figures, the One Euro filters' last samples, all
//!   floating-point values written exactly as strings). Written once,
//!   before the first frame.
//! - `<stem>_reference.png` (`anchored` only): the anchored tracker's
//!   reference frame (the one its points were selected on), lossless 8-bit
//!   gray at the working size; with `tracking.robust.multi_reference` also
//!   `<stem>_reference_1.png`, … : the further references (the accepted
//!   calibration's pose frames), named in `anchored.extra_reference_files`.
//! - `<stem>_checksums.sha256`: written when the trial closes (the video
//!   finished), in `sha256sum` format: the sha256 of each file above and of
//!   the per-frame file, so a replay tells a damaged file (a sum differs)
//!   from a real mismatch. A trial cut short by a killed process has none.
//!
//! Formats: `smg-tracker-start-2` (this one). `smg-tracker-start-1`
//! recordings (no `session_t_s` column, no anchored state) still replay
//! with the `paper` tracker; an `anchored` one of them cannot be replayed.
//!
//! Nothing is overwritten: each file is created new. The video is finished
//! (its index written) when the trial ends, however it ends; a process that
//! is killed during a trial leaves a video without its index, which FFmpeg
//! may still read in part (the index CSV says how many frames were encoded).

use std::fs::OpenOptions;
use std::path::{Path, PathBuf};

use opencv::core::{Mat, Size};
use opencv::prelude::*;
use opencv::videoio::{VideoWriter, CAP_FFMPEG};
use serde::{Deserialize, Serialize};

use crate::session::csvfile::{io_error, sync_dir, write_atomic, Appender};
use crate::session::engine::TrackedPoint;
use crate::session::store::StoreError;
use crate::tracking::mapping::MappingParams;
use crate::tracking::params::TrackingParams;
use crate::tracking::robust::{AnchoredState, GrayFrame};
use crate::tracking::tracker::CursorFilterState;

/// Suffix of per-frame files, which the recording's names replace.
const FRAMES_CSV: &str = "_frames.csv";
pub const VIDEO_SUFFIX: &str = "_frames.mkv";
pub const VIDEO_INDEX_SUFFIX: &str = "_frames_video.csv";
pub const TRACKER_SUFFIX: &str = "_tracker.json";
pub const REFERENCE_SUFFIX: &str = "_reference.png";
pub const CHECKSUMS_SUFFIX: &str = "_checksums.sha256";
/// `format` of a [`TrackerStart`] written now.
pub const TRACKER_FORMAT: &str = "smg-tracker-start-2";
/// The first format: no `session_t_s` column, no anchored state.
pub const TRACKER_FORMAT_1: &str = "smg-tracker-start-1";

pub const VIDEO_INDEX_HEADER: &[&str] = &[
    "video_frame",
    "frame",
    "t_s",
    "source_frame",
    "source_t_s",
    "session_t_s",
];
/// The video index's header in format [`TRACKER_FORMAT_1`].
pub const VIDEO_INDEX_HEADER_1: &[&str] =
    &["video_frame", "frame", "t_s", "source_frame", "source_t_s"];

/// The names of a trial's recording files.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingNames {
    pub video: String,
    pub index: String,
    pub tracker: String,
    pub reference: String,
    pub checksums: String,
}

/// The recording's file names for a per-frame file name (`None` if it does
/// not end in `_frames.csv`).
pub fn recording_names(frames_file: &str) -> Option<RecordingNames> {
    let stem = frames_file.strip_suffix(FRAMES_CSV)?;
    Some(RecordingNames {
        video: format!("{stem}{VIDEO_SUFFIX}"),
        index: format!("{stem}{VIDEO_INDEX_SUFFIX}"),
        tracker: format!("{stem}{TRACKER_SUFFIX}"),
        reference: format!("{stem}{REFERENCE_SUFFIX}"),
        checksums: format!("{stem}{CHECKSUMS_SUFFIX}"),
    })
}

/// One point of the tracker at the start frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StartPoint {
    pub x: f64,
    pub y: f64,
    pub tracked: bool,
}

impl From<TrackedPoint> for StartPoint {
    fn from(p: TrackedPoint) -> Self {
        StartPoint {
            x: p.x,
            y: p.y,
            tracked: p.tracked,
        }
    }
}

/// Which calibration attempt the trial's mapping came from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CalibrationRef {
    pub placement: String,
    pub motion: String,
    pub attempt: u32,
    /// 1 (neutral, up, down) or 2 (neutral, up, right).
    pub dof: u8,
}

/// Start of the fault that ends a trial's recording early, followed by the
/// per-frame file's name and why (`recording stopped: <file>: <why>`, read
/// back by `smg replay`).
pub const RECORDING_STOPPED: &str = "recording stopped: ";

/// `<stem>_tracker.json`: what a replay needs besides the frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackerStart {
    pub format: String,
    pub frames_file: String,
    pub video_file: String,
    pub video_index_file: String,
    /// Working image size, px.
    pub width: i32,
    pub height: i32,
    /// Video frame 0 is the start frame (false only when nothing was tracked
    /// before the trial: then no point is tracked in it either).
    pub start_frame: bool,
    /// The tracker's points after the start frame; empty when no points were
    /// tracked.
    pub points: Vec<StartPoint>,
    /// `None`: the trial ran without a mapping (no cursor).
    pub calibration: Option<CalibrationRef>,
    /// The thresholds the mapping was calibrated with (the 2-DOF ones from
    /// the protocol's 2-DOF calibration step).
    pub mapping_params: MappingParams,
    /// Every tracking parameter of the session.
    pub tracking: TrackingParams,
    /// The `anchored` tracker's whole state after the start frame (format 2;
    /// absent with `paper`, or when no points were tracked).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub anchored: Option<AnchoredStart>,
    /// The tracking quality monitor's timers when it takes the trial's
    /// first frame (absent from recordings made before they were saved:
    /// their warnings are not compared).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quality: Option<crate::tracking::quality::QualityMonitorState>,
}

/// The `anchored` tracker's state at a trial's start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnchoredStart {
    /// The reference frame's file (`<stem>_reference.png`), beside this one.
    pub reference_file: String,
    /// `tracking.robust.multi_reference`: the further references' frames
    /// (`<stem>_reference_1.png`, …, [`extra_reference_name`]), in the
    /// order of `tracker.extra_references`. Absent when there are none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub extra_reference_files: Vec<String>,
    /// The point tracker's state (the previous frame is the start frame,
    /// video frame 0, unless `previous_is_reference`).
    pub tracker: AnchoredState,
    /// The cursor's One Euro filters.
    pub cursor_filter: CursorFilterState,
}

/// One row of `<stem>_frames_video.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VideoIndexRow {
    /// Index in the video file, from 0 (0: the start frame).
    pub video_frame: u64,
    /// The per-frame file's `frame`; empty for the start frame.
    pub frame: Option<u64>,
    /// Seconds since the trial started (negative for the start frame).
    #[serde(serialize_with = "crate::session::number::ser")]
    pub t_s: f64,
    /// The frame's index in its source.
    pub source_frame: u64,
    /// The source's own timestamp of the frame, s.
    #[serde(serialize_with = "crate::session::number::ser")]
    pub source_t_s: f64,
    /// The session time the tracker was given with the frame, s (format 2;
    /// empty in format 1).
    #[serde(default, serialize_with = "crate::session::number::ser_opt")]
    pub session_t_s: Option<f64>,
}

/// Why a recording could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("{}: {what}", path.display())]
    Video { path: PathBuf, what: String },
}

fn video_error(path: &Path) -> impl Fn(opencv::Error) -> RecordError {
    let path = path.to_path_buf();
    move |e| RecordError::Video {
        path: path.clone(),
        what: e.to_string(),
    }
}

/// FFV1, the lossless codec of the recordings.
pub fn ffv1() -> opencv::Result<i32> {
    VideoWriter::fourcc('F', 'F', 'V', '1')
}

/// A trial's recording, open.
pub struct TrialRecorder {
    video_path: PathBuf,
    writer: VideoWriter,
    index: Appender,
    size: Size,
    written: u64,
    /// The session folder, and the files the checksums cover.
    dir: PathBuf,
    summed: Vec<String>,
    checksums: String,
}

impl TrialRecorder {
    /// Creates the recording files of `start.frames_file` in `dir` (none of
    /// them may exist) and writes the tracker state, with `reference` (the
    /// anchored tracker's reference frame, 8-bit gray) when
    /// `start.anchored` names its file.
    pub fn create(
        dir: &Path,
        start: &TrackerStart,
        reference: Option<(&GrayFrame, &[GrayFrame])>,
        fps: f64,
    ) -> Result<Self, RecordError> {
        let video_path = dir.join(&start.video_file);
        let tracker_path = dir.join(
            recording_names(&start.frames_file)
                .map(|n| n.tracker)
                .unwrap_or_else(|| format!("{}{TRACKER_SUFFIX}", start.frames_file)),
        );
        // Reserve every name first: an existing file is an error, never
        // replaced.
        OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&video_path)
            .map_err(io_error("create", &video_path))?;
        let index = Appender::create(&dir.join(&start.video_index_file), VIDEO_INDEX_HEADER)?;
        OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tracker_path)
            .map_err(io_error("create", &tracker_path))?;
        if let Some(a) = &start.anchored {
            let path = dir.join(&a.reference_file);
            let Some((frame, extra)) = reference else {
                return Err(RecordError::Video {
                    path,
                    what: "the anchored tracker's reference frame was not given".into(),
                });
            };
            if extra.len() != a.extra_reference_files.len() {
                return Err(RecordError::Video {
                    path,
                    what: format!(
                        "{} further reference frames for {} file names",
                        extra.len(),
                        a.extra_reference_files.len()
                    ),
                });
            }
            let files = std::iter::once((&a.reference_file, frame))
                .chain(a.extra_reference_files.iter().zip(extra));
            for (name, frame) in files {
                let path = dir.join(name);
                let png = encode_png(frame).map_err(|what| RecordError::Video {
                    path: path.clone(),
                    what,
                })?;
                OpenOptions::new()
                    .write(true)
                    .create_new(true)
                    .open(&path)
                    .map_err(io_error("create", &path))?;
                write_atomic(&path, &png)?;
            }
        }
        let mut json = serde_json::to_vec_pretty(start).map_err(|e| RecordError::Video {
            path: tracker_path.clone(),
            what: format!("cannot encode: {e}"),
        })?;
        json.push(b'\n');
        write_atomic(&tracker_path, &json)?;
        let size = Size::new(start.width, start.height);
        let fps = if fps.is_finite() && fps > 0.0 {
            fps
        } else {
            30.0
        };
        let err = video_error(&video_path);
        let path_str = video_path.to_str().ok_or_else(|| RecordError::Video {
            path: video_path.clone(),
            what: "the path is not UTF-8".into(),
        })?;
        let writer = VideoWriter::new_with_backend(
            path_str,
            CAP_FFMPEG,
            ffv1().map_err(&err)?,
            fps,
            size,
            false,
        )
        .map_err(&err)?;
        if !writer.is_opened().map_err(&err)? {
            return Err(RecordError::Video {
                path: video_path,
                what: "OpenCV's FFmpeg backend cannot write FFV1 video here".into(),
            });
        }
        sync_dir(dir)?;
        let names = recording_names(&start.frames_file);
        let mut summed = vec![
            start.frames_file.clone(),
            start.video_file.clone(),
            start.video_index_file.clone(),
        ];
        summed.extend(names.as_ref().map(|n| n.tracker.clone()));
        if let Some(a) = &start.anchored {
            summed.push(a.reference_file.clone());
            summed.extend(a.extra_reference_files.iter().cloned());
        }
        Ok(TrialRecorder {
            video_path,
            writer,
            index,
            size,
            written: 0,
            dir: dir.to_path_buf(),
            summed,
            checksums: names.map_or_else(
                || format!("{}{CHECKSUMS_SUFFIX}", start.frames_file),
                |n| n.checksums,
            ),
        })
    }

    /// Encodes one frame (8-bit grayscale at the recording's size) and
    /// appends its index row; returns its video frame number. `session_t_s`
    /// is the time the tracker was given with it.
    pub fn write(
        &mut self,
        image: &Mat,
        frame: Option<u64>,
        t_s: f64,
        source_frame: u64,
        source_t_s: f64,
        session_t_s: f64,
    ) -> Result<u64, RecordError> {
        let err = video_error(&self.video_path);
        let size = image.size().map_err(&err)?;
        if size != self.size || image.typ() != opencv::core::CV_8UC1 {
            return Err(RecordError::Video {
                path: self.video_path.clone(),
                what: format!(
                    "frame {}x{} of type {} does not match the recording's {}x{} 8-bit gray",
                    size.width,
                    size.height,
                    image.typ(),
                    self.size.width,
                    self.size.height
                ),
            });
        }
        self.writer.write(image).map_err(&err)?;
        let n = self.written;
        self.index.serialize(&VideoIndexRow {
            video_frame: n,
            frame,
            t_s,
            source_frame,
            source_t_s,
            session_t_s: Some(session_t_s),
        })?;
        self.written += 1;
        Ok(n)
    }

    /// Frames encoded so far.
    pub fn written(&self) -> u64 {
        self.written
    }

    /// Finishes the video (its index and trailer written), fsyncs both
    /// files, then writes the trial's checksums file (call it after the
    /// per-frame file's last row); returns the frames encoded.
    pub fn finish(mut self) -> Result<u64, RecordError> {
        let err = video_error(&self.video_path);
        self.writer.release().map_err(&err)?;
        std::fs::File::open(&self.video_path)
            .and_then(|f| f.sync_all())
            .map_err(io_error("fsync", &self.video_path))?;
        self.index.sync()?;
        let text = checksum_lines(&self.dir, &self.summed)?;
        let path = self.dir.join(&self.checksums);
        OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(io_error("create", &path))?;
        write_atomic(&path, text.as_bytes())?;
        Ok(self.written)
    }
}

/// Lower-case hex sha256 of the file at `path`, read in pieces.
pub fn file_sha256(path: &Path) -> std::io::Result<String> {
    use sha2::{Digest, Sha256};
    use std::io::Read;
    let mut f = std::fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// The checksums file's text for `files` (names in `dir`), `sha256sum`'s
/// format: `<hex>  <name>` per line, so `sha256sum -c` checks it too.
pub fn checksum_lines(dir: &Path, files: &[String]) -> Result<String, StoreError> {
    let mut text = String::new();
    for name in files {
        let path = dir.join(name);
        let sum = file_sha256(&path).map_err(io_error("read", &path))?;
        text.push_str(&format!("{sum}  {name}\n"));
    }
    Ok(text)
}

/// Reads a checksums file: (file name, hex sha256) per line, or what is
/// wrong with it, with its line.
pub fn read_checksums(path: &Path) -> Result<Vec<(String, String)>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read: {e}"))?;
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let ok = line
            .split_once("  ")
            .filter(|(sum, name)| {
                sum.len() == 64
                    && sum.bytes().all(|b| b.is_ascii_hexdigit())
                    && !name.is_empty()
                    && !name.contains('/')
            })
            .map(|(sum, name)| (name.to_string(), sum.to_ascii_lowercase()));
        match ok {
            Some(e) => out.push(e),
            None => return Err(format!("line {}: not `<sha256>  <file name>`", k + 1)),
        }
    }
    if !text.ends_with('\n') || out.is_empty() {
        return Err("cut short (no complete last line)".into());
    }
    Ok(out)
}

/// `frame` (8-bit gray) as PNG: lossless.
fn encode_png(frame: &GrayFrame) -> Result<Vec<u8>, String> {
    if frame.typ != opencv::core::CV_8UC1 {
        return Err(format!(
            "the reference frame is of type {}, not 8-bit gray",
            frame.typ
        ));
    }
    let m = frame.to_mat().map_err(|e| e.to_string())?;
    let mut buf = opencv::core::Vector::<u8>::new();
    let ok = opencv::imgcodecs::imencode(".png", &m, &mut buf, &opencv::core::Vector::new())
        .map_err(|e| e.to_string())?;
    if !ok {
        return Err("OpenCV cannot encode PNG".into());
    }
    Ok(buf.to_vec())
}

/// The file name of further reference `k` (from 1) beside the reference
/// frame's file `reference_file` (`<stem>_reference.png`):
/// `<stem>_reference_<k>.png`.
pub fn extra_reference_name(reference_file: &str, k: usize) -> String {
    let stem = reference_file
        .strip_suffix(".png")
        .unwrap_or(reference_file);
    format!("{stem}_{k}.png")
}

/// Reads a reference frame written by [`TrialRecorder::create`]: 8-bit gray,
/// `width` x `height`.
pub fn read_reference(path: &Path, width: i32, height: i32) -> Result<Mat, RecordError> {
    let bad = |what: String| RecordError::Video {
        path: path.to_path_buf(),
        what,
    };
    let bytes = std::fs::read(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let m = opencv::imgcodecs::imdecode(
        &opencv::core::Vector::<u8>::from_slice(&bytes),
        opencv::imgcodecs::IMREAD_UNCHANGED,
    )
    .map_err(|e| bad(e.to_string()))?;
    if m.empty() {
        return Err(bad("not a PNG image OpenCV can read".into()));
    }
    if m.typ() != opencv::core::CV_8UC1 || m.cols() != width || m.rows() != height {
        return Err(bad(format!(
            "a {}x{} image of type {}, not the recording's {width}x{height} 8-bit gray",
            m.cols(),
            m.rows(),
            m.typ()
        )));
    }
    Ok(m)
}

/// Reads a recording's frames back, one 8-bit grayscale `Mat` each.
pub struct VideoReader {
    path: PathBuf,
    cap: opencv::videoio::VideoCapture,
}

impl VideoReader {
    pub fn open(path: &Path) -> Result<Self, RecordError> {
        let err = video_error(path);
        let s = path.to_str().ok_or_else(|| RecordError::Video {
            path: path.to_path_buf(),
            what: "the path is not UTF-8".into(),
        })?;
        let cap = opencv::videoio::VideoCapture::from_file(s, CAP_FFMPEG).map_err(&err)?;
        if !cap.is_opened().map_err(&err)? {
            return Err(RecordError::Video {
                path: path.to_path_buf(),
                what: "OpenCV cannot open it as a video".into(),
            });
        }
        Ok(VideoReader {
            path: path.to_path_buf(),
            cap,
        })
    }

    /// The next frame, or `None` at the end.
    pub fn next_frame(&mut self) -> Result<Option<Mat>, RecordError> {
        let err = video_error(&self.path);
        let mut m = Mat::default();
        if !self.cap.read(&mut m).map_err(&err)? || m.empty() {
            return Ok(None);
        }
        Ok(Some(match m.channels() {
            1 => m,
            _ => {
                // FFmpeg hands gray video out as BGR with three equal
                // channels; any one of them is the frame.
                let mut g = Mat::default();
                opencv::core::extract_channel(&m, &mut g, 0).map_err(&err)?;
                g
            }
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise_frame(seed: u32, w: i32, h: i32) -> Mat {
        let mut m = Mat::new_rows_cols_with_default(h, w, opencv::core::CV_8UC1, 0.into()).unwrap();
        let mut x = seed.wrapping_mul(2654435761).max(1);
        for b in m.data_bytes_mut().unwrap() {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            *b = (x >> 24) as u8;
        }
        m
    }

    #[test]
    fn ffv1_round_trip_is_lossless_and_names_never_repeat() {
        let dir = std::env::temp_dir().join(format!("smg-rec-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let frames_file = "sub-A_ses-01_place-X_motion-y_run-01_frames.csv";
        let names = recording_names(frames_file).unwrap();
        let start = TrackerStart {
            format: TRACKER_FORMAT.into(),
            frames_file: frames_file.into(),
            video_file: names.video.clone(),
            video_index_file: names.index.clone(),
            width: 96,
            height: 64,
            start_frame: true,
            points: vec![],
            calibration: None,
            mapping_params: MappingParams::default(),
            tracking: TrackingParams::default(),
            anchored: None,
            quality: None,
        };
        // The per-frame file the store writes beside the recording (the
        // recording's checksums cover it).
        std::fs::write(dir.join(frames_file), "frame\n").unwrap();
        let mut rec = TrialRecorder::create(&dir, &start, None, 30.0).unwrap();
        let frames: Vec<Mat> = (0..12).map(|i| noise_frame(i + 1, 96, 64)).collect();
        for (i, f) in frames.iter().enumerate() {
            rec.write(f, Some(i as u64), i as f64 / 30.0, i as u64, 0.0, 0.0)
                .unwrap();
        }
        // A frame of the wrong size is refused, not written.
        assert!(rec
            .write(&noise_frame(1, 32, 32), None, 0.0, 0, 0.0, 0.0)
            .is_err());
        assert_eq!(rec.finish().unwrap(), 12);
        let mut rd = VideoReader::open(&dir.join(&names.video)).unwrap();
        for (i, f) in frames.iter().enumerate() {
            let g = rd
                .next_frame()
                .unwrap()
                .unwrap_or_else(|| panic!("frame {i}"));
            assert_eq!(g.typ(), opencv::core::CV_8UC1);
            assert_eq!(
                g.data_bytes().unwrap(),
                f.data_bytes().unwrap(),
                "frame {i}"
            );
        }
        assert!(rd.next_frame().unwrap().is_none());
        // A second recording of the same trial is refused.
        assert!(TrialRecorder::create(&dir, &start, None, 30.0).is_err());
        let back: TrackerStart =
            serde_json::from_slice(&std::fs::read(dir.join(&names.tracker)).unwrap()).unwrap();
        assert_eq!(back, start);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
