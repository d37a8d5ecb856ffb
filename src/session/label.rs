//! BIDS-style labels: the participant, placement, motion, task and segment
//! names that end up inside file and column names of the session data.
//!
//! A [`Label`] can only hold 1–32 ASCII letters and digits, so a label can
//! never carry a path separator, `..`, whitespace or anything a spreadsheet
//! or a shell would read differently; this is what keeps every path the store
//! builds inside the sessions root. This module only validates; it does not
//! decide which labels a study uses (that is the protocol's job).

use std::fmt;

use serde::{Deserialize, Serialize};

/// Longest label accepted, in characters.
pub const MAX_LABEL_LEN: usize = 32;

/// A validated label: 1–32 ASCII letters and digits (`[A-Za-z0-9]{1,32}`).
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Label(String);

/// Why a string is not a valid [`Label`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LabelError {
    /// The string is empty.
    #[error(
        "label is empty: a label is 1-{MAX_LABEL_LEN} ASCII letters and digits (A-Z, a-z, 0-9)"
    )]
    Empty,
    /// The string is longer than [`MAX_LABEL_LEN`] characters.
    #[error(
        "label {} is {len} characters long: a label is 1-{MAX_LABEL_LEN} ASCII letters and digits (A-Z, a-z, 0-9)",
        quoted(label)
    )]
    TooLong { label: String, len: usize },
    /// The string holds a character other than an ASCII letter or digit.
    #[error(
        "label {} has {found:?} at position {position}: a label is 1-{MAX_LABEL_LEN} ASCII letters and digits (A-Z, a-z, 0-9), with no spaces, punctuation, path separators or accents",
        quoted(label)
    )]
    BadChar {
        label: String,
        found: char,
        /// 0-based character position.
        position: usize,
    },
}

/// `s` quoted for a message: whole up to 40 characters, else its first 32
/// and an ellipsis, so that a pasted paragraph does not push the reason
/// off the investigator's screen (the length is in the message).
fn quoted(s: &str) -> String {
    if s.chars().count() <= 40 {
        format!("{s:?}")
    } else {
        let head: String = s.chars().take(MAX_LABEL_LEN).collect();
        format!("{:?}", format!("{head}…"))
    }
}

impl Label {
    /// Validate `s` as a label.
    pub fn new(s: &str) -> Result<Label, LabelError> {
        if s.is_empty() {
            return Err(LabelError::Empty);
        }
        if let Some((position, found)) = s
            .chars()
            .enumerate()
            .find(|(_, c)| !c.is_ascii_alphanumeric())
        {
            return Err(LabelError::BadChar {
                label: s.to_owned(),
                found,
                position,
            });
        }
        // Only ASCII is left, so bytes are characters.
        if s.len() > MAX_LABEL_LEN {
            return Err(LabelError::TooLong {
                label: s.to_owned(),
                len: s.len(),
            });
        }
        Ok(Label(s.to_owned()))
    }

    /// The label of a protocol id such as `self_selected` or `letter_u`:
    /// `_` and `-` separate words, which are joined in camelCase
    /// (`selfSelected`, `letterU`), the BIDS habit; the result is validated
    /// like any label. Ids that are already labels are returned unchanged.
    pub fn from_id(id: &str) -> Result<Label, LabelError> {
        if id.is_empty() {
            return Err(LabelError::Empty);
        }
        let mut out = String::with_capacity(id.len());
        for (k, word) in id.split(['_', '-']).enumerate() {
            let mut chars = word.chars();
            match chars.next() {
                Some(c) if k > 0 => {
                    out.push(c.to_ascii_uppercase());
                    out.extend(chars);
                }
                Some(_) => out.push_str(word),
                // `a__b`, a leading or trailing separator: not an id.
                None => {
                    return Err(LabelError::BadChar {
                        label: id.to_owned(),
                        found: id.chars().find(|c| *c == '_' || *c == '-').unwrap_or('_'),
                        position: id.find(['_', '-']).unwrap_or(0),
                    })
                }
            }
        }
        Label::new(&out).map_err(|e| match e {
            // Report the id the caller gave, not the camelCase form.
            LabelError::BadChar { found, .. } => LabelError::BadChar {
                label: id.to_owned(),
                found,
                position: id.chars().position(|c| c == found).unwrap_or(0),
            },
            LabelError::TooLong { len, .. } => LabelError::TooLong {
                label: id.to_owned(),
                len,
            },
            other => other,
        })
    }

