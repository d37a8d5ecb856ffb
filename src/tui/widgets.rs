//! Drawing pieces of the investigator's UI that are not components: the
//! ultrasound preview in half-block cells with the figure-2 point colours,
//! the investigator's own cursor/target view, the after-trial chart and
//! per-segment table, and the placement overview. Pure functions of what
//! they are given; no keys, no state.

use ratatui::buffer::Buffer;
use ratatui::layout::{Constraint, Rect};
use ratatui::style::{Color, Style};
use ratatui::symbols;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Borders, Chart, Dataset, GraphType, Paragraph, Row, Table};
use ratatui::Frame;

use super::backend::{FinishedTrial, Preview, Snapshot};
use super::style::{point_char, point_colour, Theme};
use crate::protocol::{PlanKind, Protocol, StepRole};
use crate::session::engine::{DisplayPoint, PointColour, TrialId};
use crate::session::records::TrialStatus;

/// Gray levels as characters, for NO_COLOR.
const RAMP: &[u8] = b" .:-=+*#%@";

/// Draws `preview` into `area` (square pixels: a cell is one pixel wide and
/// two tall), with `points` (working px) on top.
pub fn draw_preview(
    buf: &mut Buffer,
    area: Rect,
    preview: &Preview,
    points: &[DisplayPoint],
    theme: Theme,
) {
    if area.width == 0 || area.height == 0 || preview.width == 0 || preview.height == 0 {
        return;
    }
    // Fit the image: `cols` cells wide, `rows * 2` pixel rows tall.
    let scale = (area.width as f64 / preview.width as f64)
        .min(area.height as f64 * 2.0 / preview.height as f64);
    let cols = ((preview.width as f64 * scale) as u16).max(1);
    let rows = ((preview.height as f64 * scale / 2.0) as u16).max(1);
    let px = |x: u16, y2: u16| -> u8 {
        let sx = ((x as f64 / scale) as usize).min(preview.width - 1);
        let sy = ((y2 as f64 / scale) as usize).min(preview.height - 1);
        preview.pixels[sy * preview.width + sx]
    };
    // Point colours per half cell.
    let mut marks: Vec<(u16, u16, PointColour)> = Vec::new();
    // A lost point's position means nothing: it is counted, not drawn.
    for p in points.iter().filter(|p| p.colour != PointColour::Lost) {
        let x = p.x * preview.scale * scale;
        let y = p.y * preview.scale * scale;
        if x >= 0.0 && y >= 0.0 && (x as u16) < cols && (y as u16) < rows * 2 {
            marks.push((x as u16, y as u16, p.colour));
        }
    }
    let mark = |x: u16, y2: u16| {
        marks
            .iter()
            .rev()
            .find(|m| m.0 == x && m.1 == y2)
            .map(|m| m.2)
    };
    for cy in 0..rows.min(area.height) {
        for cx in 0..cols.min(area.width) {
            let cell = &mut buf[(area.x + cx, area.y + cy)];
            let (top, bottom) = (2 * cy, 2 * cy + 1);
            if theme.color {
                let g = |v: u8| Color::Rgb(v, v, v);
                let fg = mark(cx, top).map_or(g(px(cx, top)), point_colour);
                let bg = mark(cx, bottom).map_or(g(px(cx, bottom)), point_colour);
                cell.set_symbol("▀").set_style(Style::new().fg(fg).bg(bg));
            } else {
                // A point's letter in a reversed, bold cell: the texture's
                // characters never hide it (issue #15 item 15).
                let (ch, style) = match mark(cx, top).or(mark(cx, bottom)) {
                    Some(c) => (point_char(c), theme.point_mark()),
                    None => {
                        let v = (px(cx, top) as usize + px(cx, bottom) as usize) / 2;
                        (RAMP[v * (RAMP.len() - 1) / 255] as char, Style::new())
                    }
                };
                cell.set_char(ch).set_style(style);
            }
        }
    }
}

