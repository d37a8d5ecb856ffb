//! The accuracy benchmark behind `smg bench accuracy`: phantom sequences with
//! known pose, tracked by `offline::track_source` (what `smg track` runs)
//! with each tracker configuration, scored against the cursor an ideal
//! tracker would give; and the checks the real recordings allow (return to
//! rest, forward–backward consistency).
//!
//! Figures per sequence and configuration: mean absolute error, drift (the
//! mean absolute error over the last 10 % of the free motion minus that over
//! its first 10 %), time at false saturation (cursor at a bound while the
//! ideal cursor is well inside), added latency (the shift, in frames, that
//! best aligns the cursor with the ideal one), and the tracker's own time
//! per frame. Nothing here is timed for a test; the figures are printed.

use std::path::Path;
use std::sync::Arc;

use super::lk::LkTracker;
use super::mapping::{Mapping1, Mapping2, Point};
use super::offline::{track_source, CalibrationFrames, SecondPose, TrackError, TrackOutput};
use super::params::TrackingParams;
use super::robust::quantile;
use crate::frames::phantom::{Conditions, Pose};
use crate::frames::synthetic::{
    default_calibration_frames, default_script, min_jerk, PoseFn, SyntheticParams,
    FREE_MOTION_START_S,
};
use crate::frames::{
    open_working, FaultKind, FrameSource, Roi, SourceEvent, SourceUri, SyntheticFrames,
    SyntheticSource,
};
use crate::rng::Rng;

/// How the pose moves after the calibration holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// The default script: moves and holds and sine sweeps.
    Mixed,
    /// A slow sine (0.08 Hz) over most of the range.
    Slow,
    /// Quick moves (0.12–0.25 s) with short holds.
    Fast,
    /// Large slides held at the far end, then only partly undone: 1 s to
    /// the end of the range (down, then up), held 4 s, 0.8 s back to a
    /// third of the way, held 3 s, then to rest and held 2 s (issue #22's
    /// gastrocnemius recording).
    SlideHold,
    /// Repeated strong contractions: 0.6 s to 75–100 % of the up pose,
    /// a 3 s plateau, 0.6 s back to rest, 2 s at rest.
    Contractions,
}

/// One phantom sequence.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub name: String,
    pub params: SyntheticParams,
    pub motion: Motion,
}

impl Scenario {
    pub fn duration_s(&self) -> f64 {
        self.params.frames as f64 / self.params.fps
    }

    /// The pose script: the default calibration holds, then `motion`.
    pub fn script(&self) -> PoseFn {
        let p = &self.params;
        let base = default_script(p.seed, p.dof, self.duration_s());
        let dof = p.dof;
        let (lo, hi, qhi) = if dof == 2 {
            (-1.0, 0.0, 1.0)
        } else {
            (-1.0, 1.0, 0.0)
        };
        match self.motion {
            Motion::Mixed => base,
            Motion::Slow => Arc::new(move |t| {
                if t < FREE_MOTION_START_S {
                    return base(t);
                }
                let s = t - FREE_MOTION_START_S;
                let env = min_jerk(s / 2.0);
                let ph = std::f64::consts::TAU * 0.08 * s;
                let mid = (lo + hi) / 2.0;
                Pose {
                    p: mid + env * 0.45 * (hi - lo) * ph.sin(),
                    q: qhi / 2.0 * (1.0 - env * (0.7 * ph).cos()),
                }
            }),
            Motion::SlideHold | Motion::Contractions => {
                let mut rng = Rng::new(p.seed ^ 0x511D);
                let mut moves = vec![];
                let mut t = FREE_MOTION_START_S;
                let mut far = hi;
                while t < self.duration_s() + 2.0 {
                    let pose = |p| Pose { p, q: 0.0 };
                    if self.motion == Motion::SlideHold {
                        moves.push((t, 1.0, pose(far)));
                        moves.push((t + 5.0, 0.8, pose(far / 3.0)));
                        moves.push((t + 8.8, 0.6, pose(0.0)));
                        t += 11.4;
                        far = if far == hi { lo } else { hi };
                    } else {
                        moves.push((t, 0.6, pose(lo * (0.75 + 0.25 * rng.uniform()))));
                        moves.push((t + 3.6, 0.6, pose(0.0)));
                        t += 6.2;
                    }
                }
                let free = crate::frames::synthetic::HoldScript {
                    start: Pose::default(),
                    moves,
                };
                Arc::new(move |t| {
                    if t < FREE_MOTION_START_S {
                        base(t)
                    } else {
                        free.at(t)
                    }
                })
            }
            Motion::Fast => {
                let mut rng = Rng::new(p.seed ^ 0xFA57);
                let mut moves = vec![];
                let (mut t, mut from) = (FREE_MOTION_START_S, Pose::default());
                while t < self.duration_s() + 2.0 {
                    let to = Pose {
                        p: lo + (hi - lo) * rng.uniform(),
                        q: qhi * rng.uniform(),
                    };
                    let dur = 0.12 + 0.13 * rng.uniform();
                    moves.push((t, dur, from, to));
                    from = to;
                    t += dur + 0.1 + 0.4 * rng.uniform();
                }
                Arc::new(move |t| {
                    if t < FREE_MOTION_START_S {
                        return base(t);
                    }
                    let k = moves.partition_point(|m| m.0 <= t);
                    let Some(&(t0, dur, a, b)) = moves.get(k.wrapping_sub(1)) else {
                        return Pose::default();
                    };
                    let s = min_jerk((t - t0) / dur);
                    Pose {
                        p: a.p + (b.p - a.p) * s,
                        q: a.q + (b.q - a.q) * s,
                    }
                })
            }
        }
    }
}

