//! The paper-like simulated cohort: nine people like the seed paper's
//! participants (section IV-A: three cervical SCI survivors, P1, P2 and P9,
//! and six uninjured, P3-P8), each a fitted [`Profile`] with a motion range,
//! the placements and motions that are not viable for them (table I and
//! figure 3's asterisks), how their noise varies with the placement (each
//! has a best placement, figure 3), and their 2-DOF behaviour (figure 7:
//! SCI survivors traverse the whole workspace, P3-P5 move coupled, P6-P8
//! bind along an axis). `smg demo --cohort paper` and `--participants N`
//! run them; [`Member::config`] makes one's demo configuration.
//!
//! Also here: the model-only trial ([`model_trial`]), the participant alone
//! against a 1-D trajectory with the cursor taken straight from the pose (no
//! phantom, no tracker), which is how the parameters were fitted (README,
//! "Simulated cohort"); the real pipeline's figures are measured with
//! `smg demo` and checked in `tests/sim_cohort.rs`.
//!
//! And the cohort's figures as the paper draws them (figures 3-7), from
//! session folders' `trials.csv` ([`read_sessions`], [`cohort_figures`]),
//! which is how the README's real-pipeline column was measured
//! (`examples/cohort_figures.rs`).
//!
//! Not here: running sessions (`sim`), the participant's behaviour itself
//! (`participant`).

use std::collections::BTreeMap;
use std::path::PathBuf;

use super::participant::{Profile, SimParticipant, Weakness};
use super::DemoConfig;
use crate::protocol::Trajectory1d;

/// One member of the paper-like cohort.
#[derive(Debug, Clone, PartialEq)]
pub struct Member {
    /// 1..=9, the paper's participant number.
    pub number: usize,
    /// `sci` or `uninjured` (the protocol's intake choices).
    pub cohort: &'static str,
    pub profile: Profile,
    /// Tissue motion at a full pose, px of a 256 px wide working image
    /// (what it was fitted at); [`Member::config`] scales it to the
    /// configuration's width, so the motion is the same fraction of the
    /// image at any size.
    pub amp_px: f64,
    /// The placement this person elects for the 2-DOF phase.
    pub placement_2d: &'static str,
}

/// The six placements of table I, in the protocol's order.
pub const PLACEMENTS: [&str; 6] = ["BIC", "SCM", "TRA", "DEL", "EXT", "FLE"];

/// A row of the cohort's table: everything a member is made of but the
/// seed. Noise factors and motion ranges are per placement in
/// [`PLACEMENTS`] order.
struct Row {
    cohort: &'static str,
    /// How much slower, less predictive and noisier than [`BEST`] (1: as
    /// the best; the dynamic parameters scale with it, see [`member`]).
    skill: f64,
    placement_noise: [f64; 6],
    placement_range: [f64; 6],
    weak: &'static [(&'static str, Weakness)],
    amp_px: f64,
    coupling_2d: f64,
    reach_2d: Option<f64>,
    placement_2d: &'static str,
}

/// The fitted dynamics of the cohort's best participant (skill 1; README,
/// "Simulated cohort": refitted in issue 25 so that the real pipeline's
/// best lands near the paper's stair "just over 2 %" and rapid "≈10 %",
/// which needs a best placement better on every segment: `placement_lag`);
/// a
/// member of skill `k` has every delay, time constant, overshoot, noise,
/// speed lag and fatigue times `k`, and `k` times the best's shortfall
/// from perfect anticipation; `placement_lag` and `speed_noise` are the
/// same for all.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Best {
    pub reaction_s: f64,
    pub step_reaction_s: f64,
    pub time_constant_s: f64,
    pub anticipation: f64,
    pub overshoot: f64,
    pub noise: f64,
    pub tremor: f64,
    pub speed_noise: f64,
    pub speed_lag: f64,
    pub fatigue_per_h: f64,
    /// [`Profile::placement_lag`].
    pub placement_lag: f64,
    /// The spread of skill across the cohort: a member's skill factor is
    /// `1 + skill_spread * (skill - 1)` (1: the table's own).
    pub skill_spread: f64,
}

