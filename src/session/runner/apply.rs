//! Applying the engine's effects to the data store: one effect, one or a few
//! store calls, in order. Rows reach the OS as they are applied (the store's
//! appenders), the running trial's per-frame rows go through its
//! [`TrialWriter`], and [`Store::finish_trial`] fsyncs at trial end.
//!
//! The engine stamps rows with the session clock only; the wall clock is
//! read here, when the effect is applied. Screens (display, prompt) and the
//! tracker's mapping are not this module's business: the runner handles
//! those effects itself and passes the rest through.

use chrono::{DateTime, Utc};

use crate::session::engine::{Effect, SessionOutcome, TrialId};
use crate::session::records::{EventKind, EventRow, Stamp, SurveyRow, SurveyStatus};
use crate::session::store::{
    SessionStatus, Store, StoreError, TrialKey, TrialOutcome, TrialWriter,
};
use crate::session::LabelError;

/// Why an effect could not be applied.
#[derive(Debug, thiserror::Error)]
pub enum ApplyError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("trial {placement}/{motion}: {source}")]
    Label {
        placement: String,
        motion: String,
        source: LabelError,
    },
    #[error("the engine sent {what} while no trial was open in the store")]
    NoTrial { what: &'static str },
    #[error(
        "the engine numbers this trial run {engine} but the store's next run is {store}; \
         the session folder holds runs this engine did not count"
    )]
    RunMismatch { engine: u32, store: u32 },
}

/// The store side of a runner: the open store and the running trial.
pub struct StoreSink {
    store: Store,
    trial: Option<TrialWriter>,
    /// Marks survey rows (and the investigator's decisions) as simulated.
    simulated: bool,
    /// Dropped-frame count when the running trial began.
    dropped_at_begin: u64,
    /// Frame-to-screen latency of the running trial (median, p99 ms), set
    /// by the runner just before the trial's end is applied.
    latency_ms: (Option<f64>, Option<f64>),
    /// The placement's suitability readout for the next calibration
    /// attempt's rows, set by the runner just before it is applied.
    suitability: Option<crate::tracking::suitability::Readout>,
}

/// The store's key for an engine trial id.
pub fn trial_key(id: &TrialId) -> Result<TrialKey, ApplyError> {
    let err = |source| ApplyError::Label {
        placement: id.placement.clone(),
        motion: id.motion.clone(),
        source,
    };
    let k = TrialKey::new(&id.placement, &id.motion).map_err(err)?;
    match &id.task {
        Some(t) => k.with_task(t).map_err(err),
        None => Ok(k),
    }
}

pub use crate::session::records::SIMULATED_MARK;

impl StoreSink {
    /// `simulated`: the answers and decisions come from `smg demo`'s
    /// simulated participant and investigator.
    pub fn new(store: Store, simulated: bool) -> StoreSink {
        StoreSink {
            store,
            trial: None,
            simulated,
            dropped_at_begin: 0,
            latency_ms: (None, None),
            suitability: None,
        }
    }

    /// The suitability readout the next calibration attempt's
    /// `calibrations.csv` rows carry (used once).
    pub fn set_calibration_suitability(
        &mut self,
        r: Option<crate::tracking::suitability::Readout>,
    ) {
        self.suitability = r;
    }

    /// The running trial's frame-to-screen latency (median and 99th
    /// percentile, ms) for its `trials.csv` row; `None` (an empty cell)
    /// when nothing was drawn. Used once, by the next trial end.
    pub fn set_trial_latency(&mut self, median_ms: Option<f64>, p99_ms: Option<f64>) {
        self.latency_ms = (median_ms, p99_ms);
    }

    pub fn store(&self) -> &Store {
        &self.store
    }

    pub fn store_mut(&mut self) -> &mut Store {
        &mut self.store
    }

    /// The running trial's per-frame file, if any.
    pub fn trial(&self) -> Option<&TrialWriter> {
        self.trial.as_ref()
    }

    /// Logs an event of the runner's own (faults, dropped frames).
    pub fn event(
        &mut self,
        at: Stamp,
        kind: EventKind,
        step: &str,
        detail: impl Into<String>,
    ) -> Result<(), ApplyError> {
        Ok(self
            .store
            .log_event(&EventRow::new(at, kind, step, detail))?)
    }

