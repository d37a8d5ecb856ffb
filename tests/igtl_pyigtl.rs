//! Frames streamed to smg by a real OpenIGTLink implementation written by
//! others: pyigtl's `OpenIGTLinkServer` (tests/peers/igtl_server.py), in a
//! virtual environment the test creates once under `target/pyigtl-venv`.
//! Checks that 8- and 16-bit IMAGE messages, header versions 1 and 2, arrive
//! pixel for pixel with their spacing and timestamps through the library
//! source, and that `smg track igtl://...` tracks the phantom's frames to
//! exactly the rows `smg track synthetic:...` gives for the same pixels.
//! Loopback only. If the environment cannot be made, the tests fail and say
//! why: they never skip.

mod support;

use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use smg::frames::igtl::{IgtlConfig, IgtlSource};
use smg::frames::synthetic::{default_calibration_frames, SyntheticParams};
use smg::frames::{FrameSource, SourceEvent, SyntheticSource};

use support::pyigtl::Peer;

/// The peer's last line once it has exited cleanly.
fn last_line(peer: Peer) -> String {
    peer.finish().pop().unwrap_or_default()
}

fn tmp(name: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("smg-igtl-{}-{name}", std::process::id()));
    let _ = std::fs::remove_file(&p);
    p
}

/// Reads every event until the end: frames as (index, t_s, pixels).
fn receive_all(src: &mut IgtlSource) -> Vec<(u64, f64, Vec<u8>)> {
    use opencv::prelude::*;
    let mut out = Vec::new();
    loop {
        match src.next_event() {
            SourceEvent::Frame(f) => {
                let px = f.image.data_bytes().unwrap().to_vec();
                out.push((f.index, f.t_s, px));
            }
            SourceEvent::End => return out,
            SourceEvent::Fault(f) => panic!("fault after {} frames: {f}", out.len()),
        }
    }
}

fn connect(port: u16) -> IgtlSource {
    let cfg = IgtlConfig {
        stall_timeout: Duration::from_secs(20),
        message_timeout: Duration::from_secs(20),
        ..IgtlConfig::default()
    };
    IgtlSource::connect("127.0.0.1", port, cfg).expect("connect to the pyigtl peer")
}

#[test]
fn pyigtl_8bit_frames_arrive_intact_with_spacing_and_timestamps() {
    let (w, h, n) = (64usize, 48usize, 20usize);
    let frames: Vec<Vec<u8>> = (0..n)
        .map(|i| {
            (0..w * h)
                .map(|p| ((p * 31 + i * 17) % 256) as u8)
                .collect()
        })
        .collect();
    let file = tmp("u8.raw");
    std::fs::write(&file, frames.concat()).unwrap();
    let peer = Peer::start(
        &file,
        w,
        h,
        &["--spacing", "0.2,0.3", "--string-every", "5"],
    );
    let mut src = connect(peer.port);
    let got = receive_all(&mut src);
    assert_eq!(last_line(peer), format!("SENT {n}"));
    assert_eq!(got.len(), n);
    for (i, (index, t_s, px)) in got.iter().enumerate() {
        assert_eq!(*index, i as u64);
        assert!((t_s - i as f64 / 30.0).abs() < 1e-6, "frame {i}: t_s {t_s}");
        assert!(px == &frames[i], "frame {i}: pixels differ");
    }
    let (sx, sy) = src.spacing_mm().expect("spacing");
    assert!(
        (sx - 0.2).abs() < 1e-6 && (sy - 0.3).abs() < 1e-6,
        "{sx} {sy}"
    );
    let status = src.status();
    assert_eq!((status.stats.images, status.stats.skipped), (n as u64, 4));
    assert_eq!(status.stats.rejected_total(), 0, "{}", status.stats);
    assert_eq!(
        status.ended.as_deref(),
        Some("the sender closed the connection")
    );
}

#[test]
fn pyigtl_16bit_header_v2_frames_are_scaled_by_their_min_max() {
    let (w, h, n) = (40usize, 30usize, 8usize);
    let frames: Vec<Vec<u16>> = (0..n)
        .map(|i| {
            (0..w * h)
                .map(|p| (1000 + ((p * 37 + i * 7) % (500 * (i + 1))) * 10) as u16)
                .collect()
        })
        .collect();
    let file = tmp("u16.raw");
    let bytes: Vec<u8> = frames
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    std::fs::write(&file, bytes).unwrap();
    let peer = Peer::start(
        &file,
        w,
        h,
        &[
            "--dtype",
            "uint16",
            "--header-version",
            "2",
            "--spacing",
            "0.5,0.25",
        ],
    );
    let mut src = connect(peer.port);
    let got = receive_all(&mut src);
    assert_eq!(last_line(peer), format!("SENT {n}"));
    assert_eq!(got.len(), n);
    for (i, (_, _, px)) in got.iter().enumerate() {
        // The documented rule, computed independently: min-max to 0..255.
        let lo = *frames[i].iter().min().unwrap() as f64;
        let hi = *frames[i].iter().max().unwrap() as f64;
        let want: Vec<u8> = frames[i]
            .iter()
            .map(|&v| ((v as f64 - lo) * 255.0 / (hi - lo)).round() as u8)
            .collect();
        assert!(px == &want, "frame {i}: pixels differ");
    }
    let (sx, sy) = src.spacing_mm().unwrap();
    assert!((sx - 0.5).abs() < 1e-6 && (sy - 0.25).abs() < 1e-6);
    assert_eq!(src.status().stats.images, n as u64);
}

