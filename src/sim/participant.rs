//! The simulated participant: drives the phantom's pose (a [`PoseFn`] for
//! [`crate::frames::SyntheticSource::with_script`]) from what the
//! participant's display shows, which the runner reports after every input
//! ([`SimParticipant::observe`]).
//!
//! It behaves like a person, within reason: it holds the neutral, up, down
//! and right poses when the calibration display asks for them, with the
//! small unsteadiness of a real hold; it moves freely in practice; in trials
//! it follows the target it saw a reaction delay ago (about 200 ms),
//! extrapolating its motion (people anticipate smooth targets), moves with a
//! smooth first-order lag, overshoots when the target reverses, and adds
//! slow motor noise. Skill is the set of those numbers ([`Profile`]); the
//! motion range is the phantom's `amp` (large or tiny tissue motion, as the
//! paper's figure 7 spans), chosen with the source. Some placements can be
//! made weak ([`Weakness`]): the participant barely moves there, so
//! calibrations are rejected and the recalibration and not-viable paths
//! run.
//!
//! Not here: what the investigator does (see `investigator`), rendering
//! (the phantom's), and anything the participant could not see.

use std::collections::{BTreeMap, VecDeque};
use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};

use crate::frames::phantom::Pose as PhantomPose;
use crate::frames::synthetic::PoseFn;
use crate::protocol::{PlanKind, Pose};
use crate::rng::Rng;
use crate::session::engine::{Display, PointColour, View};
use crate::session::Label;

/// How a placement (or one motion at it) goes for this participant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Weakness {
    /// Barely moves at every attempt: the calibrations are rejected until
    /// the combination is recorded not viable.
    NotViable,
    /// Barely moves at the first `n` calibration attempts, then well.
    Recalibrate(u32),
    /// The probe's first `n` spots at this placement see no moving
    /// tissue (issue 20: a poor placement): the participant's motion
    /// barely shows until the probe is moved. The probe moves when the
    /// investigator repositions it at the attach step
    /// ([`SimParticipant::reposition`]) and before each calibration
    /// attempt after the first (a rejected attempt is followed by
    /// adjusting the probe), so without repositioning this costs `n`
    /// calibration attempts, like `Recalibrate(n)`.
    Misplaced(u32),
}

/// Pose scale of a weak attempt: a few tenths of a pixel of tissue motion.
const WEAK_SCALE: f64 = 0.02;

