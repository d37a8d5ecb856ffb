//! The session folder's lock file (`.lock`): one process at a time appends
//! to a session. Two processes writing one folder (a second `smg run
//! --resume` on a session still open in another terminal, say) would
//! interleave rows and both claim the same run numbers.
//!
//! Exclusion is the kernel's: the taker holds an exclusive `flock` on the
//! session folder itself for as long as the [`SessionLock`] lives, so of
//! any number of processes racing for one folder exactly one gets it, and
//! the lock goes with its process however that ends (crash, SIGKILL). The
//! `.lock` file says who holds it: the owner's host, process id and process
//! start time (from `/proc`, so that a recycled pid is not mistaken for the
//! owner). It is written complete beside the folder's other files and
//! renamed into place, so a reader sees a whole file or none, never a half
//! written one. A `.lock` left by a process that is gone (a crash, a power
//! cut) is stale and is taken over, and the taker is told so that it can
//! log it; a folder locked by a live process, or a `.lock` from another
//! host (which cannot be checked from here), is refused with an error that
//! names the owner and says how to clear it. The lock file is removed when
//! the [`SessionLock`] is dropped. A lock held by this same process is
//! taken over too: that is a process reopening its own session after an
//! error (or a test simulating a crash), not a second writer.
//!
//! It is not a lock between hosts sharing a network file system beyond
//! what that file system's `flock` gives; a `.lock` naming another host is
//! refused for that reason.

use std::fs::{self, File, OpenOptions, TryLockError};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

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

    /// `self` was written by the process `me` describes.
    fn is_this_process(&self, me: &LockOwner) -> bool {
        self.host == me.host && self.pid == me.pid && self.start_ticks == me.start_ticks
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
    #[error(
        "{}: this session is being opened by another process right now (its lock is held, its owner not yet written); try again in a moment",
        path.display()
    )]
    Starting { path: PathBuf },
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
    /// The session folder, `flock`ed while this lives (`None`: this
    /// process's own earlier lock was taken over and holds it).
    _folder: Option<File>,
}

impl SessionLock {
    /// Locks the session folder `dir`.
    pub fn acquire(dir: &Path) -> Result<SessionLock, LockError> {
        let path = dir.join(LOCK_FILE);
        let owner = LockOwner::this();
        let io = |op: &'static str, p: &Path| {
            let p = p.to_path_buf();
            move |source| LockError::Io {
                op,
                path: p,
                source,
            }
        };
        let folder = File::open(dir).map_err(io("open the session folder for", &path))?;
        let held = match folder.try_lock() {
            Ok(()) => false,
            Err(TryLockError::WouldBlock) => true,
            Err(TryLockError::Error(e)) => return Err(io("take", &path)(e)),
        };
        if held {
            // Another process holds the folder. Its `.lock` may not be in
            // place yet (it took the folder a moment ago): wait for it a
            // little, so the refusal names the owner.
            let deadline = Instant::now() + Duration::from_secs(2);
            loop {
                let old = read_owner(&path)?;
                match old {
                    Some(Ok(old)) if old.is_this_process(&owner) => {
                        // This very process holds it (a reopening after an
                        // error): taken over; the earlier lock keeps the
                        // folder's flock.
                        return SessionLock::write(path, owner, Some(old), None);
                    }
                    Some(Ok(old)) if old.alive() || Instant::now() >= deadline => {
                        return Err(if old.host != owner.host {
                            LockError::OtherHost { path, owner: old }
                        } else {
                            LockError::Held { path, owner: old }
                        });
                    }
                    _ if Instant::now() >= deadline => {
                        return Err(LockError::Starting { path });
                    }
                    _ => std::thread::sleep(Duration::from_millis(20)),
                }
            }
        }
        // The folder is ours: any `.lock` in it is left by a process that
        // no longer holds it (or by a host whose processes cannot be seen).
        let taken_over = match read_owner(&path)? {
            None => None,
            Some(Err(message)) => return Err(LockError::Unreadable { path, message }),
            Some(Ok(old)) => {
                if old.host != owner.host {
                    return Err(LockError::OtherHost { path, owner: old });
                }
                let ours = old.is_this_process(&owner);
                if old.alive() && !ours {
                    // A live process that wrote a lock without holding the
                    // folder (an older smg): its word is kept.
                    return Err(LockError::Held { path, owner: old });
                }
                Some(old)
            }
        };
        SessionLock::write(path, owner, taken_over, Some(folder))
    }

    /// Puts `owner`'s `.lock` in place, whole: written beside it, synced,
    /// renamed over it.
    fn write(
        path: PathBuf,
        owner: LockOwner,
        taken_over: Option<LockOwner>,
        folder: Option<File>,
    ) -> Result<SessionLock, LockError> {
        let io = |op: &'static str, p: &Path| {
            let p = p.to_path_buf();
            move |source| LockError::Io {
                op,
                path: p,
                source,
            }
        };
        let tmp = path.with_file_name(format!("{LOCK_FILE}.{}.tmp", owner.pid));
        let mut f = OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .open(&tmp)
            .map_err(io("create", &tmp))?;
        let written = f
            .write_all(owner.to_text().as_bytes())
            .and_then(|()| f.sync_all());
        drop(f);
        if let Err(e) = written.and_then(|()| fs::rename(&tmp, &path)) {
            let _ = fs::remove_file(&tmp);
            return Err(io("write", &path)(e));
        }
        if let Some(dir) = path.parent() {
            let _ = File::open(dir).and_then(|d| d.sync_all());
        }
        Ok(SessionLock {
            path,
            owner,
            taken_over,
            _folder: folder,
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

/// The `.lock` in place: `None` when there is none, `Some(Err(text))` when
/// it is not one smg wrote.
fn read_owner(path: &Path) -> Result<Option<Result<LockOwner, String>>, LockError> {
    match fs::read_to_string(path) {
        Ok(text) => Ok(Some(LockOwner::parse(&text).ok_or_else(|| {
            format!("{:?}", text.chars().take(80).collect::<String>())
        }))),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(LockError::Io {
            op: "read",
            path: path.to_path_buf(),
            source: e,
        }),
    }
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
