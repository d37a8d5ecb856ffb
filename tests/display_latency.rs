//! Frame-to-screen latency of the real display under Xvfb: 30 states/s for
//! 10 s, as a trial would send them, measured by the client from each
//! state's capture time to the display's ack. Prints the figures (run with
//! `--nocapture` to see them) and holds them to loose bounds: the goal
//! (median under 5 ms, p99 under a frame) is reported, not asserted, so a
//! loaded CI machine does not fail the build.

mod support;

use std::time::{Duration, Instant};

use smg::display::{DisplayClient, DisplayState};
use support::display::{DisplayProc, Xvfb};

#[test]
fn frame_to_screen_latency_at_30_states_per_second() {
    let Some(x) = Xvfb::start("frame_to_screen_latency_at_30_states_per_second", 1280, 720) else {
        return;
    };
    let display = DisplayProc::start(&x.display, "127.0.0.1:0");
    let client = DisplayClient::connect(display.addr.clone());
    client.wait_connected(Duration::from_secs(10)).unwrap();
    // Warm up, then start the trial's tally.
    client.show(DisplayState::Blank);
    std::thread::sleep(Duration::from_millis(300));
    let _ = client.take_latency();

    let period = Duration::from_secs_f64(1.0 / 30.0);
    let start = Instant::now();
    let frames = 300u32;
    for i in 0..frames {
        let due = start + period * i;
        if let Some(d) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        let t = i as f64 / 30.0;
        client.send(
            DisplayState::Task1d {
                target_y: Some(0.5 + 0.4 * (t * 0.7).sin()),
                cursor_y: Some(0.5 + 0.4 * (t * 0.7 - 0.3).sin()),
            },
            Instant::now(),
        );
    }
    std::thread::sleep(Duration::from_millis(300));
    let stats = client.take_latency();
    let n = client.counters();
    eprintln!(
        "display latency at 30 states/s for {:.1} s under Xvfb 1280x720: {stats} \
         (mean {:.2} ms; sent {}, superseded in client {}, superseded in display {}, acked {})",
        start.elapsed().as_secs_f64(),
        stats.mean_ms.unwrap_or(f64::NAN),
        n.sent,
        n.superseded,
        n.display_superseded,
        n.acked
    );
    assert!(
        stats.count as u32 >= frames * 9 / 10,
        "only {} of {frames} states were drawn",
        stats.count
    );
    let median = stats.median_ms.unwrap();
    let p99 = stats.p99_ms.unwrap();
    assert!(median < 33.0, "median {median:.2} ms is over one frame");
    assert!(p99 < 100.0, "p99 {p99:.2} ms is over three frames");
}
