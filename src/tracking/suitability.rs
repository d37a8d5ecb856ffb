//! Is this placement any good? A readout of what the seed paper's §III says
//! a placement needs, from the image and the participant's trial movements,
//! before a calibration is spent (issue 20): enough trackable features,
//! features that move far enough against the tracker's jitter, moving
//! together, not sliding, and for 2-DOF two motions told apart. Summed up
//! as a verdict (good / marginal / poor) with the one reason that matters
//! most.
//!
//! [`assess`] is pure: it takes an [`Observation`] (per frame, each point's
//! position and whether it passed the forward–backward check against the
//! reference frame) and returns the figures and the verdict; every threshold
//! is a named field of [`SuitabilityParams`]. [`Probe`] is the OpenCV side:
//! it selects points on a first frame (§III-B), measures their corner
//! quality, and tracks them frame to frame with the paper's Lucas–Kanade,
//! checking each step backwards (the forward–backward check with the
//! `anchored` tracker's tolerance), collecting the observation. Sliding is
//! judged on positions: a point that slid along the fascia does not come
//! back with the others when the tissue returns to rest (what the anchored
//! tracker's check against its reference frame catches, without taking a
//! real muscle's change of look under a strong contraction for sliding).
//! It is not the session's tracker and changes nothing the cursor depends
//! on.

use std::borrow::Borrow;
use std::collections::VecDeque;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};

use nalgebra::{DMatrix, SymmetricEigen};
use opencv::core::{Mat, Point2f, Size, TermCriteria, TermCriteria_Type, Vector};
use opencv::prelude::*;
use opencv::video::calc_optical_flow_pyr_lk;
use serde::{Deserialize, Serialize};

use super::lk::LkTracker;
use super::mapping::Point;
use super::params::LkParams;
use super::params::TrackingParams;
use super::robust::quantile;
use super::select::{select_points, SelectError};

/// The verdict's thresholds. Each figure is poor below (above, for the
/// sliding share) its `poor` threshold, good at or past its `good` one,
/// marginal between. Calibrated on 75 phantom placements against the
/// trial error that follows (`tracking::suitability_study`, README
/// "`smg suitability`"): from the first hand-set values, `points_good`
/// 15 → 12, `amplitude_poor_px` 2 → 1.2, `amplitude_good_px` 5 → 3,
/// `coherence_poor` 0.6 → 0.5; the sliding and separability thresholds
/// are not calibrated (the phantom has no sliding; the study is 1-DOF).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuitabilityParams {
    /// A point is trackable when it passes the frame-to-frame
    /// forward–backward check on at least this share of the frames.
    pub trackable_pass: f64,
    /// Trackable points: poor below, good at or above.
    pub points_poor: usize,
    pub points_good: usize,
    /// Median corner quality (grey levels per px along the weakest
    /// direction): poor below, good at or above.
    pub corner_poor: f64,
    pub corner_good: f64,
    /// The tissue is far from rest when the points' median displacement is
    /// above half its 95th percentile and above this, px.
    pub far_px: f64,
    /// A trackable point slid when, back near rest after being far, it is
    /// further than this from where the others say (px), or than this
    /// share of the far displacement, whichever is larger.
    pub slide_px: f64,
    pub slide_frac: f64,
    /// Share of trackable points that slide: poor above, good at or below.
    pub sliding_poor: f64,
    pub sliding_good: f64,
    /// Median motion amplitude (px, 5th to 95th percentile along the
    /// motion): poor below, good at or above.
    pub amplitude_poor_px: f64,
    pub amplitude_good_px: f64,
    /// Amplitude over jitter: poor below, good at or above.
    pub snr_poor: f64,
    pub snr_good: f64,
    /// Share of the points' displacement variance the common motion (one
    /// component for 1-DOF, two for 2-DOF) explains: poor below, good at or
    /// above.
    pub coherence_poor: f64,
    pub coherence_good: f64,
    /// 2-DOF: the second motion's size against the first's (square root of
    /// the ratio of the common motion's second to first variance, the
    /// noise floor taken off): poor below, good at or above.
    pub separability_poor: f64,
    pub separability_good: f64,
}

impl Default for SuitabilityParams {
    fn default() -> Self {
        Self {
            trackable_pass: 0.8,
            points_poor: 8,
            points_good: 12,
            corner_poor: 2.0,
            corner_good: 4.0,
            far_px: 2.0,
            slide_px: 1.5,
            slide_frac: 0.25,
            sliding_poor: 0.5,
            sliding_good: 0.25,
            amplitude_poor_px: 1.2,
            amplitude_good_px: 3.0,
            snr_poor: 10.0,
            snr_good: 30.0,
            coherence_poor: 0.5,
            coherence_good: 0.85,
            separability_poor: 0.15,
            separability_good: 0.35,
        }
    }
}

impl SuitabilityParams {
    /// The thresholds as first set by hand, before issue 20's study
    /// (`suitability_study`) calibrated the defaults: the baseline the
    /// study's figures are set against, and what the verdict's unit tests
    /// were written for.
    pub fn hand_set() -> Self {
        Self {
            points_good: 15,
            amplitude_poor_px: 2.0,
            amplitude_good_px: 5.0,
            coherence_poor: 0.6,
            ..Self::default()
        }
    }
}

/// The verdict, worst last.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Good,
    Marginal,
    Poor,
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Verdict::Good => "good",
            Verdict::Marginal => "marginal",
            Verdict::Poor => "poor",
        })
    }
}

/// What the verdict rests on, most important first: the reason given is
/// the first figure at the verdict's level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reason {
    Features,
    Sliding,
    Motion,
    Coherence,
    Separability,
}

