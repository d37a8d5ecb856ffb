//! Snapshot tests of every screen of the investigator's UI on a fixed-size
//! `TestBackend`: 80x24 (the smallest supported, over SSH) and 120x40 (with
//! the placement overview beside the step), and without colour (NO_COLOR).
//! Clock times are masked. A snapshot changes only when the screen does;
//! review it with `cargo insta review` or by reading the `.snap` file.

mod support;

use ratatui::backend::TestBackend;
use ratatui::crossterm::event::KeyCode;
use ratatui::style::Color;
use ratatui::Terminal;
use smg::protocol::Pose;
use smg::session::engine::HoldCue;
use smg::tui::app::App;
use smg::tui::backend::EngineBackend;
use smg::tui::setup::SetupForm;
use smg::tui::style::Theme;
use support::tui::*;

fn snap(name: &str, app: &App<EngineBackend>) {
    insta::assert_snapshot!(format!("{name}_80x24"), render(app, 80, 24));
    insta::assert_snapshot!(format!("{name}_120x40"), render(app, 120, 40));
}

fn at(id: &str) -> App<EngineBackend> {
    let p = protocol("quick.toml");
    let mut a = app(&p);
    walk_to(&mut a, id);
    a
}

#[test]
fn setup_form() {
    // Tests run in the package root, as `smg run` in a checkout would.
    let mut form = SetupForm::new("P 01", "protocols/quick.toml", "synthetic");
    form.values[2] = "AB".into();
    form.values[1] = "uninjured".into();
    // The label is refused: a space is not a label character.
    let (_, done) = form.event(ratatui::crossterm::event::KeyEvent::from(KeyCode::Enter));
    assert!(done.is_none());
    assert!(
        form.error.as_deref().unwrap().contains("participant label"),
        "{:?}",
        form.error
    );
    let mut t = Terminal::new(TestBackend::new(80, 24)).unwrap();
    t.draw(|f| form.draw(f, Theme { color: true })).unwrap();
    insta::assert_snapshot!("setup_80x24", buffer_text(t.backend().buffer()));
    form.values[0] = "P01".into();
    let (_, done) = form.event(ratatui::crossterm::event::KeyEvent::from(KeyCode::Enter));
    let v = done.unwrap().unwrap();
    assert_eq!(v.participant.as_str(), "P01");
    assert_eq!(v.investigator, "AB");
}

#[test]
fn consent() {
    snap("consent", &at("consent"));
}

#[test]
fn intake_form_with_cohort_from_setup() {
    let mut a = at("intake");
    press(&mut a, KeyCode::Down);
    snap("intake", &a);
}

#[test]
fn sam_form_and_its_review() {
    let mut a = at("intake_sam.sam");
    ch(&mut a, '7');
    snap("sam", &a);
    ch(&mut a, '3');
    ch(&mut a, '5');
    ch(&mut a, 'r');
    snap("sam_review", &a);
}

#[test]
fn placement_ranking_with_never() {
    let mut a = at("final.placement_ranking");
    ch(&mut a, 'x');
    snap("ranking", &a);
}

#[test]
fn attach_with_live_preview() {
    snap("attach", &at("one_dof.BIC.attach"));
}

#[test]
fn calibrate_1d_after_three_poses() {
    let mut a = at("one_dof.BIC.prescribed.trial1.calibrate");
    for _ in 0..3 {
        tick(&mut a, 0.25);
        capture(&mut a);
    }
    tick(&mut a, 0.25);
    snap("calibrate_1d", &a);
}

/// Issue 20: the calibration screen's suitability readout. While the
/// participant has not yet moved it says what to ask for; once neutral, up
/// and down are in, the simulated points (24 px up–down over a faint
/// tremor, all tracked, 12 of them: as many as a good placement needs
/// since the thresholds were calibrated; 15 before) read as good, with
/// the figures.
#[test]
fn calibrate_suitability_readout() {
    let mut a = at("one_dof.BIC.prescribed.trial1.calibrate");
    let s = render(&a, 120, 40);
    assert!(s.contains("suitability: measuring"), "{s}");
    for _ in 0..3 {
        tick(&mut a, 0.25);
        capture(&mut a);
    }
    tick(&mut a, 0.5);
    let s = render(&a, 120, 40);
    assert!(s.contains("suitability: GOOD"), "{s}");
    assert!(s.contains("motion 24.0"), "{s}");
    assert!(s.contains("12 of 12 points trackable"), "{s}");
    assert!(!s.contains("measuring"), "{s}");
    insta::assert_snapshot!("calibrate_suitability_120x40", s);
}

