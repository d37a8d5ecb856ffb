//! `smg demo`: the whole protocol (the paper's by default) on the built-in
//! phantom with a simulated participant and investigator, simulated time,
//! and a real session folder; it ends by printing where the folder is and a
//! summary table of the errors per placement and motion. `--resume DIR`
//! continues an interrupted demo session where it stopped.
//!
//! With a terminal it runs in the investigator's terminal UI (the one of
//! `smg run`, over the same runner), driven by the simulated investigator:
//! the session goes by live, keys still work (an investigator's action
//! overrules the simulated one; `q` stops, resumable), and the UI closes by
//! itself a few seconds after the session ends. When an X display is there
//! (`DISPLAY` set and an X server answering) the participant's display is
//! started too and fed, with each trial's latency in `trials.csv`. It runs
//! headless (no UI, no display, exactly as fast as before) when asked
//! (`--headless`) or when stdout is not a terminal; the table's header says
//! how it ran.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::{Args, ValueEnum};

use super::signals::StopSignals;
use crate::display::{DisplayClient, DisplayFeed};
use crate::protocol::Protocol;
use crate::session::runner::{RunOutcome, Runner, RunnerHandle};
use crate::session::store::TRIALS_FILE;
use crate::sim::cohort;
use crate::sim::investigator::SimInvestigator;
use crate::sim::participant::Profile;
use crate::sim::{self, DemoConfig, DemoReport};
use crate::tracking::params::PoseHoldParams;
use crate::tracking::TrackerConfig;
use crate::tui::app::{App, Modal};
use crate::tui::runner_backend::RunnerBackend;
use crate::tui::style::Theme;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Skill {
    Skilled,
    Unskilled,
}

/// A simulated cohort (`--cohort`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Cohort {
    /// Nine people like the seed paper's (three SCI survivors, six
    /// uninjured; `sim::cohort`).
    Paper,
}

