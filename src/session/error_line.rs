//! An error and its causes as one line, each cause once: what every message
//! smg shows (stderr, the terminal UI's status lines, `events.csv`) is made
//! of (docs/architecture.md, Conventions: "one line, one cause once").
//!
//! A cause whose text the line already holds (an error whose message prints
//! its source, as `cannot write FILE: No space left on device (os error 28)`
//! does) is not repeated after it, as `{:#}` of an `anyhow::Error` or a walk
//! of `source()` would; a cause printed over several lines (OpenCV's
//! exceptions, a TOML snippet) is joined into one with `; `. It formats
//! text only; which errors exist is their modules' business.

use std::error::Error;

/// `e` and its `source()` chain in one line, each cause once.
pub fn one_line(e: &(dyn Error + 'static)) -> String {
    let mut out = String::new();
    let mut next: Option<&(dyn Error + 'static)> = Some(e);
    while let Some(cause) = next {
        let text = flatten(&cause.to_string());
        if !text.is_empty() && !out.contains(&text) {
            if !out.is_empty() {
                out.push_str(": ");
            }
            out.push_str(&text);
        }
        next = cause.source();
    }
    out
}

/// `text`'s lines, trimmed, without the empty ones, joined with `; `.
fn flatten(text: &str) -> String {
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    lines.join("; ")
}

#[cfg(test)]
mod tests {
    use super::one_line;

    #[derive(Debug, thiserror::Error)]
    #[error("cannot write {path}: {source}")]
    struct Wrote {
        path: String,
        source: std::io::Error,
    }

    #[derive(Debug, thiserror::Error)]
    #[error("session data: {0}")]
    struct Outer(#[source] Wrote);

    #[test]
    fn a_cause_the_message_already_prints_is_not_repeated() {
        let e = Outer(Wrote {
            path: "/s/ses-01/events.csv".into(),
            source: std::io::Error::from_raw_os_error(28),
        });
        let line = one_line(&e);
        assert_eq!(line.matches("No space left").count(), 1, "{line}");
        assert!(
            line.starts_with("session data: cannot write /s/ses-01/events.csv: No space left"),
            "{line}"
        );
        // A naive walk of the chain says it three times.
        let mut naive = e.to_string();
        let mut s = std::error::Error::source(&e);
        while let Some(c) = s {
            naive = format!("{naive}: {c}");
            s = c.source();
        }
        assert_eq!(naive.matches("No space left").count(), 3, "{naive}");
    }

    #[test]
    fn a_cause_over_several_lines_becomes_one() {
        let e = std::io::Error::other(
            "OpenCV(4.6.0) imgproc.cpp:1: error: (-215:Assertion failed) !ssize.empty()\n\
             in function 'resize'\n",
        );
        let line = one_line(&e);
        assert!(!line.contains('\n'), "{line:?}");
        assert!(
            line.ends_with("!ssize.empty(); in function 'resize'"),
            "{line}"
        );
    }

    #[test]
    fn causes_that_add_something_are_kept() {
        let e = Outer(Wrote {
            path: "/x".into(),
            source: std::io::Error::other("inner"),
        });
        assert_eq!(one_line(&e), "session data: cannot write /x: inner");
        let e = anyhow::anyhow!("inner").context("outer");
        assert_eq!(one_line(e.as_ref()), "outer: inner");
    }
}