impl Reason {
    /// What the investigator is told to do.
    pub fn advice(self) -> &'static str {
        match self {
            Reason::Features => "too few features: move the probe",
            Reason::Sliding => "points slide along the fascia: tilt or move the probe",
            Reason::Motion => "motion too small: ask for a larger motion or move along the muscle",
            Reason::Coherence => {
                "points do not move together: move the probe onto the moving muscle"
            }
            Reason::Separability => "the two motions look alike: move the probe where they differ",
        }
    }
}

/// One frame's points: position (px) and whether each was tracked into
/// this frame consistently (found, and its backward track to the previous
/// frame lands within the tracker's forward–backward tolerance).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FramePoints {
    pub positions: Vec<Point>,
    pub consistent: Vec<bool>,
}

/// What the readout is computed from.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Observation {
    /// 1 or 2: how many motions the participant makes.
    pub dof: u8,
    /// The points on the reference frame.
    pub reference: Vec<Point>,
    /// Per point, its corner quality on the reference frame (grey levels
    /// per px along the weakest gradient direction).
    pub corner_quality: Vec<f64>,
    /// The frames after the reference, in order.
    pub frames: Vec<FramePoints>,
}

/// The readout's figures and verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Readout {
    pub frames: usize,
    pub points_selected: usize,
    pub points_trackable: usize,
    /// Median corner quality of the selected points.
    pub corner_quality: f64,
    /// Median amplitude of the common motion, px.
    pub amplitude_px: f64,
    /// Median jitter along the motion, px (standard deviation, from second
    /// differences, so slow motion does not count as jitter).
    pub jitter_px: f64,
    /// `amplitude_px / jitter_px`.
    pub snr: f64,
    pub coherence: f64,
    /// Share of the trackable points that did not come back with the
    /// others when the tissue returned to rest (0 when it never did).
    pub sliding_share: f64,
    /// 2-DOF only.
    pub separability: Option<f64>,
    pub verdict: Verdict,
    /// `None` when good.
    pub reason: Option<Reason>,
}

impl Readout {
    /// The reason's advice, or "" when good.
    pub fn advice(&self) -> &'static str {
        self.reason.map_or("", Reason::advice)
    }

    /// `key=value` figures on one line, as `smg suitability` prints them
    /// and the events log them.
    pub fn figures_line(&self) -> String {
        let mut s = format!(
            "frames={} points={} trackable={} corner_quality={:.2} amplitude_px={:.2} \
             jitter_px={:.3} snr={:.1} coherence={:.3} sliding={:.3}",
            self.frames,
            self.points_selected,
            self.points_trackable,
            self.corner_quality,
            self.amplitude_px,
            self.jitter_px,
            self.snr,
            self.coherence,
            self.sliding_share
        );
        if let Some(sep) = self.separability {
            s.push_str(&format!(" separability={sep:.3}"));
        }
        s
    }

    /// `verdict=... reason="..."`.
    pub fn verdict_line(&self) -> String {
        format!("verdict={} reason=\"{}\"", self.verdict, self.advice())
    }
}

/// Level of a figure that is better when larger.
fn level_up(x: f64, poor: f64, good: f64) -> Verdict {
    if x.is_nan() || x < poor {
        Verdict::Poor
    } else if x >= good {
        Verdict::Good
    } else {
        Verdict::Marginal
    }
}

fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        quantile(v, 0.5)
    }
}

/// Robust standard deviation of white noise from its second differences.
fn jitter_of(series: &[f64]) -> Option<f64> {
    if series.len() < 5 {
        return None;
    }
    let dd: Vec<f64> = series
        .windows(3)
        .map(|w| w[2] - 2.0 * w[1] + w[0])
        .collect();
    let m = median(&dd);
    let mad = median(&dd.iter().map(|d| (d - m).abs()).collect::<Vec<_>>());
    Some(1.4826 * mad / 6f64.sqrt())
}

/// The readout of `obs` (pure).
pub fn assess(obs: &Observation, p: &SuitabilityParams) -> Readout {
    assess_frames(obs.dof, &obs.reference, &obs.corner_quality, &obs.frames, p)
}

