//! The paper-like simulated cohort (`smg::sim::cohort`, README "Simulated
//! cohort"): the fitted model reproduces the seed paper's section V
//! figures within the README's tolerances (model-only, the paper
//! protocol's whole trajectory, every member and placement); a member on
//! the real pipeline (phantom, tracker, runner, store) on a short protocol
//! with the paper's segment speeds keeps the profile's shape and is
//! reproducible from its seed byte for byte; `smg demo --participants N`
//! makes N sessions with their own seeds and cohorts.

#[path = "store_support.rs"]
mod store_support;

use std::path::Path;
use std::process::Command;

use smg::protocol::Protocol;
use smg::session::engine::SessionOutcome;
use smg::session::runner::RunOutcome;
use smg::sim::cohort::{member, model_cohort, participant_seed, PLACEMENTS};
use smg::sim::{read_table, run_demo};
use store_support::TempRoot;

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
    // Fig. 4 / V-A-3: the stair segment just over 2 % for the best (the
    // tracker adds its own on the real pipeline; tolerance 1.2-3 %), the
    // rapid segment about 10 % even for the best (7-13 %).
    let stair = seg(best, "stair");
    assert!((1.2..=3.0).contains(&stair), "best stair {stair:.2} %");
    let rapid = seg(best, "rapid");
    assert!((7.0..=13.0).contains(&rapid), "best rapid {rapid:.2} %");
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
    // The rapid segment is the hardest by far, a few times the stair's,
    // and the trial is under the paper's 5.5 %.
    for s in ["mae_stair", "mae_slow_sine", "mae_fast_sine"] {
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
}
