//! `smg export redcap DIR... --out FILE.csv`: the surveys of every session
//! under the given folders as a REDCap import file for
//! `docs/data_dictionary.csv` (`crate::dataset::redcap`), and
//! `smg export bids DIR... --out BIDS_DIR`: a BIDS dataset
//! (`crate::dataset::bids`, written into a scratch folder, then renamed).
//! Sessions are chosen as `smg collect` chooses them (`session::check`):
//! damaged ones, unfinished ones (`in_progress`, stopped or crashed) and
//! ones being written (a live lock) are named on stderr and left out unless
//! `--include-damaged`, which marks an unfinished one `in_progress` in
//! both exports; an existing output is refused; the same sessions always
//! give the same bytes.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, Subcommand};

use super::data::survey;
use crate::dataset::bids::{self, dataset, simulated, Input, BIDS_VERSION};
use crate::dataset::redcap::{check_import, import_file, unmapped, Dictionary};
use crate::session::folder::SessionFolder;

#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// A REDCap import file for docs/data_dictionary.csv (surveys and intake).
    Redcap(RedcapArgs),
    /// A BIDS dataset (docs/bids.md): trials under beh/, surveys under phenotype/.
    Bids(BidsArgs),
}

#[derive(Debug, Args)]
pub struct BidsArgs {
    /// Session folders: a sessions/ root, sub-* folders or ses-* folders.
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// The dataset folder to create (refused if it exists).
    #[arg(long, value_name = "BIDS_DIR")]
    pub out: PathBuf,
    /// Take damaged and in-progress sessions too (in-progress ones are
    /// marked `in_progress` in the sessions and phenotype tables and the
    /// README).
    #[arg(long)]
    pub include_damaged: bool,
    /// An author of the dataset for dataset_description.json's Authors
    /// (repeat in order: --author "A. Author" --author "B. Author").
    #[arg(long = "author", value_name = "NAME")]
    pub authors: Vec<String>,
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
        ExportCommand::Bids(a) => bids(a),
    }
}

/// The sessions under `dirs` to export, chosen as `smg collect` chooses
/// them: a session that fails `smg check` (damaged, or `in_progress` with
/// no process holding it: stopped or crashed before its end) or is being
/// written now (a live lock) is named on stderr and left out unless
/// `include_damaged`. Also how many were left out.
fn take(dirs: &[PathBuf], include_damaged: bool) -> anyhow::Result<(Vec<SessionFolder>, usize)> {
    let found = survey(dirs, false);
    for p in &found.path_problems {
        eprintln!("{p}");
    }
    if found.checked.is_empty() && found.unreadable.is_empty() {
        anyhow::bail!("no session folder under {}", list(dirs));
    }
    let mut left_out = 0;
    for u in &found.unreadable {
        eprintln!("{u}; left out");
        left_out += 1;
    }
    let mut taken = vec![];
    for (s, c) in found.checked {
        let why = if c.in_progress {
            Some("in progress (a running smg holds its lock)".to_string())
        } else if let Some(d) = c.problems.first() {
            Some(format!(
                "damaged or unfinished ({} problem(s), first: {d})",
                c.problems.len()
            ))
        } else {
            None
        };
        match why {
            Some(w) if !include_damaged => {
                eprintln!("{}: {w}; left out (--include-damaged takes it)", s.name());
                left_out += 1;
            }
            Some(w) => {
                let mark = if bids::unfinished(&s) {
                    "; included, marked in_progress"
                } else {
                    "; included"
                };
                eprintln!("{}: {w}{mark}", s.name());
                taken.push(s);
            }
            None => taken.push(s),
        }
    }
    if taken.is_empty() {
        anyhow::bail!("no session to export ({left_out} left out)");
    }
    Ok((taken, left_out))
}

fn bids(a: BidsArgs) -> anyhow::Result<ExitCode> {
    if a.out.exists() || a.out.symlink_metadata().is_ok() {
        anyhow::bail!(
            "{}: exists; smg never overwrites (choose another --out)",
            a.out.display()
        );
    }
    let (taken, left_out) = take(&a.dirs, a.include_damaged)?;
    let mut protocols = vec![];
    for s in &taken {
        let p = s.path(crate::session::store::PROTOCOL_COPY_FILE);
        protocols.push(match crate::protocol::Protocol::from_file(&p) {
            Ok(p) => Some(p),
            Err(e) => {
                eprintln!(
                    "{}: {e}; its survey items are described by id only",
                    s.name()
                );
                None
            }
        });
    }
    let inputs: Vec<Input> = taken
        .iter()
        .zip(&protocols)
        .map(|(folder, p)| Input {
            folder,
            protocol: p.as_ref(),
        })
        .collect();
    let files = dataset(&inputs, env!("CARGO_PKG_VERSION"), &a.authors);
    // Write into a scratch folder beside --out, then rename: a cut export
    // never looks like a finished one.
    let parent = match a.out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = a
        .out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| anyhow::anyhow!("{}: not a folder name", a.out.display()))?;
    let scratch = parent.join(format!(".{name}.partial-{}", std::process::id()));
    std::fs::create_dir(&scratch).with_context(|| format!("{}", scratch.display()))?;
    for (rel, text) in &files {
        let path = scratch.join(rel);
        if let Some(d) = path.parent() {
            std::fs::create_dir_all(d).with_context(|| format!("{}", d.display()))?;
        }
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
            .with_context(|| format!("{}", path.display()))?;
        f.write_all(text.as_bytes())
            .and_then(|_| f.sync_all())
            .with_context(|| format!("{}", path.display()))?;
    }
    if a.out.symlink_metadata().is_ok() {
        anyhow::bail!(
            "{}: appeared while exporting; the export is left in {}",
            a.out.display(),
            scratch.display()
        );
    }
    std::fs::rename(&scratch, &a.out).with_context(|| format!("{}", a.out.display()))?;
    let subs: std::collections::BTreeSet<&str> = taken
        .iter()
        .map(|s| s.manifest.participant.as_str())
        .collect();
    let sim = taken.iter().filter(|s| simulated(s)).count();
    println!(
        "{}: BIDS {BIDS_VERSION} dataset, {} files, {} subjects, {} sessions ({} simulated, {} left out)",
        a.out.display(),
        files.len(),
        subs.len(),
        taken.len(),
        sim,
        left_out
    );
    Ok(ExitCode::SUCCESS)
}

fn redcap(a: RedcapArgs) -> anyhow::Result<ExitCode> {
    if a.out.exists() {
        anyhow::bail!(
            "{}: exists; smg never overwrites a file (choose another --out)",
            a.out.display()
        );
    }
    let (taken, left_out) = take(&a.dirs, a.include_damaged)?;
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
