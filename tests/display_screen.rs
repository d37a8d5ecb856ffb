//! The real `smg display` window under a private Xvfb: a screenshot of the
//! X screen shows what was sent, where docs/display.md says it goes. The
//! expected pixel positions and colours are computed here from the
//! documented formulas, not from the library's layout code.

mod support;

use std::time::{Duration, Instant};

use smg::display::{CalibrationPoint, DisplayClient, DisplayState, GrayImage, PointRole};
use support::display::{DisplayProc, Shot, Xvfb};

const W: f64 = 1280.0;
const H: f64 = 720.0;
// docs/display.md: u = min(W, H); margin = target radius = 0.06 u; ring
// thickness 0.015 u (outer edge at the radius); cursor radius 0.03 u.
const U: f64 = 720.0;
const M: f64 = 0.06 * U;
const RING_MID: f64 = 0.06 * U - 0.015 * U / 2.0;
// The 2-D workspace is inset by the target radius and 0.04 u more.
const M2: f64 = 0.1 * U;

const BLACK: [u8; 3] = [0, 0, 0];
const TRACK: [u8; 3] = [70, 70, 70];
const WHITE: [u8; 3] = [255, 255, 255];
const YELLOW: [u8; 3] = [0, 230, 255];
const PATH: [u8; 3] = [255, 170, 60];
const WAITING: [u8; 3] = [150, 150, 150];

fn task1d_px(y: f64) -> (f64, f64) {
    (W / 2.0, M + y * (H - 2.0 * M))
}

fn task2d_px(x: f64, y: f64) -> (f64, f64) {
    let side = U - 2.0 * M2;
    ((W - side) / 2.0 + x * side, (H - side) / 2.0 + y * side)
}

fn calib_px(x: f64, y: f64) -> (f64, f64) {
    // 512 x 512 image; band = round(0.12 H) = 86; scale = (H - band) / 512.
    let band = (0.12 * H).round();
    let s = (H - band) / 512.0;
    let side = (512.0 * s).round();
    let left = ((W - side) / 2.0).floor();
    let top = band;
    (left + (x + 0.5) * s - 0.5, top + (y + 0.5) * s - 0.5)
}

fn any_pixel_in_rows(shot: &Shot, y0: f64, y1: f64, want: [u8; 3]) -> Result<(), String> {
    for y in y0 as u32..y1 as u32 {
        for x in 0..shot.width {
            if shot.at(x as f64, y as f64) == want {
                return Ok(());
            }
        }
    }
    Err(format!(
        "no pixel of colour {want:?} in rows {y0:.0}..{y1:.0}"
    ))
}

fn waiting_screen(shot: &Shot) -> Result<(), String> {
    any_pixel_in_rows(shot, 0.45 * H - 0.06 * U, 0.45 * H + 0.06 * U, WAITING)
}

const T: Duration = Duration::from_secs(10);

