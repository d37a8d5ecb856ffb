//! The session app (the Elm architecture's model): the newest snapshot, the
//! screen of the current step, an optional modal (typed reason, y/n,
//! help, pause, the last trial's result), and the message line. Keys go to
//! the modal, else to the screen, else to the keys every screen has (note,
//! pause, skip, abort, overview, help, quit); whatever handles a key pushes
//! messages, and [`App::update`] is the only place they take effect.
//! [`App::commands`] lists the keys of whoever has the focus: the help bar.

use ratatui::crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Clear, Paragraph, Wrap};
use ratatui::Frame;

use super::backend::{SessionBackend, Snapshot};
use super::component::{
    handles, plain, Command, Component, Ctx, EventState, Keys, Msg, TextPurpose,
};
use super::screens::{is_trial_running, Screen};
use super::style::Theme;
use super::widgets::{draw_overview, draw_trial_result, overview_rows};
use crate::session::engine::{Action, ActionKind};
use crate::session::records::{PAUSE_END, PAUSE_START};

#[derive(Debug, Clone, PartialEq)]
pub enum Modal {
    Text {
        title: String,
        buf: String,
        then: TextPurpose,
    },
    Confirm {
        question: String,
        then: Action,
    },
    Quit,
    Help,
    Paused {
        since_s: f64,
    },
    /// The result of the trial at this index of the finished list.
    Result(usize),
}

pub struct App<B> {
    pub backend: B,
    pub snap: Snapshot,
    pub screen: Screen,
    /// The step the screen was built for.
    screen_step: Option<String>,
    pub modal: Option<Modal>,
    pub overview: bool,
    pub message: Option<(bool, String)>,
    pub theme: Theme,
    pub quit: bool,
    /// Finished trials already shown.
    results_seen: usize,
    /// The participant label, for the title.
    pub participant: String,
    /// The cohort given at setup, offered as the intake's answer.
    pub cohort: Option<String>,
    /// A simulated session (`smg demo`): the header says so and the quit
    /// dialog names `smg demo --resume`.
    pub simulated: bool,
}

impl<B: Clone> Clone for App<B> {
    fn clone(&self) -> Self {
        App {
            backend: self.backend.clone(),
            snap: self.snap.clone(),
            screen: self.screen.clone(),
            screen_step: self.screen_step.clone(),
            modal: self.modal.clone(),
            overview: self.overview,
            message: self.message.clone(),
            theme: self.theme,
            quit: self.quit,
            results_seen: self.results_seen,
            participant: self.participant.clone(),
            cohort: self.cohort.clone(),
            simulated: self.simulated,
        }
    }
}

impl<B: SessionBackend> App<B> {
    pub fn new(backend: B, participant: &str, cohort: Option<String>, theme: Theme) -> App<B> {
        let snap = backend.snapshot();
        let results_seen = snap.trials.finished.len();
        let mut app = App {
            backend,
            snap,
            screen: Screen::Over,
            screen_step: None,
            modal: None,
            overview: false,
            message: None,
            theme,
            quit: false,
            results_seen,
            participant: participant.to_string(),
            cohort,
            simulated: false,
        };
        app.refresh();
        app.screen_step = Some("(none)".into());
        app.sync_screen();
        app
    }

