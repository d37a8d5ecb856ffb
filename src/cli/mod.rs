//! Subcommands of the `smg` binary, each a function from parsed arguments to
//! an exit code. Argument parsing (clap) and output formatting live here;
//! the work is done by the library modules they call.

pub mod bench;
pub mod data;
pub mod demo;
pub mod display;
pub mod export;
pub mod replay;
pub mod report;
pub mod run;
pub mod signals;
pub mod source;
pub mod streams;
pub mod suitability;
pub mod track;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "smg",
    version,
    about = "Sonomyography (SMG) control study session runner"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// The whole protocol with a simulated participant, on the built-in phantom.
    Demo(demo::DemoArgs),
    /// Offline tracking of a source with calibration frames given by index.
    Track(track::TrackArgs),
    /// The participant's fullscreen display window.
    Display(display::DisplayArgs),
    /// A session at the investigator's terminal.
    Run(run::RunArgs),
    /// Track recorded trials again and check the logged signal is reproduced.
    Replay(replay::ReplayArgs),
    /// Verify session folders: one line per session or per problem.
    Check(data::CheckArgs),
    /// Collect session folders into one dataset of tidy CSV tables.
    Collect(data::CollectArgs),
    /// The paper's figures and one report.html from session folders.
    Report(report::ReportArgs),
    /// Protocol scripts.
    #[command(subcommand)]
    Protocol(ProtocolCommand),
    /// Frame sources (check one before a session).
    #[command(subcommand)]
    Source(source::SourceCommand),
    /// Standard exports of session data (REDCap).
    #[command(subcommand)]
    Export(export::ExportCommand),
    /// Is a placement any good? The suitability readout of a recording.
    Suitability(suitability::SuitabilityArgs),
    /// Benchmarks (tracking accuracy).
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

#[derive(Debug, Subcommand)]
pub enum ProtocolCommand {
    /// Validate protocol scripts: `PATH: ok` per valid file, the error
    /// (file:line:column: what) otherwise; non-zero exit if any is invalid.
    Check {
        #[arg(required = true, value_name = "FILE")]
        files: Vec<std::path::PathBuf>,
    },
    /// Print the expanded plan of a script (every step, trial lengths and
    /// segments, recalibration limits, survey items, time estimates);
    /// `--figures DIR` draws the target trajectories.
    Plan {
        #[arg(value_name = "FILE")]
        file: std::path::PathBuf,
        /// Folder to create with the trajectory figures (SVG and PNG).
        #[arg(long, value_name = "DIR")]
        figures: Option<std::path::PathBuf>,
    },
}

pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Demo(a) => demo::run(a),
        Command::Track(a) => track::run(a),
        Command::Display(a) => display::run(a),
        Command::Run(a) => run::run(a),
        Command::Replay(a) => replay::run(a),
        Command::Bench(c) => bench::run(c),
        Command::Suitability(a) => suitability::run(a),
        Command::Source(c) => source::run(c),
        Command::Export(c) => export::run(c),
        Command::Check(a) => data::check(a),
        Command::Collect(a) => data::collect(a),
        Command::Report(a) => report::report(a),
        Command::Protocol(ProtocolCommand::Plan { file, figures }) => {
            report::plan(&file, figures.as_deref())
        }
        Command::Protocol(ProtocolCommand::Check { files }) => {
            let ok = crate::protocol::check(&files, &mut std::io::stdout().lock());
            Ok(if ok {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            })
        }
    }
}

/// An error and its causes in one line, each cause once: a cause whose text
/// the line already holds (an error whose message prints its source, as
/// `cannot write FILE: No space left on device (os error 28)` does) is not
/// repeated after it, as `{:#}` would.
pub fn one_line(e: &anyhow::Error) -> String {
    crate::session::error_line::one_line(e.as_ref())
}

#[cfg(test)]
mod tests {
    use super::one_line;
    use crate::session::store::StoreError;

    #[test]
    fn one_line_names_each_cause_once() {
        let full = std::io::Error::from_raw_os_error(28);
        let e = anyhow::Error::from(StoreError::Io {
            op: "write",
            path: "/s/ses-01/session.json".into(),
            source: full,
        })
        .context("create the session");
        let line = one_line(&e);
        assert_eq!(line.matches("No space left").count(), 1, "{line}");
        assert!(
            line.starts_with(
                "create the session: cannot write /s/ses-01/session.json: No space left"
            ),
            "{line}"
        );
        // What `{:#}` printed before.
        assert!(format!("{e:#}").matches("No space left").count() > 1);
        // Causes that add something are kept.
        let e = anyhow::anyhow!("inner").context("outer");
        assert_eq!(one_line(&e), "outer: inner");
    }
}