/// A simulated participant's motor behaviour. Poses are in the phantom's
/// units: `p` from -1 (up) to +1 (down), `q` from 0 (neutral) to +1 (right).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Profile {
    /// Name shown in the session's events (`skilled`, `unskilled`).
    pub name: String,
    /// Visual reaction delay, s (people: about 0.2 s).
    pub reaction_s: f64,
    /// Time constant of the first-order movement towards the aim, s.
    pub time_constant_s: f64,
    /// Fraction of the reaction delay made up by predicting smooth target
    /// motion (0: none, 1: perfect prediction); movements that start from
    /// a hold are seen only after the full delay.
    pub anticipation: f64,
    /// Overshoot at a reversal of the target, as a fraction of the last
    /// movement's extent.
    pub overshoot: f64,
    /// Slow motor noise while moving, standard deviation in pose units.
    pub noise: f64,
    /// Unsteadiness of a held pose, standard deviation in pose units.
    pub tremor: f64,
    /// Reaction delay to a target that starts moving from a hold, s: a
    /// movement one cannot predict is answered later than a smooth one is
    /// tracked (paper fig. 4: the rapid segment is the hardest). The
    /// larger of this and `reaction_s` applies.
    #[serde(default)]
    pub step_reaction_s: f64,
    /// How motor noise worsens with the target's speed: the noise's
    /// standard deviation is `noise * (1 + speed_noise * v)`, `v` the seen
    /// target's speed in pose units per second (paper fig. 4: every
    /// participant's error grew with each faster segment).
    #[serde(default)]
    pub speed_noise: f64,
    /// How prediction worsens with the target's speed: the anticipation
    /// in force is `anticipation / (1 + speed_lag * v)`.
    #[serde(default)]
    pub speed_lag: f64,
    /// Fatigue: the reaction delay, the movement's time constant and the
    /// motor noise grow by this fraction per hour of session time.
    #[serde(default)]
    pub fatigue_per_h: f64,
    /// Placement (`SCM`) → factor on noise and tremor there (how well this
    /// person's tissue at that placement serves; 1 where absent).
    #[serde(default)]
    pub placement_noise: BTreeMap<String, f64>,
    /// How much of the placement's noise factor also slows this person's
    /// control there: the reaction delays and the movement's time constant
    /// are times `1 + placement_lag * (f - 1)`, `f` the `placement_noise`
    /// factor (0: the placement changes only the noise, as before the
    /// cohort's refit; paper fig. 3-4: a participant's best placement is
    /// better on every segment, the rapid one included).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub placement_lag: f64,
    /// Placement → factor on the pose there: the size of the motions this
    /// person makes at that placement (1 where absent; the tissue motion at
    /// a full pose is the phantom's `amp` times this).
    #[serde(default)]
    pub placement_range: BTreeMap<String, f64>,
    /// 2-DOF signal coupling (paper fig. 7, participants 3-5): while
    /// following or practising in 2-DOF, the horizontal pose picks up this
    /// fraction of the vertical one (moving up also moves right), so a
    /// quadrant of the workspace is out of reach.
    #[serde(default)]
    pub coupling_2d: f64,
    /// 2-DOF binding (paper fig. 7, participants 6-8): the largest
    /// horizontal pose reached while following or practising in 2-DOF, as
    /// a fraction of the calibrated right pose (`None`: no limit).
    #[serde(default)]
    pub reach_2d: Option<f64>,
    /// Placement (`SCM`) or placement and motion label
    /// (`SCM.selfSelected`) → weakness there.
    pub weak: BTreeMap<String, Weakness>,
    pub seed: u64,
}

impl Profile {
    /// Quick, predictive, steady: scores well under the paper's 5.5 %.
    pub fn skilled(seed: u64) -> Profile {
        Profile {
            name: "skilled".into(),
            reaction_s: 0.2,
            time_constant_s: 0.04,
            anticipation: 0.95,
            overshoot: 0.05,
            noise: 0.015,
            tremor: 0.01,
            weak: BTreeMap::new(),
            seed,
            ..Profile::still()
        }
    }

    /// Slower, less predictive, noisier.
    pub fn unskilled(seed: u64) -> Profile {
        Profile {
            name: "unskilled".into(),
            reaction_s: 0.3,
            time_constant_s: 0.15,
            anticipation: 0.4,
            overshoot: 0.25,
            noise: 0.05,
            tremor: 0.03,
            weak: BTreeMap::new(),
            seed,
            ..Profile::still()
        }
    }

    /// No reaction delay, no lag, no noise, nothing worsening: the base
    /// the named profiles are built on.
    pub fn still() -> Profile {
        Profile {
            name: "still".into(),
            reaction_s: 0.0,
            time_constant_s: 1e-3,
            anticipation: 0.0,
            overshoot: 0.0,
            noise: 0.0,
            tremor: 0.0,
            step_reaction_s: 0.0,
            speed_noise: 0.0,
            speed_lag: 0.0,
            fatigue_per_h: 0.0,
            placement_noise: BTreeMap::new(),
            placement_lag: 0.0,
            placement_range: BTreeMap::new(),
            coupling_2d: 0.0,
            reach_2d: None,
            weak: BTreeMap::new(),
            seed: 0,
        }
    }

    /// A per-placement factor (`placement_noise`, `placement_range`),
    /// compared without regard to case; 1 where absent.
    fn factor(map: &BTreeMap<String, f64>, placement: Option<&str>) -> f64 {
        placement
            .and_then(|p| map.iter().find(|(k, _)| k.eq_ignore_ascii_case(p)))
            .map_or(1.0, |(_, v)| *v)
    }

