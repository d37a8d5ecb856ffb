//! The `igtl://HOST:PORT` frame source: a TCP client that reads OpenIGTLink
//! messages through the `StreamDecoder` and yields each IMAGE as a `Frame`.
//!
//! Frame indices count IMAGE messages from 0, including ones rejected as a
//! bad frame, so gaps are visible (as `Frame::index` promises); other types
//! are skipped and counted. `t_s` is the message timestamp minus the first
//! frame's; if the first frame's timestamp is 0 (unset), the monotonic
//! arrival time since the first frame is used for the whole stream instead.
//! The sender closing the connection is `End`. A stall (no byte for
//! `stall_timeout`), a message that takes longer than `message_timeout`, a
//! read error or lost framing is a `Disconnected` fault (or `End`, with the
//! reason kept, when `end_on_loss` is set, as `smg track` does). Reconnecting
//! is the caller's decision: `reconnect()`.

use std::io::{self, Read};
use std::net::{TcpStream, ToSocketAddrs};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::decode::{Body, Header, Image, Message, RejectReason, StreamDecoder};
use crate::frames::{mat_from_gray, Fault, FaultKind, Frame, FrameSource, OpenError, SourceEvent};

/// Largest single read: bounds the buffer to one message plus this.
const CHUNK: usize = 64 * 1024;
/// How often a blocked read wakes to check the timeouts.
const POLL: Duration = Duration::from_millis(100);

/// Timeouts and behaviour of an `IgtlSource`.
#[derive(Debug, Clone)]
pub struct IgtlConfig {
    /// Giving up on connecting (per resolved address).
    pub connect_timeout: Duration,
    /// No byte at all for this long is a stalled sender. 5 s: PlusServer
    /// streams at 10-30 Hz, so this is many missed frames.
    pub stall_timeout: Duration,
    /// One message still incomplete after this long, though bytes trickle
    /// in, is a sender too slow to use.
    pub message_timeout: Duration,
    /// Report a lost connection as `End` (the reason kept in the status)
    /// rather than as a `Disconnected` fault.
    pub end_on_loss: bool,
}

impl Default for IgtlConfig {
    fn default() -> Self {
        IgtlConfig {
            connect_timeout: Duration::from_secs(5),
            stall_timeout: Duration::from_secs(5),
            message_timeout: Duration::from_secs(10),
            end_on_loss: false,
        }
    }
}

/// What the source has seen so far, shared with whoever holds a handle
/// (`IgtlSource::status_handle`), e.g. to report after the source is boxed.
#[derive(Debug, Clone, Default)]
pub struct IgtlStatus {
    pub stats: super::decode::DecodeStats,
    /// Frames delivered.
    pub frames: u64,
    /// How the connection ended, once it has.
    pub ended: Option<String>,
    /// What the last IMAGE delivered said about itself.
    pub last_image: Option<ImageMeta>,
}

/// The header fields of the last IMAGE delivered (for `smg source check`).
#[derive(Debug, Clone, PartialEq)]
pub struct ImageMeta {
    pub device_name: String,
    /// `int8`, `uint8`, `int16` or `uint16`, as sent.
    pub scalar: &'static str,
    pub width: u16,
    pub height: u16,
    /// The header timestamp in seconds (PlusServer: seconds since 1970), or
    /// None when the sender left it 0.
    pub timestamp_s: Option<f64>,
}

/// How `t_s` is measured, decided on the first frame.
#[derive(Debug, Clone, Copy)]
struct TimeBase {
    first_ts: Option<f64>,
    first_arrival: Instant,
}

pub struct IgtlSource {
    host: String,
    port: u16,
    cfg: IgtlConfig,
    stream: Option<TcpStream>,
    dec: StreamDecoder,
    next_index: u64,
    clock: Option<TimeBase>,
    canvas: Vec<u8>,
    canvas_size: (u16, u16),
    spacing: Option<(f64, f64)>,
    last_byte: Instant,
    message_started: Option<Instant>,
    status: Arc<Mutex<IgtlStatus>>,
    read_buf: Vec<u8>,
}