impl Best {
    /// Sets the parameter named `name` (a field's name) to `value`, for the
    /// fit's trials (`examples/fit_cohort`).
    pub fn set(&mut self, name: &str, value: f64) -> anyhow::Result<()> {
        let field = match name {
            "reaction_s" => &mut self.reaction_s,
            "step_reaction_s" => &mut self.step_reaction_s,
            "time_constant_s" => &mut self.time_constant_s,
            "anticipation" => &mut self.anticipation,
            "overshoot" => &mut self.overshoot,
            "noise" => &mut self.noise,
            "tremor" => &mut self.tremor,
            "speed_noise" => &mut self.speed_noise,
            "speed_lag" => &mut self.speed_lag,
            "fatigue_per_h" => &mut self.fatigue_per_h,
            "placement_lag" => &mut self.placement_lag,
            "skill_spread" => &mut self.skill_spread,
            _ => anyhow::bail!("no cohort parameter {name:?}"),
        };
        *field = value;
        Ok(())
    }
}

pub const BEST: Best = Best {
    reaction_s: 0.22,
    step_reaction_s: 0.42,
    time_constant_s: 0.22,
    anticipation: 0.88,
    overshoot: 0.12,
    noise: 0.042,
    tremor: 0.012,
    speed_noise: 1.0,
    speed_lag: 0.05,
    fatigue_per_h: 0.1,
    placement_lag: 0.6,
    skill_spread: 1.0,
};

