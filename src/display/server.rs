//! The `smg display` process: checks the X display, listens on a TCP
//! address (loopback by default), and draws the newest state from the one
//! connected runner in a fullscreen OpenCV window, acknowledging each state
//! it has put on screen. A reader thread per connection decodes messages
//! into a newest-wins mailbox; the main thread (which owns the window, as
//! highgui requires) only ever draws the latest, so it never falls behind.
//! When the runner goes away it shows "Waiting for the session" and takes
//! the next connection; a newer connection replaces an older one. Started by
//! a runner (`--parent-pid`), it exits by itself once that runner is gone.

use std::io::{BufReader, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use opencv::highgui;

use super::latest::Latest;
use super::layout::Screen;
use super::message::{self, Reply, StateMessage, PROTOCOL_VERSION};
use super::render::{self, Scene};
use super::xserver::{self, Probe};

/// Name of the highgui window.
pub const WINDOW: &str = "smg display";
/// Screen size used when neither `--screen` nor the X server tell one.
pub const FALLBACK_SCREEN: Screen = Screen {
    width: 1920,
    height: 1080,
};

/// Why `smg display` could not run.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    #[error("{0}")]
    NoX(String),
    #[error("cannot listen on {addr}: {source}")]
    Listen {
        addr: String,
        source: std::io::Error,
    },
    #[error("the display window failed: {0}")]
    Window(#[from] opencv::Error),
}

#[derive(Debug, Clone)]
pub struct ServerOptions {
    /// `HOST:PORT` to listen on.
    pub listen: String,
    /// Screen size; `None` asks the X server (then `xwininfo -root`).
    pub screen: Option<Screen>,
    /// The X display (the value of `DISPLAY`).
    pub x_display: Option<String>,
    /// Exit once this process is no longer our parent (the runner that
    /// started us is gone, whatever way it went: even a SIGKILL leaves no
    /// orphaned window on the participant's screen).
    pub parent_pid: Option<u32>,
    /// How long the closing screen stays up once the runner that started
    /// us is gone (a key pressed in the window ends it sooner).
    pub linger: Duration,
}

/// The default of [`ServerOptions::linger`].
pub const DEFAULT_LINGER: Duration = Duration::from_secs(30);

/// How often the parent is checked for.
const PARENT_CHECK: Duration = Duration::from_millis(250);

/// True while `pid` is still this process's parent. A process whose parent
/// dies is handed to init (or a subreaper), so the parent id changes.
fn parent_alive(pid: u32) -> bool {
    std::os::unix::process::parent_id() == pid
}

/// What the reader threads hand to the drawing loop.
enum Incoming {
    State {
        generation: u64,
        msg: StateMessage,
        received: Instant,
        peer: Arc<TcpStream>,
    },
    Disconnected {
        generation: u64,
        /// The connection's last state, when it was the closing screen:
        /// drawn even if the hang-up replaced it in the mailbox.
        closing: Option<message::DisplayState>,
    },
}

struct Inbox {
    latest: Latest<Incoming>,
    /// Generation of the connection being served; older ones are ignored.
    current: AtomicU64,
    /// States replaced in the mailbox before they were drawn.
    superseded: AtomicU64,
    /// The connection being served, so a newer one can close it.
    peer: Mutex<Option<Arc<TcpStream>>>,
}

/// Decides the screen size: the option, else the X server's root window,
/// else `xwininfo -root`, else 1920x1080. Returns it with where it came from.
fn screen_size(opt: Option<Screen>, probe: &Probe, display: &str) -> (Screen, &'static str) {
    if let Some(s) = opt {
        return (s, "--screen");
    }
    if let Probe::Screen(s, _) = probe {
        if s.width >= 64 && s.height >= 64 {
            return (*s, "X server");
        }
    }
    if let Some(s) = xserver::screen_from_xwininfo(display) {
        return (s, "xwininfo");
    }
    (FALLBACK_SCREEN, "default")
}

/// Runs the display until the process is killed. Returns only on a fault
/// that leaves nothing to show.
pub fn run(opts: ServerOptions) -> Result<(), ServerError> {
    let probe = xserver::probe(opts.x_display.as_deref()).map_err(ServerError::NoX)?;
    let display = opts.x_display.clone().unwrap_or_default();
    let (screen, source) = screen_size(opts.screen, &probe, &display);
    let listener = TcpListener::bind(&opts.listen).map_err(|source| ServerError::Listen {
        addr: opts.listen.clone(),
        source,
    })?;
    let local = listener
        .local_addr()
        .map_err(|source| ServerError::Listen {
            addr: opts.listen.clone(),
            source,
        })?;
    // The runner that started us reads this line to learn the port.
    let mut out = std::io::stdout();
    let _ = writeln!(
        out,
        "smg display: listening on {local} (screen {}x{} from {source}, DISPLAY={display})",
        screen.width, screen.height
    );
    let _ = out.flush();
    if let Probe::Refused(why) = &probe {
        eprintln!(
            "smg display: the X server refused the size query ({why}); trying the window anyway"
        );
    }

    let inbox = Arc::new(Inbox {
        latest: Latest::default(),
        current: AtomicU64::new(0),
        superseded: AtomicU64::new(0),
        peer: Mutex::new(None),
    });
    {
        let inbox = inbox.clone();
        std::thread::Builder::new()
            .name("display-accept".into())
            .spawn(move || accept_loop(listener, inbox, screen))
            .expect("spawning the accept thread");
    }
    if let Some(pid) = opts.parent_pid {
        if !parent_alive(pid) {
            eprintln!("smg display: process {pid} is not my parent; exiting");
            return Ok(());
        }
    }
    draw_loop(
        &inbox,
        screen,
        &local,
        opts.x_display.as_deref(),
        opts.parent_pid,
        opts.linger,
    )
}

fn open_window(screen: Screen) -> opencv::Result<()> {
    highgui::named_window(
        WINDOW,
        highgui::WINDOW_NORMAL | highgui::WINDOW_GUI_NORMAL | highgui::WINDOW_FREERATIO,
    )?;
    // Without a window manager (kiosk, Xvfb) the fullscreen request does
    // nothing, so size and place the window on the screen ourselves first.
    highgui::resize_window(WINDOW, screen.width as i32, screen.height as i32)?;
    highgui::move_window(WINDOW, 0, 0)?;
    highgui::set_window_property(
        WINDOW,
        highgui::WND_PROP_FULLSCREEN,
        highgui::WINDOW_FULLSCREEN as f64,
    )?;
    Ok(())
}

fn draw_loop(
    inbox: &Inbox,
    screen: Screen,
    local: &SocketAddr,
    x_display: Option<&str>,
    parent_pid: Option<u32>,
    linger: Duration,
) -> Result<(), ServerError> {
    let listen = local.to_string();
    let mut canvas = render::new_canvas(screen)?;
    open_window(screen)?;
    render::draw(&mut canvas, screen, Scene::Waiting { listen: &listen })?;
    highgui::imshow(WINDOW, &canvas)?;
    highgui::wait_key(1)?;
    if let Err(e) = xserver::park_pointer(x_display) {
        eprintln!("smg display: the mouse pointer stays where it is: {e}");
    }
    let mut checked = Instant::now();
    // The closing screen is up: it stays when the runner goes (no
    // "Waiting for the session"), and a started display lingers with it.
    let mut closing = false;
    loop {
        if let Some(pid) = parent_pid {
            if checked.elapsed() >= PARENT_CHECK {
                checked = Instant::now();
                if !parent_alive(pid) {
                    // Not eprintln!: the runner's end of the pipe may be
                    // gone, and a failed write must not end the screen.
                    use std::io::Write as _;
                    let mut err = std::io::stderr();
                    if closing {
                        let _ = writeln!(
                            err,
                            "smg display: the session that started me (pid {pid}) is over; \
                             the closing screen stays {} s",
                            linger.as_secs_f64()
                        );
                        linger_then_exit(linger)?;
                    } else {
                        let _ = writeln!(
                            err,
                            "smg display: the session that started me (pid {pid}) is gone; exiting"
                        );
                    }
                    return Ok(());
                }
            }
        }
        match inbox.latest.take_timeout(Duration::from_millis(10)) {
            Some(Incoming::State {
                generation,
                msg,
                received,
                peer,
            }) => {
                if generation != inbox.current.load(Ordering::SeqCst) {
                    continue;
                }
                closing = matches!(msg.state, message::DisplayState::Closing { .. });
                render::draw(&mut canvas, screen, Scene::State(&msg.state))?;
                highgui::imshow(WINDOW, &canvas)?;
                // One turn of the window's event loop paints the new image;
                // pollKey does it without waitKey's 1 ms timer.
                highgui::poll_key()?;
                let ack = Reply::Ack {
                    seq: msg.seq,
                    t_frame: msg.t_frame,
                    superseded: inbox.superseded.swap(0, Ordering::SeqCst),
                    draw_ms: received.elapsed().as_secs_f64() * 1e3,
                };
                // A runner that stopped reading must not stall the screen:
                // the write has a timeout and its failure is ignored.
                let _ = (&*peer).write_all(&message::encode_reply(&ack));
            }
            Some(Incoming::Disconnected {
                generation,
                closing: Some(state),
            }) if !closing && generation == inbox.current.load(Ordering::SeqCst) => {
                // The goodbye came with the hang-up, before it was drawn:
                // draw it now, then go on as below.
                closing = true;
                render::draw(&mut canvas, screen, Scene::State(&state))?;
                highgui::imshow(WINDOW, &canvas)?;
                highgui::wait_key(1)?;
                inbox.latest.put(Incoming::Disconnected {
                    generation,
                    closing: None,
                });
            }
            Some(Incoming::Disconnected { generation, .. })
                if closing
                    && parent_pid.is_some()
                    && generation == inbox.current.load(Ordering::SeqCst) =>
            {
                // The runner that started us said goodbye: the closing
                // screen stays its time, then this process ends.
                use std::io::Write as _;
                let _ = writeln!(
                    std::io::stderr(),
                    "smg display: the session is over; the closing screen stays {} s",
                    linger.as_secs_f64()
                );
                return linger_then_exit(linger);
            }
            Some(Incoming::Disconnected { generation, .. }) => {
                if generation == inbox.current.load(Ordering::SeqCst) && !closing {
                    render::draw(&mut canvas, screen, Scene::Waiting { listen: &listen })?;
                    highgui::imshow(WINDOW, &canvas)?;
                    highgui::wait_key(1)?;
                }
            }
            None => {
                // Keep the window's events flowing (expose, resize).
                highgui::wait_key(1)?;
            }
        }
    }
}

/// Keeps the window (the closing screen) up for `linger`, or until a key
/// is pressed in it.
fn linger_then_exit(linger: Duration) -> Result<(), ServerError> {
    let end = Instant::now() + linger;
    while Instant::now() < end {
        if highgui::wait_key(20)? >= 0 {
            break;
        }
    }
    Ok(())
}

fn accept_loop(listener: TcpListener, inbox: Arc<Inbox>, screen: Screen) {
    let mut generation = 0u64;
    for stream in listener.incoming() {
        let stream = match stream {
            Ok(s) => s,
            Err(e) => {
                eprintln!("smg display: accepting a connection failed: {e}");
                std::thread::sleep(Duration::from_millis(100));
                continue;
            }
        };
        generation += 1;
        let _ = stream.set_nodelay(true);
        let _ = stream.set_write_timeout(Some(Duration::from_millis(200)));
        let peer = Arc::new(stream);
        let hello = Reply::Hello {
            v: PROTOCOL_VERSION,
            screen: [screen.width, screen.height],
        };
        if (&*peer).write_all(&message::encode_reply(&hello)).is_err() {
            continue;
        }
        // The newest runner wins: close the previous one.
        inbox.current.store(generation, Ordering::SeqCst);
        if let Some(old) = inbox
            .peer
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .replace(peer.clone())
        {
            let _ = old.shutdown(std::net::Shutdown::Both);
        }
        let inbox = inbox.clone();
        let _ = std::thread::Builder::new()
            .name(format!("display-conn-{generation}"))
            .spawn(move || read_loop(peer, generation, inbox));
    }
}

fn read_loop(peer: Arc<TcpStream>, generation: u64, inbox: Arc<Inbox>) {
    let mut reader = BufReader::with_capacity(1 << 18, &*peer);
    let mut closing = None;
    loop {
        match message::read_state(&mut reader) {
            Ok(Some(msg)) => {
                if generation != inbox.current.load(Ordering::SeqCst) {
                    return;
                }
                closing = matches!(msg.state, message::DisplayState::Closing { .. })
                    .then(|| msg.state.clone());
                let replaced = inbox.latest.put(Incoming::State {
                    generation,
                    msg,
                    received: Instant::now(),
                    peer: peer.clone(),
                });
                if matches!(replaced, Some(Incoming::State { .. })) {
                    inbox.superseded.fetch_add(1, Ordering::SeqCst);
                }
            }
            Ok(None) => break,
            Err(e) => {
                let reply = Reply::Error {
                    message: e.to_string(),
                };
                let _ = (&*peer).write_all(&message::encode_reply(&reply));
                if !e.is_recoverable() {
                    let _ = peer.shutdown(std::net::Shutdown::Both);
                    break;
                }
            }
        }
    }
    if generation == inbox.current.load(Ordering::SeqCst) {
        inbox.latest.put(Incoming::Disconnected {
            generation,
            closing,
        });
    }
}