#[test]
fn calibrate_pose_being_held_counts_down() {
    let mut a = at("one_dof.BIC.prescribed.trial1.calibrate");
    tick(&mut a, 0.25);
    capture(&mut a);
    tick(&mut a, 0.25);
    ch(&mut a, 'c');
    // A second into the up pose's 3 s hold: the countdown, no capture key.
    tick(&mut a, 1.0);
    let s = render(&a, 80, 24);
    assert!(s.contains("hold: up pose, keep still… 2"), "{s}");
    assert!(s.contains("holding up: 2 s"), "{s}");
    assert!(!s.contains("c capture"), "{s}");
    insta::assert_snapshot!("calibrate_holding_80x24", s);
    assert_eq!(wait_out_hold(&mut a), Some(HoldCue::Captured(Pose::Up)));
    assert!(render(&a, 80, 24).contains("hold: up captured from a steady hold"));
}

#[test]
fn calibrate_2d_right_pose_guidance() {
    let mut a = at("two_dof.calibrate");
    for _ in 0..2 {
        tick(&mut a, 0.25);
        capture(&mut a);
    }
    tick(&mut a, 0.25);
    // The live figures with the current frame as the right pose.
    let text = render(&a, 120, 40);
    assert!(text.contains("paper mapping: up, right"), "{text}");
    assert!(text.contains("x, y if captured now"), "{text}");
    assert!(text.contains("points qualify now"), "{text}");
    snap("calibrate_2d", &a);
}

/// The joint mapping's live figures once every pose is in: the
/// conditioning, the cursor at each pose and, for the current frame, the
/// cursor and the fit's residual, beside the paper's "N of M orthogonal".
#[test]
fn calibrate_2d_joint_figures_once_calibrated() {
    let p = protocol("quick.toml");
    let options = smg::session::engine::EngineOptions {
        countdown_s: 3.0,
        mapping: smg::tracking::MappingParams {
            two_dof: smg::tracking::mapping::TwoDofMapping::Joint,
            ..Default::default()
        },
        ..Default::default()
    };
    let mut a = App::new(
        EngineBackend::new(&p, 7, options),
        "P01",
        Some("uninjured".into()),
        Theme { color: true },
    );
    walk_to(&mut a, "two_dof.calibrate");
    for _ in 0..2 {
        tick(&mut a, 0.25);
        capture(&mut a);
    }
    tick(&mut a, 0.25);
    let live = render(&a, 120, 40);
    assert!(
        live.contains("joint mapping: up, right") && live.contains("x, y if captured now"),
        "{live}"
    );
    // The protocol's guidance (the paper's criterion) stays beside them,
    // but the status line says what this mapping needs: the motions apart,
    // not the paper's count of qualifying points.
    assert!(live.contains("points orthogonal"), "{live}");
    assert!(live.contains("apart now (10° needed)"), "{live}");
    assert!(!live.contains("qualify now"), "{live}");
    capture(&mut a);
    tick(&mut a, 0.25);
    let text = render(&a, 120, 40);
    assert!(
        text.contains("x, y calibrated: neutral 0.00 1.00"),
        "{text}"
    );
    assert!(text.contains("fit residual"), "{text}");
    snap("calibrate_2d_joint", &a);
}

#[test]
fn practice() {
    let mut a = at("one_dof.BIC.prescribed.trial1.practice");
    tick(&mut a, 2.0);
    snap("practice", &a);
}

#[test]
fn trial_running_and_its_result() {
    let mut a = at("one_dof.BIC.prescribed.trial1.trial");
    snap("trial_ready", &a);
    press(&mut a, KeyCode::Enter);
    tick(&mut a, 3.0 + 4.0);
    snap("trial_running", &a);
    tick(&mut a, 7.0);
    assert!(matches!(a.modal, Some(smg::tui::app::Modal::Result(_))));
    snap("trial_result", &a);
}

#[test]
fn task_2d_running() {
    let mut a = at("two_dof.task.workspace");
    press(&mut a, KeyCode::Enter);
    tick(&mut a, 5.0);
    snap("task_2d", &a);
}

#[test]
fn overview_and_help() {
    let mut a = at("one_dof.EXT.attach");
    ch(&mut a, 'o');
    insta::assert_snapshot!("overview_80x24", render(&a, 80, 24));
    ch(&mut a, 'o');
    ch(&mut a, '?');
    snap("help", &a);
}

#[test]
fn abort_is_confirmed_first() {
    let mut a = at("one_dof.BIC.attach");
    ch(&mut a, 'a');
    type_text(&mut a, "participant tired");
    press(&mut a, KeyCode::Enter);
    snap("abort_confirm", &a);
    ch(&mut a, 'n');
    assert!(a.snap.view.outcome.is_none(), "n keeps the session");
}

