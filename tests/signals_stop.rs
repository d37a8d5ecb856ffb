//! Issue #21 item 4: SIGINT, SIGTERM and SIGHUP stop `smg demo` (headless
//! and in its terminal UI, the UI of `smg run`) as a confirmed quit does:
//! the trial's recording is finished (every frame its index lists decodes),
//! `session_stop` is written, the lock is released, the terminal is left
//! in its normal screen with the cursor shown, and the process exits with
//! 128 + the signal's number; a resume then marks the trial interrupted.

mod support;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use smg::session::recording::VideoReader;
use smg::sim::read_table;
use support::store::TempRoot;
use support::tui_tmux::{tmux_available, Tmux, BIN};

const FIRST: &str = "sub-SIM01_ses-01_place-BIC_motion-prescribed_run-01_frames.csv";

fn rows(path: &Path) -> usize {
    fs::read_to_string(path).map_or(0, |t| t.lines().count().saturating_sub(1))
}

fn signal(pid: u32, name: &str) {
    let st = Command::new("kill")
        .args(["-s", name, &pid.to_string()])
        .status()
        .unwrap();
    assert!(st.success(), "kill -s {name} {pid}");
}

/// What a stop on a signal must leave in `dir`.
fn check_stopped(dir: &Path, what: &str) {
    assert!(!dir.join(".lock").exists(), "{what}: lock left behind");
    let events = read_table(&dir.join("events.csv")).unwrap();
    let last = events.last().unwrap();
    assert_eq!(last["kind"], "session_stop", "{what}: last event {last:?}");
    // The recording is finished: every frame its index lists decodes.
    let video = dir.join(FIRST.replace("_frames.csv", "_frames.mkv"));
    let index = dir.join(FIRST.replace("_frames.csv", "_frames_video.csv"));
    let listed = rows(&index);
    assert!(listed > 10, "{what}: {listed} frames recorded");
    let mut r = VideoReader::open(&video).unwrap();
    let mut decoded = 0;
    while r.next_frame().unwrap().is_some() {
        decoded += 1;
    }
    assert_eq!(decoded, listed, "{what}: frames decodable / listed");
}

#[test]
fn a_signal_stops_the_headless_demo_as_a_quit_does() {
    for (sig, code) in [("TERM", 143), ("INT", 130), ("HUP", 129)] {
        let root = TempRoot::new(&format!("signal-{sig}"));
        let dir: PathBuf = root.path().join("sub-SIM01").join("ses-01");
        let mut child = Command::new(BIN)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args([
                "demo",
                "--headless",
                "--record",
                "--protocol",
                "protocols/quick.toml",
            ])
            .args(["--speed", "1", "--seed", "4", "--sessions"])
            .arg(root.path())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let deadline = Instant::now() + Duration::from_secs(120);
        while rows(&dir.join(FIRST)) < 30 {
            assert!(
                Instant::now() < deadline,
                "SIG{sig}: the trial never started"
            );
            assert!(child.try_wait().unwrap().is_none(), "the demo ended early");
            std::thread::sleep(Duration::from_millis(20));
        }
        signal(child.id(), sig);
        let out = child.wait_with_output().unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert_eq!(out.status.code(), Some(code), "SIG{sig}: {stdout}");
        assert!(stdout.contains(&format!("stopped on SIG{sig}")), "{stdout}");
        assert!(
            stdout.contains("continue with: smg demo --resume"),
            "{stdout}"
        );
        check_stopped(&dir, &format!("SIG{sig}"));
        if sig == "TERM" {
            // A resume marks the stopped trial interrupted, as after a quit.
            let out = Command::new(BIN)
                .current_dir(env!("CARGO_MANIFEST_DIR"))
                .args(["demo", "--headless", "--resume"])
                .arg(&dir)
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            let trials = read_table(&dir.join("trials.csv")).unwrap();
            assert_eq!(trials[0]["status"], "interrupted", "{trials:?}");
        }
    }
}

