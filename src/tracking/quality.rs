//! Tracking quality for the investigator: points in use, lost and re-found,
//! a confidence figure, and a warning when the signal is probably drifting
//! or saturating for a reason other than the participant's motion.
//!
//! Pure code: it is fed each frame's figures (from `tracker`) and keeps a
//! little history so that a warning needs a condition to last, not one bad
//! frame. A cursor at a bound is the participant's doing when the points
//! agree with one another and (for `anchored`) still match the reference;
//! when they disagree, or no longer match, it is probably the tracker's.

use serde::{Deserialize, Serialize};

use super::exact::F64;
use super::robust::FrameStats;

/// Seconds a condition must last before it is warned about.
pub const WARN_AFTER_S: f64 = 1.0;
/// Interquartile range of the per-point terms above which the points are
/// taken to disagree (a fifth of the calibrated range).
pub const DISAGREE_SPREAD: f64 = 0.2;
/// Confidence below which the signal is not to be trusted.
pub const LOW_CONFIDENCE: f64 = 0.3;
/// How far past a bound the uncapped cursor must be to count as saturated.
pub const SATURATION_MARGIN: f64 = 0.05;

/// Why the signal is not to be trusted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QualityWarning {
    /// Fewer than a third of the points (or 3) are usable.
    FewPoints,
    /// The points no longer match the reference frame, or disagree with
    /// one another, or the confidence is low: the cursor may be drifting.
    Drifting,
    /// The cursor is held at a bound while the points disagree or no longer
    /// match the reference: probably not the participant's motion.
    FalseSaturation,
}

impl QualityWarning {
    /// The warning's name in files (`few_points`, `drifting`,
    /// `false_saturation`).
    pub fn code(self) -> &'static str {
        match self {
            QualityWarning::FewPoints => "few_points",
            QualityWarning::Drifting => "drifting",
            QualityWarning::FalseSaturation => "false_saturation",
        }
    }
}

impl std::fmt::Display for QualityWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            QualityWarning::FewPoints => "few points tracked",
            QualityWarning::Drifting => {
                "signal may be drifting (points disagree or lost the reference)"
            }
            QualityWarning::FalseSaturation => {
                "cursor at a bound but points disagree: probably not the participant's motion"
            }
        })
    }
}

/// One frame's quality figures.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TrackQuality {
    /// Points selected.
    pub points_total: u32,
    /// Points the cursor rests on now.
    pub points_used: u32,
    /// Points left out now (lost or rejected by the checks).
    pub points_lost: u32,
    /// Points re-found since selection.
    pub refound_total: u64,
    /// Points that passed the forward–backward check against the reference
    /// (`None` for `paper`, which has no reference).
    pub anchored: Option<u32>,
    /// 0 (do not trust) to 1: the share of points in use (or anchored),
    /// times their agreement.
    pub confidence: f64,
    pub warning: Option<QualityWarning>,
}

/// What one frame gives the monitor.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameFigures {
    pub t_s: f64,
    pub points_total: usize,
    pub points_used: usize,
    pub stats: Option<FrameStats>,
    pub refound_total: u64,
    /// The uncapped cursor (`raw_y`, or the further of `raw_x`/`raw_y` from
    /// [0, 1]), if there is one.
    pub raw: Option<f64>,
    /// Interquartile range of the per-point terms.
    pub spread: f64,
}

/// Turns frames' figures into quality with persistence.
#[derive(Debug, Clone, Default)]
pub struct QualityMonitor {
    drifting_since: Option<f64>,
    saturated_since: Option<f64>,
}

/// A [`QualityMonitor`]'s timers, exactly (a recording saves them at a
/// trial's start, so that a replay warns on the very frames the live
/// session did): since when, session time, each condition has lasted.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QualityMonitorState {
    pub drifting_since: Option<F64>,
    pub saturated_since: Option<F64>,
}

impl QualityMonitor {
    pub fn new() -> Self {
        Self::default()
    }

    /// The timers, to save.
    pub fn state(&self) -> QualityMonitorState {
        QualityMonitorState {
            drifting_since: self.drifting_since.map(F64),
            saturated_since: self.saturated_since.map(F64),
        }
    }

    /// A monitor whose timers are `s` (from [`QualityMonitor::state`]).
    pub fn from_state(s: &QualityMonitorState) -> Self {
        QualityMonitor {
            drifting_since: s.drifting_since.map(|v| v.0),
            saturated_since: s.saturated_since.map(|v| v.0),
        }
    }

