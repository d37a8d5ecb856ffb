//! The session runner: the loop that owns an [`Engine`], a [`Store`], a frame
//! source and the live tracker, and connects them (DESIGN.md, "Processes
//! and threads"). Frames are tracked ([`live`]) and sent to the engine as
//! samples; the engine's effects are applied to the store ([`apply`]) as
//! they come, so every row is on disk before the next frame is read; the
//! manifest's current step follows the engine; investigator decisions come
//! from an [`Investigator`] (the simulated one of `smg demo`, or a terminal
//! UI through a [`RunnerHandle`]).
//!
//! Time is a [`ClockMode`]: simulated (session time is the synthetic
//! source's frame time, `i / fps`; the loop runs as fast as the CPU allows,
//! or throttled by a speed factor) or real (session time is the monotonic
//! clock, the source is read on its own thread into a bounded queue, and
//! frames that find it full are dropped and counted). Source faults become
//! [`Input::SourceLost`] and events; bad frames are counted and logged.
//!
//! Not here: drawing anything (the terminal UI and the participant's display
//! read [`Snapshot`]s), what an investigator decides, or the protocol's
//! rules (the engine's).

pub mod apply;
pub mod handle;
pub mod live;
pub mod reopen;

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use chrono::Utc;
use opencv::prelude::*;

pub use apply::{trial_key, ApplyError, StoreSink, SIMULATED_MARK};
pub use handle::{ChannelInvestigator, Command, RunnerHandle};
pub use live::LiveTracker;

use crate::frames::{FaultKind, Frame, FrameSource, SourceEvent};
use crate::protocol::PlanKind;
use crate::session::engine::{
    Action, Effect, Engine, Input, Refused, SessionOutcome, TrackedPoint, View,
};
use crate::session::records::{EventKind, Stamp};
use crate::session::store::Store;
use crate::tracking::params::TrackingParams;

/// Where session time comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ClockMode {
    /// Session time is the source's frame time (`i / fps` for the synthetic
    /// source) plus the time the runner started at. `speed: None` runs as
    /// fast as the CPU allows; `Some(x)` paces frames at `x` times real
    /// time (`Some(1.0)`: real time).
    Simulated { speed: Option<f64> },
    /// Session time is the monotonic clock since the runner started (plus
    /// its start time); the source is read on a thread of its own.
    Real,
}

/// Settings of a runner.
#[derive(Debug, Clone)]
pub struct RunnerOptions {
    pub clock: ClockMode,
    pub tracking: TrackingParams,
    /// Survey answers and investigator decisions are simulated (`smg demo`):
    /// survey rows get `simulated = true`, decisions and notes a
    /// [`SIMULATED_MARK`].
    pub simulated: bool,
    /// Keep a copy of the newest frame in the [`Status`] (a UI preview).
    pub preview: bool,
    /// Real clock: frames the source may get ahead of the tracker before
    /// new ones are dropped.
    pub queue_frames: usize,
}

impl Default for RunnerOptions {
    fn default() -> Self {
        RunnerOptions {
            clock: ClockMode::Simulated { speed: None },
            tracking: TrackingParams::default(),
            simulated: false,
            preview: false,
            queue_frames: 4,
        }
    }
}

/// Where the frame source stands.
#[derive(Debug, Clone, PartialEq)]
pub enum SourceState {
    /// No frame yet.
    Starting,
    Running,
    /// Disconnected, ended, or unusable; the reason as the source gave it.
    Lost(String),
}

/// The newest frame, for a preview, with the tracked points on it.
#[derive(Debug, Clone, PartialEq)]
pub struct Preview {
    pub width: usize,
    pub height: usize,
    /// 8-bit grayscale, row-major.
    pub pixels: Vec<u8>,
    pub points: Vec<TrackedPoint>,
    pub t_s: f64,
}

/// The runner's own state, as a UI shows it beside `engine.view()`.
#[derive(Debug, Clone, PartialEq)]
pub struct Status {
    /// Session time, s.
    pub t_s: f64,
    /// Frames tracked.
    pub frames: u64,
    /// Frames the source delivered that the tracker had no time for.
    pub frames_dropped: u64,
    /// Frames the source could not deliver (skipped).
    pub bad_frames: u64,
    /// Points still tracked, of those selected.
    pub points_tracked: usize,
    pub points_selected: usize,
    /// Tracking quality of the newest frame (points in use, lost and
    /// re-found, confidence, warning); `None` while nothing is tracked.
    pub quality: Option<crate::tracking::quality::TrackQuality>,
    /// A calibrated mapping is in use (the cursor moves).
    pub mapping: bool,
    pub source: SourceState,
    /// What the source is (`synthetic:seed=…`).
    pub source_name: String,
    /// The newest refused action, with a count of refusals so far.
    pub last_refused: Option<Refused>,
    pub refusals: u64,
    pub preview: Option<Arc<Preview>>,
    pub session_dir: PathBuf,
}

