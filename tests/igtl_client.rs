//! The `igtl://` client against misbehaving senders on loopback, written
//! here in Rust so each fault is exact: a stall, a message trickled too
//! slowly, a connection closed mid-message, a corrupt frame between good
//! ones, an absurd body size, a valid image over the size limit (skipped,
//! the stream goes on), the frame size changing mid-stream (a fault), a
//! refused connection, and `reconnect()`.
//! Each ends as the documented event with its reason counted, never a
//! panic or a hang.

use std::io::Write;
use std::net::{TcpListener, TcpStream};
use std::thread;
use std::time::{Duration, Instant};

use smg::frames::igtl::decode::encode::{message, timestamp, ImageSpec};
use smg::frames::igtl::decode::{Header, HEADER_SIZE, MAX_BODY_SIZE};
use smg::frames::igtl::{IgtlConfig, IgtlSource, RejectReason};
use smg::frames::{FaultKind, FrameSource, Preprocess, SourceEvent, WorkingSource};

fn frame_msg(i: u8) -> Vec<u8> {
    let mut spec = ImageSpec::gray8(8, 6, vec![i; 48]);
    spec.spacing_mm = (0.2, 0.3);
    message(
        1,
        "IMAGE",
        "Image_Reference",
        timestamp(100.0 + i as f64 / 10.0),
        &spec.content(),
        &[],
    )
}

/// A one-connection sender running `script` on its socket.
fn sender(script: impl FnOnce(TcpStream) + Send + 'static) -> (u16, thread::JoinHandle<()>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let h = thread::spawn(move || {
        let (s, _) = listener.accept().unwrap();
        script(s);
    });
    (port, h)
}

fn quick() -> IgtlConfig {
    IgtlConfig {
        stall_timeout: Duration::from_millis(400),
        message_timeout: Duration::from_millis(800),
        ..IgtlConfig::default()
    }
}

fn expect_frame(ev: SourceEvent, index: u64) -> smg::frames::Frame {
    match ev {
        SourceEvent::Frame(f) => {
            assert_eq!(f.index, index);
            f
        }
        other => panic!("expected frame {index}, got {other:?}"),
    }
}

#[test]
fn frames_then_clean_close_is_end() {
    let (port, h) = sender(|mut s| {
        for i in 0..3 {
            s.write_all(&frame_msg(i)).unwrap();
        }
    });
    let mut src = IgtlSource::connect("127.0.0.1", port, quick()).unwrap();
    for i in 0..3 {
        let f = expect_frame(src.next_event(), i);
        assert!((f.t_s - i as f64 / 10.0).abs() < 1e-6, "{}", f.t_s);
    }
    assert!(matches!(src.next_event(), SourceEvent::End));
    assert!(matches!(src.next_event(), SourceEvent::End));
    h.join().unwrap();
    let st = src.status();
    assert_eq!(
        st.ended.as_deref(),
        Some("the sender closed the connection")
    );
    assert_eq!((st.stats.images, st.frames), (3, 3));
}

#[test]
fn stalled_sender_is_a_disconnect_after_the_timeout() {
    let (port, h) = sender(|mut s| {
        s.write_all(&frame_msg(0)).unwrap();
        thread::sleep(Duration::from_millis(1500));
    });
    let mut src = IgtlSource::connect("127.0.0.1", port, quick()).unwrap();
    expect_frame(src.next_event(), 0);
    let t0 = Instant::now();
    let logged = match src.next_event() {
        SourceEvent::Fault(f) => {
            assert_eq!(f.kind, FaultKind::Disconnected);
            assert!(f.message.contains("igtl://127.0.0.1:"), "{f}");
            // The idle time the source measured, as the fault logs it.
            f.message
                .split("stalled: no data for ")
                .nth(1)
                .and_then(|r| r.split(" s (stall timeout 0.4 s)").next())
                .and_then(|x| x.parse::<f64>().ok())
                .unwrap_or_else(|| panic!("no idle time and stall timeout in {f}"))
        }
        other => panic!("{other:?}"),
    };
    // Never given up before the timeout (the give-up time of the README's
    // reliability table: the stall timeout, plus at most a 0.1 s read poll
    // and scheduling).
    assert!(logged >= 0.4, "gave up after {logged} s, before 0.4 s");
    assert!(logged < 1.4, "gave up only after {logged} s");
    let waited = t0.elapsed();
    assert!(
        waited >= Duration::from_millis(400) && waited < Duration::from_millis(1400),
        "{waited:?}"
    );
    assert_eq!(src.status().stats.rejected(RejectReason::Stalled), 1);
    assert!(matches!(src.next_event(), SourceEvent::End));
    h.join().unwrap();
}

