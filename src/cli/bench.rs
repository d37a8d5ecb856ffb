//! `smg bench accuracy [--full] [--ablation] [--tracker NAME]... [--variant NAME]...
//! [--data DIR]`:
//! the accuracy benchmark (`tracking::accuracy`). By default a short set
//! (one 2-minute scanner-like phantom sequence, issue #22's held large
//! slide and strong contractions, and the real isometric recording, about
//! two and a half minutes); `--full` runs every sequence
//! (clean to noisy, slow and fast, small and large, 1- and 2-DOF, 2 and 5
//! minutes). `--ablation` adds the anchored configuration with one part
//! switched off at a time: what each part buys. Prints one table per
//! sequence.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Subcommand};

use crate::frames::synthetic::SyntheticParams;
use crate::tracking::accuracy::{run_isometric, run_scenario, scenarios, Motion, Scenario};
use crate::tracking::robust::{Aggregate, RobustParams};
use crate::tracking::{TrackerConfig, TrackingParams};

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Tracking accuracy per tracker configuration: MAE, drift, false
    /// saturation, added latency, time per frame.
    Accuracy(AccuracyArgs),
}

#[derive(Debug, Args)]
pub struct AccuracyArgs {
    /// Every sequence (several minutes) instead of the short default set.
    #[arg(long)]
    pub full: bool,
    /// Also the anchored configuration with each part switched off.
    #[arg(long)]
    pub ablation: bool,
    /// Configurations to compare (default: paper and anchored).
    #[arg(long, value_enum)]
    pub tracker: Vec<TrackerConfig>,
    /// Folder of the real recordings (default ../shared/data/ultrasound,
    /// or SMG_ULTRASOUND_DATA); skipped with a note when absent.
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
    /// Instead of the built-in sequences, one phantom sequence with these
    /// `synthetic:` parameters (e.g. `frames=3600,noise=30,decorr=0.5`).
    #[arg(long, value_name = "K=V,...")]
    pub phantom: Option<String>,
    /// Only sequences whose name contains this.
    #[arg(long, value_name = "TEXT")]
    pub only: Option<String>,
    /// Only the configurations of these names, as printed (e.g.
    /// `--variant anchored --variant "anchored predict"` with `--ablation`).
    #[arg(long, value_name = "NAME")]
    pub variant: Vec<String>,
}

pub fn run(c: BenchCommand) -> anyhow::Result<ExitCode> {
    match c {
        BenchCommand::Accuracy(a) => accuracy(a),
    }
}