/// What a UI reads: the engine's view and the runner's status, together.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    pub view: View,
    pub status: Status,
    /// Set once the runner's loop has ended: how, or the error's message.
    pub finished: Option<Result<RunOutcome, String>>,
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunOutcome {
    /// The session ended (completed or aborted); the manifest says so.
    Finished(SessionOutcome),
    /// Stopped on request before the session ended; it stays `in_progress`
    /// and can be resumed from its folder.
    Stopped,
}

/// What an investigator does next.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    Act(Action),
    /// Nothing now: let the next frame come.
    Wait,
    /// Stop the runner (the session stays resumable).
    Stop,
}

/// The investigator's side of the loop: asked before every frame.
pub trait Investigator: Send {
    fn decide(&mut self, view: &View, status: &Status) -> Decision;
    /// The engine refused the last action.
    fn refused(&mut self, _refused: &Refused) {}
}

/// Why the runner stopped with an error. Rows written before it stay on
/// disk; the session can be resumed from its folder.
#[derive(Debug, thiserror::Error)]
pub enum RunnerError {
    #[error("session data: {0}")]
    Apply(#[from] ApplyError),
    #[error("tracking frame {frame} at {t_s:.3} s: {source}")]
    Tracking {
        frame: u64,
        t_s: f64,
        source: opencv::Error,
    },
    #[error(
        "the frame source is lost ({reason}) at step {step}; the session is left in progress \
         and can be resumed from {}",
        dir.display()
    )]
    SourceLost {
        reason: String,
        step: String,
        dir: PathBuf,
    },
    #[error("the investigator is stuck at step {step}: {count} actions refused in a row, the last: {last}")]
    Stuck {
        step: String,
        count: u32,
        last: Refused,
    },
}

/// Frames from the source: read in the loop (simulated clock, so the
/// session is deterministic) or on a thread of their own (real clock).
enum Feed {
    Inline(Box<dyn FrameSource>),
    Threaded {
        rx: Receiver<SourceEvent>,
        dropped: Arc<AtomicU64>,
        stop: Arc<AtomicBool>,
        thread: Option<JoinHandle<()>>,
    },
}

enum Next {
    Event(SourceEvent),
    /// Real clock: no frame within the wait.
    Timeout,
}

impl Feed {
    fn threaded(mut source: Box<dyn FrameSource>, capacity: usize) -> Feed {
        let (tx, rx) = sync_channel(capacity.max(1));
        let dropped = Arc::new(AtomicU64::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let (d, s) = (dropped.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("smg-source".into())
            .spawn(move || {
                while !s.load(Ordering::Relaxed) {
                    let ev = source.next_event();
                    let last = !matches!(
                        ev,
                        SourceEvent::Frame(_)
                            | SourceEvent::Fault(crate::frames::Fault {
                                kind: FaultKind::BadFrame,
                                ..
                            })
                    );
                    if last {
                        let _ = tx.send(ev);
                        return;
                    }
                    match tx.try_send(ev) {
                        Ok(()) => {}
                        Err(TrySendError::Full(_)) => {
                            d.fetch_add(1, Ordering::Relaxed);
                        }
                        Err(TrySendError::Disconnected(_)) => return,
                    }
                }
            })
            .expect("spawn the source thread");
        Feed::Threaded {
            rx,
            dropped,
            stop,
            thread: Some(thread),
        }
    }

    fn next(&mut self) -> Next {
        match self {
            Feed::Inline(s) => Next::Event(s.next_event()),
            Feed::Threaded { rx, .. } => match rx.recv_timeout(Duration::from_millis(50)) {
                Ok(ev) => Next::Event(ev),
                Err(RecvTimeoutError::Timeout) => Next::Timeout,
                Err(RecvTimeoutError::Disconnected) => Next::Event(SourceEvent::End),
            },
        }
    }

    fn dropped(&self) -> u64 {
        match self {
            Feed::Inline(_) => 0,
            Feed::Threaded { dropped, .. } => dropped.load(Ordering::Relaxed),
        }
    }
}

impl Drop for Feed {
    fn drop(&mut self) {
        if let Feed::Threaded {
            stop, thread, rx, ..
        } = self
        {
            stop.store(true, Ordering::Relaxed);
            // Unblock a send waiting on a full queue.
            while rx.try_recv().is_ok() {}
            if let Some(t) = thread.take() {
                let _ = t.join();
            }
        }
    }
}

/// Called with the engine's view after every input (each frame and each
/// action): how the simulated participant sees the display.
pub type ViewHook = Box<dyn FnMut(&View) + Send>;

/// One session's loop. See the module documentation.
pub struct Runner {
    engine: Engine,
    sink: StoreSink,
    feed: Feed,
    live: LiveTracker,
    options: RunnerOptions,
    view: View,
    status: Status,
    hook: Option<ViewHook>,
    /// Session time when the runner started, s.
    t_start: f64,
    wall_start: Instant,
    /// The current step is a calibration: samples carry point positions.
    calibrating: bool,
    source_lost: bool,
}

impl Runner {
    /// A runner for `engine` (new, or from [`Engine::resume_at`]) writing to
    /// `store`, reading `source`. The engine's first effects (entering its
    /// step) are applied at once.
    pub fn new(
        mut engine: Engine,
        store: Store,
        source: Box<dyn FrameSource>,
        options: RunnerOptions,
    ) -> Result<Runner, RunnerError> {
        let source_name = source.describe();
        let feed = match options.clock {
            ClockMode::Simulated { .. } => Feed::Inline(source),
            ClockMode::Real => Feed::threaded(source, options.queue_frames),
        };
        let first = engine.take_effects();
        let view = engine.view();
        let t_start = view.t_s;
        let status = Status {
            t_s: t_start,
            frames: 0,
            frames_dropped: 0,
            bad_frames: 0,
            points_tracked: 0,
            points_selected: 0,
            quality: None,
            mapping: false,
            source: SourceState::Starting,
            source_name,
            last_refused: None,
            refusals: 0,
            preview: None,
            session_dir: store.dir().to_path_buf(),
        };
        let mut r = Runner {
            engine,
            sink: StoreSink::new(store, options.simulated),
            feed,
            live: LiveTracker::new(options.tracking.clone()),
            options,
            view,
            status,
            hook: None,
            t_start,
            wall_start: Instant::now(),
            calibrating: false,
            source_lost: false,
        };
        r.apply(first)?;
        Ok(r)
    }

    /// Calls `hook` with the view after every input, and now.
    pub fn set_view_hook(&mut self, mut hook: ViewHook) {
        hook(&self.view);
        self.hook = Some(hook);
    }

    pub fn view(&self) -> &View {
        &self.view
    }

    pub fn status(&self) -> &Status {
        &self.status
    }

    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            view: self.view.clone(),
            status: self.status.clone(),
            finished: None,
        }
    }

    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    pub fn store(&self) -> &Store {
        self.sink.store()
    }

