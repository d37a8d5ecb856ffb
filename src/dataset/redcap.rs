//! REDCap: the data dictionary smg's surveys are described by
//! (`docs/data_dictionary.csv`, built into the binary), checked against
//! REDCap's rules, and the import file for it made from session folders
//! (`smg export redcap`).
//!
//! Pure: a dictionary's text in, problems out; sessions read by
//! `session::folder` in, the import file's text out. Which sessions to take
//! (damaged, in progress) and where the file goes are the caller's.
//!
//! Each dictionary field says where its value comes from in its Field
//! Annotation (`smg: instrument=sam item=valence`, `smg: surveys.csv
//! placement`, `… status=skipped reason`), so the mapping is written once,
//! in the dictionary, beside the field it fills. One record per participant
//! (`record_id`, the participant label); `intake` and `final_survey` are
//! plain forms of that record; `sam` (once at intake and after each
//! placement) and `placement_survey` (after each placement) are repeating
//! instruments, numbered in the order they were given.

use std::collections::{BTreeMap, BTreeSet};

use crate::session::folder::SessionFolder;
use crate::session::records::SurveyStatus;
use crate::session::store::SessionStatus;

/// The dictionary smg's surveys are exported for.
pub const DICTIONARY: &str = include_str!("../../docs/data_dictionary.csv");

/// REDCap's data dictionary columns, in REDCap's order.
pub const DICTIONARY_COLUMNS: [&str; 18] = [
    "Variable / Field Name",
    "Form Name",
    "Section Header",
    "Field Type",
    "Field Label",
    "Choices, Calculations, OR Slider Labels",
    "Field Note",
    "Text Validation Type OR Show Slider Number",
    "Text Validation Min",
    "Text Validation Max",
    "Identifier?",
    "Branching Logic (Show field only if...)",
    "Required Field?",
    "Custom Alignment",
    "Question Number (surveys only)",
    "Matrix Group Name",
    "Matrix Ranking?",
    "Field Annotation",
];

/// Field types REDCap knows.
const FIELD_TYPES: [&str; 12] = [
    "text",
    "notes",
    "dropdown",
    "radio",
    "checkbox",
    "calc",
    "file",
    "yesno",
    "truefalse",
    "slider",
    "descriptive",
    "sql",
];

/// Text validation types REDCap knows (the ones a survey can use).
const VALIDATIONS: [&str; 14] = [
    "integer",
    "number",
    "date_ymd",
    "date_mdy",
    "date_dmy",
    "datetime_ymd",
    "datetime_seconds_ymd",
    "time",
    "email",
    "phone",
    "zipcode",
    "alpha_only",
    "number_1dp",
    "number_2dp",
];

/// The repeating instruments of the import: `visit` (one instance per
/// session), `sam` and `placement_survey` (one per time given).
const REPEATING: [&str; 3] = ["visit", "sam", "placement_survey"];

/// One field of the dictionary.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    pub name: String,
    pub form: String,
    pub kind: String,
    /// Choice codes in order (radio, dropdown, checkbox).
    pub choices: Vec<String>,
    pub validation: String,
    pub min: String,
    pub max: String,
    /// Where the value comes from.
    pub source: Source,
}

/// What fills a field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// The participant label.
    Participant,
    /// An answer: `surveys.csv` instrument and item.
    Answer { instrument: String, item: String },
    /// The placement a repeating instance is about (`intake` when none).
    Placement,
    /// The reasons items of this form were skipped.
    SkipReason,
    /// The session's number (`session.json` session).
    SessionNumber,
    /// The day the session started, `YYYY-MM-DD` (UTC).
    SessionDate,
    /// When the session started, `YYYY-MM-DD HH:MM:SS` (UTC).
    SessionStart,
    /// `session.json` status: `completed`, `aborted`, `in_progress`.
    SessionStatus,
    /// `1` for a simulated session (`dataset::bids::simulated`), else `0`.
    SessionSimulated,
    /// `session.json` protocol sha256.
    ProtocolSha256,
    /// `session.json` software version.
    SoftwareVersion,
    /// The day (UTC, `YYYY-MM-DD`) of the first answer of the instance.
    AnswerDate,
    /// Nothing smg records.
    None,
}