    /// The weakness that applies at `placement` with motion label `motion`.
    /// Keys compare without regard to case.
    pub fn weakness(&self, placement: &str, motion: &str) -> Option<Weakness> {
        let find = |key: &str| {
            self.weak
                .iter()
                .find(|(k, _)| k.eq_ignore_ascii_case(key))
                .map(|(_, w)| *w)
        };
        find(&format!("{placement}.{motion}")).or_else(|| find(placement))
    }
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// What the participant is trying to do.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Goal {
    /// Rest at neutral.
    Rest,
    Hold(PhantomPose),
    /// Follow a target, given as the pose that puts the cursor on it.
    Follow(PhantomPose),
    /// Free practice.
    Practice {
        two_dof: bool,
    },
}

/// The pose that puts the 1-DOF cursor at `y` (0 at up, 1 at down).
fn pose_1d(y: f64) -> PhantomPose {
    PhantomPose {
        p: 2.0 * y - 1.0,
        q: 0.0,
    }
}

/// The pose that puts the 2-DOF cursor at (`x`, `y`): x 0 at neutral, 1 at
/// right; y 0 at up, 1 at neutral.
fn pose_2d(x: f64, y: f64) -> PhantomPose {
    PhantomPose { p: y - 1.0, q: x }
}

fn calibration_pose(p: Pose) -> PhantomPose {
    match p {
        Pose::Neutral => PhantomPose::default(),
        Pose::Up => PhantomPose { p: -1.0, q: 0.0 },
        Pose::Down => PhantomPose { p: 1.0, q: 0.0 },
        Pose::Right => PhantomPose { p: 0.0, q: 1.0 },
    }
}

struct Inner {
    profile: Profile,
    /// Session time = source time + this.
    offset_s: f64,
    /// What the display asked, by session time.
    cues: VecDeque<(f64, Goal)>,
    /// Pose scale now (1, or small at a weak attempt).
    scale: f64,
    attempts: BTreeMap<String, u32>,
    /// Probe spots tried per placement (for [`Weakness::Misplaced`]).
    spots: BTreeMap<String, u32>,
    /// Make the placement's motion a few times at the attach step (the
    /// investigator asks for it to read the placement's suitability).
    attach_motion: bool,
    /// The attach step being watched (its index).
    attach: Option<usize>,
    /// The calibration being watched: (step index, any pose captured yet).
    calibration: Option<(usize, bool)>,
    last_hold: PhantomPose,
    // Movement state.
    last_t: Option<f64>,
    pose: PhantomPose,
    noise: (f64, f64),
    /// Overshoot offset, decaying; with the aim's last direction and the
    /// aim where it last reversed, per axis.
    kick: (f64, f64),
    dir: (f64, f64),
    turn_at: (f64, f64),
    last_aim: Option<PhantomPose>,
    /// The placement of the step on show, and whether a 2-DOF task (or its
    /// practice) is on the participant's display.
    placement: Option<String>,
    task_2d: bool,
    rng: Rng,
}

/// A simulated participant shared between the runner (which reports what
/// the display shows) and the phantom (which asks for the pose per frame).
#[derive(Clone)]
pub struct SimParticipant {
    inner: Arc<Mutex<Inner>>,
}

impl SimParticipant {
    /// `offset_s`: the session time at which the source's time is 0 (the
    /// runner's start time; non-zero after a resume).
    pub fn new(profile: Profile, offset_s: f64) -> SimParticipant {
        let rng = Rng::new(profile.seed ^ 0x5171_0A27_1C1B);
        SimParticipant {
            inner: Arc::new(Mutex::new(Inner {
                profile,
                offset_s,
                cues: VecDeque::new(),
                scale: 1.0,
                attempts: BTreeMap::new(),
                spots: BTreeMap::new(),
                attach_motion: false,
                attach: None,
                calibration: None,
                last_hold: PhantomPose::default(),
                last_t: None,
                pose: PhantomPose::default(),
                noise: (0.0, 0.0),
                kick: (0.0, 0.0),
                dir: (0.0, 0.0),
                turn_at: (0.0, 0.0),
                last_aim: None,
                placement: None,
                task_2d: false,
                rng,
            })),
        }
    }

