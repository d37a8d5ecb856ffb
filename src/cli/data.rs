//! `smg check` and `smg collect`: the data manager's commands over copied
//! session folders. Argument parsing and printing only; the reading is
//! [`crate::session::folder`], the checks [`crate::session::check`], the
//! tables [`crate::session::collect`].

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use crate::session::check::{check_session, Checked};
use crate::session::folder::{discover, SessionFolder};

#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Session folders: a sessions root, a `sub-*` folder or one `ses-*`.
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Also decode and replay every recording (`smg replay`'s check).
    #[arg(long)]
    pub deep: bool,
}

/// Every session under `dirs`, checked; problems of paths that are not
/// sessions; sessions that could not be opened (name, error).
pub struct Survey {
    pub checked: Vec<(SessionFolder, Checked)>,
    pub unreadable: Vec<String>,
    pub path_problems: Vec<String>,
}

pub fn survey(dirs: &[PathBuf], deep: bool) -> Survey {
    let found = discover(dirs);
    let mut out = Survey {
        checked: Vec::new(),
        unreadable: Vec::new(),
        path_problems: found.problems,
    };
    for dir in found.sessions {
        match SessionFolder::open(&dir) {
            Ok(f) => {
                let c = check_session(&f, deep);
                out.checked.push((f, c));
            }
            Err(e) => out.unreadable.push(e.to_string()),
        }
    }
    out
}

pub fn check(a: CheckArgs) -> anyhow::Result<ExitCode> {
    let started = std::time::Instant::now();
    let s = survey(&a.dirs, a.deep);
    let mut problems = s.path_problems.len() + s.unreadable.len();
    for p in &s.path_problems {
        println!("{p}");
    }
    for u in &s.unreadable {
        println!("{u}");
    }
    let (mut ok, mut bad, mut live) = (0, 0, 0);
    let mut protocols: BTreeMap<(String, String), usize> = BTreeMap::new();
    for (_, c) in &s.checked {
        *protocols
            .entry((c.protocol_id.clone(), c.protocol_sha256.clone()))
            .or_default() += 1;
        let state = if c.in_progress { " (in progress)" } else { "" };
        live += usize::from(c.in_progress);
        if c.problems.is_empty() {
            ok += 1;
            println!("{}: ok{state} — {}", c.name, c.summary);
        } else {
            bad += 1;
            problems += c.problems.len();
            for p in &c.problems {
                println!("{}: {p}", c.name);
            }
        }
    }
    if protocols.len() > 1 {
        for ((id, sha), n) in &protocols {
            println!(
                "protocol {} sha256 {}: {n} session(s)",
                if id.is_empty() { "?" } else { id },
                &sha[..sha.len().min(12)]
            );
        }
    }
    let sessions = s.checked.len() + s.unreadable.len();
    println!(
        "checked {sessions} session(s): {ok} ok, {} with problems, {live} in progress; {problems} problem(s); {} protocol version(s); {:.2} s",
        bad + s.unreadable.len(),
        protocols.len(),
        started.elapsed().as_secs_f64()
    );
    Ok(if sessions == 0 {
        ExitCode::from(2)
    } else if problems > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
