//! The statistics of `smg source check`: what a stream of frames looked like
//! at the receiving end (count, rate, inter-arrival median and 99th
//! percentile, gaps, frame size and pixel type, rejected frames, the time
//! from the sender's timestamp to arrival) and the verdict
//! `ok | degraded | failed` with its reason.
//!
//! Pure: arrival times, sizes and timestamps are handed in as numbers by the
//! caller (`crate::cli::source` reads the source and the clocks); nothing
//! here does IO or reads a clock, so every figure and verdict is unit-tested
//! on made-up arrival sequences. The same `Figures` are what `smg run`'s
//! setup screen is meant to show (see docs/scanner.md).

use std::fmt;

/// An inter-arrival longer than this many times the median is a gap.
pub const GAP_FACTOR: f64 = 3.0;
/// A gap this long (s) or longer degrades the source: at 30 Hz it is 7
/// frames missing, a jump the tracker sees as fast motion. Shorter gaps are
/// counted and reported but not held against the source (a busy sender PC
/// drops a frame now and then).
pub const GAP_DEGRADES_S: f64 = 0.25;
/// A rate below this fraction of the expected one is `degraded`.
pub const RATE_TOLERANCE: f64 = 0.95;
/// A sender-to-arrival time outside this range (s) is taken for two clocks
/// that disagree, not for a latency, and is not reported as one.
pub const PLAUSIBLE_LAG_S: std::ops::Range<f64> = -0.05..60.0;

/// A frame-size change: the frame number (from 1) of the first frame at
/// the new size, the old size and the new (width, height).
pub type SizeChange = (u64, (u32, u32), (u32, u32));

/// One frame as it arrived.
#[derive(Debug, Clone, PartialEq)]
pub struct Arrival {
    /// Seconds on the receiver's monotonic clock since the check started.
    pub t_s: f64,
    /// Raw frame size as sent (before any ROI or resize).
    pub width: u32,
    pub height: u32,
    /// Pixel type as sent: `uint8`, `int16`, `8UC3`, ...
    pub pixel: String,
    /// Receiver's wall clock minus the sender's timestamp (s), where the
    /// sender stamps frames with wall-clock time (OpenIGTLink); None otherwise.
    pub sender_lag_s: Option<f64>,
}

/// How the stream ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Ending {
    /// Still running (a live report) or stopped by the check's own limit
    /// (`--seconds`, `--frames`).
    Running,
    /// The source said it has no more frames: the end of a file or of a
    /// finite phantom. Normal for files, not for a live sender.
    Finished,
    /// The connection is gone (the sender hung up, stalled, lost framing):
    /// a session would lose its source here.
    Lost(String),
    /// The source cannot work as configured (ROI outside the frame, ...).
    Config(String),
}

/// The running tally of a check.
#[derive(Debug, Clone)]
pub struct SourceCheck {
    expected_hz: f64,
    arrivals: Vec<f64>,
    lags: Vec<f64>,
    implausible_lags: u64,
    first_size: Option<(u32, u32)>,
    last_size: Option<(u32, u32)>,
    /// (frame number from 1, old size, new size) of each change.
    size_changes: Vec<SizeChange>,
    pixel: Option<String>,
    bad_frames: u64,
    ending: Ending,
}

/// Everything a check reports, at any moment.
#[derive(Debug, Clone, PartialEq)]
pub struct Figures {
    pub expected_hz: f64,
    pub frames: u64,
    /// First to last arrival, s.
    pub span_s: f64,
    /// Frames delivered per second: `(frames - 1) / span_s`.
    pub rate_hz: Option<f64>,
    /// Inter-arrival median and 99th percentile (nearest rank), ms.
    pub interval_median_ms: Option<f64>,
    pub interval_p99_ms: Option<f64>,
    /// Inter-arrivals over `GAP_FACTOR` x the median: count, longest (ms).
    pub gaps: u64,
    pub longest_gap_ms: Option<f64>,
    /// Size of the first frame, and every change after it.
    pub size: Option<(u32, u32)>,
    pub size_changes: Vec<SizeChange>,
    pub pixel: Option<String>,
    /// Frames the source had to reject (decode, CRC, ...).
    pub bad_frames: u64,
    /// Sender timestamp to arrival, median and 99th percentile (ms), over the
    /// frames whose lag was plausible; and how many were not.
    pub lag_median_ms: Option<f64>,
    pub lag_p99_ms: Option<f64>,
    pub lag_frames: u64,
    pub implausible_lags: u64,
    pub ending: Ending,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    Ok,
    Degraded(String),
    Failed(String),
}

impl Verdict {
    pub fn word(&self) -> &'static str {
        match self {
            Verdict::Ok => "ok",
            Verdict::Degraded(_) => "degraded",
            Verdict::Failed(_) => "failed",
        }
    }
    pub fn reason(&self) -> &str {
        match self {
            Verdict::Ok => "",
            Verdict::Degraded(r) | Verdict::Failed(r) => r,
        }
    }
}

