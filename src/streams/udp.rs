//! The UDP control stream: one datagram per tracked frame to a controller
//! (a robot, a game), one line of JSON each (docs/streams.md says why):
//! `{"seq":0,"t_s":12.345,"cursor_y":0.41,"cursor_x":null,"target_y":0.4,
//! "target_x":null,"points":31,"confidence":0.97}` and a newline. `null`
//! is a value smg does not have (no cursor before calibration, no target
//! outside trials, no x in 1-DOF).
//!
//! Not here: anything received (smg only sends), or retries: a datagram
//! that cannot be sent is dropped and counted, as UDP would.

use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};

use super::{Outcome, Sender};
use crate::session::engine::View;
use crate::session::runner::{RunnerSink, SinkFrame, SinkStats, TrackedSample};

/// Parses `--udp`'s value: `HOST:PORT`, or a bare `PORT` for loopback.
pub fn parse_target(s: &str) -> Result<SocketAddr, String> {
    let with_host = if s.parse::<u16>().is_ok() {
        format!("127.0.0.1:{s}")
    } else {
        s.to_string()
    };
    with_host
        .to_socket_addrs()
        .map_err(|e| format!("--udp {s:?}: not HOST:PORT or PORT ({e})"))?
        .next()
        .ok_or_else(|| format!("--udp {s:?}: the host has no address"))
}

/// One datagram's text.
pub fn datagram(seq: u64, s: &TrackedSample) -> String {
    let mut line = serde_json::json!({
        "seq": seq,
        "t_s": s.t_s,
        "cursor_y": s.cursor_y,
        "cursor_x": s.cursor_x,
        "target_y": s.target_y,
        "target_x": s.target_x,
        "points": s.points_in_use,
        "confidence": s.confidence,
    })
    .to_string();
    line.push('\n');
    line
}

/// Sends each tracked frame to one address. See the module docs.
pub struct UdpSink {
    sender: Sender<(TrackedSample, u64)>,
    seq: u64,
    target: SocketAddr,
}

impl UdpSink {
    /// A socket bound to an ephemeral port, sending to `target`.
    pub fn new(target: SocketAddr) -> std::io::Result<UdpSink> {
        let bind: SocketAddr = if target.is_ipv4() {
            "0.0.0.0:0".parse().expect("an address")
        } else {
            "[::]:0".parse().expect("an address")
        };
        let socket = UdpSocket::bind(bind)?;
        socket.connect(target)?;
        let sender = Sender::spawn("udp", move |(s, seq): (TrackedSample, u64)| {
            let line = datagram(seq, &s);
            match socket.send(line.as_bytes()) {
                Ok(_) => Outcome::Sent(s.arrived),
                // Nobody listening (the port answered "unreachable"), or
                // the network refused it: dropped, as UDP would.
                Err(_) => Outcome::Failed,
            }
        });
        Ok(UdpSink {
            sender,
            seq: 0,
            target,
        })
    }

    pub fn target(&self) -> SocketAddr {
        self.target
    }
}

impl RunnerSink for UdpSink {
    fn view(&mut self, _view: &View, _frame: Option<&SinkFrame>) {}

    fn sample(&mut self, s: &TrackedSample) {
        self.sender.push((*s, self.seq));
        self.seq += 1;
    }

    fn stats(&mut self) -> Option<SinkStats> {
        Some(self.sender.tally.stats("udp"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bare_port_is_loopback_and_junk_is_one_line() {
        assert_eq!(
            parse_target("9000").unwrap(),
            "127.0.0.1:9000".parse().unwrap()
        );
        assert_eq!(
            parse_target("127.0.0.1:9001").unwrap(),
            "127.0.0.1:9001".parse().unwrap()
        );
        let e = parse_target("nonsense").unwrap_err();
        assert!(
            e.starts_with("--udp \"nonsense\"") && !e.contains('\n'),
            "{e}"
        );
    }
}
