//! The session runner: the loop that owns an [`Engine`], a [`Store`], a frame
//! source and the live tracker, and connects them (docs/architecture.md, "The flow of
//! a frame"). Frames are tracked ([`live`]) and sent to the engine as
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
//! What the runner hands out goes to its [`RunnerSink`]s (the participant's
//! display, the output streams): every view with its frame, trial begin and
//! end, one sample per tracked frame, every `events.csv` row ([`sink`]).
//!
//! Not here: drawing or sending anything (the terminal UI reads
//! [`Snapshot`]s; the sinks do their own IO), what an investigator decides,
//! or the protocol's rules (the engine's).

pub mod apply;
pub mod handle;
pub mod reopen;
pub mod sink;
pub mod start;

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use chrono::Utc;
use opencv::prelude::*;

pub use crate::session::live::{self, LiveTracker};
pub use apply::{trial_key, ApplyError, StoreSink, SIMULATED_MARK};
pub use handle::{ChannelInvestigator, Command, RunnerHandle};
pub use sink::{FrameImage, LatencyFigures, RunnerSink, SinkFrame, SinkStats, TrackedSample};

use crate::frames::{FaultKind, Frame, FrameSource, SourceEvent};
use crate::session::engine::{
    Action, CalibrationAttempt, Effect, Engine, Input, Refused, SessionOutcome, TrackedPoint, View,
};
use crate::session::folder::SessionFolder;
use crate::session::recording::{
    extra_reference_name, recording_names, AnchoredStart, CalibrationRef, RecordError, StartPoint,
    TrackerStart, TrialRecorder, RECORDING_STOPPED, TRACKER_FORMAT,
};
use crate::session::records::{EventKind, EventRow, Stamp};
use crate::session::store::Store;
use crate::session::trial_log::TrialLog;
use crate::tracking::mapping::MappingParams;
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
    /// The terminal UI's redraw counter (the UI adds one per frame it
    /// draws), reported in the `frame_stats` events; `None` without a UI.
    pub redraws: Option<Arc<AtomicU64>>,
    /// Record every trial's frames losslessly beside its per-frame file
    /// (`crate::session::recording`), for `smg replay`.
    pub record: bool,
}

impl Default for RunnerOptions {
    fn default() -> Self {
        RunnerOptions {
            clock: ClockMode::Simulated { speed: None },
            tracking: TrackingParams::default(),
            simulated: false,
            preview: false,
            queue_frames: 4,
            redraws: None,
            record: false,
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
    /// Frames the source delivered (tracked, dropped, or still queued).
    pub frames_received: u64,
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
    /// Times the lost source was opened again, and attempts made (failed
    /// or not) since the session's runner started.
    pub reconnects: u64,
    pub reconnect_attempts: u64,
    /// The placement's suitability readout over the current points
    /// (issue 20), once enough frames are in.
    pub suitability: Option<crate::tracking::suitability::Readout>,
}

/// What a UI reads: the engine's view and the runner's status, together.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    pub view: View,
    pub status: Status,
    /// The session's trials as applied so far (those the folder held when
    /// the runner started included), the running one frame by frame.
    pub trials: TrialLog,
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
    /// At an attach step: the probe was moved to a new spot (issue 20:
    /// the placement read poor). Points are selected again on the next
    /// frame, so the suitability readout starts over on the new image;
    /// the readout that led to it is logged as a `suitability` event
    /// (`reposition N: …`) and the probe hook, if any, is told. Ignored at
    /// any other step.
    Reposition,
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
    #[error(
        "the disk is full ({cause}) at step {step}: {}; the session is left in progress: free \
         space, then continue with smg run --resume {}",
        if *marked {
            "the running trial is marked interrupted, its rows so far kept"
        } else {
            "marking the running trial failed too (it is found on resume)"
        },
        dir.display()
    )]
    DiskFull {
        cause: String,
        step: String,
        marked: bool,
        dir: PathBuf,
    },
    #[error("the investigator is stuck at step {step}: {count} actions refused in a row, the last: {last}")]
    Stuck {
        step: String,
        count: u32,
        last: Refused,
    },
}

/// Opens the session's source again after it was lost (e.g. by its URI,
/// through `crate::frames::open_working`); the error's text if it cannot.
pub type Reopen = Box<dyn FnMut() -> Result<Box<dyn FrameSource>, String> + Send>;

/// Waits between reconnection attempts: `first`, then doubling, at most
/// `max`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backoff {
    pub first: Duration,
    pub max: Duration,
}

impl Default for Backoff {
    /// 0.5 s, 1 s, 2 s, 4 s, then every 5 s.
    fn default() -> Self {
        Backoff {
            first: Duration::from_millis(500),
            max: Duration::from_secs(5),
        }
    }
}

impl Backoff {
    /// The wait before attempt `n` (from 1).
    pub fn delay(&self, n: u32) -> Duration {
        let f = 2f64.powi(n.saturating_sub(1).min(30) as i32);
        self.first.mul_f64(f).min(self.max)
    }
}

/// How a lost source is got back (real clock only): see
/// [`Runner::with_reconnect`].
pub struct Reconnect {
    pub reopen: Reopen,
    pub backoff: Backoff,
}

/// What the source thread sends the runner.
enum FeedMsg {
    Event(SourceEvent),
    /// Reconnection attempt `attempt` failed; the next one is `next` later.
    AttemptFailed {
        attempt: u32,
        error: String,
        next: Duration,
    },
    /// Attempt `attempt` opened the source again; frames follow.
    Reconnected {
        attempt: u32,
        describe: String,
    },
}

/// Frames from the source: read in the loop (simulated clock, so the
/// session is deterministic) or on a thread of their own (real clock).
enum Feed {
    Inline(Box<dyn FrameSource>),
    Threaded {
        rx: Receiver<FeedMsg>,
        received: Arc<AtomicU64>,
        dropped: Arc<AtomicU64>,
        stop: Arc<AtomicBool>,
        thread: Option<JoinHandle<()>>,
        reconnects: bool,
    },
}

enum Next {
    Msg(FeedMsg),
    /// Real clock: no frame within the wait.
    Timeout,
}

