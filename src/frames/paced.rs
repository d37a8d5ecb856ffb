//! Pacing: a recorded or synthetic source played like a live one, its
//! frames handed out no faster than their own frame times. What `smg run`
//! does with `synthetic:` and `video:` sources so that a dry run goes at the
//! scanner's pace; live sources (`SourceUri::is_live`) pace themselves.

use std::time::{Duration, Instant};

use super::{FrameSource, SourceEvent};

/// A source whose frames are handed out no faster than their own frame
/// times (from the first frame's): a recorded or synthetic source played
/// like a live one.
pub struct Paced {
    inner: Box<dyn FrameSource>,
    start: Option<(Instant, f64)>,
}

impl Paced {
    pub fn new(inner: Box<dyn FrameSource>) -> Paced {
        Paced { inner, start: None }
    }
}

impl FrameSource for Paced {
    fn next_event(&mut self) -> SourceEvent {
        let ev = self.inner.next_event();
        if let SourceEvent::Frame(f) = &ev {
            let (wall, t_first) = *self.start.get_or_insert((Instant::now(), f.t_s));
            let due = wall + Duration::from_secs_f64((f.t_s - t_first).max(0.0));
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        ev
    }
    fn describe(&self) -> String {
        self.inner.describe()
    }
    fn fps(&self) -> Option<f64> {
        self.inner.fps()
    }
    fn spacing_mm(&self) -> Option<(f64, f64)> {
        self.inner.spacing_mm()
    }
}
