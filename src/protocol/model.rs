//! The validated protocol model: the study as the engine sees it.
//!
//! Every type here is produced only by validation (`validate.rs`) and is
//! `#[non_exhaustive]`, so code outside the crate can read the fields but
//! cannot assemble an inconsistent study by hand. The model follows the seed
//! paper's section IV: intake and consent (§IV-A/B), the ordered 1-DOF
//! placements with prescribed and self-selected motions (§IV-C, table I),
//! the 2-DOF phase (§IV-D), and the survey instruments used between them.
//! Trajectories live in `trajectory.rs`, the flattened step list in `plan.rs`.

use std::fmt;

/// Title, version and description of the study script.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct Meta {
    pub id: String,
    pub title: String,
    pub version: String,
    pub description: String,
}

/// One option of a choice: a stable code for the data and a label for people.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub struct Choice {
    pub id: String,
    pub label: String,
}

/// A participant intake field. The format has no way to ask for a name or
/// other direct identifier: participants are known by their label only.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct IntakeField {
    pub id: String,
    pub label: String,
    pub help: String,
    pub required: bool,
    pub kind: IntakeKind,
    /// The field is asked only when another (earlier, choice) field has the
    /// given answer, e.g. injury level only for SCI survivors (§IV-A).
    pub only_if: Option<Condition>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum IntakeKind {
    Choice { choices: Vec<Choice> },
    Integer { min: Option<i64>, max: Option<i64> },
    Number { min: Option<f64>, max: Option<f64> },
    Text,
}

#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub struct Condition {
    pub field: String,
    pub equals: String,
}

/// An inclusive integer response scale, e.g. 1–9 for the SAM.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub struct Scale {
    pub min: i64,
    pub max: i64,
}

impl Scale {
    pub fn points(&self) -> usize {
        (self.max - self.min + 1) as usize
    }

    pub fn contains(&self, value: i64) -> bool {
        (self.min..=self.max).contains(&value)
    }
}

/// A survey instrument, defined once and referenced by id from steps.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct Instrument {
    pub id: String,
    pub title: String,
    pub prompt: String,
    pub kind: InstrumentKind,
    /// The questions; empty only for rankings, whose options are the items.
    pub items: Vec<Item>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum InstrumentKind {
    /// Self-Assessment Manikin: exactly the items valence, arousal and
    /// dominance, each with its two anchor words (§IV-B).
    Sam {
        scale: Scale,
    },
    Likert {
        scale: Scale,
    },
    FreeText,
    Choice {
        choices: Vec<Choice>,
        allow_other: bool,
    },
    /// Rank the options 1..=N (1 most preferred), each option possibly
    /// marked "never" instead (the placement ranking of Fig. 7).
    Ranking {
        options: Vec<Choice>,
        allow_never: bool,
        never_label: String,
    },
    Rating {
        scale: Scale,
    },
}

impl InstrumentKind {
    pub fn name(&self) -> &'static str {
        match self {
            InstrumentKind::Sam { .. } => "sam",
            InstrumentKind::Likert { .. } => "likert",
            InstrumentKind::FreeText => "free_text",
            InstrumentKind::Choice { .. } => "choice",
            InstrumentKind::Ranking { .. } => "ranking",
            InstrumentKind::Rating { .. } => "rating",
        }
    }

    /// The numeric scale, for kinds that have one.
    pub fn scale(&self) -> Option<Scale> {
        match self {
            InstrumentKind::Sam { scale }
            | InstrumentKind::Likert { scale }
            | InstrumentKind::Rating { scale } => Some(*scale),
            InstrumentKind::FreeText
            | InstrumentKind::Choice { .. }
            | InstrumentKind::Ranking { .. } => None,
        }
    }

    /// How the instrument is answered: the one match from its kind to what
    /// an answer is, that the engine's checks, the terminal UI's form, the
    /// participant's display and the simulated investigator start from.
    /// A new kind says here what its answers are; a new way of answering
    /// makes the compiler name each of those places.
    pub fn answering(&self) -> Answering<'_> {
        match self {
            InstrumentKind::Sam { scale }
            | InstrumentKind::Likert { scale }
            | InstrumentKind::Rating { scale } => Answering::Items(ItemAnswer::Scale(*scale)),
            InstrumentKind::FreeText => Answering::Items(ItemAnswer::Text),
            InstrumentKind::Choice {
                choices,
                allow_other,
            } => Answering::Items(ItemAnswer::Choice {
                choices,
                allow_other: *allow_other,
            }),
            InstrumentKind::Ranking {
                options,
                allow_never,
                never_label,
            } => Answering::Ranking {
                options,
                allow_never: *allow_never,
                never_label,
            },
        }
    }
}

