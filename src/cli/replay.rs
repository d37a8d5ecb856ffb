//! `smg replay SESSION_DIR [--trial ID]`: tracks recorded trials again
//! offline (`crate::session::replay`) and says, one line per trial, whether
//! the replayed cursor equals the logged one frame for frame. Exit 0 when
//! every replayed frame matches (a recording cut short by a killed process
//! is reported as incomplete), 1 when any differs (a bug to report), 2 when
//! there is no verdict: nothing was recorded, a trial's file is damaged (its
//! checksum differs, or it ends early in a trial `trials.csv` calls
//! complete), or a file cannot be read or is inconsistent (the message
//! names it, and the field).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use crate::session::replay::{replay_session, Verdict};

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The session folder (`sessions/sub-P03/ses-01`).
    #[arg(value_name = "SESSION_DIR")]
    pub dir: PathBuf,
    /// Only this trial: its per-frame file name without `_frames.csv`, or
    /// the part from `place-` on (`place-BIC_motion-prescribed_run-01`).
    #[arg(long, value_name = "ID")]
    pub trial: Option<String>,
}

pub fn run(a: ReplayArgs) -> anyhow::Result<ExitCode> {
    let started = std::time::Instant::now();
    let trials = match replay_session(&a.dir, a.trial.as_deref()) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("smg replay: cannot replay: {}", super::one_line(&e));
            return Ok(ExitCode::from(2));
        }
    };
    let mut replayed = 0;
    let mut differ = 0;
    let mut incomplete = 0;
    let mut damaged = 0;
    let mut frames = 0;
    for t in &trials {
        println!("{}", t.summary());
        match t.verdict {
            Verdict::Identical => replayed += 1,
            Verdict::Differs => {
                replayed += 1;
                differ += 1;
            }
            Verdict::Incomplete => {
                replayed += 1;
                incomplete += 1;
            }
            Verdict::Damaged(_) => damaged += 1,
            Verdict::NotRecorded => {}
        }
        frames += t.compared;
    }
    println!(
        "replayed={replayed} differ={differ} incomplete={incomplete} not_recorded={} damaged={damaged} frames={frames} seconds={:.2}",
        trials.len() - replayed - damaged,
        started.elapsed().as_secs_f64()
    );
    if damaged > 0 {
        eprintln!(
            "smg replay: {damaged} trial(s) have a damaged file (named above), so their replay \
             proves nothing; restore the file from a backup copy"
        );
    }
    if replayed == 0 && damaged == 0 {
        eprintln!(
            "smg replay: no recorded trial in {} (smg run records by default; smg demo needs --record)",
            a.dir.display()
        );
        return Ok(ExitCode::from(2));
    }
    if differ > 0 {
        eprintln!(
            "smg replay: {differ} trial(s) differ from their logged signal; the same numbers are \
             expected by construction, so this is a bug to report (with the session folder)"
        );
        return Ok(ExitCode::from(1));
    }
    if damaged > 0 {
        return Ok(ExitCode::from(2));
    }
    Ok(ExitCode::SUCCESS)
}
