//! The step screens: one component per kind of plan step (consent, intake
//! and survey forms, probe attachment, choosing a motion or the 2-DOF
//! placement, calibration with the live preview, practice, trials, the end).
//! Each screen's keys come from the engine's allowed actions, so a key is
//! shown, and handled, only when the engine would accept its action.
//!
//! Keys that work on every screen (note, pause, skip, abort, help, quit) are
//! the app's, not these.

use ratatui::crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Gauge, Paragraph, Wrap};
use ratatui::Frame;

use super::component::{handles, plain, Command, Component, Ctx, EventState, Msg, TextPurpose};
use super::forms::Form;
use super::widgets::{draw_column, draw_plane, draw_preview, point_legend};
use crate::protocol::{PlanKind, PlanStep, Pose};
use crate::session::engine::{Action, ActionKind, Display, DisplayPoint, HoldCue, PointColour};

#[derive(Debug, Clone, PartialEq)]
pub enum Screen {
    Consent,
    Form(Form),
    Attach,
    Choose,
    Calibrate,
    Practice,
    Trial,
    Over,
}

impl Screen {
    /// The screen for `step` (`None`: the session is over).
    pub fn for_step(step: Option<&PlanStep>, ctx: &Ctx) -> Screen {
        let Some(step) = step else {
            return Screen::Over;
        };
        match &step.kind {
            PlanKind::Consent => Screen::Consent,
            PlanKind::Intake => Screen::Form(Form::for_intake(ctx.protocol.intake())),
            PlanKind::Survey { instrument } => Screen::Form(Form::for_instrument(
                ctx.protocol.instrument(instrument).expect("validated"),
            )),
            PlanKind::Attach => Screen::Attach,
            PlanKind::ChooseMotion { .. } | PlanKind::ChoosePlacement2d { .. } => Screen::Choose,
            PlanKind::Calibrate { .. } | PlanKind::Calibrate2d { .. } => Screen::Calibrate,
            PlanKind::Practice { .. } | PlanKind::Practice2d { .. } => Screen::Practice,
            PlanKind::Trial { .. } | PlanKind::Task2d { .. } => Screen::Trial,
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            Screen::Consent => "consent",
            Screen::Form(_) => "form",
            Screen::Attach => "attach",
            Screen::Choose => "choose",
            Screen::Calibrate => "calibrate",
            Screen::Practice => "practice",
            Screen::Trial => "trial",
            Screen::Over => "over",
        }
    }
}

/// The choices of a choose step: (id, label).
fn choices(ctx: &Ctx) -> (Vec<(String, String)>, bool) {
    match ctx.snap.view.step.as_ref().map(|s| &s.kind) {
        Some(PlanKind::ChooseMotion {
            choices,
            allow_other,
        }) => (
            choices.iter().map(|c| (c.clone(), c.clone())).collect(),
            *allow_other,
        ),
        Some(PlanKind::ChoosePlacement2d { choices }) => (
            choices
                .iter()
                .map(|c| {
                    let loc = ctx
                        .protocol
                        .placement(c)
                        .map_or_else(String::new, |p| format!(" ({})", p.location));
                    (c.clone(), format!("{c}{loc}"))
                })
                .collect(),
            false,
        ),
        _ => (Vec::new(), false),
    }
}

/// Calibration: the pose to capture next, and the last one captured.
fn poses(ctx: &Ctx) -> (Option<Pose>, Option<Pose>) {
    let awaiting = match &ctx.snap.view.display {
        Display::Calibration { awaiting, .. } => *awaiting,
        _ => None,
    };
    let retake = ctx.snap.view.prompt.allowed.iter().find_map(|a| match a {
        ActionKind::CapturePose(p) if Some(*p) != awaiting => Some(*p),
        _ => None,
    });
    let next = awaiting.filter(|p| ctx.allows(ActionKind::CapturePose(*p)));
    (next, retake)
}

fn trial_running(ctx: &Ctx) -> bool {
    ctx.snap.trials.running.is_some()
        || matches!(
            ctx.snap.view.display,
            Display::Instruction {
                countdown: Some(_),
                ..
            }
        )
}

