//! `smg demo` end to end on the quick protocol, in process: the session
//! folder a simulated participant and investigator leave behind passes the
//! codebook's checks file by file and column by column, a skilled
//! participant scores well under the paper's 5.5 % mean absolute error, an
//! unskilled or tiny-motion one worse, and the recalibration and not-viable
//! paths leave their rows.

mod support;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use smg::protocol::Protocol;
use smg::session::engine::SessionOutcome;
use smg::session::records::{
    trials_header, CALIBRATIONS_HEADER, EVENTS_HEADER, FRAMES_HEADER, SURVEYS_HEADER,
};
use smg::session::runner::{RunOutcome, SIMULATED_MARK};
use smg::session::store::{
    Manifest, CALIBRATIONS_FILE, EVENTS_FILE, MANIFEST_FILE, SURVEYS_FILE, TRIALS_FILE,
};
use smg::sim::participant::{Profile, Weakness};
use smg::sim::{read_table, run_demo, DemoConfig, DemoReport};
use support::store::{csv_rows, TempRoot};

const CODEBOOK: &str = include_str!("../docs/codebook.md");
const QUICK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/protocols/quick.toml");

/// Column names documented under the codebook heading that mentions `file`.
fn documented(file: &str) -> BTreeSet<String> {
    let start = CODEBOOK
        .lines()
        .position(|l| l.starts_with("## ") && l.contains(file))
        .unwrap_or_else(|| panic!("no codebook section for {file}"));
    CODEBOOK
        .lines()
        .skip(start + 1)
        .take_while(|l| !l.starts_with("## "))
        .filter_map(|l| l.strip_prefix("| `"))
        .flat_map(|l| {
            l.split(" |")
                .next()
                .unwrap()
                .split(", ")
                .map(|c| c.trim_matches('`').to_string())
                .collect::<Vec<_>>()
        })
        .collect()
}

fn config(root: &Path, profile: Profile) -> DemoConfig {
    let mut c = DemoConfig::new(QUICK, root, 3);
    c.profile = profile;
    c
}

fn demo(cfg: &DemoConfig) -> DemoReport {
    let r = run_demo(cfg).unwrap();
    assert_eq!(r.outcome, RunOutcome::Finished(SessionOutcome::Completed));
    r
}

fn f(row: &BTreeMap<String, String>, col: &str) -> f64 {
    row[col]
        .parse()
        .unwrap_or_else(|_| panic!("{col} = {:?} in {row:?}", row[col]))
}

/// Mean of the 1-D trials' mae.
fn mae_1d(r: &DemoReport) -> f64 {
    let v: Vec<f64> = r
        .trials
        .iter()
        .filter(|t| t["task"].is_empty() && t["status"] == "complete")
        .map(|t| f(t, "mae"))
        .collect();
    assert!(!v.is_empty(), "no complete 1-D trial");
    v.iter().sum::<f64>() / v.len() as f64
}

