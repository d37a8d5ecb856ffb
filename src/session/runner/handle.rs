//! A runner on a thread of its own, for a terminal UI: actions go in through
//! [`RunnerHandle::send`], the newest [`Snapshot`] (the engine's view plus
//! the runner's status: points tracked, source state, frames dropped, the
//! newest frame) comes out of [`RunnerHandle::snapshot`]. The UI never
//! blocks the runner: snapshots are replaced, newest wins, and reading one
//! is a clone under a short lock.
//!
//! ```no_run
//! # use smg::session::runner::{Runner, RunnerHandle};
//! # use smg::session::engine::Action;
//! # fn demo(runner: Runner) {
//! let handle = RunnerHandle::spawn(runner);
//! handle.send(Action::Confirm);
//! let snap = handle.snapshot();
//! println!("{}: {}", snap.view.prompt.step_id, snap.status.points_tracked);
//! handle.stop();
//! let outcome = handle.join();
//! # }
//! ```

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver, Sender, TryRecvError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::{Decision, Investigator, RunOutcome, Runner, RunnerError, Snapshot, Status};
use crate::session::engine::{Action, Refused, View};

/// What a UI sends to the runner's thread.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    Act(Action),
    /// End the loop; the session stays resumable.
    Stop,
}

/// An investigator at a UI: decisions arrive on a channel.
pub struct ChannelInvestigator {
    rx: Receiver<Command>,
    /// Asked when no command is waiting (e.g. the simulated investigator of
    /// a demo shown in the UI); `None`: wait for the UI.
    fallback: Option<Box<dyn Investigator>>,
}

impl ChannelInvestigator {
    pub fn new(rx: Receiver<Command>, fallback: Option<Box<dyn Investigator>>) -> Self {
        ChannelInvestigator { rx, fallback }
    }
}

impl Investigator for ChannelInvestigator {
    fn decide(&mut self, view: &View, status: &Status) -> Decision {
        match self.rx.try_recv() {
            Ok(Command::Act(a)) => Decision::Act(a),
            Ok(Command::Stop) | Err(TryRecvError::Disconnected) => Decision::Stop,
            Err(TryRecvError::Empty) => match &mut self.fallback {
                Some(f) => f.decide(view, status),
                None => Decision::Wait,
            },
        }
    }

    fn refused(&mut self, r: &Refused) {
        if let Some(f) = &mut self.fallback {
            f.refused(r);
        }
    }
}

/// A runner running on its own thread. Dropping the handle stops the runner
/// and waits for it.
pub struct RunnerHandle {
    tx: Sender<Command>,
    shared: Arc<Mutex<Snapshot>>,
    /// Set once the runner has ended and been dropped (its store closed,
    /// its lock released).
    done: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<RunOutcome, RunnerError>>>,
}

/// How often a snapshot is published at most while frames stream.
const PUBLISH_EVERY: Duration = Duration::from_millis(30);

impl RunnerHandle {
    /// Runs `runner` on a thread; every decision comes from [`send`](Self::send).
    pub fn spawn(runner: Runner) -> RunnerHandle {
        RunnerHandle::spawn_with(runner, None)
    }

    /// As [`spawn`](Self::spawn), with `fallback` deciding whenever the UI
    /// has sent nothing (a simulated investigator the UI can overrule).
    pub fn spawn_with(mut runner: Runner, fallback: Option<Box<dyn Investigator>>) -> RunnerHandle {
        let (tx, rx) = channel();
        let shared = Arc::new(Mutex::new(runner.snapshot()));
        let out = shared.clone();
        let done = Arc::new(AtomicBool::new(false));
        let ended = done.clone();
        let thread = std::thread::Builder::new()
            .name("smg-runner".into())
            .spawn(move || {
                let mut inv = ChannelInvestigator::new(rx, fallback);
                let mut last = Instant::now();
                let mut last_step = runner.view().prompt.clone();
                let result = runner.run_with(&mut inv, &mut |r| {
                    let now = Instant::now();
                    let changed = r.view().prompt != last_step;
                    if changed || now - last >= PUBLISH_EVERY {
                        last = now;
                        last_step = r.view().prompt.clone();
                        let snap = r.snapshot();
                        *out.lock().unwrap_or_else(|e| e.into_inner()) = snap;
                    }
                });
                let mut snap = runner.snapshot();
                snap.finished = Some(match &result {
                    Ok(o) => Ok(*o),
                    Err(e) => Err(crate::session::error_line::one_line(e)),
                });
                *out.lock().unwrap_or_else(|e| e.into_inner()) = snap;
                // The store is closed and the lock released with the runner.
                drop(runner);
                ended.store(true, Ordering::SeqCst);
                result
            })
            .expect("spawn the runner thread");
        RunnerHandle {
            tx,
            shared,
            done,
            thread: Some(thread),
        }
    }

    /// A way to stop the runner from another thread (a watchdog), and to
    /// wait for it to have ended.
    pub fn stopper(&self) -> Stopper {
        Stopper {
            tx: self.tx.clone(),
            done: self.done.clone(),
        }
    }

    /// Sends an investigator action; `false` once the runner has ended.
    /// A refused action shows in the next snapshot's `status.last_refused`.
    pub fn send(&self, action: Action) -> bool {
        self.tx.send(Command::Act(action)).is_ok()
    }

    /// Asks the runner to stop after the current frame.
    pub fn stop(&self) {
        let _ = self.tx.send(Command::Stop);
    }

    /// The newest snapshot.
    pub fn snapshot(&self) -> Snapshot {
        self.shared
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// The runner's loop has ended (see `snapshot().finished`).
    pub fn is_finished(&self) -> bool {
        self.thread.as_ref().is_none_or(|t| t.is_finished())
    }

    /// Waits for the runner's loop to end.
    pub fn join(mut self) -> Result<RunOutcome, RunnerError> {
        let t = self.thread.take().expect("joined once");
        t.join().unwrap_or_else(|p| std::panic::resume_unwind(p))
    }
}

/// Stops a [`RunnerHandle`]'s runner from another thread.
#[derive(Clone)]
pub struct Stopper {
    tx: Sender<Command>,
    done: Arc<AtomicBool>,
}

impl Stopper {
    /// Asks the runner to stop after the current frame (as
    /// [`RunnerHandle::stop`]).
    pub fn stop(&self) {
        let _ = self.tx.send(Command::Stop);
    }

    /// Waits up to `timeout` for the runner to have ended and been dropped
    /// (store closed, lock released); whether it has.
    pub fn wait(&self, timeout: Duration) -> bool {
        let until = Instant::now() + timeout;
        while !self.done.load(Ordering::SeqCst) {
            if Instant::now() >= until {
                return false;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        true
    }
}

impl Drop for RunnerHandle {
    fn drop(&mut self) {
        if let Some(t) = self.thread.take() {
            let _ = self.tx.send(Command::Stop);
            let _ = t.join();
        }
    }
}
