//! Simulated sessions: a simulated participant ([`participant`]) moving the
//! built-in phantom, a simulated investigator ([`investigator`]) stepping
//! through the protocol, and the glue that runs a whole session with them on
//! the real runner, tracker and store ([`run_demo`], [`resume_demo`]): what
//! `smg demo` and the end-to-end tests run.
//!
//! The demo renders the phantom at a working size of its own: `smg demo`
//! at the paper's and the scanner's 512 × 512 by default (`--size`), a
//! [`DemoConfig::new`] at 256 × 256 (a quarter of the pixels, what the
//! tests run; the tracker works at any size and the tissue motion,
//! `amp_px`, is given in pixels of that size). Everything
//! simulated is marked as such in the session's data: `investigator` is
//! `simulated` in `session.json` and the simulated seeds are listed there,
//! survey rows have `simulated = true`, the investigator's decisions carry
//! a mark in `events.csv`, and a note at the start of the session holds the
//! participant's and the investigator's settings (which a resume reads
//! back).

pub mod cohort;
pub mod investigator;
pub mod participant;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use serde::{Deserialize, Serialize};

use crate::frames::synthetic::{SyntheticParams, SyntheticSource};
use crate::frames::{SourceUri, SyntheticFrames};
use crate::protocol::Protocol;
use crate::session::engine::Engine;
use crate::session::records::EventKind;
use crate::session::runner::start::{start, Start, Started};
use crate::session::runner::{ClockMode, RunOutcome, Runner, RunnerOptions, SIMULATED_MARK};
use crate::session::store::{SourceRef, Store, TRIALS_FILE};
use crate::session::Label;
use crate::tracking::params::{PoseHoldParams, TrackingParams};
use investigator::{InvestigatorParams, SimInvestigator};
use participant::{Profile, SimParticipant};

/// Everything a simulated session is made of.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoConfig {
    pub protocol: PathBuf,
    /// The sessions root (`sessions/`).
    pub sessions: PathBuf,
    /// Participant label, e.g. `SIM01`.
    pub participant: String,
    /// Seed of the phantom (the participant and investigator have theirs).
    pub seed: u64,
    /// `None`: as fast as the CPU allows; `Some(1.0)`: real time.
    pub speed: Option<f64>,
    pub profile: Profile,
    pub investigator: InvestigatorParams,
    /// Working size of the phantom, px.
    pub width: usize,
    pub height: usize,
    /// Tissue motion at a full pose, px of the working size: the
    /// participant's motion range (paper fig. 7: large or tiny motions).
    pub amp_px: f64,
    /// Speckle noise of the phantom, grey levels.
    pub noise: f64,
    /// Keep the newest frame in the runner's status (a UI preview).
    #[serde(default)]
    pub preview: bool,
    /// Record every trial's frames losslessly (`smg demo --record`).
    #[serde(default)]
    pub record: bool,
    /// Tracker configuration (the default: `anchored`).
    #[serde(default)]
    pub tracker: crate::tracking::TrackerConfig,
    /// The participant's cohort in `session.json` (`sci`, `uninjured`).
    #[serde(default = "default_cohort")]
    pub cohort: String,
    /// Seconds each calibration pose is held before it is captured
    /// (`--pose-hold`; the session's own value is in `session.json`).
    #[serde(default = "default_pose_hold_s")]
    pub pose_hold_s: f64,
    /// 2-DOF coupling of the phantom (`synthetic:coupling=C`): the right
    /// motion also moves the tissue by this fraction of the up motion's.
    #[serde(default)]
    pub coupling: f64,
    /// `tracking.robust.multi_reference` (issue #22): every calibration
    /// pose a reference of the `anchored` tracker (on in its defaults
    /// since; this turns it on where the parameters had it off).
    #[serde(default)]
    pub multi_reference: bool,
    /// `tracking.robust.keyframes` (issue #22): the `anchored` tracker's
    /// online keyframes, with their default parameters (on in its
    /// defaults since; this turns them on where they were off).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub keyframes: bool,
    /// The 2-DOF mapping, where not the tracker configuration's own.
    #[serde(default)]
    pub mapping2: Option<crate::tracking::mapping::TwoDofMapping>,
}

fn default_cohort() -> String {
    "sci".into()
}

fn default_pose_hold_s() -> f64 {
    PoseHoldParams::default().hold_s
}

impl DemoConfig {
    /// The paper's protocol with a skilled participant `SIM01` whose
    /// self-selected motion at SCM is not viable and whose first
    /// calibration at TRA is too small (so both paths run).
    pub fn new(protocol: impl Into<PathBuf>, sessions: impl Into<PathBuf>, seed: u64) -> Self {
        let mut profile = Profile::skilled(seed);
        profile
            .weak
            .insert("SCM.selfSelected".into(), participant::Weakness::NotViable);
        profile.weak.insert(
            "TRA.prescribed".into(),
            participant::Weakness::Recalibrate(1),
        );
        DemoConfig {
            protocol: protocol.into(),
            sessions: sessions.into(),
            participant: "SIM01".into(),
            seed,
            speed: None,
            profile,
            investigator: InvestigatorParams {
                seed,
                ..InvestigatorParams::default()
            },
            width: 256,
            height: 256,
            amp_px: 12.0,
            noise: 6.0,
            preview: false,
            record: false,
            tracker: Default::default(),
            cohort: default_cohort(),
            pose_hold_s: default_pose_hold_s(),
            multi_reference: false,
            keyframes: false,
            coupling: 0.0,
            mapping2: None,
        }
    }

