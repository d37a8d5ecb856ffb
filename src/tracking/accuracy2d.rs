//! The 2-DOF mapping benchmark behind `smg bench accuracy` (its "coupled
//! 2-DOF" tables): phantoms whose right motion is coupled to the up motion
//! (`synthetic:dof=2,coupling=C`), tracked once per tracker configuration
//! and mapped with each 2-DOF mapping (the paper's, the joint fit of
//! `joint`), scored against the participant's intent (`cursor_y = 1 + p`,
//! `cursor_x = q`: two independent axes, whatever the tissue does).
//!
//! The pose script after the calibration holds has four parts, each scored:
//! a cross-talk probe (y held at 0.5 while x sweeps 0 → 1 → 0, then x held
//! at 0.5 while y sweeps), a raster over the whole workspace, and the letter
//! U traced on the screen. Figures: MAE of x and of y over all of it;
//! cross-talk (|slope| of the cursor's held axis against the swept one);
//! the share of a 10 x 10 grid of the screen the cursor reached; the letter
//! U's mean distance from the traced path. The phantom's sensitivity varies
//! across the image (the tissue moves more with depth). Pure scoring over
//! `lk`/`robust` tracking of rendered frames; nothing here is timed for a
//! test.

use std::sync::Arc;

use super::mapping::{Mapping2, Point, TwoDofMapping};
use super::params::TrackingParams;
use super::pipeline::track_frames;
use super::select::select_points;
use super::tracker::{CursorMaker, PointTracker};
use crate::frames::phantom::{Conditions, Pose};
use crate::frames::synthetic::{
    default_calibration_frames, default_script, HoldScript, PoseFn, SyntheticParams,
    FREE_MOTION_START_S,
};
use crate::frames::{FaultKind, FrameSource, SourceEvent, SyntheticFrames, SyntheticSource};

/// Seconds of each part of the script, from `FREE_MOTION_START_S`.
const XTALK_X: (f64, f64) = (10.5, 16.5);
const XTALK_Y: (f64, f64) = (17.0, 23.0);
const RASTER: (f64, f64) = (23.0, 47.0);
const LETTER_U: (f64, f64) = (47.5, 53.5);
/// Length of the coupled sequences, s.
pub const COUPLED_DURATION_S: f64 = 54.0;

/// The letter U on the screen, `(x, y)`: down the left stroke, across the
/// bottom, up the right stroke, each in 2 s.
const U_PATH: [(f64, f64); 4] = [(0.2, 0.2), (0.2, 0.8), (0.8, 0.8), (0.8, 0.2)];

/// The pose that puts the ideal cursor at screen `(x, y)`.
fn pose_at(x: f64, y: f64) -> Pose {
    Pose { p: y - 1.0, q: x }
}

/// The coupled sequences' pose script: the default calibration holds, then
/// the cross-talk probes, the raster and the letter U.
pub fn coupled_script(seed: u64) -> PoseFn {
    let calib = default_script(seed, 2, COUPLED_DURATION_S);
    let mut moves = vec![];
    let t0 = FREE_MOTION_START_S;
    // Cross-talk, x swept with y held at 0.5.
    moves.push((t0, 0.5, pose_at(0.0, 0.5)));
    moves.push((XTALK_X.0, 3.0, pose_at(1.0, 0.5)));
    moves.push((XTALK_X.0 + 3.0, 3.0, pose_at(0.0, 0.5)));
    // ... and y swept with x held at 0.5.
    moves.push((XTALK_X.1, 0.5, pose_at(0.5, 1.0)));
    moves.push((XTALK_Y.0, 3.0, pose_at(0.5, 0.0)));
    moves.push((XTALK_Y.0 + 3.0, 3.0, pose_at(0.5, 1.0)));
    // Raster: 20 columns of x, y swept top to bottom and back in turn.
    let cols = 20;
    for k in 0..cols {
        let x = k as f64 / (cols - 1) as f64;
        let t = RASTER.0 + 1.2 * k as f64;
        let (from, to) = if k % 2 == 0 { (1.0, 0.0) } else { (0.0, 1.0) };
        moves.push((t, 0.2, pose_at(x, from)));
        moves.push((t + 0.2, 1.0, pose_at(x, to)));
    }
    // The letter U.
    moves.push((RASTER.1, 0.5, pose_at(U_PATH[0].0, U_PATH[0].1)));
    for (k, &(x, y)) in U_PATH.iter().enumerate().skip(1) {
        moves.push((LETTER_U.0 + 2.0 * (k - 1) as f64, 2.0, pose_at(x, y)));
    }
    let free = HoldScript {
        start: Pose::default(),
        moves,
    };
    Arc::new(move |t| {
        if t < FREE_MOTION_START_S {
            calib(t)
        } else {
            free.at(t)
        }
    })
}

