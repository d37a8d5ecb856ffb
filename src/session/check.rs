//! The checks of `smg check` over one session folder read by
//! [`super::folder`]: manifest against rows, the protocol copy against its
//! sha256, trial rows against per-frame files and recordings, damage,
//! locks, stray files and placements the protocol has that the session
//! neither ran, skipped nor found not viable. `deep` also replays every
//! recording ([`super::replay`]).
//!
//! Reads only. Not responsible for finding the folders ([`super::folder::discover`])
//! nor for printing ([`crate::cli`]).

use std::collections::BTreeSet;

use super::folder::SessionFolder;
use super::lock::LockState;
use super::records::{EventKind, TrialStatus};
use super::replay::{replay_session, Verdict};
use super::store::{sha256_hex, SessionStatus, PROTOCOL_COPY_FILE, TRIALS_FILE};
use crate::protocol::Protocol;

/// The verdict on one session.
#[derive(Debug, Clone, PartialEq)]
pub struct Checked {
    /// `sub-P01/ses-01`.
    pub name: String,
    /// One line each: file, row, what.
    pub problems: Vec<String>,
    /// `24 trials (1 interrupted, redone), 1 skipped, 1 not viable`.
    pub summary: String,
    /// A live process holds the session's lock.
    pub in_progress: bool,
    /// The protocol id (from the copy, empty when unreadable) and sha256
    /// (the manifest's).
    pub protocol_id: String,
    pub protocol_sha256: String,
}

/// The detail of the events the engine writes for the steps a not-viable
/// combination leaves out: those are not skips (the combination has its
/// `not_viable` row).
pub const NOT_VIABLE_SKIP: &str = "skipped: not viable (";

/// A skipped step of `events.csv`: its step id.
pub fn skipped_steps(f: &SessionFolder) -> Vec<String> {
    f.events
        .values()
        .filter(|e| {
            e.kind == EventKind::Decision
                && e.detail.starts_with("skipped:")
                && !e.detail.starts_with(NOT_VIABLE_SKIP)
        })
        .map(|e| e.step.clone())
        .collect()
}