/// [`assess`] on an observation's parts, the frames owned or shared (the
/// live readout's window holds them behind `Arc`s so that a snapshot of it
/// costs a few microseconds, not a copy).
fn assess_frames<F: Borrow<FramePoints>>(
    dof: u8,
    reference: &[Point],
    corner_quality: &[f64],
    frames: &[F],
    p: &SuitabilityParams,
) -> Readout {
    let n = reference.len();
    let t = frames.len();
    let corner_quality = median(corner_quality);
    let disp = |f: &FramePoints, i: usize| f.positions[i] - reference[i];
    // How far the tissue is from rest on each frame: the median over the
    // points of their displacement from the reference.
    let moved: Vec<f64> = frames
        .iter()
        .map(Borrow::borrow)
        .map(|f: &FramePoints| median(&(0..n).map(|i| disp(f, i).norm()).collect::<Vec<_>>()))
        .collect();
    let far = if moved.is_empty() {
        0.0
    } else {
        quantile(&moved, 0.95)
    };
    let pass_rate = |i: usize| -> f64 {
        if t == 0 {
            return 1.0;
        }
        frames
            .iter()
            .map(Borrow::borrow)
            .filter(|f| f.consistent[i])
            .count() as f64
            / t as f64
    };
    let trackable: Vec<usize> = (0..n)
        .filter(|&i| pass_rate(i) >= p.trackable_pass)
        .collect();
    // Sliding: back near rest after the tissue was far from it, a point
    // that slid is not back with the others.
    let first_far = (0..t).find(|&k| moved[k] > 0.5 * far && moved[k] > p.far_px);
    let back: Vec<usize> = first_far.map_or(Vec::new(), |k0| {
        (k0..t)
            .filter(|&k| moved[k] <= 0.2 * far || moved[k] <= 1.0)
            .collect()
    });
    let sliding = if back.is_empty() {
        0
    } else {
        let tol = p.slide_px.max(p.slide_frac * far);
        let residual: Vec<Vec<f64>> = back
            .iter()
            .map(|&k| {
                let f = frames[k].borrow();
                let ds: Vec<Point> = trackable.iter().map(|&i| disp(f, i)).collect();
                let mx = median(&ds.iter().map(|d| d.x).collect::<Vec<_>>());
                let my = median(&ds.iter().map(|d| d.y).collect::<Vec<_>>());
                ds.iter().map(|d| (d - Point::new(mx, my)).norm()).collect()
            })
            .collect();
        (0..trackable.len())
            .filter(|&c| median(&residual.iter().map(|r| r[c]).collect::<Vec<_>>()) > tol)
            .count()
    };
    let sliding_share = if trackable.is_empty() {
        0.0
    } else {
        sliding as f64 / trackable.len() as f64
    };
    // The common motion: principal components over time of the trackable
    // points' displacements (a frame's row: every point's dx, dy).
    let k = trackable.len();
    let (mut amplitude_px, mut jitter_px, mut coherence, mut separability) =
        (0.0, f64::INFINITY, 0.0, None);
    if k >= 1 && t >= 5 {
        let mut x = DMatrix::<f64>::zeros(t, 2 * k);
        for (r, f) in frames.iter().map(Borrow::borrow).enumerate() {
            for (c, &i) in trackable.iter().enumerate() {
                let d = disp(f, i);
                x[(r, 2 * c)] = d.x;
                x[(r, 2 * c + 1)] = d.y;
            }
        }
        for c in 0..2 * k {
            let mean = x.column(c).mean();
            x.column_mut(c).add_scalar_mut(-mean);
        }
        let cov = x.transpose() * &x / t as f64;
        let eig = SymmetricEigen::new(cov);
        let mut order: Vec<usize> = (0..2 * k).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let lam = |j: usize| order.get(j).map_or(0.0, |&o| eig.eigenvalues[o].max(0.0));
        let total: f64 = (0..2 * k).map(lam).sum();
        let comps = if dof == 2 { 2 } else { 1 };
        coherence = if total > 0.0 {
            (0..comps).map(lam).sum::<f64>() / total
        } else {
            0.0
        };
        if dof == 2 && lam(0) > 0.0 {
            separability = Some(((lam(1) - lam(2)).max(0.0) / lam(0)).sqrt());
        }
        let v = eig.eigenvectors.column(order[0]).clone_owned();
        let score: Vec<f64> = (0..t).map(|r| x.row(r).dot(&v.transpose())).collect();
        let range = quantile(&score, 0.95) - quantile(&score, 0.05);
        let mut amps = Vec::with_capacity(k);
        let mut jits = Vec::with_capacity(k);
        for (c, &i) in trackable.iter().enumerate() {
            let u = Point::new(v[2 * c], v[2 * c + 1]);
            let len = u.norm();
            amps.push(len * range);
            // Jitter along the point's own motion direction (or x when it
            // does not move).
            let dir = if len > 1e-12 {
                u / len
            } else {
                Point::new(1.0, 0.0)
            };
            let along: Vec<f64> = frames
                .iter()
                .map(|f| f.borrow().positions[i].dot(&dir))
                .collect();
            if let Some(j) = jitter_of(&along) {
                jits.push(j);
            }
        }
        amplitude_px = median(&amps);
        if !jits.is_empty() {
            jitter_px = median(&jits);
        }
    }
    // A floor: positions are not better than a thousandth of a pixel.
    let snr = if jitter_px.is_finite() {
        amplitude_px / jitter_px.max(1e-3)
    } else {
        0.0
    };
    let (verdict, reason) = judge(
        k,
        corner_quality,
        sliding_share,
        amplitude_px,
        snr,
        coherence,
        separability,
        p,
    );
    Readout {
        frames: t,
        points_selected: n,
        points_trackable: k,
        corner_quality,
        amplitude_px,
        jitter_px: if jitter_px.is_finite() {
            jitter_px
        } else {
            0.0
        },
        snr,
        coherence,
        sliding_share,
        separability,
        verdict,
        reason,
    }
}

/// The verdict and its reason from the figures (the first at the
/// verdict's level, in the order features, sliding, motion, coherence,
/// separability).
#[allow(clippy::too_many_arguments)]
fn judge(
    k: usize,
    corner_quality: f64,
    sliding_share: f64,
    amplitude_px: f64,
    snr: f64,
    coherence: f64,
    separability: Option<f64>,
    p: &SuitabilityParams,
) -> (Verdict, Option<Reason>) {
    let levels = [
        (
            Reason::Features,
            level_up(k as f64, p.points_poor as f64, p.points_good as f64).max(level_up(
                corner_quality,
                p.corner_poor,
                p.corner_good,
            )),
        ),
        (
            Reason::Sliding,
            level_up(-sliding_share, -p.sliding_poor, -p.sliding_good),
        ),
        (
            Reason::Motion,
            level_up(amplitude_px, p.amplitude_poor_px, p.amplitude_good_px)
                .max(level_up(snr, p.snr_poor, p.snr_good)),
        ),
        (
            Reason::Coherence,
            level_up(coherence, p.coherence_poor, p.coherence_good),
        ),
        (
            Reason::Separability,
            separability.map_or(Verdict::Good, |s| {
                level_up(s, p.separability_poor, p.separability_good)
            }),
        ),
    ];
    let verdict = levels.iter().map(|l| l.1).max().unwrap_or(Verdict::Good);
    let reason = (verdict != Verdict::Good)
        .then(|| levels.iter().find(|l| l.1 == verdict).map(|l| l.0))
        .flatten();
    (verdict, reason)
}