    /// Logs an event of the caller's (e.g. the demo's description of its
    /// simulated participant) at the current session time.
    pub fn log_event(&mut self, kind: EventKind, detail: &str) -> Result<(), RunnerError> {
        let step = self.view.prompt.step_id.clone();
        let at = self.stamp(self.view.t_s);
        Ok(self.sink.event(at, kind, &step, detail)?)
    }

    fn stamp(&self, t_s: f64) -> Stamp {
        Stamp {
            t_s,
            wall: Utc::now(),
        }
    }

    /// Feeds one investigator action. `Ok(Err(refused))`: not allowed now,
    /// nothing changed.
    pub fn act(&mut self, action: Action) -> Result<Result<(), Refused>, RunnerError> {
        match self.engine.handle(Input::Action(action)) {
            Ok(effects) => {
                self.apply(effects)?;
                Ok(Ok(()))
            }
            Err(r) => {
                self.status.refusals += 1;
                self.status.last_refused = Some(r.clone());
                Ok(Err(r))
            }
        }
    }

    fn input(&mut self, input: Input) -> Result<(), RunnerError> {
        let effects = self.engine.handle(input).expect("only actions are refused");
        self.apply(effects)
    }

    fn apply(&mut self, effects: Vec<Effect>) -> Result<(), RunnerError> {
        let wall = Utc::now();
        let dropped = self.status.frames_dropped;
        for e in &effects {
            match e {
                Effect::EnterStep { index, .. } => {
                    self.calibrating = matches!(
                        self.engine.plan().get(*index).map(|s| &s.kind),
                        Some(PlanKind::Calibrate { .. } | PlanKind::Calibrate2d { .. })
                    );
                    if self.calibrating {
                        self.live.reselect();
                    }
                }
                Effect::UseMapping(m) => self.live.set_mapping(m.clone()),
                _ => {}
            }
            self.sink.apply(e, wall, dropped)?;
        }
        self.view = self.engine.view();
        self.status.t_s = self.view.t_s;
        self.status.mapping = self.live.has_mapping();
        if let Some(h) = &mut self.hook {
            h(&self.view);
        }
        Ok(())
    }