/// The dictionary, parsed: fields in order.
#[derive(Debug, Clone)]
pub struct Dictionary {
    pub fields: Vec<Field>,
}

impl Dictionary {
    /// Parses a dictionary, or says which line is not one.
    pub fn parse(text: &str) -> Result<Dictionary, String> {
        let mut r = csv::ReaderBuilder::new()
            .has_headers(true)
            .from_reader(text.as_bytes());
        let header: Vec<String> = r
            .headers()
            .map_err(|e| format!("data dictionary: {e}"))?
            .iter()
            .map(str::to_string)
            .collect();
        if header != DICTIONARY_COLUMNS {
            return Err(format!(
                "data dictionary: the header is not REDCap's 18 columns in order: {header:?}"
            ));
        }
        let mut fields = vec![];
        for (n, rec) in r.records().enumerate() {
            let line = n + 2;
            let rec = rec.map_err(|e| format!("data dictionary line {line}: {e}"))?;
            let get = |i: usize| rec.get(i).unwrap_or("").to_string();
            let kind = get(3);
            let choices = if matches!(kind.as_str(), "radio" | "dropdown" | "checkbox") {
                get(5)
                    .split('|')
                    .map(|c| c.split(',').next().unwrap_or("").trim().to_string())
                    .collect()
            } else {
                vec![]
            };
            fields.push(Field {
                name: get(0),
                form: get(1),
                kind,
                choices,
                validation: get(7),
                min: get(8),
                max: get(9),
                source: source_of(&get(17)),
            });
        }
        Ok(Dictionary { fields })
    }

    /// The dictionary built into smg.
    pub fn builtin() -> Dictionary {
        Dictionary::parse(DICTIONARY).expect("docs/data_dictionary.csv is checked by the tests")
    }

    /// The forms in the order their first field comes.
    pub fn forms(&self) -> Vec<String> {
        let mut out: Vec<String> = vec![];
        for f in &self.fields {
            if !out.contains(&f.form) {
                out.push(f.form.clone());
            }
        }
        out
    }

    pub fn field(&self, name: &str) -> Option<&Field> {
        self.fields.iter().find(|f| f.name == name)
    }
}

fn source_of(annotation: &str) -> Source {
    let Some(rest) = annotation.trim().strip_prefix("smg:") else {
        return Source::None;
    };
    let rest = rest.trim();
    if rest.starts_with("session.json participant") {
        return Source::Participant;
    }
    if rest.starts_with("surveys.csv status=skipped") {
        return Source::SkipReason;
    }
    if rest.starts_with("surveys.csv placement") {
        return Source::Placement;
    }
    for (prefix, source) in [
        ("session.json session", Source::SessionNumber),
        ("session.json started_at date", Source::SessionDate),
        ("session.json started_at", Source::SessionStart),
        ("session.json status", Source::SessionStatus),
        ("session simulated", Source::SessionSimulated),
        ("session.json protocol sha256", Source::ProtocolSha256),
        ("session.json software version", Source::SoftwareVersion),
        ("surveys.csv wall_time date", Source::AnswerDate),
    ] {
        if rest.starts_with(prefix) {
            return source;
        }
    }
    let word = |key: &str| {
        rest.split([' ', ';'])
            .find_map(|w| w.strip_prefix(key))
            .map(str::to_string)
    };
    match (word("instrument="), word("item=")) {
        (Some(instrument), Some(item)) => Source::Answer { instrument, item },
        _ => Source::None,
    }
}