    /// Applies one effect at wall-clock time `wall`. `dropped_total` is the
    /// runner's count of dropped frames so far (a trial's own count is the
    /// difference between its end and its start).
    pub fn apply(
        &mut self,
        effect: &Effect,
        wall: DateTime<Utc>,
        dropped_total: u64,
    ) -> Result<(), ApplyError> {
        let at = |t_s: f64| Stamp { t_s, wall };
        match effect {
            Effect::EnterStep { t_s, index, id } => self.store.enter_step(
                at(*t_s),
                crate::session::StepRef {
                    index: *index,
                    id: id.clone(),
                },
            )?,
            Effect::Event {
                t_s,
                kind,
                step,
                detail,
            } => {
                let mut detail = detail.clone();
                if self.simulated && matches!(kind, EventKind::Decision | EventKind::Note) {
                    detail.push_str(SIMULATED_MARK);
                }
                self.store
                    .log_event(&EventRow::new(at(*t_s), *kind, step, detail))?
            }
            Effect::Survey {
                t_s,
                step,
                placement,
                instrument,
                item,
                response,
            } => self.store.log_survey(&SurveyRow {
                t_s: *t_s,
                wall_time: wall,
                step: step.clone(),
                placement: placement.clone(),
                instrument: instrument.clone(),
                item: item.clone(),
                response: response.clone(),
                simulated: self.simulated,
                status: SurveyStatus::Answered,
                reason: String::new(),
            })?,
            Effect::SurveySkipped {
                t_s,
                step,
                placement,
                instrument,
                item,
                reason,
            } => self.store.log_survey(&SurveyRow {
                t_s: *t_s,
                wall_time: wall,
                step: step.clone(),
                placement: placement.clone(),
                instrument: instrument.clone(),
                item: item.clone(),
                response: String::new(),
                simulated: self.simulated,
                status: SurveyStatus::Skipped,
                reason: reason.clone(),
            })?,
            Effect::TrialSkipped {
                t_s,
                id,
                motion_description,
                reason,
            } => {
                self.store
                    .record_skipped(&trial_key(id)?, at(*t_s), motion_description, reason)?;
            }
            Effect::Calibration(c) => {
                let suitability = self.suitability.take();
                for row in c.rows(wall) {
                    self.store
                        .log_calibration(&row.with_suitability(suitability.as_ref()))?;
                }
            }
            Effect::BeginTrial { t_s, id, run } => {
                let w = self.store.begin_trial(trial_key(id)?, at(*t_s))?;
                if w.run() != *run {
                    // The file exists now and stays; the trial row will say
                    // interrupted on resume.
                    return Err(ApplyError::RunMismatch {
                        engine: *run,
                        store: w.run(),
                    });
                }
                self.dropped_at_begin = dropped_total;
                self.trial = Some(w);
            }
            Effect::Frame(row) => self
                .trial
                .as_mut()
                .ok_or(ApplyError::NoTrial {
                    what: "a frame row",
                })?
                .write_frame(row)?,
            Effect::FinishTrial(s) => {
                let w = self.trial.take().ok_or(ApplyError::NoTrial {
                    what: "a trial end",
                })?;
                let mut o = TrialOutcome::new(s.status, at(s.end_t_s));
                o.errors = s.errors.clone();
                o.updown_distance_px = s.updown_distance_px;
                o.coverage = s.coverage;
                o.reason = s.reason.clone();
                o.motion_description = s.motion_description.clone();
                o.dropped_frames = dropped_total.saturating_sub(self.dropped_at_begin);
                (o.latency_median_ms, o.latency_p99_ms) = std::mem::take(&mut self.latency_ms);
                let dropped = o.dropped_frames;
                let name = w.file_name().to_string();
                self.store.finish_trial(w, o)?;
                if dropped > 0 {
                    self.store.log_event(&EventRow::new(
                        at(s.end_t_s),
                        EventKind::Fault,
                        &self
                            .store
                            .manifest()
                            .current_step
                            .as_ref()
                            .map_or_else(String::new, |s| s.id.clone()),
                        format!("{name}: {dropped} frames dropped during the trial"),
                    ))?;
                }
            }
            Effect::NotViable { t_s, id, reason } => {
                self.store
                    .record_not_viable(&trial_key(id)?, at(*t_s), reason)?;
            }
            Effect::SessionEnd { t_s, outcome } => {
                let status = match outcome {
                    SessionOutcome::Completed => SessionStatus::Completed,
                    SessionOutcome::Aborted => SessionStatus::Aborted,
                };
                self.store.finish_session(status, at(*t_s))?;
            }
            Effect::UseMapping(_) | Effect::PoseCaptured(_) => {}
        }
        Ok(())
    }
}
