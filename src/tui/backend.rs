//! What the investigator's UI needs from a session, as one small trait
//! ([`SessionBackend`]): send an investigator action, read a [`Snapshot`]
//! (the engine's view, tracker and source status, the preview image, the
//! trials so far). The UI never owns the engine, the store or the tracker;
//! it reads the newest snapshot and sends actions, so drawing can never
//! stall tracking.
//!
//! The in-process [`EngineBackend`] lives here: a pure engine with a
//! simulated participant whose samples are generated directly on a
//! simulated clock (tests, dry runs); real sessions implement the trait over
//! the session runner. [`TrialLog`] turns engine
//! effects into the running and finished trial figures either can report.

use crate::protocol::{PlanKind, Pose, Protocol};
use crate::session::engine::{
    Action, Display, Effect, Engine, EngineOptions, Input, Sample, SessionOutcome, TrackedPoint,
    View,
};
pub use crate::session::trial_log::{FinishedTrial, RunningTrial, TrialLog};

/// The session as the UI draws it, at one moment.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    pub view: View,
    pub tracker: TrackerStatus,
    pub source: SourceStatus,
    /// The participant's display: `None` when it is connected and well,
    /// otherwise what is wrong (shown, never hidden).
    pub display_fault: Option<String>,
    pub preview: Option<Preview>,
    pub trials: TrialLog,
    /// Where the session's files are, when there are files.
    pub session_dir: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrackerStatus {
    /// Points optical flow still tracks, of those selected.
    pub points_tracked: u32,
    pub points_total: u32,
    /// Frames the tracker could not keep up with (dropped before tracking).
    pub dropped_frames: u64,
    /// Tracking quality (in use, lost, re-found, confidence, warning),
    /// where the backend knows it.
    pub quality: Option<crate::tracking::quality::TrackQuality>,
    /// The placement's suitability readout (issue 20), once enough frames
    /// are in, where the backend computes it.
    pub suitability: Option<crate::tracking::suitability::Readout>,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct SourceStatus {
    pub uri: String,
    /// The latest fault (disconnect, bad frames), `None` while frames flow.
    pub fault: Option<String>,
    pub fps: Option<f64>,
}

/// The newest ultrasound frame, downscaled, as 8-bit gray pixels, with the
/// tracker's current point positions.
#[derive(Debug, Clone, PartialEq)]
pub struct Preview {
    pub width: usize,
    pub height: usize,
    /// Row-major, `width * height` bytes.
    pub pixels: Vec<u8>,
    /// Preview pixels per working-image pixel (points are in working px).
    pub scale: f64,
    pub points: Vec<TrackedPoint>,
}

/// A session the UI can drive.
pub trait SessionBackend {
    /// The protocol the session walks (surveys, placements, tasks).
    fn protocol(&self) -> &Protocol;
    /// Sends an investigator action; `Err` says why it was refused.
    fn send(&mut self, action: Action) -> Result<(), String>;
    fn snapshot(&self) -> Snapshot;
    /// Called once per UI loop turn; a backend with its own threads needs
    /// nothing here.
    fn poll(&mut self) {}
    /// Whether the session has a participant's display the investigator can
    /// restart (the `D` key).
    fn has_display(&self) -> bool {
        false
    }
    /// Restarts the participant's display (reconnects, or starts the
    /// process again); `Ok` says what was done. The session's data is not
    /// touched.
    fn restart_display(&mut self) -> Result<String, String> {
        Err("this session has no participant display".into())
    }
}

/// Samples per simulated second: a power of two, so times add up exactly.
pub const SIM_RATE_HZ: f64 = 32.0;

/// The in-process backend: an [`Engine`] with a simulated participant on a
/// simulated clock. Nothing is written to disk; every action sent and every
/// effect produced are kept for tests to check.
#[derive(Debug, Clone)]
pub struct EngineBackend {
    protocol: Protocol,
    engine: Engine,
    /// Simulated seconds since the session started.
    t_s: f64,
    pub actions: Vec<Action>,
    pub effects: Vec<Effect>,
    trials: TrialLog,
    points: Vec<TrackedPoint>,
    source_uri: String,
    source_fault: Option<String>,
    dropped_frames: u64,
    display_fault: Option<String>,
    /// Points the simulated tracker has lost (from the end of the list).
    lost_points: usize,
    /// The suitability readout over the simulated points, restarted at
    /// each attach and calibration step as the runner's is.
    suitability: Option<crate::tracking::suitability::LiveReadout>,
}

impl EngineBackend {
    pub fn new(protocol: &Protocol, seed: u64, options: EngineOptions) -> EngineBackend {
        let mut engine = Engine::new(protocol, seed, options);
        let effects = engine.take_effects();
        let mut b = EngineBackend {
            protocol: protocol.clone(),
            engine,
            t_s: 0.0,
            actions: Vec::new(),
            effects: Vec::new(),
            trials: TrialLog::default(),
            points: pose_points(Pose::Neutral, 0.0),
            source_uri: "simulated".into(),
            source_fault: None,
            dropped_frames: 0,
            display_fault: None,
            lost_points: 0,
            suitability: None,
        };
        b.record(effects);
        b
    }

    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    pub fn t_s(&self) -> f64 {
        self.t_s
    }

    fn record(&mut self, effects: Vec<Effect>) {
        for e in &effects {
            self.trials.apply(e);
            if let Effect::EnterStep { index, .. } = e {
                let kind = self.engine.plan().get(*index).map(|s| &s.kind);
                let dof = kind.and_then(|k| k.calibration_dof());
                self.suitability =
                    (dof.is_some() || matches!(kind, Some(PlanKind::Attach))).then(|| {
                        // No image here: the simulated points' corner
                        // quality is a textured image's.
                        let reference: Vec<crate::tracking::mapping::Point> = self
                            .points
                            .iter()
                            .map(|p| crate::tracking::mapping::Point::new(p.x, p.y))
                            .collect();
                        let n = reference.len();
                        crate::tracking::suitability::LiveReadout::new(
                            reference,
                            vec![SIM_CORNER_QUALITY; n],
                            dof.unwrap_or(1),
                            Default::default(),
                        )
                        .with_cadence(
                            crate::tracking::suitability::LiveReadout::WINDOW,
                            8,
                            32,
                        )
                    });
            }
        }
        self.effects.extend(effects);
    }

    /// Runs the simulated participant and tracker for `seconds`: one sample
    /// every 1/32 s, the participant holding the pose the calibration asks
    /// for and following the target (with a small, steady error) in trials.
    pub fn advance(&mut self, seconds: f64) {
        let end = self.t_s + seconds;
        while self.t_s + 1.0 / SIM_RATE_HZ <= end + 1e-9 {
            self.t_s += 1.0 / SIM_RATE_HZ;
            let sample = self.participant();
            let out = self
                .engine
                .handle(Input::Sample(sample))
                .expect("samples are never refused");
            self.record(out);
        }
    }

    /// The simulated source stops: the engine hears of it (a running trial
    /// is interrupted) and the fault stays on screen.
    pub fn lose_source(&mut self, reason: &str) {
        self.source_fault = Some(reason.to_string());
        let out = self
            .engine
            .handle(Input::SourceLost {
                reason: reason.to_string(),
            })
            .expect("faults are never refused");
        self.record(out);
    }

    pub fn set_dropped_frames(&mut self, n: u64) {
        self.dropped_frames = n;
    }

    pub fn set_display_fault(&mut self, fault: Option<String>) {
        self.display_fault = fault;
    }

    pub fn set_lost_points(&mut self, n: usize) {
        self.lost_points = n;
    }

    pub fn set_source_uri(&mut self, uri: &str) {
        self.source_uri = uri.to_string();
    }

    fn participant(&mut self) -> Sample {
        let view = self.engine.view();
        let t = self.t_s;
        let wobble = 0.02 * (t * 2.3).sin();
        let (pose, cursor_y, cursor_x) = match (&view.display, view.step.as_ref().map(|s| &s.kind))
        {
            (Display::Calibration { awaiting, .. }, _) => {
                (awaiting.unwrap_or(self.last_pose(&view)), None, None)
            }
            (Display::Task1d { target_y, .. }, _) => (
                Pose::Neutral,
                Some(target_y.unwrap_or(0.5 + 0.3 * (t * 1.1).sin()) + wobble),
                None,
            ),
            (Display::Task2d { target, .. }, _) => {
                let (x, y) = target.unwrap_or((0.4 + 0.2 * (t * 0.9).sin(), 0.6));
                (
                    Pose::Neutral,
                    Some((y + wobble).clamp(0.0, 1.0)),
                    Some((x - wobble).clamp(0.0, 1.0)),
                )
            }
            _ => (Pose::Neutral, Some(0.5), None),
        };
        let two_d = matches!(
            view.step.as_ref().map(|s| &s.kind),
            Some(PlanKind::Task2d { .. } | PlanKind::Practice2d { .. })
        );
        let mut pts = pose_points(pose, t);
        let n = pts.len();
        for p in pts.iter_mut().skip(n.saturating_sub(self.lost_points)) {
            p.tracked = false;
        }
        self.points = pts.clone();
        if let Some(s) = &mut self.suitability {
            let pos: Vec<crate::tracking::mapping::Point> = pts
                .iter()
                .map(|p| crate::tracking::mapping::Point::new(p.x, p.y))
                .collect();
            let ok: Vec<bool> = pts.iter().map(|p| p.tracked).collect();
            s.push(&pos, &ok);
        }
        let ok = pts.iter().filter(|p| p.tracked).count() as u32;
        Sample {
            t_s: t,
            cursor_y,
            cursor_x: if two_d {
                cursor_x.or(Some(0.5))
            } else {
                cursor_x
            },
            points_ok: ok,
            points: Some(pts),
        }
    }

    /// The last pose captured in the current calibration (the participant
    /// stays there once every pose is in).
    fn last_pose(&self, view: &View) -> Pose {
        // The 2-DOF calibration (the one with an orthogonality test) ends
        // at the right pose, the 1-D one at down.
        if view
            .step
            .as_ref()
            .is_some_and(|s| s.kind.orthogonality().is_some())
        {
            Pose::Right
        } else {
            Pose::Down
        }
    }

    /// A small synthetic B-mode-like frame: speckle whose bright bands move
    /// with the participant's pose.
    fn preview(&self) -> Preview {
        const W: usize = 64;
        let shift = self.points.first().map_or(0.0, |p| p.y - POINT_Y0) / 8.0;
        let mut pixels = Vec::with_capacity(W * W);
        for y in 0..W {
            for x in 0..W {
                let band = ((y as f64 - shift) * 0.35).sin() * 0.5 + 0.5;
                let h = (x as u64)
                    .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                    .wrapping_add((y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F));
                let speckle = ((h >> 33) % 64) as f64;
                let depth = 1.0 - y as f64 / W as f64 * 0.6;
                pixels.push(((band * 150.0 + speckle) * depth).min(255.0) as u8);
            }
        }
        Preview {
            width: W,
            height: W,
            pixels,
            scale: W as f64 / 512.0,
            points: self.points.clone(),
        }
    }
}

const POINT_Y0: f64 = 160.0;

/// The simulated points' corner quality (grey levels per px), that of a
/// well-textured image.
const SIM_CORNER_QUALITY: f64 = 10.0;

/// Twelve points across the working image, placed for `pose`: up 12 px
/// above neutral, down 12 px below, right 12 px to the side; a faint
/// tremor with time.
pub fn pose_points(pose: Pose, t_s: f64) -> Vec<TrackedPoint> {
    let (dx, dy) = match pose {
        Pose::Neutral => (0.0, 0.0),
        Pose::Up => (0.0, -12.0),
        Pose::Down => (0.0, 12.0),
        Pose::Right => (12.0, 0.0),
    };
    let tremor = 0.2 * (t_s * 7.0).sin();
    (0..12)
        .map(|i| TrackedPoint {
            x: 112.0 + 96.0 * (i % 4) as f64 + dx + tremor,
            y: POINT_Y0 + 80.0 * (i / 4) as f64 + dy,
            tracked: true,
        })
        .collect()
}

impl SessionBackend for EngineBackend {
    fn protocol(&self) -> &Protocol {
        &self.protocol
    }

    fn send(&mut self, action: Action) -> Result<(), String> {
        self.actions.push(action.clone());
        match self.engine.handle(Input::Action(action)) {
            Ok(out) => {
                self.record(out);
                Ok(())
            }
            Err(refused) => {
                self.actions.pop();
                Err(refused.to_string())
            }
        }
    }

    fn snapshot(&self) -> Snapshot {
        let ok = self.points.iter().filter(|p| p.tracked).count() as u32;
        Snapshot {
            view: self.engine.view(),
            tracker: TrackerStatus {
                points_tracked: ok,
                points_total: self.points.len() as u32,
                dropped_frames: self.dropped_frames,
                quality: None,
                suitability: self.suitability.as_ref().and_then(|s| s.readout()).cloned(),
            },
            source: SourceStatus {
                uri: self.source_uri.clone(),
                fault: self.source_fault.clone(),
                fps: Some(SIM_RATE_HZ),
            },
            display_fault: self.display_fault.clone(),
            preview: Some(self.preview()),
            trials: self.trials.clone(),
            session_dir: None,
        }
    }
}

impl<B: SessionBackend + ?Sized> SessionBackend for Box<B> {
    fn protocol(&self) -> &Protocol {
        (**self).protocol()
    }
    fn send(&mut self, action: Action) -> Result<(), String> {
        (**self).send(action)
    }
    fn snapshot(&self) -> Snapshot {
        (**self).snapshot()
    }
    fn poll(&mut self) {
        (**self).poll()
    }
}

/// Whether the session is over, and how.
pub fn outcome(s: &Snapshot) -> Option<SessionOutcome> {
    s.view.outcome
}

/// An [`EngineBackend`] whose simulated clock follows the wall clock: a dry
/// run at the keyboard.
#[derive(Debug, Clone)]
pub struct RealTime {
    pub inner: EngineBackend,
    started: std::time::Instant,
}

impl RealTime {
    pub fn new(inner: EngineBackend) -> RealTime {
        RealTime {
            inner,
            started: std::time::Instant::now(),
        }
    }
}

impl SessionBackend for RealTime {
    fn protocol(&self) -> &Protocol {
        self.inner.protocol()
    }
    fn send(&mut self, action: Action) -> Result<(), String> {
        self.inner.send(action)
    }
    fn snapshot(&self) -> Snapshot {
        self.inner.snapshot()
    }
    fn poll(&mut self) {
        let now = self.started.elapsed().as_secs_f64();
        let behind = now - self.inner.t_s();
        if behind > 0.0 {
            self.inner.advance(behind);
        }
    }
}
