//! What a 2-DOF calibration would give if it were finished now: the live
//! figures of the 2-DOF calibration screen. From the neutral and up poses
//! captured so far and the right pose (captured, or else the current frame
//! as the right pose "if captured now"), it calibrates the session's 2-DOF
//! mapping (`mapping::Mapping2`, the paper's or the joint fit) and reports
//! the conditioning (the angle between the pooled up and right motions,
//! shown for either mapping), the cursor the mapping puts at each of the
//! three poses (the paper's mapping shows its coupling here: the up pose
//! moves x, the right pose moves y), the cursor and the joint fit's residual
//! for the current frame once all three poses are captured, or the reason
//! the calibration would be refused.
//!
//! Pure geometry over point positions, no IO; the engine fills it into the
//! calibration display, the TUI draws it. It neither captures nor accepts
//! anything.

use super::joint::pooled_angle_deg;
use super::mapping::{Mapping2, MappingParams, Point, TwoDofMapping};

/// The live figures of a 2-DOF calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Calib2dPreview {
    /// The mapping the figures are for (the session's).
    pub mapping: TwoDofMapping,
    /// The right pose is the current frame (not captured yet).
    pub right_is_live: bool,
    /// Angle between the pooled up and right motions, degrees (`None`: the
    /// right pose has not moved any point).
    pub angle_deg: Option<f64>,
    /// The joint mapping's refusal threshold for that angle, degrees.
    pub min_angle_deg: f64,
    /// The cursor `(x, y)` the calibrated mapping gives at the neutral, up
    /// and right poses (ideal: `(0, 1)`, `(0, 0)`, `(1, 1)`); `None` where
    /// it gives none or the calibration would be refused.
    pub at_poses: [Option<(f64, f64)>; 3],
    /// Once every pose is captured: the cursor `(x, y)` for the current
    /// frame (unclamped, so overshoot shows).
    pub now: Option<(f64, f64)>,
    /// The joint fit's weighted RMS residual for the current frame, as a
    /// fraction of the RMS up motion (joint mapping, every pose captured).
    pub residual: Option<f64>,
    /// Why the calibration would be refused, if it would.
    pub refusal: Option<String>,
}

