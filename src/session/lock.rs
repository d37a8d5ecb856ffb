//! The session folder's lock file (`.lock`): one process at a time appends
//! to a session. Two processes writing one folder (a second `smg run
//! --resume` on a session still open in another terminal, say) would
//! interleave rows and both claim the same run numbers.
//!
//! The lock is created with `create_new` and holds the owner's host, process
//! id and process start time (from `/proc`, so that a recycled pid is not
//! mistaken for the owner). A lock whose owner is gone (a crash, SIGKILL, a
//! power cut) is stale and is taken over, and the taker is told so that it
//! can log it; a lock held by a live process, or by another host (which
//! cannot be checked from here), is refused with an error that names the
//! owner and says how to clear it. The lock file is removed when the
//! [`SessionLock`] is dropped. A lock held by this same process is taken
//! over too: that is a process reopening its own session after an error
//! (or a test simulating a crash), not a second writer.

use std::fs::{self, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use chrono::{SecondsFormat, Utc};

/// File name of the lock inside a session folder.
pub const LOCK_FILE: &str = ".lock";

/// Who holds a lock, as written in the file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LockOwner {
    pub host: String,
    pub pid: u32,
    /// The process's start time in clock ticks since boot (`/proc/PID/stat`
    /// field 22); 0 where unknown.
    pub start_ticks: u64,
    /// When the lock was taken (RFC 3339).
    pub since: String,
}

impl LockOwner {
    fn this() -> LockOwner {
        let pid = std::process::id();
        LockOwner {
            host: hostname(),
            pid,
            start_ticks: start_ticks(pid).unwrap_or(0),
            since: Utc::now().to_rfc3339_opts(SecondsFormat::Millis, true),
        }
    }

    fn to_text(&self) -> String {
        format!(
            "host={}\npid={}\nstart_ticks={}\nsince={}\n",
            self.host, self.pid, self.start_ticks, self.since
        )
    }

    fn parse(text: &str) -> Option<LockOwner> {
        let mut host = None;
        let mut pid = None;
        let mut start = None;
        let mut since = None;
        for line in text.lines() {
            match line.split_once('=') {
                Some(("host", v)) => host = Some(v.to_string()),
                Some(("pid", v)) => pid = v.parse().ok(),
                Some(("start_ticks", v)) => start = v.parse().ok(),
                Some(("since", v)) => since = Some(v.to_string()),
                _ => {}
            }
        }
        Some(LockOwner {
            host: host?,
            pid: pid?,
            start_ticks: start?,
            since: since.unwrap_or_default(),
        })
    }

    /// The owner process is still running (on this host).
    fn alive(&self) -> bool {
        match start_ticks(self.pid) {
            None => false,
            Some(t) => self.start_ticks == 0 || t == self.start_ticks,
        }
    }
}

/// Why a session could not be locked.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    #[error(
        "{}: this session is open in another process (pid {}, host {}, since {}); close that one first",
        path.display(), owner.pid, owner.host, owner.since
    )]
    Held { path: PathBuf, owner: LockOwner },
    #[error(
        "{}: this session was opened on host {} (pid {}, since {}), which cannot be checked from here; if no process there has it open, delete the lock file and try again",
        path.display(), owner.host, owner.pid, owner.since
    )]
    OtherHost { path: PathBuf, owner: LockOwner },
    #[error(
        "{}: the lock file is not one smg wrote ({message}); if no process has this session open, delete it and try again",
        path.display()
    )]
    Unreadable { path: PathBuf, message: String },
    #[error("cannot {op} the lock file {}: {source}", path.display())]
    Io {
        op: &'static str,
        path: PathBuf,
        source: io::Error,
    },
}

/// A held lock on a session folder; released (the file removed) on drop.
#[derive(Debug)]
pub struct SessionLock {
    path: PathBuf,
    owner: LockOwner,
    /// The previous owner, when a stale lock (its process gone) or this
    /// process's own was taken over.
    taken_over: Option<LockOwner>,
}

impl SessionLock {
    /// Locks the session folder `dir`.
    pub fn acquire(dir: &Path) -> Result<SessionLock, LockError> {
        let path = dir.join(LOCK_FILE);
        let owner = LockOwner::this();
        let mut taken_over = None;
        // Two rounds at most: once to find a stale lock, once to take it.
        for _ in 0..3 {
            match OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(mut f) => {
                    let io = |op| {
                        let p = path.clone();
                        move |source| LockError::Io {
                            op,
                            path: p,
                            source,
                        }
                    };
                    f.write_all(owner.to_text().as_bytes())
                        .map_err(io("write"))?;
                    f.sync_all().map_err(io("sync"))?;
                    return Ok(SessionLock {
                        path,
                        owner,
                        taken_over,
                    });
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {
                    let text = match fs::read_to_string(&path) {
                        Ok(t) => t,
                        // Released between our two calls: try again.
                        Err(e) if e.kind() == io::ErrorKind::NotFound => continue,
                        Err(e) => {
                            return Err(LockError::Io {
                                op: "read",
                                path,
                                source: e,
                            })
                        }
                    };
                    let Some(old) = LockOwner::parse(&text) else {
                        return Err(LockError::Unreadable {
                            path,
                            message: format!("{:?}", text.chars().take(80).collect::<String>()),
                        });
                    };
                    if old.host != owner.host {
                        return Err(LockError::OtherHost { path, owner: old });
                    }
                    let ours = old.pid == owner.pid && old.start_ticks == owner.start_ticks;
                    if old.alive() && !ours {
                        return Err(LockError::Held { path, owner: old });
                    }
                    match fs::remove_file(&path) {
                        Ok(()) => {}
                        Err(e) if e.kind() == io::ErrorKind::NotFound => {}
                        Err(e) => {
                            return Err(LockError::Io {
                                op: "remove the stale",
                                path,
                                source: e,
                            })
                        }
                    }
                    taken_over = Some(old);
                }
                Err(e) => {
                    return Err(LockError::Io {
                        op: "create",
                        path,
                        source: e,
                    })
                }
            }
        }
        Err(LockError::Io {
            op: "create",
            path,
            source: io::Error::other("another process keeps taking the lock"),
        })
    }