/// The legend of the point colours (or letters, without colour).
pub fn point_legend(theme: Theme, two_dof: bool) -> Line<'static> {
    use crate::protocol::Pose;
    let mut items = vec![
        (PointColour::Captured(Pose::Neutral), "neutral"),
        (PointColour::Captured(Pose::Up), "up"),
    ];
    if two_dof {
        items.push((PointColour::Qualifying, "ortho"));
        items.push((PointColour::NotQualifying, "not"));
    } else {
        items.push((PointColour::Captured(Pose::Down), "down"));
    }
    items.push((PointColour::Live, "current"));
    let mut spans = Vec::new();
    for (c, name) in items {
        if theme.color {
            spans.push(Span::styled("■", Style::new().fg(point_colour(c))));
        } else {
            spans.push(Span::raw(point_char(c).to_string()));
        }
        spans.push(Span::raw(format!(" {name} ")));
    }
    Line::from(spans)
}

/// A 1-D view for the investigator: a column with the target (◆) and the
/// cursor (●) at their screen fractions (0 at the top).
pub fn draw_column(
    f: &mut Frame,
    area: Rect,
    target: Option<f64>,
    cursor: Option<f64>,
    theme: Theme,
) {
    let block = Block::default().borders(Borders::ALL).title(" screen ");
    let inner = block.inner(area);
    f.render_widget(block, area);
    if inner.height == 0 || inner.width == 0 {
        return;
    }
    let row = |v: f64| ((v.clamp(0.0, 1.0) * (inner.height - 1) as f64).round()) as u16;
    let buf = f.buffer_mut();
    let mid = inner.x + inner.width / 2;
    if let Some(t) = target {
        let y = inner.y + row(t);
        for x in inner.x..inner.x + inner.width {
            buf[(x, y)].set_char('─').set_style(theme.target());
        }
        buf[(mid.saturating_sub(1).max(inner.x), y)]
            .set_char('◆')
            .set_style(theme.target());
    }
    if let Some(c) = cursor {
        let y = inner.y + row(c);
        buf[((mid + 1).min(inner.x + inner.width - 1), y)]
            .set_char('●')
            .set_style(theme.cursor());
    }
}

/// A 2-D view: target ◆ and cursor ● in a box (x right, y down).
pub fn draw_plane(
    f: &mut Frame,
    area: Rect,
    target: Option<(f64, f64)>,
    cursor: Option<(f64, f64)>,
    path: &[(f64, f64)],
    theme: Theme,
) {
    let block = Block::default().borders(Borders::ALL).title(" screen ");
    let inner = block.inner(area);
    f.render_widget(block, area);
    if inner.height == 0 || inner.width == 0 {
        return;
    }
    let at = |(x, y): (f64, f64)| {
        (
            inner.x + (x.clamp(0.0, 1.0) * (inner.width - 1) as f64).round() as u16,
            inner.y + (y.clamp(0.0, 1.0) * (inner.height - 1) as f64).round() as u16,
        )
    };
    let buf = f.buffer_mut();
    for w in path.windows(2) {
        for k in 0..=20 {
            let u = k as f64 / 20.0;
            let p = (
                w[0].0 + (w[1].0 - w[0].0) * u,
                w[0].1 + (w[1].1 - w[0].1) * u,
            );
            buf[at(p)].set_char('·').set_style(theme.dim());
        }
    }
    if let Some(t) = target {
        buf[at(t)].set_char('◆').set_style(theme.target());
    }
    if let Some(c) = cursor {
        buf[at(c)].set_char('●').set_style(theme.cursor());
    }
}

