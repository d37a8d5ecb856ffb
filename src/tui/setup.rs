//! The session setup form shown before a session exists: participant label
//! (validated as a BIDS-style label, so no input can name a path outside
//! `sessions/`), cohort, investigator initials, protocol file and frame
//! source. Every field is typed; ↑/↓ or Tab move; Enter on the last field
//! (or anywhere once all are valid) starts. It does not create the session:
//! the caller does, with the values it returns.

use ratatui::crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Paragraph, Wrap};
use ratatui::Frame;

use super::component::{plain, Command, EventState, Keys};
use super::style::Theme;
use crate::protocol::{IntakeKind, Protocol};
use crate::session::label::Label;

/// What the form collects.
#[derive(Debug, Clone, PartialEq)]
pub struct SetupValues {
    pub participant: Label,
    pub cohort: String,
    pub investigator: String,
    pub protocol: String,
    pub source: String,
}

const FIELDS: [&str; 5] = [
    "participant label",
    "cohort",
    "investigator initials",
    "protocol file",
    "source",
];

#[derive(Debug, Clone, PartialEq)]
pub struct SetupForm {
    pub values: [String; 5],
    focus: usize,
    pub error: Option<String>,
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
        }
    }

    pub fn commands(&self) -> Vec<Command> {
        vec![
            Command::new(Keys::AnyChar, "type", FIELDS[self.focus]),
            Command::code(KeyCode::Backspace, "Bksp", "delete"),
            Command::new(
                Keys::Codes(vec![KeyCode::Up, KeyCode::Down, KeyCode::Tab]),
                "↑↓",
                "field",
            ),
            Command::code(KeyCode::Enter, "Enter", "start session"),
            Command::code(KeyCode::Esc, "Esc", "leave"),
        ]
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
        (EventState::Consumed, None)
    }

    /// The values, or which field is wrong and why.
    pub fn validate(&self) -> Result<SetupValues, (usize, String)> {
        let v = &self.values;
        let participant =
            Label::new(v[0].trim()).map_err(|e| (0, format!("participant label: {e}")))?;
        let protocol = Protocol::from_file(v[3].trim()).map_err(|e| (3, format!("{e:#}")))?;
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
            return Err((1, format!("cohort: one of {}", cohorts.join(", "))));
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
        })
    }

    pub fn draw(&self, f: &mut Frame, theme: Theme) {
        let area = f.area();
        let [title, body, msg, bar] = Layout::vertical([
            Constraint::Length(1),
            Constraint::Fill(1),
            Constraint::Length(2),
            Constraint::Length(1),
        ])
        .areas(area);
        f.render_widget(
            Paragraph::new(" smg run · new session").style(theme.title()),
            title,
        );
        let mut lines = Vec::new();
        for (i, name) in FIELDS.iter().enumerate() {
            let focused = i == self.focus;
            lines.push(Line::from(vec![
                Span::raw(if focused { "▶ " } else { "  " }),
                Span::styled(
                    format!("{name:<22}"),
                    if focused { theme.focus() } else { theme.bold() },
                ),
                Span::raw(" "),
                Span::styled(
                    format!("{}{}", self.values[i], if focused { "▏" } else { "" }),
                    theme.key(),
                ),
            ]));
        }
        lines.push(Line::raw(""));
        lines.push(Line::styled(
            "Participant labels are letters and digits only (e.g. P03); no names anywhere.",
            theme.dim(),
        ));
        f.render_widget(
            Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(" setup ")),
            body,
        );
        if let Some(e) = &self.error {
            f.render_widget(
                Paragraph::new(e.clone())
                    .style(theme.error())
                    .wrap(Wrap { trim: true }),
                msg,
            );
        }
        let mut spans = Vec::new();
        for c in self.commands() {
            spans.push(Span::styled(c.key_label, theme.key()));
            spans.push(Span::raw(format!(" {}  ", c.label)));
        }
        f.render_widget(Paragraph::new(Line::from(spans)), bar);
        let _ = Rect::default();
    }
}