    /// The owner this lock replaced, if it took over a stale one.
    pub fn taken_over(&self) -> Option<&LockOwner> {
        self.taken_over.as_ref()
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for SessionLock {
    fn drop(&mut self) {
        // Only our own lock: never remove one another process took over.
        if let Ok(text) = fs::read_to_string(&self.path) {
            if LockOwner::parse(&text).as_ref() == Some(&self.owner) {
                let _ = fs::remove_file(&self.path);
            }
        }
    }
}

/// What a lock file found in a session folder says, for a reader that
/// never takes the lock ([`crate::session::folder`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LockState {
    /// Its owner runs on this host: the session is in progress.
    Live(LockOwner),
    /// Its owner is gone (a crash, SIGKILL, a power cut).
    Stale(LockOwner),
    /// Taken on another host, which cannot be checked from here.
    OtherHost(LockOwner),
    /// Not a lock smg wrote.
    Unreadable(String),
}

/// The state of the lock in the session folder `dir`, `None` when there is
/// no lock file. Reads only.
pub fn lock_state(dir: &Path) -> Option<LockState> {
    let path = dir.join(LOCK_FILE);
    fs::symlink_metadata(&path).ok()?;
    let text = match fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) => return Some(LockState::Unreadable(e.to_string())),
    };
    Some(match LockOwner::parse(&text) {
        None => LockState::Unreadable(format!("{:?}", text.chars().take(80).collect::<String>())),
        Some(o) if o.host != hostname() => LockState::OtherHost(o),
        Some(o) if o.alive() => LockState::Live(o),
        Some(o) => LockState::Stale(o),
    })
}

fn hostname() -> String {
    fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown".into())
}

/// Field 22 of `/proc/PID/stat` (start time); `None` if no such process.
fn start_ticks(pid: u32) -> Option<u64> {
    let stat = fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces.
    let rest = &stat[stat.rfind(')')? + 1..];
    // Fields after ")": 3 (state) is the first; 22 is the 20th.
    rest.split_whitespace().nth(19)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("smg-lock-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn lock_is_written_and_removed_on_drop() {
        let d = tmp("drop");
        let l = SessionLock::acquire(&d).unwrap();
        let text = fs::read_to_string(d.join(LOCK_FILE)).unwrap();
        assert!(
            text.contains(&format!("pid={}", std::process::id())),
            "{text}"
        );
        assert!(l.taken_over().is_none());
        drop(l);
        assert!(!d.join(LOCK_FILE).exists());
    }

    #[test]
    fn a_live_other_process_holds_the_lock() {
        let d = tmp("live");
        // A real other process: a child that sleeps.
        let mut child = std::process::Command::new("sleep")
            .arg("30")
            .spawn()
            .unwrap();
        let other = LockOwner {
            host: hostname(),
            pid: child.id(),
            start_ticks: start_ticks(child.id()).unwrap(),
            since: "2026-01-01T00:00:00.000Z".into(),
        };
        fs::write(d.join(LOCK_FILE), other.to_text()).unwrap();
        let err = SessionLock::acquire(&d).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, LockError::Held { .. }), "{msg}");
        assert!(msg.contains(&format!("pid {}", child.id())), "{msg}");
        // The lock file is left as it was.
        assert_eq!(
            fs::read_to_string(d.join(LOCK_FILE)).unwrap(),
            other.to_text()
        );
        child.kill().unwrap();
        child.wait().unwrap();
        // Now its owner is gone: stale, taken over.
        let l = SessionLock::acquire(&d).unwrap();
        assert_eq!(l.taken_over(), Some(&other));
    }

    #[test]
    fn a_recycled_pid_is_not_the_owner() {
        let d = tmp("recycled");
        // Our own parent is alive, but with another start time it is not
        // the process that wrote the lock.
        let pid = std::os::unix::process::parent_id();
        let real = start_ticks(pid).unwrap();
        let other = LockOwner {
            host: hostname(),
            pid,
            start_ticks: real + 1,
            since: String::new(),
        };
        fs::write(d.join(LOCK_FILE), other.to_text()).unwrap();
        let l = SessionLock::acquire(&d).unwrap();
        assert_eq!(l.taken_over().map(|o| o.pid), Some(pid));
    }

    #[test]
    fn other_hosts_and_foreign_files_are_refused() {
        let d = tmp("host");
        let other = LockOwner {
            host: "scanner-pc".into(),
            pid: 1,
            start_ticks: 1,
            since: String::new(),
        };
        fs::write(d.join(LOCK_FILE), other.to_text()).unwrap();
        let e = SessionLock::acquire(&d).unwrap_err();
        assert!(matches!(e, LockError::OtherHost { .. }), "{e}");
        assert!(e.to_string().contains("scanner-pc"));
        fs::write(d.join(LOCK_FILE), "hello").unwrap();
        let e = SessionLock::acquire(&d).unwrap_err();
        assert!(matches!(e, LockError::Unreadable { .. }), "{e}");
    }
}