/// Check the session `f`.
pub fn check_session(f: &SessionFolder, deep: bool) -> Checked {
    let mut p: Vec<String> = Vec::new();
    let m = &f.manifest;
    let live = f.in_progress();
    for d in &f.damage {
        // A live session's last row may be mid-write: not damage yet.
        if !(live && d.kind == super::folder::DamageKind::CutRow) {
            p.push(d.to_string());
        }
    }
    match &f.lock {
        None => {}
        Some(LockState::Live(o)) if m.status != SessionStatus::InProgress => p.push(format!(
            ".lock: held by pid {} but session.json says {}",
            o.pid,
            status_name(m.status)
        )),
        Some(LockState::Live(_)) => {}
        Some(LockState::Stale(o)) => p.push(format!(
            ".lock: stale (pid {} on {} since {} is gone); the session's process ended without releasing it",
            o.pid, o.host, o.since
        )),
        Some(LockState::OtherHost(o)) => p.push(format!(
            ".lock: held on host {} (pid {}), which cannot be checked from here",
            o.host, o.pid
        )),
        Some(LockState::Unreadable(t)) => p.push(format!(".lock: not a lock smg wrote ({t})")),
    }
    match (m.status, m.ended_at.is_some()) {
        (SessionStatus::InProgress, true) => {
            p.push("session.json: status in_progress but ended_at is set".into())
        }
        (SessionStatus::Completed | SessionStatus::Aborted, false) => p.push(format!(
            "session.json: status {} but no ended_at",
            status_name(m.status)
        )),
        (SessionStatus::InProgress, false) if !live => p.push(
            "session.json: in_progress but no process holds it (it stopped or crashed; `smg run --resume` continues it)".into(),
        ),
        _ => {}
    }
    let ended = f.events.values().any(|e| e.kind == EventKind::SessionEnd);
    if (m.status != SessionStatus::InProgress) != ended {
        p.push(format!(
            "events.csv: {} session_end event but session.json says {}",
            if ended { "a" } else { "no" },
            status_name(m.status)
        ));
    }
    // The protocol copy.
    let mut protocol = None;
    if !f.protocol_copy {
        p.push(format!("{PROTOCOL_COPY_FILE}: missing"));
    } else {
        match std::fs::read(f.path(PROTOCOL_COPY_FILE)) {
            Err(e) => p.push(format!("{PROTOCOL_COPY_FILE}: cannot read: {e}")),
            Ok(bytes) => {
                let sha = sha256_hex(&bytes);
                if sha != m.protocol.sha256 {
                    p.push(format!(
                        "{PROTOCOL_COPY_FILE}: sha256 {sha} is not the manifest's {}",
                        m.protocol.sha256
                    ));
                }
                match Protocol::from_str(&String::from_utf8_lossy(&bytes), PROTOCOL_COPY_FILE) {
                    Ok(pr) => protocol = Some(pr),
                    Err(e) => p.push(format!("{PROTOCOL_COPY_FILE}: {e}")),
                }
            }
        }
    }
    // Trial rows against per-frame files.
    let with_file: BTreeSet<&str> = f
        .trials
        .values()
        .map(|t| t.frames_file.as_str())
        .filter(|s| !s.is_empty())
        .collect();
    for r in &f.trials.rows {
        let t = &r.row;
        if t.frames_file.is_empty() {
            continue;
        }
        let frames = f.frames(&t.frames_file);
        for d in &frames.damage {
            p.push(format!("{d} (trials.csv line {})", r.line));
        }
        if frames
            .damage
            .iter()
            .all(|d| d.kind != super::folder::DamageKind::Missing)
            && frames.rows.len() as u64 != t.frames
        {
            p.push(format!(
                "{TRIALS_FILE} line {}: says {} frames, {} has {}",
                r.line,
                t.frames,
                t.frames_file,
                frames.rows.len()
            ));
        }
    }
    let mut running = 0;
    for tf in &f.trial_files {
        let unlisted = tf.frames && !with_file.contains(tf.frames_file().as_str());
        if unlisted {
            if live {
                // The trial is running: its row comes when it ends.
                running += 1;
            } else {
                p.push(format!(
                    "{}: no trials.csv row (a trial cut short; `smg run --resume` records it as interrupted)",
                    tf.frames_file()
                ));
            }
        }
        if !tf.frames {
            p.push(format!(
                "{}: recording files without their per-frame file",
                tf.stem
            ));
        }
        // A running trial's recording is still being written.
        if tf.recorded() && !(live && unlisted) {
            check_recording(f, tf, &mut p);
        }
    }
    for s in &f.stray {
        p.push(format!("{s}: no part of smg writes this"));
    }
    // Placements the protocol has that the session left out.
    let skipped = skipped_steps(f);
    if let (Some(pr), SessionStatus::Completed) = (&protocol, m.status) {
        for pl in pr.placements() {
            for mo in &pr.one_dof().motions {
                let label = super::label::Label::from_id(mo.id())
                    .map(|l| l.to_string())
                    .unwrap_or_default();
                let ran = f
                    .trials
                    .values()
                    .any(|t| t.placement == pl.id && t.motion == label && t.task.is_empty());
                let prefix = format!("one_dof.{}.{}.", pl.id, mo.id());
                let attach = format!("one_dof.{}.attach", pl.id);
                let skip = skipped
                    .iter()
                    .any(|s| s.starts_with(&prefix) || *s == attach);
                if !ran && !skip {
                    p.push(format!(
                        "trials.csv: no trial, skip or not-viable for placement {} motion {}",
                        pl.id,
                        mo.id()
                    ));
                }
            }
        }
    }
    if deep {
        match replay_session(&f.dir, None) {
            Err(e) => p.push(format!(
                "replay: {}",
                super::error_line::one_line(e.as_ref())
            )),
            Ok(trials) => {
                for t in trials {
                    if matches!(
                        t.verdict,
                        Verdict::Differs | Verdict::Incomplete | Verdict::Damaged(_)
                    ) {
                        p.push(format!("replay: {}", t.summary()));
                    }
                }
            }
        }
    }
    Checked {
        name: f.name(),
        problems: p,
        summary: {
            let mut s = summary(f, skipped_combinations(&skipped));
            if running > 0 {
                s.push_str(&format!(", {running} running"));
            }
            s
        },
        in_progress: live,
        protocol_id: protocol.map(|pr| pr.meta().id.clone()).unwrap_or_default(),
        protocol_sha256: m.protocol.sha256.clone(),
    }
}