/// Scanner-like conditions that make frame-to-frame tracking drift.
pub fn scanner_conditions() -> Conditions {
    Conditions {
        decorr: 0.3,
        oop: 0.3,
        gain: 0.15,
        clutter: 6.0,
        motion: 0.5,
        ..Conditions::default()
    }
}

/// A 2-minute scanner-like 1-DOF sequence (the drift test's).
pub fn scanner_scenario(seed: u64) -> Scenario {
    let mut params = SyntheticParams {
        seed,
        frames: 3600,
        noise: 18.0,
        ..SyntheticParams::default()
    };
    params.conditions = scanner_conditions();
    Scenario {
        name: format!("scanner 1-DOF 2 min seed {seed}"),
        params,
        motion: Motion::Mixed,
    }
}

/// Issue #22's first sequence: a 1-DOF phantom whose tissue slides 30–50 px
/// (amp 56: a full pose moves the tracked points 27–49 px, the median
/// about 38), held at the far end and partly undone, its speckle
/// decorrelating with the distance from rest (`oop` 0.7: at the far end
/// 70 % of it is another pattern, so the neutral frame no longer matches)
/// and while it moves, on the scanner-like noise and gain drift, with
/// strong clutter fixed to the probe (12 grey levels, twice the
/// scanner-like sequence's: it holds frame-to-frame LK back, so that a
/// tracker that loses its reference reads the slide short, as on the
/// recording).
pub fn slide_hold_scenario() -> Scenario {
    let mut params = SyntheticParams {
        seed: 1,
        frames: 1800,
        noise: 18.0,
        amp: 56.0,
        ..SyntheticParams::default()
    };
    params.conditions = Conditions {
        oop: 0.7,
        clutter: 12.0,
        ..scanner_conditions()
    };
    Scenario {
        name: "slide 30-50 px held, partial return 1 min".into(),
        params,
        motion: Motion::SlideHold,
    }
}

/// Issue #22's second sequence: repeated strong contractions (75–100 % of
/// the up pose, 24 px) whose speckle decorrelates so far (`oop` 0.85) that
/// on the plateau the neutral frame keeps few of its points.
pub fn contractions_scenario() -> Scenario {
    let mut params = SyntheticParams {
        seed: 1,
        frames: 1800,
        noise: 18.0,
        ..SyntheticParams::default()
    };
    params.conditions = Conditions {
        oop: 0.85,
        ..scanner_conditions()
    };
    Scenario {
        name: "strong contractions 1 min".into(),
        params,
        motion: Motion::Contractions,
    }
}

