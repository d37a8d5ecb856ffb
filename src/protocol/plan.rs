//! The flattened session plan: the protocol unrolled into the ordered list
//! of steps an engine walks, each with a stable id, its placement / motion /
//! trial, and the prompt shown to the investigator.
//!
//! The order is the paper's (§IV): consent, intake, then per placement the
//! probe attachment and, per motion, (self-selected: choosing it) and per
//! trial calibration → practice → trial, then the post-placement surveys;
//! then the 2-DOF phase and the final surveys, all as the script's
//! `[[step]]` list orders them. Step ids are stable across runs of the same
//! script, so a resumed session finds its place by id. Prompts are templates
//! with `{placeholders}`, defaulted here and overridable in `[prompts]`; this
//! module checks their placeholders and renders them. It does not decide
//! what happens inside a step (repeats, not-viable outcomes): the engine does.

use serde::Deserialize;

use super::error::SpanError;
use super::model::*;
use super::raw::S;
use super::Protocol;

/// One step of the flattened plan.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct PlanStep {
    /// Position in the plan, from 0.
    pub index: usize,
    /// Stable, unique id, e.g. `one_dof.BIC.prescribed.trial1.calibrate`.
    pub id: String,
    /// Id of the top-level `[[step]]` this came from.
    pub phase: String,
    pub kind: PlanKind,
    pub placement: Option<String>,
    pub motion: Option<MotionKind>,
    /// 1-based trial number within the placement–motion combination.
    pub trial: Option<u32>,
    /// What the investigator reads, with placeholders filled in.
    pub prompt: String,
}

/// What a plan step asks the engine to do.
#[derive(Debug, Clone, PartialEq)]
pub enum PlanKind {
    Consent,
    Intake,
    /// Administer one instrument.
    Survey {
        instrument: String,
    },
    /// Attach the probe at the step's placement.
    Attach,
    /// The participant names the self-selected motion (choices from table
    /// I, or free entry when `allow_other`).
    ChooseMotion {
        choices: Vec<String>,
        allow_other: bool,
    },
    /// 1-DOF calibration: capture `poses` in order. `max_attempts` counts the
    /// first calibration plus the recalibrations; when exhausted the
    /// placement–motion combination is not viable (§IV-C).
    Calibrate {
        poses: [Pose; 3],
        max_attempts: Limit,
    },
    /// Free practice; `limit_s: None` means until the participant is ready.
    Practice {
        limit_s: Option<f64>,
    },
    /// A timed target-following trial.
    Trial {
        length_s: f64,
    },
    /// The participant elects the 2-DOF placement (and its two motions).
    ChoosePlacement2d {
        choices: Vec<String>,
    },
    /// 2-DOF calibration with the guided right pose (§III-D).
    Calibrate2d {
        poses: [Pose; 3],
        max_attempts: Limit,
        max_repositionings: Limit,
        orthogonality_tolerance_deg: f64,
        min_qualifying_fraction: f64,
    },
    Practice2d {
        limit_s: Option<f64>,
    },
    /// A 2-D task, repeated up to `attempts` times.
    Task2d {
        task: String,
        attempts: Limit,
    },
}

