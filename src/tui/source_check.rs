//! The source check on `smg run`'s setup screen: once the form is valid and
//! names a live source (`igtl://`, `capture:`), the source is checked for a
//! few seconds before the session folder exists, with the figures of
//! `smg source check` (`crate::frames::check`) drawn as they come and then
//! its verdict. `ok` or `degraded`: the investigator starts the session (or
//! goes back); `failed`: back to the form to fix the source, since a session
//! on it would lose its source at once. See docs/scanner.md.
//!
//! The reading is `crate::frames::live_check` (its own thread); connecting
//! runs on a thread here so a scanner PC that does not answer never freezes
//! the screen. This screen computes no statistics and creates no file; the
//! check's connection is closed before the session opens its own.

use std::sync::mpsc::{self, Receiver, TryRecvError};
use std::time::{Duration, Instant};

use ratatui::crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::{Constraint, Layout};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Paragraph, Wrap};
use ratatui::Frame;

use super::component::{handles, plain, Command};
use super::style::Theme;
use crate::frames::check::{Figures, Verdict};
use crate::frames::igtl::IgtlConfig;
use crate::frames::live_check::LiveCheck;
use crate::frames::{Roi, SourceUri};

/// How long `smg run` listens to a live source before the session (s).
pub const CHECK_SECONDS: f64 = 3.0;

/// Where the check is.
enum State {
    /// Connecting on a thread (an `igtl://` host may take its connect
    /// timeout to answer).
    Connecting(Receiver<LiveCheck>),
    /// Connected (or failed to): frames are coming in.
    Listening(LiveCheck),
    /// Over: the figures at the end, the connection closed.
    Done(Finished),
}

/// A finished check: what the screen shows and the session records.
#[derive(Debug, Clone, PartialEq)]
pub struct Finished {
    pub figures: Figures,
    pub verdict: Verdict,
    /// `device: …`, `spacing: …`, `decoded: …` (OpenIGTLink).
    pub extra: Vec<String>,
    /// Seconds listened.
    pub seconds: f64,
}

/// What the investigator chose on the check screen.
#[derive(Debug, Clone, PartialEq)]
pub enum CheckChoice {
    /// Start the session on this source (verdict ok or degraded).
    Start(Box<Finished>),
    /// Back to the form; `Some(reason)` when the source failed.
    Back(Option<String>),
}

pub struct SourceCheckScreen {
    /// The URI as typed in the form.
    pub source: String,
    uri: SourceUri,
    roi: Option<Roi>,
    expected_hz: f64,
    seconds: f64,
    started: Instant,
    state: State,
}

impl SourceCheckScreen {
    /// Starts checking `uri` (`source` as typed) for `seconds`, against
    /// the protocol's `expected_hz`, with the session's ROI.
    pub fn start(
        uri: SourceUri,
        source: &str,
        roi: Option<Roi>,
        expected_hz: f64,
        seconds: f64,
    ) -> SourceCheckScreen {
        let state = connect(&uri, roi, expected_hz);
        SourceCheckScreen {
            source: source.to_string(),
            uri,
            roi,
            expected_hz,
            seconds,
            started: Instant::now(),
            state,
        }
    }

    /// Takes what has arrived (never waits); ends the check once the source
    /// has ended or `seconds` have passed since it connected.
    pub fn tick(&mut self) {
        if let State::Connecting(rx) = &self.state {
            match rx.try_recv() {
                Ok(c) => self.state = State::Listening(c),
                Err(TryRecvError::Empty) => return,
                Err(TryRecvError::Disconnected) => {
                    self.state = State::Listening(LiveCheck::failed(
                        self.expected_hz,
                        "the connecting thread stopped".into(),
                    ));
                }
            }
        }
        if let State::Listening(c) = &mut self.state {
            let going = c.poll(Duration::ZERO);
            if !going || c.elapsed_s() >= self.seconds {
                let mut extra = Vec::new();
                if let Some(s) = c.igtl_status() {
                    if let Some(m) = &s.last_image {
                        extra.push(format!("device: {}", m.device_name));
                    }
                    if let Some((sx, sy)) = c.spacing_mm() {
                        extra.push(format!("spacing: {sx:.4} x {sy:.4} mm/px"));
                    }
                    extra.push(format!("decoded: {}", s.stats));
                }
                let done = Finished {
                    figures: c.figures(),
                    verdict: c.verdict(),
                    extra,
                    seconds: c.elapsed_s().min(self.seconds),
                };
                // Dropping the check closes its connection (its reading
                // thread ends at the next frame).
                self.state = State::Done(done);
            }
        }
    }

    /// The result, once the check is over.
    pub fn finished(&self) -> Option<&Finished> {
        match &self.state {
            State::Done(d) => Some(d),
            _ => None,
        }
    }