/// One coupled sequence.
#[derive(Debug, Clone)]
pub struct CoupledScenario {
    pub name: String,
    pub params: SyntheticParams,
}

/// The coupled sequences: coupling 0, 0.25 and 0.5 on the scanner-like
/// phantom (noise 18, decorrelation, gain drift, clutter) of the 2-DOF
/// accuracy sequence.
pub fn coupled_scenarios() -> Vec<CoupledScenario> {
    [0.0, 0.25, 0.5]
        .iter()
        .map(|&c| coupled_scenario(c, 18.0, super::accuracy::scanner_conditions()))
        .collect()
}

pub fn coupled_scenario(coupling: f64, noise: f64, conditions: Conditions) -> CoupledScenario {
    let mut params = SyntheticParams {
        seed: 1,
        frames: (COUPLED_DURATION_S * 30.0) as u64,
        noise,
        dof: 2,
        coupling,
        ..SyntheticParams::default()
    };
    params.conditions = conditions;
    CoupledScenario {
        name: format!("coupled 2-DOF coupling {coupling}"),
        params,
    }
}

/// One mapping's figures on one tracked sequence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Figures2 {
    pub mae_x: f64,
    pub mae_y: f64,
    /// |d cursor_y / d x| while y is held, and |d cursor_x / d y| while x is.
    pub xtalk_y_per_x: f64,
    pub xtalk_x_per_y: f64,
    /// Share of a 10 x 10 grid of the screen the cursor visited.
    pub reach: f64,
    /// Mean distance, fraction of the screen, from the traced U (the cursor
    /// against where the ideal cursor is at the same moment).
    pub u_error: f64,
    /// The joint fit's conditioning (paper mapping: points qualifying).
    pub angle_deg: Option<f64>,
    pub points: (usize, usize),
}

/// The tracked points of one sequence: per frame, time, positions, status.
pub struct Tracked {
    pub t_s: Vec<f64>,
    pub positions: Vec<Vec<Point>>,
    pub ok: Vec<Vec<bool>>,
    pub poses: Vec<Pose>,
}

/// Renders and tracks `s` with `params`' tracker (selection on frame 0).
pub fn track(s: &CoupledScenario, params: &TrackingParams) -> anyhow::Result<Tracked> {
    let script = coupled_script(s.params.seed);
    let src = SyntheticSource::with_script(s.params.clone(), script.clone());
    let mut frames = SyntheticFrames(src);
    let mut out = track_all(&mut frames, params)?;
    out.poses = out.t_s.iter().map(|t| script(*t)).collect();
    Ok(out)
}

/// Tracks every frame of `frames` with `params`' tracker (selection on the
/// first frame); frames the source cannot deliver are skipped. `poses` is
/// left empty.
fn track_all(frames: &mut dyn FrameSource, params: &TrackingParams) -> anyhow::Result<Tracked> {
    let mut out = Tracked {
        t_s: vec![],
        positions: vec![],
        ok: vec![],
        poses: vec![],
    };
    let mut tracker: Option<PointTracker> = None;
    let mut ended = false;
    while !ended {
        let mut chunk = vec![];
        while chunk.len() < 128 {
            match frames.next_event() {
                SourceEvent::Frame(f) => chunk.push(f),
                SourceEvent::End => {
                    ended = true;
                    break;
                }
                SourceEvent::Fault(f) if f.kind == FaultKind::BadFrame => continue,
                SourceEvent::Fault(f) => anyhow::bail!("source: {}", f.message),
            }
        }
        let mut rest = &chunk[..];
        if tracker.is_none() {
            let Some(first) = chunk.first() else { break };
            let (w, h) = (first.image.cols(), first.image.rows());
            let sel = select_points(&first.image, w, h, &params.select)?;
            tracker = Some(PointTracker::new(&first.image, &sel.points, params)?);
            out.positions.push(sel.points.clone());
            out.ok.push(vec![true; sel.points.len()]);
            out.t_s.push(first.t_s);
            rest = &chunk[1..];
        }
        let t = tracker.as_mut().expect("set above");
        let images: Vec<&opencv::core::Mat> = rest.iter().map(|f| &f.image).collect();
        for (f, (p, ok)) in rest.iter().zip(track_frames(t, &images, &params.lk)?) {
            out.positions.push(p);
            out.ok.push(ok);
            out.t_s.push(f.t_s);
        }
    }
    Ok(out)
}