/// Target and cursor over time (1-D: y against t; 2-D: the path in x, y),
/// and the error of each segment.
pub fn draw_trial_result(f: &mut Frame, area: Rect, trial: &FinishedTrial, theme: Theme) {
    let s = &trial.summary;
    let two_d = s.id.task.is_some();
    type Trace = Vec<(f64, f64)>;
    let (target, cursor): (Trace, Trace) = if two_d {
        (
            trial
                .trace
                .iter()
                .filter_map(|r| Some((r.target_x?, 1.0 - r.target_y?)))
                .collect(),
            trial
                .trace
                .iter()
                .filter_map(|r| Some((r.cursor_x?, 1.0 - r.cursor_y?)))
                .collect(),
        )
    } else {
        (
            trial
                .trace
                .iter()
                .filter_map(|r| Some((r.t_s, 1.0 - r.target_y?)))
                .collect(),
            trial
                .trace
                .iter()
                .filter_map(|r| Some((r.t_s, 1.0 - r.cursor_y?)))
                .collect(),
        )
    };
    let x_max = if two_d {
        1.0
    } else {
        (s.end_t_s - s.start_t_s).max(1.0)
    };
    let style = |st: Style, c: Color| if theme.color { st.fg(c) } else { st };
    let datasets = vec![
        Dataset::default()
            .name("target")
            .marker(symbols::Marker::Braille)
            .graph_type(GraphType::Line)
            .style(style(Style::new(), Color::Yellow))
            .data(&target),
        Dataset::default()
            .name("cursor")
            .marker(if theme.color {
                symbols::Marker::Braille
            } else {
                symbols::Marker::Dot
            })
            .graph_type(GraphType::Scatter)
            .style(style(Style::new(), Color::Cyan))
            .data(&cursor),
    ];
    let rows_n = s
        .errors
        .as_ref()
        .map_or(0, |e| if two_d { 0 } else { e.segments.len() }) as u16
        + 3;
    let [chart_area, table_area] = ratatui::layout::Layout::vertical([
        Constraint::Min(6),
        Constraint::Length(rows_n.min(area.height / 2)),
    ])
    .areas(area);
    let chart = Chart::new(datasets)
        .block(Block::default().borders(Borders::ALL).title(format!(
            " {}{} · run {} — {} ",
            trial_name(&s.id),
            s.trial_of
                .map(|(n, total)| format!(" · trial {n} of {total}"))
                .unwrap_or_default(),
            s.run,
            status_word(s.status)
        )))
        .x_axis(
            Axis::default()
                .title(if two_d { "x" } else { "s" })
                .bounds([0.0, x_max])
                .labels(if two_d {
                    vec!["0".to_string(), "1".to_string()]
                } else {
                    vec!["0".to_string(), format!("{x_max:.0}")]
                }),
        )
        .y_axis(
            Axis::default()
                .bounds([0.0, 1.0])
                .labels(vec!["bottom".to_string(), "top".to_string()]),
        );
    f.render_widget(chart, chart_area);
    let mut rows = Vec::new();
    if let Some(e) = &s.errors {
        let fmt = |st: &Option<crate::session::metrics::ErrorStats>| match st {
            Some(st) => (percent(st.mae), percent(st.rmse)),
            None => ("—".into(), "—".into()),
        };
        let (m, r) = fmt(&e.overall);
        rows.push(Row::new(vec!["overall".to_string(), m, r]).style(theme.bold()));
        // The segments are the 1-D trajectory's; a 2-D task has none.
        for seg in e.segments.iter().filter(|_| !two_d) {
            let (m, r) = fmt(&seg.stats);
            rows.push(Row::new(vec![seg.name.clone(), m, r]));
        }
    } else {
        rows.push(Row::new(vec![
            "interrupted".to_string(),
            "no figures".into(),
            s.reason.clone(),
        ]));
    }
    let table = Table::new(
        rows,
        [
            Constraint::Length(14),
            Constraint::Length(12),
            Constraint::Fill(1),
        ],
    )
    .header(Row::new(vec!["segment", "mean abs err", "RMSE (% of screen)"]).style(theme.dim()))
    .block(
        Block::default()
            .borders(Borders::TOP)
            .title(match s.updown_distance_px {
                _ if two_d => " error over the task ".to_string(),
                Some(px) => format!(" error per segment · up–down {px:.1} px "),
                None => " error per segment ".to_string(),
            }),
    );
    f.render_widget(table, table_area);
}

/// A trial as people name it: the engine's [`TrialId::title`].
pub fn trial_name(id: &TrialId) -> String {
    id.title()
}

fn status_word(s: TrialStatus) -> &'static str {
    match s {
        TrialStatus::Complete => "complete",
        TrialStatus::Interrupted => "interrupted",
        TrialStatus::NotViable => "not viable",
        TrialStatus::Skipped => "skipped",
    }
}

/// One row of the placement overview.
#[derive(Debug, Clone, PartialEq)]
pub struct OverviewRow {
    pub placement: String,
    pub motion: String,
    pub status: String,
    pub here: bool,
}

