//! The fallback probe (`RobustParams::fallback_probe`, issue #26): where
//! the tissue no longer looks like the reference (the real isometric
//! recording's contraction), most frames fall back to the frame-to-frame
//! positions, and the anchored solve, the backward check and the
//! re-finding made on them are thrown away, the failing points running LK
//! to its iteration cap. With the probe on (a stride `k` of 2 or more),
//! while the last frame fell back, a frame first solves only every `k`-th
//! point from the reference, with the check. Only if enough of those pass
//! (`probe_could_pass`: as many as would make `min_anchored` of all the
//! points at their rate, and one) are the other points solved, from the
//! same guesses, and the re-finding made as without the probe; otherwise
//! the frame falls back at once, its `FrameStats::anchored` the probed
//! points that passed, none re-found. On the real isometric recording
//! (18 points) 144 of 196 frames fall back, and on those 0 to 2 points
//! pass the check: there is never anything to re-find (re-finding starts
//! from `min_anchored` passed points, 4), and the solves thrown away are
//! the anchored one and the backward check, the failing points running LK
//! to its iteration cap.
//!
//! A frame the probe lets through is solved exactly as without it (the
//! same solves from the same guesses, point by point: LK's arithmetic for
//! one point does not read the others), so the positions leave the
//! default's only from a frame the probe sent back on which the full solve
//! would have passed: a return from fallback comes a frame or more later.
//! Both trackers have it: the one-reference tracker solves the probed
//! points from the neutral frame, the default (further references,
//! keyframes) takes each probed point through its references in order, as
//! it would with the others; frame by frame and in the split batch
//! (`pipeline::track_frames_split`), which gives the same numbers.

use super::RobustParams;

impl RobustParams {
    /// The probe's stride on a frame after one that did (`last_fell_back`)
    /// or did not fall back: `None` where every point is solved at once.
    pub(crate) fn probe_stride(&self, last_fell_back: bool) -> Option<usize> {
        (self.anchor && self.fallback_probe >= 2 && last_fell_back)
            .then_some(self.fallback_probe as usize)
    }

    /// Whether a frame whose probe saw `passed` of its `probed` points pass
    /// the check (of `n` points) could pass: at least one did, and at their
    /// rate all the points would give `min_anchored` (no frame passes with
    /// fewer before re-finding, which only starts from there). A frame this
    /// refuses has fewer than `min_anchored` passed points: it falls back.
    pub(crate) fn probe_could_pass(&self, passed: usize, probed: usize, n: usize) -> bool {
        passed > 0 && passed * n >= self.min_anchored * probed
    }
}

/// Whether point `i` is one the probe of stride `k` solves.
pub(crate) fn probed(i: usize, k: usize) -> bool {
    i.is_multiple_of(k)
}
