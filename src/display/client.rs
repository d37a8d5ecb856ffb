//! The runner's side of the display link. `DisplayClient` connects to a
//! running `smg display`, or starts one as a child process on a chosen X
//! display, and sends it display states from any thread without ever
//! blocking: `send` drops the state in a one-place mailbox (newest wins) and
//! a named worker thread writes it out. The worker reconnects with backoff
//! when the display goes away, restarts a child display that died, keeps
//! counts of what was sent, replaced and dropped, publishes a status line
//! for the investigator, and turns the display's acks into frame-to-screen
//! latencies. It knows nothing of trials or the engine.

use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::latency::LatencyStats;
use super::latest::Latest;
use super::message::{self, DisplayState, Reply};

/// First retry delay after a failed connection or start; it doubles up to
/// `MAX_BACKOFF` and starts again at a successful connection.
pub const INITIAL_BACKOFF: Duration = Duration::from_millis(50);
pub const MAX_BACKOFF: Duration = Duration::from_secs(2);
/// How long a started display may take to say where it listens.
pub const START_TIMEOUT: Duration = Duration::from_secs(20);
const WRITE_TIMEOUT: Duration = Duration::from_secs(1);
const CONNECT_TIMEOUT: Duration = Duration::from_secs(1);

/// How to start `smg display` as a child process.
#[derive(Debug, Clone)]
pub struct SpawnOptions {
    /// The `smg` executable.
    pub program: PathBuf,
    /// `DISPLAY` for the child (`:0`); `None` inherits the runner's.
    pub x_display: Option<String>,
    /// `--screen WxH` for the child; `None` lets it ask the X server.
    pub screen: Option<String>,
    /// `--linger S` for the child: how long its closing screen stays up
    /// after this runner is gone; `None` takes the display's default.
    pub linger_s: Option<f64>,
}

impl SpawnOptions {
    /// Starts this very executable (the `smg` binary) on `x_display`.
    pub fn this_executable(x_display: Option<String>) -> std::io::Result<Self> {
        Ok(SpawnOptions {
            program: std::env::current_exe()?,
            x_display,
            screen: None,
            linger_s: None,
        })
    }
}

/// Where the display is.
#[derive(Debug, Clone)]
pub enum DisplayTarget {
    /// A display started by hand, at `HOST:PORT`.
    Connect(String),
    /// A display this client starts and owns.
    Spawn(SpawnOptions),
}

/// What the investigator should be told about the participant's screen.
#[derive(Debug, Clone, PartialEq)]
pub enum DisplayStatus {
    /// The first connection is being made.
    Starting,
    /// States reach the screen.
    Connected {
        addr: SocketAddr,
        /// Screen size the display reported.
        screen: [u32; 2],
    },
    /// No connection now (lost, or not there yet); retrying with backoff.
    Waiting { reason: String },
    /// The display process could not start or died before it ever drew;
    /// retrying with backoff, but someone should look.
    Failed { reason: String },
}

impl DisplayStatus {
    pub fn is_connected(&self) -> bool {
        matches!(self, DisplayStatus::Connected { .. })
    }
}

impl std::fmt::Display for DisplayStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DisplayStatus::Starting => write!(f, "display: starting"),
            DisplayStatus::Connected { addr, screen } => {
                write!(
                    f,
                    "display: connected to {addr} ({}x{})",
                    screen[0], screen[1]
                )
            }
            DisplayStatus::Waiting { reason } => write!(f, "display: waiting ({reason})"),
            DisplayStatus::Failed { reason } => write!(f, "display: FAILED ({reason})"),
        }
    }
}

/// Counts since the client was made.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ClientCounters {
    /// States handed to `send` / `show`.
    pub submitted: u64,
    /// States written to the display.
    pub sent: u64,
    /// States replaced by a newer one before the worker took them.
    pub superseded: u64,
    /// States dropped because there was no working connection.
    pub dropped: u64,
    /// States the display reported drawn.
    pub acked: u64,
    /// States the display received but replaced by a newer one before
    /// drawing (its own newest-wins).
    pub display_superseded: u64,
    /// Connections made.
    pub connects: u64,
    /// Display processes started (spawn mode).
    pub starts: u64,
    /// States the display refused (a message it could not read); the
    /// newest refusal's reason is [`DisplayClient::last_rejection`].
    pub rejected: u64,
}