/// Every placement × motion (and 2-DOF task) of the plan with its status.
pub fn overview_rows(protocol: &Protocol, snap: &Snapshot) -> Vec<OverviewRow> {
    let plan = protocol.plan();
    let here = snap.view.prompt.step_index;
    // Each row's trial id (the engine's own, `TrialId::of_step`) and what
    // the table shows (placement and motion ids, or "2-DOF" and the task),
    // in plan order, with their steps. The 2-DOF choice, calibration and
    // practice count with the first task.
    let first_task = plan.iter().find(|s| s.kind.task_2d().is_some());
    type Keyed = (TrialId, (String, String), Vec<usize>);
    let mut keys: Vec<Keyed> = Vec::new();
    for s in &plan {
        let (key, shown) = match &s.kind {
            PlanKind::Attach
            | PlanKind::ChooseMotion { .. }
            | PlanKind::Calibrate { .. }
            | PlanKind::Practice { .. }
            | PlanKind::Trial { .. } => match (&s.placement, s.motion) {
                (Some(p), Some(m)) => (TrialId::of_step(s, None), (p.clone(), m.id().to_string())),
                (None, _) | (_, None) => continue,
            },
            PlanKind::ChoosePlacement2d { .. }
            | PlanKind::Calibrate2d { .. }
            | PlanKind::Practice2d { .. }
            | PlanKind::Task2d { .. } => {
                let task_step = if s.kind.task_2d().is_some() {
                    s
                } else {
                    match first_task {
                        Some(t) => t,
                        None => continue,
                    }
                };
                let task = task_step.kind.task_2d().unwrap_or_default().to_string();
                (
                    TrialId::of_step(task_step, None),
                    ("2-DOF".to_string(), task),
                )
            }
            PlanKind::Consent | PlanKind::Intake | PlanKind::Survey { .. } => continue,
        };
        match keys.iter_mut().find(|k| k.0 == key) {
            Some(k) => k.2.push(s.index),
            None => keys.push((key, shown, vec![s.index])),
        }
    }
    let log = &snap.trials;
    keys.into_iter()
        .map(|(key, (placement, motion), steps)| {
            let is_2d = key.is_two_dof();
            let matches = |id: &TrialId| {
                if is_2d {
                    id.task == key.task
                } else {
                    id.placement == key.placement && id.motion == key.motion
                }
            };
            let trials_total = steps
                .iter()
                .filter(|&&i| plan[i].kind.role() == StepRole::Trial)
                .count();
            let done: Vec<&FinishedTrial> = log
                .finished
                .iter()
                .filter(|t| matches(&t.summary.id) && t.summary.status == TrialStatus::Complete)
                .collect();
            let interrupted = log
                .finished
                .iter()
                .any(|t| matches(&t.summary.id) && t.summary.status == TrialStatus::Interrupted);
            let not_viable =
                log.not_viable.iter().find(
                    |(id, _)| {
                        if is_2d {
                            id.is_two_dof()
                        } else {
                            matches(id)
                        }
                    },
                );
            let last = *steps.last().unwrap_or(&0);
            let is_here = here.is_some_and(|h| steps.first().is_some_and(|&a| a <= h) && h <= last);
            let past = here.is_none_or(|h| h > last);
            let status = if let Some((_, why)) = not_viable {
                format!("not viable ({why})")
            } else if !done.is_empty() {
                let maes: Vec<f64> = done
                    .iter()
                    .filter_map(|t| t.summary.errors.as_ref()?.overall.as_ref().map(|e| e.mae))
                    .collect();
                let mae = if maes.is_empty() {
                    "—".to_string()
                } else {
                    percent(maes.iter().sum::<f64>() / maes.len() as f64)
                };
                let n = if is_2d {
                    done.len().to_string()
                } else {
                    format!("{}/{}", done.len(), trials_total)
                };
                format!("done {n} · err {mae}")
            } else if interrupted {
                "interrupted, to redo".into()
            } else if past {
                "skipped".into()
            } else {
                "to do".into()
            };
            OverviewRow {
                placement,
                motion,
                status,
                here: is_here,
            }
        })
        .collect()
}

