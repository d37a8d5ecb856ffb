//! Reopening an interrupted session folder to continue it: the checks that
//! `smg run --resume` and `smg demo --resume` share. The session must still
//! be in progress, and its protocol file must be the very script it began
//! with (same sha256): a study resumes under the rules it started with.
//! The engine continues at the step where the session stopped, with the
//! seed and tracking parameters it began with; the source is the caller's.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

use crate::protocol::Protocol;
use crate::session::engine::{Engine, EngineOptions};
use crate::session::store::{Manifest, ProtocolRef, Resumed, SessionStatus, Store};
use crate::tracking::params::TrackingParams;

/// A session folder reopened for resuming.
pub struct Reopened {
    pub resumed: Resumed,
    /// The manifest as found (a copy: `resumed.store` owns the live one).
    pub manifest: Manifest,
    pub protocol: Protocol,
    /// The tracking parameters the session began with.
    pub tracking: TrackingParams,
    /// The engine at the step where the session stopped.
    pub engine: Engine,
}

/// Reopens `dir` (see `Store::open_existing`) and checks it can resume.
pub fn reopen(dir: &Path) -> anyhow::Result<Reopened> {
    let resumed = Store::open_existing(dir).with_context(|| format!("reopen {}", dir.display()))?;
    let manifest = resumed.store.manifest().clone();
    if manifest.status != SessionStatus::InProgress {
        bail!(
            "{}: the session is {}, there is nothing to resume",
            dir.display(),
            serde_json::to_value(manifest.status)?
                .as_str()
                .unwrap_or("over")
        );
    }
    let path = PathBuf::from(&manifest.protocol.path);
    let now = ProtocolRef::from_file(&path).with_context(|| {
        format!(
            "the session's protocol {} (from its session.json)",
            path.display()
        )
    })?;
    if now.sha256 != manifest.protocol.sha256 {
        bail!(
            "{}: the protocol file changed since the session started (sha256 {} then, {} now); \
             a session resumes only with the script it began with",
            path.display(),
            manifest.protocol.sha256,
            now.sha256
        );
    }
    // Folders made before the copy was kept get it now.
    resumed.store.keep_protocol_copy()?;
    let protocol = Protocol::from_file(&path)?;
    let seed = *manifest
        .seeds
        .get("trajectory")
        .context("session.json has no trajectory seed")?;
    let tracking: TrackingParams = serde_json::from_value(manifest.tracking.clone())
        .context("session.json: tracking parameters")?;
    let step = resumed.current_step.as_ref().map_or(0, |s| s.index);
    // The session clock goes on from the resume's own event (stamped by
    // the wall clock since the session's start, or the last event's time
    // if later), so that `t_s` never decreases.
    let resumed_at = manifest.resumes.last().map_or(0.0, |w| {
        (*w - manifest.started_at).num_milliseconds() as f64 / 1e3
    });
    let t = resumed
        .events
        .iter()
        .map(|e| e.t_s)
        .fold(resumed_at, f64::max);
    let mut engine = Engine::resume_at(
        &protocol,
        seed,
        EngineOptions::from_tracking(&tracking),
        step,
        t,
        &resumed.trials,
        &resumed.calibrations,
    );
    engine.restore_choices(&resumed.events);
    Ok(Reopened {
        resumed,
        manifest,
        protocol,
        tracking,
        engine,
    })
}
