//! The tables of `smg collect`: many session folders (read by
//! [`super::folder`]) as four tidy tables, one row per thing and a column
//! per variable — participants, trials (with skipped and not-viable
//! combinations as rows, calibration attempts and the times from attaching
//! the probe to an accepted calibration and from there to the first trial),
//! surveys (long, with the protocol's item text) and calibration attempts.
//! Their columns are in `docs/codebook.md` ("Collected dataset").
//!
//! Pure: sessions in, rows of cells out, in a fixed order (sessions by
//! folder path, rows by file order), so the same input gives the same bytes.
//! Not responsible for choosing the sessions or writing files (`crate::cli`).

use std::collections::{BTreeMap, BTreeSet};

use super::engine::TrialId;
use super::folder::SessionFolder;
use super::records::{EventKind, Pose, TrialRecord};
use super::store::PROTOCOL_COPY_FILE;
use crate::protocol::{PlanKind, Protocol};

/// One table: its header and rows.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

/// The four tables of a dataset.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Dataset {
    pub participants: Table,
    pub trials: Table,
    pub surveys: Table,
    pub calibrations: Table,
}

fn num(v: Option<f64>) -> String {
    v.map_or_else(String::new, |x| x.to_string())
}

fn protocol_of(f: &SessionFolder) -> Option<Protocol> {
    let text = std::fs::read_to_string(f.path(PROTOCOL_COPY_FILE)).ok()?;
    Protocol::from_str(&text, PROTOCOL_COPY_FILE).ok()
}

fn protocol_id(p: &Option<Protocol>) -> String {
    p.as_ref().map_or_else(String::new, |p| p.meta().id.clone())
}

/// Build the dataset of `sessions` (in the order given).
pub fn collect(sessions: &[SessionFolder]) -> Dataset {
    let protocols: Vec<Option<Protocol>> = sessions.iter().map(protocol_of).collect();
    Dataset {
        participants: participants(sessions, &protocols),
        trials: trials(sessions, &protocols),
        surveys: surveys(sessions, &protocols),
        calibrations: calibrations(sessions),
    }
}

fn participants(sessions: &[SessionFolder], protocols: &[Option<Protocol>]) -> Table {
    // Intake fields in the protocols' order, then any others by name.
    let mut fields: Vec<String> = Vec::new();
    for p in protocols.iter().flatten() {
        for f in p.intake() {
            if !fields.contains(&f.id) {
                fields.push(f.id.clone());
            }
        }
    }
    let mut people: BTreeMap<String, (String, u32, BTreeMap<String, String>)> = BTreeMap::new();
    for s in sessions {
        let e = people
            .entry(s.manifest.participant.to_string())
            .or_insert_with(|| (s.manifest.cohort.clone(), 0, BTreeMap::new()));
        e.1 += 1;
        for r in s.surveys.values().filter(|r| r.instrument == "intake") {
            if !fields.contains(&r.item) {
                fields.push(r.item.clone());
            }
            // The first session's answer stands.
            e.2.entry(r.item.clone())
                .or_insert_with(|| r.response.clone());
        }
    }
    let mut header: Vec<String> = ["participant", "cohort", "sessions"]
        .map(String::from)
        .to_vec();
    header.extend(fields.iter().map(|f| format!("intake_{f}")));
    let rows = people
        .into_iter()
        .map(|(p, (cohort, n, answers))| {
            let mut row = vec![p, cohort, n.to_string()];
            row.extend(
                fields
                    .iter()
                    .map(|f| answers.get(f).cloned().unwrap_or_default()),
            );
            row
        })
        .collect();
    Table { header, rows }
}

/// What `collect` reads off a plan step named in `events.csv`, from the
/// session's protocol copy by the step's kind (a script's step ids are the
/// script's choice): its placement and motion as `trials.csv` names them
/// (`twoDof` for the 2-DOF phase, whose placement is chosen in it; no
/// motion for a step of no one combination, e.g. an attach step or a
/// per-placement survey), and whether the probe is attached there (a 1-D
/// placement's attach step, or the 2-DOF placement's choice, where it is
/// re-attached).
struct StepInfo {
    placement: String,
    motion: Option<String>,
    two_dof: bool,
    attach: bool,
}

/// The plan of `p` by step id (empty without a readable protocol copy,
/// which `smg check` reports: the columns that need it are then empty).
fn steps_of(p: &Option<Protocol>) -> BTreeMap<String, StepInfo> {
    let Some(p) = p else {
        return BTreeMap::new();
    };
    p.plan()
        .into_iter()
        .map(|step| {
            let two_dof = step.kind.is_2d();
            let id = TrialId::of_step(&step, None);
            let info = StepInfo {
                motion: (two_dof || step.motion.is_some()).then_some(id.motion),
                placement: if two_dof { String::new() } else { id.placement },
                two_dof,
                attach: matches!(
                    step.kind,
                    PlanKind::Attach | PlanKind::ChoosePlacement2d { .. }
                ),
            };
            (step.id, info)
        })
        .collect()
}

