//! How much disk a session's recordings will take, and whether the disk
//! has it: checked before a session starts (`smg run`, which says both and
//! warns when the free space is below the estimate), and what a write that
//! failed because the disk is full looks like ([`is_disk_full`]), so the
//! runner can stop the session cleanly instead of going on without its
//! files (docs/architecture.md, Sessions; docs/codebook.md, `storage`).
//!
//! The estimate is the protocol's trial time (each 1-D trial and each 2-D
//! task once, `protocol::outline::trial_seconds`) times the frame rate
//! times the recording's bytes per frame: FFV1 of 8-bit ultrasound
//! ([`FFV1_BYTES_PER_PIXEL`], measured) plus the per-frame CSV rows and the
//! video index ([`CSV_BYTES_PER_FRAME`]). Redone trials and 2-D attempts
//! add to it; the check says so rather than guess how many there will be.
//! Pure arithmetic and one `statvfs` call.

use std::path::Path;

/// Bytes per pixel of a lossless FFV1 recording of ultrasound frames
/// (`session::recording`): measured on the built-in phantom at 256 x 256
/// (`smg demo --protocol protocols/quick.toml --headless --record`: 47.9 MB
/// of video for 959 frames, 0.761 B/px, 1.50 MB per second of trial at 30
/// frames/s), as investigators report for real recordings. Speckle
/// compresses poorly: about three quarters of the raw 8-bit size.
pub const FFV1_BYTES_PER_PIXEL: f64 = 0.76;

/// Bytes per frame of the text files beside the video: the per-frame CSV
/// row (`<stem>_frames.csv`) and the video index row
/// (`<stem>_frames_video.csv`); measured with the figure above: 130.
pub const CSV_BYTES_PER_FRAME: f64 = 130.0;

/// What a protocol's recordings need, at one frame size and rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Need {
    /// Seconds of trials (one attempt each).
    pub trial_s: f64,
    /// The recording's frame size, px.
    pub width: u32,
    pub height: u32,
    /// Frames per second.
    pub fps: f64,
    /// Estimated bytes.
    pub bytes: u64,
}

/// The recordings of `trial_s` seconds of trials at `width x height` and
/// `fps` frames per second.
pub fn estimate(trial_s: f64, width: u32, height: u32, fps: f64) -> Need {
    let per_frame =
        FFV1_BYTES_PER_PIXEL * f64::from(width) * f64::from(height) + CSV_BYTES_PER_FRAME;
    let frames = (trial_s.max(0.0) * fps.max(0.0)).ceil();
    Need {
        trial_s,
        width,
        height,
        fps,
        bytes: (frames * per_frame).ceil() as u64,
    }
}

/// Bytes an unprivileged process may still write on the file system that
/// holds `dir` (`statvfs`: available blocks times the fragment size).
pub fn free_bytes(dir: &Path) -> std::io::Result<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes())
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?;
    // SAFETY: `c` is a valid NUL-terminated path and `st` a properly sized,
    // zeroed statvfs that the call fills in.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    let rc = unsafe { libc::statvfs(c.as_ptr(), &mut st) };
    if rc != 0 {
        return Err(std::io::Error::last_os_error());
    }
    // The field types differ between platforms (u32 on some).
    #[allow(clippy::unnecessary_cast)]
    let (avail, frsize) = (st.f_bavail as u64, st.f_frsize as u64);
    Ok(avail.saturating_mul(frsize))
}

/// The check before a session: what it needs, what is free.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    pub need: Need,
    /// Free bytes where the session is written.
    pub free: u64,
}

impl Check {
    /// Below the estimate: the investigator is warned.
    pub fn low(&self) -> bool {
        self.free < self.need.bytes
    }

    /// One line for the investigator: `recordings: about 1.4 GB for 16:00
    /// of trials at 512x512, 30 frames/s; 93.2 GB free in sessions`, and
    /// the warning when the space is short.
    pub fn line(&self, dir: &Path) -> String {
        let n = &self.need;
        let s = n.trial_s.round() as u64;
        let head = format!(
            "recordings: about {} for {}:{:02} of trials at {}x{}, {} frames/s (redone trials add to it); {} free in {}",
            human(n.bytes),
            s / 60,
            s % 60,
            n.width,
            n.height,
            fmt_fps(n.fps),
            human(self.free),
            dir.display()
        );
        if self.low() {
            format!(
                "WARNING: not enough disk space for this session's recordings. {head}. \
                 Free space there, choose another --sessions folder, or run with --no-record; \
                 a disk that fills during a trial stops the session (the trial is marked and \
                 the session can be resumed)"
            )
        } else {
            head
        }
    }