    pub fn profile(&self) -> Profile {
        self.lock().profile.clone()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The pose script for the synthetic source.
    pub fn pose_fn(&self) -> PoseFn {
        let me = self.clone();
        Arc::new(move |t| me.pose_at(t))
    }

    /// What the display shows now (the runner's view hook).
    pub fn observe(&self, view: &View) {
        self.lock().observe(view);
    }

    /// Calibration attempts seen per placement and motion.
    pub fn attempts(&self) -> BTreeMap<String, u32> {
        self.lock().attempts.clone()
    }

    /// Whether the participant makes the placement's motion a few times
    /// at the attach step (off: rests there, as before issue 20).
    pub fn set_attach_motion(&self, on: bool) {
        self.lock().attach_motion = on;
    }

    /// The investigator moved the probe at the current placement: a new
    /// spot (see [`Weakness::Misplaced`]).
    pub fn reposition(&self) {
        let mut me = self.lock();
        if let Some(p) = me.placement.clone() {
            *me.spots.entry(p.clone()).or_insert(0) += 1;
            me.scale = me.attach_scale(&p);
        }
    }

    /// Probe spots tried per placement.
    pub fn spots(&self) -> BTreeMap<String, u32> {
        self.lock().spots.clone()
    }

    /// The pose at source time `t_src`, advancing the movement to it.
    pub fn pose_at(&self, t_src: f64) -> PhantomPose {
        self.lock().pose_at(t_src)
    }

    /// Shows the participant a 1-D target at `y` (0 top, 1 bottom) at
    /// session time `t` during a trial at `placement`, without a runner:
    /// the cue [`SimParticipant::observe`] takes from a trial's display.
    /// For the model-only fit ([`crate::sim::cohort::model_trial`]).
    pub fn show_target_1d(&self, t: f64, placement: &str, y: f64) {
        let mut me = self.lock();
        me.placement = Some(placement.to_string());
        me.task_2d = false;
        me.cue(t, Goal::Follow(pose_1d(y)));
    }
}

impl Inner {
    fn observe(&mut self, view: &View) {
        let t = view.t_s;
        let mut attach_now = false;
        if let Some(step) = &view.step {
            self.placement = step.placement.clone();
            if matches!(step.kind, PlanKind::Attach) {
                attach_now = true;
                if self.attach != Some(step.index) {
                    self.attach = Some(step.index);
                    let placement = step.placement.clone().unwrap_or_else(|| step.phase.clone());
                    *self.spots.entry(placement.clone()).or_insert(0) += 1;
                    if self.attach_motion {
                        self.scale = self.attach_scale(&placement);
                    }
                }
            } else {
                self.attach = None;
            }
            if matches!(
                step.kind,
                PlanKind::Calibrate { .. } | PlanKind::Calibrate2d { .. }
            ) {
                let captured = matches!(&view.display, Display::Calibration { points, .. }
                    if points.iter().any(|p| matches!(p.colour, PointColour::Captured(_))));
                // A new attempt: a calibration step entered, or one started
                // over (its captured poses gone).
                let new_attempt = match self.calibration {
                    Some((index, had)) => index != step.index || (had && !captured),
                    None => true,
                };
                if new_attempt {
                    let placement = step.placement.clone().unwrap_or_else(|| step.phase.clone());
                    // Named as in the data files (`selfSelected`).
                    let motion = step.motion.map_or_else(
                        || step.phase.clone(),
                        |m| {
                            Label::from_id(m.id())
                                .map_or_else(|_| m.id().to_string(), |l| l.to_string())
                        },
                    );
                    let key = format!("{placement}.{motion}");
                    let n = self.attempts.entry(key).or_insert(0);
                    *n += 1;
                    let n = *n;
                    if n > 1 {
                        // After a rejected attempt the probe is adjusted.
                        *self.spots.entry(placement.clone()).or_insert(0) += 1;
                    }
                    let spot = self.spots.get(&placement).copied().unwrap_or(1);
                    self.scale = match self.profile.weakness(&placement, &motion) {
                        Some(Weakness::NotViable) => WEAK_SCALE,
                        Some(Weakness::Recalibrate(k)) if n <= k => WEAK_SCALE,
                        Some(Weakness::Misplaced(k)) if spot <= k => WEAK_SCALE,
                        _ => 1.0,
                    };
                }
                self.calibration = Some((step.index, captured));
            } else {
                self.calibration = None;
            }
        }
        let goal = match &view.display {
            // Asked for the motion a few times while the probe is placed.
            Display::Instruction { .. } if attach_now && self.attach_motion => {
                Goal::Practice { two_dof: false }
            }
            Display::Instruction { .. } => Goal::Rest,
            Display::Calibration { awaiting, .. } => {
                if let Some(p) = awaiting {
                    self.last_hold = calibration_pose(*p);
                }
                Goal::Hold(self.last_hold)
            }
            Display::Task1d { target_y, .. } => match target_y {
                Some(y) => Goal::Follow(pose_1d(*y)),
                None => Goal::Practice { two_dof: false },
            },
            // The 2-D countdown shows the path: wait for the target.
            Display::Task2d {
                countdown: Some(_), ..
            } => Goal::Rest,
            Display::Task2d { target, .. } => match target {
                Some((x, y)) => Goal::Follow(pose_2d(*x, *y)),
                None => Goal::Practice { two_dof: true },
            },
        };
        // As before the countdown showed the path: not yet the 2-D task.
        self.task_2d = matches!(
            view.display,
            Display::Task2d {
                countdown: None,
                ..
            }
        );
        self.cue(t, goal);
    }