impl PlanKind {
    /// Short name of the kind, for logs (`calibrate`, `trial`, ...).
    pub fn name(&self) -> &'static str {
        match self {
            PlanKind::Consent => "consent",
            PlanKind::Intake => "intake",
            PlanKind::Survey { .. } => "survey",
            PlanKind::Attach => "attach",
            PlanKind::ChooseMotion { .. } => "choose_motion",
            PlanKind::Calibrate { .. } => "calibrate",
            PlanKind::Practice { .. } => "practice",
            PlanKind::Trial { .. } => "trial",
            PlanKind::ChoosePlacement2d { .. } => "choose_placement_2d",
            PlanKind::Calibrate2d { .. } => "calibrate_2d",
            PlanKind::Practice2d { .. } => "practice_2d",
            PlanKind::Task2d { .. } => "task_2d",
        }
    }

    /// The degrees of freedom a calibration step calibrates (1 or 2), or
    /// `None` for a step that calibrates nothing. The tracker selects its
    /// points afresh on entering a step where this is `Some`.
    pub fn calibration_dof(&self) -> Option<u8> {
        match self {
            PlanKind::Calibrate { .. } => Some(1),
            PlanKind::Calibrate2d { .. } => Some(2),
            PlanKind::Consent
            | PlanKind::Intake
            | PlanKind::Survey { .. }
            | PlanKind::Attach
            | PlanKind::ChooseMotion { .. }
            | PlanKind::Practice { .. }
            | PlanKind::Trial { .. }
            | PlanKind::ChoosePlacement2d { .. }
            | PlanKind::Practice2d { .. }
            | PlanKind::Task2d { .. } => None,
        }
    }
}

/// What a step is for, in the families the engine, the terminal UI and the
/// simulated investigator tell apart ([`PlanKind::role`]): a new kind says
/// here which family it joins, and a new family makes the compiler name
/// every match on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepRole {
    /// Confirmed by the investigator, nothing else (consent).
    Consent,
    /// Items answered, then confirmed (intake, a survey).
    Answer,
    /// The probe attached at the step's placement.
    Attach,
    /// One value chosen from a list (the self-selected motion, the 2-DOF
    /// placement).
    Choose,
    /// Poses captured into a mapping.
    Calibrate,
    /// Free practice with the mapping.
    Practice,
    /// A timed, recorded trial (1-D trajectory or 2-D task).
    Trial,
}

impl PlanKind {
    /// Which family of steps this kind belongs to.
    pub fn role(&self) -> StepRole {
        match self {
            PlanKind::Consent => StepRole::Consent,
            PlanKind::Intake | PlanKind::Survey { .. } => StepRole::Answer,
            PlanKind::Attach => StepRole::Attach,
            PlanKind::ChooseMotion { .. } | PlanKind::ChoosePlacement2d { .. } => StepRole::Choose,
            PlanKind::Calibrate { .. } | PlanKind::Calibrate2d { .. } => StepRole::Calibrate,
            PlanKind::Practice { .. } | PlanKind::Practice2d { .. } => StepRole::Practice,
            PlanKind::Trial { .. } | PlanKind::Task2d { .. } => StepRole::Trial,
        }
    }

    /// Whether the step belongs to the 2-DOF phase (its trials are named
    /// by [`PlanKind::task_2d`] and the chosen placement).
    pub fn is_2d(&self) -> bool {
        match self {
            PlanKind::ChoosePlacement2d { .. }
            | PlanKind::Calibrate2d { .. }
            | PlanKind::Practice2d { .. }
            | PlanKind::Task2d { .. } => true,
            PlanKind::Consent
            | PlanKind::Intake
            | PlanKind::Survey { .. }
            | PlanKind::Attach
            | PlanKind::ChooseMotion { .. }
            | PlanKind::Calibrate { .. }
            | PlanKind::Practice { .. }
            | PlanKind::Trial { .. } => false,
        }
    }

    /// A calibration's poses in capture order and its attempt limit (the
    /// first calibration plus the recalibrations); `None` for a step that
    /// calibrates nothing.
    pub fn calibration(&self) -> Option<(&[Pose; 3], Limit)> {
        match self {
            PlanKind::Calibrate {
                poses,
                max_attempts,
            }
            | PlanKind::Calibrate2d {
                poses,
                max_attempts,
                ..
            } => Some((poses, *max_attempts)),
            PlanKind::Consent
            | PlanKind::Intake
            | PlanKind::Survey { .. }
            | PlanKind::Attach
            | PlanKind::ChooseMotion { .. }
            | PlanKind::Practice { .. }
            | PlanKind::Trial { .. }
            | PlanKind::ChoosePlacement2d { .. }
            | PlanKind::Practice2d { .. }
            | PlanKind::Task2d { .. } => None,
        }
    }

