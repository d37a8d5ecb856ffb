//! `smg display [--listen ADDR] [--screen WxH] [--parent-pid PID] [--linger S]`: the participant's
//! fullscreen window, a separate process that a runner starts or connects
//! to. Parses the arguments and hands over to `display::server`; with no X
//! display it fails with one line and a non-zero exit.

use std::process::ExitCode;

use clap::Args;

use crate::display::layout::{parse_screen, Screen};
use crate::display::message::DEFAULT_PORT;
use crate::display::server::{self, ServerOptions};

#[derive(Debug, Args)]
pub struct DisplayArgs {
    /// Address to listen on for the runner. Loopback unless you give
    /// another address (e.g. 0.0.0.0:18950 for a runner on another machine).
    #[arg(long, value_name = "HOST:PORT", default_value_t = format!("127.0.0.1:{DEFAULT_PORT}"))]
    pub listen: String,
    /// Screen size in pixels; by default asked of the X server.
    #[arg(long, value_name = "WxH", value_parser = parse_screen)]
    pub screen: Option<Screen>,
    /// Exit when process PID stops being this display's parent (set by a
    /// runner that starts the display, so that no window outlives it).
    #[arg(long, value_name = "PID")]
    pub parent_pid: Option<u32>,
    /// With --parent-pid: seconds the closing screen (the session's last
    /// state) stays up once that runner is gone; a key press ends it sooner.
    #[arg(long, value_name = "SECONDS", default_value_t = server::DEFAULT_LINGER.as_secs_f64(), value_parser = linger_s)]
    pub linger: f64,
}

fn linger_s(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && (0.0..=3600.0).contains(&v) => Ok(v),
        _ => Err(format!("{s:?} is not a number of seconds in 0..=3600")),
    }
}

pub fn run(a: DisplayArgs) -> anyhow::Result<ExitCode> {
    server::run(ServerOptions {
        listen: a.listen,
        screen: a.screen,
        x_display: std::env::var("DISPLAY").ok(),
        parent_pid: a.parent_pid,
        linger: std::time::Duration::from_secs_f64(a.linger),
    })?;
    Ok(ExitCode::SUCCESS)
}