/// How an instrument is answered ([`InstrumentKind::answering`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Answering<'a> {
    /// Every option ranked 1..=N (1 most preferred), or "never" when
    /// allowed: the options are the items.
    Ranking {
        options: &'a [Choice],
        allow_never: bool,
        never_label: &'a str,
    },
    /// Each of the instrument's items (its questions) answered the same
    /// way.
    Items(ItemAnswer<'a>),
}

/// How one question of an instrument is answered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ItemAnswer<'a> {
    /// Free words.
    Text,
    /// One of the listed codes, or the participant's own words when
    /// `allow_other`.
    Choice {
        choices: &'a [Choice],
        allow_other: bool,
    },
    /// A whole number on the scale (SAM, Likert, rating).
    Scale(Scale),
}

/// One question of an instrument.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct Item {
    pub id: String,
    pub text: String,
    /// Anchor labels for scaled kinds: either the two endpoints (low, high)
    /// or one label per scale point. Empty for unscaled kinds.
    pub anchors: Vec<String>,
    pub required: bool,
}

/// Which of a placement's two motions (§IV-C: prescribed by the
/// investigators, then self-selected by the participant).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MotionKind {
    Prescribed,
    SelfSelected,
}

impl MotionKind {
    /// The id used in scripts, step ids and data (`prescribed`, `self_selected`).
    pub fn id(self) -> &'static str {
        match self {
            MotionKind::Prescribed => "prescribed",
            MotionKind::SelfSelected => "self_selected",
        }
    }

    /// Letters only, for BIDS-style file names (`motion-selfselected`).
    pub fn bids_label(self) -> &'static str {
        match self {
            MotionKind::Prescribed => "prescribed",
            MotionKind::SelfSelected => "selfselected",
        }
    }
}

impl fmt::Display for MotionKind {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str(self.id())
    }
}

/// A sensor placement of table I.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct Placement {
    /// Letters and digits only (it appears in file names), e.g. `BIC`.
    pub id: String,
    pub location: String,
    pub prescribed: String,
    /// Suggested self-selected motions (what participants chose in table I).
    pub self_selected: Vec<String>,
    /// Whether the participant may name a self-selected motion not listed.
    pub allow_other: bool,
    /// Shown to the investigator at this placement, e.g. "no talking during
    /// SCM trials" (§IV-C).
    pub note: String,
}

/// A bound on a count that the paper sometimes leaves unbounded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Limit {
    Unbounded,
    AtMost(u32),
}

impl Limit {
    /// Whether a total of `n` (e.g. the 3rd recalibration: `n = 3`) is
    /// within the limit.
    pub fn allows(self, n: u32) -> bool {
        match self {
            Limit::Unbounded => true,
            Limit::AtMost(max) => n <= max,
        }
    }
}

impl fmt::Display for Limit {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self {
            Limit::Unbounded => f.write_str("unbounded"),
            Limit::AtMost(n) => write!(f, "{n}"),
        }
    }
}

/// A calibration pose (§III-C/D); the data files name it in lowercase
/// (`calibrations.csv`'s `pose`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Pose {
    Neutral,
    Up,
    Down,
    Right,
}

impl Pose {
    pub fn id(self) -> &'static str {
        match self {
            Pose::Neutral => "neutral",
            Pose::Up => "up",
            Pose::Down => "down",
            Pose::Right => "right",
        }
    }
}

/// The 1-DOF poses in capture order (§III-C).
pub const POSES_1D: [Pose; 3] = [Pose::Neutral, Pose::Up, Pose::Down];
/// The 2-DOF poses in capture order; `right` is guided (§III-D).
pub const POSES_2D: [Pose; 3] = [Pose::Neutral, Pose::Up, Pose::Right];

