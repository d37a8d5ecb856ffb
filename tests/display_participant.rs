//! What the participant sees (issue 15, items 17-19), on the real `smg
//! display` window under a private Xvfb, checked on screenshots against the
//! geometry docs/display.md gives (the expected positions are computed here
//! from the documented formulas, not from the library's layout code):
//!
//! - a 2-D target and cursor at the workspace's corner are wholly on screen,
//!   with black between them and the screen's edge (item 18);
//! - the 2-D countdown shows the path, the start and the seconds (item 19);
//! - a SAM item is drawn as manikins, nine positions, the investigator's
//!   selection highlighted (item 17);
//! - the closing screen stays up after the runner is gone (a display that
//!   was started by the runner lingers with it, then exits; item 19).

mod support;

use std::time::{Duration, Instant};

use smg::display::{
    DisplayClient, DisplayState, SamDimension, SpawnOptions, SurveyItem, SurveyScale,
};
use support::display::{DisplayProc, Shot, Xvfb};

const W: f64 = 1280.0;
const H: f64 = 720.0;
const U: f64 = 720.0;
/// docs/display.md, Geometry: the 2-D workspace's inset, the target radius
/// 0.06 u and a gap of 0.04 u.
const M2: f64 = 0.1 * U;
const R: f64 = 0.06 * U;
const RING_MID: f64 = 0.06 * U - 0.015 * U / 2.0;

const BLACK: [u8; 3] = [0, 0, 0];
const WHITE: [u8; 3] = [255, 255, 255];
const YELLOW: [u8; 3] = [0, 230, 255];
const PATH: [u8; 3] = [255, 170, 60];
const BODY: [u8; 3] = [190, 190, 190];

const T: Duration = Duration::from_secs(10);
const SMG: &str = env!("CARGO_BIN_EXE_smg");

fn task2d_px(x: f64, y: f64) -> (f64, f64) {
    let side = U - 2.0 * M2;
    ((W - side) / 2.0 + x * side, (H - side) / 2.0 + y * side)
}

fn count_in_rows(shot: &Shot, y0: f64, y1: f64, want: [u8; 3]) -> usize {
    let mut n = 0;
    for y in y0.max(0.0) as u32..(y1.min(H) as u32) {
        for x in 0..shot.width {
            if shot.at(x as f64, y as f64) == want {
                n += 1;
            }
        }
    }
    n
}

fn some_in_rows(shot: &Shot, y0: f64, y1: f64, want: [u8; 3]) -> Result<(), String> {
    if count_in_rows(shot, y0, y1, want) > 0 {
        Ok(())
    } else {
        Err(format!("no pixel of {want:?} in rows {y0:.0}..{y1:.0}"))
    }
}

/// No pixel of `want` in rows `y0..y1`, columns `x0..x1`.
fn none_in(
    shot: &Shot,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    want: [u8; 3],
) -> Result<(), String> {
    for y in y0.max(0.0) as u32..(y1.min(H) as u32) {
        for x in x0.max(0.0) as u32..(x1.min(W) as u32) {
            if shot.at(x as f64, y as f64) == want {
                return Err(format!("a pixel of {want:?} at ({x}, {y})"));
            }
        }
    }
    Ok(())
}

/// docs/display.md, Survey: cell `i` of `n` across the middle 90 % of the
/// width: its centre x and width.
fn cell(n: usize, i: usize) -> (f64, f64) {
    let cw = 0.9 * W / n as f64;
    (0.05 * W + (i as f64 + 0.5) * cw, cw)
}

fn sam_item(selected: Option<&str>) -> DisplayState {
    DisplayState::Survey {
        title: "Self-Assessment Manikin".into(),
        prompt: String::new(),
        scale: SurveyScale::Sam,
        items: vec![SurveyItem {
            text: "How unhappy or happy do you feel?".into(),
            min: 1,
            max: 9,
            anchors: vec!["unhappy".into(), "happy".into()],
            sam: Some(SamDimension::Valence),
            selected: selected.map(str::to_string),
        }],
        focus: Some(0),
    }
}