/// The codebook's checks of one session folder.
fn check_folder(dir: &Path, protocol: &Protocol) {
    let manifest: Manifest =
        serde_json::from_slice(&std::fs::read(dir.join(MANIFEST_FILE)).unwrap()).unwrap();
    assert_eq!(manifest.format, "smg-session/1");
    assert_eq!(manifest.investigator, "simulated");
    assert_eq!(manifest.participant.to_string(), "SIM01");
    assert!(manifest.seeds.contains_key("sim_participant"));
    assert!(manifest.ended_at.is_some());
    assert!(manifest.source.uri.starts_with("synthetic:"));
    let segments = manifest.trial_segments.clone();
    let trials_cols: Vec<String> = trials_header(&segments)
        .into_iter()
        .map(|c| c.to_string())
        .collect();
    let files: [(&str, Vec<String>, &str); 4] = [
        (EVENTS_FILE, strs(EVENTS_HEADER), "events.csv"),
        (SURVEYS_FILE, strs(SURVEYS_HEADER), "surveys.csv"),
        (
            CALIBRATIONS_FILE,
            strs(CALIBRATIONS_HEADER),
            "calibrations.csv",
        ),
        (TRIALS_FILE, trials_cols.clone(), "trials.csv"),
    ];
    for (name, header, section) in &files {
        let rows = csv_rows(&dir.join(name));
        assert_eq!(&rows[0], header, "{name} header");
        let doc = documented(section);
        for col in header {
            let generic = segments.iter().fold(col.clone(), |c, s| {
                c.replace(&format!("_{s}"), "_<segment>")
            });
            assert!(
                doc.contains(&generic),
                "{name}: {col} is not in the codebook"
            );
        }
        for (i, r) in rows.iter().enumerate() {
            assert_eq!(r.len(), header.len(), "{name} line {} is complete", i + 1);
        }
    }
    // Surveys: every answer is marked simulated.
    let surveys = read_table(&dir.join(SURVEYS_FILE)).unwrap();
    assert!(!surveys.is_empty());
    assert!(surveys.iter().all(|s| s["simulated"] == "true"));
    assert!(surveys
        .iter()
        .any(|s| s["instrument"] == "placement_ranking"));
    // Events: every step, and every decision marked simulated.
    let events = read_table(&dir.join(EVENTS_FILE)).unwrap();
    let steps: Vec<&str> = events
        .iter()
        .filter(|e| e["kind"] == "step")
        .map(|e| e["detail"].as_str())
        .collect();
    for s in protocol.plan() {
        let skipped = events.iter().any(|e| {
            e["kind"] == "decision" && e["step"] == s.id && e["detail"].starts_with("skipped")
        });
        assert!(
            steps.contains(&s.id.as_str()) || skipped,
            "step {} has its event, or was skipped with a reason",
            s.id
        );
    }
    let decisions: Vec<_> = events.iter().filter(|e| e["kind"] == "decision").collect();
    assert!(!decisions.is_empty());
    assert!(decisions
        .iter()
        .all(|e| e["detail"].ends_with(SIMULATED_MARK)));
    // Trials: complete rows carry every metric; per-frame files match.
    let trials = read_table(&dir.join(TRIALS_FILE)).unwrap();
    let fps = 30.0;
    let length = protocol.one_dof().trial_length_s;
    let frames_doc = documented("Per-frame files");
    for t in trials.iter().filter(|t| t["status"] == "complete") {
        for col in [
            "mae",
            "rmse",
            "started_at",
            "ended_at",
            "start_t_s",
            "end_t_s",
        ] {
            assert!(!t[col].is_empty(), "{col} of {t:?}");
        }
        assert!(f(t, "mae") <= f(t, "rmse") + 1e-12);
        let rows = csv_rows(&dir.join(&t["frames_file"]));
        assert_eq!(rows[0], strs(FRAMES_HEADER));
        for col in &rows[0] {
            assert!(frames_doc.contains(col), "frames column {col} documented");
        }
        let n = rows.len() - 1;
        assert_eq!(
            n as f64,
            f(t, "frames"),
            "{}: rows = frames",
            t["frames_file"]
        );
        for (i, r) in rows[1..].iter().enumerate() {
            assert_eq!(r[0], i.to_string(), "frame index");
            assert_eq!(r.len(), FRAMES_HEADER.len());
        }
        if t["task"].is_empty() {
            assert!(
                (n as f64 - length * fps).abs() <= 1.0,
                "{n} rows for a {length} s trial at {fps} Hz"
            );
            for s in &segments {
                assert!(!t[&format!("mae_{s}")].is_empty(), "mae_{s}");
                assert!(!t[&format!("rmse_{s}")].is_empty(), "rmse_{s}");
            }
            assert!(f(t, "updown_distance_px") > 1.0);
            // What the motion was: the protocol's prescribed one, or the
            // choice the (simulated) investigator recorded for the
            // participant.
            let placement = protocol.placement(&t["placement"]).unwrap();
            let expected = if t["motion"] == "prescribed" {
                placement.prescribed.clone()
            } else {
                let chosen = events
                    .iter()
                    .rev()
                    .find_map(|e| {
                        e["detail"]
                            .strip_prefix(&format!("self-selected motion at {}: ", t["placement"]))
                    })
                    .expect("a self-selected motion was chosen");
                chosen.trim_end_matches(SIMULATED_MARK).to_string()
            };
            assert!(!expected.is_empty());
            assert_eq!(t["motion_description"], expected, "{t:?}");
            // Every 1-D frame has a target, a cursor and a segment.
            assert!(rows[1..]
                .iter()
                .all(|r| !r[2].is_empty() && !r[3].is_empty() && !r[7].is_empty()));
        } else {
            let c = f(t, "coverage");
            assert!((0.0..=1.0).contains(&c) && c > 0.0);
            assert!(rows[1..]
                .iter()
                .all(|r| !r[4].is_empty() && !r[5].is_empty()));
        }
    }
}