/// The fitted cohort (README, "Simulated cohort": targets, method, seed).
/// Best placements (noise factor < 1): P1 TRA, P2 SCM, P3 BIC, P4 DEL,
/// P5 EXT, P6 FLE, P7 BIC, P8 SCM, P9 EXT, so every placement is somebody's
/// best (section V-A-2). DEL is poor for the SCI survivors, the shoulder
/// placements (TRA, DEL) for P7 (adhesive capsulitis).
///
/// Motion ranges (figure 5): chosen nearly independent of how well each
/// placement goes (P7's painful shoulders still move the tissue; the best
/// participant and the uninjured have somewhat larger motions, and since
/// issue 25's refit the best placements of P3-P6 and P9 a little more:
/// with a best placement better on every segment, the tiny-motion best
/// placements below had made the relation vanish), so the error falls only
/// weakly with the up–down distance (model-only R² 0.048, the paper's
/// 0.047). The three SCI survivors each have one placement of
/// tiny motion (P1 TRA, P2 SCM, P9 SCM: 0.12-0.13 of the full pose, 3-4 px
/// between up and down in a 512 px image); for P1 and P2 it is their best
/// placement, so some do well on 5 px or less. At the demo's 512 px the
/// tracker adds almost nothing at such motions (an ideal participant's
/// trial: 0.82 % at 2.5 px, 0.78 % at 12.5 px; `examples/cohort_probe`
/// `--ideal`), so a small motion is not by itself a poor trial.
///
/// 2-DOF (figures 6 and 7): P3-P5's horizontal signal picks up 0.8-1.0 of
/// the vertical one, so the up-and-left part of the workspace is out of
/// reach and their traversals cover less of it than the SCI survivors';
/// P6-P8 stop short horizontally (0.35-0.78 of the right pose), P8 least:
/// short of the workspace's right fifth, so her traversal covers less of it
/// than any SCI survivor's (at 0.85 she covered as much as the least of
/// them), yet the letter U (0.2-0.8 across) is all but within her reach at
/// SCM, her best placement, as the paper's best letter U was at SCM.
const ROWS: [Row; 9] = [
    // P1: SCI, C5-7 complete, more arm control than most.
    Row {
        cohort: "sci",
        skill: 1.15,
        placement_noise: [1.05, 1.15, 0.5, 1.45, 1.0, 1.1],
        placement_range: [1.0, 0.7, 0.13, 1.0, 0.8, 0.5],
        weak: &[("TRA.selfSelected", Weakness::Recalibrate(1))],
        amp_px: 10.0,
        coupling_2d: 0.0,
        reach_2d: None,
        placement_2d: "TRA",
    },
    // P2: SCI, C5 partial, little hand function: prescribed BIC, TRA and
    // FLE not viable (figure 3).
    Row {
        cohort: "sci",
        skill: 1.2,
        placement_noise: [1.1, 0.5, 1.1, 1.5, 1.0, 1.2],
        placement_range: [0.9, 0.12, 0.5, 0.4, 0.6, 0.7],
        weak: &[
            ("BIC.prescribed", Weakness::NotViable),
            ("TRA.prescribed", Weakness::NotViable),
            ("FLE.prescribed", Weakness::NotViable),
            ("SCM.prescribed", Weakness::Recalibrate(1)),
        ],
        amp_px: 9.0,
        coupling_2d: 0.0,
        reach_2d: None,
        placement_2d: "DEL",
    },
    // P3: uninjured; coupled in 2-DOF.
    Row {
        cohort: "uninjured",
        skill: 1.05,
        placement_noise: [0.5, 1.1, 1.0, 1.05, 1.15, 1.2],
        placement_range: [1.0, 0.5, 0.9, 1.0, 0.6, 0.5],
        weak: &[],
        amp_px: 11.0,
        coupling_2d: 0.9,
        reach_2d: None,
        placement_2d: "TRA",
    },
    // P4: uninjured, the best; coupled in 2-DOF.
    Row {
        cohort: "uninjured",
        skill: 1.0,
        placement_noise: [1.0, 1.2, 1.1, 0.5, 1.05, 1.1],
        placement_range: [1.2, 0.6, 0.6, 1.1, 0.8, 0.6],
        weak: &[],
        amp_px: 12.0,
        coupling_2d: 0.8,
        reach_2d: None,
        placement_2d: "EXT",
    },
    // P5: uninjured; one prescribed TRA calibration failed (figure 3);
    // coupled in 2-DOF.
    Row {
        cohort: "uninjured",
        skill: 1.1,
        placement_noise: [1.05, 1.15, 1.3, 1.1, 0.5, 1.0],
        placement_range: [1.0, 0.7, 0.7, 0.9, 0.9, 0.8],
        weak: &[("TRA.prescribed", Weakness::Recalibrate(2))],
        amp_px: 10.0,
        coupling_2d: 1.0,
        reach_2d: None,
        placement_2d: "BIC",
    },
    // P6: uninjured; binds in 2-DOF.
    Row {
        cohort: "uninjured",
        skill: 1.05,
        placement_noise: [1.25, 1.2, 1.05, 1.0, 1.1, 0.5],
        placement_range: [1.1, 0.5, 0.8, 0.9, 0.7, 1.1],
        weak: &[],
        amp_px: 11.0,
        coupling_2d: 0.0,
        reach_2d: Some(0.45),
        placement_2d: "EXT",
    },
    // P7: uninjured, adhesive capsulitis: the shoulder placements much
    // worse, prescribed SCM and TRA and self-selected DEL not viable
    // (figure 3); binds in 2-DOF.
    Row {
        cohort: "uninjured",
        skill: 1.15,
        placement_noise: [0.5, 1.1, 2.2, 2.4, 1.0, 1.05],
        placement_range: [1.0, 0.5, 0.9, 0.8, 0.7, 0.7],
        weak: &[
            ("SCM.prescribed", Weakness::NotViable),
            ("TRA.prescribed", Weakness::NotViable),
            ("DEL.selfSelected", Weakness::NotViable),
        ],
        amp_px: 10.0,
        coupling_2d: 0.0,
        reach_2d: Some(0.35),
        placement_2d: "BIC",
    },
    // P8: uninjured; binds in 2-DOF, but the best letter U (at SCM).
    Row {
        cohort: "uninjured",
        skill: 1.05,
        placement_noise: [1.1, 0.5, 1.15, 1.05, 1.0, 1.2],
        placement_range: [1.0, 0.9, 0.7, 0.8, 0.6, 0.5],
        weak: &[],
        amp_px: 11.0,
        coupling_2d: 0.0,
        reach_2d: Some(0.78),
        placement_2d: "SCM",
    },
    // P9: SCI, old T4 complete and recent C7 partial; intact arms and
    // hands.
    Row {
        cohort: "sci",
        skill: 1.1,
        placement_noise: [1.0, 1.1, 1.05, 1.4, 0.5, 1.0],
        placement_range: [1.1, 0.12, 0.7, 0.9, 1.1, 0.9],
        weak: &[("DEL.prescribed", Weakness::Recalibrate(1))],
        amp_px: 10.0,
        coupling_2d: 0.0,
        reach_2d: None,
        placement_2d: "BIC",
    },
];

