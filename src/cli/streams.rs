//! The `--lsl` / `--udp` options of `smg run` and `smg demo`: liblsl is
//! loaded (or its absence reported in one line) before the terminal is
//! taken, and the streams are added to the session's runner as sinks
//! (`crate::streams`, docs/streams.md).
//!
//! Not here: the streams themselves.

use std::net::SocketAddr;

use anyhow::Context;
use clap::Args;

use crate::protocol::PlanKind;
use crate::session::runner::Runner;
use crate::streams::{udp, Lsl, LslSink, StreamSession, UdpSink};

#[derive(Debug, Clone, Args)]
pub struct StreamArgs {
    /// Publish the session on the Lab Streaming Layer: a `Control` signal
    /// stream (one sample per tracked frame) and a `Markers` stream (every
    /// events.csv row). Needs liblsl (SMG_LIBLSL, or the usual library
    /// names); docs/streams.md.
    #[arg(long)]
    pub lsl: bool,
    /// With --lsl: wait up to S seconds for a subscriber (e.g. LabRecorder)
    /// on both outlets before the session goes on.
    #[arg(long, value_name = "S", requires = "lsl", default_value_t = 0.0)]
    pub lsl_wait: f64,
    /// Send one JSON datagram per tracked frame to HOST:PORT (a bare PORT
    /// is loopback); docs/streams.md.
    #[arg(long, value_name = "HOST:PORT", value_parser = udp::parse_target)]
    pub udp: Option<SocketAddr>,
}

/// The streams asked for, with liblsl loaded when --lsl was given.
pub struct Outputs {
    lsl: Option<Lsl>,
    lsl_wait: f64,
    udp: Option<SocketAddr>,
}

impl StreamArgs {
    /// Loads liblsl if --lsl asks for it: call before the terminal is taken,
    /// so a missing library is one line on a normal terminal.
    pub fn load(&self) -> anyhow::Result<Outputs> {
        let lsl = if self.lsl { Some(Lsl::load()?) } else { None };
        Ok(Outputs {
            lsl,
            lsl_wait: self.lsl_wait,
            udp: self.udp,
        })
    }
}

impl Outputs {
    /// Adds the streams to `runner` (LSL logs its `clock_sync` event).
    pub fn attach(&self, runner: &mut Runner) -> anyhow::Result<()> {
        if self.lsl.is_none() && self.udp.is_none() {
            return Ok(());
        }
        let dir = runner.store().dir().to_path_buf();
        let name = |p: Option<&std::path::Path>| {
            p.and_then(|p| p.file_name())
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default()
        };
        let session = StreamSession {
            participant: runner.store().manifest().participant.as_str().to_string(),
            session: name(Some(&dir)),
            two_dof: runner
                .engine()
                .plan()
                .iter()
                .any(|s| matches!(s.kind, PlanKind::Task2d { .. })),
        };
        if let Some(lsl) = &self.lsl {
            let sink = LslSink::new(lsl, &session, self.lsl_wait)?;
            runner.add_sink(Box::new(sink))?;
        }
        if let Some(addr) = self.udp {
            let sink = UdpSink::new(addr).with_context(|| format!("--udp {addr}"))?;
            runner.add_sink(Box::new(sink))?;
        }
        Ok(())
    }
}