fn strs(h: &[&str]) -> Vec<String> {
    h.iter().map(|s| s.to_string()).collect()
}

#[test]
fn a_skilled_participants_session_passes_the_codebook_checks_and_scores_well() {
    let root = TempRoot::new("demo-skilled");
    let mut p = Profile::skilled(3);
    // The first calibration at EXT is too small: rejected, then redone.
    p.weak
        .insert("EXT.prescribed".into(), Weakness::Recalibrate(1));
    let r = demo(&config(root.path(), p));
    let protocol = Protocol::from_file(QUICK).unwrap();
    check_folder(&r.dir, &protocol);

    let mae = mae_1d(&r);
    eprintln!("skilled: 1-D mae {:.2} %", 100.0 * mae);
    assert!(mae < 0.04, "skilled mae {mae} is not well under 5.5 %");
    // Two 1-D trials and the two 2-D tasks, all complete.
    let statuses: Vec<(&str, &str)> = r
        .trials
        .iter()
        .map(|t| (t["placement"].as_str(), t["status"].as_str()))
        .collect();
    assert_eq!(statuses.len(), 4, "{statuses:?}");
    assert!(statuses.iter().all(|(_, s)| *s == "complete"));
    // EXT: attempt 1 rejected for its up-down distance, attempt 2 accepted.
    let cal = read_table(&r.dir.join(CALIBRATIONS_FILE)).unwrap();
    let ext: BTreeMap<String, (String, String)> = cal
        .iter()
        .filter(|c| c["placement"] == "EXT")
        .map(|c| {
            (
                c["attempt"].clone(),
                (c["accepted"].clone(), c["reason"].clone()),
            )
        })
        .collect();
    assert_eq!(ext.len(), 2, "{ext:?}");
    assert_eq!(ext["1"].0, "false");
    assert!(
        ext["1"].1.contains("up-down distance") || ext["1"].1.contains("degenerate"),
        "{}",
        ext["1"].1
    );
    assert_eq!(ext["2"].0, "true");
    // Issue 20: every calibration attempt carries the placement's
    // suitability readout over its frames, in its rows and as an event;
    // leaving each attach step logs the readout it was left with.
    for c in &cal {
        assert!(
            ["good", "marginal", "poor"].contains(&c["suitability"].as_str()),
            "{c:?}"
        );
        assert!(f(c, "suitability_frames") >= 5.0, "{c:?}");
        assert!(f(c, "suitability_points") >= f(c, "suitability_trackable"));
        assert!(f(c, "suitability_amplitude_px") > 0.0, "{c:?}");
        assert_eq!(
            c["suitability"] == "good",
            c["suitability_reason"].is_empty()
        );
    }
    // The skilled participant's accepted 1-D calibrations read as usable.
    for c in cal
        .iter()
        .filter(|c| c["accepted"] == "true" && c["motion"] == "prescribed")
    {
        assert_ne!(c["suitability"], "poor", "{c:?}");
        assert!(f(c, "suitability_snr") > 10.0, "{c:?}");
    }
    let events = read_table(&r.dir.join(EVENTS_FILE)).unwrap();
    let suit: Vec<&str> = events
        .iter()
        .filter(|e| e["kind"] == "suitability")
        .map(|e| e["detail"].as_str())
        .collect();
    let attempts: BTreeSet<(String, String, String)> = cal
        .iter()
        .map(|c| {
            (
                c["placement"].clone(),
                c["motion"].clone(),
                c["attempt"].clone(),
            )
        })
        .collect();
    let logged = suit
        .iter()
        .filter(|d| d.starts_with("calibration attempt "))
        .count();
    assert_eq!(logged, attempts.len(), "{suit:?}");
    assert!(suit.iter().all(|d| d.contains(" verdict=")), "{suit:?}");
    let attach_steps = protocol
        .plan()
        .iter()
        .filter(|s| matches!(s.kind, smg::protocol::PlanKind::Attach))
        .count();
    assert!(attach_steps > 0);
    assert_eq!(
        suit.iter().filter(|d| d.starts_with("attach: ")).count(),
        attach_steps,
        "{suit:?}"
    );
}