#[derive(Debug, Args)]
pub struct DemoArgs {
    #[command(flatten)]
    pub streams: super::streams::StreamArgs,
    /// Protocol script.
    #[arg(long, default_value = "protocols/paper.toml")]
    pub protocol: PathBuf,
    /// No terminal UI (the default when stdout is not a terminal).
    #[arg(long)]
    pub headless: bool,
    /// Pace simulated time at X times real time (1 = real time); without
    /// it the demo runs as fast as the CPU allows.
    #[arg(long, value_name = "X", value_parser = positive)]
    pub speed: Option<f64>,
    /// Sessions root folder.
    #[arg(long, default_value = "sessions")]
    pub sessions: PathBuf,
    /// Seed of the phantom, the simulated participant and investigator.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Continue the interrupted demo session in this folder.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["protocol", "sessions", "seed", "participant", "skill", "amp", "record", "cohort", "participants"])]
    pub resume: Option<PathBuf>,
    /// Participant label (letters and digits) of a single participant.
    #[arg(long, default_value = "SIM01", conflicts_with = "participants")]
    pub participant: String,
    /// One of the fixed test profiles instead of a paper-like participant
    /// (the default is the paper-like cohort's median participant). With
    /// `--participants`, every participant has this profile.
    #[arg(long, value_enum)]
    pub skill: Option<Skill>,
    /// Run a whole simulated cohort, one session per participant, headless
    /// (`paper`: nine like the seed paper's, P01..P09).
    #[arg(long, value_enum)]
    pub cohort: Option<Cohort>,
    /// Run N simulated participants, labelled P01..PNN, one session each,
    /// headless; participant i is the paper-like cohort's member
    /// ((i - 1) mod 9) + 1, its seed derived from --seed and i.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=99))]
    pub participants: Option<u32>,
    /// Tissue motion at a full pose, px of a 256x256 working image (scaled
    /// with `--size`: twice that at 512x512): the participant's motion
    /// range (e.g. 2 for tiny motions); default 12 for `--skill`, the
    /// paper-like participant's own otherwise.
    #[arg(long, value_parser = positive)]
    pub amp: Option<f64>,
    /// Working size of the phantom: the scanner's and the paper's 512x512
    /// by default (256x256 before issue 26: a quarter of the pixels, other
    /// numbers for the same seed). Recorded in `session.json` (the source).
    #[arg(long, value_name = "WxH", default_value = "512x512",
          value_parser = crate::frames::parse_size, conflicts_with = "resume")]
    pub size: (i32, i32),
    /// In the terminal UI, do not start the participant's display even
    /// when an X display is there.
    #[arg(long)]
    pub no_display: bool,
    /// X display of the participant's screen in the terminal UI (as
    /// `smg run --display`, e.g. :0). Default: $DISPLAY.
    #[arg(long, value_name = "X_DISPLAY", conflicts_with_all = ["display_addr", "no_display"])]
    pub display: Option<String>,
    /// Use the `smg display` already running at HOST:PORT (as `smg run
    /// --display-addr`).
    #[arg(long, value_name = "HOST:PORT", conflicts_with = "no_display")]
    pub display_addr: Option<String>,
    /// Record every trial's frames losslessly beside its per-frame file
    /// (FFV1 video, its index and the tracker's start state), for
    /// `smg replay`. Off by default: the demo stays fast.
    #[arg(long)]
    pub record: bool,
    /// Tracker configuration (recorded in session.json).
    #[arg(long, value_enum, default_value_t = TrackerConfig::default(), conflicts_with = "resume")]
    pub tracker: TrackerConfig,
    /// Seconds each calibration pose is held still before it is captured
    /// (as `smg run --pose-hold`; recorded in session.json).
    #[arg(long, value_name = "S", default_value_t = PoseHoldParams::default().hold_s,
          value_parser = super::run::pose_hold_s, conflicts_with = "resume")]
    pub pose_hold: f64,
    /// Couple the phantom's second motion to the first (0 to 1): the
    /// right motion also moves the tissue by this fraction of the up
    /// motion's (`synthetic:coupling=C`), for the 2-DOF phase.
    #[arg(long, value_name = "C", value_parser = fraction, default_value_t = 0.0, conflicts_with = "resume")]
    pub coupling: f64,
    /// The 2-DOF mapping (default: the tracker configuration's own,
    /// `joint` for anchored, `paper` for paper).
    #[arg(long, value_enum, conflicts_with = "resume")]
    pub mapping2: Option<crate::tracking::mapping::TwoDofMapping>,
    /// The simulated investigator reads the placement's suitability at
    /// each attach step while the participant makes the motion, and moves
    /// the probe on "poor" (at most twice) before a calibration is spent
    /// (issue 20). Off by default: the demo's numbers for a seed stay as
    /// they were.
    #[arg(long, conflicts_with = "resume")]
    pub read_suitability: bool,
}

fn fraction(s: &str) -> Result<f64, String> {
    s.parse::<f64>()
        .ok()
        .filter(|v| (0.0..=1.0).contains(v))
        .ok_or_else(|| format!("expected a fraction from 0 to 1, got {s:?}"))
}

fn positive(s: &str) -> Result<f64, String> {
    s.parse::<f64>()
        .ok()
        .filter(|x| x.is_finite() && *x > 0.0)
        .ok_or_else(|| format!("{s:?} is not a positive number"))
}

