//! [`TrialLog`]: the trials of a session as an investigator's screen shows
//! them, folded from the engine's effects (a trial begins, each frame, it
//! ends, is skipped or not viable) as the runner applies them, and seeded
//! on resume from the trials the session folder already holds. The runner
//! publishes it in its snapshot, so a UI draws what happened without
//! reading any file or re-deriving a trial from views. Pure: no IO.
//!
//! The running trial's mean absolute error and RMSE are updated frame by
//! frame from the same rows the per-frame file gets; a finished trial's
//! figures are the engine's [`TrialSummary`] (the numbers of record).

use super::engine::{Effect, TrialId, TrialSummary};
use super::metrics::{ErrorStats, SegmentErrors, TrialErrors};
use super::records::{FrameRow, TrialRecord, TrialStatus};

/// The trial figures a UI shows, built from engine effects.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrialLog {
    pub running: Option<RunningTrial>,
    pub finished: Vec<FinishedTrial>,
    pub not_viable: Vec<(TrialId, String)>,
    /// Trials skipped before they ran, with the reason.
    pub skipped: Vec<(TrialId, String)>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct RunningTrial {
    pub id: TrialId,
    pub run: u32,
    /// Seconds since the trial started, of the newest frame.
    pub t_s: f64,
    pub segment: String,
    pub frames: u64,
    /// Running mean absolute error and its root-mean-square sibling.
    pub mae: Option<f64>,
    pub rmse: Option<f64>,
    /// Decimated frames, for the chart.
    pub trace: Vec<FrameRow>,
    sum_abs: f64,
    sum_sq: f64,
    n_err: u64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct FinishedTrial {
    pub summary: TrialSummary,
    /// The decimated frames of the trial (kept for the last trial only).
    pub trace: Vec<FrameRow>,
}

/// Chart points kept per trial: every frame of a short trial, about one in
/// a few of a 2-minute one.
const TRACE_POINTS: usize = 800;

impl TrialLog {
    /// The log of a session reopened with `records` in its `trials.csv`
    /// (in file order): finished, interrupted, not-viable and skipped
    /// trials as their rows say, none running.
    pub fn from_records<'a>(records: impl IntoIterator<Item = &'a TrialRecord>) -> TrialLog {
        let mut log = TrialLog::default();
        for r in records {
            let id = TrialId::from_columns(&r.placement, &r.motion, &r.task);
            log.apply(&match r.status {
                TrialStatus::Skipped => Effect::TrialSkipped {
                    id,
                    motion_description: r.motion_description.clone(),
                    reason: r.reason.clone(),
                    t_s: r.end_t_s.unwrap_or(0.0),
                },
                TrialStatus::NotViable => Effect::NotViable {
                    id,
                    reason: r.reason.clone(),
                    t_s: r.end_t_s.or(r.start_t_s).unwrap_or(0.0),
                },
                _ => Effect::FinishTrial(summary(id, r)),
            });
        }
        log
    }

    pub fn apply(&mut self, e: &Effect) {
        match e {
            Effect::BeginTrial { id, run, .. } => {
                self.running = Some(RunningTrial {
                    id: id.clone(),
                    run: *run,
                    t_s: 0.0,
                    segment: String::new(),
                    frames: 0,
                    mae: None,
                    rmse: None,
                    trace: Vec::new(),
                    sum_abs: 0.0,
                    sum_sq: 0.0,
                    n_err: 0,
                })
            }
            Effect::Frame(f) => {
                if let Some(r) = &mut self.running {
                    use crate::session::metrics::TrackingSample;
                    r.t_s = f.t_s;
                    r.segment = f.segment.clone();
                    r.frames += 1;
                    if let Some(err) = f.error() {
                        r.sum_abs += err;
                        r.sum_sq += err * err;
                        r.n_err += 1;
                        r.mae = Some(r.sum_abs / r.n_err as f64);
                        r.rmse = Some((r.sum_sq / r.n_err as f64).sqrt());
                    }
                    r.trace.push(f.clone());
                    if r.trace.len() > TRACE_POINTS {
                        // Halve the trace: every other point.
                        r.trace = r.trace.iter().step_by(2).cloned().collect();
                    }
                }
            }
            Effect::FinishTrial(s) => {
                let trace = self.running.take().map(|r| r.trace).unwrap_or_default();
                for f in &mut self.finished {
                    f.trace = Vec::new();
                }
                self.finished.push(FinishedTrial {
                    summary: s.clone(),
                    trace,
                });
            }
            Effect::NotViable { id, reason, .. } => {
                self.not_viable.push((id.clone(), reason.clone()))
            }
            Effect::TrialSkipped { id, reason, .. } => {
                self.skipped.push((id.clone(), reason.clone()))
            }
            _ => {}
        }
    }
}

/// A `trials.csv` row as the engine's trial summary.
fn summary(id: TrialId, r: &TrialRecord) -> TrialSummary {
    let stats = |mae: Option<f64>, rmse: Option<f64>, samples: u64| match (mae, rmse) {
        (Some(mae), Some(rmse)) => Some(ErrorStats {
            samples: samples as usize,
            mae,
            rmse,
        }),
        _ => None,
    };
    let errors = (r.status == TrialStatus::Complete).then(|| TrialErrors {
        overall: stats(r.mae, r.rmse, r.frames),
        segments: r
            .segments
            .iter()
            .map(|s| SegmentErrors {
                name: s.name.clone(),
                // Per-segment frame counts are not in trials.csv.
                stats: stats(s.mae, s.rmse, 0),
            })
            .collect(),
    });
    TrialSummary {
        id,
        run: r.run.unwrap_or(0),
        trial_of: None,
        status: r.status,
        start_t_s: r.start_t_s.unwrap_or(0.0),
        end_t_s: r.end_t_s.unwrap_or(0.0),
        frames: r.frames,
        errors,
        updown_distance_px: r.updown_distance_px,
        coverage: r.coverage,
        motion_description: r.motion_description.clone(),
        reason: r.reason.clone(),
    }
}