#[test]
fn unskilled_and_tiny_motion_participants_score_worse() {
    let root = TempRoot::new("demo-compare");
    let skilled = demo(&config(root.path(), Profile::skilled(5)));
    let unskilled = demo(&config(root.path(), Profile::unskilled(5)));
    let mut tiny_cfg = config(root.path(), Profile::skilled(5));
    tiny_cfg.amp_px = 0.8;
    let tiny = demo(&tiny_cfg);
    let (s, u, t) = (mae_1d(&skilled), mae_1d(&unskilled), mae_1d(&tiny));
    eprintln!(
        "1-D mae: skilled {:.2} %, unskilled {:.2} %, tiny motion {:.2} %",
        100.0 * s,
        100.0 * u,
        100.0 * t
    );
    assert!(u > 1.5 * s, "unskilled {u} vs skilled {s}");
    assert!(t > s, "tiny motion {t} vs skilled {s}");
    // The tiny motions show in the up-down distance (paper fig. 5).
    let updown = |r: &DemoReport| {
        r.trials
            .iter()
            .find(|t| t["task"].is_empty())
            .map(|t| f(t, "updown_distance_px"))
            .unwrap()
    };
    assert!(updown(&tiny) < updown(&skilled) / 5.0);
}

#[test]
fn a_placement_the_participant_cannot_use_is_recorded_not_viable() {
    let root = TempRoot::new("demo-not-viable");
    let mut p = Profile::skilled(7);
    p.weak.insert("BIC.prescribed".into(), Weakness::NotViable);
    let r = demo(&config(root.path(), p));
    let bic: Vec<_> = r
        .trials
        .iter()
        .filter(|t| t["placement"] == "BIC" && t["task"].is_empty())
        .collect();
    assert_eq!(bic.len(), 1, "{bic:?}");
    assert_eq!(bic[0]["status"], "not_viable");
    assert!(bic[0]["run"].is_empty() && bic[0]["frames_file"].is_empty());
    // quick.toml allows one recalibration: two rejected attempts.
    let cal = read_table(&r.dir.join(CALIBRATIONS_FILE)).unwrap();
    let attempts: BTreeSet<(String, String)> = cal
        .iter()
        .filter(|c| c["placement"] == "BIC" && c["motion"] == "prescribed")
        .map(|c| (c["attempt"].clone(), c["accepted"].clone()))
        .collect();
    assert_eq!(
        attempts,
        BTreeSet::from([("1".into(), "false".into()), ("2".into(), "false".into())])
    );
    // EXT and the 2-D tasks still ran.
    assert!(r
        .trials
        .iter()
        .any(|t| t["placement"] == "EXT" && t["status"] == "complete"));
    check_folder(&r.dir, &Protocol::from_file(QUICK).unwrap());
}

