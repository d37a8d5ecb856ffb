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
    // Sessions are independent: read and check them on every core, the
    // results kept in discovery order (a nine-participant dataset is
    // about a million per-frame rows).
    let workers = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(found.sessions.len().max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    type Outcome = Result<(SessionFolder, Checked), String>;
    let mut results: Vec<(usize, Outcome)> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                s.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(dir) = found.sessions.get(i) else {
                            break;
                        };
                        let r = SessionFolder::open(dir)
                            .map(|f| {
                                let c = check_session(&f, deep);
                                (f, c)
                            })
                            .map_err(|e| e.to_string());
                        mine.push((i, r));
                    }
                    mine
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("a check thread panicked"))
            .collect()
    });
    results.sort_by_key(|r| r.0);
    for (_, r) in results {
        match r {
            Ok(fc) => out.checked.push(fc),
            Err(e) => out.unreadable.push(e),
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

#[derive(Debug, Args)]
pub struct CollectArgs {
    /// Session folders: a sessions root, a `sub-*` folder or one `ses-*`.
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// The dataset folder to create (must not exist).
    #[arg(long, value_name = "DATASET")]
    pub out: PathBuf,
    /// Also take sessions that fail `smg check` (or are in progress).
    #[arg(long)]
    pub include_damaged: bool,
}

/// The data dictionary written beside the tables.
pub const DICTIONARY: &str = include_str!("collect_dictionary.md");

pub fn collect(a: CollectArgs) -> anyhow::Result<ExitCode> {
    use anyhow::Context;
    if std::fs::symlink_metadata(&a.out).is_ok() {
        eprintln!(
            "smg collect: {} exists; a dataset is never overwritten, name a new folder",
            a.out.display()
        );
        return Ok(ExitCode::from(2));
    }
    let s = survey(&a.dirs, false);
    for p in s.path_problems.iter().chain(&s.unreadable) {
        println!("left out: {p}");
    }
    let mut taken = Vec::new();
    let mut left_out = s.unreadable.len();
    for (f, c) in s.checked {
        let bad = !c.problems.is_empty() || c.in_progress;
        if bad && !a.include_damaged {
            left_out += 1;
            println!(
                "left out: {} ({}; `smg check` says why; --include-damaged takes it)",
                c.name,
                if c.in_progress {
                    "in progress".to_string()
                } else {
                    format!("{} problem(s)", c.problems.len())
                }
            );
            continue;
        }
        if bad {
            println!("included although damaged: {}", c.name);
        }
        taken.push(f);
    }
    if taken.is_empty() {
        eprintln!("smg collect: no session to collect");
        return Ok(ExitCode::from(2));
    }
    let mut groups: BTreeMap<&str, usize> = BTreeMap::new();
    for f in &taken {
        *groups
            .entry(f.manifest.protocol.sha256.as_str())
            .or_default() += 1;
    }
    if groups.len() > 1 {
        println!(
            "{} protocol versions (sha256) among the sessions: trials.csv names each row's protocol_id and protocol_sha256",
            groups.len()
        );
    }
    let d = crate::session::collect::collect(&taken);
    std::fs::create_dir(&a.out).with_context(|| format!("create {}", a.out.display()))?;
    for (name, t) in [
        ("participants.csv", &d.participants),
        ("trials.csv", &d.trials),
        ("surveys.csv", &d.surveys),
        ("calibrations.csv", &d.calibrations),
    ] {
        write_new(&a.out.join(name), &crate::session::collect::to_csv(t))?;
    }
    write_new(&a.out.join("dictionary.md"), DICTIONARY.as_bytes())?;
    println!(
        "wrote {}: {} session(s), {} participant(s), {} trial row(s), {} survey answer(s), {} calibration attempt(s); {left_out} session(s) left out",
        a.out.display(),
        taken.len(),
        d.participants.rows.len(),
        d.trials.rows.len(),
        d.surveys.rows.len(),
        d.calibrations.rows.len()
    );
    Ok(ExitCode::SUCCESS)
}

fn write_new(path: &std::path::Path, bytes: &[u8]) -> anyhow::Result<()> {
    use anyhow::Context;
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
        .with_context(|| format!("create {}", path.display()))?;
    f.write_all(bytes)
        .and_then(|()| f.sync_all())
        .with_context(|| format!("write {}", path.display()))
}
