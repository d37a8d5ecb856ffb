//! The paper-like simulated cohort (`smg::sim::cohort`, README "Simulated
//! cohort"): the fitted model reproduces the seed paper's section V
//! figures within the README's tolerances (model-only, the paper
//! protocol's whole trajectory, every member and placement); a member on
//! the real pipeline (phantom, tracker, runner, store) on a short protocol
//! with the paper's segment speeds keeps the profile's shape and is
//! reproducible from its seed byte for byte; `smg demo --participants N`
//! makes N sessions with their own seeds and cohorts.

mod support;

use std::path::Path;
use std::process::Command;

use smg::protocol::Protocol;
use smg::session::engine::SessionOutcome;
use smg::session::runner::RunOutcome;
use smg::sim::cohort::{
    cohort_figures, linear_fit, member, model_cohort, participant_seed, read_sessions,
    SessionTrials, PLACEMENTS,
};
use smg::sim::{read_table, run_demo};
use support::store::TempRoot;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
const SHORT: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/protocols/cohort_short.toml"
);

fn pct(x: f64) -> f64 {
    100.0 * x
}

#[test]
fn the_fitted_cohort_reproduces_the_papers_section_v_figures() {
    let protocol = Protocol::from_file(format!("{ROOT}/protocols/paper.toml")).unwrap();
    let traj = protocol.trajectory_1d(protocol.seed());
    let cohort = model_cohort(&traj, 1);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let overall: Vec<f64> = cohort.iter().map(|m| mean(&m.placements)).collect();
    let best = cohort
        .iter()
        .zip(&overall)
        .min_by(|a, b| a.1.total_cmp(b.1))
        .unwrap()
        .0;
    let seg = |m: &smg::sim::cohort::ModelMember, id: &str| {
        pct(m.segments.iter().find(|(s, _)| s == id).unwrap().1)
    };
    // Fig. 4 / V-A-3: the stair segment just over 2 % for the best
    // (1.8-2.8 %), the rapid segment about 10 % even for the best (8.5-13
    // %: the real pipeline's come out lower, README "Simulated cohort").
    let stair = seg(best, "stair");
    assert!((1.8..=2.8).contains(&stair), "best stair {stair:.2} %");
    let rapid = seg(best, "rapid");
    assert!((8.5..=13.0).contains(&rapid), "best rapid {rapid:.2} %");
    // The trial is the four equal segments' mean, so the best participant's
    // average trial is well over 4 % (README: over (3 x 2 + 10) / 4); his
    // best placement is under 4 % only because it is better on every
    // segment, the rapid one included.
    let trial = best.segments.iter().map(|(_, e)| pct(*e)).sum::<f64>() / 4.0;
    let low = best
        .placements
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min);
    assert!(trial > 4.0 && pct(low) < 4.0, "{trial:.2} {:.2}", pct(low));
    for m in &cohort {
        // Every participant's error grew with each segment.
        let e: Vec<f64> = m.segments.iter().map(|(_, e)| *e).collect();
        assert!(
            e.windows(2).all(|w| w[0] < w[1]),
            "P{} segments {e:?}",
            m.number
        );
        // Abstract, fig. 3: every participant under 5.5 % at some placement.
        let low = m.placements.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(
            pct(low) < 5.5,
            "P{} best placement {:.2} %",
            m.number,
            pct(low)
        );
    }
    // V-A-2: each participant has a best placement, the one their tissue
    // serves best (lowest noise factor), not one their motion range makes.
    for m in &cohort {
        let argmin = |v: &[f64]| (0..v.len()).min_by(|a, b| v[*a].total_cmp(&v[*b])).unwrap();
        let noise = member(m.number, 1).profile.placement_noise;
        let factors: Vec<f64> = PLACEMENTS.iter().map(|p| noise[*p]).collect();
        assert_eq!(
            PLACEMENTS[argmin(&m.placements)],
            PLACEMENTS[argmin(&factors)],
            "P{} {:?}",
            m.number,
            m.placements
        );
    }
    // V-A-2: every placement somebody's lowest, and under 4 % for someone.
    for (i, pl) in PLACEMENTS.iter().enumerate() {
        assert!(
            cohort.iter().any(|m| pct(m.placements[i]) < 4.0),
            "{pl}: nobody under 4 %"
        );
        assert!(
            cohort.iter().any(|m| {
                let low = m.placements.iter().cloned().fold(f64::INFINITY, f64::min);
                m.placements[i] == low
            }),
            "{pl} is nobody's best placement"
        );
    }
    // SCI survivors slightly, not much, worse than the uninjured.
    let by = |c: &str| {
        mean(
            &cohort
                .iter()
                .zip(&overall)
                .filter(|(m, _)| m.cohort == c)
                .map(|(_, e)| *e)
                .collect::<Vec<_>>(),
        )
    };
    let (sci, uninjured) = (by("sci"), by("uninjured"));
    assert!(
        sci > uninjured && sci < 1.5 * uninjured,
        "SCI {sci:.4}, uninjured {uninjured:.4}"
    );
    // Fig. 5: error falls with the up–down distance, but weakly (the
    // paper: R² 0.047, p 0.002; the model's 0.048 at seed 1), and some
    // trials on 5 px or less score below the median. The tracker adds
    // next to nothing to it at the demo's 512 px (README, "Simulated
    // cohort"), so the model's own relation is the whole of it: between
    // 0.01 and 0.1.
    let (x, y): (Vec<f64>, Vec<f64>) = cohort.iter().flat_map(|m| m.trials.clone()).unzip();
    let (slope, _, r2, p) = linear_fit(&x, &y);
    assert!(
        slope < 0.0 && (0.01..0.1).contains(&r2) && p < 0.05,
        "{slope} {r2} {p}"
    );
    let mut sorted = y.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    assert!(
        x.iter().zip(&y).any(|(px, e)| *px <= 5.0 && *e < median),
        "nobody does well on 5 px or less"
    );
    // P7 (adhesive capsulitis): the shoulder placements her worst.
    let p7 = &cohort[6].placements;
    let mut order: Vec<usize> = (0..6).collect();
    order.sort_by(|a, b| p7[*b].total_cmp(&p7[*a]));
    let worst: Vec<&str> = order[..2].iter().map(|i| PLACEMENTS[*i]).collect();
    assert!(
        worst.contains(&"TRA") && worst.contains(&"DEL"),
        "P7 worst {worst:?}"
    );
}

