//! `smg source check URI`: connect to a frame source as a session would and
//! say, before a participant sits down, whether it delivers: a line per
//! second on stderr while it runs, then the figures of
//! `crate::frames::check` on stdout and, last, `source=ok|degraded|failed
//! reason="..."`. Argument parsing and printing only: the reading is
//! `crate::frames::live_check`, the statistics `crate::frames::check`.
//! See docs/scanner.md.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Args, Subcommand};

use crate::frames::check::Verdict;
use crate::frames::live_check::LiveCheck;
use crate::frames::{Roi, SourceUri};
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

fn check(a: CheckArgs) -> anyhow::Result<ExitCode> {
    let uri = SourceUri::parse(&a.uri)?;
    let expected_hz = match &a.protocol {
        Some(p) => Protocol::from_file(p)?.frame_rate_hz(),
        None => DEFAULT_FRAME_RATE_HZ,
    };
    println!("source: {uri}");
    let start = Instant::now();
    let mut c = LiveCheck::start(
        &uri,
        a.roi,
        expected_hz,
        Duration::from_secs_f64(a.stall_timeout),
    )
    .stop_after(a.frames);
    let deadline = start + Duration::from_secs_f64(a.seconds);
    let mut next_report = start + Duration::from_secs(1);
    let mut last_reported = 0u64;
    loop {
        let now = Instant::now();
        if now >= deadline || a.frames.is_some_and(|n| c.frames() >= n) {
            break;
        }
        if now >= next_report {
            let f = c.figures();
            eprintln!(
                "t={:.0} s +{} {}",
                c.elapsed_s(),
                f.frames - last_reported,
                f.summary_line()
            );
            last_reported = f.frames;
            next_report += Duration::from_secs(1);
            continue;
        }
        // Short polls, so --frames N stops close to the N-th frame.
        let wait = (next_report.min(deadline) - now).min(Duration::from_millis(5));
        if !c.poll(wait) {
            break;
        }
    }
    // A reading thread blocked in a read ends with the process.
    Ok(finish(&c))
}

/// Prints the report and the verdict line; the exit code.
fn finish(c: &LiveCheck) -> ExitCode {
    if let Some((sx, sy)) = c.spacing_mm() {
        println!("spacing: {sx:.4} x {sy:.4} mm/px (columns x rows)");
    }
    if let Some(s) = c.igtl_status() {
        if let Some(m) = &s.last_image {
            println!("device: {}", m.device_name);
        }
        println!("decoded: {}", s.stats);
    }
    for line in c.figures().report_lines() {
        println!("{line}");
    }
    let verdict = c.verdict();
    println!("{verdict}");
    match verdict {
        Verdict::Ok => ExitCode::SUCCESS,
        Verdict::Degraded(_) => ExitCode::from(3),
        Verdict::Failed(_) => ExitCode::from(1),
    }
}
