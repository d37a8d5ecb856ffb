//! Does the suitability readout predict the trial error? (issue 20,
//! `tracking::suitability_study`). The fast test checks the relation on
//! three phantom placements (a rich texture with a clear motion, a texture
//! too flat to track, a motion lost in the jitter); the `#[ignore]`d one
//! runs the 75 placements the README's figures come from:
//! `cargo test --release --test suitability_study -- --ignored --nocapture`.

use smg::tracking::params::TrackingParams;
use smg::tracking::suitability::{SuitabilityParams, Verdict};
use smg::tracking::suitability_study::{
    placement, placements, placements_from, rejudge, run, summarize, StudyRow, BAD_MAE,
};

#[test]
fn poor_readouts_come_before_bad_trials_and_a_good_one_before_a_good_trial() {
    let t = TrackingParams::default();
    let p = SuitabilityParams::default();
    let rich = run(&placement(256, 0.0, 12.0, 0.0, 0.0, 20, 1), &t, &p);
    let flat = run(&placement(256, 0.97, 12.0, 0.0, 0.0, 20, 2), &t, &p);
    let tiny = run(&placement(256, 0.0, 0.6, 0.0, 0.0, 20, 3), &t, &p);
    for r in [&rich, &flat, &tiny] {
        eprintln!(
            "{}: {} {} mae={:?}",
            r.name,
            r.readout.verdict_line(),
            r.readout.figures_line(),
            r.mae
        );
    }
    assert_ne!(rich.readout.verdict, Verdict::Poor, "{rich:?}");
    let rich_mae = rich.mae.expect("the rich placement is viable");
    assert!(rich_mae < BAD_MAE, "{rich:?}");
    for bad in [&flat, &tiny] {
        assert_eq!(bad.readout.verdict, Verdict::Poor, "{bad:?}");
        assert!(bad.mae.is_none_or(|m| m > rich_mae), "{bad:?} vs {rich:?}");
    }
}

#[test]
#[ignore = "about 5 minutes: the README's calibration figures"]
fn the_readout_over_many_placements() {
    study(&placements(256));
}

#[test]
#[ignore = "about 5 minutes: the README's held-out figures"]
fn the_readout_over_held_out_placements() {
    study(&placements_from(256, 101));
}

/// Each placement's figures and trial error, then the summary with the
/// calibrated thresholds and with the hand-set ones (the same readouts
/// judged again: the verdict is a function of the figures).
fn study(placements: &[smg::tracking::accuracy::Scenario]) {
    let t = TrackingParams::default();
    let p = SuitabilityParams::default();
    let rows: Vec<_> = placements
        .iter()
        .map(|s| {
            let r = run(s, &t, &p);
            println!(
                "{}\t{}\t{}\tmae={}",
                r.name,
                r.readout.verdict_line(),
                r.readout.figures_line(),
                r.mae.map_or("not_viable".into(), |m| format!("{m:.4}"))
            );
            r
        })
        .collect();
    println!("calibrated {:#?}", summarize(&rows));
    let old: Vec<_> = rows
        .iter()
        .map(|r| StudyRow {
            readout: rejudge(&r.readout, &SuitabilityParams::hand_set()),
            ..r.clone()
        })
        .collect();
    println!("hand-set {:#?}", summarize(&old));
}