/// `r` judged again with other thresholds (its figures are kept).
pub fn rejudge(r: &Readout, p: &SuitabilityParams) -> Readout {
    let (verdict, reason) = judge(
        r.points_trackable,
        r.corner_quality,
        r.sliding_share,
        r.amplitude_px,
        r.snr,
        r.coherence,
        r.separability,
        p,
    );
    Readout {
        verdict,
        reason,
        ..r.clone()
    }
}

/// The readout of a placement with no usable points at all.
pub fn no_features(frames: usize) -> Readout {
    Readout {
        frames,
        points_selected: 0,
        points_trackable: 0,
        corner_quality: 0.0,
        amplitude_px: 0.0,
        jitter_px: 0.0,
        snr: 0.0,
        coherence: 0.0,
        sliding_share: 0.0,
        separability: None,
        verdict: Verdict::Poor,
        reason: Some(Reason::Features),
    }
}

/// The readout kept up to date while a session runs (issue 20): fed each
/// frame's point positions and status by the live tracker (the session's
/// own points, so no tracking of its own), it keeps the newest `window`
/// frames and assesses them every `every` frames once `min_frames` are in.
/// The reference points and their corner quality come from whoever
/// selected them.
///
/// Where the assessment runs: on the caller's thread (synchronous, the
/// default: the readout after each frame is a pure function of the frames,
/// what the simulated UI backend and the tests use), or, [`with_worker`]
/// (the live tracker), on an [`AssessWorker`] thread, so that the tracking
/// thread only stores the frame (an `Arc`) and, every `every` frames,
/// hands the worker a snapshot of the window (a vector of `Arc`s, a few
/// microseconds); the newest finished readout is taken in at the next
/// push. Then which frame a displayed readout is over depends on timing;
/// what is logged ([`readout_now`]) never does.
///
/// [`with_worker`]: LiveReadout::with_worker
/// [`readout_now`]: LiveReadout::readout_now
#[derive(Debug)]
pub struct LiveReadout {
    head: Arc<Head>,
    frames: VecDeque<Arc<FramePoints>>,
    window: usize,
    every: usize,
    min_frames: usize,
    since: usize,
    /// Frames pushed since the start.
    pushed: u64,
    params: SuitabilityParams,
    readout: Option<Readout>,
    worker: Option<(mpsc::Sender<Job>, Arc<Slot>)>,
    /// `pushed` at the newest snapshot handed to the worker, and at the
    /// window of the readout held.
    submitted: u64,
    held_at: u64,
}

/// What does not change between a live readout's frames.
#[derive(Debug, Clone, PartialEq)]
struct Head {
    dof: u8,
    reference: Vec<Point>,
    corner_quality: Vec<f64>,
}

/// Where a worker puts a live readout's newest assessment: (the pushed
/// count its window ended at, the readout).
type Slot = Mutex<Option<(u64, Readout)>>;

/// One window to assess.
struct Job {
    head: Arc<Head>,
    frames: Vec<Arc<FramePoints>>,
    params: SuitabilityParams,
    at: u64,
    slot: Arc<Slot>,
}

/// The worker thread's nice value (lower priority than the tracking
/// thread's 0).
const WORKER_NICE: i32 = 10;

/// A thread that assesses live readouts' windows off the tracking thread
/// (see [`LiveReadout`]). When it falls behind it skips to the newest
/// window. It ends when the last handle (and every readout using it) is
/// dropped.
#[derive(Debug, Clone)]
pub struct AssessWorker {
    tx: mpsc::Sender<Job>,
}

impl AssessWorker {
    pub fn spawn() -> std::io::Result<AssessWorker> {
        let (tx, rx) = mpsc::channel::<Job>();
        std::thread::Builder::new()
            .name("smg-suitability".into())
            .spawn(move || {
                // Below the tracking thread: on a busy machine a woken
                // worker at the same priority preempts the thread that
                // woke it (measured: the hand-over frame's median 3.9 ms
                // on the loaded 2-core machine, the assessment's own time).
                // Linux applies this to the calling thread only.
                #[cfg(target_os = "linux")]
                // SAFETY: setpriority has no memory effects; a failure
                // leaves the priority as it was.
                unsafe {
                    libc::setpriority(libc::PRIO_PROCESS, 0, WORKER_NICE);
                }
                while let Ok(mut job) = rx.recv() {
                    while let Ok(newer) = rx.try_recv() {
                        job = newer;
                    }
                    let r = assess_frames(
                        job.head.dof,
                        &job.head.reference,
                        &job.head.corner_quality,
                        &job.frames,
                        &job.params,
                    );
                    if let Ok(mut slot) = job.slot.lock() {
                        if slot.as_ref().is_none_or(|(at, _)| *at < job.at) {
                            *slot = Some((job.at, r));
                        }
                    }
                }
            })?;
        Ok(AssessWorker { tx })
    }
}

/// A copy with the same frames and readout; with a worker, its own slot
/// (it takes in only what is assessed for it from its next hand-over).
impl Clone for LiveReadout {
    fn clone(&self) -> Self {
        LiveReadout {
            head: self.head.clone(),
            frames: self.frames.clone(),
            window: self.window,
            every: self.every,
            min_frames: self.min_frames,
            since: self.since,
            pushed: self.pushed,
            params: self.params.clone(),
            readout: self.readout.clone(),
            worker: self
                .worker
                .as_ref()
                .map(|(tx, _)| (tx.clone(), Arc::new(Mutex::new(None)))),
            submitted: 0,
            held_at: 0,
        }
    }
}

