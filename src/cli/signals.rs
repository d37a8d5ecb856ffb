//! SIGINT, SIGTERM and SIGHUP during `smg run` and `smg demo`: caught, so
//! that the session stops as a confirmed quit does (the runner stops after
//! its current frame, the trial's recording is finished, `session_stop` is
//! written, the lock released, the terminal restored) and the process then
//! exits with the usual `128 + signal` code. The handler only records the
//! signal (signal-hook's flag, async-signal-safe); the UI loop or the
//! headless runner sees it on its next turn.
//!
//! A SIGHUP means the terminal may be gone (an SSH connection that
//! dropped): writing to it would fail, and a failed `eprintln!` panics. So
//! the UI restores the terminal with writes whose failure is not fatal, and
//! then ([`StopSignals::leave_hung_up_terminal`]) standard output and error
//! are pointed at `/dev/null` before anything else is written (by closing
//! descriptors 1 and 2 and opening `/dev/null` twice, which takes the
//! lowest free descriptors: std has no `dup2`). A terminal that survived
//! the hang-up (a tmux pane) gets its screen back.
//!
//! A terminal that goes away entirely (the SSH connection dropped, the tmux
//! server killed) is watched for too ([`StopSignals::watch_terminal`]):
//! crossterm's event loop then spins forever inside `event::poll` (its
//! issue 793: the dead terminal stays readable, and reads return nothing),
//! so the UI thread never turns to see a signal. A watchdog thread sees the
//! hang-up on standard input, stops the runner as a quit does, waits for
//! it to close the session, and exits with 128 + SIGHUP (or the signal that
//! came).
//!
//! It is not a general signal facility: no other signal is touched, and a
//! second signal while stopping is not treated differently (SIGKILL remains
//! the way to stop at once; every row written so far is on disk anyway).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crate::session::runner::handle::Stopper;

use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};

/// The stop signals, once installed; [`StopSignals::caught`] says which
/// arrived (the last, when several did).
#[derive(Clone)]
pub struct StopSignals {
    caught: Arc<AtomicUsize>,
    hup_redirected: Arc<AtomicUsize>,
}

impl StopSignals {
    /// Installs the handlers for SIGINT, SIGTERM and SIGHUP.
    pub fn install() -> std::io::Result<StopSignals> {
        let caught = Arc::new(AtomicUsize::new(0));
        for sig in [SIGINT, SIGTERM, SIGHUP] {
            // A later signal overwrites an earlier one; all three stop alike.
            signal_hook::flag::register_usize(sig, caught.clone(), sig as usize)?;
        }
        Ok(StopSignals {
            caught,
            hup_redirected: Arc::new(AtomicUsize::new(0)),
        })
    }

    /// The signal that arrived, if one did.
    pub fn caught(&self) -> Option<i32> {
        let sig = self.caught.load(Ordering::SeqCst) as i32;
        (sig != 0).then_some(sig)
    }

    /// After a SIGHUP, points standard output and error at `/dev/null`
    /// (once): call it when the terminal has been restored (a terminal that
    /// survived the hang-up, as a tmux pane does, gets its screen back; a
    /// dead one refused the restore's writes, which are not fatal), before
    /// anything else is printed. Nothing happens for other signals.
    pub fn leave_hung_up_terminal(&self) {
        if self.caught() == Some(SIGHUP) && self.hup_redirected.swap(1, Ordering::SeqCst) == 0 {
            away_from_the_terminal();
        }
    }

    /// Watches standard input for the terminal's hang-up on a thread of its
    /// own; when it comes, stops the session through `stopper`, waits for
    /// the runner to close it (up to five minutes: a recording is finished
    /// first), and ends the process with 128 + the signal that came
    /// (SIGHUP when none did). A live terminal is never touched: nothing is
    /// read from it.
    pub fn watch_terminal(&self, stopper: Stopper) {
        let caught = self.caught.clone();
        let spawned = std::thread::Builder::new()
            .name("smg-tty-watch".into())
            .spawn(move || loop {
                std::thread::sleep(Duration::from_millis(200));
                if !stdin_hung_up() {
                    continue;
                }
                stopper.stop();
                stopper.wait(Duration::from_secs(300));
                let sig = match caught.load(Ordering::SeqCst) as i32 {
                    0 => SIGHUP,
                    s => s,
                };
                std::process::exit(128 + sig);
            });
        // Without the watchdog the session still stops on a signal while
        // the terminal lives, but not when the terminal goes away: say so,
        // before the UI takes the screen.
        if let Err(e) = spawned {
            use std::io::Write;
            let _ = writeln!(
                std::io::stderr(),
                "smg: the terminal is not watched for a hang-up ({e}): if the connection drops, \
                 the session stops only when the runner's process is signalled"
            );
        }
    }

    /// The exit code after stopping on `sig`: 128 + its number.
    pub fn exit_code(sig: i32) -> std::process::ExitCode {
        std::process::ExitCode::from((128 + sig).clamp(0, 255) as u8)
    }

    /// The signal's name, for the closing line.
    pub fn name(sig: i32) -> &'static str {
        match sig {
            SIGINT => "SIGINT",
            SIGTERM => "SIGTERM",
            SIGHUP => "SIGHUP",
            _ => "a signal",
        }
    }
}

/// Points descriptors 1 and 2 at `/dev/null` where they are a terminal:
/// the terminal hung up (a pipe or a file still takes what is written).
/// Whether standard input is a terminal that has hung up (its other end
/// closed): `poll` reports it without anything being read.
fn stdin_hung_up() -> bool {
    let mut p = libc::pollfd {
        fd: 0,
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one valid pollfd for the call's duration, no timeout.
    let n = unsafe { libc::poll(&mut p, 1, 0) };
    n > 0 && p.revents & (libc::POLLHUP | libc::POLLERR | libc::POLLNVAL) != 0
}

fn away_from_the_terminal() {
    use std::io::IsTerminal;
    use std::os::fd::{FromRawFd, IntoRawFd, OwnedFd};
    let ttys = [
        std::io::stdout().is_terminal(),
        std::io::stderr().is_terminal(),
    ];
    for (fd, tty) in [1, 2].into_iter().zip(ttys) {
        if !tty {
            continue;
        }
        // SAFETY: descriptors 1 and 2 are the process's standard output and
        // error, owned by no Rust object; closing them is what is meant.
        drop(unsafe { OwnedFd::from_raw_fd(fd) });
        // The lowest free descriptor: `fd` again, unless another thread
        // opened a file in between (then the output simply goes nowhere).
        if let Ok(f) = std::fs::OpenOptions::new().write(true).open("/dev/null") {
            let _ = f.into_raw_fd();
        }
    }
}
