//! Faults on the display link, with the real `smg display` under a private
//! Xvfb: a display killed mid-stream neither blocks nor fails the sender,
//! and a new display gets the picture back; a display the client started
//! is restarted by it; a runner that goes away leaves "waiting for the
//! session", and the next runner is served.

mod support;

use std::time::{Duration, Instant};

use smg::display::{DisplayClient, DisplayState, DisplayStatus, SpawnOptions};
use support::display::{kill_pid, DisplayProc, Shot, Xvfb, SMG};

const T: Duration = Duration::from_secs(10);
const YELLOW: [u8; 3] = [0, 230, 255];
const BLACK: [u8; 3] = [0, 0, 0];

/// Screen pixel of the 1-D cursor at `y` on a 1280x720 screen
/// (docs/display.md: margin 0.06 * 720).
fn cursor_px(y: f64) -> (f64, f64) {
    let m = 0.06 * 720.0;
    (640.0, m + y * (720.0 - 2.0 * m))
}

fn cursor_at(y: f64) -> impl Fn(&Shot) -> Result<(), String> {
    move |s| {
        let (x, py) = cursor_px(y);
        s.expect("cursor", x, py, YELLOW)
    }
}

fn state(y: f64) -> DisplayState {
    DisplayState::Task1d {
        target_y: Some(0.05),
        cursor_y: Some(y),
    }
}

