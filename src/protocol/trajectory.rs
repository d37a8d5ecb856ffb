//! Target trajectories: where the target circle is at time `t` of a trial.
//!
//! The 1-D trial (§IV-C, Fig. 6) is a sequence of segments (stair-step
//! move-and-hold, slow sine, fast sine, arbitrary rapid transitions) that
//! tile the trial; the 2-D tasks (§IV-D) are paths in the unit square
//! traversed at constant speed. Everything here is a pure function of time
//! and, for rapid transitions only, of a seed that the caller supplies and
//! logs: the same seed always gives the same trajectory, on every platform
//! (the crate's own SplitMix64, `crate::rng`, no library RNG whose stream
//! could change). Values are
//! screen fractions, 0 at the top / left (docs/architecture.md, Conventions). This module does not
//! decide when a trial runs or how error is measured.

use super::model::{OneDof, Segment, SegmentKind, Task2d};
use crate::rng::{Rng, GOLDEN};

/// A 1-D trial trajectory for one seed, built from a validated [`OneDof`].
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory1d {
    segments: Vec<Segment>,
    plans: Vec<Plan>,
    seed: u64,
    length_s: f64,
}

#[derive(Debug, Clone, PartialEq)]
enum Plan {
    /// `entry`: where the previous segment left the target (or the first
    /// level), the start of the first step's ease.
    Stair {
        entry: f64,
    },
    Sine,
    Rapid {
        entry: f64,
        moves: Vec<Move>,
    },
}

/// One rapid transition: from `t0` the target eases from `from` to `to`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Move {
    t0: f64,
    from: f64,
    to: f64,
}

impl OneDof {
    /// The trial's trajectory for `seed` (the seed only affects rapid
    /// segments).
    pub fn trajectory(&self, seed: u64) -> Trajectory1d {
        Trajectory1d::new(&self.segments, self.trial_length_s, seed)
    }
}

impl Trajectory1d {
    fn new(segments: &[Segment], length_s: f64, seed: u64) -> Trajectory1d {
        let mut plans = Vec::with_capacity(segments.len());
        let mut prev_end: Option<f64> = None;
        for (index, seg) in segments.iter().enumerate() {
            let plan = match &seg.kind {
                SegmentKind::Stair { levels, .. } => Plan::Stair {
                    entry: prev_end.unwrap_or(levels[0]),
                },
                SegmentKind::Sine { .. } => Plan::Sine,
                SegmentKind::Rapid {
                    min,
                    max,
                    dwell_min_s,
                    dwell_max_s,
                    move_s,
                    min_jump,
                } => {
                    // Each segment draws from its own stream, so editing one
                    // segment leaves the others' sequences unchanged.
                    let mut rng = Rng::from_state(seed ^ (index as u64 + 1).wrapping_mul(GOLDEN));
                    let entry = prev_end.unwrap_or_else(|| rng.between(*min, *max));
                    let mut moves = Vec::new();
                    let (mut t, mut cur) = (seg.start_s, entry);
                    loop {
                        let t0 = t + rng.between(*dwell_min_s, *dwell_max_s);
                        if t0 >= seg.end_s {
                            break;
                        }
                        let to = next_level(&mut rng, cur, *min, *max, *min_jump);
                        moves.push(Move { t0, from: cur, to });
                        cur = to;
                        t = t0 + move_s;
                    }
                    Plan::Rapid { entry, moves }
                }
            };
            prev_end = Some(eval(seg, &plan, seg.end_s));
            plans.push(plan);
        }
        Trajectory1d {
            segments: segments.to_vec(),
            plans,
            seed,
            length_s,
        }
    }

    pub fn seed(&self) -> u64 {
        self.seed
    }

    pub fn length_s(&self) -> f64 {
        self.length_s
    }

    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// Index of the segment that contains `t_s` (segments are half-open
    /// `[start, end)`, except that the trial's end belongs to the last one),
    /// `None` outside the trial.
    pub fn segment_index_at(&self, t_s: f64) -> Option<usize> {
        if !(0.0..=self.length_s).contains(&t_s) {
            return None;
        }
        let i = self.segments.partition_point(|s| s.end_s <= t_s);
        Some(i.min(self.segments.len() - 1))
    }

