//! Reopening a session folder after its process ended ([`Store::open_existing`]):
//! every log read back with its header checked, a cut last row reported,
//! kept in the file and listed in the manifest, and a trial that was
//! running recorded as interrupted. What the session continues with is
//! returned as [`Resumed`].

use super::*;

/// A session reopened by [`Store::open_existing`], with everything its files
/// held.
pub struct Resumed {
    pub store: Store,
    /// The step to continue at.
    pub current_step: Option<StepRef>,
    /// Every row of `trials.csv`, including those just added for
    /// `interrupted`.
    pub trials: Vec<TrialRecord>,
    /// Trials found started but never finished, now recorded as interrupted.
    pub interrupted: Vec<TrialRecord>,
    pub events: Vec<EventRow>,
    pub surveys: Vec<SurveyRow>,
    pub calibrations: Vec<CalibrationRow>,
    /// Cut rows found in this reopening (in any file, per-frame files
    /// included); each is also logged as a fault event.
    pub damaged: Vec<DamagedRange>,
}

impl Store {
    /// Reopen the session folder `dir` after its process ended, now.
    /// See [`Store::open_existing_at`].
    pub fn open_existing(dir: &Path) -> Result<Resumed, StoreError> {
        Store::open_existing_at(dir, Utc::now())
    }

