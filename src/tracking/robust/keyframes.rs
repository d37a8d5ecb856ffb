//! Online keyframes of the anchored tracker (`RobustParams::keyframes`,
//! issue #22): on the real isometric recording the views between the
//! calibration poses (the ramp into the contraction, the relaxation, the
//! rest the tissue does not quite return to) match neither the neutral nor
//! the plateau frame, so most points fail the forward–backward check there.
//! A frame anchored well (at least `KeyframeParams::min_frac` of the points
//! pass from some reference) whose anchored points lie, by the median, more
//! than `KeyframeParams::min_px` from their positions on every held
//! reference becomes a further reference itself, with the points that
//! passed on it at their anchored positions. The newest
//! `KeyframeParams::ring` are held (the oldest goes first); the calibration
//! poses' references are never dropped. Each link of the chain of
//! keyframes is forward–backward checked, so drift is added once per
//! keyframe (every `min_px` of motion), not once per frame, and a frame
//! near a pose is matched against the pose itself.
//!
//! Keyframes are made from the frames tracked alone, so a tracker restored
//! from a snapshot makes the same ones; the keyframes held when a snapshot
//! is taken are in it as further references (their frames beside it, like
//! the poses', `AnchoredState::keyframes` counting them), so `smg replay`
//! starts a trial with the ones the live tracker held.

use super::super::mapping::Point;
use super::{pf, quantile, AnchoredTracker, Frame};
use opencv::core::Point2f;
use opencv::prelude::MatTraitConst;

impl AnchoredTracker {
    /// After a frame whose anchored positions were used: keeps `cur` as a
    /// keyframe if it qualifies (the module docs). `acc`: per point, its
    /// anchored position if it passed.
    pub(super) fn keep_keyframe(
        &mut self,
        cur: &Frame,
        acc: &[Option<Point>],
    ) -> opencv::Result<()> {
        let Some(kp) = self.rp.keyframes else {
            return Ok(());
        };
        let n = acc.len();
        let passed = acc.iter().flatten().count();
        if kp.ring == 0 || passed == 0 || (passed as f64) < kp.min_frac * n as f64 {
            return Ok(());
        }
        let away = |pts: &mut dyn Iterator<Item = Option<Point2f>>| -> f64 {
            let v: Vec<f64> = pts
                .zip(acc)
                .filter_map(|(p, a)| match (p, a) {
                    (Some(p), Some(a)) => Some((a.x - p.x as f64).hypot(a.y - p.y as f64)),
                    _ => None,
                })
                .collect();
            if v.is_empty() {
                f64::INFINITY
            } else {
                quantile(&v, 0.5)
            }
        };
        let mut nearest = away(&mut self.ref_pts.iter().map(|p| Some(*p)));
        for r in &self.extra {
            nearest = nearest.min(away(&mut r.pts.iter().copied()));
        }
        if nearest <= kp.min_px {
            return Ok(());
        }
        let image = cur.imgs[0].try_clone()?;
        let pts = acc.iter().map(|a| a.map(pf)).collect();
        if self.keyframes() >= kp.ring {
            if let Some(oldest) = self.extra.iter().position(|r| r.keyframe) {
                self.extra.remove(oldest);
            }
        }
        self.push_reference(&image, pts, true)
    }

    /// Keyframes held now.
    pub fn keyframes(&self) -> usize {
        self.extra.iter().filter(|r| r.keyframe).count()
    }
}