#[test]
fn the_participant_sees_whole_targets_the_countdown_sam_and_a_closing_screen() {
    let Some(x) = Xvfb::start(
        "the_participant_sees_whole_targets_the_countdown_sam_and_a_closing_screen",
        1280,
        720,
    ) else {
        return;
    };
    let display = DisplayProc::start(&x.display, "127.0.0.1:0");
    let client = DisplayClient::connect(display.addr.clone());
    client
        .wait_connected(T)
        .unwrap_or_else(|s| panic!("client never connected: {s}"));

    // Item 18: the target at the bottom-right corner, the cursor at the
    // bottom-left one: both whole, black below them to the screen's edge.
    client.send(
        DisplayState::Task2d {
            target: Some([1.0, 1.0]),
            cursor: Some([0.0, 1.0]),
            path: Vec::new(),
            start: None,
            countdown_s: None,
        },
        Instant::now(),
    );
    let (tx, ty) = task2d_px(1.0, 1.0);
    assert!(ty + R <= H - 0.04 * U && tx + R <= W - 0.04 * U);
    x.wait_for("2-D target at the corner", T, |s| {
        s.expect("ring's bottom", tx, ty + RING_MID, WHITE)?;
        s.expect("ring's right", tx + RING_MID, ty, WHITE)?;
        let (cx, cy) = task2d_px(0.0, 1.0);
        s.expect("cursor", cx, cy, YELLOW)?;
        // Between the ring's outer edge and the screen's bottom and right
        // edges: nothing of the target or cursor (the parked mouse pointer
        // in the bottom-right pixel aside).
        none_in(s, (tx - R - 4.0, tx + R + 4.0), (ty + R + 2.0, H), WHITE)?;
        none_in(
            s,
            (tx + R + 2.0, W - 8.0),
            (ty - R - 4.0, ty + R + 4.0),
            WHITE,
        )?;
        none_in(s, (cx - R, cx + R), (cy + 0.03 * U + 2.0, H), YELLOW)
    });

    // Item 19: the countdown before a 2-D task, the path and the start.
    client.show(DisplayState::Task2d {
        target: None,
        cursor: None,
        path: vec![[0.2, 0.2], [0.2, 0.8], [0.8, 0.8]],
        start: Some([0.2, 0.2]),
        countdown_s: Some(2.4),
    });
    x.wait_for("2-D countdown", T, |s| {
        let (px, py) = task2d_px(0.2, 0.5);
        s.expect("the path", px, py, PATH)?;
        let (qx, qy) = task2d_px(0.5, 0.8);
        s.expect("the path's second leg", qx, qy, PATH)?;
        let (sx, sy) = task2d_px(0.2, 0.2);
        s.expect("the start ring's left", sx - RING_MID, sy, WHITE)?;
        // Inside the ring, off the path (which runs down from its centre).
        s.expect("inside the start ring", sx + 0.5 * R, sy, BLACK)?;
        // The seconds in large yellow digits in the workspace's middle.
        if count_in_rows(s, 0.5 * H - 0.11 * U, 0.5 * H + 0.11 * U, YELLOW) < 500 {
            return Err("no large yellow digits in the middle".into());
        }
        Ok(())
    });

    // Item 17: SAM, 3 selected: nine positions (figures at 1, 3, 5, 7, 9,
    // dots between), the third one outlined in yellow.
    client.show(sam_item(Some("3")));
    let feet = 0.74 * H;
    let fig_h = (0.42 * H).min(1.7 * cell(9, 0).1);
    x.wait_for("SAM valence, 3 selected", T, |s| {
        for i in 0..9 {
            let (cx, cw) = cell(9, i);
            if i % 2 == 0 {
                // The figure's body (an ellipse around 0.62 of its height
                // from the top) in the body's grey.
                let top = feet - 0.85 * fig_h;
                s.expect(
                    &format!("figure {}", i + 1),
                    cx,
                    top + 0.62 * 0.85 * fig_h,
                    BODY,
                )?;
            } else {
                s.expect(&format!("dot {}", i + 1), cx, feet - 0.45 * fig_h, BODY)?;
            }
            // The highlight's left side, inside the highlight rows.
            let edge = s.at(cx - 0.46 * cw + 1.0, 0.5 * H);
            match (i == 2, edge == YELLOW) {
                (true, false) => return Err(format!("point 3 not highlighted: {edge:?}")),
                (false, true) => return Err(format!("point {} highlighted", i + 1)),
                _ => {}
            }
        }
        // The question above the scale, in white.
        some_in_rows(s, 0.2 * H - 0.04 * U, 0.2 * H + 0.04 * U, WHITE)
    });
    // The selection moves as the investigator enters it.
    client.show(sam_item(Some("8")));
    x.wait_for("SAM valence, 8 selected", T, |s| {
        let (c8, w8) = cell(9, 7);
        s.expect("point 8 highlighted", c8 - 0.46 * w8 + 1.0, 0.5 * H, YELLOW)?;
        let (c3, w3) = cell(9, 2);
        s.expect("point 3 no longer", c3 - 0.46 * w3 + 1.0, 0.5 * H, BLACK)
    });

    // Item 19: the closing screen stays after the runner has gone; it is
    // not the "Waiting for the session" screen.
    assert!(client.close(
        smg::display::feed::closing_state(Some(smg::session::engine::SessionOutcome::Completed)),
        T
    ));
    x.wait_for("closing screen", T, |s| {
        some_in_rows(s, 0.42 * H - 0.06 * U, 0.42 * H + 0.06 * U, WHITE)
    });
    let before = x.screenshot();
    drop(client);
    // Long enough for the hang-up to reach the display and the "Waiting
    // for the session" screen (with its address) to be drawn, were it.
    std::thread::sleep(Duration::from_millis(1500));
    let after = x.screenshot();
    let changed = before
        .pixels
        .iter()
        .zip(&after.pixels)
        .filter(|(a, b)| a != b)
        .count();
    assert_eq!(
        changed, 0,
        "the closing screen changed when the runner left"
    );
    drop(display);
}