    pub fn update(&mut self, f: &FrameFigures) -> TrackQuality {
        let total = f.points_total.max(1) as f64;
        let agreement = (1.0 - f.spread / (2.0 * DISAGREE_SPREAD)).clamp(0.0, 1.0);
        let share = match f.stats {
            Some(s) if s.fallback => 0.5 * f.points_used as f64 / total,
            Some(s) => s.anchored as f64 / total,
            None => f.points_used as f64 / total,
        };
        let confidence = (share * agreement).clamp(0.0, 1.0);
        let unanchored = f.stats.is_some_and(|s| s.fallback);
        let disagree = f.spread > DISAGREE_SPREAD;
        let suspicious = unanchored || disagree || confidence < LOW_CONFIDENCE;
        let saturated = f
            .raw
            .is_some_and(|r| !(-SATURATION_MARGIN..=1.0 + SATURATION_MARGIN).contains(&r));
        let lasting = |since: &mut Option<f64>, on: bool| -> bool {
            if !on {
                *since = None;
                return false;
            }
            let t0 = *since.get_or_insert(f.t_s);
            f.t_s - t0 >= WARN_AFTER_S
        };
        let false_sat = lasting(&mut self.saturated_since, saturated && suspicious);
        let drifting = lasting(&mut self.drifting_since, suspicious);
        let few = f.points_used < 3.max(f.points_total.div_ceil(3));
        let warning = if few {
            Some(QualityWarning::FewPoints)
        } else if false_sat {
            Some(QualityWarning::FalseSaturation)
        } else if drifting {
            Some(QualityWarning::Drifting)
        } else {
            None
        };
        TrackQuality {
            points_total: f.points_total as u32,
            points_used: f.points_used as u32,
            points_lost: f.points_total.saturating_sub(f.points_used) as u32,
            refound_total: f.refound_total,
            anchored: f.stats.map(|s| s.anchored as u32),
            confidence,
            warning,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fig(t_s: f64, spread: f64, raw: f64, fallback: bool) -> FrameFigures {
        FrameFigures {
            t_s,
            points_total: 30,
            points_used: 28,
            stats: Some(FrameStats {
                anchored: if fallback { 0 } else { 28 },
                refound: 0,
                fallback,
            }),
            refound_total: 2,
            raw: Some(raw),
            spread,
        }
    }

    #[test]
    fn agreeing_points_at_a_bound_are_the_participant() {
        let mut m = QualityMonitor::new();
        for k in 0..90 {
            let q = m.update(&fig(k as f64 / 30.0, 0.03, 1.3, false));
            assert_eq!(q.warning, None);
            assert!(q.confidence > 0.8, "{q:?}");
        }
    }

    #[test]
    fn disagreeing_points_at_a_bound_warn_after_a_second_not_before() {
        let mut m = QualityMonitor::new();
        let q = m.update(&fig(0.0, 0.4, 1.3, false));
        assert_eq!(q.warning, None);
        assert!(q.confidence < 0.3);
        let q = m.update(&fig(0.5, 0.4, 1.3, false));
        assert_eq!(q.warning, None);
        let q = m.update(&fig(1.01, 0.4, 1.3, false));
        assert_eq!(q.warning, Some(QualityWarning::FalseSaturation));
        // Inside the range it is drift, not saturation.
        let q = m.update(&fig(1.05, 0.4, 0.5, false));
        assert_eq!(q.warning, Some(QualityWarning::Drifting));
        // And it clears at once when the points agree again.
        let q = m.update(&fig(1.1, 0.02, 0.5, false));
        assert_eq!(q.warning, None);
    }

    #[test]
    fn a_monitor_rebuilt_from_its_state_warns_on_the_same_frame() {
        let mut live = QualityMonitor::new();
        live.update(&fig(0.0, 0.4, 1.3, false));
        live.update(&fig(0.6, 0.4, 0.5, false));
        let saved = live.state();
        let json = serde_json::to_string(&saved).unwrap();
        let mut again = QualityMonitor::from_state(&serde_json::from_str(&json).unwrap());
        let mut fresh = QualityMonitor::new();
        let f = fig(1.0, 0.4, 0.5, false);
        assert_eq!(live.update(&f).warning, Some(QualityWarning::Drifting));
        assert_eq!(again.update(&f).warning, Some(QualityWarning::Drifting));
        // Without the timers the condition would seem to have just begun.
        assert_eq!(fresh.update(&f).warning, None);
    }

    #[test]
    fn lost_reference_is_drift_and_few_points_say_so() {
        let mut m = QualityMonitor::new();
        m.update(&fig(0.0, 0.0, 0.5, true));
        let q = m.update(&fig(1.5, 0.0, 0.5, true));
        assert_eq!(q.warning, Some(QualityWarning::Drifting));
        assert_eq!(q.anchored, Some(0));
        let mut f = fig(2.0, 0.0, 0.5, false);
        f.points_used = 5;
        let q = m.update(&f);
        assert_eq!(q.warning, Some(QualityWarning::FewPoints));
        assert_eq!((q.points_used, q.points_lost, q.refound_total), (5, 25, 2));
    }
}
