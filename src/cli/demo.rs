//! `smg demo`: the whole protocol (the paper's by default) on the built-in
//! phantom with a simulated participant and investigator, simulated time,
//! and a real session folder; it ends by printing where the folder is and a
//! summary table of the errors per placement and motion. `--resume DIR`
//! continues an interrupted demo session where it stopped.
//!
//! It runs headless (no terminal UI) when asked, when stdout is not a
//! terminal, and for now always: the terminal UI is not wired to the demo
//! yet, and the table's header says how it ran.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, ValueEnum};

use crate::session::runner::RunOutcome;
use crate::sim::participant::Profile;
use crate::sim::{self, DemoConfig, DemoReport};
use crate::tracking::TrackerConfig;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Skill {
    Skilled,
    Unskilled,
}

#[derive(Debug, Args)]
pub struct DemoArgs {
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
    #[arg(long, value_name = "DIR", conflicts_with_all = ["protocol", "sessions", "seed", "participant", "skill", "amp"])]
    pub resume: Option<PathBuf>,
    /// Participant label (letters and digits).
    #[arg(long, default_value = "SIM01")]
    pub participant: String,
    /// The simulated participant's skill.
    #[arg(long, value_enum, default_value_t = Skill::Skilled)]
    pub skill: Skill,
    /// Tissue motion at a full pose, px of the 256x256 working image: the
    /// participant's motion range (e.g. 2 for tiny motions).
    #[arg(long, default_value_t = 12.0, value_parser = positive)]
    pub amp: f64,
    /// Tracker configuration (recorded in session.json).
    #[arg(long, value_enum, default_value_t = TrackerConfig::default(), conflicts_with = "resume")]
    pub tracker: TrackerConfig,
}

fn positive(s: &str) -> Result<f64, String> {
    s.parse::<f64>()
        .ok()
        .filter(|x| x.is_finite() && *x > 0.0)
        .ok_or_else(|| format!("{s:?} is not a positive number"))
}

pub fn run(a: DemoArgs) -> anyhow::Result<ExitCode> {
    let headless_why = if a.headless {
        "headless, as asked"
    } else if !std::io::stdout().is_terminal() {
        "headless: stdout is not a terminal"
    } else {
        "headless: the terminal UI is not wired to the demo yet"
    };
    let report = match &a.resume {
        Some(dir) => {
            sim::resume_demo(dir, a.speed).with_context(|| format!("resume {}", dir.display()))?
        }
        None => {
            let mut cfg = DemoConfig::new(&a.protocol, &a.sessions, a.seed);
            cfg.participant = a.participant.clone();
            cfg.speed = a.speed;
            cfg.amp_px = a.amp;
            cfg.tracker = a.tracker;
            if a.skill == Skill::Unskilled {
                let weak = cfg.profile.weak.clone();
                cfg.profile = Profile {
                    weak,
                    ..Profile::unskilled(a.seed)
                };
            }
            eprintln!(
                "smg demo: {} with a simulated {} participant ({headless_why})",
                a.protocol.display(),
                cfg.profile.name
            );
            sim::run_demo(&cfg)?
        }
    };
    print!("{}", summary(&report, headless_why));
    Ok(match report.outcome {
        RunOutcome::Finished(_) => ExitCode::SUCCESS,
        RunOutcome::Stopped => ExitCode::from(1),
    })
}

/// The demo's closing lines: where the session is, and a table of trials.
pub fn summary(r: &DemoReport, how: &str) -> String {
    let mut s = format!(
        "session folder: {}\nsmg demo ({how}): {}, {} frames, {:.0} s of session time in {:.1} s\n",
        r.dir.display(),
        match r.outcome {
            RunOutcome::Finished(o) => format!("{o:?}").to_lowercase(),
            RunOutcome::Stopped => "stopped".into(),
        },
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
