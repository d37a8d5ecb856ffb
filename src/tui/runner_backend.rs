//! [`RunnerBackend`]: the terminal UI's [`SessionBackend`] over a session
//! runner on its own thread ([`RunnerHandle`]), for real, recorded sessions
//! (`smg run`). Actions go to the runner's channel; the snapshot is the
//! runner's newest one, mapped to what the UI draws (view, points tracked,
//! source state, dropped frames, a downscaled preview).
//!
//! The trial log is derived, not copied: the runner publishes views, not
//! engine effects. Finished, interrupted and not-viable trials are read
//! back from the session's own `trials.csv` (whatever the store wrote is
//! what the UI shows), re-read whenever the file grows. The running trial
//! is followed from the views: a trial step whose display shows a target
//! began a trial; each newer view adds a frame (target, cursor, the 1-D
//! trajectory's segment at that time) to the running error and the chart.
//! Those figures are the UI's, at the rate snapshots arrive (about 30 per
//! second); the numbers of record are the store's, shown once the trial's
//! row is in `trials.csv`.
//!
//! The participant's display, when the session has one, is the runner's
//! [`DisplayClient`], shared: its status is the snapshot's display line,
//! and the `D` key restarts it ([`SessionBackend::restart_display`]).

use std::ops::Range;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::backend::{Preview, SessionBackend, Snapshot, SourceStatus, TrackerStatus, TrialLog};
use crate::display::{DisplayClient, DisplayStatus};
use crate::protocol::{PlanKind, Protocol, Trajectory1d};
use crate::session::engine::{Action, Display, Effect, TrialId, TrialSummary, View};
use crate::session::label::Label;
use crate::session::metrics::{ErrorStats, SegmentErrors, TrialErrors};
use crate::session::records::{trials_header, FrameRow, TrialRecord, TrialStatus};
use crate::session::runner::{self, RunnerHandle, SourceState};
use crate::session::store::{Manifest, TRIALS_FILE};

/// Longest side of the preview handed to the UI, px.
const PREVIEW_MAX: usize = 96;

/// How long [`RunnerBackend::send`] waits for the runner to take an action
/// (so that a refusal can be reported to the investigator at once).
const SEND_WAIT: Duration = Duration::from_millis(300);

/// A [`SessionBackend`] over a running session runner.
pub struct RunnerBackend {
    protocol: Protocol,
    handle: Option<RunnerHandle>,
    snap: runner::Snapshot,
    trials: TrialLog,
    trials_path: PathBuf,
    segments: Vec<String>,
    skip: Vec<Range<u64>>,
    /// `trials.csv` length and rows at the last read.
    trials_len: u64,
    rows_seen: usize,
    finished_rows: Vec<TrialRecord>,
    trajectory: Trajectory1d,
    /// The running trial as followed from views: its session start time and
    /// the session time of the newest frame added.
    running: Option<(f64, f64)>,
    /// Frames counted at the start of the current rate window.
    rate_window: (Instant, u64),
    fps: Option<f64>,
    read_error: Option<String>,
    /// The participant's display, or why there is none.
    display: Result<Arc<DisplayClient>, String>,
}

impl RunnerBackend {
    /// `manifest`: the session's, as the store had it when the runner was
    /// built (segment columns, damaged ranges, seeds).
    pub fn new(protocol: &Protocol, manifest: &Manifest, handle: RunnerHandle) -> RunnerBackend {
        let snap = handle.snapshot();
        let seed = manifest
            .seeds
            .get("trajectory")
            .copied()
            .unwrap_or(protocol.seed());
        let mut b = RunnerBackend {
            protocol: protocol.clone(),
            trials_path: snap.status.session_dir.join(TRIALS_FILE),
            handle: Some(handle),
            snap,
            trials: TrialLog::default(),
            segments: manifest.trial_segments.clone(),
            skip: manifest
                .damaged
                .iter()
                .filter(|d| d.file == TRIALS_FILE)
                .map(|d| d.offset..d.offset + d.len)
                .collect(),
            trials_len: 0,
            rows_seen: 0,
            finished_rows: Vec::new(),
            trajectory: protocol.trajectory_1d(seed),
            running: None,
            rate_window: (Instant::now(), 0),
            fps: None,
            read_error: None,
            display: Err("not connected (no display was given)".into()),
        };
        b.poll();
        b
    }

    /// The participant's display the runner feeds (shared with it).
    pub fn with_display(mut self, client: Arc<DisplayClient>) -> Self {
        self.display = Ok(client);
        self
    }

