//! Colours and styles of the investigator's UI, in one place, and the
//! NO_COLOR switch (<https://no-color.org>): with it every style is plain
//! (bold and reverse only), and the preview draws in characters instead of
//! gray levels. Nothing else in the UI picks a colour.

use ratatui::style::{Color, Modifier, Style};

use crate::protocol::Pose;
use crate::session::engine::PointColour;

/// Whether colours are used; read once from the environment by the
/// terminal loop, fixed in tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Theme {
    pub color: bool,
}

impl Theme {
    /// Colour unless `NO_COLOR` is set to anything non-empty.
    pub fn from_env() -> Theme {
        Theme {
            color: std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty()),
        }
    }

    fn pick(&self, colored: Style, plain: Style) -> Style {
        if self.color {
            colored
        } else {
            plain
        }
    }

    pub fn title(&self) -> Style {
        self.pick(
            Style::new().fg(Color::Black).bg(Color::Cyan),
            Style::new().add_modifier(Modifier::REVERSED),
        )
    }
    pub fn ok(&self) -> Style {
        self.pick(Style::new().fg(Color::Green), Style::new())
    }
    pub fn fault(&self) -> Style {
        self.pick(
            Style::new()
                .fg(Color::White)
                .bg(Color::Red)
                .add_modifier(Modifier::BOLD),
            Style::new().add_modifier(Modifier::BOLD | Modifier::REVERSED),
        )
    }
    pub fn error(&self) -> Style {
        self.pick(
            Style::new().fg(Color::Red).add_modifier(Modifier::BOLD),
            Style::new().add_modifier(Modifier::BOLD),
        )
    }
    pub fn key(&self) -> Style {
        self.pick(
            Style::new().fg(Color::Yellow).add_modifier(Modifier::BOLD),
            Style::new().add_modifier(Modifier::BOLD),
        )
    }
    pub fn dim(&self) -> Style {
        self.pick(Style::new().fg(Color::DarkGray), Style::new())
    }
    pub fn focus(&self) -> Style {
        self.pick(
            Style::new().fg(Color::Black).bg(Color::Yellow),
            Style::new().add_modifier(Modifier::REVERSED),
        )
    }
    pub fn bold(&self) -> Style {
        Style::new().add_modifier(Modifier::BOLD)
    }
    pub fn target(&self) -> Style {
        self.pick(Style::new().fg(Color::Yellow), Style::new())
    }
    /// A tracked point's letter on the preview without colour: reversed
    /// and bold, so it stands out of the gray-level characters.
    pub fn point_mark(&self) -> Style {
        Style::new().add_modifier(Modifier::BOLD | Modifier::REVERSED)
    }
    pub fn cursor(&self) -> Style {
        self.pick(
            Style::new().fg(Color::Cyan),
            Style::new().add_modifier(Modifier::BOLD),
        )
    }
}

/// The paper's figure 2 colours: neutral blue, up green, down purple,
/// current red; magenta for right-pose points orthogonal enough (2-DOF).
pub fn point_colour(c: PointColour) -> Color {
    match c {
        PointColour::Captured(Pose::Neutral) => Color::Blue,
        PointColour::Captured(Pose::Up) => Color::Green,
        PointColour::Captured(Pose::Down) => Color::Rgb(150, 60, 200),
        PointColour::Captured(Pose::Right) => Color::LightMagenta,
        PointColour::Live => Color::Red,
        PointColour::Lost => Color::DarkGray,
        PointColour::Qualifying => Color::Magenta,
        PointColour::NotQualifying => Color::Green,
    }
}

/// The same points without colour: one letter each.
pub fn point_char(c: PointColour) -> char {
    match c {
        PointColour::Captured(Pose::Neutral) => 'n',
        PointColour::Captured(Pose::Up) => 'u',
        PointColour::Captured(Pose::Down) => 'd',
        PointColour::Captured(Pose::Right) => 'r',
        PointColour::Live => '@',
        PointColour::Lost => 'x',
        PointColour::Qualifying => 'M',
        PointColour::NotQualifying => 'g',
    }
}
