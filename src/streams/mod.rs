//! Output streams: the session's signal and events sent out while it runs,
//! as further sinks of the runner ([`RunnerSink`]). [`LslSink`] publishes
//! two Lab Streaming Layer outlets (a `Control` signal stream, one sample
//! per tracked frame, and a `Markers` stream, one string per `events.csv`
//! row) through liblsl loaded at run time ([`lsl`]); [`UdpSink`] sends one
//! JSON datagram per tracked frame to a controller ([`udp`]). Channels,
//! units, clocks and formats: docs/streams.md.
//!
//! Every push is a `try_send` into a bounded queue read by a sender thread
//! of the stream's own, so a slow or absent consumer never delays tracking:
//! what finds the queue full is dropped and counted (the `frame_stats`
//! events' `lsl_dropped` / `udp_dropped`).
//!
//! Not here: what a sample holds (the runner's [`TrackedSample`]), or any
//! input (smg reads no stream).

pub mod lsl;
pub mod udp;

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::session::engine::View;
use crate::session::records::EventRow;
use crate::session::runner::{RunnerSink, SinkFrame, SinkStats, TrackedSample};

pub use lsl::{Lsl, LslError};
pub use udp::UdpSink;

/// Samples a stream's queue holds before new ones are dropped (about 4 s
/// at 30 frames a second).
pub const QUEUE: usize = 128;

/// What a stream says about the session it comes from.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamSession {
    /// Participant label, as in the folder name (`SIM01`).
    pub participant: String,
    /// The session folder's name (`ses-01`).
    pub session: String,
    /// The protocol has a 2-DOF task: the signal carries x as well as y.
    pub two_dof: bool,
}

impl StreamSession {
    /// The same for every process of one session, so a recorder re-attaches
    /// to the streams after a resume.
    pub fn source_id(&self, stream: &str) -> String {
        format!("smg-sub-{}-{}-{stream}", self.participant, self.session)
    }
}

/// Counts shared between a sink and its sender thread.
#[derive(Default)]
struct Tally {
    sent: AtomicU64,
    dropped: AtomicU64,
    /// Arrival-to-sent latencies (ms) since the runner last asked.
    latencies: Mutex<Vec<f64>>,
}

impl Tally {
    fn sent(&self, arrived: Instant) {
        let ms = arrived.elapsed().as_secs_f64() * 1e3;
        self.sent.fetch_add(1, Ordering::Relaxed);
        let mut l = self.latencies.lock().unwrap_or_else(|e| e.into_inner());
        l.push(ms);
    }

    fn stats(&self, name: &str) -> SinkStats {
        let mut l = std::mem::take(&mut *self.latencies.lock().unwrap_or_else(|e| e.into_inner()));
        SinkStats {
            name: name.to_string(),
            sent: self.sent.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
            median_ms: median(&mut l),
        }
    }
}

/// The median of `v` (sorted in place); `None` when empty.
pub fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
}

/// What the sender thread did with one message.
enum Outcome {
    /// A sample left smg; its frame arrived then.
    Sent(Instant),
    /// A sample could not be sent (counted as dropped).
    Failed,
    /// Not a sample (a marker).
    Other,
}

/// A bounded queue into a thread that does a stream's IO.
struct Sender<M: Send + 'static> {
    tx: Option<SyncSender<M>>,
    tally: Arc<Tally>,
    thread: Option<JoinHandle<()>>,
}