    /// The segment that contains `t_s`, for per-segment metrics.
    pub fn segment_at(&self, t_s: f64) -> Option<&Segment> {
        self.segment_index_at(t_s).map(|i| &self.segments[i])
    }

    /// Target position (fraction of screen height, 0 at the top) at `t_s`
    /// seconds into the trial; before the start and after the end the target
    /// holds its first and last positions.
    pub fn target_1d(&self, t_s: f64) -> f64 {
        let t = if t_s.is_nan() {
            0.0
        } else {
            t_s.clamp(0.0, self.length_s)
        };
        let i = self.segment_index_at(t).expect("clamped into the trial");
        eval(&self.segments[i], &self.plans[i], t).clamp(0.0, 1.0)
    }
}

fn eval(seg: &Segment, plan: &Plan, t: f64) -> f64 {
    let rel = (t - seg.start_s).max(0.0);
    match (&seg.kind, plan) {
        (SegmentKind::Stair { levels, move_s }, Plan::Stair { entry }) => {
            let step = seg.duration_s() / levels.len() as f64;
            let k = ((rel / step).floor() as usize).min(levels.len() - 1);
            let from = if k == 0 { *entry } else { levels[k - 1] };
            ease(from, levels[k], progress(rel - k as f64 * step, *move_s))
        }
        (
            SegmentKind::Sine {
                center,
                amplitude,
                period_s,
                phase_deg,
            },
            Plan::Sine,
        ) => sine_at(*center, *amplitude, *period_s, *phase_deg, rel),
        (SegmentKind::Rapid { move_s, .. }, Plan::Rapid { entry, moves }) => {
            let n = moves.partition_point(|m| m.t0 <= t);
            match n.checked_sub(1).map(|i| moves[i]) {
                None => *entry,
                Some(m) => ease(m.from, m.to, progress(t - m.t0, *move_s)),
            }
        }
        _ => unreachable!("plan built from the same segment kind"),
    }
}

/// `center + amplitude * sin(2π t / period + phase)`, `t` from segment start.
pub(crate) fn sine_at(
    center: f64,
    amplitude: f64,
    period_s: f64,
    phase_deg: f64,
    t_rel: f64,
) -> f64 {
    center + amplitude * (std::f64::consts::TAU * t_rel / period_s + phase_deg.to_radians()).sin()
}

/// Fraction of a move of `move_s` seconds done after `dt`; instantaneous
/// moves (`move_s == 0`) are done at once.
fn progress(dt: f64, move_s: f64) -> f64 {
    if move_s <= 0.0 {
        1.0
    } else {
        (dt / move_s).clamp(0.0, 1.0)
    }
}

/// Cosine ease: starts and ends at rest, so the target never jerks.
fn ease(from: f64, to: f64, u: f64) -> f64 {
    from + (to - from) * 0.5 * (1.0 - (std::f64::consts::PI * u).cos())
}

/// A level in `[min, max]` at least `min_jump` from `cur`, uniform over the
/// admissible set (no rejection loop, so the stream length is fixed).
fn next_level(rng: &mut Rng, cur: f64, min: f64, max: f64, min_jump: f64) -> f64 {
    let below = ((cur - min_jump) - min).max(0.0);
    let above = (max - (cur + min_jump)).max(0.0);
    let u = rng.uniform() * (below + above);
    if below + above <= 0.0 {
        // Only reachable at min_jump == half the range from the centre.
        if cur - min > max - cur {
            min
        } else {
            max
        }
    } else if u < below {
        min + u
    } else {
        cur + min_jump + (u - below)
    }
}

impl Task2d {
    /// Seconds from the start of the task until the target stops for good.
    pub fn duration_s(&self) -> f64 {
        self.hold_start_s + path_length(&self.points) / self.speed + self.hold_end_s
    }

    /// Target position `(x, y)` at `t_s`, screen fractions with 0 at the top
    /// left: it waits `hold_start_s` at the first point, then moves along the
    /// path at `speed`, then stays at the last point.
    pub fn target_2d(&self, t_s: f64) -> (f64, f64) {
        let t = if t_s.is_nan() { 0.0 } else { t_s };
        let s = ((t - self.hold_start_s) * self.speed).max(0.0);
        point_at_distance(&self.points, s)
    }
}