#[test]
fn a_placements_noise_factor_slows_control_there_only_with_placement_lag() {
    use smg::sim::cohort::model_trial;
    use smg::sim::participant::Profile;
    let protocol = Protocol::from_file(SHORT).unwrap();
    let traj = protocol.trajectory_1d(protocol.seed());
    // Noise-free, so what differs between placements is the dynamics.
    let mut p = member(4, 1).profile;
    p.noise = 0.0;
    p.tremor = 0.0;
    p.placement_noise = [("SCM".to_string(), 0.5)].into_iter().collect();
    p.placement_range.clear();
    p.placement_lag = 0.0;
    let rapid = |p: &Profile, pl: &str| model_trial(p, pl, &traj, 0.0).segments[3].1;
    assert_eq!(rapid(&p, "SCM"), rapid(&p, "BIC"));
    p.placement_lag = 0.6;
    let (good, other) = (rapid(&p, "SCM"), rapid(&p, "BIC"));
    assert!(good < 0.9 * other, "SCM {good} BIC {other}");
    // The fixed test profiles have none, and a profile without it is
    // recorded as before (no new key in the demo's configuration note).
    let skilled = serde_json::to_value(Profile::skilled(1)).unwrap();
    assert!(skilled.get("placement_lag").is_none(), "{skilled}");
    let back: Profile = serde_json::from_value(skilled).unwrap();
    assert_eq!(back, Profile::skilled(1));
}

