//! `smg demo --udp PORT`: a receiver on loopback gets one JSON datagram per
//! tracked frame, numbered without a gap, and those sent during the trials
//! carry exactly the per-frame CSVs' values.

mod support;

use support::store::TempRoot;

use std::net::UdpSocket;
use std::process::Command;
use std::time::Duration;

use support::streams::*;

#[test]
fn every_tracked_frame_is_one_datagram_and_the_trials_match_the_csvs() {
    let root = TempRoot::unmade("streams-udp");
    let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = rx.local_addr().unwrap().port();
    let handle = std::thread::spawn(move || {
        rx.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
        let mut got = Vec::new();
        let mut buf = [0u8; 2048];
        while let Ok(n) = rx.recv(&mut buf) {
            got.push(String::from_utf8(buf[..n].to_vec()).unwrap());
            // After the first, the stream is flowing: end on a pause.
            rx.set_read_timeout(Some(Duration::from_secs(3))).unwrap();
        }
        got
    });
    let out = Command::new(env!("CARGO_BIN_EXE_smg"))
        .args(["demo", "--headless", "--protocol", "protocols/quick.toml"])
        .arg("--sessions")
        .arg(&root)
        .args(["--udp", &port.to_string()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let got = handle.join().unwrap();
    let dir = session_dir(&root);
    let events = events(&dir);
    let tracked = run_stat(&events, "frames_tracked");
    assert_eq!(run_stat(&events, "udp_dropped"), 0);
    assert_eq!(run_stat(&events, "udp_sent"), tracked);
    assert_eq!(got.len() as u64, tracked, "one datagram per tracked frame");
    let v: Vec<serde_json::Value> = got
        .iter()
        .map(|d| {
            assert!(d.ends_with('\n') && d.matches('\n').count() == 1, "{d:?}");
            serde_json::from_str(d).unwrap()
        })
        .collect();
    let num = |x: &serde_json::Value| x.as_f64().unwrap_or(f64::NAN);
    let mut last_t = f64::NEG_INFINITY;
    for (i, d) in v.iter().enumerate() {
        assert_eq!(d["seq"].as_u64(), Some(i as u64));
        let t = d["t_s"].as_f64().unwrap();
        assert!(t > last_t, "session time increases: {t} after {last_t}");
        last_t = t;
        let c = num(&d["confidence"]);
        assert!(c.is_nan() || (0.0..=1.0).contains(&c));
    }
    let in_trials: Vec<Row> = v
        .iter()
        .filter(|d| !d["target_y"].is_null())
        .map(|d| {
            [
                num(&d["target_y"]),
                num(&d["cursor_y"]),
                num(&d["target_x"]),
                num(&d["cursor_x"]),
                num(&d["points"]),
            ]
        })
        .collect();
    let rows = frame_rows(&dir, &events);
    assert!(rows.len() > 500, "{} rows", rows.len());
    assert_eq!(
        in_trials.len(),
        rows.len(),
        "datagrams with a target = rows"
    );
    // serde_json's default parser may read a float one ulp off (it lacks
    // the float_roundtrip feature), so equal here is within two ulps.
    let close =
        |x: f64, y: f64| same(x, y) || (x - y).abs() <= 2.0 * f64::EPSILON * x.abs().max(y.abs());
    for (i, (a, b)) in in_trials.iter().zip(&rows).enumerate() {
        assert!(
            a.iter().zip(b).all(|(x, y)| close(*x, *y)),
            "row {i}: datagram {a:?} vs csv {b:?}"
        );
    }
    let _ = std::fs::remove_dir_all(&root);
}