impl Component for Screen {
    fn commands(&self, ctx: &Ctx) -> Vec<Command> {
        let mut v = Vec::new();
        let a = |k| ctx.allows(k);
        match self {
            Screen::Consent => {
                if a(ActionKind::Confirm) {
                    v.push(Command::char('y', "consent is signed"));
                }
            }
            Screen::Form(form) => v = form.commands(ctx),
            Screen::Attach => {
                if a(ActionKind::Confirm) {
                    v.push(Command::code(KeyCode::Enter, "Enter", "probe attached"));
                }
            }
            Screen::Choose => {
                if a(ActionKind::Choose) {
                    let (c, other) = choices(ctx);
                    let n = c.len().min(9);
                    if n > 0 {
                        v.push(Command::new(
                            super::component::Keys::Codes(
                                (0..n)
                                    .map(|i| KeyCode::Char((b'1' + i as u8) as char))
                                    .collect(),
                            ),
                            if n > 1 { format!("1-{n}") } else { "1".into() },
                            "choose",
                        ));
                    }
                    if other {
                        v.push(Command::char('t', "type another"));
                    }
                }
            }
            Screen::Calibrate => {
                let (next, retake) = poses(ctx);
                if let Some(p) = next {
                    v.push(Command::char('c', format!("capture {}", p.id())));
                }
                if let Some(p) = retake {
                    v.push(Command::char('b', format!("retake {}", p.id())));
                }
                if a(ActionKind::AcceptCalibration) {
                    v.push(Command::code(KeyCode::Enter, "Enter", "accept"));
                }
                if a(ActionKind::RejectCalibration) {
                    v.push(Command::char('x', "reject, recalibrate"));
                }
                if a(ActionKind::Reposition) {
                    v.push(Command::char('m', "reposition probe"));
                }
            }
            Screen::Practice => {
                if a(ActionKind::Confirm) {
                    v.push(Command::code(KeyCode::Enter, "Enter", "control adequate"));
                }
                if a(ActionKind::Recalibrate) {
                    v.push(Command::char('r', "recalibrate"));
                }
                if a(ActionKind::Reposition) {
                    v.push(Command::char('m', "reposition probe"));
                }
            }
            Screen::Trial => {
                if a(ActionKind::StartTrial) {
                    v.push(Command::code(KeyCode::Enter, "Enter", "start trial"));
                }
                if a(ActionKind::Confirm) {
                    v.push(Command::char('d', "task done"));
                }
                if a(ActionKind::Recalibrate) {
                    v.push(Command::char('r', "recalibrate"));
                }
                if a(ActionKind::Reposition) {
                    v.push(Command::char('m', "reposition probe"));
                }
            }
            Screen::Over => {}
        }
        v
    }

    fn event(&mut self, key: KeyEvent, ctx: &Ctx, out: &mut Vec<Msg>) -> EventState {
        if let Screen::Form(form) = self {
            return form.event(key, ctx, out);
        }
        let Some(code) = plain(&key) else {
            return EventState::NotConsumed;
        };
        if !handles(&self.commands(ctx), code) {
            return EventState::NotConsumed;
        }
        let send = |out: &mut Vec<Msg>, a: Action| out.push(Msg::Send(a));
        match (&*self, code) {
            (Screen::Consent, KeyCode::Char('y')) | (Screen::Attach, KeyCode::Enter) => {
                send(out, Action::Confirm)
            }
            (Screen::Choose, KeyCode::Char('t')) => out.push(Msg::AskText {
                title: "The participant's own motion".into(),
                then: TextPurpose::Choose,
            }),
            (Screen::Choose, KeyCode::Char(c)) => {
                let i = (c as u8 - b'1') as usize;
                let value = choices(ctx).0[i].0.clone();
                send(out, Action::Choose { value })
            }
            (Screen::Calibrate, KeyCode::Char('c')) => {
                send(out, Action::CapturePose(poses(ctx).0.expect("listed")))
            }
            (Screen::Calibrate, KeyCode::Char('b')) => {
                send(out, Action::CapturePose(poses(ctx).1.expect("listed")))
            }
            (Screen::Calibrate, KeyCode::Enter) => send(out, Action::AcceptCalibration),
            (Screen::Calibrate, KeyCode::Char('x')) => out.push(Msg::AskText {
                title: "Why is this calibration rejected?".into(),
                then: TextPurpose::Reject,
            }),
            (_, KeyCode::Char('m')) => send(out, Action::Reposition),
            (_, KeyCode::Char('r')) => send(out, Action::Recalibrate),
            (Screen::Practice, KeyCode::Enter) | (Screen::Trial, KeyCode::Char('d')) => {
                send(out, Action::Confirm)
            }
            (Screen::Trial, KeyCode::Enter) => send(out, Action::StartTrial),
            _ => return EventState::NotConsumed,
        }
        EventState::Consumed
    }

