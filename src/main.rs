//! The `smg` command line: a thin layer that parses arguments and calls the
//! library. Every failure ends as one line on stderr and a non-zero exit.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = match smg::cli::Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand) {
                let _ = e.print();
                return ExitCode::SUCCESS;
            }
            // One line: clap's first, without the usage block that follows.
            let text = e.render().to_string();
            let first = text.lines().find(|l| !l.trim().is_empty()).unwrap_or("bad arguments");
            eprintln!("smg: {} (see smg --help)", first.trim_start_matches("error: "));
            return ExitCode::from(2);
        }
    };
    match smg::cli::run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("smg: {e:#}");
            ExitCode::from(1)
        }
    }
}