pub fn run(a: DemoArgs) -> anyhow::Result<ExitCode> {
    // A missing liblsl is one line before anything else happens.
    let outputs = a.streams.load()?;
    if a.cohort.is_some() || a.participants.is_some() {
        return run_cohort(&a);
    }
    let headless_why = if a.headless {
        "headless, as asked"
    } else if !std::io::stdout().is_terminal() {
        "headless: stdout is not a terminal"
    } else {
        return run_tui(a, &outputs);
    };
    // A SIGINT/SIGTERM/SIGHUP stops the session as a quit does.
    let signals = StopSignals::install().context("install the signal handlers")?;
    // Headless: no terminal to restore, so a SIGHUP leaves it at once.
    let mut stop = |_: &Runner| {
        signals.leave_hung_up_terminal();
        signals.caught().is_some()
    };
    let report = match &a.resume {
        Some(dir) => {
            let (mut runner, protocol, cfg) = sim::resume_demo_runner(dir, a.speed)
                .with_context(|| format!("resume {}", dir.display()))?;
            outputs.attach(&mut runner)?;
            sim::drive(runner, &protocol, &cfg, &mut stop)
                .with_context(|| format!("resume {}", dir.display()))?
        }
        None => {
            let cfg = config(&a);
            eprintln!(
                "smg demo: {} with a simulated {} participant ({headless_why})",
                a.protocol.display(),
                cfg.profile.name
            );
            let (mut runner, protocol) = sim::new_demo_runner(&cfg)?;
            outputs.attach(&mut runner)?;
            sim::drive(runner, &protocol, &cfg, &mut stop)?
        }
    };
    closing(&report, headless_why, &signals, false)
}

/// The closing lines (the summary; how to continue a stopped session) and
/// the exit code: 0 when the session ended, 1 when it was stopped, 128 +
/// the signal's number when a signal stopped it. Not `print!`: after a
/// SIGHUP there may be no terminal to print to.
fn closing(
    report: &DemoReport,
    how: &str,
    signals: &StopSignals,
    continue_line: bool,
) -> anyhow::Result<ExitCode> {
    use std::io::Write;
    signals.leave_hung_up_terminal();
    let mut out = std::io::stdout();
    let caught = signals.caught();
    if let Some(sig) = caught {
        let _ = writeln!(out, "smg demo: stopped on {}", StopSignals::name(sig));
    }
    let _ = write!(out, "{}", summary(report, how));
    if report.outcome == RunOutcome::Stopped && (continue_line || caught.is_some()) {
        let _ = writeln!(
            out,
            "continue with: smg demo --resume {}",
            report.dir.display()
        );
    }
    Ok(match (report.outcome, caught) {
        (RunOutcome::Finished(_), _) => ExitCode::SUCCESS,
        (RunOutcome::Stopped, Some(sig)) => StopSignals::exit_code(sig),
        (RunOutcome::Stopped, None) => ExitCode::from(1),
    })
}

/// The demo's configuration from its arguments.
fn config(a: &DemoArgs) -> DemoConfig {
    participant_config(a, &a.participant, a.seed, cohort::MEDIAN)
}

/// The configuration of participant `label` with `seed`: the `--skill`
/// profile, or else member `number` of the paper-like cohort.
fn participant_config(a: &DemoArgs, label: &str, seed: u64, number: usize) -> DemoConfig {
    let mut cfg = match a.skill {
        None => cohort::member(number, seed).config(&a.protocol, &a.sessions, label),
        Some(skill) => {
            let mut cfg = DemoConfig::new(&a.protocol, &a.sessions, seed);
            if skill == Skill::Unskilled {
                let weak = cfg.profile.weak.clone();
                cfg.profile = Profile {
                    weak,
                    ..Profile::unskilled(seed)
                };
            }
            cfg
        }
    };
    cfg.participant = label.to_string();
    cfg.speed = a.speed;
    cfg.investigator.use_suitability = a.read_suitability;
    if let Some(amp) = a.amp {
        cfg.amp_px = amp;
    }
    // Motion ranges are given in px of a 256-wide image: the same fraction
    // of the image at any size.
    let (w, h) = a.size;
    cfg.width = w as usize;
    cfg.height = h as usize;
    cfg.amp_px *= f64::from(w) / 256.0;
    cfg.record = a.record;
    cfg.tracker = a.tracker;
    cfg.pose_hold_s = a.pose_hold;
    cfg.coupling = a.coupling;
    cfg.mapping2 = a.mapping2;
    cfg
}

