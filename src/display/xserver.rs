//! Finds the X server that `DISPLAY` names and asks it for the screen size,
//! before OpenCV touches it: highgui's Qt and GTK back ends abort the whole
//! process when there is no X server, and the participant's screen needs a
//! clear one-line error instead. Speaks only the X11 connection set-up
//! (with the MIT-MAGIC-COOKIE-1 from `XAUTHORITY` or `~/.Xauthority`);
//! drawing is OpenCV's business.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::time::Duration;

use super::layout::Screen;

/// A parsed `DISPLAY` value such as `:0`, `:1.0` or `host:10.0`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct XDisplay {
    /// Empty or `unix` for a local socket.
    pub host: String,
    pub number: u32,
    pub screen: u32,
}

impl XDisplay {
    pub fn parse(s: &str) -> Result<Self, String> {
        let (host, rest) = s.rsplit_once(':').ok_or_else(|| {
            format!("DISPLAY {s:?} is not an X display name like :0 or host:10.0")
        })?;
        let (num, screen) = match rest.split_once('.') {
            Some((n, sc)) => (n, sc),
            None => (rest, "0"),
        };
        let bad = || format!("DISPLAY {s:?} is not an X display name like :0 or host:10.0");
        Ok(XDisplay {
            host: host.to_string(),
            number: num.parse().map_err(|_| bad())?,
            screen: screen.parse().map_err(|_| bad())?,
        })
    }

    fn is_local(&self) -> bool {
        self.host.is_empty() || self.host == "unix"
    }
}

/// A connection to the X server, over a local socket or TCP.
trait Conn: Read + Write {}
impl<T: Read + Write> Conn for T {}

fn connect(d: &XDisplay, raw: &str) -> Result<Box<dyn Conn>, String> {
    let timeout = Duration::from_secs(3);
    if d.is_local() {
        let path = format!("/tmp/.X11-unix/X{}", d.number);
        let file_err = match UnixStream::connect(&path) {
            Ok(s) => {
                s.set_read_timeout(Some(timeout)).ok();
                return Ok(Box::new(s));
            }
            Err(e) => e,
        };
        // Linux X servers also listen on an abstract socket of that name.
        #[cfg(target_os = "linux")]
        {
            use std::os::linux::net::SocketAddrExt;
            if let Ok(addr) = std::os::unix::net::SocketAddr::from_abstract_name(path.as_bytes()) {
                if let Ok(s) = UnixStream::connect_addr(&addr) {
                    s.set_read_timeout(Some(timeout)).ok();
                    return Ok(Box::new(s));
                }
            }
        }
        Err(format!("no X server at DISPLAY={raw} ({path}: {file_err})"))
    } else {
        let port = 6000 + d.number;
        let addrs = std::net::ToSocketAddrs::to_socket_addrs(&(d.host.as_str(), port as u16))
            .map_err(|e| format!("no X server at DISPLAY={raw} (host {}: {e})", d.host))?;
        let mut last = None;
        for a in addrs {
            match TcpStream::connect_timeout(&a, timeout) {
                Ok(s) => {
                    s.set_read_timeout(Some(timeout)).ok();
                    return Ok(Box::new(s));
                }
                Err(e) => last = Some(e),
            }
        }
        Err(format!(
            "no X server at DISPLAY={raw} (TCP {}:{port}: {})",
            d.host,
            last.map(|e| e.to_string())
                .unwrap_or_else(|| "no address".into())
        ))
    }
}

/// What the X server said to our connection set-up.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Probe {
    /// Accepted; the size of the screen `DISPLAY` names, and its root
    /// window.
    Screen(Screen, u32),
    /// A server is there but refused us (usually authorization); it may
    /// still accept OpenCV, which finds credentials in more ways than we do.
    Refused(String),
}

/// Checks that `DISPLAY` (the value given) names a reachable X server and
/// reads its screen size. `Err` is a one-line reason for the investigator.
pub fn probe(display: Option<&str>) -> Result<Probe, String> {
    Ok(open(display)?.1)
}

/// Moves the mouse pointer to the bottom-right pixel of the screen, so it
/// does not sit in the middle of the participant's picture. Call once the
/// window is up (a window being mapped may move the pointer).
pub fn park_pointer(display: Option<&str>) -> Result<(), String> {
    let (mut conn, probe) = open(display)?;
    let Probe::Screen(s, root) = probe else {
        return Err("the X server refused the connection".into());
    };
    // WarpPointer (opcode 41), 6 words: no source window, the root as
    // destination; then GetInputFocus (43) and its reply, so the warp is
    // known to be done before the connection closes.
    let mut req = vec![41u8, 0];
    req.extend_from_slice(&6u16.to_le_bytes());
    req.extend_from_slice(&0u32.to_le_bytes());
    req.extend_from_slice(&root.to_le_bytes());
    req.extend_from_slice(&[0; 8]);
    req.extend_from_slice(&(s.width.saturating_sub(1) as i16).to_le_bytes());
    req.extend_from_slice(&(s.height.saturating_sub(1) as i16).to_le_bytes());
    req.extend_from_slice(&[43, 0, 1, 0]);
    let io = |e: std::io::Error| format!("moving the pointer: {e}");
    conn.write_all(&req).map_err(io)?;
    let mut reply = [0u8; 32];
    conn.read_exact(&mut reply).map_err(io)?;
    if reply[0] != 1 {
        return Err(format!("moving the pointer: X error code {}", reply[1]));
    }
    Ok(())
}