/// Times of a placement–motion combination: when the probe was attached,
/// when a calibration was first accepted after it, the first trial start
/// after that.
fn placement_times(
    s: &SessionFolder,
    steps: &BTreeMap<String, StepInfo>,
    placement: &str,
    motion: &str,
) -> (Option<f64>, Option<f64>) {
    let accepted = s
        .calibrations
        .values()
        .filter(|c| c.placement == placement && c.motion == motion && c.accepted)
        .map(|c| c.t_s)
        .fold(None, |a: Option<f64>, t| Some(a.map_or(t, |a| a.min(t))));
    let Some(cal) = accepted else {
        return (None, None);
    };
    let two_dof = motion == TrialId::two_dof_motion();
    let attach = s
        .events
        .values()
        .filter(|e| e.kind == EventKind::Decision && e.t_s <= cal)
        .filter(|e| {
            steps.get(&e.step).is_some_and(|info| {
                info.attach && info.two_dof == two_dof && (two_dof || info.placement == placement)
            })
        })
        .map(|e| e.t_s)
        .last();
    let first_trial = s
        .trials
        .values()
        .filter(|t| t.placement == placement && t.motion == motion)
        .filter_map(|t| t.start_t_s)
        .filter(|&t| t >= cal)
        .fold(None, |a: Option<f64>, t| Some(a.map_or(t, |a| a.min(t))));
    (attach.map(|a| cal - a), first_trial.map(|t| t - cal))
}

fn trials(sessions: &[SessionFolder], protocols: &[Option<Protocol>]) -> Table {
    let mut segments: Vec<String> = Vec::new();
    for s in sessions {
        for id in &s.manifest.trial_segments {
            if !segments.contains(id) {
                segments.push(id.clone());
            }
        }
    }
    let mut header: Vec<String> = [
        "participant",
        "session",
        "protocol_id",
        "protocol_sha256",
        "placement",
        "motion",
        "motion_description",
        "task",
        "run",
        "status",
        "reason",
        "frames",
        "dropped_frames",
        "mae",
        "rmse",
    ]
    .map(String::from)
    .to_vec();
    for id in &segments {
        header.push(format!("mae_{id}"));
        header.push(format!("rmse_{id}"));
    }
    header.extend(
        [
            "updown_distance_px",
            "coverage",
            "calibration_attempts",
            "attach_to_calibration_s",
            "calibration_to_first_trial_s",
            "frames_file",
        ]
        .map(String::from),
    );
    let mut rows = Vec::new();
    for (s, p) in sessions.iter().zip(protocols) {
        let m = &s.manifest;
        let steps = steps_of(p);
        let base = |placement: &str, motion: &str| {
            vec![
                m.participant.to_string(),
                format!("{:02}", m.session),
                protocol_id(p),
                m.protocol.sha256.clone(),
                placement.to_string(),
                motion.to_string(),
            ]
        };
        let mut skipped_rows: BTreeSet<(String, String)> = BTreeSet::new();
        for t in s.trials.values() {
            if t.status.as_str() == "skipped" {
                skipped_rows.insert((t.placement.clone(), t.motion.clone()));
            }
            rows.push(trial_row(
                s,
                &steps,
                t,
                &segments,
                base(&t.placement, &t.motion),
            ));
        }
        // Skips that only events.csv records: one row per combination.
        let mut seen = BTreeSet::new();
        for e in s.events.values() {
            let Some(why) = e.detail.strip_prefix("skipped:") else {
                continue;
            };
            if e.kind != EventKind::Decision || e.detail.starts_with(super::check::NOT_VIABLE_SKIP)
            {
                continue;
            }
            let Some(StepInfo {
                placement,
                motion: Some(motion),
                ..
            }) = steps.get(&e.step)
            else {
                continue;
            };
            let (placement, motion) = (placement.clone(), motion.clone());
            if skipped_rows.contains(&(placement.clone(), motion.clone()))
                || !seen.insert((placement.clone(), motion.clone()))
            {
                continue;
            }
            let mut row = base(&placement, &motion);
            row.extend([
                String::new(),
                String::new(),
                String::new(),
                "skipped".into(),
                why.trim().to_string(),
            ]);
            row.resize(header.len(), String::new());
            rows.push(row);
        }
    }
    Table { header, rows }
}

