//! Starting a new session folder: the one sequence `smg run` and `smg demo`
//! share (as [`super::reopen`] is for continuing one). The manifest gets the
//! protocol's sha256, the source, every tracking parameter and every seed;
//! the protocol is copied beside it; the engine starts at the first step
//! with the trajectory seed the protocol gives. What differs between the two
//! commands (a live or simulated source, the investigator's name, the extra
//! seeds of a simulation) is the caller's.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context;

use crate::protocol::Protocol;
use crate::session::engine::{Engine, EngineOptions};
use crate::session::label::Label;
use crate::session::store::{NewSession, ProtocolRef, SourceRef, Store};
use crate::tracking::params::TrackingParams;

/// What a new session is started with.
pub struct Start<'a> {
    /// The sessions root; made if missing.
    pub sessions: &'a Path,
    /// The protocol file (hashed into the manifest and copied).
    pub protocol_path: &'a Path,
    /// The protocol as loaded from `protocol_path`.
    pub protocol: &'a Protocol,
    pub participant: Label,
    pub cohort: String,
    pub investigator: String,
    pub source: SourceRef,
    pub tracking: &'a TrackingParams,
    /// Seeds besides the trajectory's (which is always the protocol's and
    /// is added here under `trajectory`).
    pub extra_seeds: BTreeMap<String, u64>,
}

/// A new session: its store (folder made, protocol copied) and its engine at
/// the first step.
pub struct Started {
    pub store: Store,
    pub engine: Engine,
}

/// Makes the session folder and the engine for `s`.
pub fn start(s: Start<'_>) -> anyhow::Result<Started> {
    let seed = s.protocol.seed();
    let mut seeds = s.extra_seeds;
    seeds.insert("trajectory".to_string(), seed);
    let new = NewSession {
        participant: s.participant,
        cohort: s.cohort,
        investigator: s.investigator,
        protocol: ProtocolRef::from_file(s.protocol_path)?,
        source: s.source,
        tracking: serde_json::to_value(s.tracking)?,
        seeds,
        trial_segments: s.protocol.trial_segment_ids(seed),
        started_at: chrono::Utc::now(),
    };
    std::fs::create_dir_all(s.sessions)
        .with_context(|| format!("create the sessions folder {}", s.sessions.display()))?;
    let store = Store::create(s.sessions, new)?;
    store.keep_protocol_copy()?;
    let engine = Engine::new(s.protocol, seed, EngineOptions::from_tracking(s.tracking));
    Ok(Started { store, engine })
}