impl IgtlSource {
    /// Connects to an OpenIGTLink server (PlusServer, a test peer).
    pub fn connect(host: &str, port: u16, cfg: IgtlConfig) -> Result<Self, OpenError> {
        let stream = open_stream(host, port, &cfg)?;
        Ok(IgtlSource {
            host: host.to_string(),
            port,
            cfg,
            stream: Some(stream),
            dec: StreamDecoder::new(),
            next_index: 0,
            clock: None,
            canvas: Vec::new(),
            canvas_size: (0, 0),
            spacing: None,
            last_byte: Instant::now(),
            message_started: None,
            status: Arc::new(Mutex::new(IgtlStatus::default())),
            read_buf: vec![0; CHUNK],
        })
    }

    /// Drops the current connection and connects again to the same server.
    /// Frame indices, the time base and the counters carry on.
    pub fn reconnect(&mut self) -> Result<(), OpenError> {
        self.stream = None;
        let stats = std::mem::take(&mut self.dec.stats);
        self.dec = StreamDecoder::new();
        self.dec.stats = stats;
        self.message_started = None;
        self.stream = Some(open_stream(&self.host, self.port, &self.cfg)?);
        self.last_byte = Instant::now();
        self.with_status(|s| s.ended = None);
        Ok(())
    }

    /// A snapshot of the counters and how the connection ended.
    pub fn status(&self) -> IgtlStatus {
        self.status.lock().map(|s| s.clone()).unwrap_or_default()
    }

    /// A handle on the live status, readable after the source is boxed.
    pub fn status_handle(&self) -> Arc<Mutex<IgtlStatus>> {
        Arc::clone(&self.status)
    }

    fn uri(&self) -> String {
        uri_of(&self.host, self.port)
    }

    fn with_status(&self, f: impl FnOnce(&mut IgtlStatus)) {
        if let Ok(mut s) = self.status.lock() {
            f(&mut s);
        }
    }

    fn sync_stats(&self) {
        let stats = self.dec.stats.clone();
        self.with_status(|s| s.stats = stats);
    }

    /// The connection is gone: close it, keep the reason, report it.
    fn lost(&mut self, why: String) -> SourceEvent {
        self.stream = None;
        self.sync_stats();
        self.with_status(|s| s.ended = Some(why.clone()));
        if self.cfg.end_on_loss {
            SourceEvent::End
        } else {
            SourceEvent::Fault(Fault {
                kind: FaultKind::Disconnected,
                message: format!("{}: {why}", self.uri()),
            })
        }
    }

    fn frame(&mut self, header: &Header, img: Image) -> SourceEvent {
        let index = self.next_index;
        self.next_index += 1;
        let now = Instant::now();
        let clock = *self.clock.get_or_insert(TimeBase {
            first_ts: (header.timestamp != 0).then(|| header.timestamp_s()),
            first_arrival: now,
        });
        let t_s = match clock.first_ts {
            Some(t0) => header.timestamp_s() - t0,
            None => now.duration_since(clock.first_arrival).as_secs_f64(),
        };
        let (w, h) = (img.width, img.height);
        if self.canvas_size != (w, h) {
            // Bounded: the decoder refuses images over MAX_IMAGE_PIXELS.
            self.canvas = vec![0; w as usize * h as usize];
            self.canvas_size = (w, h);
        }
        if img.is_full() {
            self.canvas.copy_from_slice(&img.pixels);
        } else {
            img.paint(&mut self.canvas);
        }
        self.spacing = img.spacing_mm;
        let meta = ImageMeta {
            device_name: header.device_name.clone(),
            scalar: img.scalar.name(),
            width: w,
            height: h,
            timestamp_s: (header.timestamp != 0).then(|| header.timestamp_s()),
        };
        self.with_status(|s| s.last_image = Some(meta));
        match mat_from_gray(&self.canvas, w as i32, h as i32) {
            Ok(image) => {
                self.with_status(|s| s.frames += 1);
                SourceEvent::Frame(Frame { index, t_s, image })
            }
            Err(e) => SourceEvent::Fault(Fault {
                kind: FaultKind::BadFrame,
                message: format!("{} frame {index}: {e}", self.uri()),
            }),
        }
    }