    /// Lets one frame come (or, with the real clock and no frame, the clock
    /// tick): tracks it and gives the engine the sample.
    pub fn advance(&mut self) -> Result<(), RunnerError> {
        if self.source_lost {
            return match self.options.clock {
                ClockMode::Simulated { .. } => Err(RunnerError::SourceLost {
                    reason: match &self.status.source {
                        SourceState::Lost(r) => r.clone(),
                        _ => "unknown".into(),
                    },
                    step: self.view.prompt.step_id.clone(),
                    dir: self.status.session_dir.clone(),
                }),
                ClockMode::Real => {
                    std::thread::sleep(Duration::from_millis(50));
                    let t_s = self.real_now();
                    self.input(Input::Tick { t_s })
                }
            };
        }
        let next = self.feed.next();
        self.status.frames_dropped = self.feed.dropped();
        match next {
            Next::Timeout => {
                let t_s = self.real_now();
                self.input(Input::Tick { t_s })
            }
            Next::Event(SourceEvent::Frame(f)) => self.frame(f),
            Next::Event(SourceEvent::Fault(f)) if f.kind == FaultKind::BadFrame => {
                self.status.bad_frames += 1;
                let n = self.status.bad_frames;
                if n == 1 || n % 100 == 0 {
                    let step = self.view.prompt.step_id.clone();
                    let at = self.stamp(self.view.t_s);
                    self.sink.event(
                        at,
                        EventKind::Fault,
                        &step,
                        format!("bad frame ({n} so far): {}", f.message),
                    )?;
                }
                Ok(())
            }
            Next::Event(ev) => {
                let reason = match ev {
                    SourceEvent::End => "the source ended".to_string(),
                    SourceEvent::Fault(f) => f.message,
                    SourceEvent::Frame(_) => unreachable!(),
                };
                self.source_lost = true;
                self.status.source = SourceState::Lost(reason.clone());
                self.live.lose();
                self.status.points_tracked = 0;
                self.status.points_selected = 0;
                self.status.quality = None;
                self.input(Input::SourceLost { reason })
            }
        }
    }

    fn real_now(&self) -> f64 {
        self.t_start + self.wall_start.elapsed().as_secs_f64()
    }

    fn frame(&mut self, f: Frame) -> Result<(), RunnerError> {
        let t_s = match self.options.clock {
            ClockMode::Simulated { speed } => {
                let t = self.t_start + f.t_s;
                if let Some(x) = speed.filter(|x| *x > 0.0) {
                    let due = self.wall_start + Duration::from_secs_f64(f.t_s / x);
                    let now = Instant::now();
                    if due > now {
                        std::thread::sleep(due - now);
                    }
                }
                t
            }
            ClockMode::Real => self.real_now(),
        };
        let tracked = self
            .live
            .frame(&f.image, t_s, self.calibrating)
            .map_err(|source| RunnerError::Tracking {
                frame: f.index,
                t_s,
                source,
            })?;
        if let Some(msg) = &tracked.select_failed {
            let step = self.view.prompt.step_id.clone();
            let at = self.stamp(t_s);
            self.sink.event(
                at,
                EventKind::Fault,
                &step,
                format!("point selection failed on frame {}: {msg}", f.index),
            )?;
        }
        self.status.frames += 1;
        self.status.source = SourceState::Running;
        (self.status.points_tracked, self.status.points_selected) = self.live.point_counts();
        self.status.quality = self.live.quality();
        if self.options.preview {
            self.status.preview = Some(Arc::new(Preview {
                width: f.image.cols().max(0) as usize,
                height: f.image.rows().max(0) as usize,
                pixels: f.image.data_bytes().map(<[u8]>::to_vec).unwrap_or_default(),
                points: self.live.points(),
                t_s,
            }));
        }
        self.input(Input::Sample(tracked.sample))
    }

    /// Runs until the session ends, the investigator stops, or an error.
    pub fn run(&mut self, investigator: &mut dyn Investigator) -> Result<RunOutcome, RunnerError> {
        self.run_with(investigator, &mut |_| {})
    }

    /// As [`Runner::run`], calling `each` after every action and frame (a
    /// handle publishes snapshots from there).
    pub fn run_with(
        &mut self,
        investigator: &mut dyn Investigator,
        each: &mut dyn FnMut(&Runner),
    ) -> Result<RunOutcome, RunnerError> {
        const MAX_REFUSED_IN_A_ROW: u32 = 200;
        let mut refused_in_a_row = 0u32;
        loop {
            if let Some(o) = self.view.outcome {
                return Ok(RunOutcome::Finished(o));
            }
            match investigator.decide(&self.view, &self.status) {
                Decision::Act(a) => match self.act(a)? {
                    Ok(()) => refused_in_a_row = 0,
                    Err(r) => {
                        investigator.refused(&r);
                        refused_in_a_row += 1;
                        if refused_in_a_row >= MAX_REFUSED_IN_A_ROW {
                            return Err(RunnerError::Stuck {
                                step: r.step.clone(),
                                count: refused_in_a_row,
                                last: r,
                            });
                        }
                    }
                },
                Decision::Wait => self.advance()?,
                Decision::Stop => return Ok(RunOutcome::Stopped),
            }
            each(self);
        }
    }
}