fn frames_files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with("_frames.csv"))
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn a_cohort_member_on_the_real_pipeline_keeps_the_profile_and_its_seed() {
    let root_a = TempRoot::new("cohort-a");
    let root_b = TempRoot::new("cohort-b");
    // The best participant (P4), as the paper's "best" figures are hers.
    let m = member(4, participant_seed(5, 3));
    let run = |root: &Path| {
        let cfg = m.config(SHORT, root, "P04");
        let r = run_demo(&cfg).unwrap();
        assert_eq!(r.outcome, RunOutcome::Finished(SessionOutcome::Completed));
        r
    };
    let a = run(root_a.path());
    let t = &a.trials[0];
    assert_eq!(t["status"], "complete", "{t:?}");
    let e = |k: &str| pct(t[k].parse::<f64>().unwrap());
    eprintln!(
        "P04 real pipeline: mae {:.2} %, stair {:.2}, slow {:.2}, fast {:.2}, rapid {:.2}",
        e("mae"),
        e("mae_stair"),
        e("mae_slow_sine"),
        e("mae_fast_sine"),
        e("mae_rapid")
    );
    // Fig. 4: every segment's error higher than the last on the real
    // pipeline too (the stair starts at the neutral pose, as the paper
    // protocol's does: the countdown shows no target).
    let order = ["mae_stair", "mae_slow_sine", "mae_fast_sine", "mae_rapid"];
    assert!(
        order.windows(2).all(|w| e(w[0]) < e(w[1])),
        "segments not in increasing error: {t:?}"
    );
    // The rapid segment is the hardest, a few times the stair's and the
    // slow sine's (since issue 25's refit the fast sine is about two
    // thirds of it: above, only under it), and the trial is under the
    // paper's 5.5 %.
    for s in ["mae_stair", "mae_slow_sine"] {
        assert!(e("mae_rapid") > 1.8 * e(s), "rapid vs {s}: {t:?}");
    }
    assert!((4.0..=14.0).contains(&e("mae_rapid")), "{t:?}");
    assert!((1.0..=4.0).contains(&e("mae_stair")), "{t:?}");
    assert!(e("mae") < 5.5, "{t:?}");
    // The session says who it was.
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.dir.join("session.json")).unwrap()).unwrap();
    assert_eq!(manifest["cohort"], "uninjured");
    assert_eq!(manifest["seeds"]["sim_participant"], m.profile.seed);
    // Same seed, same per-frame files byte for byte.
    let b = run(root_b.path());
    let (fa, fb) = (frames_files(&a.dir), frames_files(&b.dir));
    assert!(!fa.is_empty());
    assert!(fa == fb, "the same seed gave different per-frame files");
}

#[test]
fn participants_n_makes_n_sessions_with_their_own_seeds() {
    let root = TempRoot::new("cohort-cli");
    let o = Command::new(env!("CARGO_BIN_EXE_smg"))
        .args(["demo", "--headless", "--participants", "2", "--seed", "3"])
        .args(["--protocol", SHORT, "--sessions"])
        .arg(root.path())
        .current_dir(ROOT)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(out.contains("2 simulated participants"), "{out}");
    let mut seeds = Vec::new();
    for (i, (label, cohort)) in [("P01", "sci"), ("P02", "sci")].iter().enumerate() {
        let dir = root.path().join(format!("sub-{label}")).join("ses-01");
        let m: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("session.json")).unwrap()).unwrap();
        assert_eq!(m["cohort"], *cohort, "{label}");
        assert_eq!(m["status"], "completed", "{label}");
        let seed = m["seeds"]["sim_participant"].as_u64().unwrap();
        assert_eq!(seed, participant_seed(3, i), "{label}");
        seeds.push(seed);
        assert!(
            out.contains(&format!("profile paper-P{} ({cohort})", i + 1)),
            "{out}"
        );
    }
    assert_ne!(seeds[0], seeds[1]);
    // P2 cannot use the prescribed BIC motion (paper fig. 3): not viable.
    let trials = read_table(&root.path().join("sub-P02/ses-01/trials.csv")).unwrap();
    assert_eq!(trials.len(), 1);
    assert_eq!(trials[0]["status"], "not_viable", "{trials:?}");
    let trials = read_table(&root.path().join("sub-P01/ses-01/trials.csv")).unwrap();
    assert_eq!(trials[0]["status"], "complete", "{trials:?}");
    // The cohort's figures read back from the folders: P01's one complete
    // trial at BIC, P02 none (not viable).
    let sessions = read_sessions(&[root.path().to_path_buf()]).unwrap();
    let f = cohort_figures(&sessions);
    assert_eq!(f.participants.len(), 2);
    let (p1, p2) = (&f.participants[0], &f.participants[1]);
    assert_eq!(
        (p1.participant.as_str(), p1.cohort.as_str()),
        ("P01", "sci")
    );
    // The demo renders at the scanner's 512x512 by default (issue 26).
    assert_eq!(sessions[0].width_px, 512.0);
    assert_eq!(p1.trials_1d, 1);
    let mae: f64 = trials[0]["mae"].parse().unwrap();
    assert_eq!(p1.placements[0], Some(mae));
    assert!(p1.placements[1..].iter().all(|p| p.is_none()));
    let ids: Vec<&str> = p1.segments.iter().map(|(s, _)| s.as_str()).collect();
    assert_eq!(ids, ["stair", "slow_sine", "fast_sine", "rapid"]);
    assert_eq!(p2.trials_1d, 0);
    assert_eq!(f.motion.n, 1);
}