use opencv::prelude::MatTraitConst;

/// A real recording searched for a second motion: the displacements from
/// the first frame of the points tracked throughout, as a frames x
/// 2·points matrix, decomposed (SVD) into modes; the joint and the paper's
/// 2-DOF mappings are then calibrated with the first frame as neutral, the
/// frame furthest along the first mode as up and the frame furthest along
/// the second as right.
#[derive(Debug, Clone, PartialEq)]
pub struct RealSecondMotion {
    pub frames: usize,
    /// Points tracked in the first frame and in at least 80 % of the
    /// others (the others are left out), of those selected.
    pub points: usize,
    pub selected: usize,
    /// Share of the frames those points were tracked in (elsewhere their
    /// last tracked position stands in).
    pub tracked_share: f64,
    /// The three largest singular values, px.
    pub singular: Vec<f64>,
    /// Share of the displacement energy (sum of squared singular values)
    /// in the second mode.
    pub second_share: f64,
    pub up_frame: usize,
    pub right_frame: usize,
    /// RMS displacement of the points at the up and right frames, px.
    pub up_rms_px: f64,
    pub right_rms_px: f64,
    /// The paper's mapping: `Ok((qualifying, available))` or its refusal.
    pub paper: Result<(usize, usize), String>,
    /// The joint mapping: `Ok(pooled angle, degrees)` or its refusal.
    pub joint: Result<f64, String>,
}

/// [`RealSecondMotion`] for the clip `uri` cropped to `roi` (working image
/// 512 x 512, as `smg track` makes it), tracked with `params`.
pub fn real_second_motion(
    uri: &crate::frames::SourceUri,
    roi: Option<crate::frames::Roi>,
    params: &TrackingParams,
) -> anyhow::Result<RealSecondMotion> {
    use nalgebra::DMatrix;
    let mut src = crate::frames::open_working(uri, roi, 512, 512)?;
    let tr = track_all(&mut src, params)?;
    let nf = tr.positions.len();
    anyhow::ensure!(nf >= 3, "fewer than three frames");
    // Points tracked in the first frame and in at least 80 % of the others;
    // where one is lost its last tracked position stands in.
    let keep: Vec<usize> = (0..tr.positions[0].len())
        .filter(|i| {
            tr.ok[0][*i] && tr.ok.iter().filter(|ok| ok[*i]).count() as f64 >= 0.8 * nf as f64
        })
        .collect();
    anyhow::ensure!(
        keep.len() >= 3,
        "fewer than three points tracked in 80 % of the frames"
    );
    let mut pos = tr.positions.clone();
    for k in 1..nf {
        for &i in &keep {
            if !tr.ok[k][i] {
                pos[k][i] = pos[k - 1][i];
            }
        }
    }
    let tracked_share = keep
        .iter()
        .map(|i| tr.ok.iter().filter(|ok| ok[*i]).count())
        .sum::<usize>() as f64
        / (keep.len() * nf) as f64;
    let d = DMatrix::from_fn(nf, 2 * keep.len(), |k, j| {
        let i = keep[j / 2];
        let v = pos[k][i] - pos[0][i];
        if j % 2 == 0 {
            v.x
        } else {
            v.y
        }
    });
    let svd = d.clone().svd(true, false);
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|a, b| svd.singular_values[*b].total_cmp(&svd.singular_values[*a]));
    let sv: Vec<f64> = order.iter().map(|k| svd.singular_values[*k]).collect();
    let energy: f64 = sv.iter().map(|v| v * v).sum();
    let u = svd.u.as_ref().expect("asked for");
    let furthest = |mode: usize| {
        (0..nf)
            .max_by(|a, b| {
                u[(*a, order[mode])]
                    .abs()
                    .total_cmp(&u[(*b, order[mode])].abs())
            })
            .expect("frames")
    };
    let (up_frame, right_frame) = (furthest(0), furthest(1.min(order.len() - 1)));
    let rms = |k: usize| (d.row(k).norm_squared() / keep.len() as f64).sqrt();
    let valid: Vec<bool> = (0..tr.positions[0].len())
        .map(|i| keep.contains(&i) && tr.ok[up_frame][i] && tr.ok[right_frame][i])
        .collect();
    let calibrate = |kind: TwoDofMapping| {
        let mut mp = params.mapping.clone();
        mp.two_dof = kind;
        Mapping2::calibrate(&pos[0], &pos[up_frame], &pos[right_frame], &valid, &mp)
            .map_err(|e| e.to_string())
    };
    Ok(RealSecondMotion {
        frames: nf,
        points: keep.len(),
        selected: tr.positions[0].len(),
        tracked_share,
        singular: sv.iter().take(3).copied().collect(),
        second_share: sv.get(1).map_or(0.0, |v| v * v / energy.max(1e-12)),
        up_frame,
        right_frame,
        up_rms_px: rms(up_frame),
        right_rms_px: rms(right_frame),
        paper: calibrate(TwoDofMapping::Paper).map(|m| m.qualifying()),
        joint: calibrate(TwoDofMapping::Joint)
            .map(|m| m.joint().expect("joint").conditioning().angle_deg),
    })
}