struct Outgoing {
    state: DisplayState,
    captured: Option<Instant>,
}

struct Inner {
    mailbox: Latest<Outgoing>,
    status: Mutex<DisplayStatus>,
    counters: Mutex<ClientCounters>,
    latency_ms: Mutex<Vec<f64>>,
    /// Why the display refused the newest state it refused.
    last_rejection: Mutex<Option<String>>,
    epoch: Instant,
    stop: AtomicBool,
    restart: AtomicBool,
    child_pid: Mutex<Option<u32>>,
    /// The closing screen was delivered: on stop, a started display is
    /// left to show it (it exits by itself, `smg display --linger`).
    detach: AtomicBool,
}

impl Inner {
    fn set_status(&self, s: DisplayStatus) {
        *self.status.lock().unwrap_or_else(|e| e.into_inner()) = s;
    }

    fn count(&self, f: impl FnOnce(&mut ClientCounters)) {
        f(&mut self.counters.lock().unwrap_or_else(|e| e.into_inner()));
    }
}

/// The runner's handle on the participant's display. Cheap to call from
/// the UI loop: nothing here waits on the network.
pub struct DisplayClient {
    inner: Arc<Inner>,
    worker: Option<JoinHandle<()>>,
}

impl DisplayClient {
    /// Starts the worker for `target`; returns at once (status `Starting`).
    pub fn new(target: DisplayTarget) -> Self {
        let inner = Arc::new(Inner {
            mailbox: Latest::default(),
            status: Mutex::new(DisplayStatus::Starting),
            counters: Mutex::new(ClientCounters::default()),
            latency_ms: Mutex::new(Vec::new()),
            last_rejection: Mutex::new(None),
            epoch: Instant::now(),
            stop: AtomicBool::new(false),
            restart: AtomicBool::new(false),
            child_pid: Mutex::new(None),
            detach: AtomicBool::new(false),
        });
        let w = inner.clone();
        let worker = std::thread::Builder::new()
            .name("display-client".into())
            .spawn(move || Worker::new(target, w).run())
            .expect("spawning the display client thread");
        DisplayClient {
            inner,
            worker: Some(worker),
        }
    }

    /// Connects to a display already running at `addr` (`HOST:PORT`).
    pub fn connect(addr: impl Into<String>) -> Self {
        Self::new(DisplayTarget::Connect(addr.into()))
    }

    /// Starts `smg display` as a child and connects to it.
    pub fn spawn(opts: SpawnOptions) -> Self {
        Self::new(DisplayTarget::Spawn(opts))
    }

    /// Sends a state drawn from the source frame captured at `captured`;
    /// its frame-to-screen latency is measured. Never blocks; a state not
    /// yet written is replaced by this one.
    pub fn send(&self, state: DisplayState, captured: Instant) {
        self.submit(state, Some(captured));
    }

    /// Sends a state not tied to a frame (an instruction); not timed.
    pub fn show(&self, state: DisplayState) {
        self.submit(state, None);
    }

    fn submit(&self, state: DisplayState, captured: Option<Instant>) {
        let replaced = self.inner.mailbox.put(Outgoing { state, captured });
        self.inner.count(|c| {
            c.submitted += 1;
            if replaced.is_some() {
                c.superseded += 1;
            }
        });
    }