    /// The `storage` event's detail (docs/codebook.md): `key=value` pairs.
    pub fn detail(&self) -> String {
        let n = &self.need;
        format!(
            "need_bytes={} free_bytes={} trial_s={:.1} frame={}x{} fps={} verdict={}",
            n.bytes,
            self.free,
            n.trial_s,
            n.width,
            n.height,
            fmt_fps(n.fps),
            if self.low() { "low" } else { "ok" }
        )
    }
}

fn fmt_fps(f: f64) -> String {
    if (f - f.round()).abs() < 1e-9 {
        format!("{}", f.round() as i64)
    } else {
        format!("{f:.1}")
    }
}

/// Bytes as `812 kB`, `1.4 MB`, `3.2 GB` (powers of 1000, as disks are sold).
pub fn human(b: u64) -> String {
    let b = b as f64;
    if b >= 1e9 {
        format!("{:.1} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.1} MB", b / 1e6)
    } else {
        format!("{:.0} kB", (b / 1e3).ceil())
    }
}

/// True for a write refused because the disk (or the quota, or the
/// process's file-size limit) is full: ENOSPC, EDQUOT, EFBIG.
pub fn is_disk_full(e: &std::io::Error) -> bool {
    matches!(
        e.raw_os_error(),
        Some(libc::ENOSPC) | Some(libc::EDQUOT) | Some(libc::EFBIG)
    ) || matches!(
        e.kind(),
        std::io::ErrorKind::StorageFull | std::io::ErrorKind::FileTooLarge
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_estimate_scales_with_time_pixels_and_rate() {
        // 60 s at 256x256, 30 frames/s: 1800 frames.
        let n = estimate(60.0, 256, 256, 30.0);
        let per_frame: f64 = 0.76 * 65536.0 + 130.0;
        assert_eq!(n.bytes, (1800.0 * per_frame).ceil() as u64);
        // About 1.5 MB per second at 256x256, as reported.
        let per_s = n.bytes as f64 / 60.0;
        assert!((1.4e6..1.6e6).contains(&per_s), "{per_s}");
        // The paper's 48 minutes of trials at the scanner's 512x512: many GB.
        let paper = estimate(48.0 * 60.0, 512, 512, 30.0);
        assert!(paper.bytes > 16_000_000_000, "{}", paper.bytes);
        assert_eq!(estimate(0.0, 512, 512, 30.0).bytes, 0);
    }

    #[test]
    fn the_line_says_need_and_free_and_warns_below() {
        let need = estimate(16.0 * 60.0, 512, 512, 30.0);
        let ok = Check {
            need,
            free: 93_200_000_000,
        };
        let line = ok.line(Path::new("sessions"));
        assert!(!ok.low());
        assert!(
            line.starts_with(&format!(
                "recordings: about {} for 16:00 of trials at 512x512, 30 frames/s",
                human(need.bytes)
            )),
            "{line}"
        );
        assert!(line.ends_with("; 93.2 GB free in sessions"), "{line}");
        let short = Check {
            need,
            free: need.bytes - 1,
        };
        assert!(short.low());
        let line = short.line(Path::new("sessions"));
        assert!(line.starts_with("WARNING: not enough disk space"), "{line}");
        assert!(line.contains("--no-record"), "{line}");
        assert!(
            short.detail().ends_with("verdict=low"),
            "{}",
            short.detail()
        );
        assert!(ok
            .detail()
            .starts_with(&format!("need_bytes={} free_bytes=93200000000", need.bytes)));
        assert_eq!(human(999), "1 kB");
        assert_eq!(human(1_440_000), "1.4 MB");
        assert_eq!(human(3_210_000_000), "3.2 GB");
    }

    #[test]
    fn free_space_is_read_from_the_file_system() {
        let dir = std::env::temp_dir();
        let free = free_bytes(&dir).unwrap();
        assert!(free > 0);
        let e = free_bytes(Path::new("/nonexistent/smg-storage")).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::NotFound);
    }

    #[test]
    fn full_disk_errors_are_told_from_others() {
        for code in [libc::ENOSPC, libc::EDQUOT, libc::EFBIG] {
            assert!(is_disk_full(&std::io::Error::from_raw_os_error(code)));
        }
        assert!(!is_disk_full(&std::io::Error::from_raw_os_error(
            libc::EACCES
        )));
    }
}