/// The configurations to run, named as printed.
pub fn variants(trackers: &[TrackerConfig], ablation: bool) -> Vec<(String, TrackingParams)> {
    let trackers = if trackers.is_empty() {
        vec![TrackerConfig::Paper, TrackerConfig::Anchored]
    } else {
        trackers.to_vec()
    };
    let mut v: Vec<(String, TrackingParams)> = trackers
        .iter()
        .map(|c| (c.to_string(), TrackingParams::for_config(*c)))
        .collect();
    // The anchored default before issue 22 (the neutral frame its only
    // reference, a fixed tolerance), beside the default.
    if trackers.contains(&TrackerConfig::Anchored) {
        let mut p = TrackingParams::for_config(TrackerConfig::Anchored);
        p.robust = RobustParams::one_reference();
        v.push(("anchored one-ref".to_string(), p));
    }
    if ablation {
        let a = TrackingParams::for_config(TrackerConfig::Anchored);
        let mut add = |name: &str, f: &dyn Fn(&mut TrackingParams)| {
            let mut p = a.clone();
            f(&mut p);
            v.push((name.to_string(), p));
        };
        add("anchored -anchor", &|p| p.robust.anchor = false);
        add("anchored -fb", &|p| p.robust.fb_max_px = f64::INFINITY);
        add("anchored -refind", &|p| p.robust.refind = false);
        add("anchored mean", &|p| p.robust.aggregate = Aggregate::Mean);
        add("anchored median", &|p| {
            p.robust.aggregate = Aggregate::Median
        });
        add("anchored -filter", &|p| p.robust.filter = None);
        add("anchored 1Hz b4", &|p| {
            p.robust.filter = Some(crate::tracking::robust::OneEuroParams {
                min_cutoff_hz: 1.0,
                beta: 4.0,
                d_cutoff_hz: 1.0,
            })
        });
        // Other guesses for the reference solve (step 1): the chained
        // frame-to-frame solve on the full-size level alone, on two levels,
        // on every level (`lk`, the default before issue 26) or no solve
        // (`"predict"`: the last motion carried on).
        add("anchored chain L1", &|p| {
            p.robust.chained = crate::tracking::robust::ChainedGuess::Levels(1)
        });
        add("anchored chain L2", &|p| {
            p.robust.chained = crate::tracking::robust::ChainedGuess::Levels(2)
        });
        add("anchored lk guess", &|p| {
            p.robust.chained = crate::tracking::robust::ChainedGuess::Lk
        });
        add("anchored predict", &|p| {
            p.robust.chained = crate::tracking::robust::ChainedGuess::Predict
        });
        // Issue #26: the fallback probe (every k-th point first while the
        // last frame fell back), with either guess, on the one reference
        // it applies to.
        for (name, chained, k) in [
            ("lk probe 3", crate::tracking::robust::ChainedGuess::Lk, 3),
            ("lk probe 5", crate::tracking::robust::ChainedGuess::Lk, 5),
            (
                "predict probe 3",
                crate::tracking::robust::ChainedGuess::Predict,
                3,
            ),
        ] {
            add(name, &|p| {
                p.robust = RobustParams {
                    chained,
                    fallback_probe: k,
                    ..RobustParams::one_reference()
                };
            });
        }
        // Issue #22, from the one-reference tracker: the forward–backward
        // tolerance widened with the displacement from the reference, with
        // every calibration pose a reference and with the neutral one
        // alone; then from the default (every pose a reference, 0.05
        // px/px, online keyframes): `nn`, the nearest pose tried first
        // instead of the neutral frame; the neutral frame the only pose.
        for (name, multi, per_px) in [
            ("multi-ref fb/px .05", true, 0.05),
            ("multi-ref fb/px .1", true, 0.1),
            ("anchored fb/px .1", false, 0.1),
        ] {
            add(name, &|p| {
                p.robust = RobustParams {
                    multi_reference: multi,
                    fb_per_px: per_px,
                    ..RobustParams::one_reference()
                };
            });
        }
        add("anchored keys nn", &|p| {
            p.robust.keyframes = Some(crate::tracking::robust::KeyframeParams {
                neutral_first: false,
                ..Default::default()
            });
        });
        add("anchored keys one pose", &|p| {
            p.robust.multi_reference = false
        });
        // Issue #26: the anchored solve from the predicted guess on the
        // finest levels only (its coarse levels confirm a good guess).
        add("anchored guess L2", &|p| p.robust.guess_levels = 2);
        add("anchored guess L1", &|p| p.robust.guess_levels = 1);
        add("anchored 2Hz b8", &|p| {
            p.robust.filter = Some(crate::tracking::robust::OneEuroParams {
                min_cutoff_hz: 2.0,
                beta: 8.0,
                d_cutoff_hz: 1.0,
            })
        });
    }
    v
}

fn data_dir(arg: Option<PathBuf>) -> PathBuf {
    arg.or_else(|| std::env::var_os("SMG_ULTRASOUND_DATA").map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from("../shared/data/ultrasound"))
}

