//! Every tunable number of the tracking core, with its default, in one
//! serialisable struct so that a session logs exactly what it ran with.
//!
//! The defaults reproduce the seed paper's pipeline (§III-B, §III-C) where the
//! paper gives a number (60 corners, 20 % border, up to 30 points, 30°, 50 %)
//! and OpenCV's own defaults for Lucas–Kanade (21x21 window, 3 pyramid
//! levels above the image, 30 iterations or 0.01 px), which is what a Python
//! implementation calling `calcOpticalFlowPyrLK` without arguments gets. The
//! thresholds the paper leaves to its code release are ours, named here.

use serde::{Deserialize, Serialize};

use super::mapping::{MappingParams, TwoDofMapping};

/// Point selection (§III-B).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelectParams {
    /// Corners asked of `goodFeaturesToTrack` (paper: 60).
    pub max_corners: i32,
    /// Shi–Tomasi quality level: corners weaker than this fraction of the
    /// strongest are rejected (OpenCV's tutorials use 0.01).
    pub quality_level: f64,
    /// Minimum distance between corners, px at the working size.
    pub min_distance_px: f64,
    /// Shi–Tomasi block size (OpenCV default 3).
    pub block_size: i32,
    /// Points closer than this fraction of the width (height) to the left or
    /// right (top or bottom) edge are removed (paper: 20 %).
    pub border_frac: f64,
    /// Points kept after PCA sampling (paper: up to 30).
    pub max_points: usize,
    /// Each sampling region is a band around one principal component vector:
    /// half as wide as this many standard deviations of the cloud along the
    /// other component...
    pub band_sd: f64,
    /// ...but never narrower than this, px (a cloud flat along one axis would
    /// otherwise leave an empty band).
    pub band_min_px: f64,
    /// ...and as long as this many standard deviations along its own
    /// component, either side of the mean.
    pub extent_sd: f64,
    /// Fewest points selection may return; fewer is an error ("too few
    /// trackable points"). Independent of `MappingParams::min_points`.
    pub min_points: usize,
}

impl Default for SelectParams {
    fn default() -> Self {
        Self {
            max_corners: 60,
            quality_level: 0.01,
            min_distance_px: 7.0,
            block_size: 3,
            border_frac: 0.20,
            max_points: 30,
            band_sd: 1.0,
            band_min_px: 12.0,
            extent_sd: 2.0,
            min_points: 4,
        }
    }
}

/// Pyramidal Lucas–Kanade (§III-B, OpenCV `calcOpticalFlowPyrLK`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LkParams {
    /// Search window, px (square; OpenCV default 21).
    pub win_size: i32,
    /// Pyramid levels above the image (OpenCV default 3: four images).
    pub max_level: i32,
    /// Iterations per level (OpenCV default 30)...
    pub max_iterations: i32,
    /// ...or until the update is below this, px (OpenCV default 0.01).
    pub epsilon: f64,
    /// Points whose spatial gradient matrix has a smaller minimum eigenvalue
    /// (normalised per pixel, OpenCV default 1e-4) are reported lost.
    pub min_eig_threshold: f64,
}

impl Default for LkParams {
    fn default() -> Self {
        Self {
            win_size: 21,
            max_level: 3,
            max_iterations: 30,
            epsilon: 0.01,
            min_eig_threshold: 1e-4,
        }
    }
}

/// The named tracker configurations. `paper` is the seed paper's pipeline,
/// unchanged: frame-to-frame LK and eq. (1) on its raw output. `anchored`,
/// the default, re-tracks every point from the reference (neutral) frame
/// with a forward–backward check, re-finds slipped points, combines the
/// points robustly and smooths with a One Euro filter (`robust`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum TrackerConfig {
    Paper,
    #[default]
    Anchored,
}

impl std::fmt::Display for TrackerConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            TrackerConfig::Paper => "paper",
            TrackerConfig::Anchored => "anchored",
        })
    }
}