pub fn draw_overview(
    f: &mut Frame,
    area: Rect,
    protocol: &Protocol,
    snap: &Snapshot,
    theme: Theme,
) {
    let rows: Vec<Row> = overview_rows(protocol, snap)
        .into_iter()
        .map(|r| {
            let row = Row::new(vec![
                if r.here {
                    "▶".to_string()
                } else {
                    " ".to_string()
                },
                r.placement,
                r.motion,
                r.status,
            ]);
            if r.here {
                row.style(theme.focus())
            } else {
                row
            }
        })
        .collect();
    let n = protocol.plan().len();
    let title = match snap.view.prompt.step_index {
        Some(i) => format!(" Placements · step {} of {n} ", i + 1),
        None => format!(" Placements · all {n} steps done "),
    };
    let table = Table::new(
        rows,
        [
            Constraint::Length(1),
            Constraint::Length(6),
            Constraint::Length(13),
            Constraint::Fill(1),
        ],
    )
    .header(Row::new(vec!["", "place", "motion", "status"]).style(theme.dim()))
    .block(Block::default().borders(Borders::ALL).title(title));
    f.render_widget(table, area);
}

/// A paragraph that says nothing is there.
pub fn placeholder(text: &str) -> Paragraph<'_> {
    Paragraph::new(text).block(Block::default().borders(Borders::ALL))
}

/// An error as the paper and `smg demo` give it: percent of the screen
/// (errors are fractions of the screen's height or width).
pub fn percent(v: f64) -> String {
    format!("{:.1} %", 100.0 * v)
}

/// One line of the session's results: a placement–motion combination (or
/// a 2-DOF task) with its complete trials' mean errors, or why it has none.
#[derive(Debug, Clone, PartialEq)]
pub struct ResultRow {
    pub what: String,
    /// `2 complete`, `not viable`, `skipped`, `interrupted`.
    pub status: String,
    /// Mean of the complete trials' mean absolute / RMS errors, % of the
    /// screen, as `smg demo` prints them.
    pub mae: Option<f64>,
    pub rmse: Option<f64>,
    /// The reason of a not-viable, skipped or interrupted one.
    pub reason: String,
}

/// The session's results in trial order (issue #15 item 16): the error
/// per placement and motion, then the not-viable and skipped ones.
pub fn session_results(log: &crate::session::trial_log::TrialLog) -> Vec<ResultRow> {
    /// A combination's trials gathered in order: complete ones' (mae,
    /// rmse), how many were interrupted, the first interruption's reason.
    struct Gathered<'a> {
        id: &'a TrialId,
        errors: Vec<(f64, f64)>,
        complete: usize,
        interrupted: usize,
        reason: String,
    }
    let mut gathered: Vec<Gathered> = Vec::new();
    for t in &log.finished {
        let s = &t.summary;
        // Not-viable and skipped ones are listed from their own records below.
        if !matches!(s.status, TrialStatus::Complete | TrialStatus::Interrupted) {
            continue;
        }
        let i = match gathered.iter().position(|g| *g.id == s.id) {
            Some(i) => i,
            None => {
                gathered.push(Gathered {
                    id: &s.id,
                    errors: Vec::new(),
                    complete: 0,
                    interrupted: 0,
                    reason: String::new(),
                });
                gathered.len() - 1
            }
        };
        let g = &mut gathered[i];
        if s.status == TrialStatus::Complete {
            g.complete += 1;
            if let Some(e) = s.errors.as_ref().and_then(|e| e.overall.as_ref()) {
                g.errors.push((e.mae, e.rmse));
            }
        } else {
            g.interrupted += 1;
            if g.reason.is_empty() {
                g.reason = s.reason.clone();
            }
        }
    }
    let mean = |v: &[(f64, f64)], f: fn(&(f64, f64)) -> f64| {
        (!v.is_empty()).then(|| v.iter().map(f).sum::<f64>() / v.len() as f64)
    };
    let mut out: Vec<ResultRow> = gathered
        .into_iter()
        .map(|g| ResultRow {
            what: g.id.title(),
            status: match (g.complete, g.interrupted) {
                (c, 0) => format!("{c} complete"),
                (0, i) => format!("{i} interrupted"),
                (c, i) => format!("{c} complete, {i} interrupted"),
            },
            mae: mean(&g.errors, |e| e.0),
            rmse: mean(&g.errors, |e| e.1),
            reason: g.reason,
        })
        .collect();
    for (id, why) in &log.not_viable {
        out.push(ResultRow {
            what: id.title(),
            status: "not viable".into(),
            mae: None,
            rmse: None,
            reason: why.clone(),
        });
    }
    for (id, why) in &log.skipped {
        out.push(ResultRow {
            what: id.title(),
            status: "skipped".into(),
            mae: None,
            rmse: None,
            reason: why.clone(),
        });
    }
    out
}

