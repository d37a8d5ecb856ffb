//! Subcommands of the `smg` binary, each a function from parsed arguments to
//! an exit code. Argument parsing (clap) and output formatting live here;
//! the work is done by the library modules they call.

pub mod bench;
pub mod data;
pub mod demo;
pub mod display;
pub mod export;
pub mod replay;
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