/// The 1-DOF phase: what is done at every placement (§IV-C).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct OneDof {
    /// Motion order at each placement; the paper: prescribed, self-selected.
    pub motions: Vec<MotionKind>,
    pub trials_per_motion: u32,
    pub trial_length_s: f64,
    /// Recalibrations allowed after the first calibration of a trial before
    /// the placement–motion combination is recorded as not viable (3).
    pub recalibration_limit: Limit,
    /// `None`: unbounded practice, the participant says when to proceed.
    pub practice_limit_s: Option<f64>,
    /// Each trial is preceded by its own calibration and practice (the
    /// paper repeats "calibration and trajectory following" per trial).
    pub calibrate_each_trial: bool,
    /// Instrument ids administered after each placement, in order.
    pub after_placement: Vec<String>,
    /// The target trajectory's segments, tiling `[0, trial_length_s]`.
    pub segments: Vec<Segment>,
}

/// One segment of the 1-D target trajectory.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct Segment {
    pub id: String,
    pub start_s: f64,
    pub end_s: f64,
    pub kind: SegmentKind,
}

impl Segment {
    pub fn duration_s(&self) -> f64 {
        self.end_s - self.start_s
    }
}

/// The four patterns of the paper's trial (Fig. 6): values are screen
/// fractions, 0 at the top.
#[derive(Debug, Clone, PartialEq)]
pub enum SegmentKind {
    /// Move-and-hold: the segment is split into equal steps, one per level;
    /// each step eases from the previous level to its own in `move_s`, then
    /// holds.
    Stair { levels: Vec<f64>, move_s: f64 },
    /// `center + amplitude * sin(2π (t - start) / period + phase)`.
    Sine {
        center: f64,
        amplitude: f64,
        period_s: f64,
        phase_deg: f64,
    },
    /// Seeded arbitrary transitions: hold a random dwell in
    /// `[dwell_min_s, dwell_max_s]`, then ease in `move_s` to a random level
    /// in `[min, max]` at least `min_jump` away.
    Rapid {
        min: f64,
        max: f64,
        dwell_min_s: f64,
        dwell_max_s: f64,
        move_s: f64,
        min_jump: f64,
    },
}

impl SegmentKind {
    pub fn name(&self) -> &'static str {
        match self {
            SegmentKind::Stair { .. } => "stair",
            SegmentKind::Sine { .. } => "sine",
            SegmentKind::Rapid { .. } => "rapid",
        }
    }
}

/// The 2-DOF phase at one participant-elected placement (§IV-D).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct TwoDof {
    /// Placements the participant may elect (ids of 1-DOF placements).
    pub placements: Vec<String>,
    pub recalibration_limit: Limit,
    pub repositioning_limit: Limit,
    pub practice_limit_s: Option<f64>,
    /// A point qualifies for the right pose when its neutral→right vector
    /// is within this many degrees of orthogonal to neutral→up (30, §III-D).
    pub orthogonality_tolerance_deg: f64,
    /// The right pose may be accepted once this fraction qualifies (0.5).
    pub min_qualifying_fraction: f64,
    pub tasks: Vec<Task2d>,
    /// Instrument ids administered after the 2-DOF phase.
    pub after: Vec<String>,
}

/// A 2-D target-following task: a path in the unit square at constant speed.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct Task2d {
    pub id: String,
    pub kind: TaskKind,
    /// Screen fractions per second along the path.
    pub speed: f64,
    pub attempts: Limit,
    /// The target waits at the first point this long before moving.
    pub hold_start_s: f64,
    /// And at the last point this long after arriving.
    pub hold_end_s: f64,
    /// The path's vertices, screen fractions, 0 at top/left.
    pub points: Vec<(f64, f64)>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum TaskKind {
    /// Out-and-back from neutral (bottom-left) to the screen edge along each
    /// direction (degrees from rightward, counter-clockwise, 0–90).
    Workspace { directions_deg: Vec<f64> },
    /// The stylized block letter U, inset `margin` from the edges.
    LetterU { margin: f64 },
    /// An explicit polyline.
    Path,
}

impl TaskKind {
    pub fn name(&self) -> &'static str {
        match self {
            TaskKind::Workspace { .. } => "workspace",
            TaskKind::LetterU { .. } => "letter_u",
            TaskKind::Path => "path",
        }
    }
}

/// A top-level step of the script, in the order the session walks them.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct Step {
    pub id: String,
    pub kind: StepKind,
    /// Overrides the default investigator prompt for this step.
    pub prompt: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StepKind {
    Consent,
    Intake,
    Survey {
        instruments: Vec<String>,
    },
    /// Every placement in order, with its motions, trials and surveys.
    OneDof,
    TwoDof,
}
