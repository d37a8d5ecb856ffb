//! `smg source check` against real senders: pyigtl's OpenIGTLink server
//! (tests/peers/igtl_server.py, paced on the wall clock) at 30 and 60 Hz,
//! with a stall that recovers, a stall past the timeout, a hang-up and a
//! frame-size change; the real recording in ../shared/data/ultrasound; and
//! the phantom. The reported rate must be within 2 % of what was sent, gaps
//! and stalls found, and the verdict (last line and exit code) follow.
//! Each streams for a few seconds.

mod support;

use std::path::PathBuf;
use std::process::Command;

use support::pyigtl::Peer;

struct Check {
    stdout: String,
    stderr: String,
    code: i32,
}

impl Check {
    fn verdict(&self) -> &str {
        self.stdout.lines().last().unwrap_or("")
    }
    /// The value after `key: ` on its report line.
    fn line(&self, key: &str) -> &str {
        self.stdout
            .lines()
            .find_map(|l| l.strip_prefix(&format!("{key}: ")))
            .unwrap_or_else(|| panic!("no {key:?} line in:\n{}", self.stdout))
    }
    /// The first number on the `rate:` line.
    fn rate(&self) -> f64 {
        let r = self.line("rate");
        r.split_whitespace()
            .next()
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("rate {r:?}"))
    }
}

fn smg_check(uri: &str, extra: &[&str]) -> Check {
    let out = Command::new(env!("CARGO_BIN_EXE_smg"))
        .args(["source", "check", uri])
        .args(extra)
        .output()
        .unwrap();
    Check {
        stdout: String::from_utf8(out.stdout).unwrap(),
        stderr: String::from_utf8(out.stderr).unwrap(),
        code: out.status.code().unwrap_or(-1),
    }
}

fn within_2_percent(got: f64, sent: f64, c: &Check) {
    assert!(
        (got - sent).abs() <= 0.02 * sent,
        "rate {got} Hz, sent {sent} Hz\n{}{}",
        c.stdout,
        c.stderr
    );
}

/// 30 distinct 64x48 frames for the peer to cycle through.
fn frames_file(name: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("smg-source-check-{}-{name}", std::process::id()));
    let px: Vec<u8> = (0..30 * 64 * 48).map(|i| (i * 7 % 251) as u8).collect();
    std::fs::write(&p, px).unwrap();
    p
}

/// What the paced peer said: its last line and the rate it really sent at
/// (frames - 1 over its `SPAN`, first frame written to last).
struct Sent {
    last: String,
    rate_hz: Option<f64>,
}

/// Starts the peer with `args`, checks it, returns the check and what the
/// peer sent.
fn check_peer(name: &str, peer_args: &[&str], check_args: &[&str]) -> (Check, Sent) {
    let file = frames_file(name);
    let peer = Peer::start(&file, 64, 48, peer_args);
    let c = smg_check(&format!("igtl://127.0.0.1:{}", peer.port), check_args);
    let lines = peer.finish();
    let _ = std::fs::remove_file(file);
    let span: Option<f64> = lines
        .iter()
        .find_map(|l| l.strip_prefix("SPAN ").and_then(|v| v.parse().ok()));
    let n: f64 = c
        .line("frames")
        .split(' ')
        .next()
        .and_then(|v| v.parse().ok())
        .unwrap();
    let sent = Sent {
        last: lines.last().cloned().unwrap_or_default(),
        rate_hz: span.map(|s| (n - 1.0) / s),
    };
    (c, sent)
}

#[test]
fn pyigtl_at_30_hz_is_ok_with_its_rate_size_device_spacing_and_latency() {
    let (c, sent) = check_peer(
        "30",
        &[
            "--pace",
            "--rate",
            "30",
            "--count",
            "60",
            "--stamp-wall",
            "--spacing",
            "0.234,0.25",
        ],
        &["--frames", "60", "--seconds", "20"],
    );
    assert_eq!(
        c.verdict(),
        r#"source=ok reason="""#,
        "{}{}",
        c.stdout,
        c.stderr
    );
    assert_eq!(c.code, 0);
    assert_eq!(sent.last, "SENT 60");
    within_2_percent(c.rate(), sent.rate_hz.unwrap(), &c);
    within_2_percent(c.rate(), 30.0, &c);
    assert!(c.line("frames").starts_with("60 in "), "{}", c.stdout);
    assert_eq!(c.line("frame"), "64x48 uint8");
    assert_eq!(c.line("device"), "Image_Reference");
    assert_eq!(c.line("spacing"), "0.2340 x 0.2500 mm/px (columns x rows)");
    assert!(c.line("gaps").starts_with("0 "), "{}", c.stdout);
    assert_eq!(c.line("rejected"), "0");
    // Stamped with the wall clock on the same machine: a real, small lag.
    let lag = c.line("sender timestamp to arrival");
    assert!(lag.contains("over 60 frames"), "{lag}");
    let median: f64 = lag
        .strip_prefix("median ")
        .and_then(|s| s.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("{lag}"));
    assert!((0.0..1000.0).contains(&median), "{lag}");
    // Live: a line per second on stderr.
    assert!(
        c.stderr.lines().filter(|l| l.starts_with("t=")).count() >= 1,
        "{}",
        c.stderr
    );
}

