//! The anchored tracker's further references (`RobustParams::multi_reference`,
//! issue #22): the other calibration poses' frames with the points where
//! the tracker had them there. Adding one (its pyramid and derivatives,
//! whole, once), and carrying them through a snapshot: the saved state
//! lists each reference's points (`AnchoredState::extra_references`), the
//! snapshot holds their frames (`AnchoredSnapshot::extra`), so that a
//! tracker rebuilt from a recording's start solves from the same frames
//! and points as the live one, bit for bit. The per-frame use of the
//! references is `AnchoredTracker::anchored_multi` in the parent module.
//! Also the forward–backward tolerance, which `RobustParams::fb_per_px`
//! widens with the displacement from the reference.

use opencv::core::{Mat, Point2f};

use super::super::exact::F32;
use super::super::lk::build_pyramid_for;
use super::{
    AnchoredState, AnchoredTracker, Frame, GrayFrame, Reference, RobustParams, StateError,
};

impl RobustParams {
    /// The forward–backward tolerance of a point solved from `from` (its
    /// position on the reference) to `to`: `fb_max_px`, plus `fb_per_px`
    /// per px of displacement when that is set.
    pub(crate) fn fb_tolerance(&self, from: Point2f, to: Point2f) -> f64 {
        if self.fb_per_px == 0.0 {
            return self.fb_max_px;
        }
        let d = ((to.x - from.x).powi(2) + (to.y - from.y).powi(2)).sqrt() as f64;
        self.fb_max_px + self.fb_per_px * d
    }
}

impl AnchoredTracker {
    /// Adds `frame` as a further reference with per point its position on
    /// it (`None`: never solved from it): a keyframe after the others, a
    /// calibration pose's after the other poses' (before the keyframes).
    pub(super) fn push_reference(
        &mut self,
        frame: &Mat,
        pts: Vec<Option<Point2f>>,
        keyframe: bool,
    ) -> opencv::Result<()> {
        use opencv::prelude::MatTraitConst;
        if frame.size()? != self.size
            || frame.typ() != self.reference.typ
            || pts.len() != self.ref_pts.len()
        {
            return Err(opencv::Error::new(
                opencv::core::StsUnmatchedSizes,
                format!(
                    "a further reference ({}x{}, {} points) must match the reference frame \
                     ({}x{}, {} points)",
                    frame.cols(),
                    frame.rows(),
                    pts.len(),
                    self.size.width,
                    self.size.height,
                    self.ref_pts.len()
                ),
            ));
        }
        let mut f = Frame::new(
            build_pyramid_for(frame, &self.lk)?,
            None,
            self.win,
            self.solver,
            &self.lk,
        )?;
        f.derive_all(&mut self.work.scharr)?;
        let at = if keyframe {
            self.extra.len()
        } else {
            self.extra.iter().filter(|r| !r.keyframe).count()
        };
        self.extra.insert(
            at,
            Reference {
                frame: f,
                pts,
                gray: GrayFrame::of(frame)?,
                keyframe,
            },
        );
        Ok(())
    }

    /// The further references' points as a snapshot saves them.
    pub(super) fn saved_references(&self) -> Vec<Vec<Option<[F32; 2]>>> {
        self.extra
            .iter()
            .map(|r| {
                r.pts
                    .iter()
                    .map(|p| p.map(|p| [F32(p.x), F32(p.y)]))
                    .collect()
            })
            .collect()
    }

    /// Puts back the further references of `state`, on `frames`.
    pub(super) fn restore_references(
        &mut self,
        state: &AnchoredState,
        frames: &[Mat],
    ) -> Result<(), StateError> {
        let saved = &state.extra_references;
        let bad = |what: String| StateError::Invalid {
            field: "extra_references".into(),
            what,
        };
        if saved.len() != frames.len() {
            return Err(bad(format!(
                "{} further references, but {} of their frames",
                saved.len(),
                frames.len()
            )));
        }
        let keys = state.keyframes;
        if keys > saved.len() {
            return Err(StateError::Invalid {
                field: "keyframes".into(),
                what: format!("{keys}, but {} further references", saved.len()),
            });
        }
        if saved.len() > keys && !self.rp.multi_reference {
            return Err(bad(format!(
                "{} further references, but `tracking.robust.multi_reference` is off",
                saved.len() - keys
            )));
        }
        if keys > 0 && self.rp.keyframes.is_none() {
            return Err(StateError::Invalid {
                field: "keyframes".into(),
                what: format!("{keys}, but `tracking.robust.keyframes` is off"),
            });
        }
        let n = self.ref_pts.len();
        for (k, (pts, frame)) in saved.iter().zip(frames).enumerate() {
            if pts.len() != n {
                return Err(bad(format!(
                    "reference {}: {} entries for {n} reference points",
                    k + 1,
                    pts.len()
                )));
            }
            if pts.iter().flatten().flatten().any(|v| !v.0.is_finite()) {
                return Err(bad(format!("reference {}: a value is not finite", k + 1)));
            }
            let pts = pts
                .iter()
                .map(|p| p.map(|[x, y]| Point2f::new(x.0, y.0)))
                .collect();
            self.push_reference(frame, pts, k >= saved.len() - keys)
                .map_err(|e| bad(format!("reference {}: {}", k + 1, e.message)))?;
        }
        Ok(())
    }
}