    /// The pose scale at the attach step at `placement`: what the probe's
    /// current spot there shows of the motion (a placement's own weakness;
    /// a motion's weakness shows only at its calibration).
    fn attach_scale(&self, placement: &str) -> f64 {
        let spot = self.spots.get(placement).copied().unwrap_or(1);
        match self.profile.weak.get(placement) {
            Some(Weakness::NotViable) => WEAK_SCALE,
            Some(Weakness::Misplaced(k)) if spot <= *k => WEAK_SCALE,
            _ => 1.0,
        }
    }

    /// Notes what the display asks from session time `t` on.
    fn cue(&mut self, t: f64, goal: Goal) {
        if self.cues.back().is_none_or(|(_, g)| *g != goal) {
            self.cues.push_back((t, goal));
        }
        // Keep a few seconds: the delay reaches back well under one.
        while self.cues.len() > 2 && self.cues[1].0 < t - 3.0 {
            self.cues.pop_front();
        }
    }

    /// The cue in force at session time `t`.
    fn cue_at(&self, t: f64) -> Option<(f64, Goal)> {
        self.cues
            .iter()
            .rev()
            .find(|(at, _)| *at <= t)
            .or(self.cues.front())
            .copied()
    }

    /// Fatigue's factor at session time `t` (exactly 1 without fatigue).
    fn fatigue(&self, t: f64) -> f64 {
        1.0 + self.profile.fatigue_per_h * t.max(0.0) / 3600.0
    }

    /// How much slower than elsewhere the participant's control is at
    /// the placement on show (exactly 1 without `placement_lag`).
    fn placement_slowing(&self) -> f64 {
        let f = Profile::factor(&self.profile.placement_noise, self.placement.as_deref());
        1.0 + self.profile.placement_lag * (f - 1.0)
    }

    /// Fatigue's and the placement's factor on the delays and the time
    /// constant at session time `t`.
    fn slowing(&self, t: f64) -> f64 {
        self.fatigue(t) * self.placement_slowing()
    }

    /// The reaction delay at session time `t`.
    fn reaction(&self, t: f64) -> f64 {
        self.profile.reaction_s * self.slowing(t)
    }