#[test]
fn pyigtl_at_60_hz_is_ok_and_a_protocol_asking_60_hz_degrades_a_30_hz_sender() {
    let (c, sent) = check_peer(
        "60",
        &["--pace", "--rate", "60", "--count", "120"],
        &["--frames", "120", "--seconds", "20"],
    );
    assert_eq!(
        c.verdict(),
        r#"source=ok reason="""#,
        "{}{}",
        c.stdout,
        c.stderr
    );
    within_2_percent(c.rate(), sent.rate_hz.unwrap(), &c);
    // The 1700000000 + i / rate timestamps are not wall-clock time.
    assert!(
        c.line("sender timestamp to arrival")
            .contains("not measured, the sender's clock and ours disagree"),
        "{}",
        c.stdout
    );

    let paper = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("protocols/paper.toml"),
    )
    .unwrap();
    let fast = paper.replacen("seed = 1\n", "seed = 1\nframe_rate_hz = 60\n", 1);
    assert_ne!(fast, paper);
    let proto =
        std::env::temp_dir().join(format!("smg-source-check-{}-60.toml", std::process::id()));
    std::fs::write(&proto, fast).unwrap();
    let (c, sent) = check_peer(
        "30for60",
        &["--pace", "--rate", "30", "--count", "60"],
        &["--frames", "60", "--protocol", proto.to_str().unwrap()],
    );
    let _ = std::fs::remove_file(proto);
    assert_eq!(c.code, 3, "{}", c.stdout);
    assert!(
        c.verdict().starts_with("source=degraded reason=\"")
            && c.verdict()
                .contains(" Hz delivered, below the protocol's 60 Hz"),
        "{}",
        c.stdout
    );
    within_2_percent(c.rate(), sent.rate_hz.unwrap(), &c);
}

#[test]
fn pyigtl_stall_of_one_second_is_a_gap_and_degrades() {
    let (c, sent) = check_peer(
        "stall",
        &[
            "--pace",
            "--rate",
            "30",
            "--count",
            "60",
            "--stall-after",
            "30",
            "--stall-s",
            "1.0",
        ],
        &["--frames", "60", "--seconds", "20"],
    );
    assert_eq!(c.code, 3, "{}{}", c.stdout, c.stderr);
    assert!(
        c.verdict()
            .contains("1 gap(s) over 3x the median interval, longest "),
        "{}",
        c.stdout
    );
    let gaps = c.line("gaps");
    let longest: f64 = gaps
        .rsplit("longest ")
        .next()
        .and_then(|s| s.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("{gaps}"));
    // One frame interval plus the 1 s pause.
    assert!(longest >= 1000.0, "{gaps}");
    assert!(gaps.starts_with("1 "), "{gaps}");
    // The rate counts the pause, as the sender's own span does.
    within_2_percent(c.rate(), sent.rate_hz.unwrap(), &c);
}

#[test]
fn pyigtl_stall_past_the_stall_timeout_fails() {
    let (c, _) = check_peer(
        "stall-long",
        &[
            "--pace",
            "--rate",
            "30",
            "--count",
            "40",
            "--stall-after",
            "15",
            "--stall-s",
            "2.5",
        ],
        &["--seconds", "20", "--stall-timeout", "1"],
    );
    assert_eq!(c.code, 1, "{}{}", c.stdout, c.stderr);
    assert!(
        c.verdict()
            .starts_with("source=failed reason=\"after 15 frames: igtl://127.0.0.1:")
            && c.verdict().contains("stalled: no data for"),
        "{}",
        c.stdout
    );
    assert!(c.line("decoded").contains("1 stalled"), "{}", c.stdout);
}

#[test]
fn pyigtl_hang_up_fails_naming_it() {
    let (c, sent) = check_peer(
        "hangup",
        &[
            "--pace",
            "--rate",
            "30",
            "--count",
            "90",
            "--hangup-after",
            "30",
        ],
        &["--seconds", "10"],
    );
    assert_eq!(sent.last, "HUNG UP after 30 frames");
    assert_eq!(c.code, 1, "{}", c.stdout);
    assert_eq!(
        c.verdict(),
        r#"source=failed reason="after 30 frames: the sender closed the connection""#,
        "{}",
        c.stdout
    );
}

