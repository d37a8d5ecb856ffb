//! Errors from reading and validating a protocol script, each pinned to a
//! file, line and column.
//!
//! Protocol authors edit scripts by hand, so every error, whether TOML syntax,
//! schema (unknown key, wrong type, missing field) or study consistency
//! (duplicate placement, unknown instrument, segment past the trial end),
//! prints as one line `FILE:LINE:COLUMN: what is wrong, what was expected`.
//! This module owns that format and the byte-offset to line:column mapping;
//! it does not decide what is valid (that is `validate`).

use std::fmt;
use std::ops::Range;
use std::path::PathBuf;

/// Which stage rejected the script. Tests and tools can tell a typo in the
/// TOML from an inconsistent study without parsing the message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// Not valid TOML.
    Syntax,
    /// Valid TOML, but not the protocol schema: unknown key, wrong type,
    /// missing field.
    Schema,
    /// Schema-valid, but the study it describes is inconsistent.
    Semantic,
}

/// A 1-based line and column (columns count characters, not bytes, so an
/// editor's cursor lands on the offending value even after non-ASCII text).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Position {
    pub line: usize,
    pub column: usize,
}

impl Position {
    /// Position of byte `offset` in `text`; offsets past the end (or inside a
    /// multi-byte character) are clamped so that a bad span never panics.
    pub fn of_offset(text: &str, offset: usize) -> Position {
        let mut offset = offset.min(text.len());
        while !text.is_char_boundary(offset) {
            offset -= 1;
        }
        let before = &text[..offset];
        let line = before.matches('\n').count() + 1;
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        let column = before[line_start..].chars().count() + 1;
        Position { line, column }
    }
}

/// Everything that can go wrong loading a protocol script.
#[derive(Debug, thiserror::Error)]
pub enum ProtocolError {
    /// The file could not be read at all.
    #[error("{}: cannot read protocol: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The text was read but is not a valid protocol.
    #[error("{file}:{}:{}: {message}", position.line, position.column)]
    Invalid {
        file: String,
        position: Position,
        kind: ErrorKind,
        message: String,
    },
}

impl ProtocolError {
    /// The stage that rejected the script, `None` for IO errors.
    pub fn kind(&self) -> Option<ErrorKind> {
        match self {
            ProtocolError::Io { .. } => None,
            ProtocolError::Invalid { kind, .. } => Some(*kind),
        }
    }

    /// Line and column of the offending text, `None` for IO errors.
    pub fn position(&self) -> Option<Position> {
        match self {
            ProtocolError::Io { .. } => None,
            ProtocolError::Invalid { position, .. } => Some(*position),
        }
    }
}

/// A semantic error found by validation, still carrying a byte span; the
/// caller turns it into a [`ProtocolError`] once it knows the file name.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct SpanError {
    pub span: Range<usize>,
    pub message: String,
}

impl SpanError {
    pub fn new(span: Range<usize>, message: impl fmt::Display) -> SpanError {
        SpanError {
            span,
            message: message.to_string(),
        }
    }

    pub fn locate(self, file: &str, text: &str) -> ProtocolError {
        ProtocolError::Invalid {
            file: file.to_string(),
            position: Position::of_offset(text, self.span.start),
            kind: ErrorKind::Semantic,
            message: self.message,
        }
    }
}

/// Converts a TOML/serde error into our one-line form. toml's own `Display`
/// draws a multi-line snippet; we keep its message and locate it ourselves.
pub(crate) fn from_toml(err: &toml::de::Error, file: &str, text: &str) -> ProtocolError {
    let message = err.message().trim().replace('\n', "; ");
    // The parser reports syntax problems with messages of its own; everything
    // serde raises (unknown field, invalid type, missing field) is schema.
    let kind = if is_schema_message(&message) {
        ErrorKind::Schema
    } else {
        ErrorKind::Syntax
    };
    let offset = err.span().map_or(0, |s| s.start);
    ProtocolError::Invalid {
        file: file.to_string(),
        position: Position::of_offset(text, offset),
        kind,
        message,
    }
}

fn is_schema_message(message: &str) -> bool {
    const SERDE_MARKERS: [&str; 6] = [
        "unknown field",
        "invalid type",
        "missing field",
        "unknown variant",
        "invalid value",
        "invalid length",
    ];
    SERDE_MARKERS.iter().any(|m| message.contains(m))
        || message.starts_with("expected ")
        || message.contains("duplicate field")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offset_zero_is_line_one_column_one() {
        assert_eq!(
            Position::of_offset("abc", 0),
            Position { line: 1, column: 1 }
        );
    }

    #[test]
    fn offset_after_newline_starts_next_line() {
        let text = "a = 1\nbb = 2\n";
        assert_eq!(
            Position::of_offset(text, 6),
            Position { line: 2, column: 1 }
        );
        assert_eq!(
            Position::of_offset(text, 11),
            Position { line: 2, column: 6 }
        );
    }

    #[test]
    fn columns_count_characters_not_bytes() {
        // "é" is two bytes; the value after it is the 6th character.
        let text = "x = \"é\" y";
        let offset = text.find('y').unwrap();
        assert_eq!(Position::of_offset(text, offset).column, 9);
    }

    #[test]
    fn offsets_past_the_end_or_mid_character_do_not_panic() {
        let text = "é\n";
        assert_eq!(Position::of_offset(text, 1).line, 1);
        assert_eq!(Position::of_offset(text, 99).line, 2);
    }
}