    /// Takes the next decoded message, if one is ready, as an event.
    fn take_decoded(&mut self) -> Option<SourceEvent> {
        while let Some(out) = self.dec.next_message() {
            self.message_started = self.dec.in_message().then(Instant::now);
            self.sync_stats();
            match out {
                Ok(Message {
                    header,
                    body: Body::Image(img),
                    ..
                }) => return Some(self.frame(&header, img)),
                Ok(_) => continue,
                Err(r) if self.dec.poisoned().is_some() => {
                    return Some(self.lost(format!("{r}; the stream cannot be resynchronised")))
                }
                Err(r) if r.type_name.as_deref() == Some("IMAGE") => {
                    let index = self.next_index;
                    self.next_index += 1;
                    return Some(SourceEvent::Fault(Fault {
                        kind: FaultKind::BadFrame,
                        message: format!("{} frame {index}: {r}", self.uri()),
                    }));
                }
                Err(_) => continue, // counted; not a frame
            }
        }
        None
    }
}

/// `igtl://HOST:PORT`, an IPv6 address in brackets.
fn uri_of(host: &str, port: u16) -> String {
    if host.contains(':') {
        format!("igtl://[{host}]:{port}")
    } else {
        format!("igtl://{host}:{port}")
    }
}

fn open_stream(host: &str, port: u16, cfg: &IgtlConfig) -> Result<TcpStream, OpenError> {
    let uri = uri_of(host, port);
    let fail = |why: String| OpenError::Open(format!("{uri}: cannot connect: {why}"));
    let addrs: Vec<_> = (host, port)
        .to_socket_addrs()
        .map_err(|e| fail(format!("cannot resolve {host:?}: {e}")))?
        .collect();
    let mut last = None;
    for addr in &addrs {
        match TcpStream::connect_timeout(addr, cfg.connect_timeout) {
            Ok(s) => {
                s.set_read_timeout(Some(POLL))
                    .and_then(|_| s.set_nodelay(true))
                    .map_err(|e| fail(e.to_string()))?;
                return Ok(s);
            }
            Err(e) => last = Some(format!("{addr}: {e}")),
        }
    }
    Err(fail(last.unwrap_or_else(|| {
        format!("{host:?} resolves to no address")
    })))
}

impl FrameSource for IgtlSource {
    fn next_event(&mut self) -> SourceEvent {
        loop {
            if let Some(ev) = self.take_decoded() {
                return ev;
            }
            let want = self.dec.wanted().clamp(1, CHUNK);
            let Some(stream) = self.stream.as_mut() else {
                return SourceEvent::End;
            };
            match stream.read(&mut self.read_buf[..want]) {
                Ok(0) => {
                    self.stream = None;
                    let why = match self.dec.finish() {
                        Some(r) => format!("the sender closed the connection mid-message ({r})"),
                        None => "the sender closed the connection".to_string(),
                    };
                    self.sync_stats();
                    self.with_status(|s| s.ended = Some(why));
                    return SourceEvent::End;
                }
                Ok(n) => {
                    let was_empty = !self.dec.in_message();
                    self.dec.push(&self.read_buf[..n]);
                    self.last_byte = Instant::now();
                    if was_empty {
                        self.message_started = Some(self.last_byte);
                    }
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                    ) => {}
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return self.lost(format!("read failed: {e}")),
            }
            let idle = self.last_byte.elapsed();
            if idle > self.cfg.stall_timeout {
                self.dec.stats.reject(RejectReason::Stalled);
                return self.lost(format!(
                    "stalled: no data for {:.1} s (stall timeout {:.1} s)",
                    idle.as_secs_f64(),
                    self.cfg.stall_timeout.as_secs_f64()
                ));
            }
            if let Some(t) = self.message_started {
                if t.elapsed() > self.cfg.message_timeout {
                    self.dec.stats.reject(RejectReason::Slow);
                    return self.lost(format!(
                        "too slow: one message still incomplete after {:.1} s ({} bytes missing)",
                        t.elapsed().as_secs_f64(),
                        self.dec.wanted()
                    ));
                }
            }
        }
    }

    fn describe(&self) -> String {
        self.uri()
    }

    fn fps(&self) -> Option<f64> {
        None
    }

    fn spacing_mm(&self) -> Option<(f64, f64)> {
        self.spacing
    }
}