/// The number of the cohort's median participant (by the model-only mean
/// error over all placements; README, "Simulated cohort"): the single
/// demo's default.
pub const MEDIAN: usize = 9;

/// Member `number` (1..=9) of the paper-like cohort with `seed` driving
/// its randomness (noise, the phantom, the investigator).
pub fn member(number: usize, seed: u64) -> Member {
    member_with(&BEST, number, seed)
}

/// Member `number` as [`member`] makes it, on the dynamics `best` instead
/// of the fitted [`BEST`] (the fit's trials).
pub fn member_with(best: &Best, number: usize, seed: u64) -> Member {
    assert!((1..=9).contains(&number), "cohort member {number}");
    let r = &ROWS[number - 1];
    let k = if best.skill_spread == 1.0 {
        r.skill
    } else {
        1.0 + best.skill_spread * (r.skill - 1.0)
    };
    let per = |v: &[f64; 6]| -> BTreeMap<String, f64> {
        PLACEMENTS
            .iter()
            .zip(v)
            .map(|(p, x)| (p.to_string(), *x))
            .collect()
    };
    Member {
        number,
        cohort: r.cohort,
        amp_px: r.amp_px,
        placement_2d: r.placement_2d,
        profile: Profile {
            name: format!("paper-P{number}"),
            reaction_s: best.reaction_s * k,
            time_constant_s: best.time_constant_s * k,
            anticipation: (1.0 - (1.0 - best.anticipation) * k).clamp(0.0, 1.0),
            overshoot: best.overshoot * k,
            noise: best.noise * k,
            tremor: best.tremor * k,
            step_reaction_s: best.step_reaction_s * k,
            speed_noise: best.speed_noise,
            speed_lag: best.speed_lag * k,
            fatigue_per_h: best.fatigue_per_h * k,
            placement_noise: per(&r.placement_noise),
            placement_lag: best.placement_lag,
            placement_range: per(&r.placement_range),
            coupling_2d: r.coupling_2d,
            reach_2d: r.reach_2d,
            weak: r.weak.iter().map(|(k, w)| (k.to_string(), *w)).collect(),
            seed,
        },
    }
}

/// The seed of the `index`-th (0-based) participant of a multi-participant
/// demo started with `--seed seed`: distinct per index, and the same for
/// the same two numbers on every machine (SplitMix64's finaliser).
pub fn participant_seed(seed: u64, index: usize) -> u64 {
    let mut z = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add((index as u64 + 1).wrapping_mul(0xBF58_476D_1CE4_E5B9));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Member {
    /// The demo configuration of this member as participant `label`.
    pub fn config(
        &self,
        protocol: impl Into<PathBuf>,
        sessions: impl Into<PathBuf>,
        label: &str,
    ) -> DemoConfig {
        let seed = self.profile.seed;
        let mut cfg = DemoConfig::new(protocol, sessions, seed);
        cfg.participant = label.to_string();
        cfg.profile = self.profile.clone();
        cfg.amp_px = self.amp_px * cfg.width as f64 / 256.0;
        cfg.cohort = self.cohort.to_string();
        cfg.investigator.cohort = Some(self.cohort.to_string());
        cfg.investigator.placement_2d = Some(self.placement_2d.to_string());
        cfg
    }
}

/// The errors of one model-only trial: mean absolute error overall and per
/// segment (in the trajectory's segment order), screen fractions.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelTrial {
    pub mae: f64,
    pub segments: Vec<(String, f64)>,
}