/// Is `name` a REDCap variable or form name: lowercase letters, digits and
/// underscores, starting with a letter, 26 characters at most.
pub fn redcap_name(name: &str) -> bool {
    let mut c = name.chars();
    c.next().is_some_and(|f| f.is_ascii_lowercase())
        && name.len() <= 26
        && name
            .chars()
            .all(|ch| ch.is_ascii_lowercase() || ch.is_ascii_digit() || ch == '_')
}

/// Everything in a dictionary's text that REDCap would refuse, one line
/// each (empty when it imports).
pub fn check_dictionary(text: &str) -> Vec<String> {
    let dict = match Dictionary::parse(text) {
        Ok(d) => d,
        Err(e) => return vec![e],
    };
    let mut raw = csv::ReaderBuilder::new().from_reader(text.as_bytes());
    let rows: Vec<csv::StringRecord> = raw.records().filter_map(Result::ok).collect();
    let mut out = vec![];
    let mut seen = BTreeSet::new();
    if dict.fields.first().map(|f| f.name.as_str()) != Some("record_id") {
        out.push("the first field must be the record identifier, record_id".into());
    }
    for (i, (f, rec)) in dict.fields.iter().zip(&rows).enumerate() {
        let line = i + 2;
        if !redcap_name(&f.name) {
            out.push(format!(
                "line {line}: field name {:?}: lowercase letters, digits and _ only, a letter first, 26 at most",
                f.name
            ));
        }
        if !seen.insert(f.name.clone()) {
            out.push(format!(
                "line {line}: field name {:?} is used twice",
                f.name
            ));
        }
        if !redcap_name(&f.form) {
            out.push(format!(
                "line {line}: form name {:?} is not a REDCap name",
                f.form
            ));
        }
        if !FIELD_TYPES.contains(&f.kind.as_str()) {
            out.push(format!(
                "line {line}: field type {:?} is not one REDCap knows",
                f.kind
            ));
        }
        if !f.validation.is_empty()
            && f.kind == "text"
            && !VALIDATIONS.contains(&f.validation.as_str())
        {
            out.push(format!(
                "line {line}: validation {:?} is not one REDCap knows",
                f.validation
            ));
        }
        if (!f.min.is_empty() || !f.max.is_empty()) && f.validation.is_empty() {
            out.push(format!(
                "line {line}: a min or max without a validation type"
            ));
        }
        if matches!(f.kind.as_str(), "radio" | "dropdown" | "checkbox") {
            let text = rec.get(5).unwrap_or("");
            let mut codes = BTreeSet::new();
            for choice in text.split('|') {
                let mut parts = choice.splitn(2, ',');
                let code = parts.next().unwrap_or("").trim();
                let label = parts.next().map(str::trim).unwrap_or("");
                let code_ok = !code.is_empty()
                    && code
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.');
                if !code_ok || label.is_empty() {
                    out.push(format!(
                        "line {line}: choice {choice:?} is not `code, label` (choices are `code, label | code, label`)"
                    ));
                }
                if !codes.insert(code.to_string()) {
                    out.push(format!("line {line}: choice code {code:?} is used twice"));
                }
            }
        } else if !rec.get(5).unwrap_or("").is_empty() && f.kind != "calc" && f.kind != "slider" {
            out.push(format!("line {line}: choices on a {} field", f.kind));
        }
        for (col, allowed) in [(10, ["", "y"]), (12, ["", "y"])] {
            let v = rec.get(col).unwrap_or("");
            if !allowed.contains(&v) {
                out.push(format!(
                    "line {line}: {:?} must be empty or y, found {v:?}",
                    DICTIONARY_COLUMNS[col]
                ));
            }
        }
        let align = rec.get(13).unwrap_or("");
        if !["", "RV", "RH", "LV", "LH"].contains(&align) {
            out.push(format!(
                "line {line}: custom alignment {align:?} is not RV, RH, LV or LH"
            ));
        }
    }
    // A form's fields are contiguous (REDCap lays forms out in order).
    let mut done: Vec<&str> = vec![];
    let mut current = "";
    for f in &dict.fields {
        if f.form != current {
            if done.contains(&f.form.as_str()) {
                out.push(format!(
                    "form {:?} is split: its fields must be together",
                    f.form
                ));
            }
            done.push(&f.form);
            current = &f.form;
        }
    }
    out
}

