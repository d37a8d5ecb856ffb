//! The accuracy bench's judged figures on a 2-minute scanner-like phantom
//! sequence (strong noise, speckle decorrelation over time, with the pose
//! and during motion, gain drift, static clutter): the `paper`
//! configuration drifts by 5 % of the screen or more, the default
//! (`anchored`) keeps the mean absolute error and the drift under 1 %, and
//! its filter adds at most one frame of lag. Measured against the cursor an
//! ideal tracker would give (the phantom's deformation is known exactly).

use smg::tracking::accuracy::{run_scenario, scanner_scenario, Motion, Scenario};
use smg::tracking::offline::TrackError;
use smg::tracking::{TrackerConfig, TrackingParams};

#[test]
fn default_config_does_not_drift_where_paper_does() {
    let s = scanner_scenario(1);
    assert!(s.duration_s() >= 120.0);
    // The two configurations side by side (2 cores: half the wall time).
    let (paper, default) = std::thread::scope(|t| {
        let paper = t.spawn(|| run_scenario(&s, &TrackingParams::for_config(TrackerConfig::Paper)));
        let default = run_scenario(&s, &TrackingParams::default()).unwrap();
        (paper.join().unwrap().unwrap(), default)
    });
    eprintln!("{}: paper {paper:?}", s.name);
    eprintln!("{}: default {default:?}", s.name);
    assert_eq!(TrackingParams::default().config, TrackerConfig::Anchored);
    // The sequence is one where the paper's pipeline drifts...
    assert!(paper.drift >= 0.05, "paper drift {}", paper.drift);
    // ...and the default does not.
    assert!(default.mae < 0.01, "default MAE {}", default.mae);
    assert!(
        default.drift.abs() < 0.01,
        "default drift {}",
        default.drift
    );
    assert!(default.false_saturation_s < paper.false_saturation_s.max(0.5));
    // The One Euro filter's lag, measured: at most one frame.
    assert!(
        default.latency_frames <= 1.0 && default.latency_frames > -0.5,
        "lag {} frames",
        default.latency_frames
    );
    // The paper pipeline has no filter: no lag of its own.
    assert!(
        paper.latency_frames.abs() < 0.5,
        "paper lag {}",
        paper.latency_frames
    );
}

#[test]
fn without_the_filter_the_anchored_tracker_has_no_lag() {
    // The lag measured above is the filter's: switched off, it is gone
    // (and so the measure is not a constant).
    let mut s = scanner_scenario(1);
    s.params.frames = 900;
    let mut p = TrackingParams::default();
    p.robust.filter = None;
    let (f, g) = std::thread::scope(|t| {
        let f = t.spawn(|| run_scenario(&s, &p));
        let g = run_scenario(&s, &TrackingParams::default()).unwrap();
        (f.join().unwrap().unwrap(), g)
    });
    eprintln!("30 s: unfiltered {f:?}, filtered {g:?}");
    assert!(f.latency_frames.abs() < 0.25, "{f:?}");
    assert!(g.latency_frames > f.latency_frames + 0.05, "{g:?} vs {f:?}");
    // What the filter buys: less jitter while the tissue holds still.
    assert!(g.jitter < 0.75 * f.jitter, "{g:?} vs {f:?}");
}

/// A phantom whose tissue moves just enough for the tracked calibration
/// (tracking noise adds to the span) but not for the ideal one: the bench
/// says so (`smg bench accuracy --phantom amp=0.8` printed a panic's
/// backtrace before), and the paper configuration's own calibration
/// refuses first.
#[test]
fn a_phantom_too_still_to_score_is_an_error_not_a_panic() {
    let s = Scenario {
        name: "still".into(),
        params: smg::frames::synthetic::SyntheticParams::parse("amp=0.8,frames=300").unwrap(),
        motion: Motion::Mixed,
    };
    match run_scenario(&s, &TrackingParams::default()) {
        Err(e @ TrackError::IdealCalibration(_)) => {
            let msg = e.to_string();
            assert!(
                msg.contains("raise `amp`") && msg.contains("0.50 px"),
                "{msg}"
            );
        }
        other => panic!("expected the ideal calibration's error, got {other:?}"),
    }
    let paper = run_scenario(&s, &TrackingParams::for_config(TrackerConfig::Paper));
    assert!(
        matches!(paper, Err(TrackError::Calibration { .. })),
        "{paper:?}"
    );
}
