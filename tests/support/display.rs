//! Shared by the display tests: a private Xvfb server started by the test
//! itself (on a display number it picks with `-displayfd`), screenshots read
//! straight from Xvfb's framebuffer file (`-fbdir`, XWD format, so no
//! screenshot tool is needed), and `smg display` started on it.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

pub const SMG: &str = env!("CARGO_BIN_EXE_smg");

pub struct Xvfb {
    child: Child,
    pub display: String,
    dir: PathBuf,
    pub width: u32,
    pub height: u32,
}

static NEXT_DIR: AtomicU32 = AtomicU32::new(0);

impl Xvfb {
    /// Starts Xvfb at `width x height x 24`, or returns `None` (after a loud
    /// SKIPPED line) when the Xvfb binary is not installed.
    pub fn start(test: &str, width: u32, height: u32) -> Option<Xvfb> {
        let dir = std::env::temp_dir().join(format!(
            "smg-xvfb-{}-{}",
            std::process::id(),
            NEXT_DIR.fetch_add(1, Ordering::SeqCst)
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let spawned = Command::new("Xvfb")
            .args(["-displayfd", "1", "-nolisten", "tcp", "-screen", "0"])
            .arg(format!("{width}x{height}x24"))
            .arg("-fbdir")
            .arg(&dir)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn();
        let mut child = match spawned {
            Ok(c) => c,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                crate::support::skip(
                    test,
                    "the Xvfb binary is not installed (apt-get install xvfb)",
                );
                let _ = std::fs::remove_dir_all(&dir);
                return None;
            }
            Err(e) => panic!("starting Xvfb: {e}"),
        };
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let n: u32 = line
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("Xvfb printed {line:?} instead of its display number"));
        Some(Xvfb {
            child,
            display: format!(":{n}"),
            dir,
            width,
            height,
        })
    }

    /// The whole screen as it is now.
    pub fn screenshot(&self) -> Shot {
        let mut bytes = Vec::new();
        std::fs::File::open(self.dir.join("Xvfb_screen0"))
            .unwrap()
            .read_to_end(&mut bytes)
            .unwrap();
        Shot::from_xwd(&bytes)
    }

    /// Waits until `check` passes on a screenshot; panics with the last
    /// failure (and saves the screenshot as a PPM) after `timeout`.
    pub fn wait_for(
        &self,
        what: &str,
        timeout: Duration,
        check: impl Fn(&Shot) -> Result<(), String>,
    ) {
        let end = Instant::now() + timeout;
        loop {
            let shot = self.screenshot();
            match check(&shot) {
                Ok(()) => return,
                Err(e) if Instant::now() >= end => {
                    let path = std::env::temp_dir()
                        .join(format!("smg-display-fail-{}.ppm", what.replace(' ', "_")));
                    shot.save_ppm(&path);
                    panic!("{what}: {e} (screenshot saved as {})", path.display());
                }
                Err(_) => std::thread::sleep(Duration::from_millis(20)),
            }
        }
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// A screenshot, pixels as [b, g, r].
pub struct Shot {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[u8; 3]>,
}

impl Shot {
    /// Parses an XWD (X Window Dump) image of 24/32 bits per pixel, as
    /// Xvfb's framebuffer file is. The header's byte order is found from
    /// its version field (7).
    pub fn from_xwd(b: &[u8]) -> Shot {
        let be = u32::from_be_bytes(b[4..8].try_into().unwrap()) == 7;
        let f = |i: usize| -> u32 {
            let w: [u8; 4] = b[i * 4..i * 4 + 4].try_into().unwrap();
            if be {
                u32::from_be_bytes(w)
            } else {
                u32::from_le_bytes(w)
            }
        };
        assert_eq!(f(1), 7, "not an XWD file (version {})", f(1));
        let header = f(0) as usize;
        let (width, height) = (f(4), f(5));
        let pixel_lsb_first = f(7) == 0;
        let bpp = f(11);
        let stride = f(12) as usize;
        let ncolors = f(19) as usize;
        let (rm, gm, bm) = (f(14), f(15), f(16));
        assert_eq!(bpp, 32, "expected 32 bits per pixel, got {bpp}");
        let data = &b[header + 12 * ncolors..];
        let shift = |m: u32| m.trailing_zeros();
        let mut pixels = Vec::with_capacity((width * height) as usize);
        for y in 0..height as usize {
            for x in 0..width as usize {
                let o = y * stride + x * 4;
                let w: [u8; 4] = data[o..o + 4].try_into().unwrap();
                let v = if pixel_lsb_first {
                    u32::from_le_bytes(w)
                } else {
                    u32::from_be_bytes(w)
                };
                pixels.push([
                    ((v & bm) >> shift(bm)) as u8,
                    ((v & gm) >> shift(gm)) as u8,
                    ((v & rm) >> shift(rm)) as u8,
                ]);
            }
        }
        Shot {
            width,
            height,
            pixels,
        }
    }

    pub fn at(&self, x: f64, y: f64) -> [u8; 3] {
        let (x, y) = (x.round() as u32, y.round() as u32);
        self.pixels[(y * self.width + x) as usize]
    }

    /// Checks that the pixel at (x, y) is `want` (b, g, r) within `tol`
    /// per channel.
    pub fn expect(&self, what: &str, x: f64, y: f64, want: [u8; 3]) -> Result<(), String> {
        let got = self.at(x, y);
        let close = got
            .iter()
            .zip(want)
            .all(|(g, w)| (*g as i32 - w as i32).abs() <= 12);
        if close {
            Ok(())
        } else {
            Err(format!(
                "{what} at ({x:.0}, {y:.0}): got bgr {got:?}, want {want:?}"
            ))
        }
    }

    pub fn save_ppm(&self, path: &std::path::Path) {
        let mut out = format!("P6\n{} {}\n255\n", self.width, self.height).into_bytes();
        for p in &self.pixels {
            out.extend_from_slice(&[p[2], p[1], p[0]]);
        }
        let _ = std::fs::write(path, out);
    }
}

/// A `smg display` process on an X display, with the address it listens on.
pub struct DisplayProc {
    pub child: Child,
    pub addr: String,
    stderr: Option<std::thread::JoinHandle<String>>,
}

impl DisplayProc {
    pub fn start(x_display: &str, listen: &str) -> DisplayProc {
        let mut child = Command::new(SMG)
            .args(["display", "--listen", listen])
            .env("DISPLAY", x_display)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("starting smg display");
        let mut err = child.stderr.take().unwrap();
        let stderr = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = err.read_to_string(&mut s);
            s
        });
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let addr = line
            .split("listening on ")
            .nth(1)
            .and_then(|r| r.split_whitespace().next())
            .unwrap_or_else(|| {
                let _ = child.kill();
                panic!("smg display printed {line:?}, not its address")
            })
            .to_string();
        DisplayProc {
            child,
            addr,
            stderr: Some(stderr),
        }
    }

    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for DisplayProc {
    fn drop(&mut self) {
        self.kill();
        if let Some(t) = self.stderr.take() {
            let _ = t.join();
        }
    }
}

/// Kills a process by pid with SIGKILL (the display crashing).
pub fn kill_pid(pid: u32) {
    let st = Command::new("kill")
        .args(["-9", &pid.to_string()])
        .status()
        .unwrap();
    assert!(st.success(), "kill -9 {pid} failed");
}