/// The import file's columns: `record_id`, the repeating-instrument pair,
/// then every other field of the dictionary, in its order.
pub fn import_columns(dict: &Dictionary) -> Vec<String> {
    let mut cols = vec![
        "record_id".to_string(),
        "redcap_repeat_instrument".to_string(),
        "redcap_repeat_instance".to_string(),
    ];
    cols.extend(
        dict.fields
            .iter()
            .filter(|f| f.name != "record_id")
            .map(|f| f.name.clone()),
    );
    cols
}

/// Why the import cannot be made.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExportError(pub String);

impl std::fmt::Display for ExportError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The import file (CSV text) for `sessions`: one base row per participant
/// (intake, final survey) and one row per repeating instance. Two sessions
/// of one participant must not disagree on an intake answer (REDCap keeps
/// one per record). The same input always gives the same bytes.
pub fn import_file(dict: &Dictionary, sessions: &[&SessionFolder]) -> Result<String, ExportError> {
    let cols = import_columns(dict);
    // Rows keyed by (record, instrument, instance); BTreeMap for order.
    type Key = (String, String, u32);
    let mut rows: BTreeMap<Key, BTreeMap<String, String>> = BTreeMap::new();
    let mut sessions: Vec<&&SessionFolder> = sessions.iter().collect();
    sessions.sort_by_key(|s| (s.manifest.participant.to_string(), s.manifest.session));
    // Instance counters per (record, instrument).
    let mut instances: BTreeMap<(String, String), u32> = BTreeMap::new();
    for s in sessions {
        let record = s.manifest.participant.to_string();
        let base: Key = (record.clone(), String::new(), 0);
        rows.entry(base.clone()).or_default();
        // The session's survey rows grouped by the instance they fill.
        for form in dict.forms() {
            let fields: Vec<&Field> = dict.fields.iter().filter(|f| f.form == form).collect();
            let repeating = REPEATING.contains(&form.as_str());
            // Which placements this form was given for, in the order given.
            let mut groups: Vec<String> = vec![];
            for r in s.surveys.values() {
                let in_form = fields.iter().any(|f| matches!(&f.source,
                    Source::Answer { instrument, item } if *instrument == r.instrument && *item == r.item));
                if in_form && !groups.contains(&r.placement) {
                    groups.push(r.placement.clone());
                }
            }
            let per_session = fields.iter().all(|f| {
                !matches!(
                    f.source,
                    Source::Answer { .. } | Source::Placement | Source::SkipReason
                )
            });
            if repeating && per_session {
                groups = vec![String::new()];
            }
            if !repeating {
                groups.retain(|g| g.is_empty());
                if groups.is_empty() && fields.iter().all(|f| f.source != Source::Participant) {
                    continue;
                }
                groups = vec![String::new()];
            }
            for placement in groups {
                let key = if repeating {
                    let n = instances.entry((record.clone(), form.clone())).or_insert(0);
                    *n += 1;
                    (record.clone(), form.clone(), *n)
                } else {
                    base.clone()
                };
                let mut skipped: Vec<String> = vec![];
                let mut values: BTreeMap<String, String> = BTreeMap::new();
                for f in &fields {
                    let v = match &f.source {
                        Source::Participant => Some(record.clone()),
                        Source::Placement => Some(if placement.is_empty() {
                            "intake".to_string()
                        } else {
                            placement.clone()
                        }),
                        Source::Answer { instrument, item } => {
                            let row = s.surveys.values().find(|r| {
                                r.instrument == *instrument
                                    && r.item == *item
                                    && r.placement == placement
                            });
                            match row {
                                Some(r) if r.status == SurveyStatus::Skipped => {
                                    if !skipped.contains(&r.reason) {
                                        skipped.push(r.reason.clone());
                                    }
                                    None
                                }
                                Some(r) => Some(r.response.clone()),
                                None if f.name == "cohort" => Some(s.manifest.cohort.clone()),
                                None => None,
                            }
                        }
                        Source::SessionNumber => Some(s.manifest.session.to_string()),
                        Source::SessionDate => {
                            Some(s.manifest.started_at.format("%Y-%m-%d").to_string())
                        }
                        Source::SessionStart => Some(
                            s.manifest
                                .started_at
                                .format("%Y-%m-%d %H:%M:%S")
                                .to_string(),
                        ),
                        Source::SessionStatus => Some(
                            match s.manifest.status {
                                SessionStatus::Completed => "completed",
                                SessionStatus::Aborted => "aborted",
                                SessionStatus::InProgress => "in_progress",
                            }
                            .to_string(),
                        ),
                        Source::SessionSimulated => {
                            Some(if super::bids::simulated(s) { "1" } else { "0" }.to_string())
                        }
                        Source::ProtocolSha256 => Some(s.manifest.protocol.sha256.clone()),
                        Source::SoftwareVersion => Some(s.manifest.software.version.clone()),
                        Source::AnswerDate => s
                            .surveys
                            .values()
                            .filter(|r| {
                                r.placement == placement
                                    && fields.iter().any(|f| matches!(&f.source,
                                        Source::Answer { instrument, item } if *instrument == r.instrument && *item == r.item))
                            })
                            .map(|r| r.wall_time)
                            .min()
                            .map(|t| t.format("%Y-%m-%d").to_string()),
                        Source::SkipReason | Source::None => None,
                    };
                    if let Some(v) = v {
                        values.insert(f.name.clone(), v);
                    }
                }
                if let Some(f) = fields.iter().find(|f| f.source == Source::SkipReason) {
                    if !skipped.is_empty() {
                        values.insert(f.name.clone(), skipped.join("; "));
                    }
                }
                let row = rows.entry(key).or_default();
                for (k, v) in values {
                    match row.get(&k) {
                        Some(old) if *old != v && k != "record_id" => {
                            return Err(ExportError(format!(
                                "{}: {k} is {v:?} here but {old:?} in an earlier session of {record}; REDCap keeps one per record",
                                s.name()
                            )));
                        }
                        _ => {
                            row.insert(k, v);
                        }
                    }
                }
            }
        }
    }
    let mut w = csv::WriterBuilder::new()
        .terminator(csv::Terminator::CRLF)
        .from_writer(vec![]);
    w.write_record(&cols)
        .map_err(|e| ExportError(e.to_string()))?;
    for ((record, instrument, instance), values) in &rows {
        let cells: Vec<String> = cols
            .iter()
            .map(|c| match c.as_str() {
                "record_id" => record.clone(),
                "redcap_repeat_instrument" => instrument.clone(),
                "redcap_repeat_instance" if *instance > 0 => instance.to_string(),
                "redcap_repeat_instance" => String::new(),
                other => values.get(other).cloned().unwrap_or_default(),
            })
            .collect();
        w.write_record(&cells)
            .map_err(|e| ExportError(e.to_string()))?;
    }
    String::from_utf8(w.into_inner().map_err(|e| ExportError(e.to_string()))?)
        .map_err(|e| ExportError(e.to_string()))
}