/// `smg demo`'s terminal UI in tmux, recording at real speed, once its
/// first trial has 30 rows on disk: the sessions root (removed on drop),
/// the session folder and the tmux server.
fn ui_demo_in_its_first_trial(tag: &str) -> (TempRoot, PathBuf, Tmux) {
    let root = TempRoot::new(&format!("signal-{tag}"));
    let dir: PathBuf = root.path().join("sub-SIM01").join("ses-01");
    let mut t = Tmux::new(&format!("sig{}", tag.replace('-', "")));
    t.start(
        "sig",
        &format!(
            "{BIN} demo --no-display --record --protocol protocols/quick.toml --speed 1 --seed 4 --sessions {}",
            root.path().display()
        ),
    );
    let deadline = Instant::now() + Duration::from_secs(120);
    while rows(&dir.join(FIRST)) < 30 {
        assert!(
            Instant::now() < deadline,
            "the trial never started:\n{}",
            t.screen()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    (root, dir, t)
}

/// The pid of the process the pane's shell runs.
fn pane_child(t: &Tmux) -> Option<u32> {
    let out = t.cmd(&["display-message", "-p", "-t", &t.session, "#{pane_pid}"]);
    let shell = String::from_utf8_lossy(&out.stdout).trim().to_string();
    let kids = fs::read_to_string(format!("/proc/{shell}/task/{shell}/children")).ok()?;
    kids.split_whitespace().next()?.parse().ok()
}

#[test]
fn a_signal_restores_the_terminal_of_the_session_ui() {
    if !tmux_available() {
        return support::skip(
            "a_signal_restores_the_terminal_of_the_session_ui",
            "no tmux",
        );
    }
    for (sig, code) in [("TERM", 143), ("HUP", 129)] {
        let (_root, dir, t) = ui_demo_in_its_first_trial(&format!("ui-{sig}"));
        let alt = |t: &Tmux| {
            let o = t.cmd(&[
                "display-message",
                "-p",
                "-t",
                &t.session,
                "#{alternate_on} #{cursor_flag}",
            ]);
            String::from_utf8_lossy(&o.stdout).trim().to_string()
        };
        assert_eq!(
            alt(&t),
            "1 0",
            "the UI is in the alternate screen, cursor hidden"
        );
        signal(pane_child(&t).expect("the demo's pid"), sig);
        let s = t.wait_for("SMG-EXITED");
        assert!(s.contains(&format!("SMG-EXITED {code}")), "SIG{sig}:\n{s}");
        assert_eq!(alt(&t), "0 1", "SIG{sig}: terminal not restored:\n{s}");
        check_stopped(&dir, &format!("SIG{sig} in the UI"));
    }
}

/// Whether process `pid` has ended (gone, or a zombie nobody reaped yet).
fn ended(pid: u32) -> bool {
    match fs::read_to_string(format!("/proc/{pid}/stat")) {
        Err(_) => true,
        // `pid (comm) S …`: the state follows the command's closing paren.
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state == "Z" || state == "X"),
    }
}

/// A terminal that goes away entirely (the tmux server killed, as a dropped
/// SSH connection takes its pty with it): the session stops as a quit does
/// and the process ends, instead of spinning for ever in the UI's input
/// loop, which the dead terminal keeps readable (crossterm issue 793).
#[test]
fn a_terminal_that_goes_away_stops_the_session_ui() {
    if !tmux_available() {
        return support::skip("a_terminal_that_goes_away_stops_the_session_ui", "no tmux");
    }
    let (_root, dir, t) = ui_demo_in_its_first_trial("ui-gone");
    let pid = pane_child(&t).expect("the demo's pid");
    t.cmd(&["kill-server"]);
    let deadline = Instant::now() + Duration::from_secs(180);
    while !ended(pid) {
        if Instant::now() > deadline {
            let stat = fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
            let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
            panic!(
                "smg demo (pid {pid}) still running a minute after its terminal went away: {stat}"
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    // A zombie leader may show before the last thread is gone.
    let deadline = Instant::now() + Duration::from_secs(10);
    while dir.join(".lock").exists() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
    }
    check_stopped(&dir, "terminal gone");
}

/// A terminal whose other end closes (as an SSH server's pty does when the
/// connection drops) with no hang-up signal sent: here the demo's terminal
/// is a pty the test made, not its controlling terminal, so only the failed
/// reads and writes tell. The UI's loop then ends on a failed draw, and
/// leaving a dead terminal must not panic (ratatui's own restore reports a
/// failure with `eprintln!`, which panics on it, and a panic inside the
/// panic hook aborts the process with the session's lock still held and
/// its recording unfinished: seen in CI). The session stops as a quit does.
#[test]
fn a_terminal_whose_other_end_closes_stops_the_session_ui() {
    use std::os::fd::{FromRawFd, OwnedFd};
    let root = TempRoot::new("signal-pty-closed");
    let dir: PathBuf = root.path().join("sub-SIM01").join("ses-01");
    let (mut master, mut slave) = (-1, -1);
    let size = libc::winsize {
        ws_row: 40,
        ws_col: 120,
        ws_xpixel: 0,
        ws_ypixel: 0,
    };
    // SAFETY: two out-parameters for the descriptors, no name, default
    // terminal attributes, a valid window size.
    let rc = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            std::ptr::null_mut(),
            std::ptr::null(),
            &size,
        )
    };
    assert_eq!(rc, 0, "openpty: {}", std::io::Error::last_os_error());
    for fd in [master, slave] {
        // Not inherited by the demo: a master it held open would keep its
        // terminal alive after the test closes its own.
        // SAFETY: a descriptor just opened, a flag set on it.
        assert_eq!(
            unsafe { libc::fcntl(fd, libc::F_SETFD, libc::FD_CLOEXEC) },
            0
        );
    }
    // SAFETY: both descriptors were just opened and are owned here alone.
    let (master, slave) = unsafe { (OwnedFd::from_raw_fd(master), OwnedFd::from_raw_fd(slave)) };
    let mut child = Command::new(BIN)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "demo",
            "--no-display",
            "--record",
            "--protocol",
            "protocols/quick.toml",
        ])
        .args(["--speed", "1", "--seed", "4", "--sessions"])
        .arg(root.path())
        .env("TERM", "xterm-256color")
        .stdin(Stdio::from(slave.try_clone().unwrap()))
        .stdout(Stdio::from(slave.try_clone().unwrap()))
        .stderr(Stdio::from(slave))
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    while rows(&dir.join(FIRST)) < 30 {
        assert!(Instant::now() < deadline, "the trial never started");
        assert!(
            child.try_wait().unwrap().is_none(),
            "the demo ended before its first trial"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // Nobody has read the UI's output: its writes may be blocked on a full
    // pty, as over a congested connection. Closing the master ends them.
    drop(master);
    let deadline = Instant::now() + Duration::from_secs(180);
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("smg demo still running three minutes after its terminal closed");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(
        status.signal(),
        None,
        "the demo was killed by a signal (an abort is SIGABRT): {status:?}"
    );
    check_stopped(&dir, "pty closed");
}