    fn ctx(&self) -> Ctx<'_> {
        Ctx {
            snap: &self.snap,
            protocol: self.backend.protocol(),
            theme: self.theme,
        }
    }

    /// Reads a new snapshot: call after the backend moved on (ticks).
    pub fn refresh(&mut self) {
        self.backend.poll();
        self.snap = self.backend.snapshot();
        self.sync_screen();
        let n = self.snap.trials.finished.len();
        if n > self.results_seen {
            self.results_seen = n;
            // A newer result replaces an older one still shown: only the
            // newest trial keeps its trace, so the older chart would be empty.
            if matches!(self.modal, None | Some(Modal::Result(_))) {
                self.modal = Some(Modal::Result(n - 1));
            }
        }
    }

    fn sync_screen(&mut self) {
        let id = self.snap.view.step.as_ref().map(|s| s.id.clone());
        if id != self.screen_step {
            self.screen = Screen::for_step(self.snap.view.step.as_ref(), &self.ctx());
            if let Screen::Form(form) = &mut self.screen {
                prefill(form, self.cohort.as_deref());
            }
            self.screen_step = id;
        }
    }

    // ------------------------------------------------------------ keys

    /// The keys of whoever has the focus, in the order the bar shows them.
    pub fn commands(&self) -> Vec<Command> {
        match &self.modal {
            Some(m) => modal_commands(m),
            None => {
                let ctx = self.ctx();
                let mut v = self.screen.commands(&ctx);
                v.extend(self.global_commands());
                v
            }
        }
    }

    fn global_commands(&self) -> Vec<Command> {
        let ctx = self.ctx();
        let typing = matches!(&self.screen, Screen::Form(f) if f.commands(&ctx).iter().any(|c| c.keys == Keys::AnyChar));
        if typing {
            return Vec::new();
        }
        let mut v = Vec::new();
        let over = self.snap.view.outcome.is_some();
        if ctx.allows(ActionKind::Note) && !over {
            v.push(Command::char('n', "note"));
        }
        let running = is_trial_running(&ctx);
        if !over && !running {
            v.push(Command::char('p', "pause"));
        }
        if ctx.allows(ActionKind::Skip) {
            v.push(Command::char('s', "skip"));
        }
        if ctx.allows(ActionKind::Abort) && !over {
            v.push(Command::char(
                'a',
                if running {
                    "abort trial"
                } else {
                    "abort session"
                },
            ));
        }
        if self.backend.has_display() {
            v.push(Command::char('D', "restart display"));
        }
        v.push(Command::char(
            'o',
            if self.overview {
                "hide overview"
            } else {
                "overview"
            },
        ));
        v.push(Command::new(
            Keys::Codes(vec![KeyCode::Char('?'), KeyCode::F(1)]),
            "?",
            "help",
        ));
        v.push(Command::char('q', "quit"));
        v
    }

    /// Handles one key: modal, then screen, then the global keys.
    pub fn event(&mut self, key: KeyEvent) -> EventState {
        let mut out = Vec::new();
        let state = if let Some(m) = &mut self.modal {
            modal_event(m, key, &mut out)
        } else {
            let ctx = Ctx {
                snap: &self.snap,
                protocol: self.backend.protocol(),
                theme: self.theme,
            };
            match self.screen.event(key, &ctx, &mut out) {
                EventState::Consumed => EventState::Consumed,
                EventState::NotConsumed => self.global_event(key, &mut out),
            }
        };
        for m in out {
            self.update(m);
        }
        self.publish_draft();
        state
    }

    /// The survey answers as they are entered go to the participant's
    /// display (through the engine's view): sent when the form's draft or
    /// focus differs from what the view shows. Nothing is recorded.
    fn publish_draft(&mut self) {
        let (Screen::Form(form), Some(shown)) = (&self.screen, &self.snap.view.survey) else {
            return;
        };
        let answers = form.answers();
        let focus = form.focused().map(|i| i.id.clone());
        let same_answers = shown.items.iter().all(|it| {
            answers.iter().find(|(k, _)| *k == it.id).map(|(_, v)| v) == it.selected.as_ref()
        });
        let same_focus =
            shown.focus.and_then(|i| shown.items.get(i)).map(|i| &i.id) == focus.as_ref();
        if same_answers && same_focus {
            return;
        }
        // A refusal (not a survey step any more) changes nothing: ignore it.
        let _ = self.backend.send(Action::SurveyDraft { answers, focus });
        self.refresh();
    }

    fn global_event(&mut self, key: KeyEvent, out: &mut Vec<Msg>) -> EventState {
        let Some(code) = plain(&key) else {
            return EventState::NotConsumed;
        };
        if !handles(&self.global_commands(), code) {
            return EventState::NotConsumed;
        }
        let running = is_trial_running(&self.ctx());
        out.push(match code {
            KeyCode::Char('n') => Msg::AskText {
                title: "Note (timestamped into events.csv)".into(),
                then: TextPurpose::Note,
            },
            KeyCode::Char('p') => Msg::TogglePause,
            KeyCode::Char('s') => Msg::AskText {
                title: "Skip: why?".into(),
                then: TextPurpose::Skip {
                    scope: self.skip_scope(),
                },
            },
            KeyCode::Char('a') => Msg::AskText {
                title: if running {
                    "Abort the running trial (it can be redone): why?".into()
                } else {
                    "Abort the whole session: why?".into()
                },
                then: TextPurpose::Abort {
                    trial_running: running,
                },
            },
            KeyCode::Char('o') => Msg::ToggleOverview,
            KeyCode::Char('D') => Msg::RestartDisplay,
            KeyCode::Char('q') => {
                if self.snap.view.outcome.is_some() {
                    Msg::Quit
                } else {
                    Msg::AskQuit
                }
            }
            _ => Msg::ToggleHelp,
        });
        EventState::Consumed
    }

    // ---------------------------------------------------------- update

    pub fn update(&mut self, msg: Msg) {
        match msg {
            Msg::Send(a) => self.send(a),
            Msg::Commit(answers) => {
                // One action for the whole page: a refusal records nothing,
                // so correcting and committing again leaves one row per item.
                match self.backend.send(Action::SurveyAnswers { answers }) {
                    Err(e) => self.message = Some((true, e)),
                    Ok(()) => self.send(Action::Confirm),
                }
                if let Screen::Form(f) = &mut self.screen {
                    f.reopen();
                }
                self.refresh();
            }
            Msg::AskText { title, then } => {
                self.modal = Some(Modal::Text {
                    title,
                    buf: String::new(),
                    then,
                })
            }
            Msg::AskConfirm { question, then } => {
                self.modal = Some(Modal::Confirm { question, then })
            }
            Msg::AskQuit => self.modal = Some(Modal::Quit),
            Msg::Quit => self.quit = true,
            Msg::CloseModal => self.modal = None,
            Msg::TogglePause => match self.modal {
                Some(Modal::Paused { since_s }) => {
                    self.modal = None;
                    let rest = self.snap.view.t_s - since_s;
                    self.send(Action::Note {
                        text: format!("{PAUSE_END} after {rest:.0} s"),
                    });
                }
                _ => {
                    self.send(Action::Note {
                        text: PAUSE_START.into(),
                    });
                    self.modal = Some(Modal::Paused {
                        since_s: self.snap.view.t_s,
                    });
                }
            },
            Msg::ToggleHelp => {
                self.modal = match self.modal {
                    Some(Modal::Help) => None,
                    _ => Some(Modal::Help),
                }
            }
            Msg::ToggleOverview => self.overview = !self.overview,
            Msg::RestartDisplay => {
                self.message = Some(match self.backend.restart_display() {
                    Ok(m) => (false, m),
                    Err(e) => (true, e),
                })
            }
            Msg::Info(s) => self.message = Some((false, s)),
            Msg::Error(s) => self.message = Some((true, s)),
        }
    }

    fn send(&mut self, a: Action) {
        // Success shows as the engine's new status (a note, which changes
        // no status, is confirmed here); a refusal says why.
        let note = match &a {
            Action::Note { text }
                if !text.starts_with(PAUSE_START) && !text.starts_with(PAUSE_END) =>
            {
                Some(text.clone())
            }
            _ => None,
        };
        self.message = match self.backend.send(a) {
            Err(e) => Some((true, e)),
            Ok(()) => note.map(|text| {
                (
                    false,
                    format!(
                        "note saved to events.csv at {} into the session: {text}",
                        clock(self.snap.view.t_s)
                    ),
                )
            }),
        };
        self.refresh();
    }

    /// What a skip here passes over, in words: `this calibration, and the
    /// practice and trial 1 of BIC prescribed that follow`.
    pub fn skip_scope(&self) -> String {
        let v = &self.snap.view;
        let (Some(i), Some(to)) = (v.prompt.step_index, v.skip_to) else {
            return "this step".into();
        };
        let plan = self.backend.protocol().plan();
        let word = |k: &crate::protocol::PlanKind, trial: Option<u32>| -> String {
            use crate::protocol::PlanKind as K;
            match k {
                K::Attach => "the probe's attachment".into(),
                K::ChooseMotion { .. } => "the motion's choice".into(),
                K::ChoosePlacement2d { .. } => "the 2-DOF placement's choice".into(),
                K::Calibrate { .. } | K::Calibrate2d { .. } => "calibration".into(),
                K::Practice { .. } | K::Practice2d { .. } => "practice".into(),
                K::Trial { .. } => match trial {
                    Some(n) => format!("trial {n}"),
                    None => "trial".into(),
                },
                K::Task2d { task, .. } => format!("the {task} task"),
                K::Consent | K::Intake | K::Survey { .. } => k.name().replace('_', " "),
            }
        };
        let Some(cur) = plan.get(i) else {
            return "this step".into();
        };
        let what = v
            .combination
            .as_ref()
            .map(|c| format!(" of {}", c.title()))
            .unwrap_or_default();
        let here = format!("this {}", word(&cur.kind, cur.trial));
        let rest: Vec<String> = plan
            .get(i + 1..to.min(plan.len()))
            .unwrap_or(&[])
            .iter()
            .map(|s| word(&s.kind, s.trial))
            .collect();
        match rest.as_slice() {
            [] => format!("{here}{what}"),
            [one] => format!("{here}, and also the {one}{what} that follows"),
            [init @ .., last] => format!(
                "{here}, and also the {} and {last}{what} that follow",
                init.join(", ")
            ),
        }
    }

    // ------------------------------------------------------------ draw

    pub fn draw(&self, f: &mut Frame) {
        let t = self.theme;
        let area = f.area();
        let help = help_bar(&self.commands(), t, area.width);
        let help_h = help.len().clamp(1, 3) as u16;
        let status_line = self.status_line(area.width);
        let status_h = 1;
        let [title, status, body, message, bar] = Layout::vertical([
            Constraint::Length(1),
            Constraint::Length(status_h),
            Constraint::Fill(1),
            Constraint::Length(1),
            Constraint::Length(help_h),
        ])
        .areas(area);
        f.render_widget(Paragraph::new(self.title_line()).style(t.title()), title);
        f.render_widget(
            Paragraph::new(status_line).wrap(Wrap { trim: true }),
            status,
        );
        let ctx = self.ctx();
        let wide = area.width >= 120;
        if self.overview && !wide {
            draw_overview(f, body, ctx.protocol, &self.snap, t);
        } else if wide {
            // The overview as tall as its rows; under it the screen's
            // figures or live trace, so the preview and the participant's
            // screen can use the main column (issue #15 item 12).
            let [main, side] =
                Layout::horizontal([Constraint::Fill(1), Constraint::Length(54)]).areas(body);
            let ov_h = (overview_rows(ctx.protocol, &self.snap).len() as u16 + 3)
                .min(side.height.saturating_sub(10));
            if self.screen.uses_extra() {
                let [ov, extra] =
                    Layout::vertical([Constraint::Length(ov_h), Constraint::Fill(1)]).areas(side);
                self.screen.draw_in(f, main, &ctx, Some(extra));
                draw_overview(f, ov, ctx.protocol, &self.snap, t);
            } else {
                self.screen.draw(f, main, &ctx);
                draw_overview(f, side, ctx.protocol, &self.snap, t);
            }
        } else {
            self.screen.draw(f, body, &ctx);
        }
        let msg = match &self.message {
            Some((true, m)) => Line::styled(m.clone(), t.error()),
            Some((false, m)) => Line::raw(m.clone()),
            None => match &self.screen {
                Screen::Form(form) => Line::styled(form.status(), t.dim()),
                _ => Line::styled(self.snap.view.prompt.status.clone(), t.dim()),
            },
        };
        f.render_widget(Paragraph::new(msg), message);
        f.render_widget(Paragraph::new(help), bar);
        if let Some(m) = &self.modal {
            self.draw_modal(f, body, m);
        }
    }

    fn title_line(&self) -> String {
        let v = &self.snap.view;
        let n = self.backend.protocol().plan().len();
        let step = match v.prompt.step_index {
            Some(i) => format!("step {}/{n}", i + 1),
            None => "ended".into(),
        };
        let t = v.t_s.max(0.0) as u64;
        format!(
            " {} · sub-{} · {} · {step} · {}:{:02}:{:02}",
            if self.simulated {
                "smg demo · SIMULATED"
            } else {
                "smg run"
            },
            self.participant,
            self.backend.protocol().meta().id,
            t / 3600,
            t / 60 % 60,
            t % 60
        )
    }

    /// Source state, fps, dropped frames, points and the display's state on
    /// one line of `width` columns: in full when it fits, else abbreviated,
    /// the source URI and fault texts cut first (with `…`) so the figures
    /// and both states always show.
    fn status_line(&self, width: u16) -> Line<'static> {
        let t = self.theme;
        let s = &self.snap;
        let drop = s.tracker.dropped_frames;
        let fps = s
            .source
            .fps
            .map(|f| format!(" {f:.0} fps"))
            .unwrap_or_default();
        let pts = (s.tracker.points_tracked, s.tracker.points_total);
        let drop_style = if drop > 0 { t.fault() } else { t.ok() };
        let full = |src: String, disp: String, short: bool| -> Line<'static> {
            let (d, p) = if short {
                ("drop", "pts")
            } else {
                ("dropped", "points")
            };
            Line::from(vec![
                Span::styled(
                    src,
                    if s.source.fault.is_some() {
                        t.fault()
                    } else {
                        t.ok()
                    },
                ),
                Span::raw(fps.clone()),
                Span::raw(" · "),
                Span::styled(format!("{d} {drop}"), drop_style),
                Span::raw(format!(" · {p} {}/{}", pts.0, pts.1)),
                Span::raw(" · "),
                Span::styled(
                    disp,
                    if s.display_fault.is_some() {
                        t.fault()
                    } else {
                        t.ok()
                    },
                ),
            ])
        };
        let src = match &s.source.fault {
            Some(f) => format!("SOURCE FAULT: {f}"),
            None => format!("source {} ok", s.source.uri),
        };
        let disp = match &s.display_fault {
            Some(f) => format!("DISPLAY: {f}"),
            None => "display ok".to_string(),
        };
        let line = full(src, disp, false);
        let w = width as usize;
        if line.width() <= w {
            return line;
        }
        // Abbreviated: the fixed parts first, then what room is left shared
        // by the source's and the display's texts.
        let (src_head, src_tail) = match &s.source.fault {
            Some(f) => ("SOURCE FAULT: ".to_string(), f.clone()),
            None => ("src ok".to_string(), String::new()),
        };
        let (disp_head, disp_tail) = match &s.display_fault {
            Some(f) => ("DISP FAULT: ".to_string(), f.clone()),
            None => ("disp ok".to_string(), String::new()),
        };
        let fixed = full(src_head.clone(), disp_head.clone(), true).width();
        let room = w.saturating_sub(fixed);
        let want = (src_tail.chars().count(), disp_tail.chars().count());
        // The source's fault text first (it says what to fix), then the
        // display's, which keeps at least a few letters.
        let disp_min = want.1.min(12);
        let src_room = want.0.min(room.saturating_sub(disp_min));
        let disp_room = want.1.min(room - src_room);
        let cut = |s: &str, n: usize| -> String {
            if s.chars().count() <= n {
                s.to_string()
            } else if n == 0 {
                String::new()
            } else {
                let mut c: String = s.chars().take(n - 1).collect();
                c.push('…');
                c
            }
        };
        full(
            format!("{src_head}{}", cut(&src_tail, src_room)),
            format!("{disp_head}{}", cut(&disp_tail, disp_room)),
            true,
        )
    }

    fn draw_modal(&self, f: &mut Frame, body: Rect, m: &Modal) {
        let t = self.theme;
        let centered = |w: u16, h: u16| {
            let w = w.min(body.width);
            let h = h.min(body.height);
            Rect::new(
                body.x + (body.width - w) / 2,
                body.y + (body.height - h) / 2,
                w,
                h,
            )
        };
        match m {
            Modal::Result(i) => {
                let area = body;
                f.render_widget(Clear, area);
                if let Some(tr) = self.snap.trials.finished.get(*i) {
                    draw_trial_result(f, area, tr, t);
                }
            }
            Modal::Help => {
                let mut lines = vec![Line::styled("Keys now:", t.bold())];
                let cmds = {
                    let ctx = self.ctx();
                    let mut v = self.screen.commands(&ctx);
                    v.extend(self.global_commands());
                    v
                };
                for c in &cmds {
                    lines.push(Line::from(vec![
                        Span::styled(format!("{:>6}  ", c.key_label), t.key()),
                        Span::raw(c.label.clone()),
                    ]));
                }
                lines.push(Line::raw(
                    "ctrl-c  quit at once (the session stays resumable)",
                ));
                lines.push(Line::styled("Esc or ? closes this help.", t.dim()));
                let area = centered(60, lines.len() as u16 + 2);
                f.render_widget(Clear, area);
                f.render_widget(
                    Paragraph::new(lines)
                        .block(Block::default().borders(Borders::ALL).title(" help ")),
                    area,
                );
            }
            Modal::Text { title, buf, .. } => {
                let area = centered(70, 4);
                f.render_widget(Clear, area);
                f.render_widget(
                    Paragraph::new(format!("{buf}▏"))
                        .wrap(Wrap { trim: false })
                        .block(
                            Block::default()
                                .borders(Borders::ALL)
                                .title(format!(" {title} ")),
                        ),
                    area,
                );
            }
            Modal::Confirm { question, .. } => {
                let h = (question.chars().count() as u16 / 56 + 3).max(5);
                self.question(f, centered(64, h), question)
            }
            Modal::Quit => {
                let q = self.quit_question();
                let h = (q.chars().count() as u16 / 56 + 3).max(5);
                self.question(f, centered(64, h), &q)
            }
            Modal::Paused { since_s } => {
                let area = centered(50, 5);
                f.render_widget(Clear, area);
                f.render_widget(
                    Paragraph::new(vec![
                        Line::styled("PAUSED — rest break", t.bold()),
                        Line::raw(format!(
                            "paused for {} (since {} into the session)",
                            duration(self.snap.view.t_s - since_s),
                            clock(*since_s)
                        )),
                    ])
                    .wrap(Wrap { trim: true })
                    .block(Block::default().borders(Borders::ALL)),
                    area,
                );
            }
        }
    }

    /// The quit dialog's question, with the command that continues this
    /// very session.
    pub fn quit_question(&self) -> String {
        let cmd = if self.simulated {
            "smg demo"
        } else {
            "smg run"
        };
        match &self.snap.session_dir {
            Some(d) => format!(
                "Quit now? Everything so far is saved; continue later with {cmd} --resume {d}"
            ),
            None => format!("Quit now? Everything so far is saved; continue later with {cmd} --resume <the session folder>"),
        }
    }

    fn question(&self, f: &mut Frame, area: Rect, q: &str) {
        f.render_widget(Clear, area);
        f.render_widget(
            Paragraph::new(q.to_string())
                .wrap(Wrap { trim: true })
                .block(Block::default().borders(Borders::ALL).title(" confirm ")),
            area,
        );
    }
}