/// The `(instrument, item)` pairs answered in `sessions` that no field of
/// the dictionary takes (a protocol's own instruments): not in the import
/// file, so the caller says so.
pub fn unmapped(dict: &Dictionary, sessions: &[&SessionFolder]) -> BTreeSet<(String, String)> {
    let mapped: BTreeSet<(&str, &str)> = dict
        .fields
        .iter()
        .filter_map(|f| match &f.source {
            Source::Answer { instrument, item } => Some((instrument.as_str(), item.as_str())),
            _ => None,
        })
        .collect();
    sessions
        .iter()
        .flat_map(|s| s.surveys.values())
        .filter(|r| !mapped.contains(&(r.instrument.as_str(), r.item.as_str())))
        .map(|r| (r.instrument.clone(), r.item.clone()))
        .collect()
}

/// Every value of an import file that its field would refuse (type,
/// choices, validation, min and max), one line each.
pub fn check_import(dict: &Dictionary, text: &str) -> Vec<String> {
    let mut out = vec![];
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let header: Vec<String> = match r.headers() {
        Ok(h) => h.iter().map(str::to_string).collect(),
        Err(e) => return vec![e.to_string()],
    };
    if header != import_columns(dict) {
        out.push(format!("the columns are not the dictionary's: {header:?}"));
    }
    for (n, rec) in r.records().enumerate() {
        let line = n + 2;
        let Ok(rec) = rec else {
            out.push(format!("line {line}: not CSV"));
            continue;
        };
        let instrument = rec.get(1).unwrap_or("");
        if !instrument.is_empty() && !REPEATING.contains(&instrument) {
            out.push(format!(
                "line {line}: {instrument:?} is not a repeating instrument"
            ));
        }
        for (col, v) in header.iter().zip(rec.iter()) {
            if v.is_empty() {
                continue;
            }
            let Some(f) = dict.field(col) else { continue };
            if !instrument.is_empty() && f.form != instrument && f.name != "record_id" {
                out.push(format!(
                    "line {line}: {col} belongs to {}, not to this {instrument} row",
                    f.form
                ));
            }
            if instrument.is_empty() && REPEATING.contains(&f.form.as_str()) {
                out.push(format!(
                    "line {line}: {col} of repeating {} on a base row",
                    f.form
                ));
            }
            if !f.choices.is_empty() && !f.choices.iter().any(|c| c == v) {
                out.push(format!(
                    "line {line}: {col} = {v:?} is not one of {:?}",
                    f.choices
                ));
            }
            let num = |s: &str| s.parse::<f64>().ok();
            match f.validation.as_str() {
                "integer" if v.parse::<i64>().is_err() => {
                    out.push(format!("line {line}: {col} = {v:?} is not an integer"))
                }
                "number" if num(v).is_none() => {
                    out.push(format!("line {line}: {col} = {v:?} is not a number"))
                }
                "date_ymd" if !ymd(v) => out.push(format!(
                    "line {line}: {col} = {v:?} is not a date in REDCap's import format YYYY-MM-DD"
                )),
                "datetime_seconds_ymd"
                    if chrono::NaiveDateTime::parse_from_str(v, "%Y-%m-%d %H:%M:%S").is_err()
                        || v.len() != 19 =>
                {
                    out.push(format!(
                        "line {line}: {col} = {v:?} is not a date-time in REDCap's import format YYYY-MM-DD HH:MM:SS"
                    ))
                }
                _ => {}
            }
            if let (Some(x), Some(lo)) = (num(v), num(&f.min)) {
                if x < lo {
                    out.push(format!("line {line}: {col} = {v} is below its min {lo}"));
                }
            }
            if let (Some(x), Some(hi)) = (num(v), num(&f.max)) {
                if x > hi {
                    out.push(format!("line {line}: {col} = {v} is above its max {hi}"));
                }
            }
        }
    }
    out
}