impl LiveReadout {
    /// The newest 15 s at 30 Hz, assessed twice a second once 2 s are in.
    pub const WINDOW: usize = 450;
    pub const EVERY: usize = 15;
    pub const MIN_FRAMES: usize = 60;

    /// Starts on points just selected (`reference`, with their corner
    /// quality) for a participant making `dof` motions.
    pub fn new(
        reference: Vec<Point>,
        corner_quality: Vec<f64>,
        dof: u8,
        params: SuitabilityParams,
    ) -> LiveReadout {
        LiveReadout {
            head: Arc::new(Head {
                dof,
                reference,
                corner_quality,
            }),
            frames: VecDeque::new(),
            window: Self::WINDOW,
            every: Self::EVERY,
            min_frames: Self::MIN_FRAMES,
            since: 0,
            pushed: 0,
            params,
            readout: None,
            worker: None,
            submitted: 0,
            held_at: 0,
        }
    }

    /// Other window, cadence and warm-up (frames).
    pub fn with_cadence(mut self, window: usize, every: usize, min_frames: usize) -> Self {
        self.window = window.max(5);
        self.every = every.max(1);
        self.min_frames = min_frames.clamp(5, self.window);
        self
    }

    /// Assessed on `worker`'s thread instead of the caller's.
    pub fn with_worker(mut self, worker: &AssessWorker) -> Self {
        self.worker = Some((worker.tx.clone(), Arc::new(Mutex::new(None))));
        self
    }

    /// One frame's positions and status (per reference point, in order);
    /// true when the readout changed on it (assessed again, or, with a
    /// worker, a newer assessment taken in).
    pub fn push(&mut self, positions: &[Point], ok: &[bool]) -> bool {
        let n = self.head.reference.len();
        if positions.len() != n || ok.len() != n {
            return false;
        }
        if self.frames.len() == self.window {
            self.frames.pop_front();
        }
        self.frames.push_back(Arc::new(FramePoints {
            positions: positions.to_vec(),
            consistent: ok.to_vec(),
        }));
        self.pushed += 1;
        self.since += 1;
        let due = self.frames.len() >= self.min_frames && self.since >= self.every;
        if due {
            self.since = 0;
        }
        match &self.worker {
            None => {
                if due {
                    self.readout = Some(assess_frames(
                        self.head.dof,
                        &self.head.reference,
                        &self.head.corner_quality,
                        self.frames.make_contiguous(),
                        &self.params,
                    ));
                }
                due
            }
            Some((tx, slot)) => {
                if due {
                    let job = Job {
                        head: self.head.clone(),
                        frames: self.frames.iter().cloned().collect(),
                        params: self.params.clone(),
                        at: self.pushed,
                        slot: slot.clone(),
                    };
                    if tx.send(job).is_ok() {
                        self.submitted = self.pushed;
                    }
                }
                self.take_finished()
            }
        }
    }

    /// Takes in the worker's newest assessment, if newer than the one held.
    fn take_finished(&mut self) -> bool {
        let Some((_, slot)) = &self.worker else {
            return false;
        };
        // Never wait for the worker: when it holds the lock, next frame.
        let Ok(mut s) = slot.try_lock() else {
            return false;
        };
        match s.take() {
            Some((at, r)) => {
                self.readout = Some(r);
                self.held_at = at;
                true
            }
            None => false,
        }
    }

