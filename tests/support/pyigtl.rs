//! pyigtl's `OpenIGTLinkServer` as a test peer (tests/peers/igtl_server.py)
//! in the virtual environment `target/pyigtl-venv`, created on first use
//! (`python3 -m venv`, `pip install "pyigtl>=0.3.4,<0.4" numpy`) and shared
//! by every test that talks to pyigtl. If it cannot be made, the test fails
//! saying why: it never skips.

#![allow(dead_code)]

use std::io::{BufRead, BufReader, Lines};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::Mutex;

static VENV: Mutex<Option<PathBuf>> = Mutex::new(None);

/// The venv's python with pyigtl and numpy.
pub fn python() -> PathBuf {
    let mut cached = VENV.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(p) = cached.as_ref() {
        return p.clone();
    }
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/pyigtl-venv");
    let py = dir.join("bin/python");
    let ready = |py: &Path| {
        Command::new(py)
            .args(["-c", "import pyigtl, numpy"])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !ready(&py) {
        let hint = "the pyigtl tests need python3 with the venv module (Debian: apt-get install \
                    python3-venv) and access to PyPI for pyigtl and numpy";
        let run = |cmd: &mut Command, what: &str| {
            let out = cmd
                .output()
                .unwrap_or_else(|e| panic!("{what}: cannot run it: {e}; {hint}"));
            assert!(
                out.status.success(),
                "{what} failed ({}):\n{}\n{}\n{hint}",
                out.status,
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
        };
        let _ = std::fs::remove_dir_all(&dir);
        run(
            Command::new("python3").args(["-m", "venv"]).arg(&dir),
            "python3 -m venv target/pyigtl-venv",
        );
        run(
            Command::new(dir.join("bin/pip")).args([
                "install",
                "--quiet",
                "--disable-pip-version-check",
                "pyigtl>=0.3.4,<0.4",
                "numpy",
            ]),
            "pip install pyigtl numpy (into target/pyigtl-venv)",
        );
        assert!(
            ready(&py),
            "target/pyigtl-venv: pyigtl still not importable; {hint}"
        );
    }
    *cached = Some(py.clone());
    py
}

/// A running peer; killed if the test ends early.
pub struct Peer {
    child: Child,
    lines: Lines<BufReader<ChildStdout>>,
    pub port: u16,
}

impl Peer {
    pub fn start(frames: &Path, width: usize, height: usize, extra: &[&str]) -> Peer {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/igtl_server.py");
        let mut child = Command::new(python())
            .arg(script)
            .arg("--frames")
            .arg(frames)
            .args([
                "--width",
                &width.to_string(),
                "--height",
                &height.to_string(),
            ])
            .args(extra)
            .stdout(Stdio::piped())
            .spawn()
            .expect("start tests/peers/igtl_server.py");
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let first = lines
            .next()
            .and_then(|l| l.ok())
            .unwrap_or_else(|| panic!("peer exited before listening: {:?}", child.wait()));
        let port = first
            .strip_prefix("PORT ")
            .and_then(|p| p.parse().ok())
            .unwrap_or_else(|| panic!("peer said {first:?}, expected PORT <n>"));
        Peer { child, lines, port }
    }

    /// A live peer fed frames by the test (`--frames -`): write each as
    /// [`live_frame`] makes it to the returned stdin; closing it ends the
    /// peer.
    pub fn start_live(extra: &[&str]) -> (Peer, ChildStdin) {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/igtl_server.py");
        let mut child = Command::new(python())
            .arg(script)
            .args(["--frames", "-", "--width", "1", "--height", "1"])
            .args(extra)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("start tests/peers/igtl_server.py");
        let stdin = child.stdin.take().unwrap();
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let first = lines
            .next()
            .and_then(|l| l.ok())
            .unwrap_or_else(|| panic!("peer exited before listening: {:?}", child.wait()));
        let port = first
            .strip_prefix("PORT ")
            .and_then(|p| p.parse().ok())
            .unwrap_or_else(|| panic!("peer said {first:?}, expected PORT <n>"));
        (Peer { child, lines, port }, stdin)
    }

    /// Waits for the peer to exit cleanly and returns the lines it printed
    /// after `PORT`.
    pub fn finish(mut self) -> Vec<String> {
        let lines: Vec<String> = self.lines.by_ref().map_while(Result::ok).collect();
        let status = self.child.wait().unwrap();
        assert!(status.success(), "peer failed: {status}; said {lines:?}");
        lines
    }
}

/// One frame for a live peer's stdin: `WIDTH HEIGHT` and the pixels.
pub fn live_frame(width: usize, height: usize, pixels: &[u8]) -> Vec<u8> {
    assert_eq!(pixels.len(), width * height);
    let mut out = format!("{width} {height}\n").into_bytes();
    out.extend_from_slice(pixels);
    out
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