/// `YYYY-MM-DD`, a real day: REDCap's import format for `date_ymd`.
fn ymd(v: &str) -> bool {
    v.len() == 10 && chrono::NaiveDate::parse_from_str(v, "%Y-%m-%d").is_ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_builtin_dictionary_follows_redcaps_rules() {
        assert_eq!(check_dictionary(DICTIONARY), Vec::<String>::new());
        let d = Dictionary::builtin();
        assert_eq!(d.fields[0].name, "record_id");
        assert_eq!(
            d.forms(),
            ["intake", "visit", "sam", "placement_survey", "final_survey"]
        );
        // Every field but the skip notes says where its value comes from.
        for f in &d.fields {
            assert!(f.source != Source::None, "{} has no smg annotation", f.name);
        }
    }

    #[test]
    fn a_broken_dictionary_is_named_line_by_line() {
        let mut lines: Vec<String> = DICTIONARY.lines().map(str::to_string).collect();
        lines[3] = lines[3].replacen("age,", "Age-Years,", 1);
        lines[4] = lines[4].replacen("radio", "radiobutton", 1);
        lines[2] = lines[2].replacen("sci, Spinal", "sci Spinal", 1);
        lines.push(lines[5].clone());
        let problems = check_dictionary(&lines.join("\n"));
        let all = problems.join("\n");
        assert!(all.contains("line 4: field name \"Age-Years\""), "{all}");
        assert!(all.contains("line 5: field type \"radiobutton\""), "{all}");
        assert!(all.contains("line 3: choice"), "{all}");
        assert!(all.contains("is used twice"), "{all}");
        let long = DICTIONARY.replacen("age,intake", "an_age_field_name_much_too_long,intake", 1);
        assert!(check_dictionary(&long).join("\n").contains("26 at most"));
        let header = DICTIONARY.replacen("Form Name", "Form", 1);
        assert!(check_dictionary(&header)[0].contains("REDCap's 18 columns"));
    }

    #[test]
    fn import_values_are_checked_against_their_fields() {
        let d = Dictionary::builtin();
        let cols = import_columns(&d);
        let row = |pairs: &[(&str, &str)]| {
            cols.iter()
                .map(|c| {
                    pairs
                        .iter()
                        .find(|(k, _)| k == c)
                        .map(|(_, v)| v.to_string())
                        .unwrap_or_default()
                })
                .collect::<Vec<_>>()
                .join(",")
        };
        let good = format!(
            "{}\n{}\n{}\n",
            cols.join(","),
            row(&[("record_id", "P01"), ("age", "34"), ("cohort", "sci")]),
            row(&[
                ("record_id", "P01"),
                ("redcap_repeat_instrument", "sam"),
                ("redcap_repeat_instance", "1"),
                ("sam_valence", "5"),
                ("sam_date", "2026-12-16")
            ])
        );
        assert_eq!(check_import(&d, &good), Vec::<String>::new());
        // Dates in REDCap's import format only, real days only.
        for (field, v) in [
            ("visit_date", "16/12/2026"),
            ("visit_date", "2026-02-30"),
            ("visit_start", "2026-12-16T10:00:00"),
            ("visit_start", "2026-12-16 10:00"),
        ] {
            let bad = format!(
                "{}\n{}\n",
                cols.join(","),
                row(&[
                    (field, v), // first: it wins over the good value below
                    ("record_id", "P01"),
                    ("redcap_repeat_instrument", "visit"),
                    ("redcap_repeat_instance", "1"),
                    ("visit_date", "2026-12-16"),
                    ("visit_start", "2026-12-16 10:00:00"),
                ])
            );
            let all = check_import(&d, &bad).join("\n");
            assert!(
                all.contains(&format!("{field} = {v:?} is not a date")),
                "{field} {v}: {all}"
            );
        }
        let bad = format!(
            "{}\n{}\n{}\n",
            cols.join(","),
            row(&[
                ("record_id", "P01"),
                ("age", "12"),
                ("cohort", "SCI"),
                ("sam_valence", "5")
            ]),
            row(&[("record_id", "P01"), ("age", "3.5")])
        );
        let all = check_import(&d, &bad).join("\n");
        assert!(all.contains("age = 12 is below its min 18"), "{all}");
        assert!(all.contains("cohort = \"SCI\" is not one of"), "{all}");
        assert!(
            all.contains("sam_valence of repeating sam on a base row"),
            "{all}"
        );
        assert!(all.contains("age = \"3.5\" is not an integer"), "{all}");
    }
}
