//! The session setup form shown before a session exists: participant label
//! (validated as a BIDS-style label, so no input can name a path outside
//! `sessions/`), cohort, investigator initials, protocol file and frame
//! source. The cohort is picked from the protocol's choices (a digit, or
//! ←/→), the other fields are typed; required fields are marked; ↑/↓ or
//! Tab move; Enter starts once all are valid, else names the field and
//! what it needs, in full (wrapped, never cut). It does not create the session:
//! the caller does, with the values it returns.
//!
//! [`SetupScreen`] is the whole setup: the form, then, for a live source,
//! the source check of `super::source_check` before the values are handed
//! back, so that no session folder is made for a source that fails.

use ratatui::crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::{Constraint, Layout};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Paragraph, Wrap};
use ratatui::Frame;

use super::component::{plain, Command, EventState, Keys};
use super::source_check::{CheckChoice, Finished, SourceCheckScreen};
use super::style::Theme;
use crate::frames::{Roi, SourceUri};
use crate::protocol::{IntakeKind, Protocol};
use crate::session::error_line::one_line;
use crate::session::label::Label;

/// What the form collects.
#[derive(Debug, Clone, PartialEq)]
pub struct SetupValues {
    pub participant: Label,
    pub cohort: String,
    pub investigator: String,
    pub protocol: String,
    pub source: String,
    /// The protocol's `frame_rate_hz` (what a source check expects).
    pub frame_rate_hz: f64,
}

const FIELDS: [&str; 5] = [
    "participant label",
    "cohort",
    "investigator initials",
    "protocol file",
    "source",
];

/// Which setup fields must be filled (all but the cohort when the
/// protocol defines no cohort choice).
const REQUIRED: [bool; 5] = [true, true, true, true, true];

/// The setup field that is picked, not typed, when the protocol lists its
/// choices.
const COHORT: usize = 1;

#[derive(Debug, Clone, PartialEq)]
pub struct SetupForm {
    pub values: [String; 5],
    focus: usize,
    pub error: Option<String>,
    /// The protocol's cohort choices (id, label), read from the protocol
    /// file field; empty when it cannot be read or defines none.
    cohorts: Vec<(String, String)>,
    /// The protocol file `cohorts` was read from.
    cohorts_from: String,
}

/// The intake's cohort choices of the protocol at `path`.
fn cohort_choices(path: &str) -> Vec<(String, String)> {
    Protocol::from_file(path.trim())
        .ok()
        .and_then(|p| {
            p.intake()
                .iter()
                .find(|f| f.id == "cohort")
                .and_then(|f| match &f.kind {
                    IntakeKind::Choice { choices } => Some(
                        choices
                            .iter()
                            .map(|c| (c.id.clone(), c.label.clone()))
                            .collect(),
                    ),
                    _ => None,
                })
        })
        .unwrap_or_default()
}

impl SetupForm {
    pub fn new(participant: &str, protocol: &str, source: &str) -> SetupForm {
        SetupForm {
            values: [
                participant.into(),
                String::new(),
                String::new(),
                protocol.into(),
                source.into(),
            ],
            focus: if participant.is_empty() { 0 } else { 1 },
            error: None,
            cohorts: cohort_choices(protocol),
            cohorts_from: protocol.to_string(),
        }
    }

    /// Whether the focused field is picked from choices, not typed.
    fn picking(&self) -> bool {
        self.focus == COHORT && !self.cohorts.is_empty()
    }

    /// Reads the cohort choices again after the protocol field changed.
    fn sync_cohorts(&mut self) {
        if self.values[3] != self.cohorts_from {
            self.cohorts = cohort_choices(&self.values[3]);
            self.cohorts_from = self.values[3].clone();
        }
    }

    pub fn commands(&self) -> Vec<Command> {
        let n = self.cohorts.len().min(9);
        let entry = if self.picking() {
            vec![
                Command::new(
                    Keys::Codes(
                        (0..n)
                            .map(|i| KeyCode::Char((b'1' + i as u8) as char))
                            .collect(),
                    ),
                    if n > 1 { format!("1-{n}") } else { "1".into() },
                    "pick cohort",
                ),
                Command::new(
                    Keys::Codes(vec![KeyCode::Left, KeyCode::Right]),
                    "←→",
                    "change",
                ),
            ]
        } else {
            vec![
                Command::new(Keys::AnyChar, "type", FIELDS[self.focus]),
                Command::code(KeyCode::Backspace, "Bksp", "delete"),
            ]
        };
        let mut v = entry;
        v.extend([
            Command::new(
                Keys::Codes(vec![KeyCode::Up, KeyCode::Down, KeyCode::Tab]),
                "↑↓",
                "field",
            ),
            Command::code(KeyCode::Enter, "Enter", "start session"),
            Command::code(KeyCode::Esc, "Esc", "leave"),
        ]);
        v
    }