impl fmt::Display for Verdict {
    /// The last line of `smg source check`: `source=ok reason=""`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let reason = self.reason().replace('\\', "\\\\").replace('"', "\\\"");
        write!(f, "source={} reason=\"{reason}\"", self.word())
    }
}

impl SourceCheck {
    /// A check expecting `expected_hz` frames per second (the protocol's).
    pub fn new(expected_hz: f64) -> Self {
        SourceCheck {
            expected_hz,
            arrivals: Vec::new(),
            lags: Vec::new(),
            implausible_lags: 0,
            first_size: None,
            last_size: None,
            size_changes: Vec::new(),
            pixel: None,
            bad_frames: 0,
            ending: Ending::Running,
        }
    }

    pub fn frame(&mut self, a: &Arrival) {
        self.arrivals.push(a.t_s);
        let size = (a.width, a.height);
        match self.last_size {
            None => self.first_size = Some(size),
            Some(prev) if prev != size => {
                self.size_changes
                    .push((self.arrivals.len() as u64, prev, size))
            }
            Some(_) => {}
        }
        self.last_size = Some(size);
        if self.pixel.is_none() {
            self.pixel = Some(a.pixel.clone());
        }
        match a.sender_lag_s {
            Some(l) if PLAUSIBLE_LAG_S.contains(&l) => self.lags.push(l),
            Some(_) => self.implausible_lags += 1,
            None => {}
        }
    }

    /// A frame the source rejected (decode error, CRC mismatch, bad frame).
    pub fn bad_frame(&mut self) {
        self.bad_frames += 1;
    }

    pub fn end(&mut self, ending: Ending) {
        self.ending = ending;
    }

    pub fn frames(&self) -> u64 {
        self.arrivals.len() as u64
    }

    pub fn figures(&self) -> Figures {
        let n = self.arrivals.len();
        let span_s = match (self.arrivals.first(), self.arrivals.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        };
        let mut intervals: Vec<f64> = self.arrivals.windows(2).map(|w| w[1] - w[0]).collect();
        intervals.sort_by(f64::total_cmp);
        let median = percentile(&intervals, 0.5);
        let (gaps, longest) = match median {
            Some(m) => {
                let over: Vec<f64> = intervals
                    .iter()
                    .copied()
                    .filter(|&d| d > GAP_FACTOR * m)
                    .collect();
                (over.len() as u64, over.last().copied())
            }
            None => (0, None),
        };
        let mut lags = self.lags.clone();
        lags.sort_by(f64::total_cmp);
        let ms = |v: Option<f64>| v.map(|s| s * 1000.0);
        Figures {
            expected_hz: self.expected_hz,
            frames: n as u64,
            span_s,
            rate_hz: (n >= 2 && span_s > 0.0).then(|| (n - 1) as f64 / span_s),
            interval_median_ms: ms(median),
            interval_p99_ms: ms(percentile(&intervals, 0.99)),
            gaps,
            longest_gap_ms: ms(longest),
            size: self.first_size,
            size_changes: self.size_changes.clone(),
            pixel: self.pixel.clone(),
            bad_frames: self.bad_frames,
            lag_median_ms: ms(percentile(&lags, 0.5)),
            lag_p99_ms: ms(percentile(&lags, 0.99)),
            lag_frames: lags.len() as u64,
            implausible_lags: self.implausible_lags,
            ending: self.ending.clone(),
        }
    }
}

/// Nearest-rank percentile of sorted values (`q` in 0..=1).
pub fn percentile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    Some(sorted[rank.clamp(1, sorted.len()) - 1])
}

