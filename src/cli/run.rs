//! `smg run`: a real, recorded session at the investigator's terminal.
//! Parses the arguments, shows the setup form (participant, cohort,
//! investigator, protocol, source), checks a live source for a few
//! seconds on the setup screen (`crate::tui::source_check`: a source that
//! fails sends the investigator back to the form, and no folder is made),
//! creates the session folder (validated
//! label; manifest with the protocol's sha256, the source URI, every
//! tracking parameter, the seeds), opens the source, and runs the session
//! runner in real time on its own thread with the terminal UI in the
//! foreground (`crate::tui::runner_backend`). `smg run --resume DIR`
//! reopens an interrupted session and continues at the step where it
//! stopped. Quitting stops the runner cleanly and leaves the session
//! resumable; the terminal is restored on every way out.
//!
//! The synthetic source is a dry-run stand-in for a probe: the built-in
//! phantom moved by the simulated participant of `crate::sim`, who holds
//! the poses a calibration asks for and follows the target in trials, so
//! the preview moves when asked to. Its frames are paced at their own
//! frame times, like a live probe's.
//!
//! The participant's display: by default `smg run` starts `smg display` as
//! a child on the X display `--display` names (default `$DISPLAY`), on a
//! free loopback port; `--display-addr HOST:PORT` connects to one already
//! running instead; `--no-display` runs without. The runner feeds it every
//! view and logs each trial's frame-to-screen latency in `trials.csv`. A
//! display that is missing (no X server) or dies is a line on stderr and
//! in the UI's status, never the end of the session: the client retries,
//! restarts a child that died, and `D` in the UI restarts it by hand. The
//! child goes with `smg run` (killed on the way out, and it exits by itself
//! if `smg run` is killed: `--parent-pid`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::AtomicU64;
use std::sync::Arc;

use anyhow::Context;
use clap::Args;

use super::signals::StopSignals;
use crate::display::{DisplayClient, DisplayFeed, SpawnOptions};
use crate::frames::synthetic::{SyntheticParams, SyntheticSource};
use crate::frames::{
    self, FrameSource, Paced, Preprocess, Roi, SourceEvent, SourceUri, SyntheticFrames,
    WorkingSource,
};
use crate::protocol::Protocol;
use crate::session::engine::Engine;
use crate::session::records::{EventKind, EventRow, Stamp};
use crate::session::runner::start::{start, Start, Started};
use crate::session::runner::{ClockMode, Runner, RunnerHandle, RunnerOptions};
use crate::session::store::{SourceRef, Store};
use crate::sim::participant::{Profile, SimParticipant};
use crate::tracking::params::{PoseHoldParams, TrackerConfig, TrackingParams};
use crate::tui::app::App;
use crate::tui::runner_backend::RunnerBackend;
use crate::tui::setup::{SetupForm, SetupScreen};
use crate::tui::style::Theme;

#[derive(Debug, Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub streams: super::streams::StreamArgs,
    /// The study script (protocols/*.toml).
    #[arg(long, required_unless_present = "resume")]
    pub protocol: Option<PathBuf>,
    /// Participant label: letters and digits only, e.g. P03.
    #[arg(long, required_unless_present = "resume")]
    pub participant: Option<String>,
    /// Frame source URI (synthetic, video:PATH, capture:N, igtl://HOST:PORT).
    #[arg(long, default_value = "synthetic")]
    pub source: String,
    /// Where session folders are created.
    #[arg(long, default_value = "sessions")]
    pub sessions: PathBuf,
    /// Continue the interrupted session in this folder.
    #[arg(long, conflicts_with_all = ["protocol", "participant"])]
    pub resume: Option<PathBuf>,
    /// X display of the participant's screen, for the display window smg
    /// run starts (e.g. :0; the investigator's terminal may be elsewhere).
    /// Default: $DISPLAY.
    #[arg(long, value_name = "X_DISPLAY", conflicts_with_all = ["display_addr", "no_display"])]
    pub display: Option<String>,
    /// Use the `smg display` already running at HOST:PORT instead of
    /// starting one.
    #[arg(long, value_name = "HOST:PORT", conflicts_with = "no_display")]
    pub display_addr: Option<String>,
    /// Run without the participant's display.
    #[arg(long)]
    pub no_display: bool,
    /// Region of interest in source pixels, cropped before resizing (as
    /// `smg track`); recorded in session.json. A resumed session uses its own.
    #[arg(long, value_name = "X,Y,W,H", value_parser = Roi::parse, conflicts_with = "resume")]
    pub roi: Option<Roi>,
    /// Do not record the trials' frames (by default every trial is
    /// recorded losslessly beside its per-frame file, for `smg replay`).
    #[arg(long)]
    pub no_record: bool,
    /// Tracker configuration (recorded in session.json; a resumed session
    /// keeps its own).
    #[arg(long, value_enum, default_value_t = TrackerConfig::default(), conflicts_with = "resume")]
    pub tracker: TrackerConfig,
    /// How long the setup screen checks a live source (igtl://, capture:)
    /// before the session folder is made, in seconds; 0 skips the check.
    #[arg(long, value_name = "S", default_value_t = crate::tui::source_check::CHECK_SECONDS,
          value_parser = check_seconds, conflicts_with = "resume")]
    pub check_seconds: f64,
    /// Seconds each calibration pose is held still before it is captured
    /// from the hold's frames (0: captured at once from the newest frame;
    /// recorded in session.json; a resumed session keeps its own).
    #[arg(long, value_name = "S", default_value_t = PoseHoldParams::default().hold_s,
          value_parser = pose_hold_s, conflicts_with = "resume")]
    pub pose_hold: f64,
}