    pub fn status(&self) -> DisplayStatus {
        self.inner
            .status
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    pub fn counters(&self) -> ClientCounters {
        *self
            .inner
            .counters
            .lock()
            .unwrap_or_else(|e| e.into_inner())
    }

    /// Why the display refused the newest state it refused (`None`: it
    /// has refused none); how many, [`ClientCounters::rejected`].
    pub fn last_rejection(&self) -> Option<String> {
        self.inner
            .last_rejection
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// Latency of the states drawn since the last call, then starts a new
    /// tally: call at the start of a trial (to discard) and at its end.
    pub fn take_latency(&self) -> LatencyStats {
        let samples = std::mem::take(
            &mut *self
                .inner
                .latency_ms
                .lock()
                .unwrap_or_else(|e| e.into_inner()),
        );
        LatencyStats::from_ms(&samples)
    }

    /// The last state before this client goes (the closing screen, e.g.
    /// `feed::closing_state`): written at once, waiting up to `timeout`
    /// for it to be written, and a display this client started is then
    /// not killed when the client is dropped but left to show it; it exits
    /// by itself after its `--linger` time (docs/display.md, Faults). True
    /// if the state was written.
    pub fn close(&self, state: DisplayState, timeout: Duration) -> bool {
        let before = self.counters().sent;
        self.submit(state, None);
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if self.counters().sent > before && self.inner.mailbox.is_empty() {
                self.inner.detach.store(true, Ordering::SeqCst);
                return true;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        false
    }

    /// Drops the connection (and, in spawn mode, kills and restarts the
    /// display process) at the worker's next turn: the investigator's
    /// "restart display".
    pub fn restart(&self) {
        self.inner.restart.store(true, Ordering::SeqCst);
        self.inner.mailbox.wake();
    }

    /// Process id of the display child, in spawn mode while one runs.
    pub fn child_pid(&self) -> Option<u32> {
        *self
            .inner
            .child_pid
            .lock()
            .unwrap_or_else(|e| e.into_inner())
    }

    /// Waits up to `timeout` for a connection (set-up and tests only: this
    /// one does block). Returns the last status when it did not come.
    pub fn wait_connected(&self, timeout: Duration) -> Result<(), DisplayStatus> {
        let end = Instant::now() + timeout;
        loop {
            let s = self.status();
            if s.is_connected() {
                return Ok(());
            }
            if Instant::now() >= end {
                return Err(s);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for DisplayClient {
    fn drop(&mut self) {
        self.inner.stop.store(true, Ordering::SeqCst);
        self.inner.mailbox.wake();
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

/// A live connection: the write side, and a flag the ack reader clears
/// when the display hangs up.
struct Conn {
    stream: TcpStream,
    alive: Arc<AtomicBool>,
}

impl Drop for Conn {
    fn drop(&mut self) {
        // The ack reader holds a clone of the socket: shut it down, or the
        // display would never see this end go away.
        let _ = self.stream.shutdown(std::net::Shutdown::Both);
    }
}

/// A display process this client started.
struct ChildDisplay {
    child: Child,
    addr: SocketAddr,
    stderr_tail: Arc<Mutex<Vec<String>>>,
    stderr_thread: Option<JoinHandle<()>>,
    ever_connected: bool,
}

impl ChildDisplay {
    /// Why it exited, from its exit status and its own last words.
    fn exit_reason(&mut self, status: std::process::ExitStatus) -> String {
        if let Some(t) = self.stderr_thread.take() {
            let _ = t.join();
        }
        let tail = self.stderr_tail.lock().unwrap_or_else(|e| e.into_inner());
        // Prefer smg's own one-line error over toolkit noise.
        let said = tail
            .iter()
            .rev()
            .find(|l| l.starts_with("smg"))
            .or(tail.last())
            .cloned();
        match said {
            Some(s) => format!("smg display exited ({status}): {s}"),
            None => format!("smg display exited ({status})"),
        }
    }

    fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Lets the process run on, not killed and not waited for (its
    /// output threads read on until it exits or this process does).
    fn detach(self) {
        drop(self);
    }
}

/// Why an attempt to reach the display failed, and how to report it.
enum Attempt {
    Waiting(String),
    Failed(String),
}

struct Worker {
    target: DisplayTarget,
    inner: Arc<Inner>,
    conn: Option<Conn>,
    child: Option<ChildDisplay>,
    /// The newest state, resent after a reconnect so the picture returns.
    last: Option<DisplayState>,
    seq: u64,
    backoff: Duration,
    next_attempt: Instant,
}

impl Worker {
    fn new(target: DisplayTarget, inner: Arc<Inner>) -> Self {
        Worker {
            target,
            inner,
            conn: None,
            child: None,
            last: None,
            seq: 0,
            backoff: INITIAL_BACKOFF,
            next_attempt: Instant::now(),
        }
    }

    fn run(mut self) {
        while !self.inner.stop.load(Ordering::SeqCst) {
            if self.inner.restart.swap(false, Ordering::SeqCst) {
                self.conn = None;
                if let Some(mut c) = self.child.take() {
                    c.kill();
                }
                *self
                    .inner
                    .child_pid
                    .lock()
                    .unwrap_or_else(|e| e.into_inner()) = None;
                self.inner.set_status(DisplayStatus::Waiting {
                    reason: "restarting the display".into(),
                });
                self.backoff = INITIAL_BACKOFF;
                self.next_attempt = Instant::now();
            }
            if let Some(c) = &self.conn {
                if !c.alive.load(Ordering::SeqCst) {
                    self.lost("the display closed the connection".into());
                }
            }
            let now = Instant::now();
            if self.conn.is_none() && now >= self.next_attempt {
                self.attempt();
            }
            let wait = if self.conn.is_some() {
                Duration::from_millis(100)
            } else {
                self.next_attempt
                    .saturating_duration_since(Instant::now())
                    .clamp(Duration::from_millis(1), Duration::from_millis(100))
            };
            if let Some(out) = self.inner.mailbox.take_timeout(wait) {
                self.deliver(out);
            }
        }
        self.conn = None;
        if let Some(mut c) = self.child.take() {
            if self.inner.detach.load(Ordering::SeqCst) {
                // Left to show the closing screen; it exits by itself.
                c.detach();
            } else {
                c.kill();
            }
        }
    }

    fn deliver(&mut self, out: Outgoing) {
        let seq = self.seq;
        self.seq += 1;
        let t_frame = out
            .captured
            .map(|t| t.saturating_duration_since(self.inner.epoch).as_secs_f64());
        let bytes = message::encode_state(seq, t_frame, &out.state);
        self.last = Some(out.state);
        let Some(conn) = &mut self.conn else {
            self.inner.count(|c| c.dropped += 1);
            return;
        };
        match conn.stream.write_all(&bytes) {
            Ok(()) => self.inner.count(|c| c.sent += 1),
            Err(e) => {
                self.inner.count(|c| c.dropped += 1);
                self.lost(format!("writing to the display failed: {e}"));
            }
        }
    }

    fn lost(&mut self, reason: String) {
        self.conn = None;
        self.inner.set_status(DisplayStatus::Waiting {
            reason: format!("{reason}; reconnecting"),
        });
        self.backoff = INITIAL_BACKOFF;
        self.next_attempt = Instant::now() + INITIAL_BACKOFF;
    }

    fn attempt(&mut self) {
        match self.establish() {
            Ok((conn, addr, screen)) => {
                self.conn = Some(conn);
                self.backoff = INITIAL_BACKOFF;
                self.inner.count(|c| c.connects += 1);
                self.inner
                    .set_status(DisplayStatus::Connected { addr, screen });
                if let Some(ch) = &mut self.child {
                    ch.ever_connected = true;
                }
                // Restore the picture at once, untimed (its frame is old).
                if let (Some(state), Some(conn)) = (&self.last, &mut self.conn) {
                    let bytes = message::encode_state(self.seq, None, state);
                    self.seq += 1;
                    if conn.stream.write_all(&bytes).is_err() {
                        self.lost("writing to the display failed".into());
                    }
                }
            }
            Err(a) => {
                self.inner.set_status(match a {
                    Attempt::Waiting(reason) => DisplayStatus::Waiting { reason },
                    Attempt::Failed(reason) => DisplayStatus::Failed { reason },
                });
                self.next_attempt = Instant::now() + self.backoff;
                self.backoff = (self.backoff * 2).min(MAX_BACKOFF);
            }
        }
    }

    fn establish(&mut self) -> Result<(Conn, SocketAddr, [u32; 2]), Attempt> {
        let addr = match &self.target {
            DisplayTarget::Connect(a) => resolve(a).map_err(Attempt::Waiting)?,
            DisplayTarget::Spawn(opts) => {
                let opts = opts.clone();
                self.ensure_child(&opts)?
            }
        };
        connect(addr, &self.inner).map_err(|e| match &self.target {
            DisplayTarget::Connect(_) => Attempt::Waiting(e),
            DisplayTarget::Spawn(_) => Attempt::Waiting(format!("started display: {e}")),
        })
    }

    /// Makes sure a child display runs; returns where it listens.
    fn ensure_child(&mut self, opts: &SpawnOptions) -> Result<SocketAddr, Attempt> {
        if let Some(ch) = &mut self.child {
            match ch.child.try_wait() {
                Ok(None) => return Ok(ch.addr),
                Ok(Some(status)) => {
                    let reason = ch.exit_reason(status);
                    let had_drawn = ch.ever_connected;
                    self.child = None;
                    *self
                        .inner
                        .child_pid
                        .lock()
                        .unwrap_or_else(|e| e.into_inner()) = None;
                    // One that worked and then died is restarted at once;
                    // one that never came up is a fault to show.
                    if !had_drawn {
                        return Err(Attempt::Failed(reason));
                    }
                    self.inner.set_status(DisplayStatus::Waiting {
                        reason: format!("{reason}; restarting it"),
                    });
                }
                Err(e) => {
                    return Err(Attempt::Failed(format!(
                        "cannot check the display process: {e}"
                    )))
                }
            }
        }
        let ch = start_child(opts, &self.inner)?;
        let addr = ch.addr;
        self.child = Some(ch);
        Ok(addr)
    }
}

fn resolve(addr: &str) -> Result<SocketAddr, String> {
    addr.to_socket_addrs()
        .map_err(|e| format!("display address {addr:?}: {e}"))?
        .next()
        .ok_or_else(|| format!("display address {addr:?} resolves to nothing"))
}

fn connect(addr: SocketAddr, inner: &Arc<Inner>) -> Result<(Conn, SocketAddr, [u32; 2]), String> {
    let stream = TcpStream::connect_timeout(&addr, CONNECT_TIMEOUT)
        .map_err(|e| format!("no display at {addr}: {e}"))?;
    let _ = stream.set_nodelay(true);
    stream
        .set_write_timeout(Some(WRITE_TIMEOUT))
        .map_err(|e| format!("display socket: {e}"))?;
    let read_half = stream
        .try_clone()
        .map_err(|e| format!("display socket: {e}"))?;
    // The hello comes first; it proves the peer speaks this format.
    read_half
        .set_read_timeout(Some(Duration::from_secs(3)))
        .map_err(|e| format!("display socket: {e}"))?;
    let mut reader = BufReader::new(read_half);
    let screen = match message::read_reply(&mut reader) {
        Ok(Some(Reply::Hello { screen, .. })) => screen,
        Ok(Some(other)) => return Err(format!("{addr} answered {other:?} instead of a hello")),
        Ok(None) => return Err(format!("{addr} closed the connection before its hello")),
        Err(e) => return Err(format!("{addr} is not an smg display: {e}")),
    };
    let _ = reader.get_ref().set_read_timeout(None);
    let alive = Arc::new(AtomicBool::new(true));
    {
        let alive = alive.clone();
        let inner = inner.clone();
        std::thread::Builder::new()
            .name("display-acks".into())
            .spawn(move || read_acks(reader, alive, inner))
            .map_err(|e| format!("spawning the ack reader: {e}"))?;
    }
    Ok((Conn { stream, alive }, addr, screen))
}

fn read_acks(mut reader: BufReader<TcpStream>, alive: Arc<AtomicBool>, inner: Arc<Inner>) {
    loop {
        match message::read_reply(&mut reader) {
            Ok(Some(Reply::Ack {
                t_frame,
                superseded,
                ..
            })) => {
                let now = inner.epoch.elapsed().as_secs_f64();
                inner.count(|c| {
                    c.acked += 1;
                    c.display_superseded += superseded;
                });
                if let Some(t) = t_frame {
                    inner
                        .latency_ms
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .push((now - t) * 1e3);
                }
            }
            Ok(Some(Reply::Error { message })) => {
                // Counted and kept for the investigator's display line
                // (not written to stderr, under the terminal UI).
                inner.count(|c| c.rejected += 1);
                *inner
                    .last_rejection
                    .lock()
                    .unwrap_or_else(|e| e.into_inner()) = Some(message);
            }
            Ok(Some(Reply::Hello { .. })) => {}
            Ok(None) | Err(_) => break,
        }
        if !alive.load(Ordering::SeqCst) {
            break;
        }
    }
    alive.store(false, Ordering::SeqCst);
    inner.mailbox.wake();
}

fn start_child(opts: &SpawnOptions, inner: &Arc<Inner>) -> Result<ChildDisplay, Attempt> {
    // No X server, no point in starting a process: say so (the probe is one
    // socket connection, cheap enough to repeat on every retry, so the
    // display comes up by itself once the X server is there).
    let x = opts
        .x_display
        .clone()
        .or_else(|| std::env::var("DISPLAY").ok());
    if let Err(reason) = super::xserver::probe(x.as_deref()) {
        return Err(Attempt::Failed(reason));
    }
    let mut cmd = Command::new(&opts.program);
    cmd.arg("display").arg("--listen").arg("127.0.0.1:0");
    // The display exits by itself if this process goes without killing it.
    cmd.arg("--parent-pid").arg(std::process::id().to_string());
    if let Some(s) = &opts.screen {
        cmd.arg("--screen").arg(s);
    }
    if let Some(l) = opts.linger_s {
        cmd.arg("--linger").arg(l.to_string());
    }
    if let Some(d) = &opts.x_display {
        cmd.env("DISPLAY", d);
    }
    cmd.stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut child = cmd.spawn().map_err(|e| {
        Attempt::Failed(format!(
            "cannot start {} display: {e}",
            opts.program.display()
        ))
    })?;
    inner.count(|c| c.starts += 1);
    *inner.child_pid.lock().unwrap_or_else(|e| e.into_inner()) = Some(child.id());
    let stdout = child.stdout.take().expect("stdout is piped");
    let stderr = child.stderr.take().expect("stderr is piped");
    let (tx, rx) = mpsc::channel();
    let _ = std::thread::Builder::new()
        .name("display-stdout".into())
        .spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if let Some(rest) = line.split("listening on ").nth(1) {
                    let addr = rest.split_whitespace().next().unwrap_or("").to_string();
                    let _ = tx.send(addr);
                }
            }
        });
    let stderr_tail = Arc::new(Mutex::new(Vec::new()));
    let stderr_thread = {
        let tail = stderr_tail.clone();
        std::thread::Builder::new()
            .name("display-stderr".into())
            .spawn(move || {
                for line in BufReader::new(stderr).lines() {
                    let Ok(line) = line else { break };
                    let mut t = tail.lock().unwrap_or_else(|e| e.into_inner());
                    t.push(line);
                    if t.len() > 20 {
                        t.remove(0);
                    }
                }
            })
            .ok()
    };
    let mut ch = ChildDisplay {
        child,
        addr: SocketAddr::from(([127, 0, 0, 1], 0)),
        stderr_tail,
        stderr_thread,
        ever_connected: false,
    };
    let end = Instant::now() + START_TIMEOUT;
    loop {
        match rx.recv_timeout(Duration::from_millis(20)) {
            Ok(a) => match a.parse() {
                Ok(addr) => {
                    ch.addr = addr;
                    return Ok(ch);
                }
                Err(_) => {
                    ch.kill();
                    return Err(Attempt::Failed(format!(
                        "smg display said it listens on {a:?}, which is not an address"
                    )));
                }
            },
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => {}
        }
        if let Ok(Some(status)) = ch.child.try_wait() {
            *inner.child_pid.lock().unwrap_or_else(|e| e.into_inner()) = None;
            return Err(Attempt::Failed(ch.exit_reason(status)));
        }
        if Instant::now() >= end || inner.stop.load(Ordering::SeqCst) {
            ch.kill();
            *inner.child_pid.lock().unwrap_or_else(|e| e.into_inner()) = None;
            return Err(Attempt::Failed(format!(
                "smg display did not start listening within {} s",
                START_TIMEOUT.as_secs()
            )));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::TcpListener;

    /// A fake display: says hello, reads states, acks each one.
    fn fake_display(listener: TcpListener) -> std::thread::JoinHandle<Vec<u64>> {
        std::thread::spawn(move || {
            let (s, _) = listener.accept().unwrap();
            let mut w = s.try_clone().unwrap();
            w.write_all(&message::encode_reply(&Reply::Hello {
                v: 1,
                screen: [640, 480],
            }))
            .unwrap();
            let mut r = BufReader::new(s);
            let mut seqs = Vec::new();
            while let Ok(Some(m)) = message::read_state(&mut r) {
                seqs.push(m.seq);
                let ack = Reply::Ack {
                    seq: m.seq,
                    t_frame: m.t_frame,
                    superseded: 0,
                    draw_ms: 0.0,
                };
                if w.write_all(&message::encode_reply(&ack)).is_err() {
                    break;
                }
                if m.state == DisplayState::Blank {
                    break;
                }
            }
            seqs
        })
    }

    fn one_d(y: f64) -> DisplayState {
        DisplayState::Task1d {
            target_y: Some(y),
            cursor_y: Some(y),
        }
    }

    #[test]
    fn states_reach_the_display_and_acks_become_latencies() {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = l.local_addr().unwrap().to_string();
        let fake = fake_display(l);
        let c = DisplayClient::connect(addr);
        c.wait_connected(Duration::from_secs(5)).unwrap();
        assert!(matches!(
            c.status(),
            DisplayStatus::Connected {
                screen: [640, 480],
                ..
            }
        ));
        for i in 0..20 {
            c.send(one_d(i as f64 / 20.0), Instant::now());
            std::thread::sleep(Duration::from_millis(5));
        }
        // Wait on one snapshot of the counters until every state has left
        // the mailbox and every sent one is acknowledged (reading the
        // counters twice raced with the worker sending the last state).
        let end = Instant::now() + Duration::from_secs(5);
        loop {
            let n = c.counters();
            if n.sent > 0 && n.sent + n.superseded + n.dropped == n.submitted && n.acked >= n.sent {
                break;
            }
            assert!(Instant::now() < end, "{n:?}");
            std::thread::sleep(Duration::from_millis(5));
        }
        let acked = c.counters().acked;
        let stats = c.take_latency();
        assert_eq!(stats.count as u64, acked);
        assert!(stats.median_ms.unwrap() >= 0.0 && stats.p99_ms.unwrap() < 1000.0);
        assert_eq!(c.take_latency().count, 0, "take_latency starts a new tally");
        c.show(DisplayState::Blank);
        let seqs = fake.join().unwrap();
        // Sequence numbers only go up, whatever was coalesced.
        assert!(seqs.windows(2).all(|w| w[0] < w[1]), "{seqs:?}");
        let n = c.counters();
        assert_eq!(n.submitted, 21);
        assert_eq!(n.sent + n.superseded + n.dropped, n.submitted);
    }

    #[test]
    fn with_no_display_send_returns_at_once_and_counts_drops() {
        // A port with nothing behind it.
        let addr = {
            let l = TcpListener::bind("127.0.0.1:0").unwrap();
            l.local_addr().unwrap().to_string()
        };
        let c = DisplayClient::connect(addr.clone());
        let start = Instant::now();
        for i in 0..1000 {
            c.send(one_d((i % 10) as f64 / 10.0), Instant::now());
        }
        assert!(start.elapsed() < Duration::from_millis(500));
        std::thread::sleep(Duration::from_millis(200));
        match c.status() {
            DisplayStatus::Waiting { reason } => assert!(reason.contains(&addr), "{reason}"),
            s => panic!("{s:?}"),
        }
        let n = c.counters();
        assert_eq!(n.sent, 0);
        assert_eq!(n.dropped + n.superseded, 1000);
    }

    #[test]
    fn a_peer_that_is_not_a_display_is_named() {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = l.local_addr().unwrap().to_string();
        let t = std::thread::spawn(move || {
            let (mut s, _) = l.accept().unwrap();
            s.write_all(b"SSH-2.0-OpenSSH\n").unwrap();
            std::thread::sleep(Duration::from_millis(300));
        });
        let c = DisplayClient::connect(addr);
        std::thread::sleep(Duration::from_millis(200));
        match c.status() {
            DisplayStatus::Waiting { reason } => {
                assert!(reason.contains("is not an smg display"), "{reason}")
            }
            s => panic!("{s:?}"),
        }
        t.join().unwrap();
    }

    #[test]
    fn no_x_server_is_a_failure_that_names_it_and_starts_nothing() {
        let c = DisplayClient::spawn(SpawnOptions {
            program: "/nonexistent/smg".into(),
            x_display: Some(":987".into()),
            screen: None,
            linger_s: None,
        });
        let end = Instant::now() + Duration::from_secs(5);
        loop {
            match c.status() {
                DisplayStatus::Failed { reason } => {
                    assert!(reason.contains("no X server at DISPLAY=:987"), "{reason}");
                    break;
                }
                s => assert!(Instant::now() < end, "{s:?}"),
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        // Sending goes on, dropped and counted.
        c.send(one_d(0.5), Instant::now());
        assert_eq!(c.counters().starts, 0);
        assert_eq!(c.child_pid(), None);
    }
}