/// The simulated investigator, held at each attach step until the
/// placement's suitability readout is in, noting what the runner shows.
struct AttachWatcher {
    inner: smg::sim::investigator::SimInvestigator,
    /// Per attach step: (step, frames at entry, points selected and
    /// tracked, the readout's frames, frames then).
    seen: Vec<(String, u64, u32, u32, usize, u64)>,
    entered: Option<(String, u64)>,
    /// The protocol's attach steps.
    attach: Vec<String>,
}

impl smg::session::runner::Investigator for AttachWatcher {
    fn decide(
        &mut self,
        view: &smg::session::engine::View,
        status: &smg::session::runner::Status,
    ) -> smg::session::runner::Decision {
        let step = view.prompt.step_id.clone();
        if self.attach.contains(&step) {
            let entry = match &self.entered {
                Some((s, f)) if *s == step => *f,
                _ => {
                    self.entered = Some((step.clone(), status.frames));
                    status.frames
                }
            };
            if !self.seen.iter().any(|s| s.0 == step) {
                match &status.suitability {
                    Some(r) => self.seen.push((
                        step,
                        entry,
                        status.points_selected as u32,
                        status.points_tracked as u32,
                        r.frames,
                        status.frames,
                    )),
                    None => {
                        assert!(status.frames < entry + 600, "no readout at {step}");
                        return smg::session::runner::Decision::Wait;
                    }
                }
            }
        }
        self.inner.decide(view, status)
    }
    fn refused(&mut self, r: &smg::session::engine::Refused) {
        self.inner.refused(r);
    }
}

/// #15 item 13 and issue 20: each attach step shows its own image's points
/// (selected on entry, not `0 of 0`, not the last placement's) and, once
/// enough frames are in, the readout over them, restarted at each attach;
/// leaving the step logs that readout with its figures.
#[test]
fn each_attach_step_shows_its_own_points_and_their_readout() {
    let root = TempRoot::new("demo-attach");
    let cfg = config(root.path(), Profile::skilled(3));
    let (mut runner, protocol) = smg::sim::new_demo_runner(&cfg).unwrap();
    let attach_steps: Vec<String> = protocol
        .plan()
        .iter()
        .filter(|s| matches!(s.kind, smg::protocol::PlanKind::Attach))
        .map(|s| s.id.clone())
        .collect();
    let mut inv = AttachWatcher {
        inner: smg::sim::investigator::SimInvestigator::new(&protocol, cfg.investigator.clone()),
        seen: Vec::new(),
        entered: None,
        attach: attach_steps.clone(),
    };
    let dir = runner.store().dir().to_path_buf();
    assert_eq!(
        runner.run(&mut inv).unwrap(),
        RunOutcome::Finished(SessionOutcome::Completed)
    );
    drop(runner);
    assert!(attach_steps.len() >= 2, "{attach_steps:?}");
    let seen: Vec<&String> = inv.seen.iter().map(|s| &s.0).collect();
    assert_eq!(seen, attach_steps.iter().collect::<Vec<_>>());
    for (step, entry, selected, tracked, readout_frames, now) in &inv.seen {
        assert!(
            *selected > 0 && *tracked > 0,
            "{step}: {tracked} of {selected}"
        );
        // The readout is over this step's frames only.
        assert!(
            (*readout_frames as u64) <= now - entry,
            "{step}: readout over {readout_frames} frames, {} since entry",
            now - entry
        );
    }
    let events = read_table(&dir.join(EVENTS_FILE)).unwrap();
    let attach: Vec<&str> = events
        .iter()
        .filter(|e| e["kind"] == "suitability" && e["detail"].starts_with("attach: "))
        .map(|e| e["detail"].as_str())
        .collect();
    assert_eq!(attach.len(), attach_steps.len(), "{attach:?}");
    for d in &attach {
        eprintln!("{d}");
        assert!(d.contains(" frames=") && d.contains(" trackable="), "{d}");
        assert!(!d.contains("no points tracked"), "{d}");
    }
}

