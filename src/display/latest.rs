//! A one-place mailbox where the newest value wins: `put` replaces what is
//! there (and says so), `take` waits for a value or a timeout. Both sides of
//! the display link use it so that neither the runner nor the drawing loop
//! ever works through a backlog.

use std::sync::{Condvar, Mutex};
use std::time::Duration;

#[derive(Debug)]
pub struct Latest<T> {
    slot: Mutex<Option<T>>,
    ready: Condvar,
}

impl<T> Default for Latest<T> {
    fn default() -> Self {
        Latest {
            slot: Mutex::new(None),
            ready: Condvar::new(),
        }
    }
}

impl<T> Latest<T> {
    /// Puts `v`, returning the older value it replaced, if any. Never waits
    /// for the taker.
    pub fn put(&self, v: T) -> Option<T> {
        let old = self
            .slot
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .replace(v);
        self.ready.notify_all();
        old
    }

    /// Takes the value now, if there is one.
    pub fn try_take(&self) -> Option<T> {
        self.slot.lock().unwrap_or_else(|e| e.into_inner()).take()
    }

    /// Takes the value, waiting up to `timeout` for one.
    pub fn take_timeout(&self, timeout: Duration) -> Option<T> {
        let g = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        let (mut g, _) = self
            .ready
            .wait_timeout_while(g, timeout, |v| v.is_none())
            .unwrap_or_else(|e| e.into_inner());
        g.take()
    }

    /// True while no value waits to be taken.
    pub fn is_empty(&self) -> bool {
        self.slot
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .is_none()
    }

    /// Wakes a waiting taker without a value (used at shutdown).
    pub fn wake(&self) {
        self.ready.notify_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use std::time::Instant;

    #[test]
    fn newest_wins_and_the_replaced_value_is_returned() {
        let l = Latest::default();
        assert_eq!(l.put(1), None);
        assert_eq!(l.put(2), Some(1));
        assert_eq!(l.try_take(), Some(2));
        assert_eq!(l.try_take(), None);
    }

    #[test]
    fn take_waits_for_a_put_from_another_thread() {
        let l = Arc::new(Latest::default());
        let l2 = l.clone();
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(30));
            l2.put("x");
        });
        let start = Instant::now();
        assert_eq!(l.take_timeout(Duration::from_secs(5)), Some("x"));
        assert!(start.elapsed() < Duration::from_secs(4));
        t.join().unwrap();
        assert_eq!(l.take_timeout(Duration::from_millis(10)), None);
    }
}
