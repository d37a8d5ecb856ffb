//! [`RunnerBackend`]: the terminal UI's [`SessionBackend`] over a session
//! runner on its own thread ([`RunnerHandle`]), for real, recorded sessions
//! (`smg run`). Actions go to the runner's channel; the snapshot is the
//! runner's newest one, mapped to what the UI draws (view, points tracked,
//! source state, dropped frames, a downscaled preview).
//!
//! The trials are the runner's own [`TrialLog`](crate::session::trial_log::TrialLog),
//! published in its snapshot as it applies the engine's effects: what the
//! store wrote is what the UI shows, and the running trial's figures are
//! the same rows its per-frame file gets. The UI reads no session file.
//!
//! The participant's display, when the session has one, is the runner's
//! [`DisplayClient`], shared: its status is the snapshot's display line,
//! and the `D` key restarts it ([`SessionBackend::restart_display`]).

use std::sync::Arc;
use std::time::{Duration, Instant};

use super::backend::{Preview, SessionBackend, Snapshot, SourceStatus, TrackerStatus};
use crate::display::{DisplayClient, DisplayStatus};
use crate::protocol::Protocol;
use crate::session::engine::Action;
use crate::session::runner::{self, RunnerHandle, SourceState};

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
    /// Frames counted at the start of the current rate window.
    rate_window: (Instant, u64),
    fps: Option<f64>,
    /// The participant's display, or why there is none.
    display: Result<Arc<DisplayClient>, String>,
}

impl RunnerBackend {
    pub fn new(protocol: &Protocol, handle: RunnerHandle) -> RunnerBackend {
        let snap = handle.snapshot();
        let mut b = RunnerBackend {
            protocol: protocol.clone(),
            handle: Some(handle),
            snap,
            rate_window: (Instant::now(), 0),
            fps: None,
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
        match &before.finished {
            Some(Ok(end)) => return Err(format!("the session runner has ended ({end:?})")),
            Some(Err(e)) => return Err(format!("the session runner stopped: {e}")),
            None => {}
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
        Snapshot {
            view: self.snap.view.clone(),
            tracker: TrackerStatus {
                points_tracked: s.points_tracked as u32,
                points_total: s.points_selected as u32,
                dropped_frames: s.frames_dropped,
                quality: s.quality,
                suitability: s.suitability.clone(),
            },
            source: SourceStatus {
                uri: s.source_name.clone(),
                fault,
                fps: self.fps,
            },
            display_fault: match &self.display {
                Ok(c) => match c.status() {
                    DisplayStatus::Connected { .. } => c.last_rejection().map(|why| {
                        format!(
                            "connected, but {} state(s) refused: {why}",
                            c.counters().rejected
                        )
                    }),
                    s => Some(s.to_string().trim_start_matches("display: ").to_string()),
                },
                Err(why) => Some(why.clone()),
            },
            preview: s.preview.as_deref().map(downscale),
            trials: self.snap.trials.clone(),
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