    fn draw(&self, f: &mut Frame, area: Rect, ctx: &Ctx) {
        let t = ctx.theme;
        let view = &ctx.snap.view;
        // The title keeps `kind: step id`: the tmux tests read the step
        // from it (issue #15 item 8 is left for that reason).
        let kind = view.step.as_ref().map(|s| s.kind.name()).unwrap_or("end");
        let block = Block::default().borders(Borders::ALL).title(Span::styled(
            format!(" {kind}: {} ", view.prompt.step_id),
            t.bold(),
        ));
        let inner = block.inner(area);
        f.render_widget(block, area);
        let prompt_lines = wrapped_height(&view.prompt.text, inner.width).min(4);
        let [prompt_area, body] =
            Layout::vertical([Constraint::Length(prompt_lines + 1), Constraint::Fill(1)])
                .areas(inner);
        f.render_widget(
            Paragraph::new(view.prompt.text.as_str()).wrap(Wrap { trim: true }),
            prompt_area,
        );
        match self {
            Screen::Consent => {
                let text = ctx.protocol.consent_text().trim();
                f.render_widget(
                    Paragraph::new(vec![
                        Line::styled("Consent text:", t.bold()),
                        Line::raw(text.to_string()),
                        Line::raw(""),
                        Line::styled(
                            "The session cannot go on until written informed consent is confirmed (y).",
                            t.key(),
                        ),
                    ])
                    .wrap(Wrap { trim: true }),
                    body,
                );
            }
            Screen::Form(form) => form.draw(f, body, ctx),
            Screen::Attach => {
                let [img, info] =
                    Layout::horizontal([Constraint::Length(body.height * 2), Constraint::Fill(1)])
                        .areas(body);
                let live: Vec<DisplayPoint> = ctx
                    .snap
                    .preview
                    .as_ref()
                    .map(|p| {
                        p.points
                            .iter()
                            .map(|q| DisplayPoint {
                                x: q.x,
                                y: q.y,
                                colour: if q.tracked {
                                    PointColour::Live
                                } else {
                                    PointColour::Lost
                                },
                            })
                            .collect()
                    })
                    .unwrap_or_default();
                match &ctx.snap.preview {
                    Some(p) => draw_preview(f.buffer_mut(), img, p, &live, t),
                    None => f.render_widget(Paragraph::new("no image yet"), img),
                }
                let mut lines = vec![tracked_line(ctx)];
                if let Some(p) = view
                    .step
                    .as_ref()
                    .and_then(|s| s.placement.as_deref())
                    .and_then(|id| ctx.protocol.placement(id))
                {
                    lines.push(Line::raw(format!("{}: {}", p.id, p.location)));
                    lines.push(Line::raw(format!("prescribed: {}", p.prescribed)));
                    if !p.note.is_empty() {
                        lines.push(Line::styled(p.note.clone(), t.key()));
                    }
                }
                f.render_widget(Paragraph::new(lines).wrap(Wrap { trim: true }), info);
            }
            Screen::Choose => {
                let (c, other) = choices(ctx);
                let mut lines: Vec<Line> = c
                    .iter()
                    .take(9)
                    .enumerate()
                    .map(|(i, (_, label))| {
                        Line::from(vec![
                            Span::styled(format!(" {} ", i + 1), t.key()),
                            Span::raw(label.clone()),
                        ])
                    })
                    .collect();
                if other {
                    lines.push(Line::from(vec![
                        Span::styled(" t ", t.key()),
                        Span::raw("another motion, in the participant's words"),
                    ]));
                }
                f.render_widget(Paragraph::new(lines), body);
            }
            Screen::Calibrate => draw_calibration(f, body, ctx),
            Screen::Practice | Screen::Trial => draw_task(f, body, ctx),
            Screen::Over => {
                // The prompt ("The session is complete.") is above already.
                let mut lines = Vec::new();
                if let Some(d) = &ctx.snap.session_dir {
                    lines.push(Line::raw(format!("Files: {d}")));
                }
                lines.push(Line::raw("Press q to leave."));
                f.render_widget(Paragraph::new(lines), body);
            }
        }
    }
}

fn wrapped_height(text: &str, width: u16) -> u16 {
    if width == 0 {
        return 1;
    }
    // Greedy word wrap, as the paragraph does it.
    let mut lines = 1u16;
    let mut used = 0usize;
    for word in text.split_whitespace() {
        let w = word.chars().count();
        if used > 0 && used + 1 + w > width as usize {
            lines += 1;
            used = w;
        } else {
            used += if used > 0 { 1 + w } else { w };
        }
    }
    lines
}