fn modal_commands(m: &Modal) -> Vec<Command> {
    match m {
        Modal::Text { .. } => vec![
            Command::new(Keys::AnyChar, "type", "text"),
            Command::code(KeyCode::Backspace, "Bksp", "delete"),
            Command::code(KeyCode::Enter, "Enter", "ok"),
            Command::code(KeyCode::Esc, "Esc", "cancel"),
        ],
        Modal::Confirm { .. } | Modal::Quit => vec![
            Command::char('y', "yes"),
            Command::new(
                Keys::Codes(vec![KeyCode::Char('n'), KeyCode::Esc]),
                "n",
                "no",
            ),
        ],
        Modal::Help => vec![Command::new(
            Keys::Codes(vec![KeyCode::Esc, KeyCode::Char('?'), KeyCode::F(1)]),
            "Esc",
            "close help",
        )],
        Modal::Paused { .. } => vec![Command::char('p', "resume")],
        Modal::Result(_) => vec![Command::new(
            Keys::Codes(vec![KeyCode::Enter, KeyCode::Esc]),
            "Enter",
            "continue",
        )],
    }
}

fn modal_event(m: &mut Modal, key: KeyEvent, out: &mut Vec<Msg>) -> EventState {
    let Some(code) = plain(&key) else {
        return EventState::NotConsumed;
    };
    if !handles(&modal_commands(m), code) {
        return EventState::NotConsumed;
    }
    match m {
        Modal::Text { buf, then, .. } => match code {
            KeyCode::Char(c) => buf.push(c),
            KeyCode::Backspace => {
                buf.pop();
            }
            KeyCode::Enter => {
                if buf.trim().is_empty() {
                    out.push(Msg::Error("type something first, or Esc to cancel".into()));
                } else {
                    out.push(Msg::CloseModal);
                    out.push(text_msg(then.clone(), buf.trim().to_string()));
                }
            }
            _ => out.push(Msg::CloseModal),
        },
        Modal::Confirm { then, .. } => {
            out.push(Msg::CloseModal);
            if code == KeyCode::Char('y') {
                out.push(Msg::Send(then.clone()));
            }
        }
        Modal::Quit => {
            out.push(Msg::CloseModal);
            if code == KeyCode::Char('y') {
                out.push(Msg::Quit);
            }
        }
        Modal::Help => out.push(Msg::ToggleHelp),
        Modal::Paused { .. } => out.push(Msg::TogglePause),
        Modal::Result(_) => out.push(Msg::CloseModal),
    }
    EventState::Consumed
}