/// Sleeps `d` in short steps; false if asked to stop meanwhile.
fn sleep_unless(stop: &AtomicBool, d: Duration) -> bool {
    let until = Instant::now() + d;
    loop {
        if stop.load(Ordering::Relaxed) {
            return false;
        }
        let now = Instant::now();
        if now >= until {
            return true;
        }
        std::thread::sleep((until - now).min(Duration::from_millis(50)));
    }
}

impl Feed {
    fn threaded(
        mut source: Box<dyn FrameSource>,
        capacity: usize,
        mut reconnect: Option<Reconnect>,
    ) -> Feed {
        let (tx, rx) = sync_channel(capacity.max(1));
        let dropped = Arc::new(AtomicU64::new(0));
        let received = Arc::new(AtomicU64::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let (d, s, got) = (dropped.clone(), stop.clone(), received.clone());
        let reconnects = reconnect.is_some();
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
                        // A source that cannot work as configured is not
                        // retried: reopening it would fail the same way.
                        let retry = !matches!(
                            &ev,
                            SourceEvent::Fault(f) if f.kind == FaultKind::Config
                        );
                        if tx.send(FeedMsg::Event(ev)).is_err() {
                            return;
                        }
                        let Some(r) = reconnect.as_mut().filter(|_| retry) else {
                            return;
                        };
                        let mut attempt = 0u32;
                        loop {
                            attempt += 1;
                            if !sleep_unless(&s, r.backoff.delay(attempt)) {
                                return;
                            }
                            match (r.reopen)() {
                                Ok(new) => {
                                    source = new;
                                    let describe = source.describe();
                                    if tx.send(FeedMsg::Reconnected { attempt, describe }).is_err()
                                    {
                                        return;
                                    }
                                    break;
                                }
                                Err(error) => {
                                    let next = r.backoff.delay(attempt + 1);
                                    let msg = FeedMsg::AttemptFailed {
                                        attempt,
                                        error,
                                        next,
                                    };
                                    if tx.send(msg).is_err() {
                                        return;
                                    }
                                }
                            }
                        }
                        continue;
                    }
                    if matches!(ev, SourceEvent::Frame(_)) {
                        got.fetch_add(1, Ordering::Relaxed);
                    }
                    match tx.try_send(FeedMsg::Event(ev)) {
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
            received,
            dropped,
            stop,
            thread: Some(thread),
            reconnects,
        }
    }

    fn next(&mut self) -> Next {
        match self {
            Feed::Inline(s) => Next::Msg(FeedMsg::Event(s.next_event())),
            Feed::Threaded { rx, .. } => match rx.recv_timeout(Duration::from_millis(50)) {
                Ok(m) => Next::Msg(m),
                Err(RecvTimeoutError::Timeout) => Next::Timeout,
                Err(RecvTimeoutError::Disconnected) => Next::Msg(FeedMsg::Event(SourceEvent::End)),
            },
        }
    }

    /// A lost source comes back by itself (the thread reconnects).
    fn reconnects(&self) -> bool {
        matches!(
            self,
            Feed::Threaded {
                reconnects: true,
                ..
            }
        )
    }

    fn dropped(&self) -> u64 {
        match self {
            Feed::Inline(_) => 0,
            Feed::Threaded { dropped, .. } => dropped.load(Ordering::Relaxed),
        }
    }

    /// Frames the source thread has delivered; `None` for an inline feed
    /// (the runner counts those itself).
    fn received(&self) -> Option<u64> {
        match self {
            Feed::Inline(_) => None,
            Feed::Threaded { received, .. } => Some(received.load(Ordering::Relaxed)),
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
            if let Some(t) = thread.take() {
                // Unblock sends waiting on a full queue until the thread
                // has seen the stop (a reopen in progress may take its
                // connect timeout).
                while !t.is_finished() {
                    while rx.try_recv().is_ok() {}
                    std::thread::sleep(Duration::from_millis(5));
                }
                let _ = t.join();
            }
        }
    }
}

/// Called with the engine's view after every input (each frame and each
/// action): how the simulated participant sees the display.
pub type ViewHook = Box<dyn FnMut(&View) + Send>;

/// Told each time the investigator moves the probe ([`Decision::Reposition`]):
/// a simulated participant's tissue is then at the new spot.
pub type ProbeHook = Box<dyn FnMut() + Send>;

/// The counters at the start of a stretch the `frame_stats` event reports
/// on (a trial, or this process's run).
#[derive(Debug, Clone)]
struct Counts {
    t_s: f64,
    wall: Instant,
    received: u64,
    tracked: u64,
    dropped: u64,
    bad: u64,
    redraws: Option<u64>,
    /// The streaming sinks' totals.
    streams: Vec<SinkStats>,
}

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
    probe_hook: Option<ProbeHook>,
    /// Probe moves at the attach step on show.
    repositions: u32,
    /// Session time when the runner started, s.
    t_start: f64,
    wall_start: Instant,
    /// The current step is a calibration: samples carry point positions.
    calibrating: bool,
    source_lost: bool,
    /// Who is told what happens (display, streams).
    sinks: Vec<Box<dyn RunnerSink>>,
    /// The frame behind the input being applied, for the sinks' views.
    sink_frame: Option<SinkFrame>,
    /// The per-frame row the input being applied made, if any.
    frame_row: Option<crate::session::records::FrameRow>,
    /// `events.csv` rows written before the first frame, for sinks added
    /// later (the session's start or resume).
    backlog: Vec<EventRow>,
    /// Counters when this process's run began, and when the running trial
    /// began (with its per-frame file name).
    run_counts: Counts,
    trial_counts: Option<(Counts, String)>,
    /// Recording: the frame being tracked, the last one tracked (with the
    /// tracker's points after it), the running trial's recorder, and the
    /// calibration attempt whose mapping is in use.
    source_fps: Option<f64>,
    /// Why the source was last lost, and the first wait before reopening.
    lost_reason: String,
    backoff_first: Duration,
    current: Option<Seen>,
    last: Option<(Seen, Vec<TrackedPoint>)>,
    recorder: Option<TrialRecorder>,
    calibration: Option<(CalibrationRef, MappingParams)>,
    /// What [`Snapshot::trials`] publishes.
    trials: TrialLog,
    /// The quality warning last logged for the running trial (`None`: no
    /// warning; a trial starts without one).
    trial_warning: Option<crate::tracking::quality::QualityWarning>,
    /// Session time of the frame being tracked.
    frame_t_s: f64,
    /// The attach step being shown, whose suitability is logged when it
    /// is left.
    attach_step: Option<String>,
    /// Space held back on the session's disk ([`RESERVE_BYTES`], a file in
    /// the sessions folder), given up when the disk fills so that the
    /// running trial can still be marked and the stop logged.
    reserve: Option<PathBuf>,
    /// The disk filled: the runner is stopping.
    disk_full: bool,
}

