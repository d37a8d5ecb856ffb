//! The component contract (gitui's): a component handles keys in
//! `event`, says which keys it handles in `commands`, and draws in `draw`.
//! The help bar and the help screen are built from `commands`, so the keys
//! shown are the keys handled. Components never call the backend or each
//! other: they push [`Msg`]s onto one queue, which the app's `update`
//! carries out.

use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::layout::Rect;
use ratatui::Frame;

use super::backend::Snapshot;
use super::style::Theme;
use crate::protocol::Protocol;
use crate::session::engine::{Action, ActionKind};

/// Whether a component used a key.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventState {
    Consumed,
    NotConsumed,
}

/// The keys a command answers to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Keys {
    Codes(Vec<KeyCode>),
    /// Any printable character (text entry).
    AnyChar,
}

impl Keys {
    pub fn one(c: char) -> Keys {
        Keys::Codes(vec![KeyCode::Char(c)])
    }

    pub fn matches(&self, code: KeyCode) -> bool {
        match self {
            Keys::Codes(v) => v.contains(&code),
            Keys::AnyChar => matches!(code, KeyCode::Char(_)),
        }
    }
}

/// One entry of the help bar.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Command {
    pub keys: Keys,
    /// How the key is written in the bar, e.g. `Enter`, `1-9`.
    pub key_label: String,
    pub label: String,
}

impl Command {
    pub fn new(keys: Keys, key_label: impl Into<String>, label: impl Into<String>) -> Command {
        Command {
            keys,
            key_label: key_label.into(),
            label: label.into(),
        }
    }

    pub fn char(c: char, label: impl Into<String>) -> Command {
        Command::new(Keys::one(c), c.to_string(), label)
    }

    pub fn code(code: KeyCode, key_label: &str, label: impl Into<String>) -> Command {
        Command::new(Keys::Codes(vec![code]), key_label, label)
    }
}

/// What components ask the app to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Msg {
    Send(Action),
    /// Survey answers, then Confirm; stops at the first refusal.
    Commit(Vec<(String, String)>),
    /// Ask for a line of text, then do `then` with it.
    AskText {
        title: String,
        then: TextPurpose,
    },
    /// Ask y/n before sending a destructive action.
    AskConfirm {
        question: String,
        then: Action,
    },
    AskQuit,
    Quit,
    CloseModal,
    TogglePause,
    ToggleHelp,
    ToggleOverview,
    /// Restart the participant's display.
    RestartDisplay,
    /// A message for the investigator's message line.
    Info(String),
    Error(String),
}

/// What a line of text typed in a modal is for.
#[derive(Debug, Clone, PartialEq)]
pub enum TextPurpose {
    Note,
    /// Skip with this reason (confirmed next, saying what is skipped:
    /// `scope`, from [`crate::tui::app::App::skip_scope`]).
    Skip {
        scope: String,
    },
    /// Abort with this reason (confirmed next).
    Abort {
        trial_running: bool,
    },
    Reject,
    Choose,
}

/// What every component can read while handling a key or drawing.
#[derive(Clone, Copy)]
pub struct Ctx<'a> {
    pub snap: &'a Snapshot,
    pub protocol: &'a Protocol,
    pub theme: Theme,
}

impl Ctx<'_> {
    pub fn allows(&self, k: ActionKind) -> bool {
        self.snap.view.prompt.allowed.contains(&k)
    }
}

pub trait Component {
    fn event(&mut self, key: KeyEvent, ctx: &Ctx, out: &mut Vec<Msg>) -> EventState;
    fn commands(&self, ctx: &Ctx) -> Vec<Command>;
    fn draw(&self, f: &mut Frame, area: Rect, ctx: &Ctx);
}

/// A key without modifiers other than shift (which only changes case).
pub fn plain(key: &KeyEvent) -> Option<KeyCode> {
    let m = key.modifiers - KeyModifiers::SHIFT;
    m.is_empty().then_some(key.code)
}

/// Whether any of `cmds` answers to `code`.
pub fn handles(cmds: &[Command], code: KeyCode) -> bool {
    cmds.iter().any(|c| c.keys.matches(code))
}
