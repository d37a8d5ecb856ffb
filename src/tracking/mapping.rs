//! The 1-DOF and 2-DOF mappings of the seed paper (§III-C, eq. (1), and
//! §III-D): from tracked point positions at the calibration poses and now, to
//! cursor coordinates.
//!
//! Pure geometry with nalgebra, no OpenCV and no IO. Coordinates follow
//! docs/architecture.md, Conventions: fractions of the screen, 0 at the top / left. 1-DOF
//! `cursor_y` is 0 at the up pose and 1 at the down pose; 2-DOF `cursor_y`
//! is 0 at up and 1 at neutral, `cursor_x` is 0 at neutral and 1 at the right
//! pose. Points that are lost (status false) are left out of the mean and the
//! number actually used is reported with every sample. This module does not
//! choose the points nor track them (see `select` and `lk`).

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use super::joint::{JointFit, JointModel};

/// A point in image pixels (x to the right, y down).
pub type Point = Vector2<f64>;

/// Thresholds of the mappings. Every one is logged with a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MappingParams {
    /// A point whose span (`y_i`, or `x_i` in 2-DOF) is shorter than this, in
    /// px, cannot be calibrated and is left out: eq. (1) divides by the span.
    pub min_point_span_px: f64,
    /// A calibration whose mean neutral-to-up distance is below this, in px,
    /// is degenerate (up equals neutral) and refused.
    pub min_mean_span_px: f64,
    /// Fewest calibrated points a mapping may rest on.
    pub min_points: usize,
    /// 2-DOF: a point qualifies when its neutral→right vector is within this
    /// many degrees of orthogonal to its neutral→up vector (paper: 30°).
    pub ortho_tolerance_deg: f64,
    /// 2-DOF: fraction of available points that must qualify before the right
    /// pose can be accepted (paper: 50 %).
    pub min_ortho_fraction: f64,
    /// 2-DOF: which mapping (absent from manifests written before the joint
    /// mapping existed: those ran the paper's).
    #[serde(default)]
    pub two_dof: TwoDofMapping,
    /// 2-DOF joint mapping: a calibration whose pooled up and right motions
    /// are closer than this many degrees is refused (they cannot be told
    /// apart; noise would be amplified more than 1 / sin of it).
    #[serde(default = "default_min_joint_angle_deg")]
    pub min_joint_angle_deg: f64,
}

fn default_min_joint_angle_deg() -> f64 {
    10.0
}

/// The 2-DOF mappings: the seed paper's (§III-D: each axis on its own,
/// over the points whose right motion is within 30° of orthogonal to their
/// up motion) and the joint least-squares fit of `joint` (both axes at
/// once, over every point, robustly).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum TwoDofMapping {
    #[default]
    Paper,
    Joint,
}

impl std::fmt::Display for TwoDofMapping {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            TwoDofMapping::Paper => "paper",
            TwoDofMapping::Joint => "joint",
        })
    }
}

impl Default for MappingParams {
    fn default() -> Self {
        Self {
            min_point_span_px: 0.05,
            min_mean_span_px: 0.5,
            min_points: 3,
            ortho_tolerance_deg: 30.0,
            min_ortho_fraction: 0.5,
            two_dof: TwoDofMapping::Paper,
            min_joint_angle_deg: default_min_joint_angle_deg(),
        }
    }
}