/// The phantom's frames as raw 8-bit pixels.
fn phantom_frames(frames: u64, size: usize) -> Vec<u8> {
    let params = SyntheticParams {
        frames,
        width: size,
        height: size,
        ..SyntheticParams::default()
    };
    let mut src = SyntheticSource::new(params);
    let mut out = Vec::new();
    while let Some((_, _, px)) = src.next_pixels() {
        out.extend_from_slice(px);
    }
    out
}

fn smg_track(source: &str, extra: &[&str]) -> (String, String) {
    let [n, u, d, _] = default_calibration_frames(30.0);
    let out = Command::new(env!("CARGO_BIN_EXE_smg"))
        .args(["track", source, "--size", "256x256"])
        .args(["--neutral", &n.to_string(), "--up", &u.to_string()])
        .args(["--down", &d.to_string()])
        .args(extra)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "smg track {source} failed: {stderr}");
    (String::from_utf8(out.stdout).unwrap(), stderr)
}

/// CSV rows without the trailing `frames=... fps=...` line, split into cells.
fn rows(stdout: &str) -> Vec<Vec<String>> {
    stdout
        .lines()
        .filter(|l| !l.starts_with("frames="))
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

#[test]
fn smg_track_over_pyigtl_matches_tracking_the_same_frames_locally() {
    let frames = 240u64;
    let file = tmp("phantom.raw");
    std::fs::write(&file, phantom_frames(frames, 256)).unwrap();
    let peer = Peer::start(
        &file,
        256,
        256,
        &["--header-version", "2", "--spacing", "0.234,0.234"],
    );
    let uri = format!("igtl://127.0.0.1:{}", peer.port);
    let (over_igtl, stderr) = smg_track(&uri, &[]);
    assert_eq!(last_line(peer), format!("SENT {frames}"));
    let (local, _) = smg_track(
        &format!("synthetic:seed=1,frames={frames},size=256x256"),
        &[],
    );
    let (a, b) = (rows(&over_igtl), rows(&local));
    assert_eq!(a.len(), frames as usize + 1, "header + one row per frame");
    assert_eq!(a[0], b[0], "header");
    for (ra, rb) in a.iter().zip(&b).skip(1) {
        // frame and points_ok identical; t_s from the timestamps (float32
        // on the wire), so the cursor, whose filter steps by t_s, agrees to
        // far below a pixel rather than bit for bit (CSV numbers are
        // written exactly: the shortest form that reads back the same).
        assert_eq!((&ra[0], &ra[3]), (&rb[0], &rb[3]), "row {ra:?} vs {rb:?}");
        let (ya, yb): (f64, f64) = (ra[2].parse().unwrap(), rb[2].parse().unwrap());
        assert!(
            (ya - yb).abs() < 1e-7,
            "cursor_y {ya} vs {yb}: row {ra:?} vs {rb:?}"
        );
        let (ta, tb): (f64, f64) = (ra[1].parse().unwrap(), rb[1].parse().unwrap());
        assert!((ta - tb).abs() < 2e-4, "t_s {ta} vs {tb}");
    }
    let cursor_cells = a.iter().skip(1).filter(|r| !r[2].is_empty()).count();
    assert!(cursor_cells > 200, "only {cursor_cells} rows have a cursor");
    assert!(
        stderr.contains("the sender closed the connection"),
        "{stderr}"
    );
    assert!(stderr.contains(&format!("{frames} images")), "{stderr}");
}

#[test]
fn smg_track_over_pyigtl_stops_after_frames_n() {
    let frames = 300u64;
    let file = tmp("phantom-n.raw");
    std::fs::write(&file, phantom_frames(frames, 256)).unwrap();
    let peer = Peer::start(&file, 256, 256, &[]);
    let uri = format!("igtl://127.0.0.1:{}", peer.port);
    let (out, stderr) = smg_track(&uri, &["--frames", "180"]);
    let last = last_line(peer);
    assert!(
        last.starts_with("CLIENT GONE") || last == "SENT 300",
        "{last}"
    );
    assert_eq!(rows(&out).len(), 181);
    assert!(
        out.lines().last().unwrap().starts_with("frames=180 "),
        "{out}"
    );
    assert!(stderr.contains("stopped after --frames 180"), "{stderr}");
}