/// The sequences: `quick` is the short default set, else everything.
pub fn scenarios(quick: bool) -> Vec<Scenario> {
    let mk = |name: &str, noise: f64, c: Conditions, amp: f64, dof: u8, motion, secs: u64| {
        let mut params = SyntheticParams {
            seed: 1,
            frames: secs * 30,
            noise,
            amp,
            dof,
            ..SyntheticParams::default()
        };
        params.conditions = c;
        Scenario {
            name: name.to_string(),
            params,
            motion,
        }
    };
    let none = Conditions::default();
    let scan = scanner_conditions();
    if quick {
        return vec![
            scanner_scenario(1),
            slide_hold_scenario(),
            contractions_scenario(),
        ];
    }
    vec![
        slide_hold_scenario(),
        contractions_scenario(),
        mk("clean 1-DOF 2 min", 0.0, none, 24.0, 1, Motion::Mixed, 120),
        mk(
            "plain (noise 6) 1-DOF 2 min",
            6.0,
            none,
            24.0,
            1,
            Motion::Mixed,
            120,
        ),
        scanner_scenario(1),
        scanner_scenario(2),
        mk(
            "scanner 1-DOF slow 2 min",
            18.0,
            scan,
            24.0,
            1,
            Motion::Slow,
            120,
        ),
        mk(
            "scanner 1-DOF fast 2 min",
            18.0,
            scan,
            24.0,
            1,
            Motion::Fast,
            120,
        ),
        mk(
            "scanner 1-DOF small (4 px) 2 min",
            18.0,
            scan,
            4.0,
            1,
            Motion::Mixed,
            120,
        ),
        mk(
            "scanner 1-DOF large (40 px) 2 min",
            18.0,
            scan,
            40.0,
            1,
            Motion::Mixed,
            120,
        ),
        mk(
            "scanner 2-DOF 2 min",
            18.0,
            scan,
            24.0,
            2,
            Motion::Mixed,
            120,
        ),
        mk(
            "scanner 1-DOF 5 min",
            18.0,
            scan,
            24.0,
            1,
            Motion::Mixed,
            300,
        ),
    ]
}

/// One configuration's figures on one sequence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Figures {
    /// Mean absolute error (fraction of the screen), over both axes for 2-DOF.
    pub mae: f64,
    /// MAE over the last 10 % of the free motion minus over its first 10 %.
    pub drift: f64,
    /// Seconds at a bound while the ideal cursor was inside [0.05, 0.95].
    pub false_saturation_s: f64,
    /// Frames by which the cursor trails the ideal one.
    pub latency_frames: f64,
    /// Jitter: RMS of the cursor's change from one frame to the next while
    /// the ideal cursor holds still (what a smoothing filter removes),
    /// fraction of the screen.
    pub jitter: f64,
    /// Tracker time per frame, ms (selection and tracking, decode excluded).
    pub ms_per_frame: f64,
    /// Frames with a quality warning.
    pub warned_frames: usize,
    /// Mean absolute error while the ideal cursor holds still near a bound
    /// (within 0.15 of 0 or 1, for 1-DOF `cursor_y`; both axes for 2-DOF):
    /// the held extremes. NaN when the sequence has none.
    pub hold_extreme_mae: f64,
    /// Frames on which the anchored tracker fell back on frame-to-frame
    /// positions (0 for `paper`, which has no reference).
    pub fallback_frames: usize,
    /// Points in use, fewest over the free motion.
    pub min_points: usize,
}

/// Tracks `s` with `params` and scores it against the ideal cursor.
pub fn run_scenario(s: &Scenario, params: &TrackingParams) -> Result<Figures, TrackError> {
    let script = s.script();
    let src = SyntheticSource::with_script(s.params.clone(), script.clone());
    let phantom = src.phantom().clone();
    let mut frames = SyntheticFrames(src);
    let [n, u, d, r] = default_calibration_frames(s.params.fps);
    let second = if s.params.dof == 2 {
        SecondPose::Right(r)
    } else {
        SecondPose::Down(d)
    };
    let cal = CalibrationFrames {
        neutral: n,
        up: u,
        second,
    };
    let out = track_source(&mut frames, cal, params, None)?;
    let pts = out.selection.points.clone();
    let truth = |frame: u64| -> Vec<Point> {
        let pose = script(frame as f64 / s.params.fps);
        pts.iter()
            .map(|p| {
                let (x, y) = phantom.forward((p.x, p.y), pose);
                Point::new(x, y)
            })
            .collect()
    };
    let all = vec![true; pts.len()];
    let m = &params.mapping;
    // Ideal (y, x) per row.
    // A calibrated ideal mapping gives a cursor for every frame, all its
    // points in use: its points' spans are what it checked.
    let ideal: Vec<(f64, f64)> = if s.params.dof == 2 {
        let im = Mapping2::calibrate(&truth(n), &truth(u), &truth(r), &all, m)
            .map_err(TrackError::IdealCalibration)?;
        out.rows
            .iter()
            .map(|row| {
                let c = im
                    .cursor(&truth(row.frame), &all)
                    .expect("a calibrated mapping with every point in use");
                (c.cursor_y, c.cursor_x)
            })
            .collect()
    } else {
        let im = Mapping1::calibrate(&truth(n), &truth(u), &truth(d), &all, m)
            .map_err(TrackError::IdealCalibration)?;
        out.rows
            .iter()
            .map(|row| {
                let c = im
                    .cursor(&truth(row.frame), &all)
                    .expect("a calibrated mapping with every point in use");
                (c.cursor_y, 0.0)
            })
            .collect()
    };
    Ok(score(&out, &ideal, s.params.dof, s.params.fps))
}

