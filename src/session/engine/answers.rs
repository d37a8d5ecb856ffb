//! Checking survey answers and intake entries against the protocol: which
//! items exist, which values a scale, choice or ranking admits, which intake
//! fields apply (`only_if`), and what is still missing before a step can be
//! confirmed.
//!
//! Pure functions over the validated protocol model; the engine decides when
//! they are asked and records the answers.

use std::collections::BTreeMap;

use crate::protocol::{Answering, Instrument, IntakeField, IntakeKind, ItemAnswer};

/// Answers given so far in one step, by item id (the newest wins).
pub type Answers = BTreeMap<String, String>;

/// The response code to record for `value` on `item` of `ins`, or why it is
/// not a valid answer.
pub fn check_survey(
    ins: &Instrument,
    answers: &Answers,
    item: &str,
    value: &str,
) -> Result<String, String> {
    let value = value.trim();
    match ins.kind.answering() {
        Answering::Ranking {
            options,
            allow_never,
            never_label,
        } => {
            if !options.iter().any(|o| o.id == item) {
                return Err(format!(
                    "{item:?} is not an option of {}; expected one of {}",
                    ins.id,
                    list(options.iter().map(|o| o.id.as_str()))
                ));
            }
            if allow_never && value.eq_ignore_ascii_case("never") {
                return Ok("never".into());
            }
            let n = options.len() as i64;
            let rank: i64 = value.parse().map_err(|_| {
                format!(
                    "rank {value:?} is not a whole number 1..={n}{}",
                    if allow_never {
                        format!(" or \"never\" ({never_label})")
                    } else {
                        String::new()
                    }
                )
            })?;
            if !(1..=n).contains(&rank) {
                return Err(format!("rank {rank} is outside 1..={n}"));
            }
            if let Some((other, _)) = answers
                .iter()
                .find(|(k, v)| k.as_str() != item && **v == rank.to_string())
            {
                return Err(format!("rank {rank} is already given to {other}"));
            }
            Ok(rank.to_string())
        }
        Answering::Items(each) => {
            if !ins.items.iter().any(|i| i.id == item) {
                return Err(format!(
                    "{item:?} is not an item of {}; expected one of {}",
                    ins.id,
                    list(ins.items.iter().map(|i| i.id.as_str()))
                ));
            }
            match each {
                ItemAnswer::Text => Ok(value.to_string()),
                ItemAnswer::Choice {
                    choices,
                    allow_other,
                } => {
                    // A listed code, or the participant's own words when
                    // the instrument allows them.
                    if choices.iter().any(|c| c.id == value) || (allow_other && !value.is_empty()) {
                        Ok(value.to_string())
                    } else {
                        Err(format!(
                            "{value:?} is not a choice of {}; expected one of {}",
                            ins.id,
                            list(choices.iter().map(|c| c.id.as_str()))
                        ))
                    }
                }
                ItemAnswer::Scale(scale) => {
                    let v: i64 = value.parse().map_err(|_| {
                        format!(
                            "{value:?} is not a whole number {}..={}",
                            scale.min, scale.max
                        )
                    })?;
                    if scale.contains(v) {
                        Ok(v.to_string())
                    } else {
                        Err(format!(
                            "{v} is outside the scale {}..={}",
                            scale.min, scale.max
                        ))
                    }
                }
            }
        }
    }
}

/// Required items of `ins` not yet answered.
pub fn missing_survey(ins: &Instrument, answers: &Answers) -> Vec<String> {
    unanswered(ins, answers, true)
}

/// Items (ranking: every option) of `ins` not answered; with
/// `required_only`, only the items that must be answered.
fn unanswered(ins: &Instrument, answers: &Answers, required_only: bool) -> Vec<String> {
    match ins.kind.answering() {
        Answering::Ranking { options, .. } => options
            .iter()
            .filter(|o| !answers.contains_key(&o.id))
            .map(|o| o.id.clone())
            .collect(),
        Answering::Items(_) => ins
            .items
            .iter()
            .filter(|i| (i.required || !required_only) && !answers.contains_key(&i.id))
            .map(|i| i.id.clone())
            .collect(),
    }
}

fn applies(field: &IntakeField, answers: &Answers) -> bool {
    field
        .only_if
        .as_ref()
        .is_none_or(|c| answers.get(&c.field) == Some(&c.equals))
}

/// The response code for intake field `item`, or why not.
pub fn check_intake(
    fields: &[IntakeField],
    answers: &Answers,
    item: &str,
    value: &str,
) -> Result<String, String> {
    let value = value.trim();
    let Some(field) = fields.iter().find(|f| f.id == item) else {
        return Err(format!(
            "{item:?} is not an intake field; expected one of {}",
            list(fields.iter().map(|f| f.id.as_str()))
        ));
    };
    if !applies(field, answers) {
        let c = field.only_if.as_ref().expect("only a condition can fail");
        return Err(format!(
            "{item} applies only when {} is {}",
            c.field, c.equals
        ));
    }
    match &field.kind {
        IntakeKind::Text => Ok(value.to_string()),
        IntakeKind::Choice { choices } => {
            if choices.iter().any(|c| c.id == value) {
                Ok(value.to_string())
            } else {
                Err(format!(
                    "{value:?} is not a choice of {item}; expected one of {}",
                    list(choices.iter().map(|c| c.id.as_str()))
                ))
            }
        }
        IntakeKind::Integer { min, max } => {
            let v: i64 = value
                .parse()
                .map_err(|_| format!("{item}: {value:?} is not a whole number"))?;
            if min.is_some_and(|m| v < m) || max.is_some_and(|m| v > m) {
                return Err(format!("{item}: {v} is outside {}", range(min, max)));
            }
            Ok(v.to_string())
        }
        IntakeKind::Number { min, max } => {
            let v: f64 = value
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| format!("{item}: {value:?} is not a number"))?;
            if min.is_some_and(|m| v < m) || max.is_some_and(|m| v > m) {
                return Err(format!("{item}: {v} is outside {}", range(min, max)));
            }
            Ok(value.to_string())
        }
    }
}

/// Items (ranking: options) of `ins` not answered, required or not: what a
/// skip leaves out.
pub fn unanswered_survey(ins: &Instrument, answers: &Answers) -> Vec<String> {
    unanswered(ins, answers, false)
}

/// Intake fields that apply and are not answered, required or not.
pub fn unanswered_intake(fields: &[IntakeField], answers: &Answers) -> Vec<String> {
    fields
        .iter()
        .filter(|f| applies(f, answers) && !answers.contains_key(&f.id))
        .map(|f| f.id.clone())
        .collect()
}

/// Required intake fields that apply and are not answered yet.
pub fn missing_intake(fields: &[IntakeField], answers: &Answers) -> Vec<String> {
    fields
        .iter()
        .filter(|f| f.required && applies(f, answers) && !answers.contains_key(&f.id))
        .map(|f| f.id.clone())
        .collect()
}

fn range<T: std::fmt::Display>(min: &Option<T>, max: &Option<T>) -> String {
    match (min, max) {
        (Some(a), Some(b)) => format!("{a}..={b}"),
        (Some(a), None) => format!(">= {a}"),
        (None, Some(b)) => format!("<= {b}"),
        (None, None) => "any".into(),
    }
}

fn list<'a>(items: impl Iterator<Item = &'a str>) -> String {
    items.collect::<Vec<_>>().join(", ")
}