fn open(display: Option<&str>) -> Result<(Box<dyn Conn>, Probe), String> {
    let raw = match display {
        Some(d) if !d.trim().is_empty() => d.trim(),
        _ => {
            return Err(
                "no X display: DISPLAY is not set (run it on the participant's screen, e.g. DISPLAY=:0 smg display)"
                    .into(),
            )
        }
    };
    let d = XDisplay::parse(raw)?;
    let mut conn = connect(&d, raw)?;
    let cookie = find_cookie(&d);
    let (name, data): (&[u8], Vec<u8>) = match &cookie {
        Some(c) => (b"MIT-MAGIC-COOKIE-1", c.clone()),
        None => (b"", Vec::new()),
    };
    let mut req = vec![b'l', 0];
    req.extend_from_slice(&11u16.to_le_bytes());
    req.extend_from_slice(&0u16.to_le_bytes());
    req.extend_from_slice(&(name.len() as u16).to_le_bytes());
    req.extend_from_slice(&(data.len() as u16).to_le_bytes());
    req.extend_from_slice(&[0, 0]);
    req.extend_from_slice(name);
    req.resize(req.len().next_multiple_of(4), 0);
    req.extend_from_slice(&data);
    req.resize(req.len().next_multiple_of(4), 0);
    let io = |e: std::io::Error| format!("X server at DISPLAY={raw} did not answer: {e}");
    conn.write_all(&req).map_err(io)?;
    let mut head = [0u8; 8];
    conn.read_exact(&mut head).map_err(io)?;
    let extra = u16::from_le_bytes([head[6], head[7]]) as usize * 4;
    let mut body = vec![0u8; extra];
    conn.read_exact(&mut body).map_err(io)?;
    let probe = parse_setup_reply(head, &body, d.screen)?;
    Ok((conn, probe))
}

/// Parses the X11 connection set-up reply (little-endian, as requested).
pub fn parse_setup_reply(head: [u8; 8], body: &[u8], screen: u32) -> Result<Probe, String> {
    let u16_at = |b: &[u8], i: usize| -> Result<u16, String> {
        b.get(i..i + 2)
            .map(|s| u16::from_le_bytes([s[0], s[1]]))
            .ok_or_else(|| "X server's set-up reply is too short".to_string())
    };
    match head[0] {
        1 => {}
        0 => {
            let n = head[1] as usize;
            let reason = String::from_utf8_lossy(&body[..n.min(body.len())])
                .trim()
                .to_string();
            return Ok(Probe::Refused(reason));
        }
        _ => {
            return Ok(Probe::Refused(
                "the X server asks for more authentication".into(),
            ))
        }
    }
    let vendor_len = u16_at(body, 16)? as usize;
    let n_screens = *body.get(20).ok_or("X server's set-up reply is too short")? as u32;
    let n_formats = body[21] as usize;
    if screen >= n_screens {
        return Err(format!(
            "DISPLAY asks for screen {screen} but the X server has {n_screens}"
        ));
    }
    let mut at = 32 + vendor_len.next_multiple_of(4) + 8 * n_formats;
    for _ in 0..screen {
        // Skip a SCREEN: 40 bytes, then its depths, each 8 bytes plus
        // 24 per visual.
        let n_depths = *body
            .get(at + 39)
            .ok_or("X server's set-up reply is too short")?;
        at += 40;
        for _ in 0..n_depths {
            let n_visuals = u16_at(body, at + 2)? as usize;
            at += 8 + 24 * n_visuals;
        }
    }
    let root = body
        .get(at..at + 4)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .ok_or("X server's set-up reply is too short")?;
    let width = u16_at(body, at + 20)? as u32;
    let height = u16_at(body, at + 22)? as u32;
    Ok(Probe::Screen(Screen { width, height }, root))
}

fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

fn find_cookie(d: &XDisplay) -> Option<Vec<u8>> {
    let path = std::env::var_os("XAUTHORITY")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".Xauthority")))?;
    let bytes = std::fs::read(path).ok()?;
    let host = if d.is_local() {
        hostname()
    } else {
        d.host.clone()
    };
    cookie_from_xauthority(&bytes, d.is_local(), &host, d.number)
}