    /// No participant's display, and why (`--no-display`, no X server).
    pub fn without_display(mut self, why: impl Into<String>) -> Self {
        self.display = Err(why.into());
        self
    }

    /// The runner's newest snapshot, as it came.
    pub fn runner_snapshot(&self) -> &runner::Snapshot {
        &self.snap
    }

    /// Stops the runner (after its current frame) and waits for it; the
    /// session stays resumable. `Ok(None)` when already stopped.
    pub fn stop(&mut self) -> anyhow::Result<Option<runner::RunOutcome>> {
        let Some(h) = self.handle.take() else {
            return Ok(None);
        };
        h.stop();
        Ok(Some(h.join()?))
    }

    fn handle(&self) -> Option<&RunnerHandle> {
        self.handle.as_ref()
    }

    /// Reads the rows `trials.csv` gained since the last read.
    fn read_trials(&mut self) {
        let len = std::fs::metadata(&self.trials_path).map_or(0, |m| m.len());
        if len == self.trials_len {
            return;
        }
        let header = trials_header(&self.segments);
        let rows = match read_rows(&self.trials_path, &header, &self.skip) {
            Ok(rows) => rows,
            Err(e) => {
                self.read_error = Some(format!("reading trials.csv: {e}"));
                return;
            }
        };
        self.trials_len = len;
        for (i, cells) in rows.iter().enumerate().skip(self.rows_seen) {
            let cells: Vec<&str> = cells.iter().collect();
            match TrialRecord::from_cells(&header, &cells, &self.segments) {
                Ok(r) => self.add_row(r),
                Err(e) => {
                    self.read_error = Some(format!("trials.csv row {}: {e}", i + 1));
                }
            }
            self.rows_seen += 1;
        }
    }

    fn add_row(&mut self, r: TrialRecord) {
        let id = TrialId {
            placement: r.placement.clone(),
            motion: r.motion.clone(),
            task: (!r.task.is_empty()).then(|| r.task.clone()),
        };
        if r.status == TrialStatus::Skipped {
            self.trials.apply(&Effect::TrialSkipped {
                id,
                motion_description: r.motion_description.clone(),
                reason: r.reason.clone(),
                t_s: r.end_t_s.unwrap_or(0.0),
            });
        } else if r.status == TrialStatus::NotViable {
            self.trials.apply(&Effect::NotViable {
                id,
                reason: r.reason.clone(),
                t_s: r.end_t_s.or(r.start_t_s).unwrap_or(0.0),
            });
        } else {
            // The running trial's trace goes with its row (TrialLog keeps
            // it); a row of another trial (read back on resume) has none.
            let ours = self
                .trials
                .running
                .as_ref()
                .is_some_and(|t| same_trial(&t.id, &id));
            if !ours {
                self.trials.running = None;
            }
            self.running = None;
            self.trials.apply(&Effect::FinishTrial(summary(id, &r)));
        }
        self.finished_rows.push(r);
    }

    /// Follows the running trial from the newest view.
    fn follow_trial(&mut self) {
        let view = &self.snap.view;
        let Some(mut id) = running_trial(view) else {
            // The trial's row (read first) closes it; without one the trial
            // ended some other way and its figures go.
            self.trials.running = None;
            self.running = None;
            return;
        };
        let t = view.t_s;
        match self.running {
            None => {
                // The engine's own number and id (a 2-D task's placement is
                // elected, not in its plan step); the guess from rows only
                // where the view has none.
                let engine_run = view.running.clone();
                let guess = 1 + self
                    .finished_rows
                    .iter()
                    .filter(|r| {
                        (id.placement.is_empty() || r.placement == id.placement)
                            && r.motion == id.motion
                            && (r.task.is_empty() && id.task.is_none()
                                || id.task.as_deref() == Some(r.task.as_str()))
                    })
                    .filter_map(|r| r.run)
                    .max()
                    .unwrap_or(0);
                let run = match engine_run {
                    Some((eid, run)) => {
                        id = eid;
                        run
                    }
                    None => guess,
                };
                self.trials.apply(&Effect::BeginTrial { t_s: t, id, run });
                self.running = Some((t, f64::NEG_INFINITY));
            }
            Some((_, last)) if t <= last => return,
            Some(_) => {}
        }
        if let (Some((eid, run)), Some(r)) = (&view.running, &mut self.trials.running) {
            // Counting down showed the target before the run began.
            r.id = eid.clone();
            r.run = *run;
        }
        let (t0, _) = self.running.expect("set above");
        let rel = t - t0;
        let (target, cursor) = match &view.display {
            Display::Task1d { target_y, cursor_y } => ((None, *target_y), (None, *cursor_y)),
            Display::Task2d { target, cursor, .. } => (
                (target.map(|p| p.0), target.map(|p| p.1)),
                (cursor.map(|p| p.0), cursor.map(|p| p.1)),
            ),
            _ => return,
        };
        let segment = if matches!(view.display, Display::Task1d { .. }) {
            self.trajectory
                .segment_index_at(rel)
                .map(|i| self.trajectory.segments()[i].id.clone())
                .unwrap_or_default()
        } else {
            String::new()
        };
        let frame = self.trials.running.as_ref().map_or(0, |r| r.frames);
        self.trials.apply(&Effect::Frame(FrameRow {
            frame,
            t_s: rel,
            target_y: target.1,
            cursor_y: cursor.1,
            target_x: target.0,
            cursor_x: cursor.0,
            points_ok: self.snap.status.points_tracked as u32,
            segment,
        }));
        self.running = Some((t0, t));
    }
}