    fn source_params(&self) -> SyntheticParams {
        SyntheticParams {
            seed: self.seed,
            fps: 30.0,
            // Never ends within a session.
            frames: 1_000_000_000,
            width: self.width,
            height: self.height,
            amp: self.amp_px,
            noise: self.noise,
            dof: 1,
            coupling: self.coupling,
            ..SyntheticParams::default()
        }
    }
}

/// How a simulated session went.
#[derive(Debug, Clone)]
pub struct DemoReport {
    /// The session folder.
    pub dir: PathBuf,
    pub outcome: RunOutcome,
    /// `trials.csv`, one map of column → cell per row.
    pub trials: Vec<BTreeMap<String, String>>,
    /// Wall-clock time of the run.
    pub elapsed: Duration,
    /// Frames rendered and tracked.
    pub frames: u64,
    /// Session time at the end, s.
    pub session_s: f64,
    /// The simulated participant's profile name (`skilled`, `paper-P9`)
    /// and cohort.
    pub profile: String,
    pub cohort: String,
}

/// The prefix of the note that records a demo's configuration.
const CONFIG_NOTE: &str = "smg demo configuration: ";

/// Runs a new simulated session to its end (or until `stop` returns true,
/// checked after every action and frame; the session then stays in
/// progress).
pub fn run_demo(cfg: &DemoConfig) -> anyhow::Result<DemoReport> {
    run_demo_until(cfg, &mut |_| false)
}

/// As [`run_demo`], stopping early when `stop` says so.
pub fn run_demo_until(
    cfg: &DemoConfig,
    stop: &mut dyn FnMut(&Runner) -> bool,
) -> anyhow::Result<DemoReport> {
    let (runner, protocol) = new_demo_runner(cfg)?;
    drive(runner, &protocol, cfg, stop)
}

/// A new simulated session's runner (its folder created, its configuration
/// noted), with its protocol, for a caller that drives it itself: e.g. a
/// terminal UI through [`crate::session::runner::RunnerHandle::spawn_with`]
/// and a [`SimInvestigator`].
pub fn new_demo_runner(cfg: &DemoConfig) -> anyhow::Result<(Runner, Protocol)> {
    let protocol = Protocol::from_file(&cfg.protocol)?;
    let participant = Label::new(&cfg.participant)
        .with_context(|| format!("participant label {:?}", cfg.participant))?;
    let mut tracking = TrackingParams {
        hold: PoseHoldParams::held_for(cfg.pose_hold_s),
        ..TrackingParams::for_config(cfg.tracker)
    };
    if let Some(m) = cfg.mapping2 {
        tracking.mapping.two_dof = m;
    }
    tracking.robust.multi_reference |= cfg.multi_reference;
    if cfg.keyframes && tracking.robust.keyframes.is_none() {
        tracking.robust.keyframes = Some(Default::default());
    }
    let params = cfg.source_params();
    let Started { store, engine } = start(Start {
        sessions: &cfg.sessions,
        protocol_path: &cfg.protocol,
        protocol: &protocol,
        participant,
        cohort: cfg.cohort.clone(),
        investigator: "simulated".into(),
        source: SourceRef {
            uri: format!("synthetic:{}", params.to_query()),
            roi: None,
        },
        tracking: &tracking,
        extra_seeds: BTreeMap::from([
            ("phantom".to_string(), cfg.seed),
            ("sim_participant".to_string(), cfg.profile.seed),
            ("sim_investigator".to_string(), cfg.investigator.seed),
        ]),
    })?;
    let mut runner = build_runner(engine, store, &protocol, cfg, tracking)?;
    runner.log_event(
        EventKind::Note,
        &format!("{CONFIG_NOTE}{}", serde_json::to_string(cfg)?),
    )?;
    Ok((runner, protocol))
}