#[test]
fn screenshots_show_what_was_sent_for_every_view() {
    let Some(x) = Xvfb::start("screenshots_show_what_was_sent_for_every_view", 1280, 720) else {
        return;
    };
    let started = Instant::now();
    let display = DisplayProc::start(&x.display, "127.0.0.1:0");
    // The window appears, with the waiting screen, before any runner.
    x.wait_for("waiting screen before a runner", T, waiting_screen);
    eprintln!("window up in {:?}", started.elapsed());

    let client = DisplayClient::connect(display.addr.clone());
    client
        .wait_connected(T)
        .unwrap_or_else(|s| panic!("client never connected: {s}"));

    // 1-D task: the ring of the target at 0.25, the cursor at 0.7.
    client.send(
        DisplayState::Task1d {
            target_y: Some(0.25),
            cursor_y: Some(0.7),
        },
        Instant::now(),
    );
    x.wait_for("1-D task", T, |s| {
        let (tx, ty) = task1d_px(0.25);
        s.expect("target ring right", tx + RING_MID, ty, WHITE)?;
        s.expect("target ring top", tx, ty - RING_MID, WHITE)?;
        s.expect("track inside the target", tx, ty, TRACK)?;
        let (cx, cy) = task1d_px(0.7);
        s.expect("cursor centre", cx, cy, YELLOW)?;
        s.expect("cursor right of centre", cx + 15.0, cy, YELLOW)?;
        s.expect("track between them", cx, task1d_px(0.45).1, TRACK)?;
        s.expect("background left", 100.0, 360.0, BLACK)?;
        s.expect("background right", 1180.0, 360.0, BLACK)?;
        // The track ends at the margins: nothing above the top one.
        s.expect("above the track", W / 2.0, M / 2.0, BLACK)
    });

    // 2-D task: target near top right, cursor near bottom left, a path.
    client.send(
        DisplayState::Task2d {
            target: Some([0.8, 0.2]),
            cursor: Some([0.25, 0.75]),
            path: vec![[0.1, 0.1], [0.1, 0.5]],
            start: None,
            countdown_s: None,
        },
        Instant::now(),
    );
    x.wait_for("2-D task", T, |s| {
        let (tx, ty) = task2d_px(0.8, 0.2);
        s.expect("target ring left", tx - RING_MID, ty, WHITE)?;
        s.expect("target ring bottom", tx, ty + RING_MID, WHITE)?;
        s.expect("inside the target", tx, ty, BLACK)?;
        let (cx, cy) = task2d_px(0.25, 0.75);
        s.expect("cursor centre", cx, cy, YELLOW)?;
        let (px, py) = task2d_px(0.1, 0.3);
        s.expect("path so far", px, py, PATH)?;
        let (ex, ey) = task2d_px(0.5, 0.5);
        s.expect("empty workspace", ex, ey, BLACK)?;
        // The workspace outline at its left edge.
        let (lx, ly) = task2d_px(0.0, 0.5);
        s.expect("workspace outline", lx + 1.0, ly, TRACK)?;
        // The 1-D track is gone.
        let (ox, oy) = task1d_px(0.7);
        s.expect("old 1-D cursor gone", ox, oy, BLACK)
    });

    // Calibration view: left half of the image dark, right half bright.
    let pixels: Vec<u8> = (0..512 * 512)
        .map(|i| if i % 512 < 256 { 40 } else { 200 })
        .collect();
    let pts = [
        (100.0, 100.0, PointRole::Neutral, [255, 80, 0]),
        (400.0, 100.0, PointRole::Up, [0, 220, 0]),
        (100.0, 400.0, PointRole::Down, [200, 40, 140]),
        (400.0, 400.0, PointRole::Current, [0, 0, 255]),
        (300.0, 250.0, PointRole::Orthogonal, [255, 0, 255]),
        (200.0, 250.0, PointRole::NotOrthogonal, [0, 220, 0]),
    ];
    client.send(
        DisplayState::Calibration {
            image: GrayImage::new(512, 512, pixels).unwrap(),
            points: pts
                .iter()
                .map(|&(x, y, role, _)| CalibrationPoint { x, y, role })
                .collect(),
            text: Some("Hold your right pose".into()),
        },
        Instant::now(),
    );
    x.wait_for("calibration view", T, |s| {
        for (px, py, role, colour) in pts {
            let (sx, sy) = calib_px(px, py);
            s.expect(&format!("{role:?} point"), sx, sy, colour)?;
        }
        let (dx, dy) = calib_px(50.0, 250.0);
        s.expect("dark half of the image", dx, dy, [40; 3])?;
        let (bx, by) = calib_px(460.0, 250.0);
        s.expect("bright half of the image", bx, by, [200; 3])?;
        // Outside the image, left of it.
        let (ox, oy) = calib_px(-20.0, 250.0);
        s.expect("left of the image", ox, oy, BLACK)?;
        any_pixel_in_rows(s, 0.0, (0.12 * H).round(), WHITE)
    });

    // Instruction with a countdown: white text above, yellow digits below.
    client.show(DisplayState::Instruction {
        text: "Rest".into(),
        detail: None,
        countdown_s: Some(4.2),
    });
    x.wait_for("instruction", T, |s| {
        any_pixel_in_rows(s, 0.3 * H - 0.06 * U, 0.3 * H + 0.06 * U, WHITE)?;
        any_pixel_in_rows(s, 0.7 * H - 0.12 * U, 0.7 * H + 0.12 * U, YELLOW)?;
        let (sx, sy) = calib_px(400.0, 400.0);
        s.expect("calibration gone", sx, sy, BLACK)
    });

    // The runner goes away: the display says it is waiting again.
    drop(client);
    x.wait_for("waiting screen after the runner left", T, waiting_screen);
    drop(display);
}