/// Why a calibration was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    #[error("the calibration poses hold {got} points, expected {expected} per pose")]
    LengthMismatch { expected: usize, got: usize },
    #[error(
        "degenerate calibration: the up pose is {mean_span_px:.2} px from neutral on average \
         (at least {min_px} px needed); was the motion made between the two poses?"
    )]
    Degenerate { mean_span_px: f64, min_px: f64 },
    #[error("only {usable} points could be calibrated (at least {needed} needed)")]
    TooFewPoints { usable: usize, needed: usize },
    #[error(
        "right pose: only {qualifying} of {available} points move within {tolerance_deg}° of \
         orthogonal to their up motion ({needed} needed, {fraction_pct:.0} %)"
    )]
    NotOrthogonal {
        qualifying: usize,
        available: usize,
        needed: usize,
        tolerance_deg: f64,
        fraction_pct: f64,
    },
    #[error(
        "right pose: the up and right motions cannot be told apart (pooled angle {angle_deg:.1}°, \
         at least {min_deg}° needed); make the right motion differently"
    )]
    Indistinct { angle_deg: f64, min_deg: f64 },
    #[error(
        "right pose: the points moved {rms_px:.2} px RMS from neutral (at least {min_px} px \
         needed); was the right motion made?"
    )]
    NoRightMotion { rms_px: f64, min_px: f64 },
}

/// One cursor value with the count of points it rests on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample1 {
    /// `clamp(mean_i c_i / y_i)`, eq. (1).
    pub cursor_y: f64,
    /// The same mean before clamping: how far past a bound the points went.
    pub raw_y: f64,
    /// Points used in the mean.
    pub points_ok: usize,
}

/// A 2-DOF cursor value with the count of points it rests on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample2 {
    pub cursor_x: f64,
    pub cursor_y: f64,
    pub raw_x: f64,
    pub raw_y: f64,
    pub points_ok: usize,
}

/// eq. (2): clamp to [0, 1].
pub fn clamp01(x: f64) -> f64 {
    x.clamp(0.0, 1.0)
}

/// One axis of one point: the signed distance of the current point along a
/// unit direction from an origin, as a fraction of a span.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Axis {
    origin: Point,
    dir: Vector2<f64>,
    span: f64,
}

impl Axis {
    fn fraction(&self, current: &Point) -> f64 {
        (current - self.origin).dot(&self.dir) / self.span
    }
}

/// Projects `p` onto the line through `a` and `b` (which must differ).
pub fn project_onto_line(p: &Point, a: &Point, b: &Point) -> Point {
    let ab = b - a;
    a + ab * ((p - a).dot(&ab) / ab.norm_squared())
}

/// The 1-DOF mapping of §III-C: per point, the down point is projected onto
/// the neutral–up line (`d'_i`), `y_i = |u_i − d'_i|`, and `c_i` is the
/// signed distance from `u_i` along that line towards `d'_i`.
#[derive(Debug, Clone, PartialEq)]
pub struct Mapping1 {
    axes: Vec<Option<Axis>>,
    mean_span_px: f64,
}

impl Mapping1 {
    /// Calibrates from the point positions at the neutral, up and down poses.
    /// `valid[i]` is false for a point that was lost by any of the poses.
    pub fn calibrate(
        neutral: &[Point],
        up: &[Point],
        down: &[Point],
        valid: &[bool],
        params: &MappingParams,
    ) -> Result<Self, CalibrationError> {
        check_lengths(neutral.len(), &[up.len(), down.len(), valid.len()])?;
        let mut axes = Vec::with_capacity(neutral.len());
        let (mut sum_nu, mut n_valid) = (0.0, 0usize);
        for i in 0..neutral.len() {
            if !valid[i] {
                axes.push(None);
                continue;
            }
            let (n, u, d) = (neutral[i], up[i], down[i]);
            let nu = (u - n).norm();
            sum_nu += nu;
            n_valid += 1;
            if nu < params.min_point_span_px {
                axes.push(None);
                continue;
            }
            let d_proj = project_onto_line(&d, &n, &u);
            let span = (d_proj - u).norm();
            axes.push((span >= params.min_point_span_px).then(|| Axis {
                origin: u,
                dir: (d_proj - u) / span,
                span,
            }));
        }
        let mean_span_px = if n_valid > 0 {
            sum_nu / n_valid as f64
        } else {
            0.0
        };
        if n_valid > 0 && mean_span_px < params.min_mean_span_px {
            return Err(CalibrationError::Degenerate {
                mean_span_px,
                min_px: params.min_mean_span_px,
            });
        }
        let usable = axes.iter().flatten().count();
        if usable < params.min_points {
            return Err(CalibrationError::TooFewPoints {
                usable,
                needed: params.min_points,
            });
        }
        Ok(Self { axes, mean_span_px })
    }

