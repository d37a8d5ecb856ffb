//! A source check running live: opens a source as a session would, reads it
//! on a thread of its own, stamps each frame's arrival on the monotonic
//! clock there, and keeps the tally of `check` (pure statistics) for
//! whoever polls it: `smg source check` prints it, and a setup screen can
//! draw `figures()` while the investigator fills in the form.
//!
//! The IO half of the check: opening (an `igtl://` source with the
//! session's stall timeout), the wall clock against the sender's
//! OpenIGTLink timestamp, pacing files and the phantom at their own frame
//! times (a live source paces itself). No statistics are computed here.

use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use opencv::prelude::*;

use super::check::{Arrival, Ending, Figures, SourceCheck, Verdict};
use super::igtl::{IgtlConfig, IgtlSource, IgtlStatus};
use super::{FaultKind, FrameSource, Roi, SourceEvent, SourceUri};

/// What the reading thread sends.
enum Event {
    Frame(Arrival),
    Spacing(f64, f64),
    Bad,
    End(Ending),
}

/// A check in progress (or finished: `ended()`).
pub struct LiveCheck {
    rx: Option<Receiver<Event>>,
    tally: SourceCheck,
    start: Instant,
    live: bool,
    status: Option<Arc<Mutex<IgtlStatus>>>,
    spacing_mm: Option<(f64, f64)>,
    /// Frames after which `poll` reads nothing more (`stop_after`).
    limit: Option<u64>,
}

impl LiveCheck {
    /// Stops taking events once `n` frames have arrived: a sender that
    /// closes right after its last frame (both read in one `poll`) then
    /// ends a check asked for `n` frames as done, not as lost.
    pub fn stop_after(mut self, n: Option<u64>) -> Self {
        self.limit = n;
        self
    }

    /// Opens `uri` and starts reading. A source that cannot be opened is a
    /// check that has already ended, `failed` with the reason.
    pub fn start(
        uri: &SourceUri,
        roi: Option<Roi>,
        expected_hz: f64,
        stall_timeout: Duration,
    ) -> LiveCheck {
        let live = matches!(uri, SourceUri::Igtl { .. } | SourceUri::Capture(_));
        let mut status = None;
        let opened: Result<Box<dyn FrameSource>, String> = match uri {
            SourceUri::Igtl { host, port } => {
                let cfg = IgtlConfig {
                    stall_timeout,
                    ..IgtlConfig::default()
                };
                IgtlSource::connect(host, *port, cfg)
                    .map(|s| {
                        status = Some(s.status_handle());
                        Box::new(s) as Box<dyn FrameSource>
                    })
                    .map_err(|e| e.to_string())
            }
            other => super::open(other).map_err(|e| e.to_string()),
        };
        let mut tally = SourceCheck::new(expected_hz);
        let start = Instant::now();
        let rx = match opened {
            Ok(source) => {
                let (tx, rx) = mpsc::channel();
                let thread_status = status.clone();
                let spawned = std::thread::Builder::new()
                    .name("source-check".into())
                    .spawn(move || read(source, start, !live, roi, thread_status, tx));
                match spawned {
                    Ok(_) => Some(rx),
                    Err(e) => {
                        tally.end(Ending::Lost(format!(
                            "cannot start the reading thread: {e}"
                        )));
                        None
                    }
                }
            }
            Err(why) => {
                tally.end(Ending::Lost(why));
                None
            }
        };
        LiveCheck {
            rx,
            tally,
            start,
            live,
            status,
            spacing_mm: None,
            limit: None,
        }
    }

    /// A check that has already ended, `failed` with `why` (a caller that
    /// could not even start one).
    pub fn failed(expected_hz: f64, why: String) -> LiveCheck {
        let mut tally = SourceCheck::new(expected_hz);
        tally.end(Ending::Lost(why));
        LiveCheck {
            rx: None,
            tally,
            start: Instant::now(),
            live: true,
            status: None,
            spacing_mm: None,
            limit: None,
        }
    }

    /// Takes what has arrived, waiting up to `wait` for the first event.
    /// False once the source has ended (nothing more will come).
    pub fn poll(&mut self, wait: Duration) -> bool {
        let Some(rx) = &self.rx else {
            return false;
        };
        let mut timeout = wait;
        loop {
            match rx.recv_timeout(timeout) {
                Ok(Event::Frame(a)) => {
                    self.tally.frame(&a);
                    if self.limit.is_some_and(|n| self.tally.frames() >= n) {
                        return true;
                    }
                }
                Ok(Event::Spacing(x, y)) => self.spacing_mm = Some((x, y)),
                Ok(Event::Bad) => self.tally.bad_frame(),
                Ok(Event::End(e)) => {
                    self.tally.end(e);
                    self.rx = None;
                    return false;
                }
                Err(RecvTimeoutError::Timeout) => return true,
                Err(RecvTimeoutError::Disconnected) => {
                    self.rx = None;
                    return false;
                }
            }
            timeout = Duration::ZERO;
        }
    }