fn check_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && (0.0..=600.0).contains(&v) => Ok(v),
        _ => Err(format!("{s:?} is not a number of seconds from 0 to 600")),
    }
}

/// `--pose-hold`: seconds, finite and not negative.
pub fn pose_hold_s(s: &str) -> Result<f64, String> {
    s.parse::<f64>()
        .ok()
        .filter(|x| x.is_finite() && *x >= 0.0)
        .ok_or_else(|| format!("{s:?} is not a number of seconds (0 or more)"))
}

/// The participant's display for a session: a client (which retries on
/// its own), or why there is none.
pub fn open_display(
    no_display: bool,
    addr: Option<&str>,
    x_display: Option<&str>,
) -> Result<Arc<DisplayClient>, String> {
    if no_display {
        return Err("off (--no-display)".into());
    }
    if let Some(addr) = addr {
        return Ok(Arc::new(DisplayClient::connect(addr)));
    }
    let x = x_display
        .map(str::to_string)
        .or_else(|| std::env::var("DISPLAY").ok());
    if let Err(why) = crate::display::xserver::probe(x.as_deref()) {
        eprintln!(
            "smg: the participant's display cannot start: {why}\n     \
             the session goes on without it; it starts by itself once that X display is \
             there (D in the session restarts it), or run with --no-display"
        );
    }
    let opts = SpawnOptions::this_executable(x)
        .map_err(|e| format!("cannot find the smg executable to start the display: {e}"))?;
    Ok(Arc::new(DisplayClient::spawn(opts)))
}

/// Working image size for sources other than the synthetic one (the
/// paper's 512 x 512).
const WORKING_SIZE: i32 = 512;