    /// eq. (1) over the points that are calibrated and tracked now. `None`
    /// when no point is left.
    pub fn cursor(&self, current: &[Point], ok: &[bool]) -> Option<Sample1> {
        let (sum, count) = mean_fraction(&self.axes, current, ok);
        (count > 0).then(|| {
            let raw_y = sum / count as f64;
            Sample1 {
                cursor_y: clamp01(raw_y),
                raw_y,
                points_ok: count,
            }
        })
    }

    /// Per point calibrated and tracked now: its own `c_i / y_i` (the terms
    /// eq. (1) averages), for robust combinations.
    pub fn fractions(&self, current: &[Point], ok: &[bool]) -> Vec<f64> {
        fractions(&self.axes, current, ok)
    }

    /// Points the mapping can use at all (calibrated).
    pub fn calibrated_points(&self) -> usize {
        self.axes.iter().flatten().count()
    }

    /// Mean neutral-to-up distance over the valid points, px.
    pub fn mean_span_px(&self) -> f64 {
        self.mean_span_px
    }

    /// Per point: calibrated or not.
    pub fn calibrated_mask(&self) -> Vec<bool> {
        self.axes.iter().map(Option::is_some).collect()
    }
}

/// The 2-DOF orthogonality test of §III-D for one point: is the
/// neutral→right vector within `tolerance_deg` of orthogonal to neutral→up?
pub fn is_orthogonal_enough(n: &Point, u: &Point, r: &Point, params: &MappingParams) -> bool {
    let (a, b) = (u - n, r - n);
    let (na, nb) = (a.norm(), b.norm());
    if na < params.min_point_span_px || nb < params.min_point_span_px {
        return false;
    }
    let cos = (a.dot(&b) / (na * nb)).abs();
    // Within T degrees of 90°  <=>  |cos θ| <= sin T.
    cos <= params.ortho_tolerance_deg.to_radians().sin() + 1e-12
}

/// Per point: qualifies for the right pose (§III-D). Invalid points never do.
pub fn orthogonal_mask(
    neutral: &[Point],
    up: &[Point],
    right: &[Point],
    valid: &[bool],
    params: &MappingParams,
) -> Vec<bool> {
    (0..neutral.len())
        .map(|i| valid[i] && is_orthogonal_enough(&neutral[i], &up[i], &right[i], params))
        .collect()
}

/// The 2-DOF mapping of §III-D: eq. (1) per axis over the qualifying points,
/// with `y_i = |u_i − n_i|` and `x_i = |r_i − n_i|`; or, when
/// `MappingParams::two_dof` is `Joint`, the joint fit of `joint`.
#[derive(Debug, Clone, PartialEq)]
pub struct Mapping2 {
    y_axes: Vec<Option<Axis>>,
    x_axes: Vec<Option<Axis>>,
    qualifying: usize,
    available: usize,
    /// The joint mapping (`None`: the paper's).
    joint: Option<JointModel>,
}