impl Calib2dPreview {
    /// `right` is the captured right pose, or `None` to take `live` as the
    /// right pose. `valid` is per point: tracked in the captured poses.
    /// `live_ok` is per point: tracked in `live`.
    pub fn compute(
        neutral: &[Point],
        up: &[Point],
        right: Option<&[Point]>,
        valid: &[bool],
        live: &[Point],
        live_ok: &[bool],
        params: &MappingParams,
    ) -> Self {
        let right_is_live = right.is_none();
        let r = right.unwrap_or(live);
        let valid: Vec<bool> = (0..neutral.len())
            .map(|i| {
                valid.get(i).copied().unwrap_or(false)
                    && (!right_is_live || live_ok.get(i).copied().unwrap_or(false))
            })
            .collect();
        let angle_deg = pooled_angle_deg(neutral, up, r, &valid, params);
        let mut out = Self {
            mapping: params.two_dof,
            right_is_live,
            angle_deg,
            min_angle_deg: params.min_joint_angle_deg,
            at_poses: [None; 3],
            now: None,
            residual: None,
            refusal: None,
        };
        let m = match Mapping2::calibrate(neutral, up, r, &valid, params) {
            Ok(m) => m,
            Err(e) => {
                out.refusal = Some(e.to_string());
                return out;
            }
        };
        for (k, pose) in [neutral, up, r].into_iter().enumerate() {
            out.at_poses[k] = m.cursor(pose, &valid).map(|s| (s.raw_x, s.raw_y));
        }
        if !right_is_live {
            out.now = m.cursor(live, live_ok).map(|s| (s.raw_x, s.raw_y));
            out.residual = m
                .joint()
                .and_then(|j| j.fit(live, live_ok))
                .map(|f| f.residual);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    fn params(kind: TwoDofMapping) -> MappingParams {
        MappingParams {
            min_points: 3,
            two_dof: kind,
            ..MappingParams::default()
        }
    }

    /// Six points: up straight up by `a_i`, the lateral field straight
    /// right by `b_i`, and the right pose moving `lateral + c * up`.
    struct Known {
        n: Vec<Point>,
        u: Vec<Point>,
        r: Vec<Point>,
        a: Vec<f64>,
        b: Vec<f64>,
        c: f64,
    }

    fn known(c: f64) -> Known {
        let a: Vec<f64> = (0..6).map(|i| 8.0 + 2.0 * i as f64).collect();
        let b: Vec<f64> = (0..6).map(|i| 10.0 + i as f64).collect();
        let n: Vec<Point> = (0..6)
            .map(|i| Point::new(40.0 * i as f64, 100.0 + 7.0 * i as f64))
            .collect();
        let u = (0..6).map(|i| n[i] + Vector2::new(0.0, -a[i])).collect();
        let r = (0..6)
            .map(|i| n[i] + Vector2::new(b[i], -c * a[i]))
            .collect();
        Known { n, u, r, a, b, c }
    }

    fn close(got: Option<(f64, f64)>, want: (f64, f64)) -> bool {
        got.is_some_and(|(x, y)| (x - want.0).abs() < 1e-9 && (y - want.1).abs() < 1e-9)
    }

    #[test]
    fn a_known_coupled_calibration_gives_its_angle_and_the_paper_mappings_cross_talk() {
        let k = known(0.25);
        let ok = [true; 6];
        // Right not captured: the current frame is the right pose.
        let pv = Calib2dPreview::compute(
            &k.n,
            &k.u,
            None,
            &ok,
            &k.r,
            &ok,
            &params(TwoDofMapping::Paper),
        );
        assert!(pv.right_is_live && pv.refusal.is_none(), "{pv:?}");
        // cos = c Σa² / sqrt(Σa² · Σ(b² + c²a²)).
        let saa: f64 = k.a.iter().map(|a| a * a).sum();
        let sbb: f64 = k.b.iter().map(|b| b * b).sum::<f64>() + k.c * k.c * saa;
        let want = (k.c * saa / (saa * sbb).sqrt()).acos().to_degrees();
        assert!((pv.angle_deg.unwrap() - want).abs() < 1e-9, "{pv:?} {want}");
        // The paper's mapping: neutral at (0, 1); the up pose moves x by the
        // mean of c a² / (b² + c² a²); the right pose moves y to 1 - c.
        let x_at_up = (0..6)
            .map(|i| k.c * k.a[i].powi(2) / (k.b[i].powi(2) + (k.c * k.a[i]).powi(2)))
            .sum::<f64>()
            / 6.0;
        assert!(close(pv.at_poses[0], (0.0, 1.0)), "{pv:?}");
        assert!(close(pv.at_poses[1], (x_at_up, 0.0)), "{pv:?} {x_at_up}");
        assert!(close(pv.at_poses[2], (1.0, 1.0 - k.c)), "{pv:?}");
        assert_eq!((pv.now, pv.residual), (None, None));
        // The joint mapping puts every pose where it belongs.
        let pj = Calib2dPreview::compute(
            &k.n,
            &k.u,
            None,
            &ok,
            &k.r,
            &ok,
            &params(TwoDofMapping::Joint),
        );
        assert_eq!(pj.angle_deg, pv.angle_deg);
        for (got, want) in pj.at_poses.iter().zip([(0.0, 1.0), (0.0, 0.0), (1.0, 1.0)]) {
            assert!(close(*got, want), "{pj:?}");
        }
    }

    #[test]
    fn once_captured_the_current_frame_gets_a_cursor_and_a_residual() {
        let k = known(0.5);
        let ok = [true; 6];
        // Intent x = 0.6, y = 0.3 of the screen (s = 0.7 of the up motion):
        // the tissue moves s up plus x of the (coupled) right motion.
        let (x, s) = (0.6, 0.7);
        let mut live: Vec<Point> = (0..6)
            .map(|i| k.n[i] + (k.u[i] - k.n[i]) * s + (k.r[i] - k.n[i]) * x)
            .collect();
        let pj = Calib2dPreview::compute(
            &k.n,
            &k.u,
            Some(&k.r),
            &ok,
            &live,
            &ok,
            &params(TwoDofMapping::Joint),
        );
        assert!(!pj.right_is_live && pj.refusal.is_none(), "{pj:?}");
        assert!(close(pj.now, (x, 1.0 - s)), "{pj:?}");
        assert!(pj.residual.unwrap() < 1e-9, "{pj:?}");
        // Every point 1 px off the model, alternately: a residual of 1 px
        // over the RMS up motion.
        for (i, p) in live.iter_mut().enumerate() {
            p.x += if i % 2 == 0 { 1.0 } else { -1.0 };
        }
        let pj = Calib2dPreview::compute(
            &k.n,
            &k.u,
            Some(&k.r),
            &ok,
            &live,
            &ok,
            &params(TwoDofMapping::Joint),
        );
        let up_rms = (k.a.iter().map(|a| a * a).sum::<f64>() / 6.0).sqrt();
        let res = pj.residual.unwrap();
        assert!(res > 0.3 / up_rms && res < 1.05 / up_rms, "{pj:?}");
        // At coupling 1 the paper's 30° test refuses every point; the
        // reason is given, and the angle still.
        let k = known(1.0);
        let pv = Calib2dPreview::compute(
            &k.n,
            &k.u,
            None,
            &ok,
            &k.r,
            &ok,
            &params(TwoDofMapping::Paper),
        );
        let why = pv.refusal.as_deref().unwrap_or("");
        assert!(why.contains("points move within"), "{pv:?}");
        assert!(pv.angle_deg.is_some() && pv.at_poses == [None; 3], "{pv:?}");
    }
}