    /// A practice step's time limit: `Some(None)` for a practice that runs
    /// until the participant is ready, `None` for a step that is not a
    /// practice.
    pub fn practice_limit_s(&self) -> Option<Option<f64>> {
        match self {
            PlanKind::Practice { limit_s } | PlanKind::Practice2d { limit_s } => Some(*limit_s),
            PlanKind::Consent
            | PlanKind::Intake
            | PlanKind::Survey { .. }
            | PlanKind::Attach
            | PlanKind::ChooseMotion { .. }
            | PlanKind::Calibrate { .. }
            | PlanKind::Trial { .. }
            | PlanKind::ChoosePlacement2d { .. }
            | PlanKind::Calibrate2d { .. }
            | PlanKind::Task2d { .. } => None,
        }
    }

    /// A 2-DOF calibration's orthogonality test (§III-D): the tolerance in
    /// degrees and the fraction of points that must qualify; `None` for
    /// every other kind.
    pub fn orthogonality(&self) -> Option<(f64, f64)> {
        match self {
            PlanKind::Calibrate2d {
                orthogonality_tolerance_deg,
                min_qualifying_fraction,
                ..
            } => Some((*orthogonality_tolerance_deg, *min_qualifying_fraction)),
            PlanKind::Consent
            | PlanKind::Intake
            | PlanKind::Survey { .. }
            | PlanKind::Attach
            | PlanKind::ChooseMotion { .. }
            | PlanKind::Calibrate { .. }
            | PlanKind::Practice { .. }
            | PlanKind::Trial { .. }
            | PlanKind::ChoosePlacement2d { .. }
            | PlanKind::Practice2d { .. }
            | PlanKind::Task2d { .. } => None,
        }
    }

    /// The 2-D task a `task_2d` step runs; `None` for every other kind.
    pub fn task_2d(&self) -> Option<&str> {
        match self {
            PlanKind::Task2d { task, .. } => Some(task),
            PlanKind::Consent
            | PlanKind::Intake
            | PlanKind::Survey { .. }
            | PlanKind::Attach
            | PlanKind::ChooseMotion { .. }
            | PlanKind::Calibrate { .. }
            | PlanKind::Practice { .. }
            | PlanKind::Trial { .. }
            | PlanKind::ChoosePlacement2d { .. }
            | PlanKind::Calibrate2d { .. }
            | PlanKind::Practice2d { .. } => None,
        }
    }
}

/// Limit on attempts = one first try plus `recalibrations`.
fn attempts(recalibrations: Limit) -> Limit {
    match recalibrations {
        Limit::Unbounded => Limit::Unbounded,
        Limit::AtMost(n) => Limit::AtMost(n.saturating_add(1)),
    }
}

/// The one table of prompt keys: each key's default template and the
/// placeholders it may use, in `[prompts]` order. It makes the TOML form
/// ([`RawPrompts`], re-exported by `raw.rs` with the script's other raw
/// tables), the checked [`Prompts`] and the defaults checked against their
/// placeholders ([`PROMPT_SPECS`]), so a new step kind's prompt is one row
/// here.
macro_rules! prompt_table {
    ($($key:ident: $default:expr, $vars:expr;)*) => {
        /// The prompt templates, one per plan kind.
        #[derive(Debug, Clone, PartialEq)]
        #[non_exhaustive]
        pub struct Prompts {
            $(pub $key: String,)*
        }

        /// `[prompts]` as written: a template per key, any left out takes
        /// its default.
        #[derive(Debug, Default, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub(crate) struct RawPrompts {
            $(pub $key: Option<S<String>>,)*
        }

        const PROMPT_SPECS: &[PromptSpec] = &[$((stringify!($key), $default, $vars),)*];

        impl Prompts {
            pub(crate) fn from_raw(raw: &RawPrompts) -> Result<Prompts, SpanError> {
                let overrides = [$(&raw.$key,)*];
                let mut out: Vec<String> = Vec::with_capacity(PROMPT_SPECS.len());
                for ((key, default, vars), o) in PROMPT_SPECS.iter().zip(overrides) {
                    match o {
                        None => out.push(default.to_string()),
                        Some(s) => {
                            if let Err(msg) = check_template(s.get_ref(), vars) {
                                return Err(SpanError::new(
                                    s.span(),
                                    format!("prompts.{key}: {msg}"),
                                ));
                            }
                            out.push(s.get_ref().clone());
                        }
                    }
                }
                let mut it = out.into_iter();
                let mut next = || it.next().expect("one per spec");
                Ok(Prompts {
                    $($key: next(),)*
                })
            }
        }
    };
}