    /// Reopen the session folder `dir` at wall-clock time `now`: read the
    /// manifest and every CSV back (checking headers), report and keep any
    /// cut last row (terminating it so that new rows start on their own
    /// line, and listing it in the manifest so later reads leave it out),
    /// and record every trial that was started but never finished as
    /// interrupted (a `trials.csv` row and an event; its per-frame file stays
    /// as it is, and the redo gets the next run number).
    ///
    /// Events written now are stamped `t_s` = seconds from the session's
    /// start to `now` on the wall clock, or the last event's `t_s` if that is
    /// later (a simulated clock may have run ahead), so `t_s` never decreases.
    pub fn open_existing_at(dir: &Path, now: DateTime<Utc>) -> Result<Resumed, StoreError> {
        let manifest_path = dir.join(MANIFEST_FILE);
        let json = fs::read(&manifest_path).map_err(|e| {
            if e.kind() == io::ErrorKind::NotFound {
                StoreError::BadManifest {
                    path: manifest_path.clone(),
                    message: "missing: this is not a session folder, or its creation was cut short before the manifest was written".into(),
                }
            } else {
                io_error("read", &manifest_path)(e)
            }
        })?;
        // Before anything is written: one process at a time.
        let lock = SessionLock::acquire(dir)?;
        let manifest: Manifest =
            serde_json::from_slice(&json).map_err(|e| StoreError::BadManifest {
                path: manifest_path.clone(),
                message: e.to_string(),
            })?;
        if manifest.format != MANIFEST_FORMAT {
            return Err(StoreError::BadManifest {
                path: manifest_path,
                message: format!(
                    "format is {:?}, this store reads {MANIFEST_FORMAT:?}",
                    manifest.format
                ),
            });
        }
        let mut found = Vec::new();
        let mut open = |name: &str, header: &[String], manifest: &mut Manifest| {
            reopen_log(dir, name, header, manifest, now, &mut found)
        };
        let mut m = manifest;
        let (events, ev) = open(EVENTS_FILE, &strings(EVENTS_HEADER), &mut m)?;
        let (surveys, sv) = open(SURVEYS_FILE, &strings(SURVEYS_HEADER), &mut m)?;
        let (calibrations, cal) = open(CALIBRATIONS_FILE, &strings(CALIBRATIONS_HEADER), &mut m)?;
        let trials_hdr = trials_header(&m.trial_segments);
        let (trials, tr) = open(TRIALS_FILE, &trials_hdr, &mut m)?;

        let events_rows: Vec<EventRow> = typed(&dir.join(EVENTS_FILE), EVENTS_HEADER, &ev)?;
        let survey_rows: Vec<SurveyRow> = typed(&dir.join(SURVEYS_FILE), SURVEYS_HEADER, &sv)?;
        let calibration_rows: Vec<CalibrationRow> =
            typed(&dir.join(CALIBRATIONS_FILE), CALIBRATIONS_HEADER, &cal)?;
        let mut trial_rows = Vec::new();
        for (line, rec) in &tr.records {
            let cells: Vec<&str> = rec.iter().collect();
            let t = TrialRecord::from_cells(&trials_hdr, &cells, &m.trial_segments).map_err(
                |message| StoreError::BadRow {
                    path: dir.join(TRIALS_FILE),
                    line: *line,
                    message,
                },
            )?;
            trial_rows.push(t);
        }

        let last_t = events_rows.iter().map(|e| e.t_s).fold(0.0, f64::max);
        let mut at = Stamp::from_wall(m.started_at, now);
        at.t_s = at.t_s.max(last_t);

        m.resumes.push(now);
        let mut store = Store {
            dir: dir.to_path_buf(),
            manifest: m,
            events,
            surveys,
            calibrations,
            trials,
            lock,
            written: Vec::new(),
        };
        store.write_manifest()?;

        // Trials whose per-frame file exists but which have no row.
        let finished: BTreeSet<&str> = trial_rows
            .iter()
            .map(|t| t.frames_file.as_str())
            .filter(|f| !f.is_empty())
            .collect();
        let mut unfinished = Vec::new();
        for (name, f) in store.frames_files()? {
            if !finished.contains(name.as_str()) {
                unfinished.push((name, f));
            }
        }
        let mut interrupted = Vec::new();
        let why_unfinished = unfinished_reason(&events_rows);
        for (name, f) in unfinished {
            let path = dir.join(&name);
            let back = read_csv(&path, FRAMES_HEADER, &[])?;
            if let Some(frag) = &back.fragment {
                found.push(DamagedRange {
                    file: name.clone(),
                    offset: frag.offset,
                    len: frag.len,
                    line: frag.line,
                    found_at: now,
                });
            }
            let last_frame_t = match back.records.last() {
                None => None,
                Some((line, rec)) => Some(
                    rec.get(1)
                        .and_then(|t| t.parse::<f64>().ok())
                        .ok_or_else(|| StoreError::BadRow {
                            path: path.clone(),
                            line: *line,
                            message: format!("t_s {:?} is not a number", rec.get(1)),
                        })?,
                ),
            };
            let start = events_rows
                .iter()
                .rev()
                .find(|e| e.kind == EventKind::TrialStart && e.detail == name);
            let record = TrialRecord {
                started_at: start.map(|e| e.wall_time),
                ended_at: start
                    .zip(last_frame_t)
                    .map(|(e, t)| e.wall_time + chrono::Duration::microseconds((t * 1e6) as i64)),
                start_t_s: start.map(|e| e.t_s),
                end_t_s: start.zip(last_frame_t).map(|(e, t)| e.t_s + t),
                frames: back.records.len() as u64,
                frames_file: name,
                reason: why_unfinished.clone(),
                ..blank_record(
                    &f.participant,
                    f.session,
                    &f.key,
                    Some(f.run),
                    TrialStatus::Interrupted,
                )
            };
            interrupted.push(record);
        }

        store.store_event(
            at,
            EventKind::SessionResume,
            format!(
                "{} interrupted trial(s), {} cut row(s); {}; {}",
                interrupted.len(),
                found.len(),
                continues_at(store.manifest.current_step.as_ref()),
                previous_stop(&events_rows)
            ),
        )?;
        if let Some(old) = store.lock.taken_over().cloned() {
            if old.pid != std::process::id() {
                store.store_event(at, EventKind::Fault, stale_lock_detail(&old))?;
            }
        }
        for d in &found {
            store.store_event(
                at,
                EventKind::Fault,
                format!(
                    "cut last row in {} at line {} ({} bytes): kept in the file, left out of the data",
                    d.file, d.line, d.len
                ),
            )?;
        }
        for t in &interrupted {
            store.append_trial(t)?;
            store.store_event(at, EventKind::TrialInterrupted, t.frames_file.clone())?;
        }
        store.sync()?;
        trial_rows.extend(interrupted.iter().cloned());
        Ok(Resumed {
            current_step: store.manifest.current_step.clone(),
            store,
            trials: trial_rows,
            interrupted,
            events: events_rows,
            surveys: survey_rows,
            calibrations: calibration_rows,
            damaged: found,
        })
    }
}

/// Where a resumed session continues, for its `session_resume` event.
pub(super) fn continues_at(step: Option<&StepRef>) -> String {
    match step {
        Some(s) => format!("continues at step {} ({})", s.index + 1, s.id),
        None => "continues at the first step".into(),
    }
}

/// The `session_stop` the previous process logged after its last start or
/// resume, if it stopped cleanly.
pub(super) fn clean_stop(events: &[EventRow]) -> Option<&EventRow> {
    let since = events
        .iter()
        .rposition(|e| matches!(e.kind, EventKind::SessionStart | EventKind::SessionResume))
        .map_or(0, |i| i + 1);
    events[since..]
        .iter()
        .rev()
        .find(|e| e.kind == EventKind::SessionStop)
}