/// How a calibration pose is captured: the participant holds it for
/// `hold_s` seconds and the pose is the mean of the tracked points over the
/// hold, if the hold was steady. Steady: the median over the points tracked
/// throughout the hold of each point's largest distance from its mean
/// position during the hold is at most `steady_px` (the tracking jitter of
/// a still image is well under a pixel; a pose being reached or left moves
/// the points by several).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseHoldParams {
    /// Seconds a pose is held before it is captured (0: captured at once
    /// from the newest frame, no steadiness check).
    pub hold_s: f64,
    /// Largest median excursion, px, of a steady hold.
    pub steady_px: f64,
}

/// A 3 s steady hold ([`PoseHoldParams::steady`]): what a new session
/// uses unless `--pose-hold` says otherwise. Sessions whose manifest has no
/// hold were captured at once ([`PoseHoldParams::at_once`]).
impl Default for PoseHoldParams {
    fn default() -> Self {
        Self::steady()
    }
}

/// All tracking parameters together, as logged. The default is
/// [`TrackingParams::for_config`] of the default configuration, so that
/// `default()` and `for_config(TrackerConfig::Anchored)` are one thing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackingParams {
    pub config: TrackerConfig,
    pub select: SelectParams,
    pub lk: LkParams,
    pub mapping: MappingParams,
    /// The `anchored` configuration's own parameters (unused by `paper`;
    /// absent from manifests written before it existed: the defaults with
    /// the `lk` guess they ran, `RobustParams::before_predict`).
    #[serde(default = "RobustParams::before_predict")]
    pub robust: RobustParams,
    /// How calibration poses are held and captured (absent from manifests
    /// written before the hold existed: those captured at once).
    #[serde(default = "PoseHoldParams::at_once")]
    pub hold: PoseHoldParams,
}

impl PoseHoldParams {
    /// Largest median excursion of a steady hold, px of the working image.
    pub const STEADY_PX: f64 = 2.0;

    /// Capture from the newest frame, as sessions did before the hold.
    pub fn at_once() -> Self {
        Self::held_for(0.0)
    }

    /// A 3 s steady hold ("hold… 3 2 1 — captured"): the default.
    pub fn steady() -> Self {
        Self::held_for(3.0)
    }

    /// A steady hold of `hold_s` seconds (0: captured at once).
    pub fn held_for(hold_s: f64) -> Self {
        Self {
            hold_s,
            steady_px: Self::STEADY_PX,
        }
    }
}

impl TrackingParams {
    /// The defaults of configuration `config`. `anchored` maps 2-DOF with
    /// the joint fit (`joint`; measured better than the paper's at every
    /// coupling, README "2-DOF mappings"); `paper` with the paper's.
    pub fn for_config(config: TrackerConfig) -> Self {
        let mapping = MappingParams {
            two_dof: match config {
                TrackerConfig::Paper => TwoDofMapping::Paper,
                TrackerConfig::Anchored => TwoDofMapping::Joint,
            },
            ..MappingParams::default()
        };
        Self {
            config,
            select: SelectParams::default(),
            lk: LkParams::default(),
            mapping,
            robust: RobustParams::default(),
            hold: PoseHoldParams::default(),
        }
    }
}

impl Default for TrackingParams {
    fn default() -> Self {
        Self::for_config(TrackerConfig::default())
    }
}

// The anchored tracker's parameters (`super::robust` has their behaviour).

/// How the per-point terms of eq. (1) are combined.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Aggregate {
    /// The paper's plain mean.
    Mean,
    /// The median.
    Median,
    /// The mean of what is left after dropping this fraction of the terms at
    /// each end (0.25: the interquartile mean).
    Trimmed(f64),
}

/// One Euro filter parameters (Casiez, Roussel & Vogel 2012): a low-pass
/// whose cutoff rises with speed, so that it smooths jitter at rest and lags
/// little during motion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OneEuroParams {
    /// Cutoff at rest, Hz.
    pub min_cutoff_hz: f64,
    /// Cutoff added per unit of speed (cursor fractions per second), Hz.
    pub beta: f64,
    /// Cutoff of the speed estimate, Hz.
    pub d_cutoff_hz: f64,
}

