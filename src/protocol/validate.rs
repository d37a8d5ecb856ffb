//! Stage two of parsing: turns the raw serde form into the validated model,
//! rejecting every inconsistent study with the span of the offending value.
//!
//! Checks are done in dependency order (placements before the instruments
//! that rank them, instruments before the steps that name them) and the first
//! problem found is reported. Messages say what was found and what was
//! expected, and for duplicates where the first occurrence is, so that a
//! protocol author can fix the script from the one line alone.

use std::collections::HashMap;
use std::ops::Range;

use super::error::{Position, SpanError};
use super::model::*;
use super::raw::*;

/// The most trials per placement–motion combination a script may ask for
/// (stated in `docs/protocol.md`).
pub const MAX_TRIALS_PER_MOTION: i64 = 1000;

type R<T> = Result<T, SpanError>;

/// Everything validation produces; `Protocol` adds the name and hash.
pub(crate) struct Validated {
    pub meta: Meta,
    pub seed: u64,
    pub frame_rate_hz: f64,
    pub consent_text: String,
    pub intake: Vec<IntakeField>,
    pub instruments: Vec<Instrument>,
    pub placements: Vec<Placement>,
    pub one_dof: OneDof,
    pub two_dof: Option<TwoDof>,
    pub steps: Vec<Step>,
    pub prompts: super::plan::Prompts,
}

/// The source frame rate a script asks for when it names none: the seed
/// paper's 30 Hz (section III-A: 512 x 512 px at 30 Hz).
pub const DEFAULT_FRAME_RATE_HZ: f64 = 30.0;

/// Tolerance for comparing times and trajectory values written as decimals.
const EPS: f64 = 1e-9;
/// Continuity between segments is checked to this precision (screen
/// fractions); a sine's end value carries rounding from `sin`.
const CONTINUITY_EPS: f64 = 1e-6;

/// Intake ids that would collect a direct identifier (participants are known
/// by their label only; docs/codebook.md, folder and file names).
const IDENTIFYING_FIELDS: [&str; 9] = [
    "email",
    "phone",
    "address",
    "dob",
    "date_of_birth",
    "birth_date",
    "birthdate",
    "ssn",
    "mrn",
];

pub(crate) fn validate(raw: RawProtocol, text: &str) -> R<Validated> {
    let v = Validator { text };
    let meta = v.meta(&raw.protocol)?;
    let seed = match &raw.protocol.seed {
        None => 0,
        Some(s) if *s.get_ref() < 0 => {
            return Err(err(s, format!("seed must be >= 0, found {}", s.get_ref())))
        }
        Some(s) => *s.get_ref() as u64,
    };
    let frame_rate_hz = match &raw.protocol.frame_rate_hz {
        None => DEFAULT_FRAME_RATE_HZ,
        Some(r) if !(r.get_ref().is_finite() && (1.0..=1000.0).contains(r.get_ref())) => {
            return Err(err(
                r,
                format!(
                    "frame_rate_hz must be from 1 to 1000 frames per second, found {}",
                    r.get_ref()
                ),
            ))
        }
        Some(r) => *r.get_ref(),
    };
    let consent_text = v.nonblank(&raw.consent.text, "consent text")?;
    let intake = v.intake(&raw.intake_field)?;
    let placements = v.placements(&raw.placement)?;
    let instruments = v.instruments(&raw.instrument, &placements)?;
    let one_dof = v.one_dof(&raw.one_dof, &instruments)?;
    let two_dof = match &raw.two_dof {
        None => None,
        Some(t) => Some(v.two_dof(t, &placements, &instruments)?),
    };
    let steps = v.steps(&raw.step, &raw, &instruments, !intake.is_empty())?;
    let prompts = super::plan::Prompts::from_raw(&raw.prompts)?;
    Ok(Validated {
        meta,
        seed,
        frame_rate_hz,
        consent_text,
        intake,
        instruments,
        placements,
        one_dof,
        two_dof,
        steps,
        prompts,
    })
}

fn sp<T>(o: &Option<S<T>>) -> Option<Range<usize>> {
    o.as_ref().map(|s| s.span())
}

fn err<T>(s: &S<T>, message: impl std::fmt::Display) -> SpanError {
    SpanError::new(s.span(), message)
}

/// Formats a number of seconds or a fraction without noise (`120`, `0.5`).
fn num(x: f64) -> String {
    let r = (x * 1e6).round() / 1e6;
    format!("{r}")
}

fn is_ident(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic())
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

struct Validator<'t> {
    text: &'t str,
}