    pub fn ended(&self) -> bool {
        self.rx.is_none()
    }
    pub fn elapsed_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }
    pub fn frames(&self) -> u64 {
        self.tally.frames()
    }
    pub fn figures(&self) -> Figures {
        self.tally.figures()
    }
    /// Whether a source that ends should have gone on (igtl, capture).
    pub fn live(&self) -> bool {
        self.live
    }
    pub fn verdict(&self) -> Verdict {
        self.tally.figures().verdict(self.live)
    }
    /// Pixel spacing of the first frame, mm per px (columns, rows), where
    /// the source says it (OpenIGTLink).
    pub fn spacing_mm(&self) -> Option<(f64, f64)> {
        self.spacing_mm
    }
    /// The OpenIGTLink counters and last image header, for `igtl://`.
    pub fn igtl_status(&self) -> Option<IgtlStatus> {
        self.status
            .as_ref()
            .map(|s| s.lock().map(|s| s.clone()).unwrap_or_default())
    }
}

/// The reading thread: every event of the source, stamped on arrival. It
/// ends with the source, or when nobody listens any more (at its next
/// event; a read blocked on a silent sender ends at the stall timeout).
fn read(
    mut source: Box<dyn FrameSource>,
    start: Instant,
    pace: bool,
    roi: Option<Roi>,
    status: Option<Arc<Mutex<IgtlStatus>>>,
    tx: mpsc::Sender<Event>,
) {
    let mut first_t: Option<f64> = None;
    let mut spacing_sent = false;
    loop {
        let ev = match source.next_event() {
            SourceEvent::Frame(f) => {
                if pace {
                    let t0 = *first_t.get_or_insert(f.t_s);
                    let due = start + Duration::from_secs_f64((f.t_s - t0).max(0.0));
                    if let Some(wait) = due.checked_duration_since(Instant::now()) {
                        std::thread::sleep(wait);
                    }
                }
                let t_s = start.elapsed().as_secs_f64();
                let wall = SystemTime::now()
                    .duration_since(UNIX_EPOCH)
                    .map_or(0.0, |d| d.as_secs_f64());
                let (w, h) = (f.image.cols(), f.image.rows());
                let meta = status
                    .as_ref()
                    .and_then(|s| s.lock().ok().and_then(|s| s.last_image.clone()));
                let pixel = match &meta {
                    Some(m) => m.scalar.to_string(),
                    None => opencv::core::type_to_string(f.image.typ())
                        .unwrap_or_else(|_| format!("type {}", f.image.typ())),
                };
                if !spacing_sent {
                    spacing_sent = true;
                    if let Some((sx, sy)) = source.spacing_mm() {
                        let _ = tx.send(Event::Spacing(sx, sy));
                    }
                }
                if let Some(r) = roi {
                    if let Err(why) = r.check_inside(w, h) {
                        let _ = tx.send(Event::End(Ending::Config(why)));
                        return;
                    }
                }
                Event::Frame(Arrival {
                    t_s,
                    width: w as u32,
                    height: h as u32,
                    pixel,
                    sender_lag_s: meta.and_then(|m| m.timestamp_s).map(|ts| wall - ts),
                })
            }
            SourceEvent::Fault(f) => match f.kind {
                FaultKind::BadFrame => Event::Bad,
                FaultKind::Disconnected => Event::End(Ending::Lost(f.message)),
                FaultKind::Config => Event::End(Ending::Config(f.message)),
            },
            SourceEvent::End => {
                let why = status
                    .as_ref()
                    .and_then(|s| s.lock().ok().and_then(|s| s.ended.clone()));
                Event::End(match why {
                    Some(why) => Ending::Lost(why),
                    None => Ending::Finished,
                })
            }
        };
        let last = matches!(ev, Event::End(_));
        if tx.send(ev).is_err() || last {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_phantom_is_read_to_its_end_and_a_refused_connection_has_ended_failed() {
        let uri = SourceUri::parse("synthetic:frames=12,size=64x64").unwrap();
        let mut c = LiveCheck::start(&uri, None, 30.0, Duration::from_secs(5));
        while c.poll(Duration::from_millis(50)) {}
        assert!(c.ended());
        let f = c.figures();
        assert_eq!((f.frames, f.size), (12, Some((64, 64))));
        assert_eq!(f.ending, Ending::Finished);
        // Paced at its 30 Hz: 11 intervals take about 11/30 s (unpaced, a
        // few ms); the first arrival may be seen late on a busy machine.
        assert!(f.span_s >= 0.8 * 11.0 / 30.0, "{}", f.span_s);
        assert_eq!(c.verdict(), Verdict::Ok);

        // Port 1 on loopback: nothing listens there.
        let uri = SourceUri::parse("igtl://127.0.0.1:1").unwrap();
        let c = LiveCheck::start(&uri, None, 30.0, Duration::from_secs(5));
        assert!(c.ended());
        let v = c.verdict();
        assert_eq!(v.word(), "failed");
        assert!(
            v.reason()
                .starts_with("no frame received: igtl://127.0.0.1:1: cannot connect"),
            "{v}"
        );
    }
}