/// Key, default template, and the placeholders it may use.
type PromptSpec = (&'static str, &'static str, &'static [&'static str]);

const PLACEMENT_VARS: [&str; 3] = ["placement", "location", "note"];

prompt_table! {
    consent:
        "Go through the consent text with the participant; continue once written informed consent is signed.",
        &[];
    intake:
        "Record the participant's intake details (no names).",
        &[];
    survey:
        "Administer {instrument}{at_placement}.",
        &["instrument", "at_placement", "placement", "location"];
    attach:
        "Attach the probe transverse to the {location} ({placement}); adjust until the image shows trackable tissue and the probe does not shift. {note}",
        &PLACEMENT_VARS;
    choose_motion:
        "Ask the participant to choose their own motion at {placement} (e.g. {choices}).",
        &["placement", "location", "note", "choices"];
    calibrate:
        "Calibrate {placement}, {motion}: capture neutral, then up, then down. Attempts allowed: {attempts}.",
        &["placement", "location", "note", "motion", "trial", "trials", "attempts"];
    practice:
        "Practice at {placement}, {motion}: the participant moves the cursor up and down; continue when they feel control is adequate, or recalibrate.",
        &["placement", "location", "note", "motion", "trial", "trials", "limit"];
    trial:
        "Trial {trial} of {trials} at {placement}, {motion}: follow the target for {length_s} s. {note}",
        &["placement", "location", "note", "motion", "trial", "trials", "length_s"];
    choose_placement_2d:
        "Ask the participant to elect one placement for 2-DOF control ({choices}) and the motions for up and for right; re-attach the probe there.",
        &["choices"];
    calibrate_2d:
        "Calibrate 2-DOF: capture neutral and up, then guide the right pose until at least {min_percent} % of points turn magenta (within {tolerance_deg} degrees of orthogonal). Calibration attempts allowed: {attempts}; probe repositionings allowed: {repositionings}.",
        &["min_percent", "tolerance_deg", "attempts", "repositionings"];
    practice_2d:
        "Practice 2-DOF: the participant moves the cursor around the whole screen; continue when they are ready.",
        &["limit"];
    task_2d:
        "Task {task}: the participant follows the target ({duration_s} s per attempt; attempts allowed: {attempts}).",
        &["task", "duration_s", "attempts"];
}

/// Placeholder names in a template, or why it is malformed.
fn placeholders(template: &str) -> Result<Vec<&str>, String> {
    let mut names = Vec::new();
    let mut rest = template;
    while let Some(open) = rest.find(['{', '}']) {
        if rest[open..].starts_with('}') {
            return Err("unmatched `}`".into());
        }
        let after = &rest[open + 1..];
        let Some(close) = after.find('}') else {
            return Err("unclosed `{`".into());
        };
        names.push(&after[..close]);
        rest = &after[close + 1..];
    }
    Ok(names)
}