    /// Speed of the target shown at session time `t`, pose units per s
    /// (0 when none is shown).
    fn target_speed(&self, t: f64) -> f64 {
        const DT: f64 = 0.1;
        match (self.target_at(t), self.target_at(t - DT)) {
            (Some(a), Some(b)) => (a.p - b.p).abs().max((a.q - b.q).abs()) / DT,
            _ => 0.0,
        }
    }

    /// Where the participant aims at time `t` (seen `reaction_s` ago).
    fn aim(&self, t: f64) -> (PhantomPose, bool) {
        let d = self.reaction(t);
        let seen = t - d;
        let Some((_, goal)) = self.cue_at(seen) else {
            return (PhantomPose::default(), false);
        };
        match goal {
            Goal::Rest => (PhantomPose::default(), false),
            Goal::Hold(p) => (p, false),
            Goal::Follow(p) => (self.follow_aim(t, p), true),
            Goal::Practice { two_dof } => {
                use std::f64::consts::TAU;
                let pose = if two_dof {
                    PhantomPose {
                        p: -0.5 + 0.4 * (TAU * t / 6.0).cos(),
                        q: 0.5 + 0.4 * (TAU * t / 6.0).sin(),
                    }
                } else {
                    PhantomPose {
                        p: 0.8 * (TAU * t / 5.0).sin(),
                        q: 0.0,
                    }
                };
                (pose, true)
            }
        }
    }

    /// The target pose shown at session time `t`, if a target was shown.
    fn target_at(&self, t: f64) -> Option<PhantomPose> {
        match self.cue_at(t)? {
            (_, Goal::Follow(p)) => Some(p),
            _ => None,
        }
    }

    /// Where a participant following a target aims at time `t`. Smooth
    /// target motion is predicted, so it is seen with the delay shortened
    /// by `anticipation` (and led by the movement's own lag); a movement
    /// that starts from a hold cannot be predicted, so until a full
    /// reaction delay has passed the participant still aims where the
    /// target was held.
    fn follow_aim(&self, t: f64, seen_late: PhantomPose) -> PhantomPose {
        let d = self.reaction(t);
        let anticipation = self.profile.anticipation.clamp(0.0, 1.0)
            / (1.0 + self.profile.speed_lag * self.target_speed(t - d));
        let seen_t = t - d * (1.0 - anticipation);
        let d_step = d.max(self.profile.step_reaction_s * self.slowing(t));
        let Some(now) = self.target_at(seen_t) else {
            return seen_late;
        };
        // Onsets of movement after a hold in (t - d, seen_t]: not seen yet.
        const STILL: f64 = 1e-4;
        let moved = |a: PhantomPose, b: PhantomPose| (a.p - b.p).abs().max((a.q - b.q).abs());
        let follows: Vec<(f64, PhantomPose)> = self
            .cues
            .iter()
            .filter_map(|(at, g)| match g {
                Goal::Follow(p) => Some((*at, *p)),
                _ => None,
            })
            .collect();
        // A hold is one cue that stayed (the display repeats no cue): the
        // target still from `tb` until it moved at `tc`.
        //
        // Only a profile that sets `step_reaction_s` sees step onsets late
        // (the paper-like cohort). `skilled` and `unskilled` (step_reaction_s
        // 0) keep the earlier model, in which a step onset is anticipated like
        // smooth motion: the tests' checks of the tracking pipeline through
        // the demo (`tests/demo_quick.rs`) were calibrated on it, and with
        // late step onsets the participant's own lag would hide what the
        // tracker does.
        const HELD_S: f64 = 0.1;
        if self.profile.step_reaction_s > 0.0 {
            for w in follows.windows(2) {
                let [(tb, b), (tc, c)] = [w[0], w[1]];
                if tc > t - d_step && tc <= seen_t && tc - tb >= HELD_S && moved(b, c) > STILL {
                    return b;
                }
            }
        }
        // Lead by the movement's lag: people aim ahead of a moving target.
        let dt = 0.05;
        let before = self.target_at(seen_t - dt).unwrap_or(now);
        // (and by the frame the display is behind)
        let lag = self.profile.time_constant_s * self.slowing(t) + 1.0 / 30.0;
        let lead = anticipation * lag / dt;
        PhantomPose {
            p: now.p + lead * (now.p - before.p),
            q: now.q + lead * (now.q - before.q),
        }
    }