#[test]
fn trickling_sender_is_too_slow() {
    let (port, h) = sender(|mut s| {
        for b in frame_msg(0) {
            if s.write_all(&[b]).is_err() {
                return;
            }
            thread::sleep(Duration::from_millis(50));
        }
    });
    let mut src = IgtlSource::connect("127.0.0.1", port, quick()).unwrap();
    match src.next_event() {
        SourceEvent::Fault(f) => assert!(f.message.contains("too slow"), "{f}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(src.status().stats.rejected(RejectReason::Slow), 1);
    drop(src);
    h.join().unwrap();
}

#[test]
fn close_mid_message_is_end_with_a_truncated_count() {
    let (port, h) = sender(|mut s| {
        s.write_all(&frame_msg(0)).unwrap();
        s.write_all(&frame_msg(1)[..70]).unwrap();
    });
    let mut src = IgtlSource::connect("127.0.0.1", port, quick()).unwrap();
    expect_frame(src.next_event(), 0);
    assert!(matches!(src.next_event(), SourceEvent::End));
    h.join().unwrap();
    let st = src.status();
    assert!(
        st.ended.as_deref().unwrap().contains("mid-message"),
        "{:?}",
        st.ended
    );
    assert_eq!(st.stats.rejected(RejectReason::Truncated), 1);
}

#[test]
fn corrupt_frame_between_good_ones_is_a_bad_frame_and_the_stream_goes_on() {
    let (port, h) = sender(|mut s| {
        s.write_all(&frame_msg(0)).unwrap();
        let mut bad = frame_msg(1);
        let last = bad.len() - 1;
        bad[last] ^= 0x55;
        s.write_all(&bad).unwrap();
        s.write_all(&message(1, "WHATEVER", "", 0, &[1, 2], &[]))
            .unwrap();
        s.write_all(&frame_msg(2)).unwrap();
    });
    let mut src = IgtlSource::connect("127.0.0.1", port, quick()).unwrap();
    expect_frame(src.next_event(), 0);
    match src.next_event() {
        SourceEvent::Fault(f) => {
            assert_eq!(f.kind, FaultKind::BadFrame);
            assert!(
                f.message.contains("frame 1") && f.message.contains("crc mismatch"),
                "{f}"
            );
        }
        other => panic!("{other:?}"),
    }
    let f = expect_frame(src.next_event(), 2);
    use opencv::prelude::*;
    assert_eq!(f.image.data_bytes().unwrap(), &[2u8; 48][..]);
    assert!(matches!(src.next_event(), SourceEvent::End));
    h.join().unwrap();
    let st = src.status().stats;
    assert_eq!(st.rejected(RejectReason::CrcMismatch), 1);
    assert_eq!(st.rejected(RejectReason::UnknownType), 1);
    assert_eq!(st.images, 2);
}

#[test]
fn absurd_body_size_ends_the_stream_without_allocating() {
    let (port, h) = sender(|mut s| {
        s.write_all(&frame_msg(0)).unwrap();
        let mut hd = Header::parse(&frame_msg(1)[..HEADER_SIZE]).unwrap();
        hd.body_size = u64::MAX / 2;
        s.write_all(&hd.encode()).unwrap();
        let _ = s.write_all(&[0u8; 1000]);
        thread::sleep(Duration::from_millis(300));
    });
    let cfg = IgtlConfig {
        end_on_loss: true,
        ..quick()
    };
    let mut src = IgtlSource::connect("127.0.0.1", port, cfg).unwrap();
    expect_frame(src.next_event(), 0);
    assert!(matches!(src.next_event(), SourceEvent::End));
    let st = src.status();
    let why = st.ended.unwrap();
    assert!(
        why.contains("too large") && why.contains("cannot be resynchronised"),
        "{why}"
    );
    assert_eq!(st.stats.rejected(RejectReason::TooLarge), 1);
    h.join().unwrap();
}

/// A real IMAGE message (8200 x 8200 8-bit, CRC right) whose body is over
/// the 64 MiB limit: a bad frame, skipped whole as it arrives (never
/// buffered) and counted; the frames after it are read (issue 21).
#[test]
fn an_oversized_valid_image_is_skipped_and_the_stream_goes_on() {
    let big = {
        let spec = ImageSpec::gray8(8200, 8200, vec![7; 8200 * 8200]);
        message(
            1,
            "IMAGE",
            "Image_Reference",
            timestamp(100.05),
            &spec.content(),
            &[],
        )
    };
    assert!(big.len() as u64 - HEADER_SIZE as u64 > MAX_BODY_SIZE);
    let (port, h) = sender(move |mut s| {
        s.write_all(&frame_msg(0)).unwrap();
        s.write_all(&big).unwrap();
        s.write_all(&frame_msg(2)).unwrap();
        s.write_all(&frame_msg(3)).unwrap();
    });
    // 64 MiB take a while on a busy machine: no "too slow" here.
    let cfg = IgtlConfig {
        message_timeout: Duration::from_secs(60),
        ..quick()
    };
    let mut src = IgtlSource::connect("127.0.0.1", port, cfg).unwrap();
    expect_frame(src.next_event(), 0);
    match src.next_event() {
        SourceEvent::Fault(f) => {
            assert_eq!(f.kind, FaultKind::BadFrame, "{f:?}");
            assert!(
                f.message.contains("frame 1")
                    && f.message.contains("too large")
                    && f.message.contains("skipped whole"),
                "{}",
                f.message
            );
        }
        other => panic!("expected a bad frame, got {other:?}"),
    }
    expect_frame(src.next_event(), 2);
    expect_frame(src.next_event(), 3);
    assert!(matches!(src.next_event(), SourceEvent::End));
    let st = src.status();
    assert_eq!(st.stats.rejected(RejectReason::TooLarge), 1);
    assert_eq!(st.stats.images, 3);
    assert_eq!(
        st.ended.as_deref(),
        Some("the sender closed the connection")
    );
    h.join().unwrap();
}

/// The same size announced with a body whose CRC does not match: the
/// header was not a message, so the framing is lost.
#[test]
fn an_oversized_body_with_a_wrong_crc_loses_the_framing() {
    let (port, h) = sender(|mut s| {
        s.write_all(&frame_msg(0)).unwrap();
        let mut hd = Header::parse(&frame_msg(1)[..HEADER_SIZE]).unwrap();
        hd.body_size = MAX_BODY_SIZE + 1000;
        s.write_all(&hd.encode()).unwrap();
        let chunk = vec![0u8; 1 << 20];
        let mut left = hd.body_size as usize;
        while left > 0 {
            let n = left.min(chunk.len());
            s.write_all(&chunk[..n]).unwrap();
            left -= n;
        }
        let _ = s.write_all(&frame_msg(2));
        thread::sleep(Duration::from_millis(300));
    });
    let cfg = IgtlConfig {
        end_on_loss: true,
        message_timeout: Duration::from_secs(60),
        ..quick()
    };
    let mut src = IgtlSource::connect("127.0.0.1", port, cfg).unwrap();
    expect_frame(src.next_event(), 0);
    assert!(matches!(src.next_event(), SourceEvent::End));
    let why = src.status().ended.unwrap();
    assert!(
        why.contains("crc mismatch") && why.contains("cannot be resynchronised"),
        "{why}"
    );
    h.join().unwrap();
}

/// The scanner's image size changing mid-stream (8x6 to 10x4, as a depth
/// change would) is not stretched to the working size: the working source
/// ends the stream with a `Disconnected` fault naming both sizes, so a
/// session marks its trial and requires a new calibration (issue 21).
#[test]
fn a_frame_size_change_mid_stream_is_a_fault_not_a_stretched_frame() {
    let (port, h) = sender(|mut s| {
        s.write_all(&frame_msg(0)).unwrap();
        s.write_all(&frame_msg(1)).unwrap();
        let spec = ImageSpec::gray8(10, 4, vec![5; 40]);
        let other = message(
            1,
            "IMAGE",
            "Image_Reference",
            timestamp(100.2),
            &spec.content(),
            &[],
        );
        s.write_all(&other).unwrap();
        s.write_all(&other).unwrap();
        thread::sleep(Duration::from_millis(300));
    });
    let src = IgtlSource::connect("127.0.0.1", port, quick()).unwrap();
    let mut w = WorkingSource::new(Box::new(src), Preprocess::new(None, 32, 32));
    use opencv::prelude::*;
    for i in 0..2 {
        let f = expect_frame(w.next_event(), i);
        assert_eq!((f.image.cols(), f.image.rows()), (32, 32));
    }
    for _ in 0..2 {
        match w.next_event() {
            SourceEvent::Fault(f) => {
                assert_eq!(f.kind, FaultKind::Disconnected, "{f:?}");
                assert!(
                    f.message.contains("frame 2")
                        && f.message.contains("from 8x6 CV_8UC1 to 10x4 CV_8UC1")
                        && f.message.contains(&format!("igtl://127.0.0.1:{port}")),
                    "{}",
                    f.message
                );
            }
            other => panic!("expected the format change as a fault, got {other:?}"),
        }
    }
    h.join().unwrap();
}

#[test]
fn refused_connection_names_the_uri() {
    let port = {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let e = IgtlSource::connect("127.0.0.1", port, quick())
        .err()
        .unwrap();
    let msg = e.to_string();
    assert!(
        msg.starts_with(&format!("igtl://127.0.0.1:{port}: cannot connect")),
        "{msg}"
    );
}

#[test]
fn reconnect_continues_indices_and_time() {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let h = thread::spawn(move || {
        for frames in [0..2u8, 2..4] {
            let (mut s, _) = listener.accept().unwrap();
            for i in frames {
                s.write_all(&frame_msg(i)).unwrap();
            }
        }
    });
    let mut src = IgtlSource::connect("127.0.0.1", port, quick()).unwrap();
    expect_frame(src.next_event(), 0);
    expect_frame(src.next_event(), 1);
    assert!(matches!(src.next_event(), SourceEvent::End));
    src.reconnect().unwrap();
    assert_eq!(src.status().ended, None);
    expect_frame(src.next_event(), 2);
    let f = expect_frame(src.next_event(), 3);
    assert!((f.t_s - 0.3).abs() < 1e-6, "{}", f.t_s);
    assert!(matches!(src.next_event(), SourceEvent::End));
    assert_eq!(src.status().stats.images, 4);
    h.join().unwrap();
}

#[test]
fn spacing_follows_the_resize_to_the_working_size() {
    let (port, h) = sender(|mut s| s.write_all(&frame_msg(0)).unwrap());
    let src = IgtlSource::connect("127.0.0.1", port, quick()).unwrap();
    let mut w = WorkingSource::new(Box::new(src), Preprocess::new(None, 32, 24));
    let f = expect_frame(w.next_event(), 0);
    use opencv::prelude::*;
    assert_eq!((f.image.cols(), f.image.rows()), (32, 24));
    let (sx, sy) = w.spacing_mm().unwrap();
    // 8x6 px at 0.2x0.3 mm resized to 32x24: a quarter of the spacing.
    assert!(
        (sx - 0.05).abs() < 1e-6 && (sy - 0.075).abs() < 1e-6,
        "{sx} {sy}"
    );
    h.join().unwrap();
}
