//! The README's reliability figures for OpenIGTLink, held by tests against
//! the real `smg source check` (issue 21), so a regression shows.
//!
//! Memory under hostile input: the real `smg source check` reads a sender
//! on loopback that streams 128x128 frames at 30 Hz and sends, between
//! them, an IMAGE message too large to accept (8200x8200, 67 MB, its CRC
//! right: skipped whole as it arrives, never buffered) and a frame whose
//! CRC is wrong (a bad frame); the stream goes on. The process's peak
//! resident memory (`VmHWM` of /proc/PID/status, read while it still runs,
//! after the hostile input) must stay under a bound that holding the 67 MB
//! message would break; the figure is printed. (A 1 GiB length prefix
//! whose body does not match ends the stream; tests/igtl_client.rs holds
//! that it allocates nothing.)
//!
//! Giving up on a stalled stream: a sender that stops mid-stream with the
//! connection open is given up after the default stall timeout (5 s) and
//! not much later; the time from its last byte to the check's end is
//! printed and bounded.

use std::io::Write;
use std::net::TcpListener;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use smg::frames::igtl::decode::encode::{message, timestamp, ImageSpec};
use smg::frames::igtl::decode::{HEADER_SIZE, MAX_BODY_SIZE};

/// Peak resident set of `pid` in MiB, from /proc.
fn peak_mib(pid: u32) -> Option<f64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

fn frame(i: u64) -> Vec<u8> {
    let px: Vec<u8> = (0..128 * 128)
        .map(|k| ((k * 7 + i as usize * 13) % 251) as u8)
        .collect();
    message(
        1,
        "IMAGE",
        "Image_Reference",
        timestamp(100.0 + i as f64 / 30.0),
        &ImageSpec::gray8(128, 128, px).content(),
        &[],
    )
}

/// The bound: what `smg source check` needs with OpenCV loaded (77 MiB
/// measured here, 86 MB in issue 21), with room, and below what holding
/// the 67 MB message once (64 MiB more) would take.
const BOUND_MIB: f64 = 120.0;

#[test]
fn hostile_igtl_input_keeps_memory_bounded() {
    let big = message(
        1,
        "IMAGE",
        "Image_Reference",
        timestamp(99.0),
        &ImageSpec::gray8(8200, 8200, vec![7; 8200 * 8200]).content(),
        &[],
    );
    assert!(big.len() as u64 - HEADER_SIZE as u64 > MAX_BODY_SIZE);
    let mut bad = frame(0);
    let n = bad.len();
    bad[n - 1] ^= 0xff; // the body no longer matches its CRC

    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let hostile_sent = Arc::new(AtomicBool::new(false));
    let done = Arc::new(AtomicBool::new(false));
    let (sent, stop) = (hostile_sent.clone(), done.clone());
    let sender = std::thread::spawn(move || {
        let (mut s, _) = listener.accept().unwrap();
        let t0 = Instant::now();
        for i in 0.. {
            if stop.load(Ordering::Relaxed) {
                return;
            }
            let due = t0 + Duration::from_secs_f64(i as f64 / 30.0);
            if let Some(w) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(w);
            }
            if s.write_all(&frame(i)).is_err() {
                return;
            }
            if i == 10 {
                // Written whole only once smg has read (and skipped) all
                // but what the socket buffers hold.
                s.write_all(&big).unwrap();
                s.write_all(&bad).unwrap();
                sent.store(true, Ordering::Relaxed);
            }
        }
    });

    let mut child = Command::new(env!("CARGO_BIN_EXE_smg"))
        .args(["source", "check", &format!("igtl://127.0.0.1:{port}")])
        .args(["--seconds", "6", "--stall-timeout", "20"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let until = Instant::now() + Duration::from_secs(60);
    while !hostile_sent.load(Ordering::Relaxed) {
        assert!(
            Instant::now() < until,
            "the hostile messages were never sent"
        );
        assert!(child.try_wait().unwrap().is_none(), "smg ended early");
        std::thread::sleep(Duration::from_millis(20));
    }
    // Let the frames after them through, then read the peak while the
    // check still listens.
    std::thread::sleep(Duration::from_millis(1000));
    let peak = peak_mib(pid).expect("smg still runs: its /proc status");
    let out = child.wait_with_output().unwrap();
    done.store(true, Ordering::Relaxed);
    let _ = sender.join();
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("smg source check under hostile input: peak resident {peak:.0} MiB");
    // The check saw the hostile messages as rejections and went on.
    let rejected = stdout
        .lines()
        .find(|l| l.starts_with("rejected: "))
        .unwrap_or_else(|| panic!("no rejected line:\n{stdout}"));
    assert_eq!(rejected, "rejected: 2", "{stdout}");
    let frames: u64 = stdout
        .lines()
        .find_map(|l| l.strip_prefix("frames: "))
        .and_then(|l| l.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no frames line:\n{stdout}"));
    assert!(
        frames > 30,
        "{frames} frames: the stream did not go on\n{stdout}"
    );
    assert!(
        peak < BOUND_MIB,
        "peak resident {peak:.0} MiB, over {BOUND_MIB} MiB\n{stdout}"
    );
}

/// A sender that goes silent with its connection open is given up at the
/// default stall timeout (5 s; 5.3 s measured in issue 21), never before
/// it, and within a second after it; the check names the stall.
#[test]
fn a_stalled_stream_is_given_up_at_the_stall_timeout() {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let done = Arc::new(AtomicBool::new(false));
    let stop = done.clone();
    let sender = std::thread::spawn(move || -> Instant {
        let (mut s, _) = listener.accept().unwrap();
        let t0 = Instant::now();
        for i in 0..30u64 {
            let due = t0 + Duration::from_secs_f64(i as f64 / 30.0);
            if let Some(w) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(w);
            }
            s.write_all(&frame(i)).unwrap();
        }
        s.flush().unwrap();
        let last = Instant::now();
        // Silent, the connection open, until the check has ended.
        while !stop.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(20));
        }
        drop(s);
        last
    });
    let child = Command::new(env!("CARGO_BIN_EXE_smg"))
        .args(["source", "check", &format!("igtl://127.0.0.1:{port}")])
        .args(["--seconds", "60"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let ended = Instant::now();
    done.store(true, Ordering::Relaxed);
    let last = sender.join().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let gave_up = ended.duration_since(last).as_secs_f64();
    eprintln!("smg source check gave up on a stalled stream {gave_up:.2} s after its last byte");
    let verdict = stdout.lines().last().unwrap_or_default();
    assert!(verdict.starts_with("source=failed"), "{stdout}");
    let logged: f64 = verdict
        .split("stalled: no data for ")
        .nth(1)
        .and_then(|r| r.split(" s (stall timeout 5.0 s)").next())
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("no stall and its timeout in the verdict:\n{stdout}"));
    assert!(
        (5.0..5.5).contains(&logged),
        "idle {logged} s logged\n{stdout}"
    );
    assert!(
        (5.0..6.0).contains(&gave_up),
        "gave up {gave_up:.2} s after the last byte\n{stdout}"
    );
}