fn check_template(template: &str, vars: &[&str]) -> Result<(), String> {
    for name in placeholders(template)? {
        if !vars.contains(&name) {
            return Err(if vars.is_empty() {
                format!("unknown placeholder {{{name}}}: this prompt takes none")
            } else {
                format!(
                    "unknown placeholder {{{name}}}: expected one of {}",
                    vars.iter()
                        .map(|v| format!("{{{v}}}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            });
        }
    }
    Ok(())
}

/// Fills `{name}` placeholders (templates were checked at load time).
fn render(template: &str, vars: &[(&str, String)]) -> String {
    let mut out = template.to_string();
    for (k, v) in vars {
        out = out.replace(&format!("{{{k}}}"), v);
    }
    // A note may be empty: do not leave a trailing space behind it.
    out.trim_end().to_string()
}

fn fmt_num(x: f64) -> String {
    format!("{}", (x * 1000.0).round() / 1000.0)
}

impl Protocol {
    /// The seconds one run of a step of `kind` takes: a 1-D trial's length,
    /// a 2-D task's duration; 0 for a step that runs no trial.
    pub fn trial_length_s(&self, kind: &PlanKind) -> f64 {
        match kind {
            PlanKind::Trial { length_s } => *length_s,
            PlanKind::Task2d { task, .. } => self
                .two_dof()
                .and_then(|t| t.tasks.iter().find(|k| &k.id == task))
                .map_or(0.0, |k| k.duration_s()),
            PlanKind::Consent
            | PlanKind::Intake
            | PlanKind::Survey { .. }
            | PlanKind::Attach
            | PlanKind::ChooseMotion { .. }
            | PlanKind::Calibrate { .. }
            | PlanKind::Practice { .. }
            | PlanKind::ChoosePlacement2d { .. }
            | PlanKind::Calibrate2d { .. }
            | PlanKind::Practice2d { .. } => 0.0,
        }
    }

    /// The protocol unrolled into the ordered steps an engine walks.
    pub fn plan(&self) -> Vec<PlanStep> {
        let mut b = Builder {
            steps: Vec::new(),
            p: self,
        };
        for step in self.steps() {
            b.top_level(step);
        }
        b.steps
    }
}

struct Builder<'p> {
    steps: Vec<PlanStep>,
    p: &'p Protocol,
}

struct Ctx<'a> {
    phase: &'a str,
    placement: Option<&'a Placement>,
    motion: Option<MotionKind>,
    trial: Option<u32>,
}

impl Builder<'_> {
    fn push(&mut self, ctx: &Ctx, id: String, kind: PlanKind, prompt: String) {
        self.steps.push(PlanStep {
            index: self.steps.len(),
            id,
            phase: ctx.phase.to_string(),
            kind,
            placement: ctx.placement.map(|p| p.id.clone()),
            motion: ctx.motion,
            trial: ctx.trial,
            prompt,
        });
    }

    fn placement_vars(p: &Placement) -> Vec<(&'static str, String)> {
        vec![
            ("placement", p.id.clone()),
            ("location", p.location.clone()),
            ("note", p.note.clone()),
        ]
    }

    fn motion_label(p: &Placement, m: MotionKind) -> String {
        match m {
            MotionKind::Prescribed => format!("prescribed motion ({})", p.prescribed),
            MotionKind::SelfSelected => "self-selected motion".to_string(),
        }
    }

    fn top_level(&mut self, step: &Step) {
        let prompts = self.p.prompts().clone();
        let ctx = Ctx {
            phase: &step.id,
            placement: None,
            motion: None,
            trial: None,
        };
        let custom = step.prompt.clone();
        match &step.kind {
            StepKind::Consent => {
                let prompt = custom.unwrap_or_else(|| render(&prompts.consent, &[]));
                self.push(&ctx, step.id.clone(), PlanKind::Consent, prompt);
            }
            StepKind::Intake => {
                let prompt = custom.unwrap_or_else(|| render(&prompts.intake, &[]));
                self.push(&ctx, step.id.clone(), PlanKind::Intake, prompt);
            }
            StepKind::Survey { instruments } => {
                for id in instruments {
                    let prompt = custom
                        .clone()
                        .unwrap_or_else(|| self.survey_prompt(id, None));
                    self.push(
                        &ctx,
                        format!("{}.{id}", step.id),
                        PlanKind::Survey {
                            instrument: id.clone(),
                        },
                        prompt,
                    );
                }
            }
            StepKind::OneDof => self.one_dof(&step.id),
            StepKind::TwoDof => self.two_dof(&step.id),
        }
    }

    fn survey_prompt(&self, instrument: &str, placement: Option<&Placement>) -> String {
        let title = self
            .p
            .instrument(instrument)
            .map_or(instrument.to_string(), |i| i.title.clone());
        let mut vars = vec![
            ("instrument", title),
            (
                "at_placement",
                placement.map_or(String::new(), |p| format!(" for {}", p.id)),
            ),
        ];
        if let Some(p) = placement {
            vars.push(("placement", p.id.clone()));
            vars.push(("location", p.location.clone()));
        } else {
            vars.push(("placement", String::new()));
            vars.push(("location", String::new()));
        }
        render(&self.p.prompts().survey, &vars)
    }

    fn one_dof(&mut self, phase: &str) {
        let p = self.p;
        let o = p.one_dof();
        let prompts = p.prompts();
        for pl in p.placements() {
            let base = format!("{phase}.{}", pl.id);
            let ctx = Ctx {
                phase,
                placement: Some(pl),
                motion: None,
                trial: None,
            };
            let pv = Self::placement_vars(pl);
            self.push(
                &ctx,
                format!("{base}.attach"),
                PlanKind::Attach,
                render(&prompts.attach, &pv),
            );
            for &m in &o.motions {
                let mbase = format!("{base}.{}", m.id());
                let mut ctx = Ctx {
                    phase,
                    placement: Some(pl),
                    motion: Some(m),
                    trial: None,
                };
                if m == MotionKind::SelfSelected {
                    let mut v = pv.clone();
                    v.push(("choices", pl.self_selected.join("; ")));
                    self.push(
                        &ctx,
                        format!("{mbase}.choose"),
                        PlanKind::ChooseMotion {
                            choices: pl.self_selected.clone(),
                            allow_other: pl.allow_other,
                        },
                        render(&prompts.choose_motion, &v),
                    );
                }
                for trial in 1..=o.trials_per_motion {
                    let mut v = pv.clone();
                    v.extend([
                        ("motion", Self::motion_label(pl, m)),
                        ("trial", trial.to_string()),
                        ("trials", o.trials_per_motion.to_string()),
                        ("attempts", attempts(o.recalibration_limit).to_string()),
                        (
                            "limit",
                            o.practice_limit_s
                                .map_or("unbounded".into(), |s| format!("{} s", fmt_num(s))),
                        ),
                        ("length_s", fmt_num(o.trial_length_s)),
                    ]);
                    // Without per-trial calibration, the one calibration and
                    // practice belong to the motion, not to trial 1.
                    let calibrate_now = o.calibrate_each_trial || trial == 1;
                    let (cal_id, cal_trial) = if o.calibrate_each_trial {
                        (format!("{mbase}.trial{trial}"), Some(trial))
                    } else {
                        (mbase.clone(), None)
                    };
                    if calibrate_now {
                        ctx.trial = cal_trial;
                        self.push(
                            &ctx,
                            format!("{cal_id}.calibrate"),
                            PlanKind::Calibrate {
                                poses: POSES_1D,
                                max_attempts: attempts(o.recalibration_limit),
                            },
                            render(&prompts.calibrate, &v),
                        );
                        self.push(
                            &ctx,
                            format!("{cal_id}.practice"),
                            PlanKind::Practice {
                                limit_s: o.practice_limit_s,
                            },
                            render(&prompts.practice, &v),
                        );
                    }
                    ctx.trial = Some(trial);
                    self.push(
                        &ctx,
                        format!("{mbase}.trial{trial}.trial"),
                        PlanKind::Trial {
                            length_s: o.trial_length_s,
                        },
                        render(&prompts.trial, &v),
                    );
                }
            }
            let ctx = Ctx {
                phase,
                placement: Some(pl),
                motion: None,
                trial: None,
            };
            for ins in &o.after_placement {
                let prompt = self.survey_prompt(ins, Some(pl));
                self.push(
                    &ctx,
                    format!("{base}.survey.{ins}"),
                    PlanKind::Survey {
                        instrument: ins.clone(),
                    },
                    prompt,
                );
            }
        }
    }

    fn two_dof(&mut self, phase: &str) {
        let p = self.p;
        let t = p
            .two_dof()
            .expect("validated: a two_dof step has a [two_dof] table");
        let prompts = p.prompts();
        let ctx = Ctx {
            phase,
            placement: None,
            motion: None,
            trial: None,
        };
        self.push(
            &ctx,
            format!("{phase}.choose"),
            PlanKind::ChoosePlacement2d {
                choices: t.placements.clone(),
            },
            render(
                &prompts.choose_placement_2d,
                &[("choices", t.placements.join(", "))],
            ),
        );
        let limit = t
            .practice_limit_s
            .map_or("unbounded".into(), |s| format!("{} s", fmt_num(s)));
        self.push(
            &ctx,
            format!("{phase}.calibrate"),
            PlanKind::Calibrate2d {
                poses: POSES_2D,
                max_attempts: attempts(t.recalibration_limit),
                max_repositionings: t.repositioning_limit,
                orthogonality_tolerance_deg: t.orthogonality_tolerance_deg,
                min_qualifying_fraction: t.min_qualifying_fraction,
            },
            render(
                &prompts.calibrate_2d,
                &[
                    ("min_percent", fmt_num(t.min_qualifying_fraction * 100.0)),
                    ("tolerance_deg", fmt_num(t.orthogonality_tolerance_deg)),
                    ("attempts", attempts(t.recalibration_limit).to_string()),
                    ("repositionings", t.repositioning_limit.to_string()),
                ],
            ),
        );
        self.push(
            &ctx,
            format!("{phase}.practice"),
            PlanKind::Practice2d {
                limit_s: t.practice_limit_s,
            },
            render(&prompts.practice_2d, &[("limit", limit)]),
        );
        for task in &t.tasks {
            self.push(
                &ctx,
                format!("{phase}.task.{}", task.id),
                PlanKind::Task2d {
                    task: task.id.clone(),
                    attempts: task.attempts,
                },
                render(
                    &prompts.task_2d,
                    &[
                        ("task", task.id.clone()),
                        ("duration_s", fmt_num(task.duration_s())),
                        ("attempts", task.attempts.to_string()),
                    ],
                ),
            );
        }
        for ins in &t.after {
            let prompt = self.survey_prompt(ins, None);
            self.push(
                &ctx,
                format!("{phase}.survey.{ins}"),
                PlanKind::Survey {
                    instrument: ins.clone(),
                },
                prompt,
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placeholders_are_found_in_order() {
        assert_eq!(placeholders("a {x} b {yy}").unwrap(), vec!["x", "yy"]);
        assert_eq!(placeholders("none").unwrap(), Vec::<&str>::new());
    }

    #[test]
    fn malformed_templates_are_rejected() {
        assert!(placeholders("a {x").is_err());
        assert!(placeholders("a } b").is_err());
    }

    #[test]
    fn unknown_placeholder_is_named_with_the_allowed_ones() {
        let e = check_template("hi {who}", &["placement"]).unwrap_err();
        assert!(e.contains("{who}") && e.contains("{placement}"), "{e}");
    }

    #[test]
    fn every_default_template_uses_only_its_own_placeholders() {
        for (key, default, vars) in PROMPT_SPECS {
            check_template(default, vars).unwrap_or_else(|e| panic!("{key}: {e}"));
        }
    }

    #[test]
    fn render_fills_and_trims_an_empty_trailing_note() {
        let s = render(
            "At {placement}. {note}",
            &[("placement", "BIC".into()), ("note", String::new())],
        );
        assert_eq!(s, "At BIC.");
    }
}