/// The participant `profile` alone following `trajectory` at `placement`,
/// its trial starting at session time `t0_s`, sampled at 30 Hz; the cursor
/// is the pose itself (0 at up, 1 at down, clamped to the screen), as an
/// ideal tracker calibrated at the full poses would give. The target is
/// shown at its start for the engine's 3 s countdown first.
pub fn model_trial(
    profile: &Profile,
    placement: &str,
    trajectory: &Trajectory1d,
    t0_s: f64,
) -> ModelTrial {
    const FPS: f64 = 30.0;
    const COUNTDOWN_S: f64 = 3.0;
    let who = SimParticipant::new(profile.clone(), 0.0);
    let range = {
        profile
            .placement_range
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(placement))
            .map_or(1.0, |(_, v)| *v)
    };
    let n_pre = (COUNTDOWN_S * FPS) as i64;
    let n = (trajectory.length_s() * FPS).round() as i64;
    let segs = trajectory.segments();
    let mut sums = vec![(0.0, 0usize); segs.len()];
    let (mut total, mut count) = (0.0, 0usize);
    for k in -n_pre..n {
        let t = k as f64 / FPS;
        let y = trajectory.target_1d(t.max(0.0));
        who.show_target_1d(t0_s + t, placement, y);
        let pose = who.pose_at(t0_s + t);
        if k < 0 {
            continue;
        }
        let cursor = ((pose.p / range + 1.0) / 2.0).clamp(0.0, 1.0);
        let e = (cursor - y).abs();
        total += e;
        count += 1;
        if let Some(i) = trajectory.segment_index_at(t) {
            sums[i].0 += e;
            sums[i].1 += 1;
        }
    }
    ModelTrial {
        mae: total / count.max(1) as f64,
        segments: segs
            .iter()
            .zip(sums)
            .map(|(s, (e, c))| (s.id.clone(), e / c.max(1) as f64))
            .collect(),
    }
}

/// One member's model-only results over the paper protocol's 1-D phase.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelMember {
    pub number: usize,
    pub cohort: &'static str,
    /// Mean mae per segment over all trials, screen fractions.
    pub segments: Vec<(String, f64)>,
    /// Mean mae per placement ([`PLACEMENTS`] order) over its four trials.
    pub placements: Vec<f64>,
    /// Every trial's up–down distance (both poses at full range: twice the
    /// placement's tissue motion, px of a 512 px wide image) and mae, for
    /// figure 5.
    pub trials: Vec<(f64, f64)>,
}

/// The whole cohort model-only (see [`model_trial`]) on `trajectory`: six
/// placements × four trials each (both motions, two runs), at the session
/// times the paper protocol reaches them (10 min in, 8 min per
/// placement), so fatigue counts; trial `j` of member `n` has its own
/// seed from `seed`. The fit's figures (README, "Simulated cohort").
pub fn model_cohort(trajectory: &Trajectory1d, seed: u64) -> Vec<ModelMember> {
    model_cohort_with(&member, trajectory, seed)
}

/// [`model_cohort`] on the members `make(number, seed)` makes (the fit's
/// trials: [`member_with`] and other motion ranges).
pub fn model_cohort_with(
    make: &dyn Fn(usize, u64) -> Member,
    trajectory: &Trajectory1d,
    seed: u64,
) -> Vec<ModelMember> {
    (1..=9)
        .map(|n| {
            let m = make(n, seed);
            let ids: Vec<String> = trajectory.segments().iter().map(|s| s.id.clone()).collect();
            let mut seg = vec![0.0; ids.len()];
            let mut placements = Vec::new();
            let mut trials = Vec::new();
            for (i, pl) in PLACEMENTS.iter().enumerate() {
                let span = 2.0 * m.amp_px * m.profile.placement_range[*pl] * 512.0 / 256.0;
                let mut sum = 0.0;
                for k in 0..4 {
                    let t0 = 600.0 + 480.0 * i as f64 + 120.0 * k as f64;
                    let mut p = m.profile.clone();
                    p.seed = participant_seed(seed ^ n as u64, i * 4 + k);
                    let r = model_trial(&p, pl, trajectory, t0);
                    for (j, (_, e)) in r.segments.iter().enumerate() {
                        seg[j] += e / 24.0;
                    }
                    sum += r.mae / 4.0;
                    trials.push((span, r.mae));
                }
                placements.push(sum);
            }
            ModelMember {
                number: n,
                cohort: m.cohort,
                segments: ids.into_iter().zip(seg).collect(),
                placements,
                trials,
            }
        })
        .collect()
}

/// A simulated (or real) participant's session as the cohort figures read
/// it: its `trials.csv` rows (column → cell, as [`crate::sim::read_table`]
/// gives them), cohort, and the working image's width in px (the
/// up–down distances are scaled to the paper's 512 px wide image).
#[derive(Debug, Clone, PartialEq)]
pub struct SessionTrials {
    pub participant: String,
    pub cohort: String,
    pub width_px: f64,
    pub trials: Vec<BTreeMap<String, String>>,
}

