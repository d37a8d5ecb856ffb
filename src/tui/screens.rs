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
use crate::tracking::calib2d::Calib2dPreview;
use crate::tracking::mapping::TwoDofMapping;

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
        Some(
            PlanKind::Consent
            | PlanKind::Intake
            | PlanKind::Survey { .. }
            | PlanKind::Attach
            | PlanKind::Calibrate { .. }
            | PlanKind::Practice { .. }
            | PlanKind::Trial { .. }
            | PlanKind::Calibrate2d { .. }
            | PlanKind::Practice2d { .. }
            | PlanKind::Task2d { .. },
        )
        | None => (Vec::new(), false),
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
        self.draw_in(f, area, ctx, None)
    }
}

impl Screen {
    /// Whether the screen puts something in the wide layout's room under
    /// the overview ([`Screen::draw_in`]'s `extra`).
    pub fn uses_extra(&self) -> bool {
        matches!(
            self,
            Screen::Attach | Screen::Calibrate | Screen::Practice | Screen::Trial
        )
    }

    /// Draws the screen in `area`; with `extra` (at 120 columns and more,
    /// issue #15 item 12) the preview or the participant's screen grows
    /// and the figures or the live trace go there instead.
    pub fn draw_in(&self, f: &mut Frame, area: Rect, ctx: &Ctx, extra: Option<Rect>) {
        let t = ctx.theme;
        let view = &ctx.snap.view;
        let block = Block::default()
            .borders(Borders::ALL)
            .title(Span::styled(format!(" {} ", step_title(ctx)), t.bold()));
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
                let img_w = if extra.is_some() {
                    (body.height * 2).min(body.width)
                } else {
                    body.height * 2
                };
                let [img, info] =
                    Layout::horizontal([Constraint::Length(img_w), Constraint::Fill(1)])
                        .areas(body);
                let info = extra.unwrap_or(info);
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
                lines.extend(suitability_lines(ctx));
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
            Screen::Calibrate => draw_calibration(f, body, ctx, extra),
            Screen::Practice | Screen::Trial => draw_task(f, body, ctx, extra),
            Screen::Over => {
                // The prompt ("The session is complete.") is above already;
                // then the results, as `smg demo` prints them (item 16).
                let mut lines = Vec::new();
                if let Some(d) = &ctx.snap.session_dir {
                    lines.push(Line::raw(format!("Files: {d}")));
                }
                lines.push(Line::raw("Press q to leave."));
                let [files, results] =
                    Layout::vertical([Constraint::Length(lines.len() as u16), Constraint::Fill(1)])
                        .areas(body);
                f.render_widget(Paragraph::new(lines), files);
                super::widgets::draw_session_results(f, results, &ctx.snap.trials, t);
            }
        }
    }
}