/// A display the runner started is not killed with the runner's client
/// once the closing screen is up: it keeps it for its `--linger` time,
/// then exits by itself, and the screen is dark.
#[test]
fn a_started_display_keeps_the_closing_screen_for_its_linger_time_then_exits() {
    let Some(x) = Xvfb::start(
        "a_started_display_keeps_the_closing_screen_for_its_linger_time_then_exits",
        1280,
        720,
    ) else {
        return;
    };
    let client = DisplayClient::spawn(SpawnOptions {
        program: SMG.into(),
        x_display: Some(x.display.clone()),
        screen: None,
        linger_s: Some(3.0),
    });
    client
        .wait_connected(Duration::from_secs(20))
        .unwrap_or_else(|s| panic!("the started display never connected: {s}"));
    let pid = client.child_pid().expect("a started display has a pid");
    assert!(client.close(smg::display::feed::closing_state(None), T));
    let left = Instant::now();
    drop(client);
    let text_rows = |s: &Shot| some_in_rows(s, 0.42 * H - 0.06 * U, 0.42 * H + 0.06 * U, WHITE);
    // Up after the client is gone (a killed display would leave the root
    // window, black).
    std::thread::sleep(Duration::from_millis(1000));
    x.wait_for("closing screen of the started display", T, text_rows);
    assert!(
        std::path::Path::new(&format!("/proc/{pid}")).exists(),
        "the display was killed with its client"
    );
    // Then it exits by itself after its linger time.
    let end = Instant::now() + Duration::from_secs(15);
    loop {
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
        // Gone, or a zombie waiting for this (its parent) process.
        if stat.is_empty() || stat.split_whitespace().nth(2) == Some("Z") {
            break;
        }
        assert!(Instant::now() < end, "the display did not exit: {stat}");
        std::thread::sleep(Duration::from_millis(50));
    }
    let lasted = left.elapsed();
    assert!(
        lasted >= Duration::from_millis(2500),
        "the closing screen went after {lasted:?}, before its 3 s"
    );
    eprintln!("closing screen lasted {lasted:?} after the client went (linger 3 s)");
}