pub fn run(a: RunArgs) -> anyhow::Result<ExitCode> {
    let record = !a.no_record;
    // A missing liblsl is one line before anything else happens.
    let outputs = a.streams.load()?;
    let display = || {
        open_display(
            a.no_display,
            a.display_addr.as_deref(),
            a.display.as_deref(),
        )
    };
    if let Some(dir) = &a.resume {
        // Reopening writes to the folder: without a terminal, refuse first
        // (a folder that is not a session still says so).
        if dir.join("session.json").is_file() {
            need_terminal()?;
        }
        return resume(dir, display(), record, &outputs);
    }
    let protocol = a.protocol.expect("required by clap");
    let participant = a.participant.expect("required by clap");
    // Fail before the terminal is taken over when the label, the script or
    // the source is wrong, and before that when there is no terminal.
    crate::session::label::Label::new(&participant)
        .map_err(|e| anyhow::anyhow!("--participant {participant:?}: {e}"))?;
    Protocol::from_file(&protocol).with_context(|| "the protocol does not load".to_string())?;
    let roi = a.roi;
    check_roi(roi, &resolve_source(&a.source)?)?;
    need_terminal()?;
    let form = SetupForm::new(&participant, &protocol.display().to_string(), &a.source);
    // A live source is checked on the setup screen before the session
    // folder is made; one that fails sends the investigator back to the form.
    let screen = SetupScreen::new(form, roi, a.check_seconds);
    let Some(done) = crate::tui::run_setup(screen)? else {
        return Ok(ExitCode::SUCCESS);
    };
    let setup = done.values;
    let protocol_path = PathBuf::from(&setup.protocol);
    let protocol = Protocol::from_file(&protocol_path)?;
    let uri = resolve_source(&setup.source)?;
    check_roi(roi, &uri)?;
    let tracking = TrackingParams {
        hold: PoseHoldParams::held_for(a.pose_hold),
        ..TrackingParams::for_config(a.tracker)
    };
    let mut extra_seeds = BTreeMap::new();
    if let SourceUri::Synthetic(p) = &uri {
        extra_seeds.insert("phantom".into(), p.seed);
        extra_seeds.insert("sim_participant".into(), p.seed);
    }
    std::fs::create_dir_all(&a.sessions)
        .with_context(|| format!("create the sessions folder {}", a.sessions.display()))?;
    // The disk the recordings will need, said before the session starts;
    // below it, the investigator decides.
    let storage = if record {
        let measured = done.check.as_ref().and_then(|c| c.figures.rate_hz);
        let check = storage_check(&protocol, &uri, measured, &a.sessions)?;
        if !confirm_storage(&check, &a.sessions)? {
            return Ok(ExitCode::SUCCESS);
        }
        Some(check)
    } else {
        None
    };
    // From here on a SIGINT/SIGTERM/SIGHUP stops the session as a quit does.
    let signals = StopSignals::install().context("install the signal handlers")?;
    let Started { mut store, engine } = start(Start {
        sessions: &a.sessions,
        protocol_path: &protocol_path,
        protocol: &protocol,
        participant: setup.participant.clone(),
        cohort: setup.cohort.clone(),
        investigator: setup.investigator.clone(),
        source: SourceRef {
            uri: uri_string(&uri, &setup.source),
            roi,
        },
        tracking: &tracking,
        extra_seeds,
    })?;
    if let Some(c) = &done.check {
        // Provenance: what the source delivered just before the session.
        let detail = format!(
            "{} seconds={:.1} {}",
            c.verdict,
            c.seconds,
            c.figures.summary_line()
        );
        store.log_event(&EventRow::new(
            Stamp {
                t_s: 0.0,
                wall: store.manifest().started_at,
            },
            EventKind::SourceCheck,
            "",
            detail,
        ))?;
    }
    if let Some(c) = &storage {
        store.log_event(&EventRow::new(
            Stamp {
                t_s: 0.0,
                wall: store.manifest().started_at,
            },
            EventKind::Storage,
            "",
            c.detail(),
        ))?;
    }
    session(
        &protocol,
        engine,
        store,
        (&uri, roi),
        tracking,
        setup.participant.as_str(),
        Some(setup.cohort),
        display(),
        record,
        &outputs,
        &signals,
    )
}

/// `smg run --resume DIR`: the session continues at the step where it
/// stopped, with the protocol (unchanged), source and tracking parameters
/// it began with.
fn resume(
    dir: &Path,
    display: Result<Arc<DisplayClient>, String>,
    record: bool,
    outputs: &super::streams::Outputs,
) -> anyhow::Result<ExitCode> {
    let signals = StopSignals::install().context("install the signal handlers")?;
    let crate::session::runner::reopen::Reopened {
        resumed: r,
        manifest: m,
        protocol,
        tracking,
        engine,
    } = crate::session::runner::reopen::reopen(dir)?;
    let uri = SourceUri::parse(&m.source.uri)?;
    let roi = m.source.roi;
    check_roi(roi, &uri)?;
    need_terminal()?;
    session(
        &protocol,
        engine,
        r.store,
        (&uri, roi),
        tracking,
        m.participant.as_str(),
        Some(m.cohort.clone()),
        display,
        record,
        outputs,
        &signals,
    )
}