    pub fn commands(&self) -> Vec<Command> {
        let back = Command::code(KeyCode::Esc, "Esc", "back to the form");
        match self.finished().map(|d| &d.verdict) {
            None => vec![back],
            Some(Verdict::Failed(_)) => vec![
                Command::code(KeyCode::Enter, "Enter", "back to the form"),
                Command::char('r', "check again"),
                back,
            ],
            Some(v) => vec![
                Command::code(
                    KeyCode::Enter,
                    "Enter",
                    if matches!(v, Verdict::Ok) {
                        "start session"
                    } else {
                        "start session anyway"
                    },
                ),
                Command::char('r', "check again"),
                back,
            ],
        }
    }

    pub fn event(&mut self, key: KeyEvent) -> Option<CheckChoice> {
        let code = plain(&key)?;
        if !handles(&self.commands(), code) {
            return None;
        }
        let failed = |d: &Finished| match &d.verdict {
            Verdict::Failed(r) => Some(r.clone()),
            _ => None,
        };
        match code {
            KeyCode::Esc => Some(CheckChoice::Back(self.finished().and_then(failed))),
            KeyCode::Char('r') => {
                *self = SourceCheckScreen::start(
                    self.uri.clone(),
                    &self.source,
                    self.roi,
                    self.expected_hz,
                    self.seconds,
                );
                None
            }
            KeyCode::Enter => {
                let d = self.finished()?.clone();
                Some(match failed(&d) {
                    Some(r) => CheckChoice::Back(Some(r)),
                    None => CheckChoice::Start(Box::new(d)),
                })
            }
            _ => None,
        }
    }

    pub fn draw(&self, f: &mut Frame, theme: Theme) {
        let [title, body, bar] = Layout::vertical([
            Constraint::Length(1),
            Constraint::Fill(1),
            Constraint::Length(1),
        ])
        .areas(f.area());
        f.render_widget(
            Paragraph::new(" smg run · new session · source check").style(theme.title()),
            title,
        );
        let mut lines = vec![Line::from(vec![
            Span::styled("source ", theme.bold()),
            Span::styled(self.source.clone(), theme.key()),
        ])];
        let (figures, extra) = match &self.state {
            State::Connecting(_) => {
                lines.push(Line::raw(format!(
                    "connecting… ({:.0} s; up to {:.0} s)",
                    self.started.elapsed().as_secs_f64(),
                    IgtlConfig::default().connect_timeout.as_secs_f64()
                )));
                (None, Vec::new())
            }
            State::Listening(c) => {
                lines.push(Line::raw(format!(
                    "listening: {:.1} s of {:.0} s",
                    c.elapsed_s().min(self.seconds),
                    self.seconds
                )));
                (Some(c.figures()), Vec::new())
            }
            State::Done(d) => {
                lines.push(Line::raw(format!(
                    "listened {:.1} s (no session folder yet)",
                    d.seconds
                )));
                (Some(d.figures.clone()), d.extra.clone())
            }
        };
        if let Some(fig) = &figures {
            lines.push(Line::raw(""));
            for l in fig.report_lines().into_iter().chain(extra) {
                lines.push(Line::raw(l));
            }
        }
        if let Some(d) = self.finished() {
            lines.push(Line::raw(""));
            let style = match d.verdict {
                Verdict::Ok => theme.ok(),
                Verdict::Degraded(_) => theme.fault(),
                Verdict::Failed(_) => theme.error(),
            };
            lines.push(Line::styled(d.verdict.to_string(), style));
            lines.push(Line::styled(
                match d.verdict {
                    Verdict::Ok => "The source delivers: start the session.",
                    Verdict::Degraded(_) => {
                        "The source delivers, not as the protocol asks: start anyway, or go back \
                         and fix it (docs/scanner.md)."
                    }
                    Verdict::Failed(_) => {
                        "A session on this source would lose it at once: go back and fix the \
                         source (docs/scanner.md says what each error means)."
                    }
                },
                theme.dim(),
            ));
        }
        f.render_widget(
            Paragraph::new(lines)
                .wrap(Wrap { trim: false })
                .block(Block::default().borders(Borders::ALL).title(" source ")),
            body,
        );
        let mut spans = Vec::new();
        for c in self.commands() {
            spans.push(Span::styled(c.key_label, theme.key()));
            spans.push(Span::raw(format!(" {}  ", c.label)));
        }
        f.render_widget(Paragraph::new(Line::from(spans)), bar);
    }
}

/// Connects on a thread; the check arrives on the channel.
fn connect(uri: &SourceUri, roi: Option<Roi>, expected_hz: f64) -> State {
    let (tx, rx) = mpsc::channel();
    let uri2 = uri.clone();
    let stall = IgtlConfig::default().stall_timeout;
    let spawned = std::thread::Builder::new()
        .name("source-check-connect".into())
        .spawn(move || {
            let _ = tx.send(LiveCheck::start(&uri2, roi, expected_hz, stall));
        });
    match spawned {
        Ok(_) => State::Connecting(rx),
        Err(e) => State::Listening(LiveCheck::failed(
            expected_hz,
            format!("cannot start the connecting thread: {e}"),
        )),
    }
}