    /// The label text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for Label {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for Label {
    type Err = LabelError;
    fn from_str(s: &str) -> Result<Label, LabelError> {
        Label::new(s)
    }
}

impl TryFrom<String> for Label {
    type Error = LabelError;
    fn try_from(s: String) -> Result<Label, LabelError> {
        Label::new(&s)
    }
}

impl From<Label> for String {
    fn from(l: Label) -> String {
        l.0
    }
}

impl AsRef<str> for Label {
    fn as_ref(&self) -> &str {
        &self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_letters_and_digits() {
        for ok in ["P03", "p", "7", "BIC", "selfselected", &"a".repeat(32)] {
            assert_eq!(Label::new(ok).unwrap().as_str(), ok);
        }
    }

    #[test]
    fn rejects_empty() {
        assert_eq!(Label::new(""), Err(LabelError::Empty));
    }

    #[test]
    fn rejects_path_tricks_naming_the_character() {
        let e = Label::new("../x").unwrap_err();
        assert_eq!(
            e,
            LabelError::BadChar {
                label: "../x".into(),
                found: '.',
                position: 0
            }
        );
        let msg = e.to_string();
        assert!(msg.contains("\"../x\""), "{msg}");
        assert!(msg.contains("letters and digits"), "{msg}");
        for bad in [
            "a/b", "a\\b", "P 03", " P03", "P03\n", "P-03", "P_03", "Pé", "P03\0",
        ] {
            assert!(
                matches!(Label::new(bad), Err(LabelError::BadChar { .. })),
                "{bad:?}"
            );
        }
    }

    #[test]
    fn rejects_unicode_digits_and_letters() {
        // char::is_alphanumeric would let these through.
        for bad in ["P٣", "Ｐ03", "Pß"] {
            assert!(Label::new(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn a_long_label_is_quoted_short_and_the_reason_is_whole() {
        let long = "P".repeat(300);
        let msg = Label::new(&long).unwrap_err().to_string();
        assert!(
            msg.starts_with(&format!(
                "label \"{}…\" is 300 characters long: ",
                "P".repeat(32)
            )),
            "{msg}"
        );
        assert!(msg.ends_with("(A-Z, a-z, 0-9)"), "{msg}");
        assert!(msg.len() < 160, "{msg}");
        let msg = Label::new(&format!("{long}!")).unwrap_err().to_string();
        assert!(msg.contains("…\" has '!' at position 300"), "{msg}");
        // A label short enough to read is quoted whole.
        let msg = Label::new(&"a".repeat(40)).unwrap_err().to_string();
        assert!(msg.contains(&format!("\"{}\"", "a".repeat(40))), "{msg}");
    }

    #[test]
    fn rejects_too_long_with_length() {
        let long = "a".repeat(33);
        assert_eq!(
            Label::new(&long),
            Err(LabelError::TooLong {
                label: long.clone(),
                len: 33
            })
        );
    }

    #[test]
    fn protocol_ids_become_camel_case_labels() {
        for (id, label) in [
            ("self_selected", "selfSelected"),
            ("letter_u", "letterU"),
            ("slow_sine", "slowSine"),
            ("BIC", "BIC"),
            ("prescribed", "prescribed"),
            ("two-dof", "twoDof"),
        ] {
            assert_eq!(Label::from_id(id).unwrap().as_str(), label);
        }
        assert_eq!(Label::from_id(""), Err(LabelError::Empty));
        for bad in ["_x", "x_", "a__b", "a.b", "../x", "a b"] {
            let e = Label::from_id(bad).unwrap_err();
            assert!(e.to_string().contains(&format!("{bad:?}")), "{e}");
        }
    }

    #[test]
    fn serde_validates() {
        let ok: Label = serde_json::from_str("\"P03\"").unwrap();
        assert_eq!(ok.as_str(), "P03");
        assert!(serde_json::from_str::<Label>("\"../etc\"").is_err());
        assert_eq!(serde_json::to_string(&ok).unwrap(), "\"P03\"");
    }
}
