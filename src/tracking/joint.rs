//! The joint 2-DOF mapping, beside the seed paper's (§III-D, which reads
//! each axis on its own): every point's displacement from neutral is
//! modelled as `s · up_i + x · right_i`, a combination of its calibrated up
//! and right displacements, and the two axis values are solved for together
//! over all points by weighted least squares, re-weighted (Tukey's biweight
//! on each point's residual) so that points that slide or jump count less
//! or not at all. Coupling present at calibration (a right motion that also
//! moves the tissue along the up motion) is thereby undone instead of passed
//! on, and no point is thrown away for its angle.
//!
//! Pure geometry with nalgebra, no OpenCV and no IO; `mapping::Mapping2`
//! uses it when `MappingParams::two_dof` is `Joint`. Conditioning is
//! reported: the angle between the pooled up and right motions (the stacked
//! displacement vectors of all points) and each fit's residual. It refuses
//! a calibration only when the two motions cannot be told apart (pooled
//! angle below `MappingParams::min_joint_angle_deg`) or the right pose did
//! not move. It does not choose, track or filter points.

use nalgebra::{Matrix2, Vector2};

use super::mapping::{CalibrationError, MappingParams, Point};

/// One point's calibration: its neutral position, its up and right
/// displacements from neutral.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PointModel {
    neutral: Point,
    up: Vector2<f64>,
    right: Vector2<f64>,
    /// The point's prior weight in every fit (1 unless
    /// [`JointModel::weight_by_consistency`] set it).
    weight: f64,
}

/// How well the two calibrated motions can be told apart.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conditioning {
    /// Angle between the pooled up and right motions, degrees (0: the
    /// same motion, 90: independent). `1 / sin` of it bounds how much
    /// tracking noise is amplified.
    pub angle_deg: f64,
    /// RMS up and right displacement over the points used, px.
    pub up_rms_px: f64,
    pub right_rms_px: f64,
    /// Points in the model.
    pub points: usize,
}

/// One fit: the two axis values and how well the points agree with them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointFit {
    /// Fraction of the up motion (1 at up, 0 at neutral): `cursor_y` is
    /// `1 - s`.
    pub s: f64,
    /// Fraction of the right motion (`cursor_x`).
    pub x: f64,
    /// Weighted RMS residual of the points, as a fraction of the RMS up
    /// displacement (0: the points move exactly as the model says).
    pub residual: f64,
    /// Points tracked now that the fit rests on (weight above 0).
    pub used: usize,
}

/// The joint mapping's calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct JointModel {
    points: Vec<Option<PointModel>>,
    conditioning: Conditioning,
}

/// Re-weighting rounds of a fit.
const IRLS_ROUNDS: usize = 6;
/// Tukey's biweight tuning constant (95 % efficiency under Gaussian noise).
const TUKEY_C: f64 = 4.685;
/// Scatter below this (px) counts as this in the consistency weights, so
/// a point that happened to sit still is not trusted without bound.
pub const CONSISTENCY_FLOOR_PX: f64 = 0.05;

impl JointModel {
    /// Calibrates from the point positions at the neutral, up and right
    /// poses; `valid[i]` is false for a point lost by any of them.
    pub fn calibrate(
        neutral: &[Point],
        up: &[Point],
        right: &[Point],
        valid: &[bool],
        params: &MappingParams,
    ) -> Result<Self, CalibrationError> {
        let mut points = Vec::with_capacity(neutral.len());
        let (mut aa, mut bb, mut ab, mut sum_up, mut n_valid) = (0.0, 0.0, 0.0, 0.0, 0usize);
        for i in 0..neutral.len() {
            if !valid[i] {
                points.push(None);
                continue;
            }
            let (a, b) = (up[i] - neutral[i], right[i] - neutral[i]);
            n_valid += 1;
            sum_up += a.norm();
            if a.norm().max(b.norm()) < params.min_point_span_px {
                points.push(None);
                continue;
            }
            aa += a.norm_squared();
            bb += b.norm_squared();
            ab += a.dot(&b);
            points.push(Some(PointModel {
                neutral: neutral[i],
                up: a,
                right: b,
                weight: 1.0,
            }));
        }
        let mean_up = if n_valid > 0 {
            sum_up / n_valid as f64
        } else {
            0.0
        };
        if n_valid > 0 && mean_up < params.min_mean_span_px {
            return Err(CalibrationError::Degenerate {
                mean_span_px: mean_up,
                min_px: params.min_mean_span_px,
            });
        }
        let used = points.iter().flatten().count();
        if used < params.min_points {
            return Err(CalibrationError::TooFewPoints {
                usable: used,
                needed: params.min_points,
            });
        }
        let right_rms_px = (bb / used as f64).sqrt();
        if right_rms_px < params.min_mean_span_px {
            return Err(CalibrationError::NoRightMotion {
                rms_px: right_rms_px,
                min_px: params.min_mean_span_px,
            });
        }
        let angle_deg = angle_between(aa, bb, ab);
        let conditioning = Conditioning {
            angle_deg,
            up_rms_px: (aa / used as f64).sqrt(),
            right_rms_px,
            points: used,
        };
        if angle_deg < params.min_joint_angle_deg {
            return Err(CalibrationError::Indistinct {
                angle_deg,
                min_deg: params.min_joint_angle_deg,
            });
        }
        Ok(Self {
            points,
            conditioning,
        })
    }