fn trial_row(
    s: &SessionFolder,
    steps: &BTreeMap<String, StepInfo>,
    t: &TrialRecord,
    segments: &[String],
    mut row: Vec<String>,
) -> Vec<String> {
    let attempts = s
        .calibrations
        .values()
        .filter(|c| c.placement == t.placement && c.motion == t.motion)
        .filter(|c| t.start_t_s.is_none_or(|st| c.t_s <= st))
        .map(|c| c.attempt)
        .max();
    let (to_cal, to_trial) = placement_times(s, steps, &t.placement, &t.motion);
    row.extend([
        t.motion_description.clone(),
        t.task.clone(),
        t.run.map_or_else(String::new, |r| format!("{r:02}")),
        t.status.as_str().to_string(),
        t.reason.clone(),
        t.frames.to_string(),
        t.dropped_frames.to_string(),
        num(t.mae),
        num(t.rmse),
    ]);
    for id in segments {
        let seg = t.segments.iter().find(|g| &g.name == id);
        row.push(num(seg.and_then(|g| g.mae)));
        row.push(num(seg.and_then(|g| g.rmse)));
    }
    row.extend([
        num(t.updown_distance_px),
        num(t.coverage),
        attempts.map_or_else(String::new, |a| a.to_string()),
        num(to_cal),
        num(to_trial),
        t.frames_file.clone(),
    ]);
    row
}

fn surveys(sessions: &[SessionFolder], protocols: &[Option<Protocol>]) -> Table {
    let header = [
        "participant",
        "session",
        "placement",
        "instrument",
        "item",
        "item_text",
        "response",
        "step",
        "simulated",
    ]
    .map(String::from)
    .to_vec();
    let mut rows = Vec::new();
    for (s, p) in sessions.iter().zip(protocols) {
        for r in s.surveys.values() {
            let text = p.as_ref().map_or_else(String::new, |p| {
                if r.instrument == "intake" {
                    p.intake()
                        .iter()
                        .find(|f| f.id == r.item)
                        .map_or_else(String::new, |f| f.label.clone())
                } else {
                    match p.instrument(&r.instrument) {
                        None => String::new(),
                        Some(i) => i
                            .items
                            .iter()
                            .find(|it| it.id == r.item)
                            .map(|it| it.text.clone())
                            .or_else(|| {
                                p.placement(&r.item)
                                    .map(|pl| format!("{}: {}", i.title, pl.location))
                            })
                            .unwrap_or_default(),
                    }
                }
            });
            rows.push(vec![
                s.manifest.participant.to_string(),
                format!("{:02}", s.manifest.session),
                r.placement.clone(),
                r.instrument.clone(),
                r.item.clone(),
                text,
                r.response.clone(),
                r.step.clone(),
                r.simulated.to_string(),
            ]);
        }
    }
    Table { header, rows }
}

/// One row per calibration attempt: points, how many tracked at every
/// pose, the mean up–down displacement of the points, accepted, reason.
fn calibrations(sessions: &[SessionFolder]) -> Table {
    let header = [
        "participant",
        "session",
        "placement",
        "motion",
        "attempt",
        "t_s",
        "points",
        "points_tracked",
        "updown_mean_px",
        "accepted",
        "reason",
    ]
    .map(String::from)
    .to_vec();
    let mut rows = Vec::new();
    for s in sessions {
        // Attempts in file order of their first row.
        let mut order: Vec<(String, String, u32)> = Vec::new();
        let mut by: BTreeMap<(String, String, u32), Vec<&super::records::CalibrationRow>> =
            BTreeMap::new();
        for c in s.calibrations.values() {
            let k = (c.placement.clone(), c.motion.clone(), c.attempt);
            if !by.contains_key(&k) {
                order.push(k.clone());
            }
            by.entry(k).or_default().push(c);
        }
        for k in order {
            let cs = &by[&k];
            let points: BTreeSet<u32> = cs.iter().map(|c| c.point).collect();
            let tracked = points
                .iter()
                .filter(|&&pt| cs.iter().filter(|c| c.point == pt).all(|c| c.tracked))
                .count();
            let at = |pt: u32, pose: Pose| {
                cs.iter()
                    .find(|c| c.point == pt && c.pose == pose)
                    .map(|c| (c.x, c.y))
            };
            let d: Vec<f64> = points
                .iter()
                .filter_map(|&pt| {
                    let (u, w) = (at(pt, Pose::Up)?, at(pt, Pose::Down)?);
                    Some(((u.0 - w.0).powi(2) + (u.1 - w.1).powi(2)).sqrt())
                })
                .collect();
            let mean = (!d.is_empty()).then(|| d.iter().sum::<f64>() / d.len() as f64);
            let last = cs.last().expect("an attempt has rows");
            rows.push(vec![
                s.manifest.participant.to_string(),
                format!("{:02}", s.manifest.session),
                k.0.clone(),
                k.1.clone(),
                k.2.to_string(),
                last.t_s.to_string(),
                points.len().to_string(),
                tracked.to_string(),
                num(mean),
                last.accepted.to_string(),
                last.reason.clone(),
            ]);
        }
    }
    Table { header, rows }
}

/// The table as CSV bytes.
pub fn to_csv(t: &Table) -> Vec<u8> {
    let mut w = csv::WriterBuilder::new().from_writer(Vec::new());
    w.write_record(&t.header).expect("in memory");
    for r in &t.rows {
        w.write_record(r).expect("in memory");
    }
    w.into_inner().expect("in memory")
}