/// Half the window, s, around each calibration frame over which a point's
/// scatter is measured for the consistency weights (the holds last 2 s).
pub const HOLD_HALF_WINDOW_S: f64 = 0.5;

/// Per point: the RMS scatter of its position about its mean over the
/// frames within `HOLD_HALF_WINDOW_S` of the neutral, up and right
/// calibration frames (the poses are held there), px; `NaN` for a point
/// tracked in fewer than two frames of a window.
pub fn hold_spread_px(tr: &Tracked, fps: f64) -> Vec<f64> {
    let [n, u, _, r] = default_calibration_frames(fps).map(|f| f as usize);
    let half = (HOLD_HALF_WINDOW_S * fps).round() as usize;
    let points = tr.positions.first().map_or(0, Vec::len);
    (0..points)
        .map(|i| {
            let mut sum2 = 0.0;
            for c in [n, u, r] {
                let ks: Vec<usize> = (c.saturating_sub(half)..=c + half)
                    .filter(|k| *k < tr.positions.len() && tr.ok[*k][i])
                    .collect();
                if ks.len() < 2 {
                    return f64::NAN;
                }
                let mean = ks.iter().map(|k| tr.positions[*k][i]).sum::<Point>() / ks.len() as f64;
                sum2 += ks
                    .iter()
                    .map(|k| (tr.positions[*k][i] - mean).norm_squared())
                    .sum::<f64>()
                    / ks.len() as f64;
            }
            (sum2 / 3.0).sqrt()
        })
        .collect()
}

/// Maps tracked points with `params` (its `mapping.two_dof` chooses the
/// mapping) and scores them. `Err` is the calibration's refusal.
pub fn score_mapping(tr: &Tracked, params: &TrackingParams, fps: f64) -> Result<Figures2, String> {
    score_mapping_with(tr, params, fps, false)
}