impl Default for OneEuroParams {
    fn default() -> Self {
        // Chosen by `smg bench accuracy --ablation`: against 2 Hz / 8 and
        // 1 Hz / 4 it keeps most of the jitter reduction at rest with a
        // quarter of the lag (README).
        Self {
            min_cutoff_hz: 3.0,
            beta: 30.0,
            d_cutoff_hz: 1.0,
        }
    }
}

/// Parameters of the anchored tracker. Each part can be switched off, which
/// is how the accuracy bench measures what it buys.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustParams {
    /// Re-track every point from the reference frame every frame.
    pub anchor: bool,
    /// Forward–backward check: a point whose backward track lands further
    /// than this from its reference position is rejected, px.
    pub fb_max_px: f64,
    /// Look for rejected points again where their neighbours say.
    pub refind: bool,
    /// Width of the neighbour weighting, px.
    pub neighbour_sigma_px: f64,
    /// Fewest points (and fraction of them) that must pass the check for the
    /// anchored positions to be used; fewer: frame-to-frame positions.
    pub min_anchored: usize,
    pub min_anchored_frac: f64,
    /// How the per-point terms are combined.
    pub aggregate: Aggregate,
    /// The smoothing filter, or none.
    pub filter: Option<OneEuroParams>,
    /// Every calibration pose a reference (issue #22): the frames of the
    /// other calibration poses (up, down or right, and the neutral capture)
    /// are references too, with the points where the calibration found
    /// them. Each frame is re-tracked from the reference its points are
    /// nearest first; points that fail the forward–backward check there
    /// are tried from the others, nearest first. On by default since
    /// issue 22 (`RobustParams::one_reference`: off); absent from
    /// manifests written before it existed (off: what they ran). Offline tracking
    /// (`offline`) gives the tracker the calibration frames' references; a
    /// live session the accepted calibration's captured poses' frames
    /// (`session::live`), which each recorded trial carries for replay.
    #[serde(default)]
    pub multi_reference: bool,
    /// The forward–backward tolerance grows by this much per px of the
    /// point's displacement from the reference it is solved from (issue
    /// #22: real speckle decorrelates as the tissue moves, so a match far
    /// from its reference comes back less exactly): a point passes when
    /// its backward track lands within `fb_max_px + fb_per_px × d`. 0:
    /// `fb_max_px` alone; the default since issue 22 is 0.05. Absent from
    /// manifests written before it existed (0), and when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub fb_per_px: f64,
    /// How the guess the reference solve starts from is made (step 1).
    /// Absent from manifests written before it existed (`Lk`, what they
    /// ran).
    #[serde(default)]
    pub chained: ChainedGuess,
    /// Online keyframes (issue #22, `robust::keyframes`): frames anchored
    /// well whose points have moved away from every held reference become
    /// further references themselves (a bounded ring of the newest), so
    /// that the views between the calibration poses are matched against a
    /// view of themselves. On by default since issue 22 (`None`: none).
    /// Absent from manifests written before it existed (off), and when
    /// off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub keyframes: Option<KeyframeParams>,
    /// The fallback probe (issue #26, `robust::probe`): 0 (the default)
    /// off; `k` of 2 or more: while the last frame fell back on
    /// frame-to-frame positions, a frame first solves every `k`-th point
    /// from its references, and the others and the re-finding only if
    /// enough of those pass (otherwise it falls back at once). Changes the
    /// numbers only where a frame would have left the fallback earlier.
    /// With further references or keyframes too since the split batch
    /// (before it, the one-reference tracker only). Absent from manifests
    /// written before it existed, and when 0.
    #[serde(default, skip_serializing_if = "is_zero_u32")]
    pub fallback_probe: u32,
    /// The anchored solve from the frame's guess (not the re-finding's,
    /// from the neighbours) on the finest this many levels only: 0 (the
    /// default) every level; with a good guess (`"predict"`) the coarse
    /// levels only confirm it. Absent from manifests written before it
    /// existed, and when 0.
    #[serde(default, skip_serializing_if = "is_zero_u32")]
    pub guess_levels: u32,
}