/// The session's results as a table (the end screen).
pub fn draw_session_results(
    f: &mut Frame,
    area: Rect,
    log: &crate::session::trial_log::TrialLog,
    theme: Theme,
) {
    let fig = |v: Option<f64>| v.map_or_else(|| "—".to_string(), percent);
    let rows: Vec<Row> = session_results(log)
        .into_iter()
        .map(|r| {
            let style = if r.mae.is_some() {
                Style::new()
            } else {
                theme.dim()
            };
            Row::new(vec![r.what, r.status, fig(r.mae), fig(r.rmse), r.reason]).style(style)
        })
        .collect();
    let empty = rows.is_empty();
    let table = Table::new(
        rows,
        [
            Constraint::Length(24),
            Constraint::Length(12),
            Constraint::Length(8),
            Constraint::Length(8),
            Constraint::Fill(1),
        ],
    )
    .header(Row::new(vec!["placement, motion", "trials", "mae", "rmse", "why"]).style(theme.dim()))
    .block(
        Block::default()
            .borders(Borders::TOP)
            .title(" results · error in % of the screen "),
    );
    if empty {
        f.render_widget(
            Paragraph::new("No trials were run.")
                .block(Block::default().borders(Borders::TOP).title(" results ")),
            area,
        );
    } else {
        f.render_widget(table, area);
    }
}

/// Seconds of the live trace during a trial.
pub const LIVE_TRACE_S: f64 = 8.0;

/// The running trial's target and cursor over its last [`LIVE_TRACE_S`]
/// seconds (issue #15 item 11): 1-D as height against time, 2-D as the
/// two coordinates' paths in the plane. What the participant does, beside
/// the countdown.
pub fn draw_live_trace(
    f: &mut Frame,
    area: Rect,
    running: &crate::session::trial_log::RunningTrial,
    theme: Theme,
) {
    if area.height < 4 || area.width < 12 {
        return;
    }
    let from = running.t_s - LIVE_TRACE_S;
    let recent: Vec<&crate::session::records::FrameRow> =
        running.trace.iter().filter(|r| r.t_s >= from).collect();
    let two_d = running.id.task.is_some();
    type Trace = Vec<(f64, f64)>;
    let (target, cursor): (Trace, Trace) = if two_d {
        (
            recent
                .iter()
                .filter_map(|r| Some((r.target_x?, 1.0 - r.target_y?)))
                .collect(),
            recent
                .iter()
                .filter_map(|r| Some((r.cursor_x?, 1.0 - r.cursor_y?)))
                .collect(),
        )
    } else {
        (
            recent
                .iter()
                .filter_map(|r| Some((r.t_s, 1.0 - r.target_y?)))
                .collect(),
            recent
                .iter()
                .filter_map(|r| Some((r.t_s, 1.0 - r.cursor_y?)))
                .collect(),
        )
    };
    let style = |c: Color| {
        if theme.color {
            Style::new().fg(c)
        } else {
            Style::new()
        }
    };
    let datasets = vec![
        Dataset::default()
            .name("target")
            .marker(symbols::Marker::Braille)
            .graph_type(GraphType::Line)
            .style(style(Color::Yellow))
            .data(&target),
        Dataset::default()
            .name("cursor")
            .marker(if theme.color {
                symbols::Marker::Braille
            } else {
                symbols::Marker::Dot
            })
            .graph_type(GraphType::Scatter)
            .style(style(Color::Cyan))
            .data(&cursor),
    ];
    let x_bounds = if two_d {
        [0.0, 1.0]
    } else {
        [from.max(0.0), from.max(0.0) + LIVE_TRACE_S]
    };
    let title = if two_d {
        format!(" last {LIVE_TRACE_S:.0} s in the plane: target line, cursor dots ")
    } else {
        format!(" last {LIVE_TRACE_S:.0} s: target line, cursor dots ")
    };
    let chart = Chart::new(datasets)
        .block(Block::default().borders(Borders::ALL).title(title))
        .x_axis(Axis::default().bounds(x_bounds))
        .y_axis(Axis::default().bounds([0.0, 1.0]))
        .hidden_legend_constraints((Constraint::Length(0), Constraint::Length(0)));
    f.render_widget(chart, area);
}