/// Finds the MIT-MAGIC-COOKIE-1 for display `number` in the bytes of an
/// Xauthority file (big-endian length-prefixed records).
pub fn cookie_from_xauthority(
    bytes: &[u8],
    local: bool,
    host: &str,
    number: u32,
) -> Option<Vec<u8>> {
    const FAMILY_LOCAL: u16 = 256;
    const FAMILY_WILD: u16 = 65535;
    let mut at = 0;
    let field = |at: &mut usize| -> Option<Vec<u8>> {
        let n = u16::from_be_bytes(bytes.get(*at..*at + 2)?.try_into().ok()?) as usize;
        let v = bytes.get(*at + 2..*at + 2 + n)?.to_vec();
        *at += 2 + n;
        Some(v)
    };
    let mut fallback = None;
    while at < bytes.len() {
        let family = u16::from_be_bytes(bytes.get(at..at + 2)?.try_into().ok()?);
        at += 2;
        let address = field(&mut at)?;
        let num = field(&mut at)?;
        let name = field(&mut at)?;
        let data = field(&mut at)?;
        if name != b"MIT-MAGIC-COOKIE-1" {
            continue;
        }
        let num_ok = num.is_empty() || num == number.to_string().as_bytes();
        if !num_ok {
            continue;
        }
        let addr_ok = family == FAMILY_WILD
            || (local && family == FAMILY_LOCAL && address == host.as_bytes())
            || (!local && address == host.as_bytes());
        if addr_ok {
            return Some(data);
        }
        if local && family == FAMILY_LOCAL {
            // A cookie for this display number under another host name (the
            // machine was renamed): better than none.
            fallback.get_or_insert(data);
        }
    }
    fallback
}

/// The screen size from `xwininfo -root`, if that tool is installed.
pub fn screen_from_xwininfo(display: &str) -> Option<Screen> {
    let out = std::process::Command::new("xwininfo")
        .arg("-root")
        .env("DISPLAY", display)
        .stderr(std::process::Stdio::null())
        .output()
        .ok()?;
    let text = String::from_utf8_lossy(&out.stdout);
    let get = |key: &str| -> Option<u32> {
        text.lines()
            .find_map(|l| l.trim().strip_prefix(key))
            .and_then(|v| v.trim().parse().ok())
    };
    Some(Screen {
        width: get("Width:")?,
        height: get("Height:")?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_names_parse() {
        assert_eq!(
            XDisplay::parse(":0").unwrap(),
            XDisplay {
                host: String::new(),
                number: 0,
                screen: 0
            }
        );
        assert_eq!(XDisplay::parse("host:10.1").unwrap().screen, 1);
        assert!(XDisplay::parse("nope").unwrap_err().contains("\"nope\""));
        assert!(XDisplay::parse(":x").is_err());
    }

    #[test]
    fn unset_display_is_one_clear_line() {
        let e = probe(None).unwrap_err();
        assert!(e.contains("DISPLAY is not set"), "{e}");
        assert!(!e.contains('\n'));
    }

    #[test]
    fn a_display_with_no_server_names_the_socket() {
        let e = probe(Some(":64999")).unwrap_err();
        assert!(e.contains("X64999"), "{e}");
    }

    fn record(family: u16, addr: &[u8], num: &[u8], name: &[u8], data: &[u8]) -> Vec<u8> {
        let mut v = family.to_be_bytes().to_vec();
        for f in [addr, num, name, data] {
            v.extend_from_slice(&(f.len() as u16).to_be_bytes());
            v.extend_from_slice(f);
        }
        v
    }

    #[test]
    fn the_cookie_for_this_host_and_display_is_found() {
        let mut file = record(256, b"lab", b"1", b"MIT-MAGIC-COOKIE-1", b"one");
        file.extend(record(256, b"lab", b"0", b"XDM-AUTHORIZATION-1", b"xdm"));
        file.extend(record(256, b"lab", b"0", b"MIT-MAGIC-COOKIE-1", b"zero"));
        assert_eq!(
            cookie_from_xauthority(&file, true, "lab", 0).unwrap(),
            b"zero"
        );
        assert_eq!(
            cookie_from_xauthority(&file, true, "lab", 1).unwrap(),
            b"one"
        );
        assert_eq!(cookie_from_xauthority(&file, true, "lab", 2), None);
        // Renamed machine: the local cookie for display 0 still serves.
        assert_eq!(
            cookie_from_xauthority(&file, true, "new", 0).unwrap(),
            b"zero"
        );
        // A truncated file yields nothing rather than a panic.
        assert_eq!(cookie_from_xauthority(&file[..5], true, "lab", 0), None);
    }

    #[test]
    fn a_refusal_carries_the_servers_reason() {
        let reason = b"Authorization required, but no authorization protocol specified\n";
        let mut body = reason.to_vec();
        body.resize(body.len().next_multiple_of(4), 0);
        let head = [
            0,
            reason.len() as u8,
            11,
            0,
            0,
            0,
            (body.len() / 4) as u8,
            0,
        ];
        match parse_setup_reply(head, &body, 0).unwrap() {
            Probe::Refused(r) => assert!(r.starts_with("Authorization required"), "{r}"),
            p => panic!("{p:?}"),
        }
    }
}