fn tracked_line(ctx: &Ctx) -> Line<'static> {
    let tr = &ctx.snap.tracker;
    let style = if tr.points_tracked < tr.points_total {
        ctx.theme.error()
    } else {
        ctx.theme.ok()
    };
    let mut spans = vec![
        Span::raw("points tracked: "),
        Span::styled(
            format!("{} of {}", tr.points_tracked, tr.points_total),
            style,
        ),
    ];
    // Tracking quality, where the backend reports it.
    if let Some(q) = &tr.quality {
        spans.push(Span::raw(format!(
            " · in use {} · lost {} · re-found {} · confidence {:.0} %",
            q.points_used,
            q.points_lost,
            q.refound_total,
            100.0 * q.confidence
        )));
        if let Some(w) = q.warning {
            spans.push(Span::styled(format!(" · WARNING: {w}"), ctx.theme.error()));
        }
    }
    Line::from(spans)
}

/// Mean distance between the captured up and down points (paired in
/// order), once both are captured.
fn updown_px(points: &[DisplayPoint]) -> Option<f64> {
    let of = |p: Pose| -> Vec<&DisplayPoint> {
        points
            .iter()
            .filter(|d| d.colour == PointColour::Captured(p))
            .collect()
    };
    let (u, d) = (of(Pose::Up), of(Pose::Down));
    if u.is_empty() || u.len() != d.len() {
        return None;
    }
    let sum: f64 = u
        .iter()
        .zip(&d)
        .map(|(a, b)| (a.x - b.x).hypot(a.y - b.y))
        .sum();
    Some(sum / u.len() as f64)
}

/// "attempt 2 of 4" from the engine's status, as (used recalibrations,
/// allowed recalibrations).
fn recalibrations(status: &str) -> Option<(u32, String)> {
    let rest = status.strip_prefix("attempt ")?;
    let (n, rest) = rest.split_once(" of ")?;
    let max = rest.split(';').next()?.trim();
    let n: u32 = n.parse().ok()?;
    let max = match max.parse::<u32>() {
        Ok(m) => m.saturating_sub(1).to_string(),
        Err(_) => max.to_string(),
    };
    Some((n.saturating_sub(1), max))
}

fn draw_calibration(f: &mut Frame, area: Rect, ctx: &Ctx) {
    let t = ctx.theme;
    let view = &ctx.snap.view;
    let Display::Calibration {
        awaiting,
        points,
        qualifying,
        hold,
    } = &view.display
    else {
        return;
    };
    let (two_dof, fraction, poses) = match view.step.as_ref().map(|s| &s.kind) {
        Some(PlanKind::Calibrate2d {
            min_qualifying_fraction,
            poses,
            ..
        }) => (true, *min_qualifying_fraction, poses.to_vec()),
        Some(PlanKind::Calibrate { poses, .. }) => (false, 0.0, poses.to_vec()),
        _ => (false, 0.0, Vec::new()),
    };
    let img_w = (area.height * 2).min(area.width / 2);
    let [img, info] =
        Layout::horizontal([Constraint::Length(img_w), Constraint::Fill(1)]).areas(area);
    match &ctx.snap.preview {
        Some(p) => draw_preview(f.buffer_mut(), img, p, points, t),
        None => f.render_widget(Paragraph::new("no image yet"), img),
    }
    let captured: Vec<Pose> = poses
        .iter()
        .copied()
        .filter(|p| points.iter().any(|d| d.colour == PointColour::Captured(*p)))
        .collect();
    let mut lines = Vec::new();
    let mut pose_spans = vec![Span::raw("poses: ")];
    for p in &poses {
        let (mark, style) = if Some(*p) == *awaiting {
            ("▶", t.key())
        } else if captured.contains(p) {
            ("✓", t.ok())
        } else {
            ("·", t.dim())
        };
        pose_spans.push(Span::styled(format!("{mark}{} ", p.id()), style));
    }
    lines.push(Line::from(pose_spans));
    // The pose hold as the participant sees it ("hold… 3 2 1 — captured").
    match hold {
        Some(HoldCue::Holding { pose, left }) => lines.push(Line::styled(
            format!("hold: {} pose, keep still… {left}", pose.id()),
            t.key(),
        )),
        Some(HoldCue::Captured(pose)) => lines.push(Line::styled(
            format!("hold: {} captured from a steady hold", pose.id()),
            t.ok(),
        )),
        Some(HoldCue::Moved { pose, reason }) => lines.push(Line::styled(
            format!("hold: {} not captured: {reason}", pose.id()),
            t.error(),
        )),
        None => {}
    }
    lines.push(point_legend(t, two_dof));
    lines.push(tracked_line(ctx));
    if !two_dof {
        lines.push(Line::raw(match updown_px(points) {
            Some(px) => format!("up–down displacement: {px:.1} px"),
            None => "up–down displacement: once up and down are captured".into(),
        }));
    }
    if let Some((q, a)) = qualifying {
        let need = (fraction * *a as f64).ceil() as usize;
        let style = if *q >= need { t.ok() } else { t.error() };
        lines.push(Line::from(vec![
            Span::raw("right pose: "),
            Span::styled(
                format!(
                    "{q} of {a} points orthogonal; {need} ({:.0} %) needed",
                    fraction * 100.0
                ),
                style,
            ),
        ]));
    }
    if let Some((used, max)) = recalibrations(&view.prompt.status) {
        lines.push(Line::raw(format!("recalibrations: {used} of {max}")));
    }
    f.render_widget(Paragraph::new(lines).wrap(Wrap { trim: true }), info);
}