/// Issue 20: placements whose first probe spots see no moving tissue
/// (`Weakness::Misplaced`: BIC's first spot, EXT's first two). Without the
/// readout the investigator finds out by spending calibrations (quick.toml
/// allows two attempts: BIC costs one, EXT both and is recorded not
/// viable); reading the placement's suitability at the attach step while
/// the participant makes the motion, it moves the probe on "poor" and no
/// calibration is wasted. A placement poor at every spot is left after
/// two moves (the cap) and costs its calibrations as before.
#[test]
fn a_poor_placement_is_repositioned_before_a_calibration_is_spent() {
    let root = TempRoot::new("demo-reposition");
    let mut p = Profile::skilled(7);
    p.weak.insert("BIC".into(), Weakness::Misplaced(1));
    p.weak.insert("EXT".into(), Weakness::Misplaced(2));
    let rejected = |r: &DemoReport| -> BTreeMap<String, usize> {
        let cal = read_table(&r.dir.join(CALIBRATIONS_FILE)).unwrap();
        let mut out = BTreeMap::new();
        let attempts: BTreeSet<(String, String, String)> = cal
            .iter()
            .filter(|c| c["accepted"] == "false")
            .map(|c| {
                (
                    c["placement"].clone(),
                    c["motion"].clone(),
                    c["attempt"].clone(),
                )
            })
            .collect();
        for (pl, _, _) in attempts {
            *out.entry(pl).or_insert(0) += 1;
        }
        out
    };
    let repositions = |r: &DemoReport| -> Vec<String> {
        read_table(&r.dir.join(EVENTS_FILE))
            .unwrap()
            .iter()
            .filter(|e| e["kind"] == "suitability" && e["detail"].starts_with("reposition "))
            .map(|e| format!("{} {}", e["step"], e["detail"]))
            .collect()
    };
    let without = demo(&config(root.path(), p.clone()));
    let mut cfg = config(root.path(), p.clone());
    cfg.investigator.use_suitability = true;
    let with = demo(&cfg);
    let (rw, rs) = (rejected(&without), rejected(&with));
    let moved = repositions(&with);
    eprintln!(
        "wasted calibration attempts without the readout {rw:?}, with it {rs:?}; \
         session {:.0} s vs {:.0} s; probe moves: {moved:#?}",
        without.session_s, with.session_s
    );
    assert_eq!(rw.get("BIC"), Some(&1), "{rw:?}");
    assert_eq!(rw.get("EXT"), Some(&2), "{rw:?}");
    assert!(without
        .trials
        .iter()
        .any(|t| t["placement"] == "EXT" && t["status"] == "not_viable"));
    assert!(rs.is_empty(), "{rs:?}");
    assert!(repositions(&without).is_empty());
    // One move at BIC, two at EXT, each on a poor readout.
    assert_eq!(moved.len(), 3, "{moved:#?}");
    assert!(
        moved.iter().all(|m| m.contains("verdict=poor")),
        "{moved:#?}"
    );
    assert!(with
        .trials
        .iter()
        .filter(|t| t["task"].is_empty())
        .all(|t| t["status"] == "complete"));
    // Poor at every spot: two moves, then on; the calibrations go as before.
    let mut q = Profile::skilled(7);
    q.weak.insert("EXT".into(), Weakness::NotViable);
    let mut cfg = config(root.path(), q);
    cfg.investigator.use_suitability = true;
    let capped = demo(&cfg);
    let moved = repositions(&capped);
    assert_eq!(moved.len(), 2, "{moved:#?}");
    assert_eq!(rejected(&capped).get("EXT"), Some(&2));
}