impl Figures {
    /// The verdict, first reason that applies: `failed` for no frames, a
    /// lost connection, a configuration fault or a size change; `degraded`
    /// for a rate under `RATE_TOLERANCE` x the expected one,
    /// a gap of `GAP_DEGRADES_S` or more, or rejected frames; `ok`
    /// otherwise. `live` says whether a source that
    /// finished (end of file) should have gone on (a live sender).
    pub fn verdict(&self, live: bool) -> Verdict {
        use Verdict::*;
        match &self.ending {
            Ending::Config(why) => return Failed(why.clone()),
            Ending::Lost(why) if self.frames == 0 => {
                return Failed(format!("no frame received: {why}"));
            }
            Ending::Lost(why) => {
                return Failed(format!("after {} frames: {why}", self.frames));
            }
            Ending::Finished if live => {
                return Failed(format!(
                    "the source ended after {} frames; a live source should not",
                    self.frames
                ))
            }
            _ => {}
        }
        if self.frames == 0 {
            return Failed("no frame received".into());
        }
        if let Some((at, from, to)) = self.size_changes.first() {
            return Failed(format!(
                "frame size changed from {}x{} to {}x{} at frame {at} ({} change(s)); a session \
                 cannot track across it",
                from.0,
                from.1,
                to.0,
                to.1,
                self.size_changes.len()
            ));
        }
        let mut why = Vec::new();
        match self.rate_hz {
            Some(r) if r < RATE_TOLERANCE * self.expected_hz => why.push(format!(
                "{r:.1} Hz delivered, below the protocol's {:.0} Hz",
                self.expected_hz
            )),
            None => why.push(format!(
                "only {} frame(s): no rate to compare with the protocol's {:.0} Hz",
                self.frames, self.expected_hz
            )),
            Some(_) => {}
        }
        match self.longest_gap_ms {
            Some(l) if l >= GAP_DEGRADES_S * 1000.0 => why.push(format!(
                "{} gap(s) over {GAP_FACTOR:.0}x the median interval, longest {l:.0} ms",
                self.gaps,
            )),
            _ => {}
        }
        if self.bad_frames > 0 {
            why.push(format!("{} frame(s) rejected", self.bad_frames));
        }
        if why.is_empty() {
            Ok
        } else {
            Degraded(why.join("; "))
        }
    }

