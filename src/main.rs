//! The `smg` command line: a thin layer that parses arguments and calls the
//! library. Every failure ends as one line on stderr and a non-zero exit.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    // OpenCV and its FFmpeg backend print warnings of their own on stderr;
    // smg reports what went wrong itself, in one line. Set before any OpenCV
    // call, while the process has one thread. A user's own setting wins.
    for (k, v) in [
        ("OPENCV_LOG_LEVEL", "ERROR"),
        ("OPENCV_FFMPEG_LOGLEVEL", "-8"),
    ] {
        if std::env::var_os(k).is_none() {
            std::env::set_var(k, v);
        }
    }
    // OpenCV reads OPENCV_LOG_LEVEL while the library loads, before main:
    // the variable set above reaches only its FFmpeg backend, so the level
    // is also set by call (without it `capture:N` printed the GStreamer and
    // V4L2 backends' WARN lines before smg's own, issue 21).
    if std::env::var("OPENCV_LOG_LEVEL").as_deref() == Ok("ERROR") {
        let _ = opencv::core::set_log_level(opencv::core::LogLevel::LOG_LEVEL_ERROR);
    }
    let cli = match smg::cli::Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) {
                let _ = e.print();
                return ExitCode::SUCCESS;
            }
            // One line: clap's message without the usage block after it.
            let text = e.render().to_string();
            let msg: Vec<&str> = text
                .lines()
                .take_while(|l| !l.starts_with("Usage:"))
                .map(str::trim)
                .filter(|l| !l.is_empty() && !l.starts_with("tip:"))
                .collect();
            let msg = msg.join(" ");
            eprintln!(
                "smg: {} (see smg --help)",
                msg.trim_start_matches("error: ")
            );
            return ExitCode::from(2);
        }
    };
    match smg::cli::run(cli) {
        Ok(code) => code,
        Err(e) => {
            // Not eprintln!: it panics when standard error is a terminal
            // that has gone away (an SSH connection dropped mid-session).
            use std::io::Write;
            let _ = writeln!(std::io::stderr(), "smg: {}", smg::cli::one_line(&e));
            ExitCode::from(1)
        }
    }
}
