//! The investigator's terminal UI (`smg run`): a ratatui app over a
//! [`backend::SessionBackend`], in the Elm architecture — keys and ticks
//! become messages, [`app::App::update`] changes state, `draw` renders it.
//! Layout by role: `backend` (what the UI reads and sends), `component`
//! (the key/commands/draw contract that builds the help bar), `app` (the
//! model, modals and global keys), `screens` (one per plan-step kind),
//! `forms` (surveys and intake), `setup` (the session form),
//! `source_check` (the live source's check before a session), `widgets`
//! (preview, charts, overview), `style` (colours, NO_COLOR).
//!
//! This module owns the terminal: [`run_session`] enters it (raw mode,
//! the alternate screen, a panic hook that restores it) and always restores
//! it on the way out. Nothing it does on the way out may panic on a
//! terminal that has gone away (an SSH connection dropped): ratatui's own
//! hook and its `Terminal`'s drop report a failed restore with
//! `eprintln!`, which panics when standard error is that dead terminal, and
//! a panic inside the panic hook aborts the process, leaving the session's
//! lock and its recording unfinished. So the hook here ignores a failed
//! restore, and a terminal whose cursor cannot be shown again is not
//! dropped ([`leave`]). It does not write session files or track frames.

pub mod app;
pub mod backend;
pub mod component;
pub mod forms;
pub mod runner_backend;
pub mod screens;
pub mod setup;
pub mod source_check;
pub mod style;
pub mod widgets;

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};

use app::App;
use backend::SessionBackend;
use setup::{SetupDone, SetupScreen};
use style::Theme;

/// Frames per second the UI redraws at; tracking runs elsewhere.
const UI_FPS: u64 = 30;

/// Shows the setup screen until the session may start (`Some`) or the
/// investigator leaves (`None`). While a source check runs the screen is
/// redrawn at the UI's rate.
pub fn run_setup(screen: SetupScreen) -> anyhow::Result<Option<SetupDone>> {
    let mut terminal = enter()?;
    let theme = Theme::from_env();
    let mut screen = screen;
    let result = (|| -> anyhow::Result<Option<SetupDone>> {
        loop {
            screen.tick();
            terminal.draw(|f| screen.draw(f, theme))?;
            if screen.busy() && !event::poll(Duration::from_millis(1000 / UI_FPS))? {
                continue;
            }
            if let Event::Key(k) = event::read()? {
                if k.kind != KeyEventKind::Press {
                    continue;
                }
                if k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL) {
                    return Ok(None);
                }
                match screen.event(k).1 {
                    Some(Ok(v)) => return Ok(Some(v)),
                    Some(Err(())) => return Ok(None),
                    None => {}
                }
            }
        }
    })();
    leave(terminal);
    result
}

/// Runs a session until the investigator quits. The terminal is restored
/// on every way out, panic included.
pub fn run_session<B: SessionBackend>(app: &mut App<B>) -> anyhow::Result<()> {
    run_session_counting(app, None)
}

/// As [`run_session`], adding one to `redraws` after every frame drawn (the
/// session runner reports the count in its `frame_stats` events: the
/// evidence that drawing does not stall tracking).
pub fn run_session_counting<B: SessionBackend>(
    app: &mut App<B>,
    redraws: Option<&AtomicU64>,
) -> anyhow::Result<()> {
    run_session_until(app, &mut |_| false, redraws)
}

/// As [`run_session_counting`], also ending when `done` (asked once per UI
/// turn, after the snapshot is read; it may change the app, e.g. close a
/// modal) says so: a demo that ends by itself.
pub fn run_session_until<B: SessionBackend>(
    app: &mut App<B>,
    done: &mut dyn FnMut(&mut App<B>) -> bool,
    redraws: Option<&AtomicU64>,
) -> anyhow::Result<()> {
    let mut terminal = enter()?;
    let result = (|| -> anyhow::Result<()> {
        while !app.quit && !done(app) {
            terminal.draw(|f| app.draw(f))?;
            if let Some(n) = redraws {
                n.fetch_add(1, Ordering::Relaxed);
            }
            if event::poll(Duration::from_millis(1000 / UI_FPS))? {
                match event::read()? {
                    Event::Key(k) if k.kind == KeyEventKind::Press => {
                        if k.code == KeyCode::Char('c')
                            && k.modifiers.contains(KeyModifiers::CONTROL)
                        {
                            break;
                        }
                        app.event(k);
                    }
                    // A resize redraws at the new size on the next turn.
                    _ => {}
                }
            }
            app.refresh();
        }
        Ok(())
    })();
    leave(terminal);
    result
}

/// Enters the terminal: raw mode and the alternate screen, with a panic
/// hook (installed once) that restores the terminal before the panic is
/// reported. Not `ratatui::init()`: its hook reports a failed restore with
/// `eprintln!`, which panics on a terminal that went away, inside the hook,
/// and so aborts the process before the session is closed.
fn enter() -> anyhow::Result<ratatui::DefaultTerminal> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let report = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            // A failed restore is not fatal; the report (std's hook writes
            // and ignores a failed write) follows.
            let _ = ratatui::try_restore();
            report(info);
        }));
    });
    Ok(ratatui::try_init()?)
}

/// Leaves the terminal: the normal screen, cooked mode and the cursor back,
/// each failure ignored (the terminal may have hung up). A terminal whose
/// cursor cannot be shown is gone: it is forgotten, not dropped, because
/// ratatui's `Terminal` drop would report that failure with `eprintln!`,
/// which panics on it (what is leaked is a screen buffer, once, as the
/// process ends).
fn leave(mut terminal: ratatui::DefaultTerminal) {
    let _ = ratatui::try_restore();
    if terminal.show_cursor().is_err() {
        std::mem::forget(terminal);
    }
}