/// The trial a view shows running, if any: a trial step whose display has
/// a target (not the countdown, not practice).
fn running_trial(view: &View) -> Option<TrialId> {
    let step = view.step.as_ref()?;
    let has_target = match &view.display {
        Display::Task1d { target_y, .. } => target_y.is_some(),
        Display::Task2d { target, .. } => target.is_some(),
        _ => false,
    };
    if !has_target {
        return None;
    }
    match &step.kind {
        PlanKind::Trial { .. } => Some(TrialId {
            placement: label(step.placement.as_deref().unwrap_or_default()),
            motion: label(step.motion.map_or("", |m| m.id())),
            task: None,
        }),
        PlanKind::Task2d { task, .. } => Some(TrialId {
            placement: label(step.placement.as_deref().unwrap_or_default()),
            motion: label("two_dof"),
            task: Some(label(task)),
        }),
        _ => None,
    }
}

/// Whether the trial followed from views (`running`) is the one a
/// `trials.csv` row records. A 2-D task's plan step does not name the
/// placement (it is elected during the session): an empty placement
/// matches any.
fn same_trial(running: &TrialId, row: &TrialId) -> bool {
    (running.placement.is_empty() || running.placement == row.placement)
        && running.motion == row.motion
        && running.task == row.task
}

/// The complete rows of a CSV file the store appends to (a row being
/// written, without its newline yet, is left for the next read), leaving
/// out the byte ranges the manifest lists as damaged, checking the header.
fn read_rows(
    path: &std::path::Path,
    header: &[String],
    skip: &[Range<u64>],
) -> Result<Vec<csv::StringRecord>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let end = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let kept: Vec<u8> = bytes[..end]
        .iter()
        .enumerate()
        .filter(|(i, _)| !skip.iter().any(|r| r.contains(&(*i as u64))))
        .map(|(_, &b)| b)
        .collect();
    let mut rd = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(kept.as_slice());
    let got = rd.headers().map_err(|e| e.to_string())?.clone();
    if got.iter().ne(header.iter().map(String::as_str)) {
        return Err(format!(
            "{}: unexpected header {:?}",
            path.display(),
            got.iter().collect::<Vec<_>>()
        ));
    }
    rd.records()
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())
}

/// A protocol id as it appears in trial ids and file names.
fn label(id: &str) -> String {
    Label::from_id(id).map_or_else(|_| id.to_string(), |l| l.to_string())
}

/// A `trials.csv` row as the UI's trial summary.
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

/// The runner's full-size frame, box-averaged down to at most
/// [`PREVIEW_MAX`] px on its longer side.
fn downscale(p: &runner::Preview) -> Preview {
    let k = p.width.max(p.height).div_ceil(PREVIEW_MAX).max(1);
    let (w, h) = (p.width / k, p.height / k);
    let mut pixels = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let mut sum = 0u32;
            for yy in y * k..(y + 1) * k {
                let row = &p.pixels[yy * p.width + x * k..yy * p.width + (x + 1) * k];
                sum += row.iter().map(|&v| v as u32).sum::<u32>();
            }
            pixels.push((sum / (k * k) as u32) as u8);
        }
    }
    Preview {
        width: w,
        height: h,
        pixels,
        scale: 1.0 / k as f64,
        points: p.points.clone(),
    }
}

impl SessionBackend for RunnerBackend {
    fn protocol(&self) -> &Protocol {
        &self.protocol
    }