impl Mapping2 {
    pub fn calibrate(
        neutral: &[Point],
        up: &[Point],
        right: &[Point],
        valid: &[bool],
        params: &MappingParams,
    ) -> Result<Self, CalibrationError> {
        check_lengths(neutral.len(), &[up.len(), right.len(), valid.len()])?;
        let available = valid.iter().filter(|v| **v).count();
        if params.two_dof == TwoDofMapping::Joint {
            let joint = JointModel::calibrate(neutral, up, right, valid, params)?;
            return Ok(Self {
                y_axes: Vec::new(),
                x_axes: Vec::new(),
                qualifying: joint.conditioning().points,
                available,
                joint: Some(joint),
            });
        }
        let mean_span_px = if available > 0 {
            (0..neutral.len())
                .filter(|i| valid[*i])
                .map(|i| (up[i] - neutral[i]).norm())
                .sum::<f64>()
                / available as f64
        } else {
            0.0
        };
        if available > 0 && mean_span_px < params.min_mean_span_px {
            return Err(CalibrationError::Degenerate {
                mean_span_px,
                min_px: params.min_mean_span_px,
            });
        }
        let mask = orthogonal_mask(neutral, up, right, valid, params);
        let qualifying = mask.iter().filter(|m| **m).count();
        let needed = ((params.min_ortho_fraction * available as f64).ceil() as usize).max(1);
        if qualifying < needed {
            return Err(CalibrationError::NotOrthogonal {
                qualifying,
                available,
                needed,
                tolerance_deg: params.ortho_tolerance_deg,
                fraction_pct: params.min_ortho_fraction * 100.0,
            });
        }
        if qualifying < params.min_points {
            return Err(CalibrationError::TooFewPoints {
                usable: qualifying,
                needed: params.min_points,
            });
        }
        let mut y_axes = Vec::with_capacity(neutral.len());
        let mut x_axes = Vec::with_capacity(neutral.len());
        for i in 0..neutral.len() {
            if !mask[i] {
                y_axes.push(None);
                x_axes.push(None);
                continue;
            }
            let (n, u, r) = (neutral[i], up[i], right[i]);
            let (un, nr) = ((n - u).norm(), (r - n).norm());
            // cursor_y: 0 at up, 1 at neutral; cursor_x: 0 at neutral, 1 at right.
            y_axes.push(Some(Axis {
                origin: u,
                dir: (n - u) / un,
                span: un,
            }));
            x_axes.push(Some(Axis {
                origin: n,
                dir: (r - n) / nr,
                span: nr,
            }));
        }
        Ok(Self {
            y_axes,
            x_axes,
            qualifying,
            available,
            joint: None,
        })
    }

    pub fn cursor(&self, current: &[Point], ok: &[bool]) -> Option<Sample2> {
        if let Some(j) = &self.joint {
            return j.fit(current, ok).map(|f| joint_sample(&f));
        }
        let (sy, count) = mean_fraction(&self.y_axes, current, ok);
        let (sx, _) = mean_fraction(&self.x_axes, current, ok);
        (count > 0).then(|| {
            let (raw_x, raw_y) = (sx / count as f64, sy / count as f64);
            Sample2 {
                cursor_x: clamp01(raw_x),
                cursor_y: clamp01(raw_y),
                raw_x,
                raw_y,
                points_ok: count,
            }
        })
    }

    /// Per qualifying point tracked now: its (y, x) fractions, the terms
    /// the two means average.
    /// The joint mapping: each point's own (y, x) with the other axis held
    /// at the joint fit's value (empty when there is no fit).
    pub fn fractions(&self, current: &[Point], ok: &[bool]) -> (Vec<f64>, Vec<f64>) {
        if let Some(j) = &self.joint {
            return match j.fit(current, ok) {
                Some(f) => j.terms(current, ok, &f),
                None => (Vec::new(), Vec::new()),
            };
        }
        (
            fractions(&self.y_axes, current, ok),
            fractions(&self.x_axes, current, ok),
        )
    }

    /// Points that passed the orthogonality test, and points available to it
    /// (joint mapping: points in the model, and points available).
    pub fn qualifying(&self) -> (usize, usize) {
        (self.qualifying, self.available)
    }

    /// The joint mapping's calibration (`None` for the paper's).
    pub fn joint(&self) -> Option<&JointModel> {
        self.joint.as_ref()
    }

    /// The joint mapping: weights its points by how consistently each moved
    /// over the calibration holds ([`JointModel::weight_by_consistency`]).
    /// The paper's mapping has no weights: `false`, nothing changed.
    pub fn weight_by_consistency(&mut self, spread_px: &[f64]) -> bool {
        match &mut self.joint {
            Some(j) => {
                j.weight_by_consistency(spread_px);
                true
            }
            None => false,
        }
    }

