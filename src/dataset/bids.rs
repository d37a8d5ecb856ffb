//! BIDS: a raw BIDS dataset (specification [`BIDS_VERSION`]) made from
//! session folders (`smg export bids`): `dataset_description.json`,
//! `README`, `participants.tsv`/`.json` from the intake survey, per subject
//! a `_sessions.tsv` with each session's provenance, per session a
//! `_scans.tsv` and under `beh/` one `_beh.tsv` (the per-frame rows) with a
//! `_beh.json` sidecar and one `_events.tsv` (trajectory segments and what
//! happened during the trial) per trial, plus a session-wide
//! `task-session_events.tsv` (calibration poses, steps, decisions, notes,
//! faults), and the surveys as `phenotype/` tables (one per instrument and
//! session number, one row per participant; items about a placement as
//! `<placement>_<item>` columns) with sidecars naming each item, its text
//! and its levels. Why `_beh.tsv` and not the
//! continuous `_physio`/`_stim` form: `docs/bids.md`.
//!
//! Pure: sessions read by `session::folder` (and their protocols, parsed
//! by the caller) in, file names and contents out, sorted, so the same
//! sessions always give the same bytes. Which sessions to take and where
//! the files go are the caller's (`crate::cli::export`). It does not
//! export recordings (video) or the tracker's per-point state.

use std::collections::BTreeMap;

use serde_json::{json, Map, Value};

use crate::protocol::{InstrumentKind, IntakeKind, Protocol};
use crate::session::folder::SessionFolder;
use crate::session::records::{
    EventKind, SurveyStatus, TrialRecord, PAUSE_END, PAUSE_START, SIMULATED_MARK,
};
use crate::session::store::SessionStatus;

/// The BIDS specification version the export follows (the newest release,
/// bids-standard/bids-specification tag v1.11.1).
pub const BIDS_VERSION: &str = "1.11.1";

/// Missing values in BIDS tables.
pub const NA: &str = "n/a";

/// One session to export: the folder and its protocol (from its
/// `protocol.toml`), `None` when that copy is missing or does not parse
/// (survey items are then described by their ids only).
pub struct Input<'a> {
    pub folder: &'a SessionFolder,
    pub protocol: Option<&'a Protocol>,
}

/// A dataset's files: path relative to the dataset root (`/`-separated) →
/// contents. Sorted by path.
pub type Files = BTreeMap<String, String>;

/// A session is simulated when its frames are the phantom's or any answer
/// or decision came from the simulated participant or investigator.
pub fn simulated(s: &SessionFolder) -> bool {
    s.manifest.source.uri.starts_with("synthetic:")
        || s.surveys.values().any(|r| r.simulated)
        || s.events
            .values()
            .any(|e| e.detail.ends_with(SIMULATED_MARK))
}

/// A session did not end: `session.json` still says `in_progress` (it is
/// being written, or was stopped or crashed before its end).
pub fn unfinished(s: &SessionFolder) -> bool {
    s.manifest.status == SessionStatus::InProgress
}

/// A BIDS label: letters and digits only.
pub fn label(s: &str) -> String {
    s.chars().filter(|c| c.is_ascii_alphanumeric()).collect()
}

/// One TSV cell: `n/a` when empty; tabs and line breaks become spaces.
fn cell(s: &str) -> String {
    if s.is_empty() {
        NA.into()
    } else {
        s.replace(['\t', '\n', '\r'], " ")
    }
}

fn num(v: Option<f64>) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x}"),
        _ => NA.into(),
    }
}