    pub fn conditioning(&self) -> Conditioning {
        self.conditioning
    }

    /// Weights each point in the model by how consistently it moved:
    /// `spread_px[i]` is the RMS scatter of point `i`'s position over the
    /// calibration holds (px; the pose is held, so scatter is tracking
    /// noise). Inverse-variance weights `1 / (spread² + floor²)`, the floor
    /// [`CONSISTENCY_FLOOR_PX`], normalised to a mean of 1 over the model;
    /// each fit multiplies its Tukey weights by them. A point without a
    /// finite spread keeps weight 1. Without this call every weight is 1 and
    /// the fit is the plain joint fit, bit for bit.
    pub fn weight_by_consistency(&mut self, spread_px: &[f64]) {
        let raw: Vec<Option<f64>> = self
            .points
            .iter()
            .enumerate()
            .map(|(i, m)| {
                m.and_then(|_| spread_px.get(i).copied())
                    .filter(|s| s.is_finite())
                    .map(|s| 1.0 / (s * s + CONSISTENCY_FLOOR_PX * CONSISTENCY_FLOOR_PX))
            })
            .collect();
        let got: Vec<f64> = raw.iter().flatten().copied().collect();
        if got.is_empty() {
            return;
        }
        let mean = got.iter().sum::<f64>() / got.len() as f64;
        for (m, w) in self.points.iter_mut().zip(&raw) {
            if let (Some(m), Some(w)) = (m.as_mut(), w) {
                m.weight = w / mean;
            }
        }
    }

    /// Points in the model (calibrated), per point.
    pub fn calibrated_mask(&self) -> Vec<bool> {
        self.points.iter().map(Option::is_some).collect()
    }

    /// The robust joint fit over the points in the model and tracked now.
    /// `None` when fewer than two points are left or they cannot tell the
    /// motions apart any more.
    pub fn fit(&self, current: &[Point], ok: &[bool]) -> Option<JointFit> {
        let obs: Vec<(PointModel, Vector2<f64>)> = self
            .points
            .iter()
            .zip(current.iter().zip(ok))
            .filter_map(|(m, (c, ok))| m.filter(|_| *ok).map(|m| (m, c - m.neutral)))
            .collect();
        if obs.len() < 2 {
            return None;
        }
        let prior: Vec<f64> = obs.iter().map(|(pm, _)| pm.weight).collect();
        let mut w = prior.clone();
        let mut sol = Vector2::zeros();
        // Residuals below this (px) are tracking noise, never down-weighted.
        let floor_px = 0.25;
        for round in 0..IRLS_ROUNDS {
            let (mut m, mut rhs) = (Matrix2::zeros(), Vector2::zeros());
            for ((pm, d), wi) in obs.iter().zip(&w) {
                let (a, b) = (pm.up, pm.right);
                m += Matrix2::new(a.dot(&a), a.dot(&b), a.dot(&b), b.dot(&b)) * *wi;
                rhs += Vector2::new(a.dot(d), b.dot(d)) * *wi;
            }
            let next = m.try_inverse().map(|inv| inv * rhs)?;
            if !next.iter().all(|v| v.is_finite()) {
                return None;
            }
            sol = next;
            if round + 1 == IRLS_ROUNDS {
                break;
            }
            let res: Vec<f64> = obs
                .iter()
                .map(|(pm, d)| (d - pm.up * sol.x - pm.right * sol.y).norm())
                .collect();
            let scale = (1.4826 * median(&res)).max(floor_px);
            let c = TUKEY_C * scale;
            for ((wi, r), p) in w.iter_mut().zip(&res).zip(&prior) {
                *wi = if *r < c {
                    p * (1.0 - (r / c).powi(2)).powi(2)
                } else {
                    0.0
                };
            }
            if w.iter().filter(|v| **v > 0.0).count() < 2 {
                return None;
            }
        }
        let (mut sw, mut swr2) = (0.0, 0.0);
        for ((pm, d), wi) in obs.iter().zip(&w) {
            swr2 += wi * (d - pm.up * sol.x - pm.right * sol.y).norm_squared();
            sw += wi;
        }
        Some(JointFit {
            s: sol.x,
            x: sol.y,
            residual: (swr2 / sw.max(1e-12)).sqrt() / self.conditioning.up_rms_px.max(1e-12),
            used: w.iter().filter(|v| **v > 0.0).count(),
        })
    }