/// Scores tracked rows against ideal `(y, x)` per row, over the free motion.
pub fn score(out: &TrackOutput, ideal: &[(f64, f64)], dof: u8, fps: f64) -> Figures {
    let start = out
        .rows
        .iter()
        .position(|r| r.t_s >= FREE_MOTION_START_S)
        .unwrap_or(0);
    let rows = &out.rows[start..];
    let ideal = &ideal[start..];
    let got: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| (r.cursor_y.unwrap_or(0.5), r.cursor_x.unwrap_or(0.0)))
        .collect();
    let err = |k: usize| -> f64 {
        let ey = (got[k].0 - ideal[k].0).abs();
        if dof == 2 {
            0.5 * (ey + (got[k].1 - ideal[k].1).abs())
        } else {
            ey
        }
    };
    let len = rows.len().max(1);
    let mean_err = |a: usize, b: usize| (a..b).map(err).sum::<f64>() / (b - a).max(1) as f64;
    let tenth = (len / 10).max(1);
    let mae = mean_err(0, len);
    let drift = mean_err(len - tenth, len) - mean_err(0, tenth);
    let at_bound = |v: f64| !(0.001..=0.999).contains(&v);
    let inside = |v: f64| (0.05..=0.95).contains(&v);
    let sat = (0..rows.len())
        .filter(|&k| {
            (at_bound(got[k].0) && inside(ideal[k].0))
                || (dof == 2 && at_bound(got[k].1) && inside(ideal[k].1))
        })
        .count();
    let holds: Vec<f64> = (2..rows.len())
        .filter(|&k| {
            (ideal[k].0 - ideal[k - 1].0).abs() < 1e-5
                && (ideal[k - 1].0 - ideal[k - 2].0).abs() < 1e-5
        })
        .map(|k| (got[k].0 - got[k - 1].0).powi(2))
        .collect();
    let jitter = (holds.iter().sum::<f64>() / holds.len().max(1) as f64).sqrt();
    let extreme = |v: f64| !(0.15..=0.85).contains(&v);
    let held_far: Vec<f64> = (2..rows.len())
        .filter(|&k| {
            (ideal[k].0 - ideal[k - 1].0).abs() < 1e-5
                && (ideal[k - 1].0 - ideal[k - 2].0).abs() < 1e-5
                && (extreme(ideal[k].0) || (dof == 2 && extreme(ideal[k].1)))
        })
        .map(err)
        .collect();
    let hold_extreme_mae = held_far.iter().sum::<f64>() / held_far.len() as f64;
    let latency_frames = lag_frames(
        &got.iter().map(|g| g.0).collect::<Vec<_>>(),
        &ideal.iter().map(|g| g.0).collect::<Vec<_>>(),
    );
    Figures {
        mae,
        drift,
        false_saturation_s: sat as f64 / fps,
        latency_frames,
        jitter,
        ms_per_frame: out.tracking_time.as_secs_f64() * 1e3 / out.frames().max(1) as f64,
        warned_frames: out.quality[start..]
            .iter()
            .filter(|q| q.warning.is_some())
            .count(),
        hold_extreme_mae,
        fallback_frames: out.stats[start..]
            .iter()
            .filter(|s| s.is_some_and(|s| s.fallback))
            .count(),
        min_points: rows.iter().map(|r| r.points_ok).min().unwrap_or(0),
    }
}