fn check_recording(f: &SessionFolder, tf: &super::folder::TrialFiles, p: &mut Vec<String>) {
    for (has, name) in [
        (tf.video, tf.video_file()),
        (tf.video_index, tf.video_index_file()),
        (tf.tracker, tf.tracker_file()),
    ] {
        if !has {
            p.push(format!(
                "{name}: missing (the trial's recording is incomplete)"
            ));
        }
    }
    if tf.tracker {
        match f.tracker(&tf.tracker_file()) {
            Err(d) => p.push(d.to_string()),
            Ok(t) => {
                // The further references (every calibration pose,
                // keyframes): each file the tracker file names is there,
                // and no other.
                let listed = t
                    .anchored
                    .map(|a| a.extra_reference_files)
                    .unwrap_or_default();
                for name in listed.iter().filter(|n| !tf.extra_references.contains(n)) {
                    p.push(format!(
                        "{name}: missing (named by {}; `smg replay` cannot restore the tracker)",
                        tf.tracker_file()
                    ));
                }
                for name in tf.extra_references.iter().filter(|n| !listed.contains(n)) {
                    p.push(format!("{name}: no part of smg writes this"));
                }
            }
        }
    }
    if tf.video_index && tf.video {
        let index = f.video_index(&tf.video_index_file());
        for d in &index.damage {
            p.push(d.to_string());
        }
        match video_frames(&f.path(&tf.video_file())) {
            Err(e) => p.push(format!("{}: {e}", tf.video_file())),
            Ok(n) if n != index.rows.len() as u64 => p.push(format!(
                "{}: {n} frames, its index {} has {} rows",
                tf.video_file(),
                tf.video_index_file(),
                index.rows.len()
            )),
            Ok(_) => {}
        }
    }
}

/// The frame count a video's container states (no decoding).
fn video_frames(path: &std::path::Path) -> Result<u64, String> {
    use opencv::prelude::*;
    use opencv::videoio::{VideoCapture, CAP_FFMPEG, CAP_PROP_FRAME_COUNT};
    let s = path.to_str().ok_or("the path is not UTF-8")?;
    let cap = VideoCapture::from_file(s, CAP_FFMPEG).map_err(|e| e.to_string())?;
    if !cap.is_opened().map_err(|e| e.to_string())? {
        return Err("OpenCV cannot open it as a video".into());
    }
    let n = cap.get(CAP_PROP_FRAME_COUNT).map_err(|e| e.to_string())?;
    Ok(n.max(0.0) as u64)
}

/// Distinct combinations among skipped step ids: `one_dof.BIC.prescribed`
/// for `one_dof.BIC.prescribed.trial1.calibrate`, the step itself otherwise.
fn skipped_combinations(steps: &[String]) -> usize {
    steps
        .iter()
        .map(|s| s.splitn(4, '.').take(3).collect::<Vec<_>>().join("."))
        .collect::<BTreeSet<_>>()
        .len()
}

/// `24 trials (1 interrupted, redone), 1 skipped, 1 not viable`.
fn summary(f: &SessionFolder, skipped: usize) -> String {
    let count = |s: TrialStatus| f.trials.values().filter(|t| t.status == s).count();
    let complete = count(TrialStatus::Complete);
    let interrupted = count(TrialStatus::Interrupted);
    let not_viable = count(TrialStatus::NotViable);
    let mut s = format!("{complete} trials");
    if interrupted > 0 {
        s.push_str(&format!(" ({interrupted} interrupted, redone)"));
    }
    s.push_str(&format!(", {skipped} skipped, {not_viable} not viable"));
    s
}

/// `in_progress`, `completed`, `aborted`, as session.json spells it.
pub fn status_name(s: SessionStatus) -> &'static str {
    match s {
        SessionStatus::InProgress => "in_progress",
        SessionStatus::Completed => "completed",
        SessionStatus::Aborted => "aborted",
    }
}