    /// Sends `action` and waits briefly for the runner to take it, so that
    /// a refusal comes back as `Err` with the engine's reason.
    fn send(&mut self, action: Action) -> Result<(), String> {
        let Some(h) = self.handle() else {
            return Err("the session runner has stopped".into());
        };
        let before = h.snapshot();
        if let Some(end) = &before.finished {
            return Err(format!("the session runner has ended: {end:?}"));
        }
        if !h.send(action) {
            return Err("the session runner has ended".into());
        }
        let started = Instant::now();
        while started.elapsed() < SEND_WAIT {
            std::thread::sleep(Duration::from_millis(2));
            let now = h.snapshot();
            if now.status.refusals > before.status.refusals {
                self.snap = now.clone();
                return Err(now
                    .status
                    .last_refused
                    .map_or_else(|| "refused".into(), |r| r.to_string()));
            }
            // Taken: the step moved on, or frames came after it.
            if now.view.prompt != before.view.prompt
                || now.status.frames >= before.status.frames + 2
                || now.finished.is_some()
            {
                self.snap = now;
                return Ok(());
            }
        }
        Ok(())
    }

    fn snapshot(&self) -> Snapshot {
        let s = &self.snap.status;
        let mut fault = match &s.source {
            SourceState::Starting => Some("no frame from the source yet".to_string()),
            SourceState::Running => None,
            SourceState::Lost(why) => Some(format!("source lost: {why}")),
        };
        if fault.is_none() && s.reconnects > 0 && !s.mapping {
            fault = Some(
                "source reconnected: the tracker lost its points; recalibrate before the next trial"
                    .to_string(),
            );
        }
        if s.bad_frames > 0 {
            let bad = format!("{} bad frames skipped", s.bad_frames);
            fault = Some(match fault {
                Some(f) => format!("{f}; {bad}"),
                None => bad,
            });
        }
        if let Some(Err(e)) = &self.snap.finished {
            fault = Some(format!("the session runner stopped: {e}"));
        }
        if let Some(e) = &self.read_error {
            fault = Some(match fault {
                Some(f) => format!("{f}; {e}"),
                None => e.clone(),
            });
        }
        Snapshot {
            view: self.snap.view.clone(),
            tracker: TrackerStatus {
                points_tracked: s.points_tracked as u32,
                points_total: s.points_selected as u32,
                dropped_frames: s.frames_dropped,
                quality: s.quality,
            },
            source: SourceStatus {
                uri: s.source_name.clone(),
                fault,
                fps: self.fps,
            },
            display_fault: match &self.display {
                Ok(c) => match c.status() {
                    DisplayStatus::Connected { .. } => None,
                    s => Some(s.to_string().trim_start_matches("display: ").to_string()),
                },
                Err(why) => Some(why.clone()),
            },
            preview: s.preview.as_deref().map(downscale),
            trials: self.trials.clone(),
            session_dir: Some(s.session_dir.display().to_string()),
        }
    }

    fn has_display(&self) -> bool {
        self.display.is_ok()
    }

    fn restart_display(&mut self) -> Result<String, String> {
        match &self.display {
            Ok(c) => {
                c.restart();
                Ok("restarting the participant's display; the session goes on".into())
            }
            Err(why) => Err(format!("no participant display to restart: {why}")),
        }
    }

    fn poll(&mut self) {
        if let Some(h) = self.handle() {
            self.snap = h.snapshot();
        }
        let (t0, f0) = self.rate_window;
        let dt = t0.elapsed().as_secs_f64();
        if dt >= 1.0 {
            let frames = self.snap.status.frames;
            self.fps = Some(frames.saturating_sub(f0) as f64 / dt);
            self.rate_window = (Instant::now(), frames);
        }
        self.read_trials();
        self.follow_trial();
    }
}

impl Drop for RunnerBackend {
    fn drop(&mut self) {
        // The handle's own Drop stops the runner and waits for it.
        self.handle.take();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downscale_averages_blocks_and_scales_points() {
        let width = 200;
        let height = 100;
        // Left half black, right half white.
        let pixels = (0..height)
            .flat_map(|_| (0..width).map(|x| if x < 100 { 0 } else { 255 }))
            .collect();
        let p = runner::Preview {
            width,
            height,
            pixels,
            points: vec![],
            t_s: 0.0,
        };
        let d = downscale(&p);
        assert_eq!((d.width, d.height), (66, 33));
        assert!((d.scale - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(d.pixels[0], 0);
        assert_eq!(d.pixels[65], 255);
        // The block straddling x = 100 (99..102) is a third black.
        assert_eq!(d.pixels[33], 170);
    }
}