/// As [`score_mapping`]; `consistency` weights the joint fit's points by
/// their scatter over the calibration holds ([`hold_spread_px`],
/// `Mapping2::weight_by_consistency`; no effect on the paper's mapping).
pub fn score_mapping_with(
    tr: &Tracked,
    params: &TrackingParams,
    fps: f64,
    consistency: bool,
) -> Result<Figures2, String> {
    let [n, u, _, r] = default_calibration_frames(fps).map(|f| f as usize);
    let valid: Vec<bool> = (0..tr.positions[0].len())
        .map(|i| tr.ok[n][i] && tr.ok[u][i] && tr.ok[r][i])
        .collect();
    let mut m = Mapping2::calibrate(
        &tr.positions[n],
        &tr.positions[u],
        &tr.positions[r],
        &valid,
        &params.mapping,
    )
    .map_err(|e| e.to_string())?;
    if consistency {
        m.weight_by_consistency(&hold_spread_px(tr, fps));
    }
    let mut maker = CursorMaker::new(params);
    let got: Vec<(f64, f64)> = (0..tr.t_s.len())
        .map(|k| {
            maker
                .cursor2(&m, tr.t_s[k], &tr.positions[k], &tr.ok[k])
                .map_or((0.0, 0.5), |s| (s.cursor_x, s.cursor_y))
        })
        .collect();
    let ideal: Vec<(f64, f64)> = tr
        .poses
        .iter()
        .map(|p| (p.q.clamp(0.0, 1.0), (1.0 + p.p).clamp(0.0, 1.0)))
        .collect();
    let within = |a: f64, b: f64| -> Vec<usize> {
        (0..tr.t_s.len())
            .filter(|k| tr.t_s[*k] >= a && tr.t_s[*k] < b)
            .collect()
    };
    let free = within(FREE_MOTION_START_S, f64::INFINITY);
    let mean = |ks: &[usize], f: &dyn Fn(usize) -> f64| {
        ks.iter().map(|k| f(*k)).sum::<f64>() / ks.len().max(1) as f64
    };
    let mae_x = mean(&free, &|k| (got[k].0 - ideal[k].0).abs());
    let mae_y = mean(&free, &|k| (got[k].1 - ideal[k].1).abs());
    // Least-squares slope of the held axis against the swept axis's intent.
    let slope = |ks: &[usize], held: &dyn Fn(usize) -> f64, swept: &dyn Fn(usize) -> f64| {
        let (mx, my) = (mean(ks, swept), mean(ks, held));
        let (mut sxy, mut sxx) = (0.0, 0.0);
        for &k in ks {
            sxy += (swept(k) - mx) * (held(k) - my);
            sxx += (swept(k) - mx).powi(2);
        }
        (sxy / sxx.max(1e-12)).abs()
    };
    let xk = within(XTALK_X.0, XTALK_X.1);
    let yk = within(XTALK_Y.0, XTALK_Y.1);
    let xtalk_y_per_x = slope(&xk, &|k| got[k].1, &|k| ideal[k].0);
    let xtalk_x_per_y = slope(&yk, &|k| got[k].0, &|k| ideal[k].1);
    let mut cells = [[false; 10]; 10];
    for &k in &free {
        let (x, y) = got[k];
        cells[((y * 10.0) as usize).min(9)][((x * 10.0) as usize).min(9)] = true;
    }
    let reach = cells.iter().flatten().filter(|c| **c).count() as f64 / 100.0;
    let uk = within(LETTER_U.0, LETTER_U.1);
    let u_error = mean(&uk, &|k| {
        (got[k].0 - ideal[k].0).hypot(got[k].1 - ideal[k].1)
    });
    Ok(Figures2 {
        mae_x,
        mae_y,
        xtalk_y_per_x,
        xtalk_x_per_y,
        reach,
        u_error,
        angle_deg: m.joint().map(|j| j.conditioning().angle_deg),
        points: m.qualifying(),
    })
}

/// `params` with 2-DOF mapping `kind`.
pub fn with_mapping(params: &TrackingParams, kind: TwoDofMapping) -> TrackingParams {
    let mut p = params.clone();
    p.mapping.two_dof = kind;
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_script_puts_the_ideal_cursor_on_the_letter_u_and_sweeps_the_workspace() {
        let s = coupled_script(1);
        let at = |t: f64| {
            let p = s(t);
            (p.q, 1.0 + p.p)
        };
        // The U's corners are reached at the ends of its strokes.
        for (k, &(x, y)) in U_PATH.iter().enumerate() {
            let (gx, gy) = at(LETTER_U.0 + 2.0 * k as f64 + 1e-9);
            assert!(
                (gx - x).abs() < 1e-6 && (gy - y).abs() < 1e-6,
                "{k}: {gx},{gy}"
            );
        }
        // y is held while x sweeps, and the reverse.
        for t in [11.0, 13.0, 15.0] {
            assert!((at(t).1 - 0.5).abs() < 1e-9);
        }
        for t in [18.0, 20.0, 22.0] {
            assert!((at(t).0 - 0.5).abs() < 1e-9);
        }
        // The raster visits every cell of a 10 x 10 grid of the screen.
        let mut cells = [[false; 10]; 10];
        let mut t = RASTER.0;
        while t < RASTER.1 {
            let (x, y) = at(t);
            cells[((y * 10.0) as usize).min(9)][((x * 10.0) as usize).min(9)] = true;
            t += 1.0 / 30.0;
        }
        assert!(cells.iter().flatten().all(|c| *c));
        // Within the calibrated workspace throughout.
        let mut t = FREE_MOTION_START_S;
        while t < COUPLED_DURATION_S {
            let p = s(t);
            assert!(
                (-1.0..=0.0).contains(&p.p) && (0.0..=1.0).contains(&p.q),
                "{t}: {p:?}"
            );
            t += 0.05;
        }
    }
}