/// Why a trial found unfinished on resume has no row: the previous process
/// stopped cleanly during it (the investigator quit; its reason from the
/// `session_stop` event), or it ended without stopping (killed, power lost,
/// crashed).
pub(super) fn unfinished_reason(events: &[EventRow]) -> String {
    match clean_stop(events) {
        Some(stop) => {
            // `stopped at step N (<id>): <why>; the session stays in progress`
            let why = stop
                .detail
                .split_once("): ")
                .map_or(stop.detail.as_str(), |(_, w)| w);
            let why = why
                .split_once("; the session stays")
                .map_or(why, |(w, _)| w);
            format!(
                "the session was stopped cleanly during the trial ({why}); its row was written \
                 on resume"
            )
        }
        None => "the session's process ended during the trial without stopping cleanly \
                 (killed, power lost or crashed); found on resume"
            .into(),
    }
}

/// How the previous process left the session, from its events: the
/// `session_stop` it logged after its last start or resume, or, when there
/// is none (the process was killed or crashed), its last event.
pub(super) fn previous_stop(events: &[EventRow]) -> String {
    if let Some(stop) = clean_stop(events) {
        return format!(
            "the previous process stopped cleanly at {:.3} s in step {}",
            stop.t_s, stop.step
        );
    }
    match events.last() {
        Some(last) => format!(
            "the previous process ended without stopping cleanly (no session_stop event; \
             its last event: {} at {:.3} s in step {})",
            serde_json::to_value(last.kind)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default(),
            last.t_s,
            if last.step.is_empty() {
                "-"
            } else {
                &last.step
            }
        ),
        None => "the previous process left no events".into(),
    }
}

/// A trials.csv row with its ids and status, and nothing measured yet.
pub(super) fn blank_record(
    participant: &Label,
    session: u32,
    key: &TrialKey,
    run: Option<u32>,
    status: TrialStatus,
) -> TrialRecord {
    TrialRecord {
        participant: participant.to_string(),
        session,
        placement: key.placement.to_string(),
        motion: key.motion.to_string(),
        motion_description: String::new(),
        task: key.task.as_ref().map_or_else(String::new, Label::to_string),
        run,
        status,
        started_at: None,
        ended_at: None,
        start_t_s: None,
        end_t_s: None,
        frames: 0,
        dropped_frames: 0,
        mae: None,
        rmse: None,
        segments: Vec::new(),
        updown_distance_px: None,
        coverage: None,
        latency_median_ms: None,
        latency_p99_ms: None,
        frames_file: String::new(),
        reason: String::new(),
    }
}

/// Reopen one of the session's CSV logs for appending: check its header,
/// read its rows, and if its last row was cut, record that in the manifest
/// (first, atomically) and then terminate the cut row with a newline.
pub(super) fn reopen_log(
    dir: &Path,
    name: &str,
    header: &[String],
    manifest: &mut Manifest,
    now: DateTime<Utc>,
    found: &mut Vec<DamagedRange>,
) -> Result<(Appender, ReadBack), StoreError> {
    let path = dir.join(name);
    let known: Vec<Range<u64>> = manifest
        .damaged
        .iter()
        .filter(|d| d.file == name)
        .map(DamagedRange::bytes)
        .collect();
    let back = read_csv(&path, header, &known)?;
    if !back.header_present {
        return Err(StoreError::BadRow {
            path,
            line: 1,
            message: "the header line is incomplete; the session's creation was cut short".into(),
        });
    }
    let mut appender = Appender::open(&path)?;
    // A crash between recording a cut row and terminating it leaves the
    // recorded range one byte past the end of the file.
    let pending = known.iter().any(|r| r.end == back.len + 1);
    if let Some(frag) = &back.fragment {
        let d = DamagedRange {
            file: name.to_owned(),
            offset: frag.offset,
            len: frag.len + 1,
            line: frag.line,
            found_at: now,
        };
        manifest.damaged.push(d.clone());
        found.push(d);
        write_manifest(dir, manifest)?;
    }
    if pending || back.fragment.is_some() {
        appender.terminate_fragment()?;
        appender.sync()?;
    }
    Ok((appender, back))
}

pub(super) fn typed<T: DeserializeOwned>(
    path: &Path,
    header: &[&str],
    back: &ReadBack,
) -> Result<Vec<T>, StoreError> {
    let header = csv::StringRecord::from(header.to_vec());
    back.records
        .iter()
        .map(|(line, rec)| {
            rec.deserialize(Some(&header))
                .map_err(|e| StoreError::BadRow {
                    path: path.to_path_buf(),
                    line: *line,
                    message: e.to_string(),
                })
        })
        .collect()
}