/// Bytes of [`Runner`]'s reserve: room for the rows that mark a trial cut
/// short by a full disk and the events of the stop, with a wide margin.
pub const RESERVE_BYTES: usize = 2 << 20;

/// The reserve's file: in the sessions folder (beside the participants'
/// folders, so on the same disk), named for this process.
fn reserve_path(session_dir: &std::path::Path) -> Option<PathBuf> {
    let root = session_dir.parent()?.parent()?;
    Some(root.join(format!(".smg-reserve-{}", std::process::id())))
}

/// Removes the reserves of smg processes that are gone (a SIGKILL or a
/// power cut leaves the file behind) from the sessions folder `root`; a
/// live process's reserve is kept. Failures are ignored: a stale file
/// costs 2 MiB, not data.
fn remove_stale_reserves(root: &std::path::Path) {
    let Ok(entries) = std::fs::read_dir(root) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(pid) = name
            .to_str()
            .and_then(|n| n.strip_prefix(".smg-reserve-"))
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        if pid != std::process::id() && !std::path::Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Writes the reserve; `None` when that fails (then nothing is held back).
/// Reserves left by processes that are gone are removed first.
fn make_reserve(session_dir: &std::path::Path) -> Option<PathBuf> {
    use std::io::Write;
    let path = reserve_path(session_dir)?;
    if let Some(root) = path.parent() {
        remove_stale_reserves(root);
    }
    let written = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(&path)
        .and_then(|mut f| {
            f.write_all(&vec![0u8; RESERVE_BYTES])?;
            f.sync_all()
        });
    match written {
        Ok(()) => Some(path),
        Err(_) => {
            let _ = std::fs::remove_file(&path);
            None
        }
    }
}

impl Drop for Runner {
    fn drop(&mut self) {
        if let Some(p) = self.reserve.take() {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// The cause, when `e` is a write refused for a full disk.
fn full_disk_cause(e: &RunnerError) -> Option<String> {
    let store = match e {
        RunnerError::Apply(ApplyError::Store(s)) => s,
        _ => return None,
    };
    full_store(store)
}

fn full_store(e: &crate::session::store::StoreError) -> Option<String> {
    match e {
        crate::session::store::StoreError::Io { source, .. }
            if crate::session::storage::is_disk_full(source) =>
        {
            Some(e.to_string())
        }
        _ => None,
    }
}

/// A frame the runner tracked, kept for a recording.
struct Seen {
    index: u64,
    /// The source's timestamp, s.
    source_t_s: f64,
    /// Session time, s.
    t_s: f64,
    image: opencv::core::Mat,
    /// The live tracker's state before this frame (`anchored` only).
    before: Option<live::TrackerState>,
    /// The quality monitor's timers before this frame.
    quality_before: crate::tracking::quality::QualityMonitorState,
}

impl Runner {
    /// A runner for `engine` (new, or from [`Engine::resume_at`]) writing to
    /// `store`, reading `source`. The engine's first effects (entering its
    /// step) are applied at once.
    pub fn new(
        engine: Engine,
        store: Store,
        source: Box<dyn FrameSource>,
        options: RunnerOptions,
    ) -> Result<Runner, RunnerError> {
        Runner::build(engine, store, source, options, None)
    }

    /// As [`Runner::new`], and when the source is lost (disconnect, sender
    /// gone) it is opened again with `reconnect.reopen`, after waits that
    /// grow as `reconnect.backoff` says, until it works: each attempt is an
    /// event, and the status says it is reconnecting. A running trial is
    /// interrupted by the loss as ever (and can be redone as a new run);
    /// the tracker's points are lost, so tracking needs a new calibration.
    /// Real clock only: with the simulated clock a lost source still ends
    /// the run ([`RunnerError::SourceLost`]).
    pub fn with_reconnect(
        engine: Engine,
        store: Store,
        source: Box<dyn FrameSource>,
        options: RunnerOptions,
        reconnect: Reconnect,
    ) -> Result<Runner, RunnerError> {
        Runner::build(engine, store, source, options, Some(reconnect))
    }

    fn build(
        mut engine: Engine,
        store: Store,
        source: Box<dyn FrameSource>,
        options: RunnerOptions,
        reconnect: Option<Reconnect>,
    ) -> Result<Runner, RunnerError> {
        let source_name = source.describe();
        let source_fps = source.fps();
        let backoff_first = reconnect
            .as_ref()
            .map_or(Duration::ZERO, |r| r.backoff.first);
        let feed = match options.clock {
            ClockMode::Simulated { .. } => Feed::Inline(source),
            ClockMode::Real => Feed::threaded(source, options.queue_frames, reconnect),
        };
        // A resumed session's earlier trials, read once through the one
        // reader of session folders; from here on the log follows effects.
        let (trials, trials_error) = match SessionFolder::open(store.dir()) {
            Ok(f) => (TrialLog::from_records(f.trials.values()), None),
            Err(e) => (TrialLog::default(), Some(e.to_string())),
        };
        let first = engine.take_effects();
        let view = engine.view();
        let t_start = view.t_s;
        let status = Status {
            t_s: t_start,
            frames: 0,
            frames_received: 0,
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
            reconnects: 0,
            reconnect_attempts: 0,
            suitability: None,
        };
        let run_counts = Counts {
            t_s: t_start,
            wall: Instant::now(),
            received: 0,
            tracked: 0,
            dropped: 0,
            bad: 0,
            redraws: options.redraws.as_ref().map(|c| c.load(Ordering::Relaxed)),
            streams: Vec::new(),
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
            probe_hook: None,
            repositions: 0,
            t_start,
            wall_start: Instant::now(),
            calibrating: false,
            source_lost: false,
            sinks: Vec::new(),
            sink_frame: None,
            frame_row: None,
            backlog: Vec::new(),
            run_counts,
            trial_counts: None,
            source_fps,
            lost_reason: String::new(),
            backoff_first,
            current: None,
            last: None,
            recorder: None,
            calibration: None,
            trials,
            trial_warning: None,
            frame_t_s: 0.0,
            attach_step: None,
            reserve: None,
            disk_full: false,
        };
        if r.options.record {
            r.reserve = make_reserve(r.sink.store().dir());
        }
        if let Some(why) = trials_error {
            let at = r.stamp(t_start);
            let step = r.view.prompt.step_id.clone();
            r.sink.event(
                at,
                EventKind::Fault,
                &step,
                format!("the investigator's screen shows no earlier trials: {why}"),
            )?;
        }
        r.apply(first)?;
        Ok(r)
    }

    /// Calls `hook` with the view after every input, and now.
    pub fn set_view_hook(&mut self, mut hook: ViewHook) {
        hook(&self.view);
        self.hook = Some(hook);
    }

    /// Calls `hook` each time the probe is moved ([`Decision::Reposition`]).
    pub fn set_probe_hook(&mut self, hook: ProbeHook) {
        self.probe_hook = Some(hook);
    }

    /// The investigator moved the probe at the attach step: log the
    /// readout that led to it, select points again on the next frame.
    fn reposition(&mut self) -> Result<(), RunnerError> {
        let Some(step) = self.attach_step.clone() else {
            return Ok(());
        };
        self.repositions += 1;
        let r = self.live.suitability_now();
        let what = format!("reposition {}", self.repositions);
        let t_s = self.view.t_s;
        self.log_suitability(t_s, &step, &what, r.as_ref())?;
        self.forward_events();
        self.live.reselect();
        self.status.suitability = None;
        if let Some(h) = &mut self.probe_hook {
            h();
        }
        Ok(())
    }

    /// Tells `sink` everything from now on: the current view now, the
    /// `events.csv` rows this process wrote so far (when no frame has come
    /// yet), then every view, trial, tracked frame and event. The first
    /// sink that answers a trial's end with latency figures fills its
    /// `trials.csv` columns. A sink with a clock of its own gets a
    /// `clock_sync` event pairing it with the session clock.
    pub fn add_sink(&mut self, mut sink: Box<dyn RunnerSink>) -> Result<(), RunnerError> {
        self.forward_events();
        sink.view(&self.view, None);
        for row in &self.backlog {
            sink.event(row);
        }
        let now = Instant::now();
        let clock = sink.clock(now);
        self.sinks.push(sink);
        if let Some((name, reading)) = clock {
            let t_s = match self.options.clock {
                ClockMode::Real => self.real_now().max(self.view.t_s),
                ClockMode::Simulated { .. } => self.view.t_s,
            };
            let step = self.view.prompt.step_id.clone();
            let at = self.stamp(t_s);
            self.sink.event(
                at,
                EventKind::ClockSync,
                &step,
                format!("clock={name} {name}_s={reading:.6} session_t_s={t_s:.6}"),
            )?;
            self.forward_events();
        }
        Ok(())
    }

    /// Hands the `events.csv` rows written since the last call to the
    /// sinks (before any frame, also to the backlog for sinks added later).
    fn forward_events(&mut self) {
        let rows = self.sink.store_mut().take_events();
        if rows.is_empty() {
            return;
        }
        for s in &mut self.sinks {
            for row in &rows {
                s.event(row);
            }
        }
        if self.status.frames == 0 {
            self.backlog.extend(rows);
        } else {
            self.backlog = Vec::new();
        }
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
            trials: self.trials.clone(),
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
        self.sink.event(at, kind, &step, detail)?;
        self.forward_events();
        Ok(())
    }

    /// The counters now, at session time `t_s`.
    fn counts(&mut self, t_s: f64) -> Counts {
        Counts {
            t_s,
            wall: Instant::now(),
            received: self.status.frames_received,
            tracked: self.status.frames,
            dropped: self.status.frames_dropped,
            bad: self.status.bad_frames,
            redraws: self
                .options
                .redraws
                .as_ref()
                .map(|c| c.load(Ordering::Relaxed)),
            streams: self.sinks.iter_mut().filter_map(|s| s.stats()).collect(),
        }
    }

    /// Logs a `frame_stats` event: over the trial `trial` (the counters at
    /// its start and its per-frame file), or over this process's run.
    fn log_frame_stats(
        &mut self,
        t_s: f64,
        trial: Option<(Counts, &str)>,
    ) -> Result<(), RunnerError> {
        let now = self.counts(t_s);
        let is_trial = trial.is_some();
        let (since, scope) = match trial {
            Some((c, file)) => (c, format!("scope=trial file={file}")),
            None => (self.run_counts.clone(), "scope=run".to_string()),
        };
        let detail = format!("{scope} {}", frame_stats(&since, &now, is_trial));
        let step = self.view.prompt.step_id.clone();
        let at = self.stamp(t_s);
        Ok(self.sink.event(at, EventKind::FrameStats, &step, detail)?)
    }

    /// Logs the `session_stop` event (after the run's `frame_stats`): the
    /// process leaves the session in progress, at its current step.
    fn log_stop(&mut self, why: &str) -> Result<(), RunnerError> {
        let t_s = match self.options.clock {
            ClockMode::Real => self.real_now().max(self.view.t_s),
            ClockMode::Simulated { .. } => self.view.t_s,
        };
        self.log_frame_stats(t_s, None)?;
        self.forward_events();
        let step = self.view.prompt.step_id.clone();
        let number = self
            .view
            .prompt
            .step_index
            .map_or_else(|| "-".to_string(), |i| (i + 1).to_string());
        let at = self.stamp(t_s);
        self.sink.event(
            at,
            EventKind::SessionStop,
            &step,
            format!("stopped at step {number} ({step}): {why}; the session stays in progress"),
        )?;
        self.forward_events();
        Ok(self.sink.store().sync().map_err(ApplyError::from)?)
    }

    /// A tracking error outside a frame's tracking, at the last frame.
    fn tracking_error(&self, source: opencv::Error) -> RunnerError {
        let frame = match (&self.current, &self.last) {
            (Some(f), _) | (None, Some((f, _))) => f.index,
            (None, None) => 0,
        };
        RunnerError::Tracking {
            frame,
            t_s: self.view.t_s,
            source,
        }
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

    /// Applies `effects`; a write refused for a full disk stops the runner
    /// cleanly ([`Runner::stop_for_full_disk`]).
    fn apply(&mut self, effects: Vec<Effect>) -> Result<(), RunnerError> {
        match self.apply_effects(effects) {
            Err(e) if !self.disk_full => match full_disk_cause(&e) {
                Some(cause) => Err(self.stop_for_full_disk(cause)),
                None => Err(e),
            },
            r => r,
        }
    }

    /// The disk is full: the reserve is given up, the recording stopped,
    /// the running trial interrupted (`disk full: …`,
    /// its row in `trials.csv`, its rows so far kept), and the error that
    /// stops the run returned (the stop is logged by `run_with`).
    fn stop_for_full_disk(&mut self, cause: String) -> RunnerError {
        self.disk_full = true;
        if let Some(p) = self.reserve.take() {
            let _ = std::fs::remove_file(p);
        }
        // The recording stops where the disk filled; it gets no checksums
        // file (its video may have lost frames the encoder could not
        // write), as a trial cut short by a killed process.
        drop(self.recorder.take());
        let step = self.view.prompt.step_id.clone();
        let marked = self
            .input(Input::DiskFull {
                reason: cause.clone(),
            })
            .is_ok();
        RunnerError::DiskFull {
            cause,
            step,
            marked,
            dir: self.status.session_dir.clone(),
        }
    }

    fn apply_effects(&mut self, effects: Vec<Effect>) -> Result<(), RunnerError> {
        let wall = Utc::now();
        let dropped = self.status.frames_dropped;
        for e in &effects {
            match e {
                Effect::EnterStep { index, t_s, .. } => {
                    // Leaving the attach step: its suitability readout is
                    // what the probe was declared attached with.
                    if let Some(step) = self.attach_step.take() {
                        let r = self.live.suitability_now();
                        self.log_suitability(*t_s, &step, "attach", r.as_ref())?;
                    }
                    let kind = self.engine.plan().get(*index).map(|s| s.kind.clone());
                    let dof = kind.as_ref().and_then(|k| k.calibration_dof());
                    self.calibrating = dof.is_some();
                    let attach = matches!(kind, Some(crate::protocol::PlanKind::Attach));
                    self.live.set_follow_probe(attach);
                    self.live.set_suitability_dof(dof.unwrap_or(1));
                    if self.calibrating || attach {
                        // New points on the new image: at the attach step
                        // the investigator sees this placement's points
                        // and its suitability, not the last placement's.
                        self.live.reselect();
                        self.status.suitability = None;
                    }
                    if attach {
                        self.attach_step = self.engine.plan().get(*index).map(|s| s.id.clone());
                        self.repositions = 0;
                    }
                }
                Effect::Calibration(c) => {
                    let r = self.live.suitability_now();
                    let what = format!(
                        "calibration attempt {} ({})",
                        c.attempt,
                        if c.accepted { "accepted" } else { "rejected" }
                    );
                    self.log_suitability(c.t_s, &c.step, &what, r.as_ref())?;
                    self.sink.set_calibration_suitability(r);
                    if c.accepted {
                        self.calibration = Some(self.calibration_ref(c));
                    }
                }
                Effect::UseMapping(m) => {
                    self.live.set_mapping(m.clone());
                    self.live
                        .use_pose_references()
                        .map_err(|source| self.tracking_error(source))?;
                }
                // A pose was captured on the frame just tracked
                // (`tracking.robust.multi_reference`: it becomes a further
                // reference once the calibration is accepted).
                Effect::PoseCaptured(pose) => {
                    self.live
                        .pose_captured(pose.id())
                        .map_err(|source| self.tracking_error(source))?;
                }
                Effect::BeginTrial { .. } => {
                    for s in &mut self.sinks {
                        s.trial_began();
                    }
                }
                Effect::FinishTrial(_) => {
                    let mut figures = None;
                    for s in &mut self.sinks {
                        let l = s.trial_ended();
                        figures = figures.or(l);
                    }
                    if let Some(l) = figures {
                        self.sink.set_trial_latency(l.median_ms, l.p99_ms);
                    }
                }
                Effect::Frame(row) if !self.sinks.is_empty() => {
                    self.frame_row = Some(row.clone());
                }
                Effect::SessionEnd { t_s, .. } => {
                    // Before the store closes the session with its end.
                    self.log_frame_stats(*t_s, None)?;
                }
                _ => {}
            }
            let trial_file = match e {
                Effect::FinishTrial(_) => self.sink.trial().map(|w| w.file_name().to_string()),
                _ => None,
            };
            self.sink.apply(e, wall, dropped)?;
            self.trials.apply(e);
            match e {
                Effect::BeginTrial { t_s, .. } => {
                    let file = self
                        .sink
                        .trial()
                        .map_or_else(String::new, |w| w.file_name().to_string());
                    let counts = self.counts(*t_s);
                    self.trial_counts = Some((counts, file));
                    self.trial_warning = None;
                }
                Effect::Frame(row) => self.log_quality(row)?,
                Effect::FinishTrial(s) => {
                    if let Some((since, file)) = self.trial_counts.take() {
                        let file = trial_file.unwrap_or(file);
                        self.log_frame_stats(s.end_t_s, Some((since, &file)))?;
                    }
                }
                _ => {}
            }
            if self.options.record {
                self.record(e)?;
            }
        }
        self.view = self.engine.view();
        self.status.t_s = self.view.t_s;
        self.status.mapping = self.live.has_mapping();
        if let Some(h) = &mut self.hook {
            h(&self.view);
        }
        let frame = self.sink_frame.take();
        for s in &mut self.sinks {
            s.view(&self.view, frame.as_ref());
        }
        self.forward_events();
        Ok(())
    }

    /// Points were selected anew while a trial was being recorded: a replay
    /// cannot follow a re-selection (the new points and the dropped mapping
    /// are not in the recording), so the recording ends before this frame,
    /// with a fault that says why; `smg replay` gives that reason for the
    /// trial's unrecorded rows.
    fn stop_recording_at_reselection(&mut self, source_frame: u64) -> Result<(), RunnerError> {
        let Some(rec) = self.recorder.take() else {
            return Ok(());
        };
        let file = self
            .sink
            .trial()
            .map_or_else(String::new, |w| w.file_name().to_string());
        let finished = match rec.finish() {
            Ok(_) => String::new(),
            Err(e) => format!(" (and finishing it failed: {e})"),
        };
        let step = self.view.prompt.step_id.clone();
        let at = self.stamp(self.frame_t_s);
        self.sink.event(
            at,
            EventKind::Fault,
            &step,
            format!(
                "{RECORDING_STOPPED}{file}: points were re-selected during the trial (source frame \
                 {source_frame}); a replay cannot follow a re-selection, so the recording ends \
                 before it{finished}"
            ),
        )?;
        Ok(())
    }

    /// A trial's frame: when the quality warning the investigator sees
    /// changed since the trial's last frame, a `quality` event says so
    /// (`<file> frame <k>: <code>: <text>`, or `: ok` once it clears).
    fn log_quality(&mut self, row: &crate::session::records::FrameRow) -> Result<(), RunnerError> {
        let now = self.status.quality.and_then(|q| q.warning);
        if now == self.trial_warning {
            return Ok(());
        }
        self.trial_warning = now;
        let Some(file) = self.sink.trial().map(|w| w.file_name().to_string()) else {
            return Ok(());
        };
        let detail = match now {
            Some(w) => format!("{file} frame {}: {}: {w}", row.frame, w.code()),
            None => format!("{file} frame {}: ok", row.frame),
        };
        let step = self.view.prompt.step_id.clone();
        let at = self.stamp(self.frame_t_s);
        self.sink.event(at, EventKind::Quality, &step, detail)?;
        Ok(())
    }

    /// A `suitability` event: `<what>: verdict=… reason="…" <figures>`
    /// (`no points` for figures when none were tracked).
    fn log_suitability(
        &mut self,
        t_s: f64,
        step: &str,
        what: &str,
        r: Option<&crate::tracking::suitability::Readout>,
    ) -> Result<(), RunnerError> {
        let detail = match r {
            Some(r) => format!("{what}: {} {}", r.verdict_line(), r.figures_line()),
            None => {
                let r = crate::tracking::suitability::no_features(0);
                format!("{what}: {} no points tracked", r.verdict_line())
            }
        };
        let at = self.stamp(t_s);
        self.sink.event(at, EventKind::Suitability, step, detail)?;
        Ok(())
    }

    /// The calibration attempt `c` names, with the thresholds its mapping
    /// was calibrated with (the engine's, for the attempt's step).
    fn calibration_ref(&self, c: &CalibrationAttempt) -> (CalibrationRef, MappingParams) {
        let kind = self
            .engine
            .plan()
            .iter()
            .find(|s| s.id == c.step)
            .map(|s| &s.kind);
        (
            CalibrationRef {
                placement: c.placement.clone(),
                motion: c.motion.clone(),
                attempt: c.attempt,
                dof: kind.and_then(|k| k.calibration_dof()).unwrap_or(1),
            },
            kind.map_or_else(
                || self.options.tracking.mapping.clone(),
                |k| self.engine.mapping_params_for(k),
            ),
        )
    }

    /// The recording's side of one effect: a trial's recording starts with
    /// the tracker's state and its start frame, gets each frame that makes
    /// a row, and is finished with the trial. A recording that fails is a
    /// fault in `events.csv`; the trial goes on without it.
    fn record(&mut self, e: &Effect) -> Result<(), RunnerError> {
        let outcome: Result<(), RecordError> = match e {
            Effect::BeginTrial { t_s, .. } => {
                let Some(file) = self.sink.trial().map(|w| w.file_name().to_string()) else {
                    return Ok(());
                };
                let r = self.start_recording(&file, *t_s);
                r.map(|rec| self.recorder = Some(rec))
            }
            Effect::Frame(row) => match (&mut self.recorder, &self.current) {
                (Some(rec), Some(f)) => rec
                    .write(
                        &f.image,
                        Some(row.frame),
                        row.t_s,
                        f.index,
                        f.source_t_s,
                        f.t_s,
                    )
                    .map(|_| ()),
                _ => Ok(()),
            },
            Effect::FinishTrial(_) => match self.recorder.take() {
                Some(rec) => rec.finish().map(|_| ()),
                None => Ok(()),
            },
            _ => Ok(()),
        };
        if let Err(err) = outcome {
            self.recorder = None;
            if let RecordError::Store(st) = &err {
                if let Some(cause) = full_store(st).filter(|_| !self.disk_full) {
                    return Err(self.stop_for_full_disk(cause));
                }
            }
            let step = self.view.prompt.step_id.clone();
            let at = self.stamp(self.view.t_s);
            self.sink.event(
                at,
                EventKind::Fault,
                &step,
                format!("recording stopped: {err}"),
            )?;
        }
        Ok(())
    }

    fn start_recording(
        &mut self,
        frames_file: &str,
        t0: f64,
    ) -> Result<TrialRecorder, RecordError> {
        let names = recording_names(frames_file).ok_or_else(|| RecordError::Video {
            path: self.status.session_dir.join(frames_file),
            what: "not a per-frame file name".into(),
        })?;
        let (width, height) = match (&self.last, &self.current) {
            (Some((f, _)), _) | (None, Some(f)) => (f.image.cols(), f.image.rows()),
            (None, None) => {
                return Err(RecordError::Video {
                    path: self.status.session_dir.join(names.video),
                    what: "no frame has come from the source yet".into(),
                })
            }
        };
        let (calibration, mapping_params) = match (&self.calibration, self.live.has_mapping()) {
            (Some((c, p)), true) => (Some(c.clone()), p.clone()),
            _ => (None, self.options.tracking.mapping.clone()),
        };
        let mut start = TrackerStart {
            format: TRACKER_FORMAT.into(),
            frames_file: frames_file.to_string(),
            video_file: names.video,
            video_index_file: names.index,
            width,
            height,
            start_frame: self.last.is_some(),
            points: self
                .last
                .as_ref()
                .map(|(_, p)| p.iter().copied().map(StartPoint::from).collect())
                .unwrap_or_default(),
            calibration,
            mapping_params,
            tracking: self.options.tracking.clone(),
            anchored: None,
            quality: Some(match &self.current {
                Some(f) => f.quality_before,
                None => self.live.quality_state(),
            }),
        };
        // The anchored tracker's state when it takes the trial's first
        // frame: from before the frame being tracked now, or (the trial
        // began between frames) as it is.
        let state = match &self.current {
            Some(f) => f.before.clone(),
            None => self.live.state(),
        };
        let reference = match (state, &self.last) {
            (Some(s), Some(_)) => {
                start.anchored = Some(AnchoredStart {
                    extra_reference_files: (1..=s.tracker.extra.len())
                        .map(|k| extra_reference_name(&names.reference, k))
                        .collect(),
                    reference_file: names.reference,
                    tracker: s.tracker.state,
                    cursor_filter: s.filter,
                });
                Some((s.tracker.reference, s.tracker.extra))
            }
            _ => None,
        };
        let fps = self.source_fps.unwrap_or(30.0);
        let mut rec = TrialRecorder::create(
            &self.status.session_dir,
            &start,
            reference.as_ref().map(|(r, e)| (r, e.as_slice())),
            fps,
        )?;
        if let Some((f, _)) = &self.last {
            rec.write(&f.image, None, f.t_s - t0, f.index, f.source_t_s, f.t_s)?;
        }
        Ok(rec)
    }

    /// Lets one frame come (or, with the real clock and no frame, the clock
    /// tick): tracks it and gives the engine the sample.
    pub fn advance(&mut self) -> Result<(), RunnerError> {
        if self.source_lost && !self.feed.reconnects() {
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
        match self.feed.received() {
            Some(n) => self.status.frames_received = n,
            None => {
                if matches!(next, Next::Msg(FeedMsg::Event(SourceEvent::Frame(_)))) {
                    self.status.frames_received += 1;
                }
            }
        }
        match next {
            Next::Timeout => {
                let t_s = self.real_now();
                self.input(Input::Tick { t_s })
            }
            Next::Msg(FeedMsg::Event(SourceEvent::Frame(f))) => self.frame(f),
            Next::Msg(FeedMsg::Event(SourceEvent::Fault(f))) if f.kind == FaultKind::BadFrame => {
                self.status.bad_frames += 1;
                let n = self.status.bad_frames;
                if n == 1 || n.is_multiple_of(100) {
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
            Next::Msg(FeedMsg::Event(ev)) => {
                if self.source_lost {
                    // Already lost (a closed queue repeats its end).
                    std::thread::sleep(Duration::from_millis(50));
                    let t_s = self.real_now();
                    return self.input(Input::Tick { t_s });
                }
                let retried = self.feed.reconnects()
                    && !matches!(&ev, SourceEvent::Fault(f) if f.kind == FaultKind::Config);
                let reason = match ev {
                    // The cause first: a status line short of room cuts the end.
                    SourceEvent::End => format!("the source ended ({})", self.status.source_name),
                    SourceEvent::Fault(f) => f.message,
                    SourceEvent::Frame(_) => unreachable!(),
                };
                self.source_lost = true;
                self.lost_reason = reason.clone();
                self.status.source = SourceState::Lost(if retried {
                    format!(
                        "{reason}; reconnecting (first attempt in {:.1} s)",
                        self.backoff_first_s()
                    )
                } else {
                    reason.clone()
                });
                self.live.lose();
                self.last = None;
                self.status.points_tracked = 0;
                self.status.points_selected = 0;
                self.status.quality = None;
                self.status.suitability = None;
                self.input(Input::SourceLost { reason })
            }
            Next::Msg(FeedMsg::AttemptFailed {
                attempt,
                error,
                next,
            }) => {
                let step = self.view.prompt.step_id.clone();
                let t_s = self.real_now();
                let at = self.stamp(t_s);
                let next_s = next.as_secs_f64();
                self.sink.event(
                    at,
                    EventKind::Fault,
                    &step,
                    format!(
                        "reconnect attempt {attempt} to {} failed: {error}; next attempt in {next_s:.1} s",
                        self.status.source_name
                    ),
                )?;
                self.status.reconnect_attempts += 1;
                self.status.source = SourceState::Lost(format!(
                    "{}; reconnecting: attempt {attempt} failed ({error}), next in {next_s:.1} s",
                    self.lost_reason
                ));
                self.input(Input::Tick { t_s })
            }
            Next::Msg(FeedMsg::Reconnected { attempt, describe }) => {
                let step = self.view.prompt.step_id.clone();
                let t_s = self.real_now();
                let at = self.stamp(t_s);
                self.sink.event(
                    at,
                    EventKind::Fault,
                    &step,
                    format!(
                        "reconnected to {describe} at attempt {attempt}; the tracker lost its \
                         points with the old stream: recalibrate before the next trial"
                    ),
                )?;
                self.status.reconnect_attempts += 1;
                self.status.reconnects += 1;
                self.status.source = SourceState::Starting;
                self.source_lost = false;
                self.input(Input::Tick { t_s })
            }
        }
    }

    fn backoff_first_s(&self) -> f64 {
        self.backoff_first.as_secs_f64()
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
        // The frame-to-screen latency counts from here: the frame is in
        // hand, tracking and the engine are still to come.
        // For a recording: the anchored tracker's state before this frame
        // (cheap: the reference frame is shared), kept out of the latency.
        let before = if self.options.record {
            self.live.state()
        } else {
            None
        };
        let quality_before = self.live.quality_state();
        self.frame_t_s = t_s;
        let captured = Instant::now();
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
        if tracked.selected {
            self.stop_recording_at_reselection(f.index)?;
        }
        self.status.frames += 1;
        self.status.source = SourceState::Running;
        (self.status.points_tracked, self.status.points_selected) = self.live.point_counts();
        self.status.quality = self.live.quality();
        if let Some(r) = self.live.suitability() {
            if self.status.suitability.as_ref() != Some(r) {
                self.status.suitability = Some(r.clone());
            }
        }
        if self.options.preview {
            self.status.preview = Some(Arc::new(Preview {
                width: f.image.cols().max(0) as usize,
                height: f.image.rows().max(0) as usize,
                pixels: f.image.data_bytes().map(<[u8]>::to_vec).unwrap_or_default(),
                points: self.live.points(),
                t_s,
            }));
        }
        let sample = (!self.sinks.is_empty()).then(|| TrackedSample {
            arrived: captured,
            t_s,
            cursor_y: tracked.sample.cursor_y,
            cursor_x: tracked.sample.cursor_x,
            target_y: None,
            target_x: None,
            points_in_use: tracked.sample.points_ok,
            confidence: self.status.quality.as_ref().map(|q| q.confidence),
        });
        if sample.is_some() {
            let image = if self.calibrating {
                f.image.data_bytes().ok().map(|b| FrameImage {
                    width: f.image.cols().max(0) as u32,
                    height: f.image.rows().max(0) as u32,
                    pixels: b.to_vec(),
                })
            } else {
                None
            };
            self.sink_frame = Some(SinkFrame {
                arrived: captured,
                image,
            });
        }
        if !self.options.record {
            let r = self.input(Input::Sample(tracked.sample));
            self.publish_sample(sample);
            return r;
        }
        self.current = Some(Seen {
            index: f.index,
            source_t_s: f.t_s,
            t_s,
            image: f.image,
            before,
            quality_before,
        });
        let r = self.input(Input::Sample(tracked.sample));
        self.publish_sample(sample);
        self.last = self.current.take().map(|f| (f, self.live.points()));
        r
    }

    /// Gives the sinks the tracked frame's sample, with the target (and
    /// the row's values) when the frame made a per-frame row.
    fn publish_sample(&mut self, sample: Option<TrackedSample>) {
        let row = self.frame_row.take();
        let Some(mut sample) = sample else {
            return;
        };
        if let Some(row) = row {
            sample.cursor_y = row.cursor_y;
            sample.cursor_x = row.cursor_x;
            sample.target_y = row.target_y;
            sample.target_x = row.target_x;
            sample.points_in_use = row.points_ok;
        }
        for s in &mut self.sinks {
            s.sample(&sample);
        }
    }

    /// Runs until the session ends, the investigator stops, or an error.
    pub fn run(&mut self, investigator: &mut dyn Investigator) -> Result<RunOutcome, RunnerError> {
        self.run_with(investigator, &mut |_| {})
    }

    /// As [`Runner::run`], calling `each` after every action and frame (a
    /// handle publishes snapshots from there).
    ///
    /// A run that ends before the session does (a stop, or an error) logs
    /// the run's `frame_stats` and a `session_stop` event with the step.
    pub fn run_with(
        &mut self,
        investigator: &mut dyn Investigator,
        each: &mut dyn FnMut(&Runner),
    ) -> Result<RunOutcome, RunnerError> {
        let result = self.run_loop(investigator, each);
        match &result {
            Ok(RunOutcome::Finished(_)) => {}
            Ok(RunOutcome::Stopped) => self.log_stop("stop requested")?,
            Err(e) => {
                // Best effort: the error is what the caller must hear.
                let _ = self.log_stop(&format!("the runner stopped on an error: {e}"));
            }
        }
        result
    }

    fn run_loop(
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
                Decision::Reposition => {
                    self.reposition()?;
                    self.advance()?;
                }
                Decision::Stop => return Ok(RunOutcome::Stopped),
            }
            each(self);
        }
    }
}

/// The `key=value` figures of a `frame_stats` event between two counters.
fn frame_stats(since: &Counts, now: &Counts, trial: bool) -> String {
    let wall_s = now.wall.duration_since(since.wall).as_secs_f64();
    let session_s = (now.t_s - since.t_s).max(0.0);
    let tracked = now.tracked.saturating_sub(since.tracked);
    let mut s =
        format!(
        "seconds={session_s:.3} wall_s={wall_s:.3} frames_received={} frames_tracked={tracked} \
         frames_dropped={} bad_frames={} tracked_fps={:.1}",
        now.received.saturating_sub(since.received),
        now.dropped.saturating_sub(since.dropped),
        now.bad.saturating_sub(since.bad),
        if wall_s > 0.0 { tracked as f64 / wall_s } else { 0.0 },
    );
    if let (Some(a), Some(b)) = (since.redraws, now.redraws) {
        let n = b.saturating_sub(a);
        let hz = if wall_s > 0.0 { n as f64 / wall_s } else { 0.0 };
        s.push_str(&format!(" ui_redraws={n} ui_redraw_hz={hz:.1}"));
    }
    for n in &now.streams {
        let before = since.streams.iter().find(|b| b.name == n.name);
        let (sent0, dropped0) = before.map_or((0, 0), |b| (b.sent, b.dropped));
        let name = &n.name;
        s.push_str(&format!(
            " {name}_sent={} {name}_dropped={}",
            n.sent.saturating_sub(sent0),
            n.dropped.saturating_sub(dropped0)
        ));
        if trial {
            match n.median_ms {
                Some(m) => s.push_str(&format!(" {name}_median_ms={m:.3}")),
                None => s.push_str(&format!(" {name}_median_ms=")),
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_new_reserve_removes_those_of_processes_that_are_gone() {
        let root = std::env::temp_dir().join(format!("smg-reserve-test-{}", std::process::id()));
        let ses = root.join("sub-P01").join("ses-01");
        std::fs::create_dir_all(&ses).unwrap();
        // Beyond any pid Linux hands out (pid_max is at most 2^22): gone.
        let gone = root.join(".smg-reserve-4000000000");
        // Process 1 always runs: another smg's reserve for all we know.
        let live = root.join(".smg-reserve-1");
        let other = root.join(".smg-reserve-notes");
        for p in [&gone, &live, &other] {
            std::fs::write(p, b"x").unwrap();
        }
        let mine = make_reserve(&ses).expect("the reserve is written");
        assert_eq!(
            mine,
            root.join(format!(".smg-reserve-{}", std::process::id()))
        );
        assert_eq!(
            std::fs::metadata(&mine).unwrap().len(),
            RESERVE_BYTES as u64
        );
        assert!(
            !gone.exists(),
            "the reserve of a process that is gone stays"
        );
        assert!(live.exists(), "a live process's reserve was removed");
        assert!(other.exists(), "a file not named for a pid was removed");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
