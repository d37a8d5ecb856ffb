//! The raw form of a protocol script: serde structs that mirror the TOML file
//! key for key, with nothing checked beyond types.
//!
//! Stage one of two (the ripgrep `lowargs` → `hiargs` split): every table
//! rejects unknown keys, and every value whose meaning is checked later is
//! wrapped in [`Spanned`] so that validation errors can point at the line and
//! column of the offending value, not just the file. Nothing here is public
//! outside the protocol module; the engine only ever sees the validated
//! [`crate::protocol::Protocol`].

use std::fmt;

use serde::de::{self, Deserializer, Visitor};
use serde::Deserialize;
use toml::Spanned;

pub(crate) type S<T> = Spanned<T>;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawProtocol {
    pub protocol: RawMeta,
    pub consent: RawConsent,
    #[serde(default)]
    pub intake_field: Vec<RawIntakeField>,
    #[serde(default)]
    pub instrument: Vec<RawInstrument>,
    pub placement: S<Vec<RawPlacement>>,
    pub one_dof: S<RawOneDof>,
    pub two_dof: Option<S<RawTwoDof>>,
    #[serde(default)]
    pub prompts: RawPrompts,
    pub step: S<Vec<RawStep>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawMeta {
    pub id: S<String>,
    pub title: S<String>,
    pub version: S<String>,
    #[serde(default)]
    pub description: String,
    pub seed: Option<S<i64>>,
    /// Frames per second the source must deliver (`smg source check`).
    pub frame_rate_hz: Option<S<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawConsent {
    pub text: S<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawChoice {
    pub id: S<String>,
    pub label: S<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawCondition {
    pub field: S<String>,
    pub equals: S<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawIntakeField {
    pub id: S<String>,
    pub kind: S<IntakeKindName>,
    pub label: S<String>,
    #[serde(default)]
    pub help: String,
    #[serde(default = "yes")]
    pub required: bool,
    pub choices: Option<S<Vec<RawChoice>>>,
    pub min: Option<S<f64>>,
    pub max: Option<S<f64>>,
    pub only_if: Option<S<RawCondition>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum IntakeKindName {
    Choice,
    Integer,
    Number,
    Text,
}

impl IntakeKindName {
    pub fn name(self) -> &'static str {
        match self {
            IntakeKindName::Choice => "choice",
            IntakeKindName::Integer => "integer",
            IntakeKindName::Number => "number",
            IntakeKindName::Text => "text",
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawInstrument {
    pub id: S<String>,
    pub kind: S<InstrumentKindName>,
    pub title: S<String>,
    #[serde(default)]
    pub prompt: String,
    pub scale: Option<S<Vec<S<i64>>>>,
    pub anchors: Option<S<Vec<String>>>,
    pub choices: Option<S<Vec<RawChoice>>>,
    pub allow_other: Option<S<bool>>,
    pub of: Option<S<String>>,
    pub options: Option<S<Vec<RawChoice>>>,
    pub allow_never: Option<S<bool>>,
    pub never_label: Option<S<String>>,
    #[serde(default)]
    pub item: Vec<RawItem>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum InstrumentKindName {
    Sam,
    Likert,
    FreeText,
    Choice,
    Ranking,
    Rating,
}

impl InstrumentKindName {
    pub fn name(self) -> &'static str {
        match self {
            InstrumentKindName::Sam => "sam",
            InstrumentKindName::Likert => "likert",
            InstrumentKindName::FreeText => "free_text",
            InstrumentKindName::Choice => "choice",
            InstrumentKindName::Ranking => "ranking",
            InstrumentKindName::Rating => "rating",
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawItem {
    pub id: S<String>,
    pub text: S<String>,
    pub anchors: Option<S<Vec<String>>>,
    #[serde(default = "yes")]
    pub required: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawPlacement {
    pub id: S<String>,
    pub location: S<String>,
    pub prescribed: S<String>,
    pub self_selected: S<Vec<S<String>>>,
    #[serde(default = "yes")]
    pub allow_other: bool,
    #[serde(default)]
    pub note: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawOneDof {
    pub motions: S<Vec<S<MotionName>>>,
    pub trials_per_motion: S<i64>,
    pub trial_length_s: S<f64>,
    pub recalibration_limit: S<RawLimit>,
    pub practice_limit_s: Option<S<RawLimit>>,
    #[serde(default = "yes")]
    pub calibrate_each_trial: bool,
    #[serde(default)]
    pub after_placement: Vec<S<String>>,
    pub segment: S<Vec<RawSegment>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum MotionName {
    Prescribed,
    SelfSelected,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSegment {
    pub id: S<String>,
    pub kind: S<SegmentKindName>,
    pub start_s: S<f64>,
    pub end_s: S<f64>,
    // stair
    pub levels: Option<S<Vec<S<f64>>>>,
    // stair and rapid
    pub move_s: Option<S<f64>>,
    // sine
    pub center: Option<S<f64>>,
    pub amplitude: Option<S<f64>>,
    pub period_s: Option<S<f64>>,
    pub phase_deg: Option<S<f64>>,
    // rapid
    pub min: Option<S<f64>>,
    pub max: Option<S<f64>>,
    pub dwell_min_s: Option<S<f64>>,
    pub dwell_max_s: Option<S<f64>>,
    pub min_jump: Option<S<f64>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum SegmentKindName {
    Stair,
    Sine,
    Rapid,
}

impl SegmentKindName {
    pub fn name(self) -> &'static str {
        match self {
            SegmentKindName::Stair => "stair",
            SegmentKindName::Sine => "sine",
            SegmentKindName::Rapid => "rapid",
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawTwoDof {
    pub placements: Option<S<Vec<S<String>>>>,
    pub recalibration_limit: S<RawLimit>,
    pub repositioning_limit: S<RawLimit>,
    pub practice_limit_s: Option<S<RawLimit>>,
    pub orthogonality_tolerance_deg: S<f64>,
    pub min_qualifying_fraction: S<f64>,
    #[serde(default)]
    pub after: Vec<S<String>>,
    pub task: S<Vec<RawTask>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawTask {
    pub id: S<String>,
    pub kind: S<TaskKindName>,
    pub speed: S<f64>,
    pub attempts: S<RawLimit>,
    pub hold_start_s: Option<S<f64>>,
    pub hold_end_s: Option<S<f64>>,
    // workspace
    pub directions_deg: Option<S<Vec<S<f64>>>>,
    // letter_u
    pub margin: Option<S<f64>>,
    // path
    pub points: Option<S<Vec<S<Vec<f64>>>>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum TaskKindName {
    Workspace,
    LetterU,
    Path,
}

impl TaskKindName {
    pub fn name(self) -> &'static str {
        match self {
            TaskKindName::Workspace => "workspace",
            TaskKindName::LetterU => "letter_u",
            TaskKindName::Path => "path",
        }
    }
}

/// `[prompts]`: made, with the checked `Prompts`, from the one table of
/// prompt keys in `plan.rs`.
pub(crate) use super::plan::RawPrompts;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawStep {
    pub id: S<String>,
    pub kind: S<StepKindName>,
    pub prompt: Option<S<String>>,
    pub instruments: Option<S<Vec<S<String>>>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum StepKindName {
    Consent,
    Intake,
    Survey,
    OneDof,
    TwoDof,
}

impl StepKindName {
    pub fn name(self) -> &'static str {
        match self {
            StepKindName::Consent => "consent",
            StepKindName::Intake => "intake",
            StepKindName::Survey => "survey",
            StepKindName::OneDof => "one_dof",
            StepKindName::TwoDof => "two_dof",
        }
    }
}

/// A count or duration that may be `"unbounded"` (the paper allows
/// unbounded practice and 2-DOF recalibrations, §IV-C/D). Range checks (no
/// negatives, whole numbers for counts) happen in validation, where the span
/// is at hand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum RawLimit {
    Unbounded,
    Number(f64),
}

impl<'de> Deserialize<'de> for RawLimit {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<RawLimit, D::Error> {
        struct LimitVisitor;
        impl Visitor<'_> for LimitVisitor {
            type Value = RawLimit;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a non-negative number or \"unbounded\"")
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<RawLimit, E> {
                Ok(RawLimit::Number(v as f64))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<RawLimit, E> {
                Ok(RawLimit::Number(v as f64))
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<RawLimit, E> {
                Ok(RawLimit::Number(v))
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<RawLimit, E> {
                if v == "unbounded" {
                    Ok(RawLimit::Unbounded)
                } else {
                    Err(E::invalid_value(de::Unexpected::Str(v), &self))
                }
            }
        }
        d.deserialize_any(LimitVisitor)
    }
}

fn yes() -> bool {
    true
}