/// The shift `k` (frames, sub-frame by a parabola through the best three)
/// minimising the mean absolute difference between `got[t]` and
/// `ideal[t - k]`: how far `got` trails `ideal`.
pub fn lag_frames(got: &[f64], ideal: &[f64]) -> f64 {
    let cost = |k: i64| -> f64 {
        let (mut s, mut c) = (0.0, 0usize);
        let end = got.len().saturating_sub(10);
        for (t, g) in got.iter().enumerate().take(end).skip(10) {
            let j = t as i64 - k;
            if j >= 0 && (j as usize) < ideal.len() {
                s += (g - ideal[j as usize]).abs();
                c += 1;
            }
        }
        s / c.max(1) as f64
    };
    let ks: Vec<i64> = (-5..=8).collect();
    let costs: Vec<f64> = ks.iter().map(|k| cost(*k)).collect();
    let (bi, _) = costs
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .expect("costs");
    if bi == 0 || bi + 1 == costs.len() {
        return ks[bi] as f64;
    }
    let (a, b, c) = (costs[bi - 1], costs[bi], costs[bi + 1]);
    let den = a - 2.0 * b + c;
    let off = if den.abs() > 1e-15 {
        0.5 * (a - c) / den
    } else {
        0.0
    };
    ks[bi] as f64 + off.clamp(-0.5, 0.5)
}

/// The real isometric recording's figures for one configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RealFigures {
    /// Cursor at rest (frames 0–2), on the plateau (40–129), and after
    /// relaxation (165–196).
    pub rest: f64,
    pub plateau: f64,
    pub after: f64,
    /// How far from rest the cursor ends, as a fraction of the range used
    /// (|rest − after| / |rest − plateau|).
    pub residual: f64,
    /// Points in use, fewest over the clip, and the first frame with that
    /// few.
    pub min_points: usize,
    pub min_points_frame: u64,
    /// Frames from the end of rest to relaxation (3–164: the contraction,
    /// its plateau and its release), and of those the ones on which the
    /// anchored tracker fell back on frame-to-frame positions.
    pub contraction_frames: usize,
    pub contraction_fallback: usize,
    /// Forward–backward consistency: the median distance, px, between where
    /// the tracker ends each point and where LK puts it tracking the last
    /// frame directly from the first (the tissue returns to rest).
    pub fb_px: f64,
    pub ms_per_frame: f64,
}

/// The isometric clip's name in the data folder, and its B-mode region.
pub const ISOMETRIC_CLIP: &str = "drazan2019_mg_isometric_max_01_push_01.mp4";
pub const ISOMETRIC_ROI: &str = "210,43,727,578";