/// One participant's figures over a session (the paper's figures 3, 4, 6
/// and 7): mean `mae` of the complete 1-D trials per segment and per
/// placement (`None` where no trial completed), and the best 2-DOF
/// executions.
#[derive(Debug, Clone, PartialEq)]
pub struct ParticipantFigures {
    pub participant: String,
    pub cohort: String,
    /// Complete 1-D trials.
    pub trials_1d: usize,
    /// Mean over the complete 1-D trials, per segment (`trial_segments`
    /// order of the first trial), screen fractions.
    pub segments: Vec<(String, f64)>,
    /// Mean per placement over its complete trials (both motions), in
    /// [`PLACEMENTS`] order.
    pub placements: Vec<Option<f64>>,
    /// Mean of `placements` where present: the participant's overall error.
    pub overall: f64,
    /// Highest `coverage` of a complete workspace traversal (figure 6's
    /// "best execution"), fraction of the grid's cells.
    pub workspace_coverage: Option<f64>,
    /// Lowest `mae` of a complete letter U (figure 7), screen fractions.
    pub letter_u_mae: Option<f64>,
}

/// Figure 5: the error of every complete 1-D trial against the mean
/// distance between its tracked points at the up and down poses, with the
/// least-squares line `mae = intercept + slope * px` (px of a 512 px wide
/// image, mae as a fraction).
#[derive(Debug, Clone, PartialEq)]
pub struct MotionRelation {
    pub n: usize,
    pub slope_per_px: f64,
    pub intercept: f64,
    pub r2: f64,
    /// Two-sided p of the slope (t statistic, normal approximation: good
    /// for the hundreds of trials a cohort gives).
    pub p: f64,
    /// Smallest up–down distance and the range's upper end, px at 512.
    pub px_min: f64,
    pub px_max: f64,
    /// Trials with an up–down distance of at most 5 px (the paper's
    /// "5 px or less"), and how many of them score below the median error
    /// of all trials.
    pub small_n: usize,
    pub small_below_median: usize,
}

/// The whole cohort's figures.
#[derive(Debug, Clone, PartialEq)]
pub struct CohortFigures {
    pub participants: Vec<ParticipantFigures>,
    pub motion: MotionRelation,
}

fn cell(row: &BTreeMap<String, String>, key: &str) -> Option<f64> {
    row.get(key)
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|v| v.is_finite())
}

fn mean_of(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// The two-sided p of a standard normal statistic `z`.
fn two_sided_p(z: f64) -> f64 {
    // erfc by Abramowitz and Stegun 7.1.26 (|error| < 1.5e-7).
    let x = z.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * x);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    (poly * (-x * x).exp()).clamp(0.0, 1.0)
}

/// Least squares of `y` on `x`: (slope, intercept, r², p of the slope).
pub fn linear_fit(x: &[f64], y: &[f64]) -> (f64, f64, f64, f64) {
    let n = x.len().min(y.len());
    if n < 3 {
        return (f64::NAN, f64::NAN, f64::NAN, f64::NAN);
    }
    let (mx, my) = (mean_of(&x[..n]), mean_of(&y[..n]));
    let sxx: f64 = x[..n].iter().map(|a| (a - mx).powi(2)).sum();
    let syy: f64 = y[..n].iter().map(|b| (b - my).powi(2)).sum();
    let sxy: f64 = x[..n]
        .iter()
        .zip(&y[..n])
        .map(|(a, b)| (a - mx) * (b - my))
        .sum();
    let slope = sxy / sxx;
    let r2 = if syy > 0.0 {
        sxy * sxy / (sxx * syy)
    } else {
        0.0
    };
    let t = (r2 * (n as f64 - 2.0) / (1.0 - r2).max(1e-300)).sqrt();
    (slope, my - slope * mx, r2, two_sided_p(t))
}