/// Runs the session: the runner on its thread in real time, the UI here.
#[allow(clippy::too_many_arguments)] // one call site each for new and resumed sessions
fn session(
    protocol: &Protocol,
    engine: Engine,
    store: Store,
    (uri, roi): (&SourceUri, Option<Roi>),
    tracking: TrackingParams,
    participant: &str,
    cohort: Option<String>,
    display: Result<Arc<DisplayClient>, String>,
    record: bool,
    outputs: &super::streams::Outputs,
    signals: &StopSignals,
) -> anyhow::Result<ExitCode> {
    let dir = store.dir().to_path_buf();
    let t0 = engine.view().t_s;
    let (source, who) = open_source(uri, roi, t0)?;
    let redraws = Arc::new(AtomicU64::new(0));
    let options = RunnerOptions {
        clock: ClockMode::Real,
        tracking,
        simulated: false,
        preview: true,
        redraws: Some(redraws.clone()),
        record,
        ..RunnerOptions::default()
    };
    let mut runner = match uri {
        // A live source that drops is opened again, by its URI, with
        // backoff; a synthetic or recorded one is not live.
        _ if uri.is_live() => {
            let uri = uri.clone();
            let reopen: crate::session::runner::Reopen = Box::new(move || {
                frames::open_working(&uri, roi, WORKING_SIZE, WORKING_SIZE)
                    .map(|s| Box::new(s) as Box<dyn FrameSource>)
                    .map_err(|e| e.to_string())
            });
            Runner::with_reconnect(
                engine,
                store,
                source,
                options,
                crate::session::runner::Reconnect {
                    reopen,
                    backoff: crate::session::runner::Backoff::default(),
                },
            )?
        }
        _ => Runner::new(engine, store, source, options)?,
    };
    if let Some(who) = who {
        runner.set_view_hook(Box::new(move |v| who.observe(v)));
    }
    if let Ok(client) = &display {
        runner.add_sink(Box::new(DisplayFeed::new(client.clone())))?;
    }
    outputs.attach(&mut runner)?;
    let closing_to = display.as_ref().ok().cloned();
    let handle = RunnerHandle::spawn(runner);
    // A terminal that goes away leaves the UI thread stuck: stopped here.
    signals.watch_terminal(handle.stopper());
    let backend = RunnerBackend::new(protocol, handle);
    let backend = match display {
        Ok(client) => backend.with_display(client),
        Err(why) => backend.without_display(why),
    };
    let mut app = App::new(backend, participant, cohort, Theme::from_env());
    // A stop signal ends the UI as a confirmed quit does.
    let ui = crate::tui::run_session_until(
        &mut app,
        &mut |_| signals.caught().is_some(),
        Some(&redraws),
    );
    // The terminal is restored; stop the runner whatever the UI's result.
    signals.leave_hung_up_terminal();
    let outcome = app.backend.stop();
    let caught = signals.caught();
    if caught.is_none() {
        ui?;
    }
    let outcome = outcome.with_context(|| format!("the session in {}", dir.display()))?;
    let finished = matches!(
        outcome,
        Some(crate::session::runner::RunOutcome::Finished(_))
    );
    // The participant is left a closing screen, not a black one: the
    // session is over, or paused to be continued.
    if let Some(client) = closing_to {
        let over = match &outcome {
            Some(crate::session::runner::RunOutcome::Finished(o)) => Some(*o),
            _ => None,
        };
        client.close(
            crate::display::feed::closing_state(over),
            std::time::Duration::from_secs(1),
        );
    }
    // Not println!: after a SIGHUP there may be no terminal to print to.
    use std::io::Write;
    let mut out = std::io::stdout();
    if let Some(sig) = caught {
        let _ = writeln!(out, "smg run: stopped on {}", StopSignals::name(sig));
    }
    let _ = if finished {
        writeln!(out, "session folder: {} (session over)", dir.display())
    } else {
        writeln!(
            out,
            "session folder: {}\ncontinue with: smg run --resume {}",
            dir.display(),
            dir.display()
        )
    };
    Ok(caught.map_or(ExitCode::SUCCESS, StopSignals::exit_code))
}

/// What the protocol's recordings need at the frame size they are recorded
/// at (the phantom's own, else the working size) and the source's rate
/// (measured by the setup's check, else the protocol's), against the free
/// space in `sessions`.
fn storage_check(
    protocol: &Protocol,
    uri: &SourceUri,
    measured_hz: Option<f64>,
    sessions: &Path,
) -> anyhow::Result<crate::session::storage::Check> {
    use crate::session::storage;
    let (w, h, own_hz) = match uri {
        SourceUri::Synthetic(p) => (p.width as u32, p.height as u32, Some(p.fps)),
        _ => (WORKING_SIZE as u32, WORKING_SIZE as u32, None),
    };
    let fps = measured_hz
        .or(own_hz)
        .filter(|r| r.is_finite() && *r > 0.0)
        .unwrap_or_else(|| protocol.frame_rate_hz());
    let need = storage::estimate(crate::protocol::outline::trial_seconds(protocol), w, h, fps);
    let free = storage::free_bytes(sessions)
        .with_context(|| format!("the free space in {}", sessions.display()))?;
    Ok(storage::Check { need, free })
}

/// Says what the recordings need and what is free; below it, asks whether
/// to start anyway (`y`). True to start.
fn confirm_storage(
    check: &crate::session::storage::Check,
    sessions: &Path,
) -> anyhow::Result<bool> {
    use std::io::{BufRead, Write};
    let mut out = std::io::stdout();
    writeln!(out, "smg run: {}", check.line(sessions))?;
    if !check.low() {
        return Ok(true);
    }
    write!(out, "Start the session anyway? [y/N] ")?;
    out.flush()?;
    let mut answer = String::new();
    std::io::stdin().lock().read_line(&mut answer)?;
    let yes = matches!(answer.trim(), "y" | "Y" | "yes" | "Yes");
    if !yes {
        writeln!(out, "smg run: not started; no session folder was made")?;
    }
    Ok(yes)
}