fn wait_status(c: &DisplayClient, what: &str, ok: impl Fn(&DisplayStatus) -> bool) {
    let end = Instant::now() + T;
    while !ok(&c.status()) {
        assert!(Instant::now() < end, "{what}: status is {}", c.status());
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn killing_the_display_mid_stream_neither_blocks_nor_errors_and_a_new_one_restores_the_picture() {
    let Some(x) = Xvfb::start("killing_the_display_mid_stream", 1280, 720) else {
        return;
    };
    let mut first = DisplayProc::start(&x.display, "127.0.0.1:0");
    let addr = first.addr.clone();
    let client = DisplayClient::connect(addr.clone());
    client.wait_connected(T).unwrap();

    // Stream at 30 states/s; the display dies a second in.
    let mut sends: Vec<Duration> = Vec::new();
    let start = Instant::now();
    let mut killed = false;
    let mut i = 0u32;
    while start.elapsed() < Duration::from_millis(2500) {
        if !killed && start.elapsed() > Duration::from_secs(1) {
            first.kill();
            killed = true;
        }
        let y = 0.3 + 0.4 * ((i % 30) as f64 / 30.0);
        let t = Instant::now();
        client.send(state(y), Instant::now());
        sends.push(t.elapsed());
        i += 1;
        std::thread::sleep(Duration::from_millis(33));
    }
    // `send` only swaps a mailbox: it never waits on the socket or on the
    // reconnect backoff (50 ms doubling to 2 s), which it would on every send
    // after the kill if it did. Judged on the 95th percentile, so one send
    // delayed by a busy machine's scheduler does not fail the test.
    sends.sort();
    let p95 = sends[sends.len() * 95 / 100];
    let slowest = *sends.last().unwrap();
    assert!(
        p95 < Duration::from_millis(20) && slowest < Duration::from_millis(1000),
        "send blocked: p95 {p95:?}, slowest {slowest:?}"
    );
    match client.status() {
        DisplayStatus::Waiting { reason } => assert!(!reason.is_empty()),
        s => panic!("after the kill the status is {s}"),
    }
    let n = client.counters();
    assert!(
        n.dropped > 10,
        "sends after the kill are dropped and counted: {n:?}"
    );
    assert_eq!(n.submitted, i as u64);

    // The last state, sent while nobody listens, comes back on a new
    // display at the same address without being sent again.
    client.send(state(0.8), Instant::now());
    let _second = DisplayProc::start(&x.display, &addr);
    wait_status(&client, "reconnect", DisplayStatus::is_connected);
    x.wait_for("picture restored on the new display", T, cursor_at(0.8));
    assert_eq!(client.counters().connects, 2);
    // And new states flow again.
    client.send(state(0.4), Instant::now());
    x.wait_for("new states after the restart", T, cursor_at(0.4));
}

#[test]
fn a_display_the_client_started_is_restarted_when_it_dies() {
    let Some(x) = Xvfb::start("a_display_the_client_started", 1280, 720) else {
        return;
    };
    let client = DisplayClient::spawn(SpawnOptions {
        program: SMG.into(),
        x_display: Some(x.display.clone()),
        screen: None,
        linger_s: None,
    });
    client.send(state(0.6), Instant::now());
    client
        .wait_connected(T)
        .unwrap_or_else(|s| panic!("spawned display never connected: {s}"));
    x.wait_for("spawned display draws", T, cursor_at(0.6));
    let pid = client.child_pid().expect("a child display runs");
    kill_pid(pid);
    let end = Instant::now() + T;
    while client.counters().starts < 2 || !client.status().is_connected() {
        assert!(Instant::now() < end, "not restarted: {}", client.status());
        client.send(state(0.2), Instant::now());
        std::thread::sleep(Duration::from_millis(33));
    }
    assert_ne!(client.child_pid(), Some(pid));
    x.wait_for("restarted display draws", T, cursor_at(0.2));
    // Dropping the client stops its display: the screen goes back to root.
    drop(client);
    x.wait_for("display gone with its client", T, |s| {
        let (cx, cy) = cursor_px(0.2);
        s.expect("no cursor", cx, cy, BLACK)
    });
}

#[test]
fn a_display_that_cannot_start_is_reported_with_its_reason() {
    // An X display with no server behind it.
    let client = DisplayClient::spawn(SpawnOptions {
        program: SMG.into(),
        x_display: Some(":64997".into()),
        screen: None,
        linger_s: None,
    });
    for _ in 0..10 {
        client.send(state(0.5), Instant::now());
    }
    wait_status(&client, "failure", |s| {
        matches!(s, DisplayStatus::Failed { .. })
    });
    let s = client.status().to_string();
    assert!(
        s.contains("FAILED") && s.contains("no X server at DISPLAY=:64997"),
        "{s}"
    );
}

#[test]
fn when_the_runner_goes_away_the_display_waits_and_serves_the_next_one() {
    let Some(x) = Xvfb::start("when_the_runner_goes_away", 1280, 720) else {
        return;
    };
    let display = DisplayProc::start(&x.display, "127.0.0.1:0");
    let first = DisplayClient::connect(display.addr.clone());
    first.wait_connected(T).unwrap();
    first.send(state(0.7), Instant::now());
    x.wait_for("first runner's picture", T, cursor_at(0.7));
    drop(first);
    x.wait_for("waiting screen", T, |s| {
        let (cx, cy) = cursor_px(0.7);
        s.expect("cursor gone", cx, cy, BLACK)?;
        // "Waiting for the session" in grey across the middle.
        (280..370)
            .flat_map(|y| (0..1280).map(move |x| (x, y)))
            .any(|(x, y)| s.at(x as f64, y as f64) == [150, 150, 150])
            .then_some(())
            .ok_or_else(|| "no waiting text".to_string())
    });
    let second = DisplayClient::connect(display.addr.clone());
    second.wait_connected(T).unwrap();
    second.send(state(0.3), Instant::now());
    x.wait_for("second runner's picture", T, cursor_at(0.3));
}

/// Whether process `pid` still runs (a zombie waiting for its reaper is
/// gone for this purpose).
fn running(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => {
            let state = stat.rsplit(')').next().unwrap_or("").trim_start();
            !state.starts_with('Z') && !state.starts_with('X')
        }
        Err(_) => false,
    }
}

#[test]
fn a_display_started_with_parent_pid_exits_when_its_parent_is_gone() {
    let Some(x) = Xvfb::start("display_exits_with_its_parent", 1280, 720) else {
        return;
    };
    // A shell starts the display in the background as its child, says its
    // pid, and exits three seconds later without a word to it (as a runner
    // killed with SIGKILL would).
    let mut sh = std::process::Command::new("sh")
        .arg("-c")
        .arg(r#""$0" display --listen 127.0.0.1:0 --parent-pid $$ & echo "pid $!"; sleep 3"#)
        .arg(SMG)
        .env("DISPLAY", &x.display)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let out = sh.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for line in std::io::BufReader::new(out).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let mut pid = None;
    let mut listening = false;
    let end = Instant::now() + T;
    while pid.is_none() || !listening {
        let line = rx
            .recv_timeout(end.saturating_duration_since(Instant::now()))
            .expect("the shell and the display say their pid and address");
        if let Some(p) = line.strip_prefix("pid ") {
            pid = Some(p.trim().parse::<u32>().unwrap());
        }
        listening |= line.contains("listening on");
    }
    let pid = pid.unwrap();
    assert!(running(pid), "the display runs while its parent does");
    let _ = sh.wait();
    let end = Instant::now() + T;
    while running(pid) {
        assert!(
            Instant::now() < end,
            "the display (pid {pid}) outlived its parent"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn a_display_program_that_cannot_start_is_a_failure_with_its_reason() {
    let Some(x) = Xvfb::start("display_program_cannot_start", 640, 480) else {
        return;
    };
    let c = DisplayClient::spawn(SpawnOptions {
        program: "/nonexistent/smg".into(),
        x_display: Some(x.display.clone()),
        screen: None,
        linger_s: None,
    });
    let end = Instant::now() + T;
    loop {
        match c.status() {
            DisplayStatus::Failed { reason } => {
                assert!(reason.contains("cannot start /nonexistent/smg"), "{reason}");
                break;
            }
            s => assert!(Instant::now() < end, "{s}"),
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// A display that refuses what it is sent (here a peer speaking the wire
/// format, docs/display.md, as a display of another version would): the
/// client counts each refusal and keeps the newest reason for the
/// investigator's display line (`tui::runner_backend`; it used to write
/// a line to stderr, under the terminal UI), and stays connected.
#[test]
fn states_the_display_refuses_are_counted_with_the_reason() {
    use smg::display::message::{encode_reply, Reply, PROTOCOL_VERSION};
    use std::io::{BufRead, BufReader, Write};
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    let peer = std::thread::spawn(move || {
        let (mut s, _) = listener.accept().unwrap();
        s.write_all(&encode_reply(&Reply::Hello {
            v: PROTOCOL_VERSION,
            screen: [640, 480],
        }))
        .unwrap();
        // Each message's header line: refuse it (its payload, if any, is
        // not read; the client sends none for these states).
        let mut r = BufReader::new(s.try_clone().unwrap());
        for k in 0..2 {
            let mut line = String::new();
            r.read_line(&mut line).unwrap();
            s.write_all(&encode_reply(&Reply::Error {
                message: format!("refusal {k}"),
            }))
            .unwrap();
        }
        // Hold the connection open until the test is done.
        let mut rest = String::new();
        let _ = r.read_line(&mut rest);
    });
    let client = DisplayClient::connect(addr.to_string());
    client.wait_connected(T).unwrap();
    assert_eq!(client.last_rejection(), None);
    client.show(state(0.2));
    let end = Instant::now() + T;
    while client.counters().rejected < 1 {
        assert!(Instant::now() < end, "{:?}", client.counters());
        std::thread::sleep(Duration::from_millis(10));
    }
    client.show(state(0.4));
    while client.counters().rejected < 2 {
        assert!(Instant::now() < end, "{:?}", client.counters());
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(client.last_rejection().as_deref(), Some("refusal 1"));
    assert!(client.status().is_connected(), "{}", client.status());
    drop(client);
    peer.join().unwrap();
}