fn draw_task(f: &mut Frame, area: Rect, ctx: &Ctx) {
    let t = ctx.theme;
    let view = &ctx.snap.view;
    let [screen, info] = Layout::horizontal([
        Constraint::Length((area.width / 3).max(12)),
        Constraint::Fill(1),
    ])
    .areas(area);
    match &view.display {
        Display::Task1d { target_y, cursor_y } => draw_column(f, screen, *target_y, *cursor_y, t),
        Display::Task2d {
            target,
            cursor,
            path,
            ..
        } => draw_plane(f, screen, *target, *cursor, path, t),
        Display::Instruction { countdown, .. } => {
            let text = match countdown {
                Some(n) => format!("starting in {n}"),
                None => "participant: get ready".into(),
            };
            f.render_widget(
                Paragraph::new(text).block(Block::default().borders(Borders::ALL)),
                screen,
            );
        }
        Display::Calibration { .. } => {}
    }
    let [gauge, figures] =
        Layout::vertical([Constraint::Length(3), Constraint::Fill(1)]).areas(info);
    let mut lines = Vec::new();
    if let Some(r) = &ctx.snap.trials.running {
        let length = trial_length(ctx).max(1e-9);
        let left = (length - r.t_s).max(0.0);
        let ratio = (r.t_s / length).clamp(0.0, 1.0);
        let segment = if r.segment.is_empty() {
            "—"
        } else {
            r.segment.as_str()
        };
        f.render_widget(
            Gauge::default()
                .block(Block::default().borders(Borders::ALL).title(" trial "))
                .gauge_style(t.key())
                .ratio(ratio)
                .label(format!("{segment} · {left:.0} s left")),
            gauge,
        );
        let fig = |v: Option<f64>| v.map_or_else(|| "—".into(), super::widgets::percent);
        lines.push(Line::raw(format!("run {} · frames {}", r.run, r.frames)));
        lines.push(Line::raw(format!(
            "running error {} · RMSE {} (of the screen)",
            fig(r.mae),
            fig(r.rmse)
        )));
    } else {
        f.render_widget(
            Paragraph::new(view.prompt.status.clone())
                .block(Block::default().borders(Borders::ALL)),
            gauge,
        );
    }
    match &view.display {
        Display::Task1d { cursor_y, .. } => lines.push(Line::raw(format!(
            "cursor y {}",
            cursor_y.map_or_else(|| "—".into(), |v| format!("{v:.2}"))
        ))),
        Display::Task2d { cursor, .. } => lines.push(Line::raw(format!(
            "cursor x, y {}",
            cursor.map_or_else(|| "—".into(), |(x, y)| format!("{x:.2}, {y:.2}"))
        ))),
        _ => {}
    }
    lines.push(tracked_line(ctx));
    if trial_running(ctx) {
        // No pause or skip mid-trial: a paused trajectory would no longer
        // be the protocol's (its timing is the measure), so a cough is
        // handled by aborting and redoing; the redo gets the next run.
        lines.push(Line::styled(
            "no pause or skip while it runs: a aborts it (a cough?), then Enter redoes it \
             as the next run",
            t.dim(),
        ));
    }
    f.render_widget(Paragraph::new(lines).wrap(Wrap { trim: true }), figures);
}

/// Seconds of the current trial step.
fn trial_length(ctx: &Ctx) -> f64 {
    match ctx.snap.view.step.as_ref().map(|s| &s.kind) {
        Some(PlanKind::Trial { length_s }) => *length_s,
        Some(PlanKind::Task2d { task, .. }) => ctx
            .protocol
            .two_dof()
            .and_then(|d| d.tasks.iter().find(|k| &k.id == task))
            .map_or(0.0, |k| k.duration_s()),
        _ => 0.0,
    }
}

pub fn is_trial_running(ctx: &Ctx) -> bool {
    trial_running(ctx)
}