    /// Per point in the model and tracked now, given a fit: the
    /// `(cursor_y, cursor_x)` that point alone implies with the other axis
    /// held at the fit's value (the terms whose spread the quality figures
    /// show).
    pub fn terms(&self, current: &[Point], ok: &[bool], fit: &JointFit) -> (Vec<f64>, Vec<f64>) {
        let mut ys = vec![];
        let mut xs = vec![];
        for (m, (c, ok)) in self.points.iter().zip(current.iter().zip(ok)) {
            let Some(pm) = m.filter(|_| *ok) else {
                continue;
            };
            let d = c - pm.neutral;
            let (aa, bb) = (pm.up.norm_squared(), pm.right.norm_squared());
            if aa > 0.0 {
                ys.push(1.0 - (d - pm.right * fit.x).dot(&pm.up) / aa);
            }
            if bb > 0.0 {
                xs.push((d - pm.up * fit.s).dot(&pm.right) / bb);
            }
        }
        (ys, xs)
    }
}

/// The angle, degrees in [0, 90], between two stacked vectors given their
/// squared norms `aa`, `bb` and their dot product `ab`.
fn angle_between(aa: f64, bb: f64, ab: f64) -> f64 {
    let cos = (ab / (aa * bb).sqrt()).abs().min(1.0);
    cos.acos().to_degrees()
}