    /// Waits (up to `timeout`) until the worker has assessed the newest
    /// window handed to it and takes that readout in; true when it did (or
    /// there is no worker). For tests and tools that want the worker's
    /// result for a given frame.
    pub fn wait_worker(&mut self, timeout: std::time::Duration) -> bool {
        let Some((_, slot)) = &self.worker else {
            return true;
        };
        let slot = slot.clone();
        let until = std::time::Instant::now() + timeout;
        loop {
            if self.held_at >= self.submitted {
                return true;
            }
            if let Ok(mut s) = slot.lock() {
                if let Some((at, r)) = s.take() {
                    self.readout = Some(r);
                    self.held_at = at;
                    continue;
                }
            }
            if std::time::Instant::now() >= until {
                return false;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }

    /// The newest readout (`None` until `min_frames` frames are in).
    pub fn readout(&self) -> Option<&Readout> {
        self.readout.as_ref()
    }

    /// The readout of the window assessed now, on the caller's thread
    /// (what a calibration attempt logs): with at least 5 frames, so a
    /// short attempt still gets its figures; `None` with fewer.
    pub fn readout_now(&self) -> Option<Readout> {
        (self.frames.len() >= 5).then(|| {
            let frames: Vec<&FramePoints> = self.frames.iter().map(|f| &**f).collect();
            assess_frames(
                self.head.dof,
                &self.head.reference,
                &self.head.corner_quality,
                &frames,
                &self.params,
            )
        })
    }

    pub fn frames(&self) -> usize {
        self.frames.len()
    }

    pub fn dof(&self) -> u8 {
        self.head.dof
    }
}

/// Corner quality (grey levels per px along the weakest gradient
/// direction, over a 7x7 block) of `image` at `points`: OpenCV's
/// `cornerMinEigenVal` undone of its normalisation (3x3 Sobel, 8-bit).
pub fn corner_quality(image: &Mat, points: &[Point]) -> opencv::Result<Vec<f64>> {
    let mut eig = Mat::default();
    opencv::imgproc::corner_min_eigen_val(image, &mut eig, 7, 3, opencv::core::BORDER_DEFAULT)?;
    let (w, h) = (eig.cols(), eig.rows());
    points
        .iter()
        .map(|q| {
            let x = (q.x.round() as i32).clamp(0, w - 1);
            let y = (q.y.round() as i32).clamp(0, h - 1);
            Ok((*eig.at_2d::<f32>(y, x)? as f64).max(0.0).sqrt() * 127.5)
        })
        .collect()
}

/// Collects an [`Observation`] from frames: points selected on the first,
/// tracked frame to frame by the paper's Lucas–Kanade, each frame checked
/// backwards to the one before; the newest `max_frames` kept.
pub struct Probe {
    tracker: LkTracker,
    lk: LkParams,
    fb_max_px: f64,
    previous: Mat,
    dof: u8,
    reference: Vec<Point>,
    corner_quality: Vec<f64>,
    frames: VecDeque<FramePoints>,
    max_frames: usize,
}

impl Probe {
    /// Selects points on `first` (the tracking parameters' selection and
    /// LK settings, and the anchored tracker's forward–backward tolerance)
    /// and starts tracking them.
    pub fn start(
        first: &Mat,
        params: &TrackingParams,
        dof: u8,
        max_frames: usize,
    ) -> Result<Probe, SelectError> {
        let sel = select_points(first, first.cols(), first.rows(), &params.select)?;
        let tracker = LkTracker::new(first, &sel.points, &params.lk)?;
        Ok(Probe {
            tracker,
            lk: params.lk.clone(),
            fb_max_px: params.robust.fb_max_px,
            previous: first.try_clone()?,
            dof,
            corner_quality: corner_quality(first, &sel.points)?,
            reference: sel.points,
            frames: VecDeque::new(),
            max_frames: max_frames.max(5),
        })
    }

    /// Tracks the next frame.
    pub fn frame(&mut self, image: &Mat) -> opencv::Result<()> {
        let before: Vector<Point2f> = self
            .tracker
            .positions()
            .iter()
            .map(|p| Point2f::new(p.x as f32, p.y as f32))
            .collect();
        let positions = self.tracker.track(image)?.to_vec();
        let now: Vector<Point2f> = positions
            .iter()
            .map(|p| Point2f::new(p.x as f32, p.y as f32))
            .collect();
        let (mut back, mut status, mut err) = (
            Vector::<Point2f>::new(),
            Vector::<u8>::new(),
            Vector::<f32>::new(),
        );
        let w = Size::new(self.lk.win_size, self.lk.win_size);
        let criteria = TermCriteria::new(
            TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
            self.lk.max_iterations,
            self.lk.epsilon,
        )?;
        calc_optical_flow_pyr_lk(
            image,
            &self.previous,
            &now,
            &mut back,
            &mut status,
            &mut err,
            w,
            self.lk.max_level,
            criteria,
            0,
            self.lk.min_eig_threshold,
        )?;
        let consistent = (0..positions.len())
            .map(|i| {
                let (b, a) = (back.get(i).ok(), before.get(i).ok());
                self.tracker.ok()[i]
                    && status.get(i).is_ok_and(|s| s != 0)
                    && match (b, a) {
                        (Some(b), Some(a)) => {
                            (((b.x - a.x).powi(2) + (b.y - a.y).powi(2)) as f64).sqrt()
                                <= self.fb_max_px
                        }
                        _ => false,
                    }
            })
            .collect();
        image.copy_to(&mut self.previous)?;
        if self.frames.len() == self.max_frames {
            self.frames.pop_front();
        }
        self.frames.push_back(FramePoints {
            positions,
            consistent,
        });
        Ok(())
    }

    pub fn frames(&self) -> usize {
        self.frames.len()
    }

    pub fn observation(&self) -> Observation {
        Observation {
            dof: self.dof,
            reference: self.reference.clone(),
            corner_quality: self.corner_quality.clone(),
            frames: self.frames.iter().cloned().collect(),
        }
    }

    pub fn readout(&self, p: &SuitabilityParams) -> Readout {
        assess(&self.observation(), p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // The verdict's logic is tested on `SuitabilityParams::hand_set`, the
    // thresholds these tests were written for, not on the calibrated ones.

    /// A deterministic noise source for the tests' jitter.
    struct Lcg(u64);
    impl Lcg {
        fn noise(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            // Sum of uniforms: roughly normal, sd about 1.
            let u = |s: u64| (s >> 11) as f64 / (1u64 << 53) as f64;
            let a = u(self.0);
            let b = u(self.0.rotate_left(21));
            let c = u(self.0.rotate_left(42));
            (a + b + c - 1.5) * 2.0
        }
    }

    /// `n` points on a grid, `t` frames; point `i` at frame `k` is moved by
    /// `motion(i, k)` plus noise of sd `jitter`; `fails(i, k)`: it fails the
    /// forward–backward check.
    fn observe(
        n: usize,
        t: usize,
        dof: u8,
        jitter: f64,
        motion: impl Fn(usize, usize) -> Point,
        fails: impl Fn(usize, usize) -> bool,
    ) -> Observation {
        let reference: Vec<Point> = (0..n)
            .map(|i| Point::new(150.0 + 20.0 * (i % 6) as f64, 150.0 + 20.0 * (i / 6) as f64))
            .collect();
        let mut rng = Lcg(7);
        let frames = (0..t)
            .map(|k| FramePoints {
                positions: (0..n)
                    .map(|i| {
                        reference[i]
                            + motion(i, k)
                            + Point::new(jitter * rng.noise(), jitter * rng.noise())
                    })
                    .collect(),
                consistent: (0..n).map(|i| !fails(i, k)).collect(),
            })
            .collect();
        Observation {
            dof,
            corner_quality: vec![10.0; n],
            reference,
            frames,
        }
    }

    /// Up and down a few times over `amp` px, with rests between.
    fn wave(k: usize) -> f64 {
        let s = (k as f64 / 60.0 * std::f64::consts::TAU).sin();
        s.max(0.0)
    }

    #[test]
    fn rich_texture_and_a_clear_motion_is_good() {
        let obs = observe(
            24,
            300,
            1,
            0.05,
            |i, k| Point::new(0.0, (8.0 + 0.2 * i as f64) * wave(k)),
            |_, _| false,
        );
        let r = assess(&obs, &SuitabilityParams::hand_set());
        assert_eq!(r.verdict, Verdict::Good, "{r:?}");
        assert_eq!(r.reason, None);
        assert_eq!(r.points_trackable, 24);
        assert!((r.amplitude_px - 10.3).abs() < 1.0, "{r:?}");
        // The jitter is measured, not the motion: sd 0.05 x the noise's sd
        // (about 1).
        assert!(r.jitter_px > 0.02 && r.jitter_px < 0.08, "{r:?}");
        assert!(r.coherence > 0.95, "{r:?}");
        assert_eq!(r.sliding_share, 0.0);
        assert!(r.verdict_line().starts_with("verdict=good reason=\"\""));
    }

    #[test]
    fn a_motion_lost_in_the_jitter_is_poor_for_the_motion() {
        let obs = observe(
            24,
            300,
            1,
            0.5,
            |_, k| Point::new(0.0, 1.0 * wave(k)),
            |_, _| false,
        );
        let r = assess(&obs, &SuitabilityParams::hand_set());
        assert_eq!(r.verdict, Verdict::Poor, "{r:?}");
        assert_eq!(r.reason, Some(Reason::Motion), "{r:?}");
        assert!(r.snr < 10.0, "{r:?}");
    }

    #[test]
    fn few_trackable_points_say_move_the_probe_first() {
        // 20 of 24 points fail the check on most frames: features,
        // whatever else is wrong (the motion is small as well).
        let obs = observe(
            24,
            300,
            1,
            0.05,
            |_, k| Point::new(0.0, 1.0 * wave(k)),
            |i, k| i >= 4 && k % 3 != 0,
        );
        let r = assess(&obs, &SuitabilityParams::hand_set());
        assert_eq!(r.points_trackable, 4);
        assert_eq!(
            (r.verdict, r.reason),
            (Verdict::Poor, Some(Reason::Features))
        );
        assert!(r
            .verdict_line()
            .contains("too few features: move the probe"));
    }

    #[test]
    fn points_that_do_not_come_back_with_the_others_slid() {
        // A third of the points move 4 px further along x than the others while
        // the tissue is moved, and stay there when it comes back.
        let slid = |i: usize, k: usize| {
            if i.is_multiple_of(3) && k >= 15 {
                Point::new(4.0 * (k as f64 / 15.0).min(1.0), 0.0)
            } else {
                Point::zeros()
            }
        };
        let obs = observe(
            24,
            300,
            1,
            0.05,
            |i, k| Point::new(0.0, 10.0 * wave(k)) + slid(i, k),
            |_, _| false,
        );
        let r = assess(&obs, &SuitabilityParams::hand_set());
        assert_eq!(r.points_trackable, 24, "{r:?}");
        assert!((r.sliding_share - 1.0 / 3.0).abs() < 1e-9, "{r:?}");
        assert_eq!(r.reason, Some(Reason::Sliding), "{r:?}");
        assert_eq!(r.verdict, Verdict::Marginal);
        // Without the slide nothing slid.
        let obs = observe(
            24,
            300,
            1,
            0.05,
            |_, k| Point::new(0.0, 10.0 * wave(k)),
            |_, _| false,
        );
        assert_eq!(
            assess(&obs, &SuitabilityParams::hand_set()).sliding_share,
            0.0
        );
    }

    #[test]
    fn points_moving_each_their_own_way_are_incoherent() {
        let obs = observe(
            24,
            300,
            1,
            0.05,
            |i, k| {
                let ph = i as f64 * 0.9;
                let s = (k as f64 / (20.0 + 3.0 * i as f64) * std::f64::consts::TAU + ph).sin();
                Point::new(4.0 * s * (i as f64).cos(), 4.0 * s * (i as f64).sin())
            },
            |_, _| false,
        );
        let r = assess(&obs, &SuitabilityParams::hand_set());
        assert!(r.coherence < 0.6, "{r:?}");
        // Their common motion is small too, and motion comes first.
        assert!(r.amplitude_px < 2.0, "{r:?}");
        assert_eq!((r.verdict, r.reason), (Verdict::Poor, Some(Reason::Motion)));
        // With a coherent part as large again, coherence is the reason.
        let obs = observe(
            24,
            300,
            1,
            0.05,
            |i, k| {
                let s = (k as f64 / (20.0 + 3.0 * i as f64) * std::f64::consts::TAU).sin();
                Point::new(
                    6.0 * s * (i as f64).cos(),
                    10.0 * wave(k) + 6.0 * s * (i as f64).sin(),
                )
            },
            |_, _| false,
        );
        let r = assess(&obs, &SuitabilityParams::hand_set());
        assert!(r.amplitude_px >= 5.0, "{r:?}");
        assert!(r.coherence < 0.85, "{r:?}");
        assert_eq!(r.reason, Some(Reason::Coherence), "{r:?}");
    }

    #[test]
    fn two_motions_alike_are_not_separable_two_distinct_ones_are() {
        let up = |k: usize| wave(k);
        let right = |k: usize| wave(k + 150);
        // Distinct: up moves y, right moves x.
        let distinct = observe(
            24,
            300,
            2,
            0.05,
            |_, k| Point::new(8.0 * right(k), 8.0 * up(k)),
            |_, _| false,
        );
        let r = assess(&distinct, &SuitabilityParams::hand_set());
        assert_eq!(r.verdict, Verdict::Good, "{r:?}");
        let sep = r.separability.unwrap();
        assert!(sep > 0.35, "{r:?}");
        // Alike: both move the tissue the same way.
        let alike = observe(
            24,
            300,
            2,
            0.05,
            |_, k| Point::new(0.0, 8.0 * up(k) + 8.0 * right(k)),
            |_, _| false,
        );
        let r = assess(&alike, &SuitabilityParams::hand_set());
        assert!(r.separability.unwrap() < 0.1, "{r:?}");
        assert_eq!(
            (r.verdict, r.reason),
            (Verdict::Poor, Some(Reason::Separability))
        );
    }

    #[test]
    fn no_frames_or_no_points_is_poor_not_a_panic() {
        let r = assess(&Observation::default(), &SuitabilityParams::hand_set());
        assert_eq!(
            (r.verdict, r.reason),
            (Verdict::Poor, Some(Reason::Features))
        );
        let obs = observe(24, 2, 1, 0.05, |_, _| Point::zeros(), |_, _| false);
        let r = assess(&obs, &SuitabilityParams::hand_set());
        assert_eq!(r.verdict, Verdict::Poor, "{r:?}");
    }

    /// 24 points moving together, 300 frames: what the live readout tests
    /// feed frame by frame.
    fn moving_placement() -> Observation {
        observe(
            24,
            300,
            1,
            0.05,
            |i, k| Point::new(0.0, (8.0 + 0.2 * i as f64) * wave(k)),
            |_, _| false,
        )
    }

    /// The live readout fed frame by frame gives what `assess` gives on the
    /// same frames: nothing before its warm-up, then an assessment every
    /// `every` frames over the newest `window` frames only, so a placement
    /// that stops moving reads poor again once its motion leaves the window.
    #[test]
    fn the_live_readout_is_the_assessment_of_its_window() {
        let moving = moving_placement();
        let params = SuitabilityParams::hand_set();
        let mut live = LiveReadout::new(
            moving.reference.clone(),
            moving.corner_quality.clone(),
            1,
            params.clone(),
        )
        .with_cadence(120, 10, 60);
        assert_eq!(live.readout_now(), None);
        let mut assessed = Vec::new();
        for (k, f) in moving.frames.iter().enumerate() {
            if live.push(&f.positions, &f.consistent) {
                assessed.push(k + 1);
            }
            if k + 1 < 60 {
                assert_eq!(live.readout(), None, "frame {}", k + 1);
            }
        }
        assert_eq!(assessed.first(), Some(&60));
        assert!(
            assessed.windows(2).all(|w| w[1] - w[0] == 10),
            "{assessed:?}"
        );
        assert_eq!(live.frames(), 120);
        let window = Observation {
            frames: moving.frames[180..].to_vec(),
            ..moving.clone()
        };
        assert_eq!(live.readout_now(), Some(assess(&window, &params)));
        assert_eq!(live.readout().unwrap().verdict, Verdict::Good);
        // A wrong-length frame is not taken.
        assert!(!live.push(&moving.reference[1..], &[true; 23]));
        assert_eq!(live.frames(), 120);
        // The participant stops: once the window holds rest only, poor.
        for _ in 0..120 {
            live.push(&moving.reference, &[true; 24]);
        }
        let r = live.readout_now().unwrap();
        assert_eq!(r.verdict, Verdict::Poor, "{r:?}");
        assert_eq!(r.reason, Some(Reason::Motion), "{r:?}");
    }

    /// With a worker the tracking thread only hands over the window: the
    /// readout it takes in is the same assessment the synchronous readout
    /// makes on the same frames, a readout over a dropped placement is
    /// never taken in by a new one, and what is logged is assessed on the
    /// caller's thread whatever the worker is doing.
    #[test]
    fn the_worker_assesses_the_same_windows_off_the_thread() {
        let moving = moving_placement();
        let params = SuitabilityParams::hand_set();
        let worker = AssessWorker::spawn().unwrap();
        let start = || {
            LiveReadout::new(
                moving.reference.clone(),
                moving.corner_quality.clone(),
                1,
                params.clone(),
            )
            .with_cadence(120, 10, 60)
        };
        let mut sync = start();
        let mut live = start().with_worker(&worker);
        assert!(live.wait_worker(std::time::Duration::from_secs(1)));
        let mut compared = 0;
        for (k, f) in moving.frames.iter().enumerate() {
            let due = sync.push(&f.positions, &f.consistent);
            live.push(&f.positions, &f.consistent);
            assert_eq!(live.readout_now(), sync.readout_now(), "frame {}", k + 1);
            if due && (k + 1).is_multiple_of(30) {
                assert!(live.wait_worker(std::time::Duration::from_secs(20)));
                assert_eq!(live.readout(), sync.readout(), "frame {}", k + 1);
                compared += 1;
            }
        }
        assert!(compared >= 5, "{compared}");
        assert_eq!(live.readout().unwrap().verdict, Verdict::Good);
        // A new placement's readout starts empty: nothing of the old one's
        // worker results reaches it.
        let mut next = start().with_worker(&worker);
        for f in &moving.frames[..58] {
            next.push(&f.positions, &f.consistent);
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
        next.push(&moving.reference, &[true; 24]);
        assert_eq!(next.readout(), None);
        // The worker outlives readouts dropped while it works.
        drop(live);
        for f in &moving.frames[60..] {
            next.push(&f.positions, &f.consistent);
        }
        assert!(next.wait_worker(std::time::Duration::from_secs(20)));
        assert!(next.readout().is_some());
    }
}
