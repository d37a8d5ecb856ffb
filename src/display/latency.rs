//! Frame-to-screen latency, summarised per trial: from the moment the
//! source frame was captured to the moment the display reported it drawn,
//! both read on the runner's clock. Pure arithmetic, no IO.

use serde::Serialize;

/// Summary of latency samples, in milliseconds. All fields are `None` when
/// there were no samples (a trial without a display).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct LatencyStats {
    /// Number of states drawn and acknowledged.
    pub count: usize,
    pub median_ms: Option<f64>,
    /// 99th percentile, nearest-rank: the smallest sample that at least
    /// 99 % of the samples do not exceed.
    pub p99_ms: Option<f64>,
    pub max_ms: Option<f64>,
    pub mean_ms: Option<f64>,
}

impl LatencyStats {
    /// Summarises samples given in milliseconds (order does not matter;
    /// non-finite samples are ignored).
    pub fn from_ms(samples: &[f64]) -> Self {
        let mut s: Vec<f64> = samples.iter().copied().filter(|v| v.is_finite()).collect();
        if s.is_empty() {
            return LatencyStats::default();
        }
        s.sort_by(|a, b| a.total_cmp(b));
        let n = s.len();
        let median = if n % 2 == 1 {
            s[n / 2]
        } else {
            (s[n / 2 - 1] + s[n / 2]) / 2.0
        };
        let rank = ((0.99 * n as f64).ceil() as usize).clamp(1, n);
        LatencyStats {
            count: n,
            median_ms: Some(median),
            p99_ms: Some(s[rank - 1]),
            max_ms: Some(s[n - 1]),
            mean_ms: Some(s.iter().sum::<f64>() / n as f64),
        }
    }
}

impl std::fmt::Display for LatencyStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.median_ms, self.p99_ms, self.max_ms) {
            (Some(m), Some(p), Some(x)) => write!(
                f,
                "n={} median={m:.2} ms p99={p:.2} ms max={x:.2} ms",
                self.count
            ),
            _ => write!(f, "n=0 (no state was drawn)"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_percentiles() {
        let s = LatencyStats::from_ms(&[5.0, 1.0, 3.0]);
        assert_eq!(s.count, 3);
        assert_eq!(s.median_ms, Some(3.0));
        assert_eq!(s.p99_ms, Some(5.0));
        assert_eq!(s.mean_ms, Some(3.0));
        assert_eq!(LatencyStats::from_ms(&[4.0, 1.0]).median_ms, Some(2.5));
        // 1..=200: nearest rank ceil(0.99 * 200) = 198.
        let v: Vec<f64> = (1..=200).map(f64::from).collect();
        let s = LatencyStats::from_ms(&v);
        assert_eq!(s.p99_ms, Some(198.0));
        assert_eq!(s.median_ms, Some(100.5));
        assert_eq!(s.max_ms, Some(200.0));
    }

    #[test]
    fn no_samples_is_none_not_zero() {
        let s = LatencyStats::from_ms(&[f64::NAN]);
        assert_eq!(s.count, 0);
        assert_eq!(s.median_ms, None);
        assert_eq!(s.to_string(), "n=0 (no state was drawn)");
    }
}