    /// `Some(Ok)` when the form is done, `Some(Err(()))` when left.
    pub fn event(&mut self, key: KeyEvent) -> (EventState, Option<Result<SetupValues, ()>>) {
        let Some(code) = plain(&key) else {
            return (EventState::NotConsumed, None);
        };
        if !super::component::handles(&self.commands(), code) {
            return (EventState::NotConsumed, None);
        }
        match code {
            KeyCode::Char(c) if self.picking() => {
                let i = (c as u8 - b'1') as usize;
                self.values[COHORT] = self.cohorts[i].0.clone();
                self.error = None;
                self.focus += 1;
            }
            KeyCode::Left | KeyCode::Right => {
                let n = self.cohorts.len();
                let at = self.cohorts.iter().position(|c| c.0 == self.values[COHORT]);
                let next = match (at, code == KeyCode::Right) {
                    (None, true) => 0,
                    (None, false) => n - 1,
                    (Some(i), true) => (i + 1) % n,
                    (Some(i), false) => (i + n - 1) % n,
                };
                self.values[COHORT] = self.cohorts[next].0.clone();
            }
            KeyCode::Char(c) => self.values[self.focus].push(c),
            KeyCode::Backspace => {
                self.values[self.focus].pop();
            }
            KeyCode::Up => self.focus = self.focus.saturating_sub(1),
            KeyCode::Down | KeyCode::Tab => self.focus = (self.focus + 1) % FIELDS.len(),
            KeyCode::Enter => match self.validate() {
                Ok(v) => return (EventState::Consumed, Some(Ok(v))),
                Err((field, e)) => {
                    self.focus = field;
                    self.error = Some(e);
                }
            },
            _ => return (EventState::Consumed, Some(Err(()))),
        }
        self.sync_cohorts();
        (EventState::Consumed, None)
    }

    /// The values, or which field is wrong and why.
    pub fn validate(&self) -> Result<SetupValues, (usize, String)> {
        let v = &self.values;
        let participant =
            Label::new(v[0].trim()).map_err(|e| (0, format!("participant label: {e}")))?;
        let protocol = Protocol::from_file(v[3].trim()).map_err(|e| (3, one_line(&e)))?;
        let cohort = v[1].trim().to_string();
        let cohorts: Vec<String> = protocol
            .intake()
            .iter()
            .find(|f| f.id == "cohort")
            .and_then(|f| match &f.kind {
                IntakeKind::Choice { choices } => {
                    Some(choices.iter().map(|c| c.id.clone()).collect())
                }
                _ => None,
            })
            .unwrap_or_default();
        if !cohorts.is_empty() && !cohorts.contains(&cohort) {
            let n = cohorts.len().min(9);
            return Err((
                1,
                format!(
                    "cohort: one of {}; pick it with {}",
                    cohorts.join(", "),
                    if n > 1 { format!("1-{n}") } else { "1".into() }
                ),
            ));
        }
        let investigator = v[2].trim().to_string();
        if investigator.is_empty()
            || investigator.len() > 4
            || !investigator.chars().all(|c| c.is_ascii_alphabetic())
        {
            return Err((2, "investigator initials: 1 to 4 letters".into()));
        }
        if v[4].trim().is_empty() {
            return Err((
                4,
                "source: a URI such as synthetic or igtl://host:18944".into(),
            ));
        }
        Ok(SetupValues {
            participant,
            cohort,
            investigator,
            protocol: v[3].trim().into(),
            source: v[4].trim().into(),
            frame_rate_hz: protocol.frame_rate_hz(),
        })
    }

    pub fn draw(&self, f: &mut Frame, theme: Theme) {
        let area = f.area();
        // The reason is wrapped here, whole: the message area grows to hold
        // it (at least two lines, as before), the form above gives way.
        let reason = self
            .error
            .as_deref()
            .map(|e| wrap(e, area.width as usize))
            .unwrap_or_default();
        let bar_lines = super::app::help_bar(&self.commands(), theme, area.width);
        let [title, body, msg, bar] = Layout::vertical([
            Constraint::Length(1),
            Constraint::Fill(1),
            Constraint::Length((reason.len() as u16).max(2)),
            Constraint::Length(bar_lines.len().max(1) as u16),
        ])
        .areas(area);
        f.render_widget(
            Paragraph::new(" smg run · new session").style(theme.title()),
            title,
        );
        let mut lines = Vec::new();
        for (i, name) in FIELDS.iter().enumerate() {
            let focused = i == self.focus;
            let mark = if REQUIRED[i] && !(i == COHORT && self.cohorts.is_empty()) {
                " *"
            } else {
                ""
            };
            let mut spans = vec![
                Span::raw(if focused { "▶ " } else { "  " }),
                Span::styled(
                    format!("{:<24}", format!("{name}{mark}")),
                    if focused { theme.focus() } else { theme.bold() },
                ),
                Span::raw(" "),
            ];
            if i == COHORT && !self.cohorts.is_empty() {
                // Picked, not typed: the choices with the current one marked.
                for (k, (id, label)) in self.cohorts.iter().take(9).enumerate() {
                    let chosen = self.values[COHORT] == *id;
                    spans.push(Span::styled(
                        format!("{} {label}", k + 1),
                        if chosen { theme.focus() } else { theme.key() },
                    ));
                    spans.push(Span::raw(if chosen { " ✓  " } else { "    " }));
                }
            } else {
                spans.push(Span::styled(
                    format!("{}{}", self.values[i], if focused { "▏" } else { "" }),
                    theme.key(),
                ));
            }
            lines.push(Line::from(spans));
        }
        lines.push(Line::raw(""));
        lines.push(Line::styled("* required", theme.dim()));
        lines.push(Line::styled(
            "Participant labels are letters and digits only (e.g. P03); no names anywhere.",
            theme.dim(),
        ));
        f.render_widget(
            Paragraph::new(lines)
                .wrap(Wrap { trim: false })
                .block(Block::default().borders(Borders::ALL).title(" setup ")),
            body,
        );
        if !reason.is_empty() {
            let lines: Vec<Line> = reason.into_iter().map(Line::raw).collect();
            f.render_widget(Paragraph::new(lines).style(theme.error()), msg);
        }
        f.render_widget(Paragraph::new(bar_lines), bar);
    }
}

