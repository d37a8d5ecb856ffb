//! `smg export redcap DIR... --out FILE.csv`: the surveys of every session
//! under the given folders as a REDCap import file for
//! `docs/data_dictionary.csv` (`crate::dataset::redcap`). Sessions that are
//! damaged or still being written (a live lock) are named on stderr and left
//! out unless `--include-damaged`; an existing output is refused; the same
//! sessions always give the same bytes.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, Subcommand};

use crate::dataset::redcap::{check_import, import_file, unmapped, Dictionary};
use crate::session::folder::{discover, SessionFolder};

#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// A REDCap import file for docs/data_dictionary.csv (surveys and intake).
    Redcap(RedcapArgs),
}

#[derive(Debug, Args)]
pub struct RedcapArgs {
    /// Session folders: a sessions/ root, sub-* folders or ses-* folders.
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// The import file to create (refused if it exists).
    #[arg(long, value_name = "FILE.csv")]
    pub out: PathBuf,
    /// Take damaged and in-progress sessions too.
    #[arg(long)]
    pub include_damaged: bool,
}

pub fn run(c: ExportCommand) -> anyhow::Result<ExitCode> {
    match c {
        ExportCommand::Redcap(a) => redcap(a),
    }
}

fn redcap(a: RedcapArgs) -> anyhow::Result<ExitCode> {
    if a.out.exists() {
        anyhow::bail!(
            "{}: exists; smg never overwrites a file (choose another --out)",
            a.out.display()
        );
    }
    let found = discover(&a.dirs);
    for p in &found.problems {
        eprintln!("{p}");
    }
    if found.sessions.is_empty() {
        anyhow::bail!("no session folder under {}", list(&a.dirs));
    }
    let mut taken = vec![];
    let mut left_out = 0;
    for dir in &found.sessions {
        let s = match SessionFolder::open(dir) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("{e}; left out");
                left_out += 1;
                continue;
            }
        };
        let why = if s.in_progress() {
            Some("in progress (a running smg holds its lock)".to_string())
        } else if let Some(d) = s.damage.first() {
            Some(format!(
                "damaged ({} problem(s), first: {d})",
                s.damage.len()
            ))
        } else {
            None
        };
        match why {
            Some(w) if !a.include_damaged => {
                eprintln!("{}: {w}; left out (--include-damaged takes it)", s.name());
                left_out += 1;
            }
            Some(w) => {
                eprintln!("{}: {w}; included", s.name());
                taken.push(s);
            }
            None => taken.push(s),
        }
    }
    if taken.is_empty() {
        anyhow::bail!("no session to export ({left_out} left out)");
    }
    let dict = Dictionary::builtin();
    let refs: Vec<&SessionFolder> = taken.iter().collect();
    let text = import_file(&dict, &refs).map_err(|e| anyhow::anyhow!("{e}"))?;
    let extra = unmapped(&dict, &refs);
    if !extra.is_empty() {
        let names: Vec<String> = extra.iter().map(|(i, t)| format!("{i}.{t}")).collect();
        eprintln!(
            "not in the import file: {} item(s) the data dictionary has no field for ({}); \
             they stay in surveys.csv",
            names.len(),
            names.join(", ")
        );
    }
    let problems = check_import(&dict, &text);
    if !problems.is_empty() {
        anyhow::bail!(
            "the import file would not pass REDCap's checks: {}",
            problems.join("; ")
        );
    }
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&a.out)
        .with_context(|| format!("{}", a.out.display()))?;
    f.write_all(text.as_bytes())
        .and_then(|_| f.sync_all())
        .with_context(|| format!("{}", a.out.display()))?;
    let records: std::collections::BTreeSet<&str> = taken
        .iter()
        .map(|s| s.manifest.participant.as_str())
        .collect();
    println!(
        "{}: {} records, {} rows from {} sessions ({} left out)",
        a.out.display(),
        records.len(),
        text.lines().count().saturating_sub(1),
        taken.len(),
        left_out
    );
    Ok(ExitCode::SUCCESS)
}

fn list(dirs: &[PathBuf]) -> String {
    dirs.iter()
        .map(|d| d.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}
