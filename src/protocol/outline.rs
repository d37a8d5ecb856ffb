//! `smg protocol plan`'s text: the expanded plan a script makes, every step
//! in order with what it asks for (each trial's length and segments, the
//! limits on recalibration, the survey items), the time the trials alone
//! take, and an estimate of the whole session from stated per-step
//! allowances ([`ALLOWANCES`]).
//!
//! Pure: a [`Protocol`] in, text out. Not responsible for drawing the
//! trajectories (`smg protocol plan --figures`, `crate::cli`).

use std::fmt::Write as _;

use super::model::{InstrumentKind, Limit};
use super::plan::PlanKind;
use super::Protocol;

/// The seconds the estimate allows for steps whose length the script does
/// not fix (a person's pace), by plan kind; practice without a limit
/// counts as `practice`. Printed with the estimate.
pub const ALLOWANCES: &[(&str, f64)] = &[
    ("consent", 60.0),
    ("intake field", 20.0),
    ("survey item", 15.0),
    ("attach", 120.0),
    ("choose_motion", 30.0),
    ("calibrate", 45.0),
    ("practice", 60.0),
    ("trial countdown", 5.0),
    ("choose_placement_2d", 30.0),
    ("calibrate_2d", 60.0),
];

fn allowance(name: &str) -> f64 {
    ALLOWANCES
        .iter()
        .find(|(n, _)| *n == name)
        .map_or(0.0, |a| a.1)
}

/// Seconds the trials (1-D trials and 2-D tasks, one attempt each) take.
pub fn trial_seconds(p: &Protocol) -> f64 {
    p.plan().iter().map(|s| p.trial_length_s(&s.kind)).sum()
}

fn task_seconds(p: &Protocol, task: &str) -> f64 {
    p.two_dof()
        .and_then(|t| t.tasks.iter().find(|k| k.id == task))
        .map_or(0.0, |k| k.duration_s())
}

fn limit(l: Limit) -> String {
    match l {
        Limit::Unbounded => "unbounded".into(),
        Limit::AtMost(n) => n.to_string(),
    }
}

fn mmss(s: f64) -> String {
    let s = s.round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// The plan as text, one line per step, then the totals.
pub fn outline(p: &Protocol) -> String {
    let mut out = String::new();
    let m = p.meta();
    let _ = writeln!(
        out,
        "{} ({}, version {}), sha256 {}, seed {}",
        m.title,
        m.id,
        m.version,
        &p.sha256_hex()[..12],
        p.seed()
    );
    let traj = p.trajectory_1d(p.seed());
    let segs: Vec<String> = traj
        .segments()
        .iter()
        .map(|s| format!("{} {} {}-{} s", s.id, s.kind.name(), s.start_s, s.end_s))
        .collect();
    let mut estimate = 0.0;
    let mut trials = 0usize;
    for s in p.plan() {
        let (what, secs) = match &s.kind {
            PlanKind::Consent => (String::new(), allowance("consent")),
            PlanKind::Intake => (
                format!(
                    "{} field(s): {}",
                    p.intake().len(),
                    p.intake()
                        .iter()
                        .map(|f| f.id.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                allowance("intake field") * p.intake().len() as f64,
            ),
            PlanKind::Survey { instrument } => {
                let i = p.instrument(instrument);
                let (n, items) = match i.map(|i| (&i.kind, &i.items)) {
                    Some((InstrumentKind::Ranking { options, .. }, _)) => (
                        options.len(),
                        format!(
                            "rank {}",
                            options
                                .iter()
                                .map(|o| o.id.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    ),
                    Some((kind, items)) => (
                        items.len(),
                        items
                            .iter()
                            .map(|it| {
                                let scale = kind
                                    .scale()
                                    .map_or_else(String::new, |s| format!(" [{}-{}]", s.min, s.max));
                                format!("{} \"{}\"{scale}", it.id, it.text)
                            })
                            .collect::<Vec<_>>()
                            .join("; "),
                    ),
                    None => (0, String::new()),
                };
                (
                    format!("{instrument}: {items}"),
                    allowance("survey item") * n as f64,
                )
            }
            PlanKind::Attach => (String::new(), allowance("attach")),
            PlanKind::ChooseMotion { choices, allow_other } => (
                format!(
                    "choices: {}{}",
                    choices.join(" | "),
                    if *allow_other { " | other" } else { "" }
                ),
                allowance("choose_motion"),
            ),
            PlanKind::Calibrate { max_attempts, .. } => (
                format!("attempts at most {} (first + recalibrations)", limit(*max_attempts)),
                allowance("calibrate"),
            ),
            PlanKind::Practice { limit_s } | PlanKind::Practice2d { limit_s } => (
                limit_s.map_or("until ready".into(), |l| format!("at most {l} s")),
                limit_s.unwrap_or(allowance("practice")),
            ),
            PlanKind::Trial { length_s } => {
                trials += 1;
                (
                    format!("{length_s} s: {}", segs.join(", ")),
                    length_s + allowance("trial countdown"),
                )
            }
            PlanKind::ChoosePlacement2d { choices } => (
                format!("choices: {}", choices.join(" | ")),
                allowance("choose_placement_2d"),
            ),
            PlanKind::Calibrate2d {
                max_attempts,
                max_repositionings,
                orthogonality_tolerance_deg,
                min_qualifying_fraction,
                ..
            } => (
                format!(
                    "attempts at most {}, repositionings at most {}, right pose within {orthogonality_tolerance_deg} deg of orthogonal for {min_qualifying_fraction} of the points",
                    limit(*max_attempts),
                    limit(*max_repositionings)
                ),
                allowance("calibrate_2d"),
            ),
            PlanKind::Task2d { task, attempts } => {
                trials += 1;
                let d = task_seconds(p, task);
                (
                    format!("{d:.1} s, attempts at most {}", limit(*attempts)),
                    d + allowance("trial countdown"),
                )
            }
        };
        estimate += secs;
        let _ = writeln!(
            out,
            "{:>3} {:<44} {:<19} {}",
            s.index + 1,
            s.id,
            s.kind.name(),
            what
        );
    }
    let t = trial_seconds(p);
    let _ = writeln!(
        out,
        "{trials} trial(s) and task(s): {} of target following; whole session about {} (one attempt each; allowances: {})",
        mmss(t),
        mmss(estimate),
        ALLOWANCES
            .iter()
            .map(|(n, s)| format!("{n} {s} s"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quick_protocol_has_its_trials_and_totals() {
        let p = Protocol::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/protocols/quick.toml"))
            .unwrap();
        let text = outline(&p);
        let plan = p.plan();
        // One line per step, a header and the totals.
        assert_eq!(text.lines().count(), plan.len() + 2, "{text}");
        let trials: f64 = plan
            .iter()
            .filter(|s| matches!(s.kind, PlanKind::Trial { .. }))
            .map(|s| p.trial_length_s(&s.kind))
            .sum();
        let tasks: f64 = p
            .two_dof()
            .unwrap()
            .tasks
            .iter()
            .map(|t| t.duration_s())
            .sum();
        assert!((trial_seconds(&p) - trials - tasks).abs() < 1e-9);
        assert!(trials > 0.0 && tasks > 0.0);
        assert!(
            text.contains("one_dof.BIC.prescribed.trial1.trial"),
            "{text}"
        );
    }
}