/// The step as people name it: what is done, where, which trial of how
/// many, which run; never the plan's internal step id (issue #15 item 8).
/// Placement and motion come from the engine's trial id of the step
/// ([`crate::session::engine::View::combination`]), as in `trials.csv`.
pub fn step_title(ctx: &Ctx) -> String {
    let view = &ctx.snap.view;
    let Some(step) = view.step.as_ref() else {
        return "Session over".into();
    };
    let plan = ctx.protocol.plan();
    let combination = view.combination.as_ref().map(|c| c.title());
    let place = || {
        step.placement
            .as_deref()
            .and_then(|id| ctx.protocol.placement(id))
            .map(|p| format!("{} ({})", p.id, p.location))
    };
    // Trial n of N within the placement–motion combination.
    let of_n = || -> Option<String> {
        let n = step.trial?;
        let total = plan
            .iter()
            .filter(|s| {
                matches!(s.kind, PlanKind::Trial { .. })
                    && s.placement == step.placement
                    && s.motion == step.motion
            })
            .count();
        Some(format!("trial {n} of {total}"))
    };
    let run = view.running.as_ref().map(|(_, r)| format!("run {r}"));
    let join = |parts: Vec<Option<String>>| -> String {
        parts.into_iter().flatten().collect::<Vec<_>>().join(" · ")
    };
    match &step.kind {
        PlanKind::Consent => "Consent".into(),
        PlanKind::Intake => "Intake".into(),
        PlanKind::Survey { instrument } => {
            let name = ctx
                .protocol
                .instrument(instrument)
                .map_or_else(|| instrument.clone(), |i| i.title.clone());
            join(vec![Some(format!("Survey: {name}")), place()])
        }
        PlanKind::Attach => join(vec![Some("Attach the probe".into()), place()]),
        PlanKind::ChooseMotion { .. } => join(vec![Some("Choose the motion".into()), place()]),
        PlanKind::ChoosePlacement2d { .. } => "Choose the 2-DOF placement".into(),
        PlanKind::Calibrate { .. } => join(vec![Some("Calibrate".into()), combination, of_n()]),
        PlanKind::Calibrate2d { .. } => join(vec![Some("Calibrate 2-DOF".into()), combination]),
        PlanKind::Practice { .. } => join(vec![Some("Practice".into()), combination, of_n()]),
        PlanKind::Practice2d { .. } => join(vec![Some("Practice 2-DOF".into()), combination]),
        PlanKind::Trial { .. } => join(vec![Some("Trial".into()), combination, of_n(), run]),
        PlanKind::Task2d { task, .. } => {
            let tasks = ctx
                .protocol
                .two_dof()
                .map(|d| d.tasks.as_slice())
                .unwrap_or(&[]);
            let n = tasks.iter().position(|k| &k.id == task).map(|i| i + 1);
            let task_of = n.map(|n| format!("task {n} of {}", tasks.len()));
            join(vec![
                Some("2-DOF task".into()),
                combination.or_else(|| Some(task.clone())),
                task_of,
                run,
            ])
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

/// The placement's suitability readout (issue 20): the verdict with its
/// one reason, then the figures it rests on; while it is being measured,
/// what to ask of the participant.
fn suitability_lines(ctx: &Ctx) -> Vec<Line<'static>> {
    let t = ctx.theme;
    let Some(r) = &ctx.snap.tracker.suitability else {
        return vec![Line::styled(
            "suitability: measuring… ask for the motion a few times",
            t.dim(),
        )];
    };
    use crate::tracking::suitability::Verdict;
    let style = match r.verdict {
        Verdict::Good => t.ok(),
        Verdict::Marginal => t.key(),
        Verdict::Poor => t.error(),
    };
    let mut head = vec![
        Span::raw("suitability: "),
        Span::styled(r.verdict.to_string().to_uppercase(), style),
    ];
    if r.reason.is_some() {
        head.push(Span::styled(format!(" · {}", r.advice()), style));
    }
    let mut figures = format!(
        "{} of {} points trackable · corners {:.1} · motion {:.1} px · SNR {:.0} · \
         together {:.2} · sliding {:.0} %",
        r.points_trackable,
        r.points_selected,
        r.corner_quality,
        r.amplitude_px,
        r.snr,
        r.coherence,
        100.0 * r.sliding_share
    );
    if let Some(sep) = r.separability {
        figures.push_str(&format!(" · 2 motions apart {sep:.2}"));
    }
    vec![Line::from(head), Line::styled(figures, t.dim())]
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

fn draw_calibration(f: &mut Frame, area: Rect, ctx: &Ctx, extra: Option<Rect>) {
    let t = ctx.theme;
    let view = &ctx.snap.view;
    let Display::Calibration {
        awaiting,
        points,
        qualifying,
        calib2d,
        hold,
    } = &view.display
    else {
        return;
    };
    let kind = view.step.as_ref().map(|s| &s.kind);
    let (two_dof, fraction) = kind
        .and_then(|k| k.orthogonality())
        .map_or((false, 0.0), |(_, fraction)| (true, fraction));
    let poses = kind
        .and_then(|k| k.calibration())
        .map_or_else(Vec::new, |(poses, _)| poses.to_vec());
    let img_w = match extra {
        Some(_) => (area.height * 2).min(area.width),
        None => (area.height * 2).min(area.width / 2),
    };
    let [img, info] =
        Layout::horizontal([Constraint::Length(img_w), Constraint::Fill(1)]).areas(area);
    let info = extra.unwrap_or(info);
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
    lines.extend(suitability_lines(ctx));
    if !two_dof {
        lines.push(Line::raw(match updown_px(points) {
            Some(px) => format!("up–down displacement: {px:.1} px"),
            None => "up–down displacement: once up and down are captured".into(),
        }));
    }
    // The paper's criterion, which the protocol's guidance names (the
    // joint mapping keeps no point out for its angle: the figures under it
    // say how it would do).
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
    if let Some(c) = calib2d {
        lines.extend(calib2d_lines(c, &t));
    }
    if let Some((used, max)) = recalibrations(&view.prompt.status) {
        lines.push(Line::raw(format!("recalibrations: {used} of {max}")));
    }
    f.render_widget(Paragraph::new(lines).wrap(Wrap { trim: true }), info);
}

/// The 2-DOF calibration's live figures: the conditioning, the cursor at
/// each pose if the calibration were finished now (ideal corners: neutral
/// bottom left, up top left, right bottom right), then the current frame's
/// cursor and fit residual, or why it would be refused.
fn calib2d_lines(c: &Calib2dPreview, t: &super::style::Theme) -> Vec<Line<'static>> {
    let mut lines = Vec::new();
    let name = match c.mapping {
        TwoDofMapping::Joint => "joint",
        TwoDofMapping::Paper => "paper",
    };
    lines.push(Line::from(match c.angle_deg {
        Some(a) => vec![
            Span::raw(format!("{name} mapping: ")),
            Span::styled(
                format!("up, right {a:.0}° apart ({:.0}° needed)", c.min_angle_deg),
                if a >= c.min_angle_deg {
                    t.ok()
                } else {
                    t.error()
                },
            ),
        ],
        None => vec![Span::styled(
            format!("{name} mapping: the right motion has not moved the points yet"),
            t.error(),
        )],
    }));
    let when = if c.right_is_live {
        "if captured now"
    } else {
        "calibrated"
    };
    if let Some(why) = &c.refusal {
        lines.push(Line::styled(format!("{when}: refused: {why}"), t.error()));
        return lines;
    }
    // Ideal corners: neutral bottom left, up top left, right bottom right.
    let ideal = [(0.0, 1.0), (0.0, 0.0), (1.0, 1.0)];
    let mut spans = vec![Span::raw(format!("x, y {when}: "))];
    for (k, (pose, at)) in ["neutral", "up", "right"]
        .iter()
        .zip(&c.at_poses)
        .enumerate()
    {
        let (text, style) = match at {
            Some((x, y)) => {
                let off = (x - ideal[k].0).abs().max((y - ideal[k].1).abs());
                (
                    format!("{pose} {} {}", fig2(*x), fig2(*y)),
                    if off <= 0.05 { t.ok() } else { t.error() },
                )
            }
            None => (format!("{pose} —"), t.error()),
        };
        if k > 0 {
            spans.push(Span::raw(" · "));
        }
        spans.push(Span::styled(text, style));
    }
    lines.push(Line::from(spans));
    if let Some((x, y)) = c.now {
        let residual = c.residual.map_or_else(String::new, |r| {
            format!(" · fit residual {:.1} % of the up motion", r * 100.0)
        });
        lines.push(Line::raw(format!(
            "now: x, y {} {}{residual}",
            fig2(x),
            fig2(y)
        )));
    }
    lines
}

/// A cursor coordinate to two places, without a "-0.00".
fn fig2(v: f64) -> String {
    let v = if v.abs() < 0.005 { 0.0 } else { v };
    format!("{v:.2}")
}

/// Practice and trials: the investigator's own view of the participant's
/// screen, the countdown gauge, the figures and, while a trial runs, the
/// live trace of target and cursor. `extra` (the wide layout's room under
/// the overview) takes the trace, so the screen gets half the width.
fn draw_task(f: &mut Frame, area: Rect, ctx: &Ctx, extra: Option<Rect>) {
    let t = ctx.theme;
    let view = &ctx.snap.view;
    let screen_w = if extra.is_some() {
        area.width / 2
    } else {
        (area.width / 3).max(12)
    };
    let [screen, info] =
        Layout::horizontal([Constraint::Length(screen_w), Constraint::Fill(1)]).areas(area);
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
    let mut lines = Vec::new();
    let running = ctx.snap.trials.running.as_ref();
    if let Some(r) = running {
        let fig = |v: Option<f64>| v.map_or_else(|| "—".into(), super::widgets::percent);
        lines.push(Line::raw(format!(
            "run {} · frames {} · error {} · RMSE {} (of the screen)",
            r.run,
            r.frames,
            fig(r.mae),
            fig(r.rmse)
        )));
    }
    let cursor = match &view.display {
        Display::Task1d { cursor_y, .. } => Some(format!(
            "cursor y {}",
            cursor_y.map_or_else(|| "—".into(), |v| format!("{v:.2}"))
        )),
        Display::Task2d { cursor, .. } => Some(format!(
            "cursor x, y {}",
            cursor.map_or_else(|| "—".into(), |(x, y)| format!("{x:.2}, {y:.2}"))
        )),
        _ => None,
    };
    let mut tracked = tracked_line(ctx);
    if let Some(c) = cursor {
        tracked.spans.insert(0, Span::raw(format!("{c} · ")));
    }
    lines.push(tracked);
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
    let text_h: u16 = lines
        .iter()
        .map(|l| wrapped_height(&l.to_string(), info.width))
        .sum();
    let trace_here = running.is_some() && extra.is_none();
    let [gauge, figures, trace] = Layout::vertical([
        Constraint::Length(3),
        if trace_here {
            Constraint::Length(text_h)
        } else {
            Constraint::Fill(1)
        },
        Constraint::Fill(1),
    ])
    .areas(info);
    if let Some(r) = running {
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
        let trace_area = extra.unwrap_or(trace);
        super::widgets::draw_live_trace(f, trace_area, r, t);
    } else {
        // Practice ("practising: 3 of 5 s; ends by itself in 2 s") and
        // the trial's countdown, warned in colour before the end.
        let status = view.prompt.status.clone();
        let style = if status.contains("ends by itself") {
            t.key()
        } else {
            ratatui::style::Style::new()
        };
        f.render_widget(
            Paragraph::new(Span::styled(status, style))
                .block(Block::default().borders(Borders::ALL)),
            gauge,
        );
    }
    f.render_widget(Paragraph::new(lines).wrap(Wrap { trim: true }), figures);
}

/// Seconds of the current trial step.
fn trial_length(ctx: &Ctx) -> f64 {
    ctx.snap
        .view
        .step
        .as_ref()
        .map_or(0.0, |s| ctx.protocol.trial_length_s(&s.kind))
}

pub fn is_trial_running(ctx: &Ctx) -> bool {
    trial_running(ctx)
}