/// The angle between the pooled up and right motions (the stacked
/// displacements of the points valid in all three poses that move at least
/// `params.min_point_span_px`), as [`JointModel::calibrate`] computes it,
/// whether or not a calibration would be accepted; `None` with no such
/// point or no motion at all.
pub fn pooled_angle_deg(
    neutral: &[Point],
    up: &[Point],
    right: &[Point],
    valid: &[bool],
    params: &MappingParams,
) -> Option<f64> {
    let (mut aa, mut bb, mut ab) = (0.0, 0.0, 0.0);
    for i in 0..neutral
        .len()
        .min(up.len())
        .min(right.len())
        .min(valid.len())
    {
        let (a, b) = (up[i] - neutral[i], right[i] - neutral[i]);
        if !valid[i] || a.norm().max(b.norm()) < params.min_point_span_px {
            continue;
        }
        aa += a.norm_squared();
        bb += b.norm_squared();
        ab += a.dot(&b);
    }
    (aa > 0.0 && bb > 0.0).then(|| angle_between(aa, bb, ab))
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let n = s.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64) -> Point {
        Point::new(x, y)
    }

    fn params() -> MappingParams {
        MappingParams {
            min_points: 3,
            ..MappingParams::default()
        }
    }

    /// Six points whose right motion is coupled to their up motion by `c`
    /// (right = lateral + c * up), with up and lateral varying per point.
    type Fields = Vec<(Vector2<f64>, Vector2<f64>)>;

    fn coupled(c: f64) -> (Vec<Point>, Vec<Point>, Vec<Point>, Fields) {
        let mut n = vec![];
        let mut u = vec![];
        let mut r = vec![];
        let mut fields = vec![];
        for i in 0..6 {
            let k = i as f64;
            let up = Vector2::new(0.5 * (k - 2.5), -(8.0 + 2.0 * k));
            let lat = Vector2::new(6.0 + k, 0.3 * k);
            let right = lat + up * c;
            let base = p(40.0 * k, 100.0 + 10.0 * k);
            n.push(base);
            u.push(base + up);
            r.push(base + right);
            fields.push((up, lat));
        }
        (n, u, r, fields)
    }

    #[test]
    fn undoes_coupling_exactly_where_the_points_move_as_calibrated() {
        let (n, u, r, fields) = coupled(0.5);
        let m = JointModel::calibrate(&n, &u, &r, &[true; 6], &params()).unwrap();
        let cond = m.conditioning();
        assert!(cond.angle_deg > 30.0 && cond.angle_deg < 89.0, "{cond:?}");
        assert_eq!(cond.points, 6);
        // Intent: p = -0.4 (s = 0.4 of the up motion), q = 0.7 right; the
        // tissue moves by (p - c q) along -up plus q along the lateral field.
        let (s, q) = (0.4, 0.7);
        let cur: Vec<Point> = (0..6)
            .map(|i| n[i] + fields[i].0 * (s + 0.5 * q) + fields[i].1 * q)
            .collect();
        let f = m.fit(&cur, &[true; 6]).unwrap();
        assert!((f.s - s).abs() < 1e-9 && (f.x - q).abs() < 1e-9, "{f:?}");
        assert!(f.residual < 1e-9 && f.used == 6, "{f:?}");
    }

    #[test]
    fn a_sliding_point_and_a_lost_point_do_not_move_the_fit() {
        let (n, u, r, _) = coupled(0.25);
        let m = JointModel::calibrate(&n, &u, &r, &[true; 6], &params()).unwrap();
        let (s, q) = (0.3, 0.6);
        let mut cur: Vec<Point> = (0..6)
            .map(|i| n[i] + (u[i] - n[i]) * s + (r[i] - n[i]) * q)
            .collect();
        // Point 2 slid 15 px; point 4 is lost (its position is garbage).
        cur[2] += Vector2::new(15.0, -9.0);
        cur[4] = p(1e6, -1e6);
        let ok = [true, true, true, true, false, true];
        let f = m.fit(&cur, &ok).unwrap();
        assert!((f.s - s).abs() < 1e-6 && (f.x - q).abs() < 1e-6, "{f:?}");
        assert_eq!(f.used, 4, "the slid point is weighted out: {f:?}");
        // A plain mean of the paper's per-axis terms would be pulled away.
        let (ys, xs) = m.terms(&cur, &ok, &f);
        assert_eq!((ys.len(), xs.len()), (5, 5));
    }

    #[test]
    fn consistency_weights_trust_the_points_that_held_still() {
        let (n, u, r, _) = coupled(0.25);
        let plain = JointModel::calibrate(&n, &u, &r, &[true; 6], &params()).unwrap();
        let (s, q) = (0.3, 0.6);
        let mut cur: Vec<Point> = (0..6)
            .map(|i| n[i] + (u[i] - n[i]) * s + (r[i] - n[i]) * q)
            .collect();
        // Point 1 is off by 0.6 px: too little for Tukey to drop it.
        cur[1] += Vector2::new(0.0, 0.6);
        let err = |f: JointFit| (f.s - s).abs().max((f.x - q).abs());
        let e_plain = err(plain.fit(&cur, &[true; 6]).unwrap());
        // It scattered 2 px over the holds, the others 0.1 px.
        let mut w = plain.clone();
        w.weight_by_consistency(&[0.1, 2.0, 0.1, 0.1, 0.1, 0.1]);
        let e_w = err(w.fit(&cur, &[true; 6]).unwrap());
        assert!(e_plain > 1e-3 && e_w < e_plain / 5.0, "{e_plain} {e_w}");
        // Equal scatter everywhere: the plain fit.
        let mut same = plain.clone();
        same.weight_by_consistency(&[0.3; 6]);
        let (a, b) = (
            plain.fit(&cur, &[true; 6]).unwrap(),
            same.fit(&cur, &[true; 6]).unwrap(),
        );
        assert!((a.s - b.s).abs() < 1e-12 && (a.x - b.x).abs() < 1e-12);
    }

    #[test]
    fn refuses_only_motions_that_cannot_be_told_apart() {
        let (n, u, _, _) = coupled(0.0);
        // Right = 1.2 x up plus a hair: the same motion.
        let r: Vec<Point> = (0..6)
            .map(|i| n[i] + (u[i] - n[i]) * 1.2 + Vector2::new(0.2, 0.0))
            .collect();
        let e = JointModel::calibrate(&n, &u, &r, &[true; 6], &params()).unwrap_err();
        assert!(matches!(e, CalibrationError::Indistinct { .. }), "{e}");
        assert!(e.to_string().contains("cannot be told apart"), "{e}");
        // No right motion at all.
        let e = JointModel::calibrate(&n, &u, &n, &[true; 6], &params()).unwrap_err();
        assert!(matches!(e, CalibrationError::NoRightMotion { .. }), "{e}");
        // Strongly coupled (right mostly along up) but distinct: accepted,
        // where the paper's 30° test refuses every point.
        let (n, u, r, _) = coupled(1.0);
        let m = JointModel::calibrate(&n, &u, &r, &[true; 6], &params()).unwrap();
        assert!(m.conditioning().angle_deg > 10.0);
        let mask = super::super::mapping::orthogonal_mask(
            &n,
            &u,
            &r,
            &[true; 6],
            &MappingParams::default(),
        );
        assert!(mask.iter().filter(|m| **m).count() < 3, "{mask:?}");
    }
}