impl<M: Send + 'static> Sender<M> {
    /// `send` does the IO of one message.
    fn spawn(name: &str, mut send: impl FnMut(M) -> Outcome + Send + 'static) -> Self {
        let (tx, rx) = sync_channel::<M>(QUEUE);
        let tally = Arc::new(Tally::default());
        let t = tally.clone();
        let thread = std::thread::Builder::new()
            .name(format!("smg-{name}"))
            .spawn(move || {
                for m in rx {
                    match send(m) {
                        Outcome::Sent(arrived) => t.sent(arrived),
                        Outcome::Failed => {
                            t.dropped.fetch_add(1, Ordering::Relaxed);
                        }
                        Outcome::Other => {}
                    }
                }
            })
            .expect("spawn a stream's sender thread");
        Sender {
            tx: Some(tx),
            tally,
            thread: Some(thread),
        }
    }

    /// Queues `m`; never waits. A full queue drops it (counted).
    fn push(&self, m: M) {
        if let Some(tx) = &self.tx {
            if let Err(TrySendError::Full(_)) = tx.try_send(m) {
                self.tally.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

impl<M: Send + 'static> Drop for Sender<M> {
    /// Sends what is queued, then ends the thread.
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The signal stream's channels, in order: label, unit.
pub fn signal_channels(two_dof: bool) -> Vec<(&'static str, &'static str)> {
    let mut c = vec![("cursor_y", "screen_fraction")];
    if two_dof {
        c.push(("cursor_x", "screen_fraction"));
    }
    c.push(("target_y", "screen_fraction"));
    if two_dof {
        c.push(("target_x", "screen_fraction"));
    }
    c.push(("points_in_use", "count"));
    c.push(("confidence", "fraction"));
    c
}

/// One signal sample as float32, NaN where a value is absent.
pub fn signal_values(s: &TrackedSample, two_dof: bool) -> Vec<f32> {
    let f = |v: Option<f64>| v.map_or(f32::NAN, |v| v as f32);
    let mut v = vec![f(s.cursor_y)];
    if two_dof {
        v.push(f(s.cursor_x));
    }
    v.push(f(s.target_y));
    if two_dof {
        v.push(f(s.target_x));
    }
    v.push(s.points_in_use as f32);
    v.push(f(s.confidence));
    v
}

/// One `events.csv` row as a marker: one line of JSON with the row's
/// session time, kind, step and detail.
pub fn marker(row: &EventRow) -> String {
    serde_json::json!({
        "t_s": row.t_s,
        "kind": row.kind,
        "step": row.step,
        "detail": row.detail,
    })
    .to_string()
}

/// The LSL clock against the monotonic clock: one reading of both.
#[derive(Debug, Clone, Copy)]
struct ClockPair {
    at: Instant,
    lsl_s: f64,
}

impl ClockPair {
    /// The LSL clock at `t`.
    fn lsl_at(&self, t: Instant) -> f64 {
        if t >= self.at {
            self.lsl_s + (t - self.at).as_secs_f64()
        } else {
            self.lsl_s - (self.at - t).as_secs_f64()
        }
    }
}

enum LslMsg {
    Sample(Vec<f32>, Instant),
    Marker(String, Instant),
}

/// The Lab Streaming Layer outlets of a session. See the module docs.
pub struct LslSink {
    sender: Sender<LslMsg>,
    clock: ClockPair,
    two_dof: bool,
}

/// Names of the outlets (what an inlet resolves by `name`).
pub const LSL_SIGNAL_NAME: &str = "smg_control";
pub const LSL_MARKERS_NAME: &str = "smg_markers";

impl LslSink {
    /// Creates the two outlets; with `wait_s > 0`, waits up to that long for
    /// both to have a subscriber (a recorder) before the session goes on.
    pub fn new(lsl: &Lsl, session: &StreamSession, wait_s: f64) -> Result<LslSink, LslError> {
        let meta = vec![
            ("participant".to_string(), session.participant.clone()),
            ("session".to_string(), session.session.clone()),
            (
                "software".to_string(),
                format!("smg {}", env!("CARGO_PKG_VERSION")),
            ),
        ];
        let signal = lsl.stream_info(&lsl::StreamSpec {
            name: LSL_SIGNAL_NAME.into(),
            kind: "Control".into(),
            format: lsl::Format::Float32,
            rate_hz: 30.0,
            channels: signal_channels(session.two_dof)
                .into_iter()
                .map(|(label, unit)| lsl::Channel {
                    label: label.into(),
                    unit: unit.into(),
                    kind: "Control".into(),
                })
                .collect(),
            source_id: session.source_id("control"),
            meta: meta.clone(),
        })?;
        let markers = lsl.stream_info(&lsl::StreamSpec {
            name: LSL_MARKERS_NAME.into(),
            kind: "Markers".into(),
            format: lsl::Format::String,
            rate_hz: lsl::IRREGULAR_RATE,
            channels: Vec::new(),
            source_id: session.source_id("markers"),
            meta,
        })?;
        if wait_s > 0.0 {
            let until = Instant::now() + Duration::from_secs_f64(wait_s);
            signal.wait_for_consumers(wait_s);
            let left = until.saturating_duration_since(Instant::now());
            markers.wait_for_consumers(left.as_secs_f64());
        }
        let clock = ClockPair {
            at: Instant::now(),
            lsl_s: lsl.local_clock(),
        };
        let mut outlets = Outlets { signal, markers };
        let sender = Sender::spawn("lsl", move |m| match m {
            LslMsg::Sample(v, arrived) => {
                if outlets.signal.push_f32(&v, clock.lsl_at(arrived)) {
                    Outcome::Sent(arrived)
                } else {
                    Outcome::Failed
                }
            }
            LslMsg::Marker(s, at) => {
                outlets.markers.push_str(&s, clock.lsl_at(at));
                Outcome::Other
            }
        });
        Ok(LslSink {
            sender,
            clock,
            two_dof: session.two_dof,
        })
    }
}

/// The two outlets, owned by the sender thread.
struct Outlets {
    signal: lsl::Outlet,
    markers: lsl::Outlet,
}

/// How long closing outlets wait for subscribers to take the last samples.
const LINGER: Duration = Duration::from_millis(500);

impl Drop for Outlets {
    /// Gives subscribers (a recorder) a moment to take the last samples
    /// before the outlets go.
    fn drop(&mut self) {
        if self.signal.has_consumers() || self.markers.has_consumers() {
            std::thread::sleep(LINGER);
        }
    }
}

impl RunnerSink for LslSink {
    fn view(&mut self, _view: &View, _frame: Option<&SinkFrame>) {}

    fn sample(&mut self, s: &TrackedSample) {
        self.sender
            .push(LslMsg::Sample(signal_values(s, self.two_dof), s.arrived));
    }

    fn event(&mut self, row: &EventRow) {
        self.sender
            .push(LslMsg::Marker(marker(row), Instant::now()));
    }

    fn clock(&self, at: Instant) -> Option<(String, f64)> {
        Some(("lsl".into(), self.clock.lsl_at(at)))
    }

    fn stats(&mut self) -> Option<SinkStats> {
        Some(self.sender.tally.stats("lsl"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channels_and_values_line_up_with_nan_for_absent() {
        let s = TrackedSample {
            arrived: Instant::now(),
            t_s: 1.0,
            cursor_y: Some(0.25),
            cursor_x: Some(0.75),
            target_y: None,
            target_x: None,
            points_in_use: 7,
            confidence: Some(0.5),
        };
        for two in [false, true] {
            assert_eq!(signal_channels(two).len(), signal_values(&s, two).len());
        }
        let v = signal_values(&s, true);
        assert_eq!(&v[..2], &[0.25, 0.75]);
        assert!(v[2].is_nan() && v[3].is_nan());
        assert_eq!(&v[4..], &[7.0, 0.5]);
        let v = signal_values(&s, false);
        assert_eq!(v[0], 0.25);
        assert!(v[1].is_nan());
        assert_eq!(&v[2..], &[7.0, 0.5]);
    }

    #[test]
    fn a_full_queue_drops_and_counts_and_never_waits() {
        let (gate_tx, gate_rx) = std::sync::mpsc::channel::<()>();
        let gate = Mutex::new(gate_rx);
        let s = Sender::spawn("test", move |_: u32| {
            let _ = gate.lock().unwrap().recv();
            Outcome::Sent(Instant::now())
        });
        let t = Instant::now();
        for i in 0..(QUEUE as u32 + 50) {
            s.push(i);
        }
        // The thread holds one message; the queue the next QUEUE.
        let dropped = s.tally.dropped.load(Ordering::Relaxed);
        assert!((49..=50).contains(&dropped), "dropped {dropped}");
        assert!(t.elapsed() < Duration::from_secs(5));
        drop(gate_tx);
        let tally = s.tally.clone();
        drop(s);
        assert_eq!(
            tally.sent.load(Ordering::Relaxed) + dropped,
            QUEUE as u64 + 50
        );
    }

    #[test]
    fn markers_are_one_json_line_with_the_row() {
        let row = EventRow::new(
            crate::session::records::Stamp {
                t_s: 1.5,
                wall: chrono::Utc::now(),
            },
            crate::session::records::EventKind::TrialStart,
            "t1",
            "a \"file\".csv",
        );
        let m = marker(&row);
        assert!(!m.contains('\n'));
        let v: serde_json::Value = serde_json::from_str(&m).unwrap();
        assert_eq!(v["kind"], "trial_start");
        assert_eq!(v["step"], "t1");
        assert_eq!(v["detail"], "a \"file\".csv");
        assert_eq!(v["t_s"], 1.5);
    }
}
