//! `smg source check URI`: connect to a frame source as a session would and
//! say, before a participant sits down, whether it delivers: a line per
//! second on stderr while it runs, then the figures of
//! `crate::frames::check` on stdout and, last, `source=ok|degraded|failed
//! reason="..."`.
//!
//! This module is the IO around those statistics: it opens the source (an
//! `igtl://` source with the session's timeouts, so a stall is found the
//! way a session finds it), reads it on a thread of its own and stamps each
//! frame's arrival on the monotonic clock there, compares the sender's
//! OpenIGTLink timestamp with the wall clock, and paces files and the
//! phantom at their own frame times (a live source paces itself). The
//! numbers and the verdict are not computed here. See docs/scanner.md.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use clap::{Args, Subcommand};
use opencv::prelude::*;

use crate::frames::check::{Arrival, Ending, SourceCheck, Verdict};
use crate::frames::igtl::{IgtlConfig, IgtlSource, IgtlStatus};
use crate::frames::{self, FaultKind, FrameSource, Roi, SourceEvent, SourceUri};
use crate::protocol::{Protocol, DEFAULT_FRAME_RATE_HZ};

#[derive(Debug, Subcommand)]
pub enum SourceCommand {
    /// Check a source before a session: rate, jitter, gaps, frame size,
    /// rejections; ends with `source=ok|degraded|failed reason="..."`
    /// (exit 0 ok, 3 degraded, 1 failed).
    Check(CheckArgs),
}

#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Frame source URI (igtl://HOST[:PORT], video:PATH, capture:N, synthetic).
    pub uri: String,
    /// Region of interest a session would crop, checked against the frame.
    #[arg(long, value_name = "X,Y,W,H", value_parser = Roi::parse)]
    pub roi: Option<Roi>,
    /// How long to listen, in seconds.
    #[arg(long, default_value_t = 10.0, value_parser = positive_seconds)]
    pub seconds: f64,
    /// Stop after this many frames (before --seconds if it comes first).
    #[arg(long, value_name = "N")]
    pub frames: Option<u64>,
    /// The study script whose `frame_rate_hz` the source must deliver
    /// (default 30 Hz, the paper's).
    #[arg(long, value_name = "FILE")]
    pub protocol: Option<PathBuf>,
    /// igtl://: no byte for this long is a stalled sender, as in a session.
    #[arg(long, value_name = "S", default_value_t = 5.0, value_parser = positive_seconds)]
    pub stall_timeout: f64,
}

fn positive_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 86_400.0 => Ok(v),
        _ => Err(format!("{s:?} is not a number of seconds from 0 to 86400")),
    }
}

pub fn run(c: SourceCommand) -> anyhow::Result<ExitCode> {
    match c {
        SourceCommand::Check(a) => check(a),
    }
}

/// What the reading thread sends.
enum Event {
    Frame(Arrival),
    Bad,
    End(Ending),
}

fn check(a: CheckArgs) -> anyhow::Result<ExitCode> {
    let uri = SourceUri::parse(&a.uri)?;
    let expected_hz = match &a.protocol {
        Some(p) => Protocol::from_file(p)?.frame_rate_hz(),
        None => DEFAULT_FRAME_RATE_HZ,
    };
    let live = matches!(uri, SourceUri::Igtl { .. } | SourceUri::Capture(_));
    let mut status: Option<Arc<Mutex<IgtlStatus>>> = None;
    let opened: Result<Box<dyn FrameSource>, String> = match &uri {
        SourceUri::Igtl { host, port } => {
            let cfg = IgtlConfig {
                stall_timeout: Duration::from_secs_f64(a.stall_timeout),
                ..IgtlConfig::default()
            };
            IgtlSource::connect(host, *port, cfg)
                .map(|s| {
                    status = Some(s.status_handle());
                    Box::new(s) as Box<dyn FrameSource>
                })
                .map_err(|e| e.to_string())
        }
        other => frames::open(other).map_err(|e| e.to_string()),
    };
    println!("source: {uri}");
    let mut tally = SourceCheck::new(expected_hz);
    let source = match opened {
        Ok(s) => s,
        Err(why) => {
            tally.end(Ending::Lost(why));
            return Ok(finish(&tally, live, None));
        }
    };
    let (tx, rx) = mpsc::channel();
    let start = Instant::now();
    let pace = !live;
    let roi = a.roi;
    let thread_status = status.clone();
    std::thread::Builder::new()
        .name("source-check".into())
        .spawn(move || read(source, start, pace, roi, thread_status, tx))?;

    let deadline = start + Duration::from_secs_f64(a.seconds);
    let mut next_report = start + Duration::from_secs(1);
    let mut last_reported = 0u64;
    loop {
        let now = Instant::now();
        if now >= deadline || a.frames.is_some_and(|n| tally.frames() >= n) {
            break;
        }
        if now >= next_report {
            let f = tally.figures();
            eprintln!(
                "t={:.0} s +{} {}",
                start.elapsed().as_secs_f64(),
                f.frames - last_reported,
                f.summary_line()
            );
            last_reported = f.frames;
            next_report += Duration::from_secs(1);
            continue;
        }
        match rx.recv_timeout(next_report.min(deadline) - now) {
            Ok(Event::Frame(arr)) => tally.frame(&arr),
            Ok(Event::Bad) => tally.bad_frame(),
            Ok(Event::End(e)) => {
                tally.end(e);
                break;
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
    }
    // The reading thread may be blocked in a read; it ends with the process.
    let meta = status.map(|s| s.lock().map(|s| s.clone()).unwrap_or_default());
    Ok(finish(&tally, live, meta))
}

/// Prints the report and the verdict line; the exit code.
fn finish(tally: &SourceCheck, live: bool, igtl: Option<IgtlStatus>) -> ExitCode {
    let f = tally.figures();
    if let Some(s) = &igtl {
        if let Some(m) = &s.last_image {
            println!("device: {}", m.device_name);
        }
        println!("decoded: {}", s.stats);
    }
    for line in f.report_lines() {
        println!("{line}");
    }
    let verdict = f.verdict(live);
    println!("{verdict}");
    match verdict {
        Verdict::Ok => ExitCode::SUCCESS,
        Verdict::Degraded(_) => ExitCode::from(3),
        Verdict::Failed(_) => ExitCode::from(1),
    }
}

/// The reading thread: every event of the source, stamped on arrival.
fn read(
    mut source: Box<dyn FrameSource>,
    start: Instant,
    pace: bool,
    roi: Option<Roi>,
    status: Option<Arc<Mutex<IgtlStatus>>>,
    tx: mpsc::Sender<Event>,
) {
    let mut first_t: Option<f64> = None;
    let mut spacing_said = false;
    loop {
        let ev = match source.next_event() {
            SourceEvent::Frame(f) => {
                if pace {
                    // Files and the phantom at their own frame times.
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
                if !spacing_said {
                    spacing_said = true;
                    if let Some((sx, sy)) = source.spacing_mm() {
                        println!("spacing: {sx:.4} x {sy:.4} mm/px (columns x rows)");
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