#[test]
fn pyigtl_frame_size_change_fails_and_a_roi_outside_the_frame_fails() {
    let (c, _) = check_peer(
        "resize",
        &[
            "--pace",
            "--rate",
            "30",
            "--count",
            "40",
            "--resize-after",
            "20",
        ],
        &["--frames", "40", "--seconds", "20"],
    );
    assert_eq!(c.code, 1, "{}", c.stdout);
    assert!(
        c.verdict()
            .contains("frame size changed from 64x48 to 32x48 at frame 21 (1 change(s))"),
        "{}",
        c.stdout
    );
    let (c, _) = check_peer(
        "roi",
        &["--pace", "--rate", "30", "--count", "20"],
        &["--roi", "40,0,40,48", "--seconds", "20"],
    );
    assert_eq!(
        c.verdict(),
        r#"source=failed reason="ROI 40,0,40,48 reaches outside the 64x48 source frame""#,
        "{}",
        c.stdout
    );
}

#[test]
fn the_phantom_is_paced_at_its_frame_rate_and_a_slow_one_is_degraded() {
    let c = smg_check("synthetic:size=128x128,frames=75", &["--seconds", "10"]);
    assert_eq!(c.verdict(), r#"source=ok reason="""#, "{}", c.stdout);
    within_2_percent(c.rate(), 30.0, &c);
    assert_eq!(c.line("frame"), "128x128 CV_8UC1");
    let c = smg_check(
        "synthetic:size=128x128,fps=20,frames=50",
        &["--seconds", "10"],
    );
    assert_eq!(c.code, 3);
    within_2_percent(c.rate(), 20.0, &c);
    assert!(
        c.verdict()
            .contains(" Hz delivered, below the protocol's 30 Hz"),
        "{}",
        c.stdout
    );
}

/// A video file written here: the phantom's frames at 25 frames/s (MJPG).
#[test]
fn a_video_file_is_read_at_its_own_rate_and_a_25_fps_file_is_degraded() {
    use opencv::prelude::*;
    use opencv::videoio::{VideoWriter, VideoWriterTrait};
    let path = std::env::temp_dir().join(format!("smg-source-check-{}.avi", std::process::id()));
    let fourcc = VideoWriter::fourcc('M', 'J', 'P', 'G').unwrap();
    let mut w = VideoWriter::new(
        path.to_str().unwrap(),
        fourcc,
        25.0,
        opencv::core::Size::new(128, 128),
        false,
    )
    .unwrap();
    assert!(w.is_opened().unwrap(), "OpenCV cannot write MJPG .avi here");
    let mut phantom = smg::frames::SyntheticSource::new(
        smg::frames::synthetic::SyntheticParams::parse("size=128x128,frames=60").unwrap(),
    );
    while let Some((_, _, px)) = phantom.next_pixels() {
        w.write(&smg::frames::mat_from_gray(px, 128, 128).unwrap())
            .unwrap();
    }
    w.release().unwrap();
    let c = smg_check(&format!("video:{}", path.display()), &["--seconds", "10"]);
    let _ = std::fs::remove_file(&path);
    assert_eq!(c.code, 3, "{}{}", c.stdout, c.stderr);
    within_2_percent(c.rate(), 25.0, &c);
    assert!(c.line("frames").starts_with("60 in "), "{}", c.stdout);
    assert!(
        c.verdict().starts_with(r#"source=degraded reason="2"#)
            && c.verdict()
                .ends_with(r#" Hz delivered, below the protocol's 30 Hz""#),
        "{}",
        c.stdout
    );
}

/// The real recording (1148 x 624 colour, screen-captured scanner picture):
/// its size and pixel type, its muscle ROI accepted and one outside refused.
/// Its decoding speed depends on the machine, so its rate is not asserted.
#[test]
fn the_recording_is_read_in_its_roi() {
    let dir = std::env::var_os("SMG_ULTRASOUND_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/ultrasound")
        });
    let clip = dir.join("drazan2019_mg_isometric_max_01_push_01.mp4");
    if !clip.exists() {
        let why = format!("{} not found", clip.display());
        if std::env::var("SMG_REQUIRE_ALL").as_deref() == Ok("1") {
            panic!("the_recording_is_read_in_its_roi: {why}");
        }
        eprintln!("SKIPPED the_recording_is_read_in_its_roi: {why}");
        return;
    }
    let uri = format!("video:{}", clip.display());
    let c = smg_check(&uri, &["--frames", "20", "--roi", "210,43,727,578"]);
    assert_eq!(c.line("frame"), "1148x624 CV_8UC3");
    assert!(c.line("frames").starts_with("20 in "), "{}", c.stdout);
    assert!(!c.verdict().starts_with("source=failed"), "{}", c.stdout);
    let c = smg_check(&uri, &["--frames", "20", "--roi", "600,43,727,578"]);
    assert_eq!(
        c.verdict(),
        r#"source=failed reason="ROI 600,43,727,578 reaches outside the 1148x624 source frame""#,
        "{}",
        c.stdout
    );
}