#[test]
fn faults_and_dropped_frames_are_shown() {
    let mut a = at("one_dof.BIC.prescribed.trial1.trial");
    press(&mut a, KeyCode::Enter);
    tick(&mut a, 5.0);
    a.backend.set_dropped_frames(17);
    a.backend.set_lost_points(3);
    a.backend.set_display_fault(Some("not connected".into()));
    a.backend.lose_source("igtl://scanner:18944 disconnected");
    tick(&mut a, 0.1);
    let wide = render(&a, 120, 40);
    assert!(
        wide.contains("SOURCE FAULT: igtl://scanner:18944 disconnected"),
        "{wide}"
    );
    assert!(wide.contains("dropped 17"), "{wide}");
    assert!(wide.contains("DISPLAY: not connected"), "{wide}");
    // At 80 columns the same on one line, abbreviated (issue #15 item 5).
    let text = render(&a, 80, 24);
    let status = text.lines().nth(1).unwrap();
    for part in [
        "SOURCE FAULT: igtl://",
        "drop 17",
        "pts 9/12",
        "DISP FAULT: not",
    ] {
        assert!(status.contains(part), "{part:?} not in {status:?}");
    }
    assert!(text.lines().nth(2).unwrap().starts_with('┌'), "{text}");
    snap("faults", &a);
}

/// Issue #15 item 5: at 80x24 a long source URI and a failed display
/// still leave one status line with the source's state, fps, dropped
/// frames, points and the display's state.
#[test]
fn the_status_line_keeps_every_state_on_one_line_at_80_columns() {
    let mut a = at("one_dof.BIC.attach");
    a.backend.set_display_fault(Some(
        "not connected (no X server at :99: connection refused)".into(),
    ));
    a.refresh();
    a.snap.source.uri = format!("video:{}/recording.mp4", "/very/long/path".repeat(12));
    let text = render(&a, 80, 24);
    let status = text.lines().nth(1).unwrap();
    assert!(status.chars().count() <= 80, "{status}");
    for part in [
        "src ok",
        "fps",
        "drop 0",
        "pts ",
        "DISP FAULT: not connected",
    ] {
        assert!(status.contains(part), "{part:?} not in {status:?}");
    }
    assert!(text.lines().nth(2).unwrap().starts_with('┌'), "{text}");
}

#[test]
fn session_over() {
    let p = protocol("quick.toml");
    let mut a = app(&p);
    while a.snap.view.outcome.is_none() {
        advance_one(&mut a);
    }
    if a.modal.is_some() {
        press(&mut a, KeyCode::Enter);
    }
    snap("over", &a);
}

#[test]
fn no_color_draws_without_colour() {
    let p = protocol("quick.toml");
    let mut a = app_with(&p, false);
    walk_to(&mut a, "one_dof.BIC.prescribed.trial1.calibrate");
    for _ in 0..2 {
        tick(&mut a, 0.25);
        capture(&mut a);
    }
    tick(&mut a, 0.25);
    let mut t = Terminal::new(TestBackend::new(80, 24)).unwrap();
    t.draw(|f| a.draw(f)).unwrap();
    let buf = t.backend().buffer();
    for c in buf.content() {
        assert!(
            c.fg == Color::Reset && c.bg == Color::Reset,
            "a coloured cell {c:?} under NO_COLOR"
        );
    }
    insta::assert_snapshot!("no_color_calibrate_80x24", buffer_text(buf));
}

#[test]
fn times_are_masked() {
    assert_eq!(
        mask_times("t 0:01:05 and 12:30:00."),
        "t [time] and [time]."
    );
    assert_eq!(mask_times("10:5 1:2:3"), "10:5 1:2:3");
}

#[test]
fn calibration_points_have_the_figure_2_colours() {
    let mut a = at("one_dof.BIC.prescribed.trial1.calibrate");
    for _ in 0..3 {
        tick(&mut a, 0.25);
        capture(&mut a);
    }
    tick(&mut a, 0.25);
    let mut t = Terminal::new(TestBackend::new(80, 24)).unwrap();
    t.draw(|f| a.draw(f)).unwrap();
    let has = |c: Color| {
        t.backend()
            .buffer()
            .content()
            .iter()
            .any(|cell| cell.symbol() == "▀" && (cell.fg == c || cell.bg == c))
    };
    assert!(has(Color::Blue), "neutral points blue");
    assert!(has(Color::Green), "up points green");
    assert!(has(Color::Red), "current points red");
    // The participant holds the down pose, so the current points hide the
    // captured down ones until the tracker loses them (lost: not drawn).
    a.backend.set_lost_points(12);
    tick(&mut a, 0.25);
    t.draw(|f| a.draw(f)).unwrap();
    let has = |c: Color| {
        t.backend()
            .buffer()
            .content()
            .iter()
            .any(|cell| cell.symbol() == "▀" && (cell.fg == c || cell.bg == c))
    };
    assert!(has(Color::Rgb(150, 60, 200)), "down points purple");
    assert!(!has(Color::Red), "no current point is tracked");
    // 2-DOF guidance: the live points turn magenta when orthogonal enough.
    let mut a = at("two_dof.calibrate");
    for _ in 0..2 {
        tick(&mut a, 0.25);
        capture(&mut a);
    }
    tick(&mut a, 0.25);
    t.draw(|f| a.draw(f)).unwrap();
    assert!(t
        .backend()
        .buffer()
        .content()
        .iter()
        .any(|cell| cell.fg == Color::Magenta || cell.bg == Color::Magenta));
}