/// `text` wrapped at word boundaries to lines of at most `width`
/// characters; a word longer than a line is split across lines. Nothing is
/// dropped but the spaces where lines break.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let width = width.max(1);
    let mut lines = Vec::new();
    let mut line = String::new();
    let mut used = 0;
    for word in text.split_whitespace() {
        let mut rest: Vec<char> = word.chars().collect();
        if used > 0 && used + 1 + rest.len() > width {
            lines.push(std::mem::take(&mut line));
            used = 0;
        }
        if used > 0 {
            line.push(' ');
            used += 1;
        }
        while used + rest.len() > width {
            let take = width - used;
            line.extend(rest.drain(..take));
            lines.push(std::mem::take(&mut line));
            used = 0;
        }
        used += rest.len();
        line.extend(rest);
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

/// What the setup hands back: the form's values and, for a live source,
/// the check it passed (ok or degraded).
#[derive(Debug, Clone, PartialEq)]
pub struct SetupDone {
    pub values: SetupValues,
    pub check: Option<Finished>,
}

/// The form, then the source check for a live source.
pub struct SetupScreen {
    pub form: SetupForm,
    pub check: Option<SourceCheckScreen>,
    roi: Option<Roi>,
    check_seconds: f64,
    /// The values the check runs for.
    pending: Option<SetupValues>,
}

impl SetupScreen {
    /// `roi`: the session's (`smg run --roi`), checked against the live
    /// frames; `check_seconds`: how long a live source is listened to.
    pub fn new(form: SetupForm, roi: Option<Roi>, check_seconds: f64) -> SetupScreen {
        SetupScreen {
            form,
            check: None,
            roi,
            check_seconds,
            pending: None,
        }
    }

    /// `Some(Ok)` when the session may start, `Some(Err(()))` when left.
    pub fn event(&mut self, key: KeyEvent) -> (EventState, Option<Result<SetupDone, ()>>) {
        if let Some(check) = &mut self.check {
            return match check.event(key) {
                None => (EventState::Consumed, None),
                Some(CheckChoice::Start(done)) => {
                    self.check = None;
                    let values = self.pending.take().expect("a check runs for values");
                    (
                        EventState::Consumed,
                        Some(Ok(SetupDone {
                            values,
                            check: Some(*done),
                        })),
                    )
                }
                Some(CheckChoice::Back(failed)) => {
                    let source = std::mem::take(&mut self.check).map(|c| c.source);
                    self.pending = None;
                    self.form.focus = 4;
                    self.form.error = failed.map(|why| {
                        format!(
                            "source {}: failed: {why}; fix the source (or the scanner) and press \
                             Enter to check it again",
                            source.unwrap_or_default()
                        )
                    });
                    (EventState::Consumed, None)
                }
            };
        }
        let (state, done) = self.form.event(key);
        match done {
            Some(Ok(values)) => match SourceUri::parse(&values.source) {
                Ok(uri) if uri.is_live() && self.check_seconds > 0.0 => {
                    self.form.error = None;
                    self.check = Some(SourceCheckScreen::start(
                        uri,
                        &values.source,
                        self.roi,
                        values.frame_rate_hz,
                        self.check_seconds,
                    ));
                    self.pending = Some(values);
                    (state, None)
                }
                Ok(_) => (
                    state,
                    Some(Ok(SetupDone {
                        values,
                        check: None,
                    })),
                ),
                Err(e) => {
                    self.form.focus = 4;
                    self.form.error = Some(format!("source: {e}"));
                    (state, None)
                }
            },
            Some(Err(())) => (state, Some(Err(()))),
            None => (state, None),
        }
    }

    /// Takes what the source check has received (never waits).
    pub fn tick(&mut self) {
        if let Some(c) = &mut self.check {
            c.tick();
        }
    }

    /// Whether something on screen changes by itself (a check running).
    pub fn busy(&self) -> bool {
        self.check.as_ref().is_some_and(|c| c.finished().is_none())
    }

    pub fn draw(&self, f: &mut Frame, theme: Theme) {
        match &self.check {
            Some(c) => c.draw(f, theme),
            None => self.form.draw(f, theme),
        }
    }
}