fn build_runner(
    engine: Engine,
    store: Store,
    _protocol: &Protocol,
    cfg: &DemoConfig,
    tracking: TrackingParams,
) -> anyhow::Result<Runner> {
    // OpenCV's worker threads split each Lucas–Kanade call's points; the
    // phantom renders between calls on threads of its own, so the cores are
    // not contended (measured: the anchored tracker's quick demo 4.9 s with
    // one thread, 3.3 s with two; the same numbers either way).
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as i32;
    // Only when it differs: a change is process-wide and crashes another
    // thread that is inside one of OpenCV's parallel loops (tests run
    // several demos at once).
    if opencv::core::get_num_threads()? != cores {
        opencv::core::set_num_threads(cores)?;
    }
    let t0 = engine.view().t_s;
    let who = SimParticipant::new(cfg.profile.clone(), t0);
    let source = SyntheticSource::with_script(cfg.source_params(), who.pose_fn());
    let options = RunnerOptions {
        clock: ClockMode::Simulated { speed: cfg.speed },
        tracking,
        simulated: true,
        preview: cfg.preview,
        record: cfg.record,
        ..RunnerOptions::default()
    };
    let mut runner = Runner::new(engine, store, Box::new(SyntheticFrames(source)), options)?;
    // The investigator's habit of reading the placement's suitability
    // (issue 20) includes asking for the motion at the attach step.
    who.set_attach_motion(cfg.investigator.use_suitability);
    let moved = who.clone();
    runner.set_probe_hook(Box::new(move || moved.reposition()));
    runner.set_view_hook(Box::new(move |v| who.observe(v)));
    Ok(runner)
}

/// Runs `runner` (from [`new_demo_runner`] or [`resume_demo_runner`],
/// perhaps with sinks added) with the simulated investigator to the end,
/// or until `stop` says so.
pub fn drive(
    mut runner: Runner,
    protocol: &Protocol,
    cfg: &DemoConfig,
    stop: &mut dyn FnMut(&Runner) -> bool,
) -> anyhow::Result<DemoReport> {
    let started = Instant::now();
    let flag = Arc::new(AtomicBool::new(false));
    let mut inv = StopWhen {
        inner: SimInvestigator::new(protocol, cfg.investigator.clone()),
        stop: flag.clone(),
    };
    let dir = runner.store().dir().to_path_buf();
    let outcome = runner
        .run_with(&mut inv, &mut |r| {
            if stop(r) {
                // Seen by the investigator's next decision.
                flag.store(true, Ordering::Relaxed);
            }
        })
        .with_context(|| format!("simulated session in {}", dir.display()))?;
    let frames = runner.status().frames;
    let session_s = runner.view().t_s;
    drop(runner);
    Ok(DemoReport {
        trials: read_table(&dir.join(TRIALS_FILE))?,
        dir,
        outcome,
        elapsed: started.elapsed(),
        frames,
        session_s,
        profile: cfg.profile.name.clone(),
        cohort: cfg.cohort.clone(),
    })
}

/// The simulated investigator, stopping the runner when asked to.
struct StopWhen {
    inner: SimInvestigator,
    stop: Arc<AtomicBool>,
}

impl crate::session::runner::Investigator for StopWhen {
    fn decide(
        &mut self,
        view: &crate::session::engine::View,
        status: &crate::session::runner::Status,
    ) -> crate::session::runner::Decision {
        if self.stop.load(Ordering::Relaxed) {
            return crate::session::runner::Decision::Stop;
        }
        self.inner.decide(view, status)
    }
    fn refused(&mut self, r: &crate::session::engine::Refused) {
        self.inner.refused(r);
    }
}

/// Continues the interrupted simulated session in `dir` at the step where it
/// stopped, with the configuration it was started with (`speed` may differ).
pub fn resume_demo(dir: &Path, speed: Option<f64>) -> anyhow::Result<DemoReport> {
    resume_demo_until(dir, speed, &mut |_| false)
}

/// As [`resume_demo`], stopping early when `stop` says so.
pub fn resume_demo_until(
    dir: &Path,
    speed: Option<f64>,
    stop: &mut dyn FnMut(&Runner) -> bool,
) -> anyhow::Result<DemoReport> {
    let (runner, protocol, cfg) = resume_demo_runner(dir, speed)?;
    drive(runner, &protocol, &cfg, stop)
}

/// The runner of [`resume_demo`], with its protocol and configuration.
pub fn resume_demo_runner(
    dir: &Path,
    speed: Option<f64>,
) -> anyhow::Result<(Runner, Protocol, DemoConfig)> {
    let crate::session::runner::reopen::Reopened {
        resumed: r,
        manifest: m,
        protocol,
        tracking,
        engine,
    } = crate::session::runner::reopen::reopen(dir)?;
    let mut cfg: DemoConfig = r
        .events
        .iter()
        .find_map(|e| {
            let d = e.detail.strip_prefix(CONFIG_NOTE)?;
            serde_json::from_str(d.strip_suffix(SIMULATED_MARK).unwrap_or(d)).ok()
        })
        .with_context(|| {
            format!(
                "{}: no `{}` note in events.csv; only sessions started by smg demo resume here",
                dir.display(),
                CONFIG_NOTE.trim_end_matches(": ")
            )
        })?;
    cfg.speed = speed;
    match SourceUri::parse(&m.source.uri)? {
        SourceUri::Synthetic(p) if p == cfg.source_params() => {}
        other => bail!(
            "{}: the session's source {other} is not the demo's phantom",
            dir.display()
        ),
    }
    let runner = build_runner(engine, r.store, &protocol, &cfg, tracking)?;
    Ok((runner, protocol, cfg))
}

/// A CSV log of a session as maps of column → cell (the one session-folder
/// reader's [`crate::session::folder::read_maps`]).
pub use crate::session::folder::read_maps as read_table;