fn point_at_distance(points: &[(f64, f64)], mut s: f64) -> (f64, f64) {
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = dist(a, b);
        if s <= len && len > 0.0 {
            let u = s / len;
            return (a.0 + (b.0 - a.0) * u, a.1 + (b.1 - a.1) * u);
        }
        s -= len;
    }
    *points.last().expect("validated: at least 2 points")
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    (b.0 - a.0).hypot(b.1 - a.1)
}

pub(crate) fn path_length(points: &[(f64, f64)]) -> f64 {
    points.windows(2).map(|w| dist(w[0], w[1])).sum()
}

/// Out-and-back legs from neutral, which the 2-DOF mapping puts at the
/// bottom-left corner (docs/architecture.md, Conventions: x = 0 at neutral, y = 1 at neutral), to the
/// screen edge along each direction (degrees counter-clockwise from right).
pub(crate) fn workspace_points(directions_deg: &[f64]) -> Vec<(f64, f64)> {
    let origin = (0.0, 1.0);
    let mut points = vec![origin];
    for d in directions_deg {
        let (s, c) = d.to_radians().sin_cos();
        // Distance along the ray to the first screen edge it meets.
        let reach_x = if c > 1e-12 { 1.0 / c } else { f64::INFINITY };
        let reach_y = if s > 1e-12 { 1.0 / s } else { f64::INFINITY };
        let r = reach_x.min(reach_y);
        let edge = (snap(r * c), snap(1.0 - r * s));
        points.push(edge);
        points.push(origin);
    }
    points
}

/// Clamps to the screen and removes rounding dust (`2e-16` → `0`) so that
/// logged paths read as the corners they are.
fn snap(v: f64) -> f64 {
    let v = v.clamp(0.0, 1.0);
    if v < 1e-12 {
        0.0
    } else if v > 1.0 - 1e-12 {
        1.0
    } else {
        v
    }
}

/// The stylized block U of Fig. 9: down the left side, across the bottom,
/// up the right side.
pub(crate) fn letter_u_points(margin: f64) -> Vec<(f64, f64)> {
    let (lo, hi) = (margin, 1.0 - margin);
    vec![(lo, lo), (lo, hi), (hi, hi), (hi, lo)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ease_hits_both_ends_and_the_midpoint() {
        assert_eq!(ease(0.2, 0.8, 0.0), 0.2);
        assert!((ease(0.2, 0.8, 1.0) - 0.8).abs() < 1e-12);
        assert!((ease(0.2, 0.8, 0.5) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn next_level_respects_min_jump_and_range() {
        let mut rng = Rng::from_state(7);
        let mut cur = 0.5;
        for _ in 0..10_000 {
            let next = next_level(&mut rng, cur, 0.1, 0.9, 0.3);
            assert!((0.1..=0.9).contains(&next), "{next}");
            assert!((next - cur).abs() >= 0.3 - 1e-12, "{cur} -> {next}");
            cur = next;
        }
    }

    #[test]
    fn workspace_legs_reach_the_edges() {
        let p = workspace_points(&[0.0, 45.0, 90.0]);
        let expect = [
            (0.0, 1.0),
            (1.0, 1.0),
            (0.0, 1.0),
            (1.0, 0.0),
            (0.0, 1.0),
            (0.0, 0.0),
            (0.0, 1.0),
        ];
        assert_eq!(p.len(), expect.len());
        for (a, b) in p.iter().zip(expect) {
            assert!(
                (a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9,
                "{a:?} vs {b:?}"
            );
        }
    }

    #[test]
    fn shallow_direction_meets_the_right_edge() {
        // 30°: tan 30° ≈ 0.577, so the ray leaves through x = 1 at y ≈ 0.423.
        let p = workspace_points(&[30.0]);
        assert!((p[1].0 - 1.0).abs() < 1e-9);
        assert!((p[1].1 - (1.0 - 30f64.to_radians().tan())).abs() < 1e-9);
    }

    #[test]
    fn point_at_distance_walks_the_polyline() {
        let pts = letter_u_points(0.25);
        assert_eq!(point_at_distance(&pts, 0.0), (0.25, 0.25));
        assert_eq!(point_at_distance(&pts, 0.25), (0.25, 0.5));
        assert_eq!(point_at_distance(&pts, 0.75), (0.5, 0.75));
        assert_eq!(point_at_distance(&pts, 99.0), (0.75, 0.25));
        assert!((path_length(&pts) - 1.5).abs() < 1e-12);
    }
}