fn accuracy(a: AccuracyArgs) -> anyhow::Result<ExitCode> {
    let mut vars = variants(&a.tracker, a.ablation);
    if !a.variant.is_empty() {
        vars.retain(|(name, _)| a.variant.contains(name));
        anyhow::ensure!(
            !vars.is_empty(),
            "--variant: no configuration of those names"
        );
    }
    let want = |name: &str| a.only.as_deref().is_none_or(|o| name.contains(o));
    let list = match &a.phantom {
        Some(q) => vec![Scenario {
            name: format!("phantom {q}"),
            params: SyntheticParams::parse(q)
                .map_err(|e| anyhow::anyhow!("--phantom {q:?}: {e}"))?,
            motion: Motion::Mixed,
        }],
        None => scenarios(!a.full),
    };
    for s in list.iter().filter(|s| want(&s.name)) {
        println!(
            "\n{} ({} s, synthetic:{}, motion {:?})",
            s.name,
            s.duration_s(),
            s.params.to_query(),
            s.motion
        );
        println!(
            "{:<20} {:>8} {:>8} {:>9} {:>9} {:>8} {:>8} {:>7} {:>9} {:>8} {:>7}",
            "tracker",
            "MAE",
            "drift",
            "sat (s)",
            "lag (fr)",
            "jitter",
            "ms/frame",
            "warned",
            "held end",
            "fallback",
            "min pts"
        );
        for (name, p) in &vars {
            match run_scenario(s, p) {
                Ok(f) => println!(
                    "{:<20} {:>8.4} {:>8.4} {:>9.2} {:>9.2} {:>8.4} {:>8.2} {:>7} {:>9.4} {:>8} {:>7}",
                    name,
                    f.mae,
                    f.drift,
                    f.false_saturation_s,
                    f.latency_frames,
                    f.jitter,
                    f.ms_per_frame,
                    f.warned_frames,
                    f.hold_extreme_mae,
                    f.fallback_frames,
                    f.min_points
                ),
                Err(e) => println!("{name:<20} failed: {e}"),
            }
        }
    }
    if a.full
        || a.only
            .as_deref()
            .is_some_and(|o| "coupled 2-DOF".contains(o) || o.contains("coupled"))
    {
        coupled(&vars, &want)?;
    }
    if want("cost") {
        let s = crate::tracking::accuracy::scanner_scenario(1);
        println!("\nper-frame cost, one frame at a time as a live session tracks (512x512, {}; pyramid + tracking)", s.name);
        println!("{:<20} {:>10} {:>10}", "tracker", "median ms", "p95 ms");
        for (name, p) in &vars {
            match crate::tracking::accuracy::per_frame_cost_ms(&s, p, 600) {
                Ok((m, p95)) => println!("{name:<20} {m:>10.2} {p95:>10.2}"),
                Err(e) => println!("{name:<20} failed: {}", super::one_line(&e)),
            }
        }
    }
    let dir = data_dir(a.data);
    if !want("isometric") {
        return Ok(ExitCode::SUCCESS);
    }
    if !dir.is_dir() {
        println!(
            "\nreal isometric recording: SKIPPED ({} not found)",
            dir.display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "\nreal isometric recording (neutral 0, up 60, down 0; cursor 1 at rest, 0 contracted)"
    );
    println!(
        "{:<20} {:>7} {:>8} {:>7} {:>9} {:>10} {:>9} {:>8} {:>16}",
        "tracker",
        "rest",
        "plateau",
        "after",
        "residual",
        "min points",
        "fb (px)",
        "ms/frame",
        "contr. fallback"
    );
    for (name, p) in &vars {
        match run_isometric(&dir, p) {
            Ok(f) => println!(
                "{:<20} {:>7.3} {:>8.3} {:>7.3} {:>9.3} {:>10} {:>9.2} {:>8.2} {:>16}",
                name,
                f.rest,
                f.plateau,
                f.after,
                f.residual,
                f.min_points,
                f.fb_px,
                f.ms_per_frame,
                format!("{} of {}", f.contraction_fallback, f.contraction_frames)
            ),
            Err(e) => println!("{name:<20} failed: {}", super::one_line(&e)),
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The coupled 2-DOF sequences (`tracking::accuracy2d`): each tracker once,
/// each 2-DOF mapping on its points.
fn coupled(vars: &[(String, TrackingParams)], want: &dyn Fn(&str) -> bool) -> anyhow::Result<()> {
    use crate::tracking::accuracy2d::{coupled_scenarios, score_mapping_with, track, with_mapping};
    use crate::tracking::mapping::TwoDofMapping;
    for s in coupled_scenarios().iter().filter(|s| want(&s.name)) {
        println!(
            "\n{} ({} s, synthetic:{}; truth: the intent, y = 1 + p, x = q)",
            s.name,
            s.params.frames as f64 / s.params.fps,
            s.params.to_query()
        );
        println!(
            "{:<20} {:<8} {:>7} {:>7} {:>9} {:>9} {:>6} {:>7} {:>7} {:>7}",
            "tracker",
            "mapping",
            "MAE x",
            "MAE y",
            "y per x",
            "x per y",
            "reach",
            "U err",
            "angle",
            "points"
        );
        for (name, p) in vars {
            let tracked = match track(s, p) {
                Ok(t) => t,
                Err(e) => {
                    println!("{name:<20} tracking failed: {}", super::one_line(&e));
                    continue;
                }
            };
            // "joint+w": the joint fit with each point weighted by how
            // consistently it held still over the calibration holds.
            for (label, kind, weighted) in [
                ("paper", TwoDofMapping::Paper, false),
                ("joint", TwoDofMapping::Joint, false),
                ("joint+w", TwoDofMapping::Joint, true),
            ] {
                match score_mapping_with(&tracked, &with_mapping(p, kind), s.params.fps, weighted) {
                    Ok(f) => println!(
                        "{:<20} {:<8} {:>7.4} {:>7.4} {:>9.3} {:>9.3} {:>5.0}% {:>7.4} {:>7} {:>7}",
                        name,
                        label,
                        f.mae_x,
                        f.mae_y,
                        f.xtalk_y_per_x,
                        f.xtalk_x_per_y,
                        f.reach * 100.0,
                        f.u_error,
                        f.angle_deg.map_or("-".to_string(), |a| format!("{a:.0}°")),
                        format!("{}/{}", f.points.0, f.points.1),
                    ),
                    Err(e) => println!("{name:<20} {label:<8} refused: {e}"),
                }
            }
        }
    }
    Ok(())
}