/// `--cohort` / `--participants`: one headless session per participant,
/// in turn; a summary for each and a closing line.
fn run_cohort(a: &DemoArgs) -> anyhow::Result<ExitCode> {
    let n = a.participants.map_or(9, |n| n as usize);
    let how = "headless: a cohort runs one session after another";
    let mut stopped = 0;
    let started = Instant::now();
    for i in 0..n {
        let label = format!("P{:02}", i + 1);
        let seed = cohort::participant_seed(a.seed, i);
        let cfg = participant_config(a, &label, seed, i % 9 + 1);
        eprintln!(
            "smg demo: {label} ({}, {}, seed {seed}) {} of {n}, {}",
            cfg.profile.name,
            cfg.cohort,
            i + 1,
            a.protocol.display()
        );
        let report = sim::run_demo(&cfg).with_context(|| format!("participant {label}"))?;
        print!("{}", summary(&report, how));
        if report.outcome == RunOutcome::Stopped {
            stopped += 1;
        }
    }
    println!(
        "smg demo: {n} simulated participants in {:.1} s under {}{}",
        started.elapsed().as_secs_f64(),
        a.sessions.display(),
        if stopped > 0 {
            format!(", {stopped} stopped")
        } else {
            String::new()
        }
    );
    Ok(if stopped == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// How long the UI stays after the session ended, and a trial's result
/// stays up before the demo closes it.
const LINGER: Duration = Duration::from_secs(3);
const RESULT_SHOWN: Duration = Duration::from_secs(4);

/// The participant's display for the demo, with the options of `smg
/// run` (`--display`, `--display-addr`, `--no-display`): one started on
/// the X display when it answers (else why not), or one already running.
/// Returns the client, or why there is none, and where it is.
fn demo_display(a: &DemoArgs) -> (Result<Arc<DisplayClient>, String>, String) {
    if a.no_display {
        return (Err("off (--no-display)".into()), String::new());
    }
    if let Some(addr) = &a.display_addr {
        return (
            super::run::open_display(false, Some(addr), None),
            format!("at {addr}"),
        );
    }
    let x = a.display.clone().or_else(|| std::env::var("DISPLAY").ok());
    let at = format!("on DISPLAY={}", x.as_deref().unwrap_or_default());
    if let Err(why) = crate::display::xserver::probe(x.as_deref()) {
        return (Err(format!("not started: {why}")), at);
    }
    (super::run::open_display(false, None, x.as_deref()), at)
}

/// The demo in the terminal UI, with the participant's display when one
/// is available.
fn run_tui(a: DemoArgs, outputs: &super::streams::Outputs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let (mut runner, protocol, cfg): (Runner, Protocol, DemoConfig) = match &a.resume {
        Some(dir) => sim::resume_demo_runner(dir, a.speed)
            .with_context(|| format!("resume {}", dir.display()))?,
        None => {
            let mut cfg = config(&a);
            cfg.preview = true;
            let (r, p) = sim::new_demo_runner(&cfg)?;
            (r, p, cfg)
        }
    };
    let signals = StopSignals::install().context("install the signal handlers")?;
    let dir = runner.store().dir().to_path_buf();
    let manifest = runner.store().manifest().clone();
    let (display, at) = demo_display(&a);
    let how = match &display {
        Ok(_) => format!("terminal UI, participant's display {at}"),
        Err(why) => format!("terminal UI, no participant's display: {why}"),
    };
    if let Ok(client) = &display {
        runner.add_sink(Box::new(DisplayFeed::new(client.clone())))?;
    }
    outputs.attach(&mut runner)?;
    let inv = SimInvestigator::new(&protocol, cfg.investigator.clone());
    let handle = RunnerHandle::spawn_with(runner, Some(Box::new(inv)));
    // A terminal that goes away leaves the UI thread stuck: stopped here.
    signals.watch_terminal(handle.stopper());
    let backend = RunnerBackend::new(&protocol, handle);
    let backend = match display {
        Ok(c) => backend.with_display(c),
        Err(why) => backend.without_display(why),
    };
    let mut app = App::new(
        backend,
        &cfg.participant,
        Some(manifest.cohort.clone()),
        Theme::from_env(),
    );
    app.simulated = true;
    let mut ended: Option<Instant> = None;
    // The result shown, since when, and the step it came up at.
    let mut result_since: Option<(usize, Instant, Option<usize>)> = None;
    let ui = crate::tui::run_session_until(
        &mut app,
        &mut |app| {
            if signals.caught().is_some() {
                return true;
            }
            // A trial's result goes after a while: the simulated investigator
            // does not press keys.
            // It goes, too, once the session is past the step it came up at
            // or a trial runs: it never hides the next steps (item 20).
            let step = app.snap.view.prompt.step_index;
            let running = app.snap.trials.running.is_some();
            match (&app.modal, result_since) {
                (Some(Modal::Result(i)), Some((j, t, at))) if *i == j => {
                    if t.elapsed() >= RESULT_SHOWN || step != at || running {
                        app.modal = None;
                        result_since = None;
                    }
                }
                (Some(Modal::Result(i)), _) => result_since = Some((*i, Instant::now(), step)),
                _ => result_since = None,
            }
            if app.backend.runner_snapshot().finished.is_some() {
                let t = *ended.get_or_insert_with(Instant::now);
                return t.elapsed() >= LINGER;
            }
            false
        },
        None,
    );
    signals.leave_hung_up_terminal();
    let outcome = app.backend.stop();
    if signals.caught().is_none() {
        ui?;
    }
    let outcome = outcome
        .with_context(|| format!("simulated session in {}", dir.display()))?
        .unwrap_or(RunOutcome::Stopped);
    let last = app.backend.runner_snapshot();
    let report = DemoReport {
        trials: sim::read_table(&dir.join(TRIALS_FILE))?,
        dir,
        outcome,
        elapsed: started.elapsed(),
        frames: last.status.frames,
        session_s: last.view.t_s,
        profile: cfg.profile.name.clone(),
        cohort: cfg.cohort.clone(),
    };
    closing(&report, &how, &signals, true)
}

/// The demo's closing lines: where the session is, and a table of trials.
pub fn summary(r: &DemoReport, how: &str) -> String {
    let mut s = format!(
        "session folder: {}\nsmg demo ({how}): {}, simulated participant profile {} ({}), {} frames, {:.0} s of session time in {:.1} s\n",
        r.dir.display(),
        match r.outcome {
            RunOutcome::Finished(o) => format!("{o:?}").to_lowercase(),
            RunOutcome::Stopped => "stopped".into(),
        },
        r.profile,
        r.cohort,
        r.frames,
        r.session_s,
        r.elapsed.as_secs_f64()
    );
    s.push_str(&format!(
        "{:<4} {:<13} {:<10} {:>3} {:<12} {:>7} {:>7} {:>6}\n",
        "pl.", "motion", "task", "run", "status", "mae %", "rmse %", "frames"
    ));
    let pct = |v: Option<&String>| {
        v.and_then(|x| x.parse::<f64>().ok())
            .map_or_else(|| "-".to_string(), |x| format!("{:.2}", 100.0 * x))
    };
    for t in &r.trials {
        let g = |k: &str| t.get(k).map_or("", String::as_str);
        s.push_str(&format!(
            "{:<4} {:<13} {:<10} {:>3} {:<12} {:>7} {:>7} {:>6}\n",
            g("placement"),
            g("motion"),
            if g("task").is_empty() {
                "1d"
            } else {
                g("task")
            },
            if g("run").is_empty() { "-" } else { g("run") },
            g("status"),
            pct(t.get("mae")),
            pct(t.get("rmse")),
            g("frames"),
        ));
    }
    s
}