/// What a typed line turns into.
fn text_msg(then: TextPurpose, text: String) -> Msg {
    match then {
        TextPurpose::Note => Msg::Send(Action::Note { text }),
        // Said before it happens: a skip at a calibration also skips the
        // practice and trial that need it (issue #15 item 9).
        TextPurpose::Skip { scope } => Msg::AskConfirm {
            question: format!("Skip {scope} ({text})?"),
            then: Action::Skip { reason: text },
        },
        TextPurpose::Reject => Msg::Send(Action::RejectCalibration { reason: text }),
        TextPurpose::Choose => Msg::Send(Action::Choose { value: text }),
        TextPurpose::Abort { trial_running } => Msg::AskConfirm {
            question: if trial_running {
                format!(
                    "Abort the running trial ({text})? It is kept as interrupted and can be redone."
                )
            } else {
                format!("Abort the whole session ({text})? This ends it.")
            },
            then: Action::Abort { reason: text },
        },
    }
}

/// The help bar: `key label` pairs, wrapped between pairs to `width`.
pub fn help_bar(cmds: &[Command], t: Theme, width: u16) -> Vec<Line<'static>> {
    let mut lines = Vec::new();
    let mut spans = Vec::new();
    let mut used = 0usize;
    for c in cmds {
        let label = format!(" {}  ", c.label);
        let w = c.key_label.chars().count() + label.chars().count();
        if used > 0 && used + w > width as usize {
            lines.push(Line::from(std::mem::take(&mut spans)));
            used = 0;
        }
        spans.push(Span::styled(c.key_label.clone(), t.key()));
        spans.push(Span::raw(label));
        used += w;
    }
    if !spans.is_empty() {
        lines.push(Line::from(spans));
    }
    lines
}

/// Session time as `m:ss` (`h:mm:ss` from an hour on).
fn clock(t_s: f64) -> String {
    let t = t_s.max(0.0) as u64;
    if t >= 3600 {
        format!("{}:{:02}:{:02}", t / 3600, t / 60 % 60, t % 60)
    } else {
        format!("{}:{:02}", t / 60, t % 60)
    }
}

/// A length of time: `12 s`, `3 min 05 s`.
fn duration(s: f64) -> String {
    let t = s.max(0.0) as u64;
    if t < 60 {
        format!("{t} s")
    } else {
        format!("{} min {:02} s", t / 60, t % 60)
    }
}

/// Intake answers known from the setup form (the cohort).
fn prefill(form: &mut super::forms::Form, cohort: Option<&str>) {
    if let Some(c) = cohort.filter(|c| !c.is_empty()) {
        if form.items.iter().any(|i| i.id == "cohort") {
            form.draft.insert("cohort".into(), c.to_string());
        }
    }
}
