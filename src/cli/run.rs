//! `smg run`: the investigator's terminal session. Parses the arguments,
//! shows the setup form for what they leave out, then hands the session to
//! the terminal UI (`crate::tui`). The UI decides nothing about the
//! protocol; the engine behind the backend does.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context};
use clap::Args;

use crate::protocol::Protocol;
use crate::session::engine::EngineOptions;
use crate::tui::app::App;
use crate::tui::backend::{EngineBackend, RealTime};
use crate::tui::setup::SetupForm;
use crate::tui::style::Theme;

#[derive(Debug, Args)]
pub struct RunArgs {
    /// The study script (protocols/*.toml).
    #[arg(long, required_unless_present = "resume")]
    pub protocol: Option<PathBuf>,
    /// Participant label: letters and digits only, e.g. P03.
    #[arg(long, required_unless_present = "resume")]
    pub participant: Option<String>,
    /// Frame source URI (synthetic, video:PATH, capture:N, igtl://HOST:PORT).
    #[arg(long, default_value = "synthetic")]
    pub source: String,
    /// Where session folders are created.
    #[arg(long, default_value = "sessions")]
    pub sessions: PathBuf,
    /// Continue the interrupted session in this folder.
    #[arg(long, conflicts_with_all = ["protocol", "participant"])]
    pub resume: Option<PathBuf>,
}

pub fn run(a: RunArgs) -> anyhow::Result<ExitCode> {
    if let Some(dir) = &a.resume {
        bail!(
            "cannot resume {}: resuming needs the session runner, which this build does not have yet",
            dir.display()
        );
    }
    let protocol = a.protocol.expect("required by clap");
    let participant = a.participant.expect("required by clap");
    // Fail before the terminal is taken over when the script is wrong.
    Protocol::from_file(&protocol).with_context(|| "the protocol does not load".to_string())?;
    let form = SetupForm::new(&participant, &protocol.display().to_string(), &a.source);
    let Some(setup) = crate::tui::run_setup(form)? else {
        return Ok(ExitCode::SUCCESS);
    };
    let protocol = Protocol::from_file(&setup.protocol)?;
    if setup.source != "synthetic" && setup.source != "simulated" {
        bail!(
            "source {}: only the simulated participant is available in this build (no session runner yet)",
            setup.source
        );
    }
    let mut backend = EngineBackend::new(&protocol, protocol.seed(), EngineOptions::default());
    backend.set_source_uri("simulated (dry run, nothing saved)");
    let mut app = App::new(
        RealTime::new(backend),
        setup.participant.as_str(),
        Some(setup.cohort),
        Theme::from_env(),
    );
    crate::tui::run_session(&mut app)?;
    Ok(ExitCode::SUCCESS)
}