/// Tracks the real isometric recording (neutral at frame 0, up at frame 60
/// on the plateau, down = neutral) as `tests/track_real.rs` does.
pub fn run_isometric(dir: &Path, params: &TrackingParams) -> anyhow::Result<RealFigures> {
    let clip = dir.join(ISOMETRIC_CLIP);
    let uri = SourceUri::parse(&format!("video:{}", clip.display()))
        .map_err(|e| anyhow::anyhow!("{}: {}", clip.display(), e.why))?;
    let roi = Roi::parse(ISOMETRIC_ROI).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut src = open_working(&uri, Some(roi), 512, 512)?;
    let cal = CalibrationFrames {
        neutral: 0,
        up: 60,
        second: SecondPose::Down(0),
    };
    let out = track_source(&mut src, cal, params, None)?;
    let mean = |a: u64, b: u64| {
        let v: Vec<f64> = out
            .rows
            .iter()
            .filter(|r| r.frame >= a && r.frame < b)
            .filter_map(|r| r.cursor_y)
            .collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let (rest, plateau, after) = (mean(0, 3), mean(40, 130), mean(165, 197));
    // First and last frames, again, for the direct track.
    let mut src = open_working(&uri, Some(roi), 512, 512)?;
    let (mut first, mut last) = (None, None);
    loop {
        match src.next_event() {
            SourceEvent::Frame(f) => {
                if first.is_none() {
                    first = Some(f.image);
                } else {
                    last = Some(f.image);
                }
            }
            SourceEvent::End => break,
            SourceEvent::Fault(f) if f.kind == FaultKind::BadFrame => continue,
            SourceEvent::Fault(f) => anyhow::bail!("{}: {}", clip.display(), f.message),
        }
    }
    let (Some(first), Some(last)) = (first, last) else {
        anyhow::bail!("{}: fewer than two frames", clip.display());
    };
    let pts = &out.selection.points;
    let mut direct = LkTracker::new(&first, pts, &params.lk)?;
    let d = direct.track(&last)?.to_vec();
    let end = out.positions.last().expect("frames");
    let dists: Vec<f64> = (0..pts.len())
        .filter(|&i| direct.ok()[i])
        .map(|i| (d[i] - end[i]).norm())
        .collect();
    let fb_px = if dists.is_empty() {
        f64::NAN
    } else {
        quantile(&dists, 0.5)
    };
    let contraction = (0..out.rows.len()).filter(|&k| (3..165).contains(&out.rows[k].frame));
    Ok(RealFigures {
        fb_px,
        rest,
        plateau,
        after,
        residual: (rest - after).abs() / (rest - plateau).abs().max(1e-9),
        min_points: out.rows.iter().map(|r| r.points_ok).min().unwrap_or(0),
        min_points_frame: out
            .rows
            .iter()
            .min_by_key(|r| r.points_ok)
            .map_or(0, |r| r.frame),
        contraction_frames: contraction.clone().count(),
        contraction_fallback: contraction
            .filter(|&k| out.stats[k].is_some_and(|s| s.fallback))
            .count(),
        ms_per_frame: out.tracking_time.as_secs_f64() * 1e3 / out.frames().max(1) as f64,
    })
}

/// `RobustParams::multi_reference`: gives `t` the further references a
/// calibration's up and down poses would: the frames of `images` where a
/// first pass has the points furthest up and furthest down (mean vertical
/// displacement from `points`), with the positions and status it tracked
/// there.
fn add_extreme_references(
    t: &mut super::tracker::PointTracker,
    first: &opencv::core::Mat,
    images: &[opencv::core::Mat],
    points: &[Point],
    params: &TrackingParams,
) -> anyhow::Result<()> {
    let mut pass = super::tracker::PointTracker::new(first, points, params)?;
    let mut seen: Vec<(f64, Vec<Point>, Vec<bool>)> = Vec::with_capacity(images.len());
    for img in images {
        pass.track(img)?;
        let dy: Vec<f64> = (0..points.len())
            .filter(|&i| pass.ok()[i])
            .map(|i| pass.positions()[i].y - points[i].y)
            .collect();
        let mean = dy.iter().sum::<f64>() / dy.len().max(1) as f64;
        seen.push((mean, pass.positions().to_vec(), pass.ok().to_vec()));
    }
    let by = |f: fn(f64, f64) -> bool| {
        (0..seen.len()).reduce(|a, b| if f(seen[b].0, seen[a].0) { b } else { a })
    };
    let picks = [by(|a, b| a > b), by(|a, b| a < b)];
    for k in picks.into_iter().flatten() {
        t.add_reference(&images[k], &seen[k].1, &seen[k].2)?;
    }
    Ok(())
}

/// Per-frame cost of tracking one frame as a live session does (pyramid
/// build and tracking, one thread, no pipelining) at `params`' working size:
/// (median, 95th percentile) ms over `frames` phantom frames of `s`.
pub fn per_frame_cost_ms(
    s: &Scenario,
    params: &TrackingParams,
    frames: usize,
) -> anyhow::Result<(f64, f64)> {
    use super::select::select_points;
    use super::tracker::PointTracker;
    use opencv::prelude::MatTraitConst;
    let mut src = SyntheticFrames(SyntheticSource::with_script(s.params.clone(), s.script()));
    let mut images = Vec::with_capacity(frames + 1);
    while images.len() <= frames {
        match src.next_event() {
            SourceEvent::Frame(f) => images.push(f.image),
            _ => break,
        }
    }
    let first = images.first().ok_or_else(|| anyhow::anyhow!("no frames"))?;
    let sel = select_points(first, first.cols(), first.rows(), &params.select)?;
    let mut t = PointTracker::new(first, &sel.points, params)?;
    if params.robust.multi_reference {
        add_extreme_references(&mut t, first, &images[1..], &sel.points, params)?;
    }
    let mut ms: Vec<f64> = Vec::with_capacity(frames);
    for img in &images[1..] {
        let t0 = std::time::Instant::now();
        t.track(img)?;
        ms.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    anyhow::ensure!(!ms.is_empty(), "too few frames");
    Ok((quantile(&ms, 0.5), quantile(&ms, 0.95)))
}
