//! Survey and intake forms that are quick with the keyboard alone: a digit
//! answers a scale, choice or rank and moves on, `x` marks a placement
//! "never", Enter types a text or number. Answers stay a draft in the form
//! until the review page commits them (the engine checks them all and
//! records all or none);
//! nothing reaches `surveys.csv` before that.
//!
//! This file knows the shapes of the protocol's instruments (SAM with its
//! anchor words, Likert, rating, free text, choice, ranking with never) and
//! of intake fields; it does not decide validity beyond what makes typing
//! quick: the engine is the judge.

use std::collections::BTreeMap;

use ratatui::crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Paragraph, Wrap};
use ratatui::Frame;

use super::component::{handles, plain, Command, Component, Ctx, EventState, Keys, Msg};
use crate::protocol::{Answering, Choice, Instrument, IntakeField, IntakeKind, ItemAnswer};
use crate::session::engine::{check_intake, ActionKind};

/// How one item is answered.
#[derive(Debug, Clone, PartialEq)]
pub enum ItemKind {
    Scale {
        min: i64,
        max: i64,
        /// Endpoint words (low, high) or one per point.
        anchors: Vec<String>,
    },
    Choice {
        choices: Vec<Choice>,
    },
    /// Free text, or a number typed as text (digits start typing at
    /// once), with its allowed range in words (`18 to 110`).
    Text {
        numeric: bool,
        range: Option<String>,
    },
    Rank {
        n: usize,
        allow_never: bool,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub struct FormItem {
    pub id: String,
    pub text: String,
    pub kind: ItemKind,
    pub required: bool,
    /// Shown only when another item has this answer (intake `only_if`).
    pub only_if: Option<(String, String)>,
}

#[derive(Debug, Clone, PartialEq)]
enum Mode {
    Edit,
    /// Typing into the focused text item.
    Typing(String),
    Review,
}

/// One survey or intake step's form.
#[derive(Debug, Clone, PartialEq)]
pub struct Form {
    pub title: String,
    pub items: Vec<FormItem>,
    pub draft: BTreeMap<String, String>,
    focus: usize,
    mode: Mode,
    /// The intake's fields (empty for a survey): a typed value is checked
    /// at its field with the engine's [`check_intake`].
    intake: Vec<IntakeField>,
    /// Why the value typed at the focused field was refused, shown under
    /// it in full until it is corrected.
    pub field_error: Option<String>,
}

impl Form {
    pub fn for_instrument(ins: &Instrument) -> Form {
        let items = match ins.kind.answering() {
            Answering::Ranking {
                options,
                allow_never,
                ..
            } => options
                .iter()
                .map(|o| FormItem {
                    id: o.id.clone(),
                    text: o.label.clone(),
                    kind: ItemKind::Rank {
                        n: options.len(),
                        allow_never,
                    },
                    required: true,
                    only_if: None,
                })
                .collect(),
            Answering::Items(each) => ins
                .items
                .iter()
                .map(|it| FormItem {
                    id: it.id.clone(),
                    text: it.text.clone(),
                    kind: match each {
                        ItemAnswer::Text => ItemKind::Text {
                            numeric: false,
                            range: None,
                        },
                        ItemAnswer::Choice { choices, .. } => ItemKind::Choice {
                            choices: choices.to_vec(),
                        },
                        ItemAnswer::Scale(s) => ItemKind::Scale {
                            min: s.min,
                            max: s.max,
                            anchors: it.anchors.clone(),
                        },
                    },
                    required: it.required,
                    only_if: None,
                })
                .collect(),
        };
        let title = if ins.prompt.is_empty() {
            ins.title.clone()
        } else {
            format!("{}: {}", ins.title, ins.prompt)
        };
        Form::new(title, items)
    }

    pub fn for_intake(fields: &[IntakeField]) -> Form {
        let items = fields
            .iter()
            .map(|f| FormItem {
                id: f.id.clone(),
                text: f.label.clone(),
                kind: match &f.kind {
                    IntakeKind::Choice { choices } => ItemKind::Choice {
                        choices: choices.clone(),
                    },
                    IntakeKind::Integer { min, max } => ItemKind::Text {
                        numeric: true,
                        range: range_words(min, max),
                    },
                    IntakeKind::Number { min, max } => ItemKind::Text {
                        numeric: true,
                        range: range_words(min, max),
                    },
                    IntakeKind::Text => ItemKind::Text {
                        numeric: false,
                        range: None,
                    },
                },
                required: f.required,
                only_if: f
                    .only_if
                    .as_ref()
                    .map(|c| (c.field.clone(), c.equals.clone())),
            })
            .collect();
        let mut form = Form::new("Intake (no names)".into(), items);
        form.intake = fields.to_vec();
        form
    }

    fn new(title: String, items: Vec<FormItem>) -> Form {
        Form {
            title,
            items,
            draft: BTreeMap::new(),
            focus: 0,
            mode: Mode::Edit,
            intake: Vec::new(),
            field_error: None,
        }
    }

    /// Items that apply with the current draft, in order.
    pub fn visible(&self) -> Vec<usize> {
        (0..self.items.len())
            .filter(|&i| {
                self.items[i]
                    .only_if
                    .as_ref()
                    .is_none_or(|(f, v)| self.draft.get(f) == Some(v))
            })
            .collect()
    }

    pub fn missing(&self) -> Vec<String> {
        self.visible()
            .into_iter()
            .map(|i| &self.items[i])
            .filter(|it| it.required && !self.draft.contains_key(&it.id))
            .map(|it| it.id.clone())
            .collect()
    }

    /// Where the draft stands, for the message line: the engine's own
    /// status counts only committed answers.
    pub fn status(&self) -> String {
        let n = self.answers().len();
        let missing = self.missing();
        if self.in_review() {
            format!("{n} answered, in review: nothing is committed until Enter")
        } else if missing.is_empty() {
            format!("{n} answered; r reviews them before they are committed")
        } else {
            format!("{n} answered; still required: {}", missing.join(", "))
        }
    }

    /// The answers that would be committed, in form order.
    pub fn answers(&self) -> Vec<(String, String)> {
        self.visible()
            .into_iter()
            .filter_map(|i| {
                let id = &self.items[i].id;
                self.draft.get(id).map(|v| (id.clone(), v.clone()))
            })
            .collect()
    }

    /// Back to editing after a refused commit.
    pub fn reopen(&mut self) {
        self.mode = Mode::Edit;
    }

    pub fn in_review(&self) -> bool {
        self.mode == Mode::Review
    }

    /// The item the keys apply to.
    pub fn focused(&self) -> Option<&FormItem> {
        let vis = self.visible();
        vis.get(self.focus.min(vis.len().saturating_sub(1)))
            .map(|&i| &self.items[i])
    }

    fn move_focus(&mut self, delta: isize) {
        let n = self.visible().len() as isize;
        if n > 0 {
            self.focus = (self.focus as isize + delta).clamp(0, n - 1) as usize;
        }
    }

    fn set(&mut self, id: &str, value: String) {
        self.draft.insert(id.to_string(), value);
        // An answer may hide later items (only_if): drop their answers.
        let vis = self.visible();
        let hidden: Vec<String> = (0..self.items.len())
            .filter(|i| !vis.contains(i))
            .map(|i| self.items[i].id.clone())
            .collect();
        for h in hidden {
            self.draft.remove(&h);
        }
    }

    /// The digit keys the focused item takes, and what each one records.
    fn digit_values(&self) -> Vec<(char, String)> {
        let Some(it) = self.focused() else {
            return Vec::new();
        };
        match &it.kind {
            ItemKind::Scale { min, max, .. } => (*min..=*max)
                .filter(|v| (0..=9).contains(v))
                .map(|v| (char::from(b'0' + v as u8), v.to_string()))
                .collect(),
            ItemKind::Choice { choices } => choices
                .iter()
                .take(9)
                .enumerate()
                .map(|(i, c)| (char::from(b'1' + i as u8), c.id.clone()))
                .collect(),
            ItemKind::Rank { n, .. } => (1..=(*n).min(9))
                .map(|r| (char::from(b'0' + r as u8), r.to_string()))
                .collect(),
            ItemKind::Text { .. } => Vec::new(),
        }
    }
}

fn digit_label(d: &[(char, String)]) -> String {
    match (d.first(), d.last()) {
        (Some(a), Some(b)) if d.len() > 1 => format!("{}-{}", a.0, b.0),
        (Some(a), _) => a.0.to_string(),
        _ => String::new(),
    }
}

impl Component for Form {
    fn commands(&self, ctx: &Ctx) -> Vec<Command> {
        let mut v = Vec::new();
        if !ctx.allows(ActionKind::SurveyAnswer) {
            return v;
        }
        match &self.mode {
            Mode::Typing(_) => {
                v.push(Command::new(Keys::AnyChar, "type", "answer"));
                v.push(Command::code(KeyCode::Backspace, "Bksp", "delete"));
                v.push(Command::code(KeyCode::Enter, "Enter", "keep"));
                v.push(Command::code(KeyCode::Esc, "Esc", "cancel"));
            }
            Mode::Review => {
                if self.missing().is_empty() {
                    v.push(Command::code(KeyCode::Enter, "Enter", "commit answers"));
                }
                v.push(Command::code(KeyCode::Esc, "Esc", "back to correct"));
            }
            Mode::Edit => {
                let d = self.digit_values();
                if !d.is_empty() {
                    let label = match self.focused().map(|i| &i.kind) {
                        Some(ItemKind::Rank { .. }) => "rank",
                        Some(ItemKind::Choice { .. }) => "choose",
                        _ => "answer",
                    };
                    v.push(Command::new(
                        Keys::Codes(d.iter().map(|(c, _)| KeyCode::Char(*c)).collect()),
                        digit_label(&d),
                        label,
                    ));
                }
                if let Some(it) = self.focused() {
                    if matches!(
                        it.kind,
                        ItemKind::Rank {
                            allow_never: true,
                            ..
                        }
                    ) {
                        v.push(Command::char('x', "never"));
                    }
                    if matches!(it.kind, ItemKind::Text { numeric: true, .. }) {
                        v.push(Command::new(
                            Keys::Codes(('0'..='9').map(KeyCode::Char).collect()),
                            "0-9",
                            "type the number",
                        ));
                    }
                    if matches!(it.kind, ItemKind::Text { .. }) {
                        v.push(Command::code(KeyCode::Enter, "Enter", "type answer"));
                    }
                    if self.draft.contains_key(&it.id) {
                        v.push(Command::code(KeyCode::Backspace, "Bksp", "clear"));
                    }
                }
                if self.visible().len() > 1 {
                    v.push(Command::new(
                        Keys::Codes(vec![KeyCode::Up, KeyCode::Down, KeyCode::Tab]),
                        "↑↓",
                        "item",
                    ));
                }
                v.push(Command::char('r', "review"));
            }
        }
        v
    }

    fn event(&mut self, key: KeyEvent, ctx: &Ctx, out: &mut Vec<Msg>) -> EventState {
        let Some(code) = plain(&key) else {
            return EventState::NotConsumed;
        };
        if !handles(&self.commands(ctx), code) {
            return EventState::NotConsumed;
        }
        match &mut self.mode {
            Mode::Typing(buf) => match code {
                KeyCode::Char(c) => buf.push(c),
                KeyCode::Backspace => {
                    buf.pop();
                }
                KeyCode::Enter => {
                    let value = buf.trim().to_string();
                    let id = self.focused().map(|i| i.id.clone()).unwrap_or_default();
                    // Refused at the field, in the engine's words, not
                    // first at the commit (issue #15 item 6).
                    if !value.is_empty() && self.intake.iter().any(|f| f.id == id) {
                        if let Err(e) = check_intake(&self.intake, &self.draft, &id, &value) {
                            self.field_error = Some(e);
                            return EventState::Consumed;
                        }
                    }
                    self.field_error = None;
                    self.mode = Mode::Edit;
                    if value.is_empty() {
                        self.draft.remove(&id);
                    } else {
                        self.set(&id, value);
                        self.move_focus(1);
                    }
                }
                _ => {
                    self.field_error = None;
                    self.mode = Mode::Edit
                }
            },
            Mode::Review => match code {
                KeyCode::Enter => out.push(Msg::Commit(self.answers())),
                _ => self.mode = Mode::Edit,
            },
            Mode::Edit => match code {
                KeyCode::Up => self.move_focus(-1),
                KeyCode::Down | KeyCode::Tab => self.move_focus(1),
                KeyCode::Char('r') => self.mode = Mode::Review,
                KeyCode::Backspace => {
                    if let Some(id) = self.focused().map(|i| i.id.clone()) {
                        self.draft.remove(&id);
                    }
                }
                KeyCode::Enter => {
                    let old = self
                        .focused()
                        .and_then(|i| self.draft.get(&i.id))
                        .cloned()
                        .unwrap_or_default();
                    self.mode = Mode::Typing(old);
                }
                KeyCode::Char('x') => {
                    let id = self.focused().map(|i| i.id.clone()).unwrap_or_default();
                    self.set(&id, "never".into());
                    self.move_focus(1);
                }
                KeyCode::Char(c)
                    if c.is_ascii_digit()
                        && matches!(
                            self.focused().map(|i| &i.kind),
                            Some(ItemKind::Text { numeric: true, .. })
                        ) =>
                {
                    // A number's digits are taken as typed.
                    self.mode = Mode::Typing(c.to_string());
                }
                KeyCode::Char(c) => {
                    let Some((_, value)) = self.digit_values().into_iter().find(|(d, _)| *d == c)
                    else {
                        return EventState::NotConsumed;
                    };
                    let it = self.focused().cloned().expect("digits need an item");
                    if matches!(it.kind, ItemKind::Rank { .. }) {
                        // A rank given twice moves: the other option loses it.
                        let taken: Vec<String> = self
                            .draft
                            .iter()
                            .filter(|(k, v)| **k != it.id && **v == value)
                            .map(|(k, _)| k.clone())
                            .collect();
                        for k in taken {
                            self.draft.remove(&k);
                            out.push(Msg::Info(format!(
                                "rank {value} moved to {} from {k}; rank {k} again",
                                it.id
                            )));
                        }
                    }
                    self.set(&it.id, value);
                    self.move_focus(1);
                }
                _ => {}
            },
        }
        EventState::Consumed
    }

    fn draw(&self, f: &mut Frame, area: Rect, ctx: &Ctx) {
        let t = ctx.theme;
        let vis = self.visible();
        let review = self.mode == Mode::Review;
        let block = Block::default().borders(Borders::ALL).title(Span::styled(
            if review {
                format!(" Review: {} ", self.title)
            } else {
                format!(" {} ", self.title)
            },
            t.bold(),
        ));
        let inner = block.inner(area);
        f.render_widget(block, area);
        let mut lines: Vec<Line> = Vec::new();
        let focus = self.focus.min(vis.len().saturating_sub(1));
        let mut focus_line = 0;
        for (pos, &i) in vis.iter().enumerate() {
            let it = &self.items[i];
            let answer = self.draft.get(&it.id);
            let focused = pos == focus && !review;
            if focused {
                focus_line = lines.len();
            }
            let marker = if focused { "▶ " } else { "  " };
            let shown = match (&self.mode, focused) {
                (Mode::Typing(buf), true) => format!("{buf}▏"),
                _ => answer.map(|a| display_answer(it, a)).unwrap_or_else(|| {
                    if it.required {
                        "—".into()
                    } else {
                        "(optional)".into()
                    }
                }),
            };
            let style = if focused { t.focus() } else { t.bold() };
            let mut head = vec![
                Span::raw(marker),
                Span::styled(format!("{}: ", it.id), style),
                Span::raw(it.text.clone()),
            ];
            if it.required {
                head.push(Span::styled(" (required)", t.dim()));
            }
            lines.push(Line::from(head));
            let mut answer_line = vec![Span::raw("    "), Span::styled(shown, t.key())];
            if focused {
                let hint = match (&self.mode, &it.kind) {
                    (Mode::Typing(_), ItemKind::Text { range: Some(r), .. }) => {
                        format!("   allowed: {r}; Enter keeps it")
                    }
                    (Mode::Typing(_), _) => String::new(),
                    _ => format!("   {}", choices_hint(it)),
                };
                answer_line.push(Span::styled(hint, t.dim()));
            }
            lines.push(Line::from(answer_line));
            if let (true, Some(e)) = (focused, &self.field_error) {
                lines.push(Line::styled(format!("    refused: {e}"), t.error()));
            }
        }
        if review {
            let missing = self.missing();
            lines.push(Line::raw(""));
            lines.push(if missing.is_empty() {
                Line::styled(
                    "All required items answered: Enter commits, Esc corrects.",
                    t.ok(),
                )
            } else {
                Line::styled(
                    format!(
                        "Still required: {} (Esc to answer them)",
                        missing.join(", ")
                    ),
                    t.error(),
                )
            });
        }
        // Keep the focused item on screen.
        let h = inner.height as usize;
        let scroll = (focus_line + 3).saturating_sub(h);
        let [body] = Layout::vertical([Constraint::Fill(1)]).areas(inner);
        f.render_widget(
            Paragraph::new(lines)
                .wrap(Wrap { trim: false })
                .scroll((scroll as u16, 0)),
            body,
        );
    }
}

/// An answer with the words it stands for, e.g. `7 (happy side)`.
fn display_answer(it: &FormItem, a: &str) -> String {
    match &it.kind {
        ItemKind::Choice { choices } => choices
            .iter()
            .find(|c| c.id == a)
            .map_or_else(|| a.to_string(), |c| format!("{} ({})", c.id, c.label)),
        ItemKind::Scale { min, max, anchors } => {
            let v: i64 = a.parse().unwrap_or(*min);
            if anchors.len() as i64 == max - min + 1 {
                format!("{a} ({})", anchors[(v - min) as usize])
            } else {
                format!("{a} of {min}-{max}")
            }
        }
        ItemKind::Rank { .. } if a == "never" => "never".into(),
        ItemKind::Rank { .. } => format!("rank {a}"),
        ItemKind::Text { .. } => a.to_string(),
    }
}

/// The keys' meaning for the focused item: the scale with its anchor words,
/// the numbered choices.
fn choices_hint(it: &FormItem) -> String {
    match &it.kind {
        ItemKind::Scale { min, max, anchors } => match anchors.as_slice() {
            [lo, hi] => format!("{min} = {lo} … {max} = {hi}"),
            a if a.len() as i64 == max - min + 1 => a
                .iter()
                .enumerate()
                .map(|(i, w)| format!("{}={w}", min + i as i64))
                .collect::<Vec<_>>()
                .join(" "),
            _ => format!("{min}-{max}"),
        },
        ItemKind::Choice { choices } => choices
            .iter()
            .take(9)
            .enumerate()
            .map(|(i, c)| format!("{}={}", i + 1, c.label))
            .collect::<Vec<_>>()
            .join("  "),
        ItemKind::Rank { n, allow_never } => format!(
            "1 = most preferred … {n}{}",
            if *allow_never { ", x = never" } else { "" }
        ),
        ItemKind::Text {
            numeric: true,
            range: Some(r),
        } => format!("type a number, {r} (digits or Enter)"),
        ItemKind::Text { numeric: true, .. } => "type a number (digits or Enter)".into(),
        ItemKind::Text { numeric: false, .. } => "Enter, type text".into(),
    }
}

/// An intake field's allowed range in words: `18 to 110`, `at least 0`.
fn range_words<T: std::fmt::Display>(min: &Option<T>, max: &Option<T>) -> Option<String> {
    match (min, max) {
        (Some(a), Some(b)) => Some(format!("{a} to {b}")),
        (Some(a), None) => Some(format!("at least {a}")),
        (None, Some(b)) => Some(format!("at most {b}")),
        (None, None) => None,
    }
}