impl Validator<'_> {
    fn line_of(&self, span: &Range<usize>) -> usize {
        Position::of_offset(self.text, span.start).line
    }

    /// Rejects a second use of an id within one namespace, naming the line
    /// of the first.
    fn unique<'a>(
        &self,
        seen: &mut HashMap<&'a str, Range<usize>>,
        id: &'a S<String>,
        what: &str,
    ) -> R<()> {
        if let Some(first) = seen.get(id.get_ref().as_str()) {
            return Err(err(
                id,
                format!(
                    "{what} \"{}\" is used twice (first at line {})",
                    id.get_ref(),
                    self.line_of(first)
                ),
            ));
        }
        seen.insert(id.get_ref(), id.span());
        Ok(())
    }

    fn ident(&self, id: &S<String>, what: &str) -> R<String> {
        if !is_ident(id.get_ref()) {
            return Err(err(
                id,
                format!(
                    "{what} \"{}\" is not a valid id: expected a letter followed by letters, digits or _",
                    id.get_ref()
                ),
            ));
        }
        Ok(id.get_ref().clone())
    }

    fn nonblank(&self, s: &S<String>, what: &str) -> R<String> {
        if s.get_ref().trim().is_empty() {
            return Err(err(s, format!("{what} must not be empty")));
        }
        Ok(s.get_ref().clone())
    }

    fn meta(&self, m: &RawMeta) -> R<Meta> {
        Ok(Meta {
            id: self.ident(&m.id, "protocol id")?,
            title: self.nonblank(&m.title, "protocol title")?,
            version: self.nonblank(&m.version, "protocol version")?,
            description: m.description.clone(),
        })
    }

    fn choices(&self, list: &S<Vec<RawChoice>>, what: &str) -> R<Vec<Choice>> {
        if list.get_ref().is_empty() {
            return Err(err(list, format!("{what} must list at least one choice")));
        }
        let mut seen = HashMap::new();
        let mut out = Vec::new();
        for c in list.get_ref() {
            let id = self.ident(&c.id, "choice id")?;
            self.unique(&mut seen, &c.id, "choice id")?;
            let label = self.nonblank(&c.label, "choice label")?;
            out.push(Choice { id, label });
        }
        Ok(out)
    }

    fn intake(&self, fields: &[RawIntakeField]) -> R<Vec<IntakeField>> {
        let mut seen = HashMap::new();
        let mut out: Vec<IntakeField> = Vec::new();
        for f in fields {
            let id = self.ident(&f.id, "intake field id")?;
            self.unique(&mut seen, &f.id, "intake field id")?;
            let lower = id.to_ascii_lowercase();
            if lower.contains("name") || IDENTIFYING_FIELDS.contains(&lower.as_str()) {
                return Err(err(
                    &f.id,
                    format!(
                        "intake field \"{id}\" would collect a direct identifier; participants are known only by their label"
                    ),
                ));
            }
            let label = self.nonblank(&f.label, "intake field label")?;
            let kind_name = *f.kind.get_ref();
            let forbid = |o: Option<Range<usize>>, key: &str| -> R<()> {
                match o {
                    Some(span) => Err(SpanError::new(
                        span,
                        format!(
                            "key `{key}` does not apply to an intake field of kind {}",
                            kind_name.name()
                        ),
                    )),
                    None => Ok(()),
                }
            };
            let kind = match kind_name {
                IntakeKindName::Choice => {
                    forbid(f.min.as_ref().map(|s| s.span()), "min")?;
                    forbid(f.max.as_ref().map(|s| s.span()), "max")?;
                    let Some(choices) = &f.choices else {
                        return Err(err(
                            &f.kind,
                            format!("intake field \"{id}\" of kind choice needs `choices`"),
                        ));
                    };
                    IntakeKind::Choice {
                        choices: self.choices(choices, "intake field choices")?,
                    }
                }
                IntakeKindName::Integer | IntakeKindName::Number => {
                    forbid(f.choices.as_ref().map(|s| s.span()), "choices")?;
                    if let (Some(lo), Some(hi)) = (&f.min, &f.max) {
                        if lo.get_ref() > hi.get_ref() {
                            return Err(err(
                                hi,
                                format!(
                                    "max {} is below min {}",
                                    num(*hi.get_ref()),
                                    num(*lo.get_ref())
                                ),
                            ));
                        }
                    }
                    if kind_name == IntakeKindName::Integer {
                        let whole = |o: &Option<S<f64>>| -> R<Option<i64>> {
                            match o {
                                None => Ok(None),
                                Some(s) if s.get_ref().fract() != 0.0 => Err(err(
                                    s,
                                    format!(
                                        "expected a whole number for an integer field, found {}",
                                        s.get_ref()
                                    ),
                                )),
                                Some(s) => Ok(Some(*s.get_ref() as i64)),
                            }
                        };
                        IntakeKind::Integer {
                            min: whole(&f.min)?,
                            max: whole(&f.max)?,
                        }
                    } else {
                        IntakeKind::Number {
                            min: f.min.as_ref().map(|s| *s.get_ref()),
                            max: f.max.as_ref().map(|s| *s.get_ref()),
                        }
                    }
                }
                IntakeKindName::Text => {
                    forbid(f.choices.as_ref().map(|s| s.span()), "choices")?;
                    forbid(f.min.as_ref().map(|s| s.span()), "min")?;
                    forbid(f.max.as_ref().map(|s| s.span()), "max")?;
                    IntakeKind::Text
                }
            };
            let only_if = match &f.only_if {
                None => None,
                Some(c) => {
                    let c = c.get_ref();
                    let target = c.field.get_ref();
                    let Some(earlier) = out.iter().find(|e| &e.id == target) else {
                        return Err(err(
                            &c.field,
                            format!(
                                "only_if names field \"{target}\", which is not an earlier intake field"
                            ),
                        ));
                    };
                    let IntakeKind::Choice { choices } = &earlier.kind else {
                        return Err(err(
                            &c.field,
                            format!("only_if field \"{target}\" must be of kind choice"),
                        ));
                    };
                    if !choices.iter().any(|ch| &ch.id == c.equals.get_ref()) {
                        let ids: Vec<&str> = choices.iter().map(|ch| ch.id.as_str()).collect();
                        return Err(err(
                            &c.equals,
                            format!(
                                "\"{}\" is not a choice of \"{target}\": expected one of {}",
                                c.equals.get_ref(),
                                ids.join(", ")
                            ),
                        ));
                    }
                    Some(Condition {
                        field: target.clone(),
                        equals: c.equals.get_ref().clone(),
                    })
                }
            };
            out.push(IntakeField {
                id,
                label,
                help: f.help.clone(),
                required: f.required,
                kind,
                only_if,
            });
        }
        Ok(out)
    }

    fn placements(&self, list: &S<Vec<RawPlacement>>) -> R<Vec<Placement>> {
        if list.get_ref().is_empty() {
            return Err(err(
                list,
                "the protocol defines no placements: expected at least one [[placement]]",
            ));
        }
        let mut seen = HashMap::new();
        let mut out = Vec::new();
        for p in list.get_ref() {
            let id = p.id.get_ref();
            // Placement ids go into BIDS-style file names (docs/codebook.md).
            if id.is_empty() || !id.chars().all(|c| c.is_ascii_alphanumeric()) {
                return Err(err(
                    &p.id,
                    format!("placement id \"{id}\" must be letters and digits only (it is used in file names)"),
                ));
            }
            self.unique(&mut seen, &p.id, "placement id")?;
            let mut motions = HashMap::new();
            let mut self_selected = Vec::new();
            for m in p.self_selected.get_ref() {
                self.nonblank(m, "self-selected motion")?;
                self.unique(&mut motions, m, "self-selected motion")?;
                self_selected.push(m.get_ref().clone());
            }
            if self_selected.is_empty() && !p.allow_other {
                return Err(err(
                    &p.self_selected,
                    format!("placement \"{id}\" offers no self-selected motion: list some or set allow_other = true"),
                ));
            }
            out.push(Placement {
                id: id.clone(),
                location: self.nonblank(&p.location, "placement location")?,
                prescribed: self.nonblank(&p.prescribed, "prescribed motion")?,
                self_selected,
                allow_other: p.allow_other,
                note: p.note.clone(),
            });
        }
        Ok(out)
    }

    fn scale(&self, s: &S<Vec<S<i64>>>) -> R<Scale> {
        let v = s.get_ref();
        if v.len() != 2 {
            return Err(err(
                s,
                format!("scale must be [min, max], found {} numbers", v.len()),
            ));
        }
        let (min, max) = (*v[0].get_ref(), *v[1].get_ref());
        if min >= max {
            return Err(err(
                s,
                format!("scale [{min}, {max}] is empty: expected min < max"),
            ));
        }
        if max - min > 100 {
            return Err(err(
                s,
                format!("scale [{min}, {max}] has more than 101 points"),
            ));
        }
        Ok(Scale { min, max })
    }

    fn anchors(&self, a: &S<Vec<String>>, scale: Scale) -> R<Vec<String>> {
        let n = a.get_ref().len();
        if n != 2 && n != scale.points() {
            return Err(err(
                a,
                format!(
                    "expected 2 anchors (low, high) or one per scale point ({}), found {n}",
                    scale.points()
                ),
            ));
        }
        if a.get_ref().iter().any(|s| s.trim().is_empty()) {
            return Err(err(a, "anchor labels must not be empty"));
        }
        Ok(a.get_ref().clone())
    }

    fn instruments(&self, list: &[RawInstrument], placements: &[Placement]) -> R<Vec<Instrument>> {
        let mut seen = HashMap::new();
        let mut out = Vec::new();
        for ins in list {
            let id = self.ident(&ins.id, "instrument id")?;
            self.unique(&mut seen, &ins.id, "instrument id")?;
            let title = self.nonblank(&ins.title, "instrument title")?;
            let kind_name = *ins.kind.get_ref();
            let forbid = |span: Option<Range<usize>>, key: &str| -> R<()> {
                match span {
                    Some(span) => Err(SpanError::new(
                        span,
                        format!(
                            "key `{key}` does not apply to a {} instrument",
                            kind_name.name()
                        ),
                    )),
                    None => Ok(()),
                }
            };
            let scaled = matches!(
                kind_name,
                InstrumentKindName::Sam | InstrumentKindName::Likert | InstrumentKindName::Rating
            );
            if !scaled {
                forbid(sp(&ins.scale), "scale")?;
                forbid(sp(&ins.anchors), "anchors")?;
            }
            if kind_name != InstrumentKindName::Choice {
                forbid(sp(&ins.choices), "choices")?;
                forbid(sp(&ins.allow_other), "allow_other")?;
            }
            if kind_name != InstrumentKindName::Ranking {
                forbid(sp(&ins.of), "of")?;
                forbid(sp(&ins.options), "options")?;
                forbid(sp(&ins.allow_never), "allow_never")?;
                forbid(sp(&ins.never_label), "never_label")?;
            }
            if kind_name == InstrumentKindName::Sam {
                // SAM anchors differ per dimension, so they live on the items.
                forbid(sp(&ins.anchors), "anchors")?;
            }
            let scale = match (&ins.scale, kind_name) {
                (Some(s), _) => Some(self.scale(s)?),
                // The SAM is a 9-point scale (Bradley & Lang 1994).
                (None, InstrumentKindName::Sam) => Some(Scale { min: 1, max: 9 }),
                (None, InstrumentKindName::Likert | InstrumentKindName::Rating) => {
                    return Err(err(
                        &ins.kind,
                        format!(
                            "instrument \"{id}\" of kind {} needs `scale = [min, max]`",
                            kind_name.name()
                        ),
                    ))
                }
                (None, _) => None,
            };
            let shared_anchors = match (&ins.anchors, scale) {
                (Some(a), Some(s)) => Some(self.anchors(a, s)?),
                _ => None,
            };
            let kind = match kind_name {
                InstrumentKindName::Sam => InstrumentKind::Sam {
                    scale: scale.expect("defaulted"),
                },
                InstrumentKindName::Likert => InstrumentKind::Likert {
                    scale: scale.expect("required above"),
                },
                InstrumentKindName::Rating => InstrumentKind::Rating {
                    scale: scale.expect("required above"),
                },
                InstrumentKindName::FreeText => InstrumentKind::FreeText,
                InstrumentKindName::Choice => {
                    let Some(c) = &ins.choices else {
                        return Err(err(
                            &ins.kind,
                            format!("instrument \"{id}\" of kind choice needs `choices`"),
                        ));
                    };
                    InstrumentKind::Choice {
                        choices: self.choices(c, "instrument choices")?,
                        allow_other: ins.allow_other.as_ref().is_some_and(|b| *b.get_ref()),
                    }
                }
                InstrumentKindName::Ranking => {
                    let options = match (&ins.of, &ins.options) {
                        (Some(of), None) if of.get_ref() == "placements" => placements
                            .iter()
                            .map(|p| Choice {
                                id: p.id.clone(),
                                label: format!("{} ({})", p.id, p.location),
                            })
                            .collect(),
                        (Some(of), None) => {
                            return Err(err(
                                of,
                                format!(
                                    "cannot rank \"{}\": expected of = \"placements\"",
                                    of.get_ref()
                                ),
                            ))
                        }
                        (None, Some(o)) => self.choices(o, "ranking options")?,
                        (Some(of), Some(_)) => {
                            return Err(err(of, "give either `of` or `options`, not both"))
                        }
                        (None, None) => {
                            return Err(err(
                                &ins.kind,
                                format!("ranking \"{id}\" needs of = \"placements\" or `options`"),
                            ))
                        }
                    };
                    let allow_never = ins.allow_never.as_ref().is_some_and(|b| *b.get_ref());
                    if let (Some(l), false) = (&ins.never_label, allow_never) {
                        return Err(err(l, "never_label needs allow_never = true"));
                    }
                    let never_label = match &ins.never_label {
                        Some(l) => self.nonblank(l, "never_label")?,
                        None => "never".to_string(),
                    };
                    InstrumentKind::Ranking {
                        options,
                        allow_never,
                        never_label,
                    }
                }
            };
            let items = self.items(ins, &id, &kind, shared_anchors)?;
            out.push(Instrument {
                id,
                title,
                prompt: ins.prompt.clone(),
                kind,
                items,
            });
        }
        Ok(out)
    }

    fn items(
        &self,
        ins: &RawInstrument,
        id: &str,
        kind: &InstrumentKind,
        shared_anchors: Option<Vec<String>>,
    ) -> R<Vec<Item>> {
        if let InstrumentKind::Ranking { .. } = kind {
            if let Some(first) = ins.item.first() {
                return Err(err(
                    &first.id,
                    "ranking instruments take no [[instrument.item]]: their options are ranked",
                ));
            }
            return Ok(Vec::new());
        }
        if ins.item.is_empty() {
            return Err(err(
                &ins.id,
                format!(
                    "instrument \"{id}\" has no items: expected at least one [[instrument.item]]"
                ),
            ));
        }
        let mut seen = HashMap::new();
        let mut items = Vec::new();
        for it in &ins.item {
            let item_id = self.ident(&it.id, "item id")?;
            self.unique(&mut seen, &it.id, "item id")?;
            let text = self.nonblank(&it.text, "item text")?;
            let anchors = match (kind.scale(), &it.anchors) {
                (None, Some(a)) => {
                    return Err(err(
                        a,
                        format!(
                            "anchors do not apply to items of a {} instrument",
                            kind.name()
                        ),
                    ))
                }
                (None, None) => Vec::new(),
                (Some(s), Some(a)) => self.anchors(a, s)?,
                (Some(_), None) => match &shared_anchors {
                    Some(a) => a.clone(),
                    None => {
                        return Err(err(
                            &it.id,
                            format!(
                                "item \"{item_id}\" needs anchors (on the item or the instrument)"
                            ),
                        ))
                    }
                },
            };
            items.push(Item {
                id: item_id,
                text,
                anchors,
                required: it.required,
            });
        }
        if let InstrumentKind::Sam { .. } = kind {
            // §IV-B: the SAM's three dimensions, no more, no fewer.
            for it in &ins.item {
                if !["valence", "arousal", "dominance"].contains(&it.id.get_ref().as_str()) {
                    return Err(err(
                        &it.id,
                        format!(
                            "SAM item \"{}\" is not a SAM dimension: expected valence, arousal or dominance",
                            it.id.get_ref()
                        ),
                    ));
                }
            }
            for dim in ["valence", "arousal", "dominance"] {
                if !items.iter().any(|i| i.id == dim) {
                    return Err(err(
                        &ins.id,
                        format!("SAM instrument \"{id}\" lacks the item \"{dim}\""),
                    ));
                }
            }
        }
        Ok(items)
    }

    fn instrument_refs(&self, refs: &[S<String>], instruments: &[Instrument]) -> R<Vec<String>> {
        let mut seen = HashMap::new();
        let mut out = Vec::new();
        for r in refs {
            if !instruments.iter().any(|i| &i.id == r.get_ref()) {
                let known: Vec<&str> = instruments.iter().map(|i| i.id.as_str()).collect();
                return Err(err(
                    r,
                    format!(
                        "unknown instrument \"{}\": expected one of {}",
                        r.get_ref(),
                        if known.is_empty() {
                            "the [[instrument]] ids (none are defined)".to_string()
                        } else {
                            known.join(", ")
                        }
                    ),
                ));
            }
            self.unique(&mut seen, r, "instrument")?;
            out.push(r.get_ref().clone());
        }
        Ok(out)
    }

    fn count(&self, s: &S<RawLimit>, what: &str) -> R<Limit> {
        match *s.get_ref() {
            RawLimit::Unbounded => Ok(Limit::Unbounded),
            RawLimit::Number(n) if n < 0.0 || n.fract() != 0.0 || n > u32::MAX as f64 => Err(err(
                s,
                format!(
                    "{what} must be a whole number from 0 to {} or \"unbounded\", found {n}",
                    u32::MAX
                ),
            )),
            RawLimit::Number(n) => Ok(Limit::AtMost(n as u32)),
        }
    }

    fn duration_limit(&self, s: &Option<S<RawLimit>>, what: &str) -> R<Option<f64>> {
        match s.as_ref().map(|s| (s, *s.get_ref())) {
            None | Some((_, RawLimit::Unbounded)) => Ok(None),
            Some((_, RawLimit::Number(n))) if n > 0.0 && n.is_finite() => Ok(Some(n)),
            Some((s, RawLimit::Number(n))) => Err(err(
                s,
                format!("{what} must be a positive number of seconds or \"unbounded\", found {n}"),
            )),
        }
    }

    fn positive(&self, s: &S<f64>, what: &str) -> R<f64> {
        let x = *s.get_ref();
        if !(x > 0.0 && x.is_finite()) {
            return Err(err(
                s,
                format!("{what} must be greater than 0, found {}", num(x)),
            ));
        }
        Ok(x)
    }

    fn non_negative(&self, s: &S<f64>, what: &str) -> R<f64> {
        let x = *s.get_ref();
        if !(x >= 0.0 && x.is_finite()) {
            return Err(err(s, format!("{what} must be >= 0, found {}", num(x))));
        }
        Ok(x)
    }

    fn fraction(&self, s: &S<f64>, what: &str) -> R<f64> {
        let x = *s.get_ref();
        if !(0.0..=1.0).contains(&x) {
            return Err(err(
                s,
                format!(
                    "{what} must be a screen fraction in [0, 1], found {}",
                    num(x)
                ),
            ));
        }
        Ok(x)
    }

    fn one_dof(&self, s: &S<RawOneDof>, instruments: &[Instrument]) -> R<OneDof> {
        let o = s.get_ref();
        if o.motions.get_ref().is_empty() {
            return Err(err(
                &o.motions,
                "motions must name at least one of prescribed, self_selected",
            ));
        }
        let mut motions = Vec::new();
        for m in o.motions.get_ref() {
            let kind = match m.get_ref() {
                MotionName::Prescribed => MotionKind::Prescribed,
                MotionName::SelfSelected => MotionKind::SelfSelected,
            };
            if motions.contains(&kind) {
                return Err(err(m, format!("motion \"{kind}\" is listed twice")));
            }
            motions.push(kind);
        }
        let trials = *o.trials_per_motion.get_ref();
        if !(1..=MAX_TRIALS_PER_MOTION).contains(&trials) {
            return Err(err(
                &o.trials_per_motion,
                format!(
                    "trials_per_motion must be from 1 to {MAX_TRIALS_PER_MOTION}, found {trials}"
                ),
            ));
        }
        let trial_length_s = self.positive(&o.trial_length_s, "trial_length_s")?;
        let recalibration_limit = self.count(&o.recalibration_limit, "recalibration_limit")?;
        let practice_limit_s = self.duration_limit(&o.practice_limit_s, "practice_limit_s")?;
        let after_placement = self.instrument_refs(&o.after_placement, instruments)?;
        let segments = self.segments(&o.segment, trial_length_s, &o.trial_length_s)?;
        Ok(OneDof {
            motions,
            trials_per_motion: trials as u32,
            trial_length_s,
            recalibration_limit,
            practice_limit_s,
            calibrate_each_trial: o.calibrate_each_trial,
            after_placement,
            segments,
        })
    }

    fn segments(
        &self,
        list: &S<Vec<RawSegment>>,
        trial_length_s: f64,
        trial_span: &S<f64>,
    ) -> R<Vec<Segment>> {
        if list.get_ref().is_empty() {
            return Err(err(
                list,
                "the trial has no segments: expected at least one [[one_dof.segment]]",
            ));
        }
        let mut seen = HashMap::new();
        let mut out: Vec<Segment> = Vec::new();
        // The value the previous segment ends at, when known before a seed is
        // chosen (rapid segments end wherever their random sequence does).
        let mut prev_end_value: Option<f64> = None;
        for raw in list.get_ref() {
            let id = self.ident(&raw.id, "segment id")?;
            self.unique(&mut seen, &raw.id, "segment id")?;
            let start = self.non_negative(&raw.start_s, "start_s")?;
            let end = *raw.end_s.get_ref();
            if !end.is_finite() || end <= start + EPS {
                return Err(err(
                    &raw.end_s,
                    format!(
                        "segment \"{id}\" ends at {} s, not after its start at {} s",
                        num(end),
                        num(start)
                    ),
                ));
            }
            match out.last() {
                None if start.abs() > EPS => {
                    return Err(err(
                        &raw.start_s,
                        format!("the first segment must start at 0 s, found {} s", num(start)),
                    ))
                }
                Some(prev) if start < prev.end_s - EPS => {
                    return Err(err(
                        &raw.start_s,
                        format!(
                            "segment \"{id}\" starts at {} s and overlaps \"{}\", which ends at {} s",
                            num(start),
                            prev.id,
                            num(prev.end_s)
                        ),
                    ))
                }
                Some(prev) if start > prev.end_s + EPS => {
                    return Err(err(
                        &raw.start_s,
                        format!(
                            "segment \"{id}\" starts at {} s, leaving a gap after \"{}\", which ends at {} s: segments must tile the trial",
                            num(start),
                            prev.id,
                            num(prev.end_s)
                        ),
                    ))
                }
                _ => {}
            }
            if end > trial_length_s + EPS {
                return Err(err(
                    &raw.end_s,
                    format!(
                        "segment \"{id}\" ends at {} s, past the end of the {} s trial",
                        num(end),
                        num(trial_length_s)
                    ),
                ));
            }
            let kind = self.segment_kind(raw, &id, end - start)?;
            if let SegmentKind::Sine { .. } = kind {
                let first = sine_value(&kind, 0.0);
                match (out.last(), prev_end_value) {
                    (Some(prev), None) => {
                        return Err(err(
                            &raw.kind,
                            format!(
                                "a sine segment cannot follow the rapid segment \"{}\": its end value depends on the seed, so the target would jump",
                                prev.id
                            ),
                        ))
                    }
                    (Some(prev), Some(v)) if (v - first).abs() > CONTINUITY_EPS => {
                        return Err(err(
                            &raw.kind,
                            format!(
                                "segment \"{id}\" starts at {} but \"{}\" ends at {}: the target must not jump between segments (adjust center/phase_deg or the previous segment)",
                                num(first),
                                prev.id,
                                num(v)
                            ),
                        ))
                    }
                    _ => {}
                }
            }
            prev_end_value = match &kind {
                SegmentKind::Stair { levels, .. } => levels.last().copied(),
                SegmentKind::Sine { .. } => Some(sine_value(&kind, end - start)),
                SegmentKind::Rapid { .. } => None,
            };
            out.push(Segment {
                id,
                start_s: start,
                end_s: end,
                kind,
            });
        }
        let last = out.last().expect("non-empty");
        if (last.end_s - trial_length_s).abs() > EPS {
            let raw_last = list.get_ref().last().expect("non-empty");
            return Err(err(
                &raw_last.end_s,
                format!(
                    "the last segment \"{}\" ends at {} s but the trial lasts {} s (trial_length_s at line {}): segments must tile the trial",
                    last.id,
                    num(last.end_s),
                    num(trial_length_s),
                    self.line_of(&trial_span.span())
                ),
            ));
        }
        Ok(out)
    }

    fn segment_kind(&self, raw: &RawSegment, id: &str, duration: f64) -> R<SegmentKind> {
        let kind_name = raw.kind.get_ref().name();
        let forbid = |o: &Option<S<f64>>, key: &str| -> R<()> {
            match o {
                Some(s) => Err(err(
                    s,
                    format!("key `{key}` does not apply to a {kind_name} segment"),
                )),
                None => Ok(()),
            }
        };
        let need = |o: &Option<S<f64>>, key: &str| -> R<S<f64>> {
            match o {
                Some(s) => Ok(s.clone()),
                None => Err(err(
                    &raw.kind,
                    format!("segment \"{id}\" of kind {kind_name} needs `{key}`"),
                )),
            }
        };
        let stair = *raw.kind.get_ref() == SegmentKindName::Stair;
        if !stair {
            if let Some(l) = &raw.levels {
                return Err(err(
                    l,
                    format!("key `levels` does not apply to a {kind_name} segment"),
                ));
            }
        }
        match raw.kind.get_ref() {
            SegmentKindName::Stair => {
                for (o, k) in [
                    (&raw.center, "center"),
                    (&raw.amplitude, "amplitude"),
                    (&raw.period_s, "period_s"),
                    (&raw.phase_deg, "phase_deg"),
                    (&raw.min, "min"),
                    (&raw.max, "max"),
                    (&raw.dwell_min_s, "dwell_min_s"),
                    (&raw.dwell_max_s, "dwell_max_s"),
                    (&raw.min_jump, "min_jump"),
                ] {
                    forbid(o, k)?;
                }
                let Some(levels) = &raw.levels else {
                    return Err(err(
                        &raw.kind,
                        format!("segment \"{id}\" of kind stair needs `levels`"),
                    ));
                };
                if levels.get_ref().is_empty() {
                    return Err(err(levels, "levels must list at least one level"));
                }
                let mut out = Vec::new();
                for l in levels.get_ref() {
                    out.push(self.fraction(l, "a stair level")?);
                }
                let move_span = need(&raw.move_s, "move_s")?;
                let move_s = self.non_negative(&move_span, "move_s")?;
                let step = duration / out.len() as f64;
                if move_s > step + EPS {
                    return Err(err(
                        &move_span,
                        format!(
                            "move_s {} is longer than each of the {} steps ({} s)",
                            num(move_s),
                            out.len(),
                            num(step)
                        ),
                    ));
                }
                Ok(SegmentKind::Stair {
                    levels: out,
                    move_s,
                })
            }
            SegmentKindName::Sine => {
                for (o, k) in [
                    (&raw.move_s, "move_s"),
                    (&raw.min, "min"),
                    (&raw.max, "max"),
                    (&raw.dwell_min_s, "dwell_min_s"),
                    (&raw.dwell_max_s, "dwell_max_s"),
                    (&raw.min_jump, "min_jump"),
                ] {
                    forbid(o, k)?;
                }
                let center = self.fraction(&need(&raw.center, "center")?, "center")?;
                let amp_span = need(&raw.amplitude, "amplitude")?;
                let amplitude = self.positive(&amp_span, "amplitude")?;
                if center - amplitude < -EPS || center + amplitude > 1.0 + EPS {
                    return Err(err(
                        &amp_span,
                        format!(
                            "center {} ± amplitude {} leaves the screen: expected center ± amplitude within [0, 1]",
                            num(center),
                            num(amplitude)
                        ),
                    ));
                }
                let period_s = self.positive(&need(&raw.period_s, "period_s")?, "period_s")?;
                let phase_deg = match &raw.phase_deg {
                    None => 0.0,
                    Some(p) if p.get_ref().is_finite() => *p.get_ref(),
                    Some(p) => return Err(err(p, "phase_deg must be a finite number")),
                };
                Ok(SegmentKind::Sine {
                    center,
                    amplitude,
                    period_s,
                    phase_deg,
                })
            }
            SegmentKindName::Rapid => {
                for (o, k) in [
                    (&raw.center, "center"),
                    (&raw.amplitude, "amplitude"),
                    (&raw.period_s, "period_s"),
                    (&raw.phase_deg, "phase_deg"),
                ] {
                    forbid(o, k)?;
                }
                let min = self.fraction(&need(&raw.min, "min")?, "min")?;
                let max_span = need(&raw.max, "max")?;
                let max = self.fraction(&max_span, "max")?;
                if max <= min {
                    return Err(err(
                        &max_span,
                        format!("max {} must be above min {}", num(max), num(min)),
                    ));
                }
                let dwell_min_s =
                    self.positive(&need(&raw.dwell_min_s, "dwell_min_s")?, "dwell_min_s")?;
                let dmax_span = need(&raw.dwell_max_s, "dwell_max_s")?;
                let dwell_max_s = self.positive(&dmax_span, "dwell_max_s")?;
                if dwell_max_s < dwell_min_s {
                    return Err(err(
                        &dmax_span,
                        format!(
                            "dwell_max_s {} is below dwell_min_s {}",
                            num(dwell_max_s),
                            num(dwell_min_s)
                        ),
                    ));
                }
                let move_s = self.non_negative(&need(&raw.move_s, "move_s")?, "move_s")?;
                let min_jump = match &raw.min_jump {
                    None => 0.0,
                    Some(j) => {
                        let x = self.non_negative(j, "min_jump")?;
                        // Beyond half the range some levels would have no
                        // admissible successor.
                        if x > (max - min) / 2.0 + EPS {
                            return Err(err(
                                j,
                                format!(
                                    "min_jump {} exceeds half the range [{}, {}]",
                                    num(x),
                                    num(min),
                                    num(max)
                                ),
                            ));
                        }
                        x
                    }
                };
                Ok(SegmentKind::Rapid {
                    min,
                    max,
                    dwell_min_s,
                    dwell_max_s,
                    move_s,
                    min_jump,
                })
            }
        }
    }

    fn two_dof(
        &self,
        s: &S<RawTwoDof>,
        placements: &[Placement],
        instruments: &[Instrument],
    ) -> R<TwoDof> {
        let t = s.get_ref();
        let chosen = match &t.placements {
            None => placements.iter().map(|p| p.id.clone()).collect(),
            Some(list) => {
                if list.get_ref().is_empty() {
                    return Err(err(
                        list,
                        "two_dof.placements must list at least one placement",
                    ));
                }
                let mut seen = HashMap::new();
                let mut out = Vec::new();
                for p in list.get_ref() {
                    if !placements.iter().any(|q| &q.id == p.get_ref()) {
                        let ids: Vec<&str> = placements.iter().map(|q| q.id.as_str()).collect();
                        return Err(err(
                            p,
                            format!(
                                "unknown placement \"{}\": expected one of {}",
                                p.get_ref(),
                                ids.join(", ")
                            ),
                        ));
                    }
                    self.unique(&mut seen, p, "placement")?;
                    out.push(p.get_ref().clone());
                }
                out
            }
        };
        let tol = *t.orthogonality_tolerance_deg.get_ref();
        if !(tol > 0.0 && tol < 90.0) {
            return Err(err(
                &t.orthogonality_tolerance_deg,
                format!(
                    "orthogonality_tolerance_deg must be between 0 and 90, found {}",
                    num(tol)
                ),
            ));
        }
        let frac = *t.min_qualifying_fraction.get_ref();
        if !(frac > 0.0 && frac <= 1.0) {
            return Err(err(
                &t.min_qualifying_fraction,
                format!(
                    "min_qualifying_fraction must be in (0, 1], found {}",
                    num(frac)
                ),
            ));
        }
        if t.task.get_ref().is_empty() {
            return Err(err(
                &t.task,
                "the 2-DOF phase has no tasks: expected at least one [[two_dof.task]]",
            ));
        }
        let mut seen = HashMap::new();
        let mut tasks = Vec::new();
        for task in t.task.get_ref() {
            let id = self.ident(&task.id, "task id")?;
            self.unique(&mut seen, &task.id, "task id")?;
            tasks.push(self.task(task, id)?);
        }
        Ok(TwoDof {
            placements: chosen,
            recalibration_limit: self.count(&t.recalibration_limit, "recalibration_limit")?,
            repositioning_limit: self.count(&t.repositioning_limit, "repositioning_limit")?,
            practice_limit_s: self.duration_limit(&t.practice_limit_s, "practice_limit_s")?,
            orthogonality_tolerance_deg: tol,
            min_qualifying_fraction: frac,
            tasks,
            after: self.instrument_refs(&t.after, instruments)?,
        })
    }

    fn task(&self, t: &RawTask, id: String) -> R<Task2d> {
        let kind_name = t.kind.get_ref().name();
        let forbid = |span: Option<Range<usize>>, key: &str| -> R<()> {
            match span {
                Some(span) => Err(SpanError::new(
                    span,
                    format!("key `{key}` does not apply to a {kind_name} task"),
                )),
                None => Ok(()),
            }
        };
        let directions = t.directions_deg.as_ref().map(|s| s.span());
        let margin = t.margin.as_ref().map(|s| s.span());
        let points_span = t.points.as_ref().map(|s| s.span());
        let missing = |key: &str| {
            err(
                &t.kind,
                format!("task \"{id}\" of kind {kind_name} needs `{key}`"),
            )
        };
        let (kind, points) = match t.kind.get_ref() {
            TaskKindName::Workspace => {
                forbid(margin, "margin")?;
                forbid(points_span, "points")?;
                let Some(dirs) = &t.directions_deg else {
                    return Err(missing("directions_deg"));
                };
                if dirs.get_ref().is_empty() {
                    return Err(err(dirs, "directions_deg must list at least one direction"));
                }
                let mut out = Vec::new();
                for d in dirs.get_ref() {
                    let x = *d.get_ref();
                    if !(0.0..=90.0).contains(&x) {
                        return Err(err(
                            d,
                            format!(
                                "direction {} degrees points off the workspace: expected 0 (right) to 90 (up)",
                                num(x)
                            ),
                        ));
                    }
                    out.push(x);
                }
                let points = super::trajectory::workspace_points(&out);
                (
                    TaskKind::Workspace {
                        directions_deg: out,
                    },
                    points,
                )
            }
            TaskKindName::LetterU => {
                forbid(directions, "directions_deg")?;
                forbid(points_span, "points")?;
                let Some(m) = &t.margin else {
                    return Err(missing("margin"));
                };
                let x = *m.get_ref();
                if !(0.0..0.5).contains(&x) {
                    return Err(err(
                        m,
                        format!("margin must be in [0, 0.5), found {}", num(x)),
                    ));
                }
                (
                    TaskKind::LetterU { margin: x },
                    super::trajectory::letter_u_points(x),
                )
            }
            TaskKindName::Path => {
                forbid(directions, "directions_deg")?;
                forbid(margin, "margin")?;
                let Some(ps) = &t.points else {
                    return Err(missing("points"));
                };
                if ps.get_ref().len() < 2 {
                    return Err(err(ps, "a path needs at least 2 points"));
                }
                let mut out = Vec::new();
                for p in ps.get_ref() {
                    let v = p.get_ref();
                    if v.len() != 2 || v.iter().any(|c| !(0.0..=1.0).contains(c)) {
                        return Err(err(
                            p,
                            "expected a point [x, y] with both coordinates in [0, 1]",
                        ));
                    }
                    out.push((v[0], v[1]));
                }
                (TaskKind::Path, out)
            }
        };
        if super::trajectory::path_length(&points) <= EPS {
            return Err(err(
                &t.kind,
                format!("task \"{id}\" has a path of zero length"),
            ));
        }
        let attempts = self.count(&t.attempts, "attempts")?;
        if attempts == Limit::AtMost(0) {
            return Err(err(
                &t.attempts,
                "attempts must be at least 1 or \"unbounded\"",
            ));
        }
        let hold = |o: &Option<S<f64>>, key: &str, default: f64| -> R<f64> {
            match o {
                None => Ok(default),
                Some(s) => self.non_negative(s, key),
            }
        };
        Ok(Task2d {
            id,
            kind,
            speed: self.positive(&t.speed, "speed")?,
            attempts,
            hold_start_s: hold(&t.hold_start_s, "hold_start_s", DEFAULT_HOLD_START_S)?,
            hold_end_s: hold(&t.hold_end_s, "hold_end_s", 0.0)?,
            points,
        })
    }

    fn steps(
        &self,
        list: &S<Vec<RawStep>>,
        raw: &RawProtocol,
        instruments: &[Instrument],
        has_intake_fields: bool,
    ) -> R<Vec<Step>> {
        let steps = list.get_ref();
        let Some(first) = steps.first() else {
            return Err(err(
                list,
                "the protocol has no steps: expected [[step]] entries, the first of kind consent",
            ));
        };
        if *first.kind.get_ref() != StepKindName::Consent {
            return Err(err(
                &first.kind,
                format!(
                    "the first step is {}, expected consent: no data may be collected before informed consent (§IV-B)",
                    first.kind.get_ref().name()
                ),
            ));
        }
        let mut seen = HashMap::new();
        let mut kinds_seen: HashMap<StepKindName, Range<usize>> = HashMap::new();
        let mut out = Vec::new();
        for s in steps {
            let id = self.ident(&s.id, "step id")?;
            self.unique(&mut seen, &s.id, "step id")?;
            let k = *s.kind.get_ref();
            if k != StepKindName::Survey {
                if let Some(first) = kinds_seen.get(&k) {
                    return Err(err(
                        &s.kind,
                        format!(
                            "a second step of kind {} (first at line {}): expected at most one",
                            k.name(),
                            self.line_of(first)
                        ),
                    ));
                }
                kinds_seen.insert(k, s.kind.span());
                if let Some(i) = &s.instruments {
                    return Err(err(
                        i,
                        format!("key `instruments` does not apply to a {} step", k.name()),
                    ));
                }
            }
            let kind = match k {
                StepKindName::Consent => StepKind::Consent,
                StepKindName::Intake => {
                    if !has_intake_fields {
                        return Err(err(
                            &s.kind,
                            "an intake step needs [[intake_field]] entries",
                        ));
                    }
                    StepKind::Intake
                }
                StepKindName::OneDof => StepKind::OneDof,
                StepKindName::TwoDof => {
                    if raw.two_dof.is_none() {
                        return Err(err(&s.kind, "a two_dof step needs a [two_dof] table"));
                    }
                    StepKind::TwoDof
                }
                StepKindName::Survey => {
                    let Some(list) = &s.instruments else {
                        return Err(err(
                            &s.kind,
                            format!("survey step \"{id}\" needs `instruments`"),
                        ));
                    };
                    if list.get_ref().is_empty() {
                        return Err(err(list, "instruments must name at least one instrument"));
                    }
                    StepKind::Survey {
                        instruments: self.instrument_refs(list.get_ref(), instruments)?,
                    }
                }
            };
            let prompt = match &s.prompt {
                None => None,
                Some(p) => Some(self.nonblank(p, "step prompt")?),
            };
            out.push(Step { id, kind, prompt });
        }
        // Sections that no step runs would be silently ignored: refuse them.
        if !kinds_seen.contains_key(&StepKindName::OneDof) {
            return Err(err(
                &raw.one_dof,
                "[one_dof] is defined but no step of kind one_dof runs it",
            ));
        }
        if let (Some(t), false) = (&raw.two_dof, kinds_seen.contains_key(&StepKindName::TwoDof)) {
            return Err(err(
                t,
                "[two_dof] is defined but no step of kind two_dof runs it",
            ));
        }
        if has_intake_fields && !kinds_seen.contains_key(&StepKindName::Intake) {
            let f = raw.intake_field.first().expect("has intake fields");
            return Err(err(
                &f.id,
                "intake fields are defined but no step of kind intake asks them",
            ));
        }
        Ok(out)
    }
}

/// Seconds the 2-D target waits at its first point unless the script says.
pub(crate) const DEFAULT_HOLD_START_S: f64 = 3.0;

fn sine_value(kind: &SegmentKind, t_rel: f64) -> f64 {
    match kind {
        SegmentKind::Sine {
            center,
            amplitude,
            period_s,
            phase_deg,
        } => super::trajectory::sine_at(*center, *amplitude, *period_s, *phase_deg, t_rel),
        _ => unreachable!("sine_value on a non-sine segment"),
    }
}