#[test]
fn the_demos_summary_names_the_default_profile() {
    // `scripts/run` is `smg demo --headless`: without --skill the paper-like
    // cohort's median participant runs, and the summary says so.
    let root = TempRoot::new("cohort-default");
    let o = Command::new(env!("CARGO_BIN_EXE_smg"))
        .args(["demo", "--headless", "--protocol", SHORT, "--sessions"])
        .arg(root.path())
        .current_dir(ROOT)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        out.contains("simulated participant profile paper-P9 (sci)"),
        "{out}"
    );
    let o = Command::new(env!("CARGO_BIN_EXE_smg"))
        .args([
            "demo",
            "--headless",
            "--skill",
            "skilled",
            "--protocol",
            SHORT,
        ])
        .arg("--sessions")
        .arg(root.path())
        .current_dir(ROOT)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}");
    assert!(
        out.contains("simulated participant profile skilled ("),
        "{out}"
    );
}

fn row(pairs: &[(&str, String)]) -> std::collections::BTreeMap<String, String> {
    pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.clone()))
        .collect()
}

#[test]
fn cohort_figures_average_complete_trials_and_fit_the_motion_relation() {
    // The least-squares line through exact points, and a weak one.
    let (slope, icept, r2, p) = linear_fit(&[1.0, 2.0, 3.0, 4.0], &[3.0, 5.0, 7.0, 9.0]);
    assert!((slope - 2.0).abs() < 1e-12 && (icept - 1.0).abs() < 1e-12);
    assert!((r2 - 1.0).abs() < 1e-12 && p < 1e-6, "{r2} {p}");
    let x: Vec<f64> = (0..200).map(|i| i as f64).collect();
    let y: Vec<f64> = x.iter().map(|v| (v * 7.3).sin() - 0.001 * v).collect();
    let (slope, _, r2, p) = linear_fit(&x, &y);
    assert!(slope < 0.0 && r2 < 0.1, "{slope} {r2}");
    assert!(p > 0.0 && p < 1.0);
    // Two 1-D trials at BIC (one interrupted: left out), one at SCM, a
    // workspace and two letter Us; the 256 px phantom's distances double.
    let one = |pl: &str, status: &str, mae: f64, px: f64| {
        row(&[
            ("placement", pl.into()),
            ("task", String::new()),
            ("status", status.into()),
            ("mae", mae.to_string()),
            ("mae_stair", (mae / 2.0).to_string()),
            ("mae_rapid", (mae * 2.0).to_string()),
            ("updown_distance_px", px.to_string()),
        ])
    };
    let two = |task: &str, mae: f64, cov: f64| {
        row(&[
            ("placement", "BIC".into()),
            ("task", task.into()),
            ("status", "complete".into()),
            ("mae", mae.to_string()),
            ("coverage", cov.to_string()),
        ])
    };
    let s = SessionTrials {
        participant: "P01".into(),
        cohort: "sci".into(),
        width_px: 256.0,
        trials: vec![
            one("BIC", "complete", 0.02, 2.0),
            one("BIC", "interrupted", 0.5, 9.0),
            one("SCM", "complete", 0.04, 10.0),
            two("workspace", 0.1, 0.3),
            two("letterU", 0.08, 0.1),
            two("letterU", 0.06, 0.1),
        ],
    };
    let f = cohort_figures(&[s]);
    let p = &f.participants[0];
    assert_eq!(p.trials_1d, 2);
    assert_eq!(p.placements[0], Some(0.02));
    assert_eq!(p.placements[1], Some(0.04));
    assert!((p.overall - 0.03).abs() < 1e-12);
    let ids: Vec<&str> = p.segments.iter().map(|(s, _)| s.as_str()).collect();
    assert_eq!(
        ids,
        ["stair", "rapid"],
        "the trial's order, not the alphabet's"
    );
    assert!((p.segments[1].1 - 0.06).abs() < 1e-12);
    assert_eq!(p.workspace_coverage, Some(0.3));
    assert_eq!(p.letter_u_mae, Some(0.06));
    let m = &f.motion;
    assert_eq!((m.n, m.px_min, m.px_max), (2, 4.0, 20.0));
    assert_eq!((m.small_n, m.small_below_median), (1, 1));
}