/// When a frame becomes a keyframe (`RobustParams::keyframes`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeyframeParams {
    /// Keyframes held at most (the newest; the oldest goes first).
    pub ring: usize,
    /// A frame is kept when the median distance of its anchored points
    /// from their positions on every held reference exceeds this, px.
    pub min_px: f64,
    /// ...and at least this fraction of the points passed the
    /// forward–backward check on it (only those are kept on it).
    pub min_frac: f64,
    /// Each frame is solved from the calibration poses' references first
    /// (nearest first), and only the points that fail from all of them
    /// from the keyframes (nearest first): wherever a pose matches, the
    /// keyframes' chain adds no drift.
    pub poses_first: bool,
    /// The neutral frame (the primary reference) is tried before every
    /// other reference, whatever their distances (on the scanner-like
    /// sequence the other poses' points carry the calibration's tracking
    /// error: nearest pose first reads it 0.0035 instead of 0.0033).
    pub neutral_first: bool,
}

impl Default for KeyframeParams {
    fn default() -> Self {
        Self {
            ring: 8,
            min_px: 3.0,
            min_frac: 0.6,
            poses_first: true,
            neutral_first: true,
        }
    }
}

/// The guess each frame's anchored solve starts from (module docs, step 1).
/// The guess changes where LK starts, so any choice but `Lk` changes the
/// numbers; `smg bench accuracy --ablation` measures them (README).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ChainedGuess {
    /// Frame-to-frame LK from the last accepted positions with the LK
    /// parameters (every level): the default before issue 26, and what a
    /// manifest without the field ran (the field's serde default).
    #[default]
    Lk,
    /// Frame-to-frame LK on the finest `n` pyramid levels only (1: the
    /// full-size image alone); frame-to-frame motion is small.
    Levels(u32),
    /// No frame-to-frame solve: the last accepted positions moved on by
    /// their last frame's motion. The frame-to-frame solve is made only
    /// when the frame falls back to it (too few points pass the check).
    /// The default of `RobustParams` since issue 26 (the same accuracy on
    /// `smg bench accuracy --full` and the real recordings, README).
    Predict,
}

impl Default for RobustParams {
    fn default() -> Self {
        Self {
            anchor: true,
            fb_max_px: 1.0,
            refind: true,
            neighbour_sigma_px: 80.0,
            min_anchored: 4,
            min_anchored_frac: 0.3,
            aggregate: Aggregate::Trimmed(0.25),
            filter: Some(OneEuroParams::default()),
            multi_reference: true,
            fb_per_px: 0.05,
            chained: ChainedGuess::Predict,
            keyframes: Some(KeyframeParams::default()),
            fallback_probe: 0,
            guess_levels: 0,
        }
    }
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl RobustParams {
    /// What manifests written without `robust` ran: the defaults before
    /// issue 26's guess and issue 22's references (the `lk` guess, the
    /// neutral frame the only reference, a fixed tolerance).
    pub fn before_predict() -> Self {
        Self {
            chained: ChainedGuess::Lk,
            ..Self::one_reference()
        }
    }

    /// The levels the anchored solve from the frame's guess takes
    /// (`guess_levels`; `usize::MAX`: every level).
    pub(crate) fn guess_levels(&self) -> usize {
        match self.guess_levels {
            0 => usize::MAX,
            n => n as usize,
        }
    }

    /// The default with the neutral frame its only reference (issue 22's
    /// further references and keyframes off, the forward–backward
    /// tolerance fixed): the `anchored` default before issue 22, kept for
    /// the ablation and the throughput bench.
    pub fn one_reference() -> Self {
        Self {
            multi_reference: false,
            fb_per_px: 0.0,
            keyframes: None,
            ..Self::default()
        }
    }
}

fn is_zero_u32(v: &u32) -> bool {
    *v == 0
}
