//! Does the suitability readout predict the trial error? (issue 20). Over
//! phantom placements from poor to rich ([`placements`]: texture `flat`,
//! motion range `amp` tiny to large, out-of-plane loss `oop`, static
//! clutter), each placement's readout is computed as at the attach step,
//! from its calibration holds (neutral, up, down: the participant making
//! the motion a few times, the first [`FREE_MOTION_START_S`] of the
//! sequence), and its trial error as `smg bench accuracy` scores it (the
//! default `anchored` tracker calibrated on those holds, then the scripted
//! free motion, against the cursor an ideal tracker gives). A placement on
//! which no points can be selected, or no calibration made, is not viable.
//! [`summarize`] gives the rank correlation and the hit rates the README
//! reports; `tests/suitability_study.rs` runs it.
//!
//! The trial here is the phantom's scripted motion with its known pose, not
//! the simulated participant's demo (its error would add the person's own,
//! which the readout cannot see). The phantom has no fascia sliding, so the
//! sliding figure is not calibrated here (it reads 0 on every placement).

use super::accuracy::{run_scenario, Motion, Scenario};
use super::params::TrackingParams;
pub use super::suitability::rejudge;
use super::suitability::{no_features, Probe, Readout, SuitabilityParams, Verdict};
use crate::frames::phantom::Conditions;
use crate::frames::synthetic::{SyntheticParams, SyntheticSource, FREE_MOTION_START_S};
use crate::frames::{FrameSource, SourceEvent, SyntheticFrames};

/// One placement's readout and the trial error that followed.
#[derive(Debug, Clone)]
pub struct StudyRow {
    pub name: String,
    pub readout: Readout,
    /// Mean absolute error of the trial (fraction of the screen); `None`:
    /// not viable (no points, no calibration, or no cursor).
    pub mae: Option<f64>,
}

/// A placement: the phantom at `size`x`size` with texture flattened by
/// `flat`, tissue motion `amp` px at a full pose, out-of-plane loss `oop`,
/// clutter `clutter` grey levels; `secs` long (the first
/// [`FREE_MOTION_START_S`] the calibration holds), seed `seed`.
pub fn placement(
    size: usize,
    flat: f64,
    amp: f64,
    oop: f64,
    clutter: f64,
    secs: u64,
    seed: u64,
) -> Scenario {
    let params = SyntheticParams {
        seed,
        frames: secs * 30,
        width: size,
        height: size,
        amp,
        conditions: Conditions {
            flat,
            oop,
            clutter,
            ..Conditions::default()
        },
        ..SyntheticParams::default()
    };
    Scenario {
        name: format!("flat={flat} amp={amp} oop={oop} clutter={clutter} seed={seed}"),
        params,
        motion: Motion::Mixed,
    }
}

/// The study's placements at `size` (256: the demo's and the tests'
/// working size): every combination of five textures, five motion ranges
/// and three conditions (none, out-of-plane loss 0.8, clutter 12), 30 s
/// each, seeds 1, 2, … in order.
pub fn placements(size: usize) -> Vec<Scenario> {
    placements_from(size, 1)
}

/// As [`placements`], seeds from `first_seed` on (another draw of the
/// phantom's texture and motion script: a held-out set).
pub fn placements_from(size: usize, first_seed: u64) -> Vec<Scenario> {
    let mut out = Vec::new();
    let mut seed = first_seed - 1;
    for flat in [0.0, 0.6, 0.85, 0.93, 0.97] {
        for amp in [0.6, 1.5, 3.0, 8.0, 16.0] {
            for (oop, clutter) in [(0.0, 0.0), (0.8, 0.0), (0.0, 12.0)] {
                seed += 1;
                out.push(placement(size, flat, amp, oop, clutter, 30, seed));
            }
        }
    }
    out
}

/// The readout over `s`'s calibration holds, as the attach step reads it.
pub fn readout_of(s: &Scenario, tracking: &TrackingParams, p: &SuitabilityParams) -> Readout {
    let mut src = SyntheticFrames(SyntheticSource::with_script(s.params.clone(), s.script()));
    let n = (FREE_MOTION_START_S * s.params.fps) as usize;
    // Points selected on the first frame (none: no features), then
    // tracked to the end of the holds (or the first frame that fails).
    let SourceEvent::Frame(first) = src.next_event() else {
        return no_features(0);
    };
    let Ok(mut probe) = Probe::start(&first.image, tracking, s.params.dof, usize::MAX) else {
        return no_features(n.saturating_sub(1));
    };
    for _ in 1..n {
        let SourceEvent::Frame(f) = src.next_event() else {
            break;
        };
        if probe.frame(&f.image).is_err() {
            break;
        }
    }
    probe.readout(p)
}