    /// One line for the live report and the setup screen.
    pub fn summary_line(&self) -> String {
        let f1 = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.1}"));
        let mut s = format!(
            "frames={} rate={} Hz interval median={} p99={} ms gaps={}",
            self.frames,
            f1(self.rate_hz),
            f1(self.interval_median_ms),
            f1(self.interval_p99_ms),
            self.gaps,
        );
        if let Some(l) = self.longest_gap_ms {
            s.push_str(&format!(" longest={l:.0} ms"));
        }
        s.push_str(&format!(" rejected={}", self.bad_frames));
        s
    }

    /// The final report, one `key: value` line each (before the verdict).
    pub fn report_lines(&self) -> Vec<String> {
        let f1 = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.1}"));
        let mut v = vec![
            format!("frames: {} in {:.2} s", self.frames, self.span_s),
            format!(
                "rate: {} Hz (protocol {:.0} Hz)",
                f1(self.rate_hz),
                self.expected_hz
            ),
            format!(
                "interval: median {} ms, p99 {} ms",
                f1(self.interval_median_ms),
                f1(self.interval_p99_ms)
            ),
            format!(
                "gaps: {} (over {GAP_FACTOR:.0}x the median), longest {} ms",
                self.gaps,
                f1(self.longest_gap_ms)
            ),
        ];
        v.push(match self.size {
            Some((w, h)) => format!(
                "frame: {w}x{h} {}{}",
                self.pixel.as_deref().unwrap_or("?"),
                if self.size_changes.is_empty() {
                    String::new()
                } else {
                    format!(", {} size change(s)", self.size_changes.len())
                }
            ),
            None => "frame: -".into(),
        });
        v.push(format!("rejected: {}", self.bad_frames));
        v.push(if self.lag_frames > 0 {
            format!(
                "sender timestamp to arrival: median {} ms, p99 {} ms over {} frames{}",
                f1(self.lag_median_ms),
                f1(self.lag_p99_ms),
                self.lag_frames,
                if self.implausible_lags > 0 {
                    format!(" ({} implausible, clocks disagree?)", self.implausible_lags)
                } else {
                    String::new()
                }
            )
        } else if self.implausible_lags > 0 {
            format!(
                "sender timestamp to arrival: not measured, the sender's clock and ours disagree \
                 ({} frames out of {:.2}..{:.0} s)",
                self.implausible_lags, PLAUSIBLE_LAG_S.start, PLAUSIBLE_LAG_S.end
            )
        } else {
            "sender timestamp to arrival: not measured (the source does not stamp frames)".into()
        });
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arrival(t_s: f64) -> Arrival {
        Arrival {
            t_s,
            width: 512,
            height: 512,
            pixel: "uint8".into(),
            sender_lag_s: None,
        }
    }

    fn feed(times: impl IntoIterator<Item = f64>) -> SourceCheck {
        let mut c = SourceCheck::new(30.0);
        for t in times {
            c.frame(&arrival(t));
        }
        c
    }

    #[test]
    fn a_steady_30_hz_stream_is_ok_with_its_rate_and_interval() {
        let f = feed((0..91).map(|i| i as f64 / 30.0)).figures();
        assert_eq!(f.frames, 91);
        assert!((f.rate_hz.unwrap() - 30.0).abs() < 1e-9);
        assert!((f.interval_median_ms.unwrap() - 33.333).abs() < 1e-2);
        assert_eq!(f.gaps, 0);
        assert_eq!(f.size, Some((512, 512)));
        assert_eq!(f.verdict(true), Verdict::Ok);
    }

    #[test]
    fn a_slow_stream_is_degraded_naming_both_rates() {
        let f = feed((0..50).map(|i| i as f64 / 25.0)).figures();
        let v = f.verdict(true);
        assert_eq!(v.word(), "degraded");
        assert!(
            v.reason()
                .contains("25.0 Hz delivered, below the protocol's 30 Hz"),
            "{v}"
        );
        // 29 Hz is within the 5 % tolerance.
        let f = feed((0..59).map(|i| i as f64 / 29.0)).figures();
        assert_eq!(f.verdict(true), Verdict::Ok);
    }

    #[test]
    fn a_stall_that_recovers_is_a_gap_with_its_length() {
        let mut times: Vec<f64> = (0..30).map(|i| i as f64 / 30.0).collect();
        times.extend((0..30).map(|i| 1.0 + 0.5 + i as f64 / 30.0));
        let f = feed(times).figures();
        assert_eq!(f.gaps, 1);
        let longest = f.longest_gap_ms.unwrap();
        assert!(
            (longest - (1500.0 - 29000.0 / 30.0)).abs() < 1e-6,
            "{longest}"
        );
        // p99 of 59 intervals (nearest rank 59) is the gap itself.
        assert!((f.interval_p99_ms.unwrap() - longest).abs() < 1e-9);
        let v = f.verdict(true);
        assert_eq!(v.word(), "degraded");
        assert!(v.reason().contains("1 gap(s)"), "{v}");
        // A 100 ms hiccup is a gap, reported, but not held against the source.
        let mut times: Vec<f64> = (0..30).map(|i| i as f64 / 30.0).collect();
        times.extend((0..30).map(|i| 1.1 + i as f64 / 30.0));
        let f = feed(times).figures();
        assert_eq!(f.gaps, 1);
        assert_eq!(f.verdict(true), Verdict::Ok);
    }

    #[test]
    fn lost_connection_no_frames_end_of_live_source_and_size_change_fail() {
        let mut c = feed((0..10).map(|i| i as f64 / 30.0));
        c.end(Ending::Lost("the sender closed the connection".into()));
        let v = c.figures().verdict(true);
        assert_eq!(
            v,
            Verdict::Failed("after 10 frames: the sender closed the connection".into())
        );
        assert_eq!(
            SourceCheck::new(30.0).figures().verdict(true),
            Verdict::Failed("no frame received".into())
        );
        let mut c = feed((0..10).map(|i| i as f64 / 30.0));
        c.end(Ending::Finished);
        assert_eq!(c.figures().verdict(true).word(), "failed");
        // A file that ends is normal.
        let mut c = feed((0..61).map(|i| i as f64 / 30.0));
        c.end(Ending::Finished);
        assert_eq!(c.figures().verdict(false), Verdict::Ok);

        let mut c = feed((0..5).map(|i| i as f64 / 30.0));
        c.frame(&Arrival {
            width: 256,
            ..arrival(0.2)
        });
        let f = c.figures();
        assert_eq!(f.size_changes, vec![(6, (512, 512), (256, 512))]);
        let v = f.verdict(true);
        assert!(
            v.reason().contains("from 512x512 to 256x512 at frame 6"),
            "{v}"
        );
        assert_eq!(v.word(), "failed");
    }

    #[test]
    fn rejected_frames_degrade_and_lags_are_reported_only_when_plausible() {
        let mut c = SourceCheck::new(30.0);
        for i in 0..31 {
            let lag = if i < 30 {
                0.010 + i as f64 * 1e-4
            } else {
                3600.0
            };
            c.frame(&Arrival {
                sender_lag_s: Some(lag),
                ..arrival(i as f64 / 30.0)
            });
        }
        c.bad_frame();
        let f = c.figures();
        assert_eq!((f.lag_frames, f.implausible_lags), (30, 1));
        assert!((f.lag_median_ms.unwrap() - 11.4).abs() < 1e-9);
        assert!((f.lag_p99_ms.unwrap() - 12.9).abs() < 1e-9);
        assert_eq!(
            f.verdict(true),
            Verdict::Degraded("1 frame(s) rejected".into())
        );
        assert!(f.report_lines().iter().any(|l| l.contains("1 implausible")));
    }

    #[test]
    fn percentile_is_nearest_rank_and_the_verdict_line_escapes_quotes() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&v, 0.5), Some(50.0));
        assert_eq!(percentile(&v, 0.99), Some(99.0));
        assert_eq!(percentile(&v[..1], 0.99), Some(1.0));
        assert_eq!(percentile(&[], 0.5), None);
        assert_eq!(
            Verdict::Failed("a \"b\"".into()).to_string(),
            r#"source=failed reason="a \"b\"""#
        );
        assert_eq!(Verdict::Ok.to_string(), r#"source=ok reason="""#);
    }
}