/// The cohort's figures from its sessions' trials (complete trials only,
/// as the paper's figures average "all successful trials").
pub fn cohort_figures(sessions: &[SessionTrials]) -> CohortFigures {
    let mut participants = Vec::new();
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for s in sessions {
        let complete = |t: &&BTreeMap<String, String>| {
            t.get("status").is_some_and(|v| v == "complete") && cell(t, "mae").is_some()
        };
        let one_d: Vec<&BTreeMap<String, String>> = s
            .trials
            .iter()
            .filter(complete)
            .filter(|t| t.get("task").is_none_or(|v| v.is_empty()))
            .collect();
        let ids: Vec<String> = one_d
            .first()
            .map(|t| {
                t.keys()
                    .filter_map(|k| k.strip_prefix("mae_"))
                    .map(String::from)
                    .collect()
            })
            .unwrap_or_default();
        // Segment order: as they start in the trial (their columns come
        // sorted by name); the paper's segments have known order.
        let order = ["stair", "slow_sine", "fast_sine", "rapid"];
        let mut ids = ids;
        ids.sort_by_key(|id| order.iter().position(|o| o == id).unwrap_or(order.len()));
        let segments = ids
            .iter()
            .map(|id| {
                let v: Vec<f64> = one_d
                    .iter()
                    .filter_map(|t| cell(t, &format!("mae_{id}")))
                    .collect();
                (id.clone(), mean_of(&v))
            })
            .collect();
        let placements: Vec<Option<f64>> = PLACEMENTS
            .iter()
            .map(|pl| {
                let v: Vec<f64> = one_d
                    .iter()
                    .filter(|t| {
                        t.get("placement")
                            .is_some_and(|p| p.eq_ignore_ascii_case(pl))
                    })
                    .filter_map(|t| cell(t, "mae"))
                    .collect();
                (!v.is_empty()).then(|| mean_of(&v))
            })
            .collect();
        let present: Vec<f64> = placements.iter().flatten().copied().collect();
        for t in &one_d {
            if let (Some(px), Some(e)) = (cell(t, "updown_distance_px"), cell(t, "mae")) {
                xs.push(px * 512.0 / s.width_px);
                ys.push(e);
            }
        }
        let best = |task: &str, key: &str, highest: bool| {
            s.trials
                .iter()
                .filter(complete)
                .filter(|t| t.get("task").is_some_and(|v| v == task))
                .filter_map(|t| cell(t, key))
                .reduce(|a, b| if (b > a) == highest { b } else { a })
        };
        participants.push(ParticipantFigures {
            participant: s.participant.clone(),
            cohort: s.cohort.clone(),
            trials_1d: one_d.len(),
            segments,
            placements,
            overall: mean_of(&present),
            workspace_coverage: best("workspace", "coverage", true),
            letter_u_mae: best("letterU", "mae", false),
        });
    }
    let (slope, intercept, r2, p) = linear_fit(&xs, &ys);
    let mut sorted = ys.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted.get(sorted.len() / 2).copied().unwrap_or(f64::NAN);
    let small: Vec<f64> = xs
        .iter()
        .zip(&ys)
        .filter(|(x, _)| **x <= 5.0)
        .map(|(_, y)| *y)
        .collect();
    CohortFigures {
        participants,
        motion: MotionRelation {
            n: xs.len(),
            slope_per_px: slope,
            intercept,
            r2,
            p,
            px_min: xs.iter().copied().fold(f64::INFINITY, f64::min),
            px_max: xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            small_n: small.len(),
            small_below_median: small.iter().filter(|e| **e < median).count(),
        },
    }
}

/// The sessions under `paths` (sessions roots, `sub-*` or `ses-*`
/// folders, as `smg check` takes them), read for [`cohort_figures`]; the
/// working width is the phantom's (`synthetic:…size=WxH`), else the
/// paper's 512 px.
pub fn read_sessions(paths: &[PathBuf]) -> anyhow::Result<Vec<SessionTrials>> {
    use crate::frames::SourceUri;
    use crate::session::folder::{discover, SessionFolder};
    let found = discover(paths);
    if let Some(p) = found.problems.first() {
        anyhow::bail!("{p}");
    }
    let mut out = Vec::new();
    for dir in &found.sessions {
        let f = SessionFolder::open(dir).map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?;
        let width_px = match SourceUri::parse(&f.manifest.source.uri) {
            Ok(SourceUri::Synthetic(p)) => p.width as f64,
            _ => 512.0,
        };
        out.push(SessionTrials {
            participant: f.manifest.participant.to_string(),
            cohort: f.manifest.cohort.clone(),
            width_px,
            trials: super::read_table(&dir.join(crate::session::store::TRIALS_FILE))?,
        });
    }
    Ok(out)
}