/// `smg run` is driven from the investigator's terminal: without one
/// (stdin or stdout redirected, `setsid`, `ssh host smg run` without `-t`)
/// it says so in one line instead of failing to take the terminal over.
fn need_terminal() -> anyhow::Result<()> {
    use std::io::IsTerminal;
    if std::io::stdin().is_terminal() && std::io::stdout().is_terminal() {
        return Ok(());
    }
    anyhow::bail!(
        "smg run needs a terminal (its standard input and output are not one); run it in a \
         terminal, over SSH with `ssh -t`, or use `smg demo --headless` for a session without one"
    )
}

/// Parses a source URI; a synthetic one gets the dry-run stand-in's
/// settings for whatever it leaves out: a source that never ends within a
/// session, a 256 x 256 phantom (`sim::DemoConfig::new`'s) and its 12 px motion range.
fn resolve_source(s: &str) -> anyhow::Result<SourceUri> {
    let uri = SourceUri::parse(s).with_context(|| format!("source {s:?}"))?;
    Ok(match uri {
        SourceUri::Synthetic(mut p) => {
            let query = s.split_once(':').map_or("", |(_, q)| q);
            let has = |k: &str| {
                query
                    .split(',')
                    .any(|kv| kv.split_once('=').is_some_and(|(key, _)| key == k))
            };
            if !has("frames") {
                p.frames = 1_000_000_000;
            }
            if !has("size") {
                p.width = 256;
                p.height = 256;
            }
            if !has("amp") {
                p.amp = 12.0;
            }
            SourceUri::Synthetic(p)
        }
        other => other,
    })
}

/// The URI as recorded in `session.json`: every synthetic parameter
/// spelled out, other URIs as given.
fn uri_string(uri: &SourceUri, given: &str) -> String {
    match uri {
        SourceUri::Synthetic(p) => format!("synthetic:{}", p.to_query()),
        _ => given.to_string(),
    }
}

/// Opens the source; a synthetic one comes with the simulated participant
/// who moves it (`t0`: the session time the runner starts at).
fn open_source(
    uri: &SourceUri,
    roi: Option<Roi>,
    t0: f64,
) -> anyhow::Result<(Box<dyn FrameSource>, Option<SimParticipant>)> {
    Ok(match uri {
        SourceUri::Synthetic(p) => {
            let params: SyntheticParams = p.clone();
            let (w, h) = (params.width as i32, params.height as i32);
            let who = SimParticipant::new(Profile::skilled(params.seed), t0);
            let source = SyntheticSource::with_script(params, who.pose_fn());
            let mut frames: Box<dyn FrameSource> = Box::new(SyntheticFrames(source));
            if roi.is_some() {
                // The crop, resized back to the phantom's own size.
                frames = Box::new(WorkingSource::new(frames, Preprocess::new(roi, w, h)));
            }
            (Box::new(Paced::new(frames)), Some(who))
        }
        SourceUri::Video(_) => (
            Box::new(Paced::new(Box::new(frames::open_working(
                uri,
                roi,
                WORKING_SIZE,
                WORKING_SIZE,
            )?))),
            None,
        ),
        _ => (
            Box::new(frames::open_working(uri, roi, WORKING_SIZE, WORKING_SIZE)?),
            None,
        ),
    })
}

/// Checks an ROI against the source's frame size where that is known
/// before the session starts (the phantom's size; a video's first frame).
/// A live source's frames are checked as they come: an ROI outside them is
/// a source fault the UI shows, naming the ROI and the frame size.
fn check_roi(roi: Option<Roi>, uri: &SourceUri) -> anyhow::Result<()> {
    let Some(r) = roi else {
        return Ok(());
    };
    let size = match uri {
        SourceUri::Synthetic(p) => Some((p.width as i32, p.height as i32)),
        SourceUri::Video(_) => {
            use opencv::prelude::MatTraitConst;
            let mut probe = frames::open(uri)?;
            match probe.next_event() {
                SourceEvent::Frame(f) => Some((f.image.cols(), f.image.rows())),
                _ => None,
            }
        }
        _ => None,
    };
    if let Some((w, h)) = size {
        r.check_inside(w, h)
            .map_err(|m| anyhow::anyhow!("--roi: {m}"))?;
    }
    Ok(())
}