/// `s`'s readout and trial error.
pub fn run(s: &Scenario, tracking: &TrackingParams, p: &SuitabilityParams) -> StudyRow {
    let readout = readout_of(s, tracking, p);
    // The benchmark's ideal tracker cannot calibrate a motion under its
    // minimum span either (`TrackError::IdealCalibration`): then no trial
    // can be run at all.
    let mae = match run_scenario(s, tracking) {
        Ok(f) => Some(f.mae).filter(|m| m.is_finite()),
        Err(_) => None,
    };
    StudyRow {
        name: s.name.clone(),
        readout,
        mae,
    }
}

/// How well the readouts predicted the trial errors.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    pub placements: usize,
    /// Spearman's rank correlation of the verdict (good 0, marginal 1,
    /// poor 2) with the trial error (not viable ranked worst).
    pub rho_verdict: f64,
    /// Of the amplitude-over-jitter figure with the trial error (negative:
    /// the larger the SNR, the smaller the error).
    pub rho_snr: f64,
    /// "poor" readouts, and of them those followed by a not-viable or a
    /// > 10 % trial.
    pub poor: usize,
    pub poor_then_bad: usize,
    /// "good" readouts, and of them those followed by a < 4 % trial.
    pub good: usize,
    pub good_then_good: usize,
    /// Not-viable or > 10 % trials, and of them those the readout called
    /// "poor" (how many bad placements it catches).
    pub bad: usize,
    pub bad_called_poor: usize,
}

/// Average ranks (1-based) of `v`, ties sharing their mean rank.
fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let mean = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            r[k] = mean;
        }
        i = j + 1;
    }
    r
}

/// Spearman's rank correlation (Pearson's on average ranks); NaN when
/// either side is constant.
pub fn spearman(a: &[f64], b: &[f64]) -> f64 {
    let (ra, rb) = (ranks(a), ranks(b));
    let n = ra.len() as f64;
    let (ma, mb) = (ra.iter().sum::<f64>() / n, rb.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in ra.iter().zip(&rb) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma).powi(2);
        sbb += (y - mb).powi(2);
    }
    sab / (saa * sbb).sqrt()
}

/// Trial error above which (or not viable) a placement was bad, and below
/// which good (the 10 % and 4 %).
pub const BAD_MAE: f64 = 0.10;
pub const GOOD_MAE: f64 = 0.04;

pub fn summarize(rows: &[StudyRow]) -> Summary {
    // Not viable ranks worst: above every measured error.
    let err: Vec<f64> = rows.iter().map(|r| r.mae.unwrap_or(f64::MAX)).collect();
    let level = |v: Verdict| match v {
        Verdict::Good => 0.0,
        Verdict::Marginal => 1.0,
        Verdict::Poor => 2.0,
    };
    let verdicts: Vec<f64> = rows.iter().map(|r| level(r.readout.verdict)).collect();
    let snr: Vec<f64> = rows.iter().map(|r| r.readout.snr).collect();
    let bad = |r: &StudyRow| r.mae.is_none_or(|m| m > BAD_MAE);
    let count = |f: &dyn Fn(&StudyRow) -> bool| rows.iter().filter(|r| f(r)).count();
    Summary {
        placements: rows.len(),
        rho_verdict: spearman(&verdicts, &err),
        rho_snr: spearman(&snr, &err),
        poor: count(&|r| r.readout.verdict == Verdict::Poor),
        poor_then_bad: count(&|r| r.readout.verdict == Verdict::Poor && bad(r)),
        good: count(&|r| r.readout.verdict == Verdict::Good),
        good_then_good: count(&|r| {
            r.readout.verdict == Verdict::Good && r.mae.is_some_and(|m| m < GOOD_MAE)
        }),
        bad: count(&bad),
        bad_called_poor: count(&|r| bad(r) && r.readout.verdict == Verdict::Poor),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spearman_of_monotone_and_reversed_and_tied() {
        let a = [1.0, 2.0, 3.0, 4.0];
        assert!((spearman(&a, &[10.0, 20.0, 30.0, 40.0]) - 1.0).abs() < 1e-12);
        assert!((spearman(&a, &[4.0, 3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
        assert_eq!(ranks(&[2.0, 1.0, 2.0]), vec![2.5, 1.0, 2.5]);
        assert!(spearman(&a, &[1.0; 4]).is_nan());
    }
}
