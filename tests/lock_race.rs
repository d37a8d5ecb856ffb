//! The session lock under a race (issue #21 items 1-2): many processes
//! take one stale lock at the same moment; exactly one wins, every time,
//! and every loser is told the session is open elsewhere (never that the
//! lock is not smg's and should be deleted). The takers are real processes:
//! this test binary run again with `SMG_LOCK_TAKER` set.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use smg::session::lock::{LockError, SessionLock, LOCK_FILE};

const TAKERS: usize = 12;
const ROUNDS: usize = 8;

/// One taker (run as a child): waits for the go file, takes the lock,
/// prints the outcome and holds a won lock a while so that every other
/// taker races a live owner.
#[test]
fn lock_taker_child() {
    let Ok(dir) = std::env::var("SMG_LOCK_TAKER") else {
        return;
    };
    let dir = PathBuf::from(dir);
    let go = dir.with_extension("go");
    let deadline = Instant::now() + Duration::from_secs(20);
    while !go.exists() && Instant::now() < deadline {
        std::hint::spin_loop();
    }
    match SessionLock::acquire(&dir) {
        Ok(l) => {
            println!("RESULT WON taken_over={}", l.taken_over().is_some());
            std::thread::sleep(Duration::from_millis(700));
        }
        Err(e @ LockError::Held { .. }) => println!("RESULT HELD {e}"),
        Err(e) => println!("RESULT OTHER {e}"),
    }
}

fn dead_pid() -> u32 {
    let mut c = Command::new("true").spawn().unwrap();
    let pid = c.id();
    c.wait().unwrap();
    pid
}

fn stale_lock(dir: &Path) {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap();
    std::fs::write(
        dir.join(LOCK_FILE),
        format!(
            "host={host}\npid={}\nstart_ticks=12345\nsince=2026-01-01T00:00:00.000Z\n",
            dead_pid()
        ),
    )
    .unwrap();
}

#[test]
fn many_takers_of_a_stale_lock_exactly_one_wins() {
    let exe = std::env::current_exe().unwrap();
    let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("lock_race");
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    for round in 0..ROUNDS {
        let dir = root.join(format!("ses-{round:02}"));
        std::fs::create_dir_all(&dir).unwrap();
        stale_lock(&dir);
        let children: Vec<_> = (0..TAKERS)
            .map(|_| {
                Command::new(&exe)
                    .args([
                        "--exact",
                        "lock_taker_child",
                        "--nocapture",
                        "--test-threads=1",
                    ])
                    .env("SMG_LOCK_TAKER", &dir)
                    .stdout(Stdio::piped())
                    .stderr(Stdio::null())
                    .spawn()
                    .unwrap()
            })
            .collect();
        // Every taker is up and spinning before they are let go together.
        std::thread::sleep(Duration::from_millis(300));
        std::fs::write(dir.with_extension("go"), "").unwrap();
        let results: Vec<String> = children
            .into_iter()
            .map(|c| {
                let out = c.wait_with_output().unwrap();
                String::from_utf8_lossy(&out.stdout)
                    .lines()
                    .find_map(|l| l.split_once("RESULT ").map(|(_, r)| r.to_string()))
                    .unwrap_or_else(|| "no result".into())
            })
            .collect();
        let won = results.iter().filter(|r| r.starts_with("WON")).count();
        assert_eq!(won, 1, "round {round}: {won} winners: {results:#?}");
        assert!(
            results.iter().any(|r| r == "WON taken_over=true"),
            "round {round}: the winner did not take over the stale lock: {results:#?}"
        );
        for r in &results {
            assert!(
                r.starts_with("WON") || r.starts_with("HELD"),
                "round {round}: a loser was not told the session is open: {r}"
            );
            assert!(!r.contains("delete"), "round {round}: {r}");
        }
        // The winner removed its lock on the way out.
        assert!(!dir.join(LOCK_FILE).exists(), "round {round}: lock left");
    }
}