    fn pose_at(&mut self, t_src: f64) -> PhantomPose {
        let t = t_src + self.offset_s;
        let (aim, moving) = self.aim(t);
        let Some(last) = self.last_t.filter(|l| t >= *l) else {
            self.last_t = Some(t);
            self.pose = aim;
            self.last_aim = Some(aim);
            return self.scaled(aim);
        };
        let dt = t - last;
        self.last_t = Some(t);
        // Overshoot: when the aim reverses, carry on a little the old way.
        if let Some(prev) = self.last_aim {
            let axes = [(aim.p - prev.p, 0usize), (aim.q - prev.q, 1usize)];
            for (delta, axis) in axes {
                if delta.abs() < 1e-4 {
                    continue;
                }
                let s = delta.signum();
                let (dir, turn, kick, now) = match axis {
                    0 => (
                        &mut self.dir.0,
                        &mut self.turn_at.0,
                        &mut self.kick.0,
                        aim.p,
                    ),
                    _ => (
                        &mut self.dir.1,
                        &mut self.turn_at.1,
                        &mut self.kick.1,
                        aim.q,
                    ),
                };
                if *dir != 0.0 && s != *dir {
                    let extent = (now - *turn).abs();
                    *kick += -s * (self.profile.overshoot * extent).min(0.2);
                    *turn = now;
                }
                if *dir == 0.0 {
                    *turn = now;
                }
                *dir = s;
            }
        }
        self.last_aim = Some(aim);
        let decay = (-dt / 0.25).exp();
        self.kick = (self.kick.0 * decay, self.kick.1 * decay);
        // Slow motor noise (Ornstein–Uhlenbeck, 0.4 s correlation).
        let tau_n = 0.4;
        let at = Profile::factor(&self.profile.placement_noise, self.placement.as_deref());
        let sd = if moving {
            let v = self.target_speed(t - self.reaction(t));
            self.profile.noise * self.fatigue(t) * (1.0 + self.profile.speed_noise * v) * at
        } else {
            self.profile.tremor * at
        };
        let a = (-dt / tau_n).exp();
        let b = sd * (1.0 - a * a).sqrt();
        self.noise = (
            a * self.noise.0 + b * self.rng.normal(),
            a * self.noise.1 + b * self.rng.normal(),
        );
        // First-order movement towards the aim.
        let tau = self.profile.time_constant_s * self.slowing(t);
        let k = 1.0 - (-dt / tau.max(1e-3)).exp();
        self.pose.p += (aim.p + self.kick.0 - self.pose.p) * k;
        self.pose.q += (aim.q + self.kick.1 - self.pose.q) * k;
        let mut out = PhantomPose {
            p: (self.pose.p + self.noise.0).clamp(-1.3, 1.3),
            q: (self.pose.q + self.noise.1).clamp(-0.3, 1.3),
        };
        if self.task_2d && moving {
            // Coupling: moving up (p towards -1) drags the horizontal
            // signal along; binding: the horizontal signal stops short.
            if self.profile.coupling_2d != 0.0 {
                out.q += self.profile.coupling_2d * (-out.p).max(0.0);
            }
            if let Some(reach) = self.profile.reach_2d {
                out.q = out.q.min(reach);
            }
        }
        self.scaled(out)
    }

    /// The pose as the tissue makes it: times the weak attempt's scale and
    /// this placement's motion range.
    fn scaled(&self, p: PhantomPose) -> PhantomPose {
        let s =
            self.scale * Profile::factor(&self.profile.placement_range, self.placement.as_deref());
        PhantomPose {
            p: p.p * s,
            q: p.q * s,
        }
    }
}