fn tsv(header: &[String], rows: &[Vec<String>]) -> String {
    let mut out = header.join("\t");
    out.push('\n');
    for r in rows {
        out.push_str(&r.iter().map(|c| cell(c)).collect::<Vec<_>>().join("\t"));
        out.push('\n');
    }
    out
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

fn pretty(v: &Value) -> String {
    let mut s = serde_json::to_string_pretty(v).expect("JSON");
    s.push('\n');
    s
}

fn col(desc: &str, units: Option<&str>) -> Value {
    let mut m = Map::new();
    m.insert("Description".into(), desc.into());
    if let Some(u) = units {
        m.insert("Units".into(), u.into());
    }
    Value::Object(m)
}

fn serde_name<T: serde::Serialize>(v: &T) -> String {
    match serde_json::to_value(v) {
        Ok(Value::String(s)) => s,
        _ => String::new(),
    }
}

fn sub_id(s: &SessionFolder) -> String {
    format!("sub-{}", label(s.manifest.participant.as_str()))
}

fn ses_id(s: &SessionFolder) -> String {
    format!("ses-{:02}", s.manifest.session)
}

/// The BIDS task label of a trial: its motion, then its 2-DOF task
/// (`prescribed`, `selfSelected`, `twoDofWorkspace`).
pub fn task_label(t: &TrialRecord) -> String {
    let mut out = label(&t.motion);
    let mut task = label(&t.task);
    if let Some(first) = task.get(..1) {
        task = first.to_uppercase() + &task[1..];
    }
    out.push_str(&task);
    if out.is_empty() {
        "trial".into()
    } else {
        out
    }
}

/// The file stem of a trial inside `beh/`.
fn trial_stem(s: &SessionFolder, t: &TrialRecord) -> String {
    format!(
        "{}_{}_task-{}_acq-{}_run-{:02}",
        sub_id(s),
        ses_id(s),
        task_label(t),
        label(&t.placement),
        t.run.unwrap_or(0)
    )
}

/// Provenance of one session, as JSON (sidecars and README).
fn provenance(s: &SessionFolder) -> Value {
    let m = &s.manifest;
    json!({
        "Simulated": simulated(s),
        "SessionStatus": serde_name(&m.status),
        "StartedAt": crate::session::records::format_wall(&m.started_at),
        "Software": {"Name": m.software.name, "Version": m.software.version},
        "Protocol": {"Path": m.protocol.path, "Sha256": m.protocol.sha256},
        "Source": m.source.uri,
        "Tracking": m.tracking,
        "Seeds": m.seeds,
        "Investigator": m.investigator,
    })
}

fn protocol_meta(p: Option<&Protocol>) -> (String, String, String) {
    match p {
        Some(p) => (
            p.meta().id.clone(),
            p.meta().version.clone(),
            p.meta().title.clone(),
        ),
        None => (String::new(), String::new(), String::new()),
    }
}

/// The whole dataset for `inputs` (sessions sorted by subject and session
/// by the caller or not: the output is sorted either way). `authors` go to
/// `dataset_description.json`'s `Authors` (RECOMMENDED by the
/// specification; smg cannot know them, so the investigator names them);
/// none leaves the key out.
pub fn dataset(inputs: &[Input], smg_version: &str, authors: &[String]) -> Files {
    let mut inputs: Vec<&Input> = inputs.iter().collect();
    inputs.sort_by_key(|i| (sub_id(i.folder), i.folder.manifest.session));
    let mut files = Files::new();
    let any_sim = inputs.iter().any(|i| simulated(i.folder));
    let all_sim = !inputs.is_empty() && inputs.iter().all(|i| simulated(i.folder));

    let name = match (any_sim, all_sim) {
        (_, true) => "SIMULATED sonomyography control sessions (smg demo; not human data)",
        (true, false) => "Sonomyography control sessions (SOME SIMULATED: see README)",
        _ => "Sonomyography control sessions",
    };
    let mut description = json!({
            "Name": name,
            "BIDSVersion": BIDS_VERSION,
            "DatasetType": "raw",
            "GeneratedBy": [{
                "Name": "smg",
                "Version": smg_version,
                "Description": if any_sim {
                    "smg export bids; sessions marked simulated in participants.tsv, the _sessions.tsv files, the _scans.tsv files and the phenotype tables were made by smg demo (phantom frames, simulated participant and investigator)"
                } else {
                    "smg export bids"
                },
            }],
    });
    if !authors.is_empty() {
        description["Authors"] = json!(authors);
    }
    files.insert("dataset_description.json".into(), pretty(&description));
    files.insert("README".into(), readme(&inputs, any_sim));
    participants(&inputs, &mut files);
    for i in &inputs {
        session_files(i, &mut files);
    }
    sessions_tables(&inputs, &mut files);
    phenotype(&inputs, &mut files);
    files
}

fn readme(inputs: &[&Input], any_sim: bool) -> String {
    let mut r = String::new();
    if any_sim {
        r.push_str("WARNING: SIMULATED DATA. Sessions marked simulated=true (participants.tsv, *_scans.tsv, the phenotype/ tables; session_simulated=true in sub-*/sub-*_sessions.tsv) come from `smg demo`: phantom ultrasound frames and a simulated participant and investigator. They are not human data.\n\n");
    }
    let unfinished: Vec<String> = inputs
        .iter()
        .filter(|i| unfinished(i.folder))
        .map(|i| format!("{}/{}", sub_id(i.folder), ses_id(i.folder)))
        .collect();
    if !unfinished.is_empty() {
        r.push_str(&format!("WARNING: UNFINISHED SESSIONS: {} did not end (session_status in_progress in their sub-*_sessions.tsv: still running or stopped when exported, taken on --include-damaged). Their trials and surveys stop where the session stopped; they are not complete sessions.\n\n", unfinished.join(", ")));
    }
    r.push_str("Sonomyography (ultrasound) cursor-control sessions recorded with smg and exported with `smg export bids`.\n\n");
    r.push_str("Layout: sub-<participant>/ses-<NN>/beh/ holds one *_beh.tsv per trial (one row per ultrasound frame: target and cursor positions, points tracked, trajectory segment) with a *_beh.json sidecar describing every column and carrying the session's provenance, and one *_events.tsv per trial (trajectory segments and session events during the trial, onsets from the trial's first frame). *_task-session_events.tsv lists the whole session's events (calibration poses, protocol steps, decisions, notes, faults), onsets from the session start. The task label is the motion (prescribed, selfSelected, twoDof plus the 2-DOF task); the acq label is the probe placement. Surveys are in phenotype/, one table per instrument and session number (<instrument>_ses-<NN>.tsv), one row per participant (BIDS 1.11.1: participant_id is a phenotype table's index), answers about a placement as <placement>_<item> columns. Missing values are n/a.\n\n");
    r.push_str("Sessions:\n");
    for i in inputs {
        let s = i.folder;
        let m = &s.manifest;
        let (pid, pver, _) = protocol_meta(i.protocol);
        r.push_str(&format!(
            "- {}/{}: simulated={}, status={}, protocol {} version {} sha256 {}, source {}, tracker {}, smg {}\n",
            sub_id(s),
            ses_id(s),
            simulated(s),
            serde_name(&m.status),
            cell(&pid),
            cell(&pver),
            m.protocol.sha256,
            m.source.uri,
            m.tracking
                .get("config")
                .and_then(|c| c.as_str())
                .unwrap_or(NA),
            m.software.version
        ));
    }
    r
}

/// participants.tsv from the intake rows (the first session's intake that
/// has one), with the protocol's labels and choices in the sidecar.
fn participants(inputs: &[&Input], files: &mut Files) {
    let mut fields: Vec<String> = vec![];
    let mut sidecar = Map::new();
    sidecar.insert(
        "participant_id".into(),
        col("Participant label as entered in smg", None),
    );
    for i in inputs {
        let from_protocol: Vec<String> = i
            .protocol
            .map(|p| p.intake().iter().map(|f| f.id.clone()).collect())
            .unwrap_or_default();
        let from_rows = i
            .folder
            .surveys
            .values()
            .filter(|r| r.instrument == "intake")
            .map(|r| r.item.clone());
        for f in from_protocol.into_iter().chain(from_rows) {
            if !fields.contains(&f) && f != "participant_id" && f != "simulated" {
                fields.push(f);
            }
        }
        if let Some(p) = i.protocol {
            for f in p.intake() {
                if sidecar.contains_key(&f.id) {
                    continue;
                }
                let mut m = Map::new();
                let mut d = f.label.clone();
                if !f.help.is_empty() {
                    d = format!("{d} ({})", f.help);
                }
                m.insert("Description".into(), d.into());
                match &f.kind {
                    IntakeKind::Choice { choices } => {
                        let l: Map<String, Value> = choices
                            .iter()
                            .map(|c| (c.id.clone(), c.label.clone().into()))
                            .collect();
                        m.insert("Levels".into(), Value::Object(l));
                    }
                    IntakeKind::Integer { .. } | IntakeKind::Number { .. } => {
                        if f.label.contains("(years)") {
                            m.insert("Units".into(), "year".into());
                        }
                    }
                    IntakeKind::Text => {}
                }
                sidecar.insert(f.id.clone(), Value::Object(m));
            }
        }
    }
    for f in &fields {
        sidecar
            .entry(f.clone())
            .or_insert_with(|| col(&format!("Intake field {f}"), None));
    }
    sidecar.insert(
        "simulated".into(),
        json!({"Description": "Whether any of the participant's sessions was simulated (smg demo: not a person)", "Levels": {"true": "simulated", "false": "recorded from a person"}}),
    );
    let mut header = vec!["participant_id".to_string()];
    header.extend(fields.iter().cloned());
    header.push("simulated".into());
    let mut by_sub: BTreeMap<String, (BTreeMap<String, String>, bool)> = BTreeMap::new();
    for i in inputs {
        let e = by_sub.entry(sub_id(i.folder)).or_default();
        e.1 |= simulated(i.folder);
        if e.0.is_empty() {
            for r in i.folder.surveys.values() {
                if r.instrument == "intake" && r.status == SurveyStatus::Answered {
                    e.0.insert(r.item.clone(), r.response.clone());
                }
            }
        }
    }
    let rows: Vec<Vec<String>> = by_sub
        .iter()
        .map(|(sub, (vals, sim))| {
            let mut row = vec![sub.clone()];
            row.extend(
                fields
                    .iter()
                    .map(|f| vals.get(f).cloned().unwrap_or_default()),
            );
            row.push(sim.to_string());
            row
        })
        .collect();
    files.insert("participants.tsv".into(), tsv(&header, &rows));
    files.insert("participants.json".into(), pretty(&Value::Object(sidecar)));
}

/// sub-*/sub-*_sessions.tsv: one row per session with its provenance.
fn sessions_tables(inputs: &[&Input], files: &mut Files) {
    let header = strings(&[
        "session_id",
        "acq_time",
        "session_simulated",
        "session_status",
        "protocol_id",
        "protocol_version",
        "protocol_sha256",
        "source",
        "tracker",
        "smg_version",
    ]);
    let mut by_sub: BTreeMap<String, Vec<Vec<String>>> = BTreeMap::new();
    for i in inputs {
        let s = i.folder;
        let m = &s.manifest;
        let (pid, pver, _) = protocol_meta(i.protocol);
        by_sub.entry(sub_id(s)).or_default().push(vec![
            ses_id(s),
            acq_time(&m.started_at),
            simulated(s).to_string(),
            serde_name(&m.status),
            pid,
            pver,
            m.protocol.sha256.clone(),
            m.source.uri.clone(),
            m.tracking
                .get("config")
                .and_then(|c| c.as_str())
                .unwrap_or_default()
                .to_string(),
            m.software.version.clone(),
        ]);
    }
    let sidecar = pretty(&json!({
        "session_id": col("Session label", None),
        "acq_time": col("Wall-clock time (UTC) the session folder was created", None),
        "session_simulated": {"Description": "Whether the session was made by smg demo (phantom frames, simulated participant and investigator): not human data. (Not `simulated`: BIDS wants _sessions.tsv columns to differ from participants.tsv's.)", "Levels": {"true": "simulated", "false": "recorded from a person"}},
        "session_status": {"Description": "Where the session stood when exported", "Levels": {"completed": "ended normally", "aborted": "ended early by the investigator", "in_progress": "did not end: still running, or stopped or crashed before its end (exported only on --include-damaged; not a complete session)"}},
        "protocol_id": col("Id of the smg protocol script the session followed", None),
        "protocol_version": col("Version of the protocol script", None),
        "protocol_sha256": col("sha256 (hex) of the protocol script's bytes", None),
        "source": col("Ultrasound frame source URI (synthetic: is the simulated phantom)", None),
        "tracker": col("smg tracker configuration (paper is the published algorithm); all parameters are in each _beh.json under SessionProvenance.Tracking", None),
        "smg_version": col("Version of smg that recorded the session", None),
    }));
    for (sub, rows) in by_sub {
        files.insert(format!("{sub}/{sub}_sessions.tsv"), tsv(&header, &rows));
        files.insert(format!("{sub}/{sub}_sessions.json"), sidecar.clone());
    }
}

/// BIDS acq_time: `YYYY-MM-DDThh:mm:ss[.000000]` (UTC, no zone suffix).
fn acq_time(t: &chrono::DateTime<chrono::Utc>) -> String {
    t.format("%Y-%m-%dT%H:%M:%S%.6f").to_string()
}

fn beh_sidecar(i: &Input, t: &TrialRecord) -> Value {
    let (pid, pver, ptitle) = protocol_meta(i.protocol);
    let unit_pos = "Normalised position: 0 is the bottom (left) of the target range, 1 the top (right), as set by calibration";
    json!({
        "TaskName": task_label(t),
        "TaskDescription": format!(
            "Sonomyography cursor control: the participant moves ({}) so that the cursor computed from ultrasound frames follows the target; placement {}, motion {}{}",
            cell(&t.motion_description), t.placement, t.motion,
            if t.task.is_empty() { String::new() } else { format!(", 2-DOF task {}", t.task) }
        ),
        "Instructions": "See the protocol script (protocol id and sha256 in SessionProvenance)",
        "frame": col("Frame index within the trial, from 0", None),
        "t_s": col("Time since the trial's first frame", Some("s")),
        "target_y": col(&format!("Target vertical (1-D) position. {unit_pos}"), Some("arbitrary")),
        "cursor_y": col(&format!("Cursor vertical (1-D) position from the tracker; n/a when the tracker had no estimate. {unit_pos}"), Some("arbitrary")),
        "target_x": col(&format!("Target horizontal position (2-DOF tasks; n/a in 1-D trials). {unit_pos}"), Some("arbitrary")),
        "cursor_x": col(&format!("Cursor horizontal position (2-DOF tasks; n/a in 1-D trials). {unit_pos}"), Some("arbitrary")),
        "points_ok": col("Tracked image points the cursor was computed from in this frame", None),
        "segment": col("Trajectory segment id the frame belongs to (n/a outside segments and in 2-DOF tasks)", None),
        "Trial": {
            "Placement": t.placement,
            "Motion": t.motion,
            "MotionDescription": t.motion_description,
            "Task2Dof": t.task,
            "Run": t.run,
            "Status": t.status.as_str(),
            "Frames": t.frames,
            "DroppedFrames": t.dropped_frames,
            "MAE": t.mae,
            "RMSE": t.rmse,
            "StartSinceSessionStart_s": t.start_t_s,
            "SourceFile": t.frames_file,
        },
        "ProtocolId": pid,
        "ProtocolVersion": pver,
        "ProtocolTitle": ptitle,
        "SessionProvenance": provenance(i.folder),
    })
}

const EVENT_COLUMNS: &[&str] = &["onset", "duration", "trial_type", "step", "detail"];

fn events_sidecar(trial: bool) -> Value {
    let onset = if trial {
        "Time of the event since the trial's first frame (negative: before it)"
    } else {
        "Time of the event since the session started (session clock)"
    };
    json!({
        "onset": col(onset, Some("s")),
        "duration": col("Duration of the event; 0 for instantaneous events; for a pause the rest break's length (n/a if it never ended)", Some("s")),
        "trial_type": {
            "Description": "What the event is: segment (a trajectory segment of the trial), calibration_pose (the pose captured in a calibration attempt), or an events.csv kind of smg (step, decision, note, fault, trial_start, trial_end, frame_stats, session_start, …; docs/codebook.md)",
            "Levels": {
                "segment": "A trajectory segment: detail is its id",
                "calibration_pose": "A calibration pose captured: detail has placement, motion, attempt, pose, points tracked, accepted",
                "step": "The protocol moved to another step",
                "decision": "An investigator's decision (accept, reject, recalibrate, skip, pause, abort)",
                "note": "A free-text note by the investigator",
                "pause": "A rest break (the investigator's pause key): duration until it ended, n/a if it never did",
                "fault": "Something went wrong (source disconnect, bad frame, damaged file)",
            },
        },
        "step": col("Protocol step id the event happened in", None),
        "detail": col("What smg logged (for segments the segment id)", None),
    })
}

fn session_files(i: &Input, files: &mut Files) {
    let s = i.folder;
    let dir = format!("{}/{}", sub_id(s), ses_id(s));
    let sim = simulated(s).to_string();
    let mut scans = vec![];

    // Session-wide events: calibration poses and everything in events.csv;
    // a rest break (the notes the terminal UI's pause key writes, see
    // `PAUSE_START`) is one `pause` row lasting until its end note.
    let mut ev: Vec<(f64, Vec<String>)> = vec![];
    let rows: Vec<_> = s.events.values().collect();
    for (k, e) in rows.iter().enumerate() {
        let pause = e.kind == EventKind::Note && e.detail.starts_with(PAUSE_START);
        let duration = if pause {
            rows[k + 1..]
                .iter()
                .find(|n| n.kind == EventKind::Note && n.detail.starts_with(PAUSE_END))
                .map(|n| format!("{}", n.t_s - e.t_s))
                .unwrap_or_default() // not ended: n/a
        } else {
            "0".into()
        };
        ev.push((
            e.t_s,
            vec![
                format!("{}", e.t_s),
                duration,
                if pause {
                    "pause".into()
                } else {
                    serde_name(&e.kind)
                },
                e.step.clone(),
                e.detail.clone(),
            ],
        ));
    }
    // (placement, motion, attempt, pose) -> (time, reason, points, tracked, accepted)
    type PoseKey = (String, String, u32, String);
    type PoseRow = (f64, String, u32, u32, bool);
    let mut poses: BTreeMap<PoseKey, PoseRow> = BTreeMap::new();
    for c in s.calibrations.values() {
        let key = (
            c.placement.clone(),
            c.motion.clone(),
            c.attempt,
            serde_name(&c.pose),
        );
        let e = poses
            .entry(key)
            .or_insert((c.t_s, c.reason.clone(), 0, 0, c.accepted));
        e.2 += 1;
        e.3 += c.tracked as u32;
    }
    for ((place, motion, attempt, pose), (t, reason, n, tracked, accepted)) in poses {
        ev.push((
            t,
            vec![
                format!("{t}"),
                "0".into(),
                "calibration_pose".into(),
                String::new(),
                format!("placement={place} motion={motion} attempt={attempt} pose={pose} points={n} tracked={tracked} accepted={accepted} ({reason})"),
            ],
        ));
    }
    ev.sort_by(|a, b| a.0.total_cmp(&b.0));
    let session_events: Vec<Vec<String>> = ev.iter().map(|e| e.1.clone()).collect();
    let sess_stem = format!("{}_{}_task-session", sub_id(s), ses_id(s));
    files.insert(
        format!("{dir}/beh/{sess_stem}_events.tsv"),
        tsv(&strings(EVENT_COLUMNS), &session_events),
    );
    let sess_json = events_sidecar(false);
    files.insert(
        format!("{dir}/beh/{sess_stem}_events.json"),
        pretty(&sess_json),
    );
    scans.push(vec![
        format!("beh/{sess_stem}_events.tsv"),
        acq_time(&s.manifest.started_at),
        sim.clone(),
        String::new(),
        String::new(),
        serde_name(&s.manifest.status),
    ]);

    for t in s.trials.values() {
        if t.frames_file.is_empty() || t.run.is_none() {
            continue; // not viable: no frames
        }
        let frames = s.frames(&t.frames_file);
        let stem = trial_stem(s, t);
        let header = strings(crate::session::records::FRAMES_HEADER);
        let rows: Vec<Vec<String>> = frames
            .values()
            .map(|f| {
                vec![
                    f.frame.to_string(),
                    format!("{}", f.t_s),
                    num(f.target_y),
                    num(f.cursor_y),
                    num(f.target_x),
                    num(f.cursor_x),
                    f.points_ok.to_string(),
                    f.segment.clone(),
                ]
            })
            .collect();
        files.insert(format!("{dir}/beh/{stem}_beh.tsv"), tsv(&header, &rows));
        files.insert(
            format!("{dir}/beh/{stem}_beh.json"),
            pretty(&beh_sidecar(i, t)),
        );
        // Trial events: segments from the frames, session events in the
        // trial's span (onsets from its first frame).
        let mut tev: Vec<(f64, Vec<String>)> = vec![];
        let fr: Vec<_> = frames.values().collect();
        let mut k = 0;
        while k < fr.len() {
            let seg = &fr[k].segment;
            let start = fr[k].t_s;
            let mut j = k;
            while j + 1 < fr.len() && fr[j + 1].segment == *seg {
                j += 1;
            }
            let end = fr.get(j + 1).map(|f| f.t_s).unwrap_or(fr[j].t_s);
            if !seg.is_empty() {
                tev.push((
                    start,
                    vec![
                        format!("{start}"),
                        format!("{}", end - start),
                        "segment".into(),
                        String::new(),
                        seg.clone(),
                    ],
                ));
            }
            k = j + 1;
        }
        if let (Some(t0), Some(t1)) = (t.start_t_s, t.end_t_s) {
            for (at, row) in &ev {
                if *at >= t0 && *at <= t1 {
                    let mut r = row.clone();
                    r[0] = format!("{}", at - t0);
                    tev.push((at - t0, r));
                }
            }
        }
        tev.sort_by(|a, b| a.0.total_cmp(&b.0));
        let trows: Vec<Vec<String>> = tev.into_iter().map(|e| e.1).collect();
        files.insert(
            format!("{dir}/beh/{stem}_events.tsv"),
            tsv(&strings(EVENT_COLUMNS), &trows),
        );
        files.insert(
            format!("{dir}/beh/{stem}_events.json"),
            pretty(&events_sidecar(true)),
        );
        let at = t.started_at.as_ref().map(acq_time).unwrap_or_default();
        for suffix in ["beh", "events"] {
            scans.push(vec![
                format!("beh/{stem}_{suffix}.tsv"),
                at.clone(),
                sim.clone(),
                t.placement.clone(),
                t.motion.clone(),
                t.status.as_str().to_string(),
            ]);
        }
    }
    scans.sort();
    let scans_stem = format!("{dir}/{}_{}_scans", sub_id(s), ses_id(s));
    files.insert(
        format!("{scans_stem}.tsv"),
        tsv(
            &strings(&[
                "filename",
                "acq_time",
                "simulated",
                "placement",
                "motion",
                "status",
            ]),
            &scans,
        ),
    );
    files.insert(
        format!("{scans_stem}.json"),
        pretty(&json!({
            "filename": col("File, relative to the session folder", None),
            "acq_time": col("Wall-clock time (UTC) the trial (or session) started", None),
            "simulated": {"Description": "Whether the session was made by smg demo: not human data", "Levels": {"true": "simulated", "false": "recorded from a person"}},
            "placement": col("Probe placement id of the protocol", None),
            "motion": col("Motion (prescribed, self_selected/selfSelected, twoDof)", None),
            "status": col("Trial status (complete, aborted, …) or, for the session events, the session status", None),
        })),
    );
}

/// phenotype/<instrument>_ses-<NN>.tsv: one table per instrument and
/// session number, one row per participant (BIDS 1.11.1 makes
/// `participant_id` a phenotype table's index: one row each), answers
/// about a placement as `<placement>_<item>` columns; sidecar with each
/// item's text and levels. Why not one row per session and placement:
/// `docs/bids.md`.
fn phenotype(inputs: &[&Input], files: &mut Files) {
    // (instrument, session) -> (columns in order: (column, item,
    // placement), rows keyed by subject: answers, session id, simulated,
    // session status).
    type Rows = BTreeMap<String, PhenotypeRow>;
    type Columns = Vec<(String, String, String)>;
    let mut tables: BTreeMap<(String, u32), (Columns, Rows)> = BTreeMap::new();
    let mut described: BTreeMap<String, Map<String, Value>> = BTreeMap::new();
    for i in inputs {
        let s = i.folder;
        for r in s.surveys.values() {
            if r.instrument == "intake" {
                continue;
            }
            let t = tables
                .entry((r.instrument.clone(), s.manifest.session))
                .or_default();
            let column = if r.placement.is_empty() {
                r.item.clone()
            } else {
                format!("{}_{}", r.placement, r.item)
            };
            if !t.0.iter().any(|c| c.0 == column) {
                t.0.push((column.clone(), r.item.clone(), r.placement.clone()));
            }
            let row = t.1.entry(sub_id(s)).or_insert_with(|| PhenotypeRow {
                answers: BTreeMap::new(),
                session: ses_id(s),
                simulated: simulated(s),
                status: serde_name(&s.manifest.status),
            });
            row.simulated |= r.simulated;
            if r.status == SurveyStatus::Answered {
                row.answers.insert(column, r.response.clone());
            }
        }
        if let Some(p) = i.protocol {
            for ins in p.instruments() {
                if described.contains_key(&ins.id) {
                    continue;
                }
                let mut m = Map::new();
                m.insert(
                    "MeasurementToolMetadata".into(),
                    json!({"Description": format!("{} ({}){}", ins.title, ins.kind.name(), if ins.prompt.is_empty() { String::new() } else { format!(": {}", ins.prompt) })}),
                );
                let levels = |anchors: &[String]| -> Option<Map<String, Value>> {
                    let sc = ins.kind.scale()?;
                    let mut l = Map::new();
                    for (k, v) in (sc.min..=sc.max).enumerate() {
                        let lab = if anchors.len() == sc.points() {
                            anchors[k].clone()
                        } else if anchors.len() == 2 && v == sc.min {
                            format!("{v} ({})", anchors[0])
                        } else if anchors.len() == 2 && v == sc.max {
                            format!("{v} ({})", anchors[1])
                        } else {
                            format!("{v} on {}..{}", sc.min, sc.max)
                        };
                        l.insert(v.to_string(), lab.into());
                    }
                    Some(l)
                };
                match &ins.kind {
                    InstrumentKind::Ranking {
                        options,
                        allow_never,
                        never_label,
                    } => {
                        for o in options {
                            let mut l = Map::new();
                            for k in 1..=options.len() {
                                l.insert(
                                    k.to_string(),
                                    format!("rank {k} (1 most preferred)").into(),
                                );
                            }
                            if *allow_never {
                                l.insert("never".into(), never_label.clone().into());
                            }
                            m.insert(o.id.clone(), json!({"Description": format!("{}: rank of {}", ins.title, o.label), "Levels": l}));
                        }
                    }
                    InstrumentKind::Choice { choices, .. } => {
                        let l: Map<String, Value> = choices
                            .iter()
                            .map(|c| (c.id.clone(), c.label.clone().into()))
                            .collect();
                        for it in &ins.items {
                            m.insert(it.id.clone(), json!({"Description": it.text, "Levels": l}));
                        }
                    }
                    InstrumentKind::Sam { .. }
                    | InstrumentKind::Likert { .. }
                    | InstrumentKind::Rating { .. }
                    | InstrumentKind::FreeText => {
                        for it in &ins.items {
                            let mut d = Map::new();
                            d.insert("Description".into(), it.text.clone().into());
                            if let Some(l) = levels(&it.anchors) {
                                d.insert("Levels".into(), Value::Object(l));
                            }
                            m.insert(it.id.clone(), Value::Object(d));
                        }
                    }
                }
                described.insert(ins.id.clone(), m);
            }
        }
    }
    // Every subject gets a row in every table (n/a where that session did
    // not give the instrument or the subject has no such session): the
    // validator (1.15.0) wants each table to list exactly the dataset's
    // subjects.
    let mut subjects: BTreeMap<String, bool> = BTreeMap::new();
    for i in inputs {
        *subjects.entry(sub_id(i.folder)).or_default() |= simulated(i.folder);
    }
    for ((ins, session), (columns, mut rows)) in tables {
        for (sub, sim) in &subjects {
            rows.entry(sub.clone()).or_insert_with(|| PhenotypeRow {
                answers: BTreeMap::new(),
                session: String::new(),
                simulated: *sim,
                status: String::new(),
            });
        }
        let mut header = strings(&["participant_id", "session_id"]);
        header.extend(columns.iter().map(|c| c.0.clone()));
        header.extend(strings(&["simulated", "session_status"]));
        let body: Vec<Vec<String>> = rows
            .iter()
            .map(|(sub, row)| {
                let mut r = vec![sub.clone(), row.session.clone()];
                r.extend(
                    columns
                        .iter()
                        .map(|c| row.answers.get(&c.0).cloned().unwrap_or_default()),
                );
                r.push(row.simulated.to_string());
                r.push(row.status.clone());
                r
            })
            .collect();
        let items = described.get(&ins).cloned().unwrap_or_default();
        let mut side = Map::new();
        let mut tool = items
            .get("MeasurementToolMetadata")
            .cloned()
            .unwrap_or_else(|| json!({"Description": format!("Instrument {ins}")}));
        let text = tool["Description"].as_str().unwrap_or_default().to_string();
        tool["Description"] = format!("{text}. Given in session ses-{session:02}").into();
        side.insert("MeasurementToolMetadata".into(), tool);
        side.insert("participant_id".into(), col("Participant", None));
        side.insert(
            "session_id".into(),
            col(
                &format!("Session the answers come from (always ses-{session:02} in this table; n/a for a participant without that session)"),
                None,
            ),
        );
        for (column, item, place) in &columns {
            let mut d = items
                .get(item)
                .cloned()
                .unwrap_or_else(|| col(&format!("Item {item} of {ins}"), None));
            if !place.is_empty() {
                let text = d["Description"].as_str().unwrap_or_default().to_string();
                d["Description"] = format!("About placement {place}: {text}").into();
            }
            side.insert(column.clone(), d);
        }
        side.insert(
            "simulated".into(),
            json!({"Description": "Whether the session or its answers were simulated (smg demo: not a person)", "Levels": {"true": "simulated", "false": "a person's answers"}}),
        );
        side.insert(
            "session_status".into(),
            json!({"Description": "Where the session stood when exported (n/a for a participant without that session)", "Levels": {"completed": "ended normally", "aborted": "ended early by the investigator", "in_progress": "did not end: its surveys stop where the session stopped (exported only on --include-damaged)"}}),
        );
        let stem = format!("phenotype/{ins}_ses-{session:02}");
        files.insert(format!("{stem}.tsv"), tsv(&header, &body));
        files.insert(format!("{stem}.json"), pretty(&Value::Object(side)));
    }
}

/// One participant's row of a phenotype table.
struct PhenotypeRow {
    answers: BTreeMap<String, String>,
    /// `ses-NN`, empty for a participant without that session.
    session: String,
    simulated: bool,
    /// `session.json` status, empty for a participant without that session.
    status: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_and_cells() {
        assert_eq!(label("self_selected"), "selfselected");
        assert_eq!(cell(""), "n/a");
        assert_eq!(cell("a\tb\nc"), "a b c");
        assert_eq!(num(None), "n/a");
        assert_eq!(num(Some(f64::NAN)), "n/a");
        assert_eq!(num(Some(0.5)), "0.5");
        let t = tsv(&strings(&["a", "b"]), &[vec!["1".into(), String::new()]]);
        assert_eq!(t, "a\tb\n1\tn/a\n");
    }
}