    /// Which mapping this is.
    pub fn kind(&self) -> TwoDofMapping {
        if self.joint.is_some() {
            TwoDofMapping::Joint
        } else {
            TwoDofMapping::Paper
        }
    }
}

/// A joint fit as a cursor sample: `cursor_y` is 0 at up and 1 at neutral.
pub fn joint_sample(f: &JointFit) -> Sample2 {
    let (raw_x, raw_y) = (f.x, 1.0 - f.s);
    Sample2 {
        cursor_x: clamp01(raw_x),
        cursor_y: clamp01(raw_y),
        raw_x,
        raw_y,
        points_ok: f.used,
    }
}

fn check_lengths(expected: usize, others: &[usize]) -> Result<(), CalibrationError> {
    match others.iter().find(|l| **l != expected) {
        Some(&got) => Err(CalibrationError::LengthMismatch { expected, got }),
        None => Ok(()),
    }
}

fn fractions(axes: &[Option<Axis>], current: &[Point], ok: &[bool]) -> Vec<f64> {
    axes.iter()
        .zip(current.iter().zip(ok))
        .filter_map(|(axis, (c, ok))| axis.filter(|_| *ok).map(|a| a.fraction(c)))
        .collect()
}

fn mean_fraction(axes: &[Option<Axis>], current: &[Point], ok: &[bool]) -> (f64, usize) {
    axes.iter()
        .zip(current.iter().zip(ok))
        .filter_map(|(axis, (c, ok))| axis.filter(|_| *ok).map(|a| a.fraction(c)))
        .fold((0.0, 0), |(s, n), f| (s + f, n + 1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn p(x: f64, y: f64) -> Point {
        Point::new(x, y)
    }

    fn params() -> MappingParams {
        MappingParams {
            min_points: 1,
            ..MappingParams::default()
        }
    }

    /// One point: neutral (0,10), up (0,0), down (0,20).
    fn one_point() -> Mapping1 {
        Mapping1::calibrate(
            &[p(0., 10.)],
            &[p(0., 0.)],
            &[p(0., 20.)],
            &[true],
            &params(),
        )
        .unwrap()
    }

    #[test]
    fn halfway_between_up_and_down_is_one_half() {
        let m = one_point();
        let s = m.cursor(&[p(0., 10.)], &[true]).unwrap();
        assert!((s.cursor_y - 0.5).abs() < 1e-12);
        assert_eq!(s.points_ok, 1);
        assert!((m.cursor(&[p(0., 0.)], &[true]).unwrap().cursor_y).abs() < 1e-12);
        assert!((m.cursor(&[p(0., 20.)], &[true]).unwrap().cursor_y - 1.0).abs() < 1e-12);
        assert!((m.cursor(&[p(0., 5.)], &[true]).unwrap().cursor_y - 0.25).abs() < 1e-12);
    }

    #[test]
    fn clamps_beyond_the_extrema_but_reports_raw() {
        let m = one_point();
        let above = m.cursor(&[p(0., -10.)], &[true]).unwrap();
        assert_eq!(above.cursor_y, 0.0);
        assert!((above.raw_y + 0.5).abs() < 1e-12);
        let below = m.cursor(&[p(0., 30.)], &[true]).unwrap();
        assert_eq!(below.cursor_y, 1.0);
        assert!((below.raw_y - 1.5).abs() < 1e-12);
    }

    #[test]
    fn down_point_off_the_line_is_projected() {
        // Neutral (0,0), up (10,0): the line is the x axis. Down at (-10, 7)
        // projects to (-10, 0): y_i = 20. Current (0, 5) projects to x = 0,
        // i.e. 10 px from up: 0.5. A perpendicular offset does not count.
        let m = Mapping1::calibrate(
            &[p(0., 0.)],
            &[p(10., 0.)],
            &[p(-10., 7.)],
            &[true],
            &params(),
        )
        .unwrap();
        let s = m.cursor(&[p(0., 5.)], &[true]).unwrap();
        assert!((s.cursor_y - 0.5).abs() < 1e-12, "{s:?}");
        let s = m.cursor(&[p(-5., -3.)], &[true]).unwrap();
        assert!((s.cursor_y - 0.75).abs() < 1e-12, "{s:?}");
    }

    #[test]
    fn down_on_the_far_side_of_up_still_measures_towards_down() {
        // Down beyond up, not beyond neutral: the direction is u -> d'.
        let m = Mapping1::calibrate(
            &[p(0., 0.)],
            &[p(0., 10.)],
            &[p(0., 30.)],
            &[true],
            &params(),
        )
        .unwrap();
        assert!((m.cursor(&[p(0., 20.)], &[true]).unwrap().cursor_y - 0.5).abs() < 1e-12);
    }

    #[test]
    fn lost_points_are_excluded_from_the_mean() {
        let m = Mapping1::calibrate(
            &[p(0., 10.), p(50., 10.)],
            &[p(0., 0.), p(50., 0.)],
            &[p(0., 20.), p(50., 20.)],
            &[true, true],
            &params(),
        )
        .unwrap();
        let s = m.cursor(&[p(0., 0.), p(50., 20.)], &[true, true]).unwrap();
        assert!((s.cursor_y - 0.5).abs() < 1e-12);
        assert_eq!(s.points_ok, 2);
        let s = m.cursor(&[p(0., 0.), p(50., 20.)], &[true, false]).unwrap();
        assert!(s.cursor_y.abs() < 1e-12);
        assert_eq!(s.points_ok, 1);
        assert!(m.cursor(&[p(0., 0.), p(0., 0.)], &[false, false]).is_none());
    }

    #[test]
    fn points_invalid_at_calibration_are_never_used() {
        let m = Mapping1::calibrate(
            &[p(0., 10.), p(50., 10.)],
            &[p(0., 0.), p(50., 0.)],
            &[p(0., 20.), p(50., 20.)],
            &[false, true],
            &params(),
        )
        .unwrap();
        let s = m.cursor(&[p(0., 0.), p(50., 20.)], &[true, true]).unwrap();
        assert_eq!(s.points_ok, 1);
        assert!((s.cursor_y - 1.0).abs() < 1e-12);
    }

    #[test]
    fn up_equal_to_neutral_is_degenerate() {
        let e = Mapping1::calibrate(
            &[p(3., 3.), p(9., 9.)],
            &[p(3., 3.), p(9., 9.)],
            &[p(3., 20.), p(9., 30.)],
            &[true, true],
            &params(),
        )
        .unwrap_err();
        assert!(matches!(e, CalibrationError::Degenerate { .. }), "{e}");
    }

    #[test]
    fn too_few_points_is_refused() {
        let e = Mapping1::calibrate(
            &[p(0., 10.)],
            &[p(0., 0.)],
            &[p(0., 20.)],
            &[true],
            &MappingParams::default(),
        )
        .unwrap_err();
        assert_eq!(
            e,
            CalibrationError::TooFewPoints {
                usable: 1,
                needed: 3
            }
        );
    }

    #[test]
    fn two_dof_hand_computed() {
        // Neutral (10,10), up (10,0), right (20,10): cursor_y 0 at up and 1
        // at neutral; cursor_x 0 at neutral and 1 at right.
        let m = Mapping2::calibrate(
            &[p(10., 10.)],
            &[p(10., 0.)],
            &[p(20., 10.)],
            &[true],
            &params(),
        )
        .unwrap();
        let s = m.cursor(&[p(10., 10.)], &[true]).unwrap();
        assert!((s.cursor_y - 1.0).abs() < 1e-12 && s.cursor_x.abs() < 1e-12);
        let s = m.cursor(&[p(15., 2.5)], &[true]).unwrap();
        assert!((s.cursor_x - 0.5).abs() < 1e-12, "{s:?}");
        assert!((s.cursor_y - 0.25).abs() < 1e-12, "{s:?}");
        assert_eq!(m.qualifying(), (1, 1));
    }

    #[test]
    fn orthogonality_within_thirty_degrees() {
        let pr = MappingParams::default();
        let (n, u) = (p(0., 0.), p(0., -10.));
        // 90° is fine, 61° from up is fine, 59° is not.
        assert!(is_orthogonal_enough(&n, &u, &p(10., 0.), &pr));
        let at = |deg: f64| {
            let a = deg.to_radians();
            p(10. * a.sin(), -10. * a.cos())
        };
        assert!(is_orthogonal_enough(&n, &u, &at(61.), &pr));
        assert!(is_orthogonal_enough(&n, &u, &at(119.), &pr));
        assert!(!is_orthogonal_enough(&n, &u, &at(59.), &pr));
        assert!(!is_orthogonal_enough(&n, &u, &at(121.), &pr));
        // A right pose equal to neutral never qualifies.
        assert!(!is_orthogonal_enough(&n, &u, &n, &pr));
    }

    #[test]
    fn two_dof_needs_half_the_points_orthogonal_and_uses_only_those() {
        let neutral = [p(0., 10.), p(20., 10.), p(40., 10.), p(60., 10.)];
        let up = [p(0., 0.), p(20., 0.), p(40., 0.), p(60., 0.)];
        // Points 0 and 1 move right orthogonally; 2 and 3 move along up.
        let right = [p(10., 10.), p(30., 10.), p(40., 5.), p(60., 5.)];
        let pr = params();
        let m = Mapping2::calibrate(&neutral, &up, &right, &[true; 4], &pr).unwrap();
        assert_eq!(m.qualifying(), (2, 4));
        // Only the qualifying points are averaged.
        let cur = [p(5., 10.), p(25., 10.), p(0., 0.), p(0., 0.)];
        let s = m.cursor(&cur, &[true; 4]).unwrap();
        assert_eq!(s.points_ok, 2);
        assert!((s.cursor_x - 0.5).abs() < 1e-12);
        // One of four is not enough.
        let right = [p(10., 10.), p(20., 5.), p(40., 5.), p(60., 5.)];
        let e = Mapping2::calibrate(&neutral, &up, &right, &[true; 4], &pr).unwrap_err();
        assert!(
            matches!(
                e,
                CalibrationError::NotOrthogonal {
                    qualifying: 1,
                    needed: 2,
                    ..
                }
            ),
            "{e}"
        );
    }

    fn similarity(pt: &Point, angle: f64, scale: f64, t: &Vector2<f64>) -> Point {
        let r = nalgebra::Rotation2::new(angle);
        r * pt * scale + t
    }

    prop_compose! {
        fn arb_point()(x in -200.0f64..200.0, y in -200.0f64..200.0) -> Point { p(x, y) }
    }

    prop_compose! {
        /// A calibration that is not degenerate: up and down well apart.
        fn arb_cal(n: usize)(
            neutral in proptest::collection::vec(arb_point(), n),
            up_off in proptest::collection::vec((5.0f64..40.0, -3.0f64..3.0), n),
            down_t in proptest::collection::vec((0.5f64..2.0, -5.0f64..5.0), n),
            current_t in proptest::collection::vec((-0.5f64..1.5, -5.0f64..5.0), n),
        ) -> (Vec<Point>, Vec<Point>, Vec<Point>, Vec<Point>) {
            let mut up = vec![]; let mut down = vec![]; let mut cur = vec![];
            for i in 0..n {
                let (len, ang) = up_off[i];
                let dir = Vector2::new(ang.cos(), ang.sin());
                let perp = Vector2::new(-dir.y, dir.x);
                let u = neutral[i] + dir * len;
                up.push(u);
                // Down on the other side of neutral, off the line a little.
                down.push(neutral[i] - dir * len * down_t[i].0 + perp * down_t[i].1);
                cur.push(u - dir * (len * (1.0 + down_t[i].0)) * current_t[i].0
                    + perp * current_t[i].1);
            }
            (neutral, up, down, cur)
        }
    }

    proptest! {
        #[test]
        fn one_dof_is_invariant_under_similarity(
            (n, u, d, c) in arb_cal(6),
            angle in -3.0f64..3.0, scale in 0.2f64..5.0,
            tx in -500.0f64..500.0, ty in -500.0f64..500.0,
        ) {
            let pr = params();
            let ok = vec![true; n.len()];
            let before = Mapping1::calibrate(&n, &u, &d, &ok, &pr).unwrap().cursor(&c, &ok).unwrap();
            let t = Vector2::new(tx, ty);
            let f = |v: &Vec<Point>| v.iter().map(|q| similarity(q, angle, scale, &t)).collect::<Vec<_>>();
            let after = Mapping1::calibrate(&f(&n), &f(&u), &f(&d), &ok, &pr).unwrap().cursor(&f(&c), &ok).unwrap();
            prop_assert!((before.raw_y - after.raw_y).abs() < 1e-9, "{before:?} vs {after:?}");
            prop_assert_eq!(before.points_ok, after.points_ok);
        }

        #[test]
        fn one_dof_is_monotonic_along_the_line(
            (n, u, d, _c) in arb_cal(5),
            a in -1.0f64..2.0, b in -1.0f64..2.0,
        ) {
            let pr = params();
            let ok = vec![true; n.len()];
            let m = Mapping1::calibrate(&n, &u, &d, &ok, &pr).unwrap();
            // Every point moved the same fraction s from up towards its d'.
            let at = |s: f64| (0..n.len()).map(|i| {
                let dp = project_onto_line(&d[i], &n[i], &u[i]);
                u[i] + (dp - u[i]) * s
            }).collect::<Vec<_>>();
            let (lo, hi) = if a < b { (a, b) } else { (b, a) };
            let (ylo, yhi) = (m.cursor(&at(lo), &ok).unwrap(), m.cursor(&at(hi), &ok).unwrap());
            prop_assert!(ylo.cursor_y <= yhi.cursor_y + 1e-12);
            prop_assert!((ylo.raw_y - lo).abs() < 1e-9 && (yhi.raw_y - hi).abs() < 1e-9);
        }

        #[test]
        fn two_dof_is_invariant_under_similarity(
            n in proptest::collection::vec(arb_point(), 4),
            cur_s in proptest::collection::vec((-0.5f64..1.5, -0.5f64..1.5), 4),
            angle in -3.0f64..3.0, scale in 0.2f64..5.0,
            tx in -500.0f64..500.0, ty in -500.0f64..500.0,
        ) {
            let pr = params();
            let ok = vec![true; 4];
            let u: Vec<Point> = n.iter().map(|q| q + Vector2::new(1.0, -12.0)).collect();
            let r: Vec<Point> = n.iter().map(|q| q + Vector2::new(9.0, 2.0)).collect();
            let c: Vec<Point> = (0..4).map(|i| n[i] + (u[i] - n[i]) * (1.0 - cur_s[i].1) + (r[i] - n[i]) * cur_s[i].0).collect();
            let before = Mapping2::calibrate(&n, &u, &r, &ok, &pr).unwrap().cursor(&c, &ok).unwrap();
            let t = Vector2::new(tx, ty);
            let f = |v: &Vec<Point>| v.iter().map(|q| similarity(q, angle, scale, &t)).collect::<Vec<_>>();
            let after = Mapping2::calibrate(&f(&n), &f(&u), &f(&r), &ok, &pr).unwrap().cursor(&f(&c), &ok).unwrap();
            prop_assert!((before.raw_x - after.raw_x).abs() < 1e-9);
            prop_assert!((before.raw_y - after.raw_y).abs() < 1e-9);
        }
    }
}
