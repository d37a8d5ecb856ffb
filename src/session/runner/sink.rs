//! What the runner hands out, and to whom: the [`RunnerSink`] trait. A
//! sink is told every view the engine publishes (with the source frame
//! behind it, [`SinkFrame`]), when a trial begins and ends (a sink that
//! times something, as the participant's display times frame-to-screen
//! latency, answers the end with [`LatencyFigures`]), one
//! [`TrackedSample`] per tracked frame, and every row written to
//! `events.csv`. The participant's display (`crate::display::DisplayFeed`)
//! and the output streams (`crate::streams`) implement it; the runner
//! knows only this trait.
//!
//! Not here: any sink's IO. Every call comes from the tracking thread and
//! must not block it: a sink that writes to a peer queues (bounded) and
//! counts what it drops ([`SinkStats`]).

use std::time::Instant;

use crate::session::engine::View;
use crate::session::records::EventRow;

/// An 8-bit grayscale frame, row-major (`width * height` bytes).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameImage {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<u8>,
}

/// The source frame behind a view.
#[derive(Debug, Clone)]
pub struct SinkFrame {
    /// When the runner received the frame from the source.
    pub arrived: Instant,
    /// Its pixels, when the view needs them (calibration views).
    pub image: Option<FrameImage>,
}

/// Latency figures of a trial (ms), for its `trials.csv` row; `None` where
/// nothing was measured.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LatencyFigures {
    pub median_ms: Option<f64>,
    pub p99_ms: Option<f64>,
}

/// One tracked frame, as the session records it. The target is set while
/// a trial or practice runs (the frame made a per-frame row; the values are
/// the row's), `None` otherwise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackedSample {
    /// When the frame came from the source.
    pub arrived: Instant,
    /// Session time of the frame, s.
    pub t_s: f64,
    pub cursor_y: Option<f64>,
    /// 2-DOF only.
    pub cursor_x: Option<f64>,
    pub target_y: Option<f64>,
    /// 2-DOF tasks only.
    pub target_x: Option<f64>,
    /// Points the cursor was computed from.
    pub points_in_use: u32,
    /// Tracking confidence, 0 to 1; `None` while nothing is tracked.
    pub confidence: Option<f64>,
}

/// A streaming sink's counts (for the trial's and the run's `frame_stats`
/// events): totals since it was made, and the median latency of the
/// samples sent since the previous call.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SinkStats {
    /// Short name for the `frame_stats` keys (`lsl`, `udp`).
    pub name: String,
    /// Samples that left smg, in all.
    pub sent: u64,
    /// Samples dropped because the sender was behind (its queue was full),
    /// in all.
    pub dropped: u64,
    /// Median time from the frame's arrival to its sample leaving smg, ms,
    /// over the samples sent since the previous call.
    pub median_ms: Option<f64>,
}

/// A consumer of what the runner publishes. See the module docs.
pub trait RunnerSink: Send {
    /// The engine's newest view, after every input; `frame` is the source
    /// frame it was computed from, when it was computed from one.
    fn view(&mut self, view: &View, frame: Option<&SinkFrame>);
    /// A trial starts.
    fn trial_began(&mut self) {}
    /// A trial ends: latency figures for its row, if this sink times one.
    fn trial_ended(&mut self) -> Option<LatencyFigures> {
        None
    }
    /// One tracked frame.
    fn sample(&mut self, _sample: &TrackedSample) {}
    /// A row was written to `events.csv`.
    fn event(&mut self, _row: &EventRow) {}
    /// This sink's own clock read at `at`, with its name (`lsl`), for a
    /// `clock_sync` event; `None` for a sink without one.
    fn clock(&self, _at: Instant) -> Option<(String, f64)> {
        None
    }
    /// Counts (see [`SinkStats`]; `None`: not a stream).
    fn stats(&mut self) -> Option<SinkStats> {
        None
    }
}
