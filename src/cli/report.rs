//! `smg report` (the paper's figures and one `report.html` from session
//! folders) and `smg protocol plan` (a script's expanded plan, and with
//! `--figures` its target trajectories as the participant will see them).
//! Argument parsing, choosing sessions and writing files only; the content
//! is [`crate::dataset::report`], [`crate::protocol::outline`] and
//! [`crate::figures`].

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;

use super::data::survey;
use crate::figures::{self, Line, LinePanel};
use crate::protocol::Protocol;

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Session folders: a sessions root, a `sub-*` folder or one `ses-*`.
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// The report folder to create (must not exist).
    #[arg(long, value_name = "REPORT")]
    pub out: PathBuf,
    /// Also take sessions that fail `smg check` (or are in progress).
    #[arg(long)]
    pub include_damaged: bool,
}

pub fn report(a: ReportArgs) -> anyhow::Result<ExitCode> {
    let started = std::time::Instant::now();
    if std::fs::symlink_metadata(&a.out).is_ok() {
        eprintln!(
            "smg report: {} exists; a report is never overwritten, name a new folder",
            a.out.display()
        );
        return Ok(ExitCode::from(2));
    }
    let s = survey(&a.dirs, false);
    let mut notes: Vec<String> = s
        .path_problems
        .iter()
        .chain(&s.unreadable)
        .map(|p| format!("left out: {p}"))
        .collect();
    let mut taken = Vec::new();
    for (f, c) in s.checked {
        let bad = !c.problems.is_empty() || c.in_progress;
        let why = if c.in_progress {
            "in progress".to_string()
        } else {
            format!("{} problem(s)", c.problems.len())
        };
        if bad && !a.include_damaged {
            notes.push(format!(
                "left out: {} ({why}; `smg check` says why; --include-damaged takes it)",
                c.name
            ));
            continue;
        }
        if bad {
            notes.push(format!("included although {why}: {}", c.name));
        }
        taken.push(f);
    }
    for n in &notes {
        println!("{n}");
    }
    if taken.is_empty() {
        eprintln!("smg report: no session to report");
        return Ok(ExitCode::from(2));
    }
    let r = crate::dataset::report::build(&taken, &notes).map_err(anyhow::Error::msg)?;
    write_folder(&a.out, &r.files)?;
    println!(
        "wrote {}: report.html, {} figure(s) from {} session(s); {:.2} s",
        a.out.display(),
        r.figures,
        taken.len(),
        started.elapsed().as_secs_f64()
    );
    Ok(ExitCode::SUCCESS)
}

/// Create `dir` (it must not exist) and each file in it, never over an
/// existing one, synced.
fn write_folder(dir: &Path, files: &[(String, Vec<u8>)]) -> anyhow::Result<()> {
    use std::io::Write;
    std::fs::create_dir(dir).with_context(|| format!("create {}", dir.display()))?;
    for (name, bytes) in files {
        let path = dir.join(name);
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
            .with_context(|| format!("create {}", path.display()))?;
        f.write_all(bytes)
            .and_then(|()| f.sync_all())
            .with_context(|| format!("write {}", path.display()))?;
    }
    Ok(())
}

/// `smg protocol plan FILE [--figures DIR]`.
pub fn plan(file: &Path, figures_dir: Option<&Path>) -> anyhow::Result<ExitCode> {
    let p = match Protocol::from_file(file) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("{e}");
            return Ok(ExitCode::from(1));
        }
    };
    print!("{}", crate::protocol::outline::outline(&p));
    let Some(dir) = figures_dir else {
        return Ok(ExitCode::SUCCESS);
    };
    if std::fs::symlink_metadata(dir).is_ok() {
        eprintln!(
            "smg protocol plan: {} exists; figures are never written over, name a new folder",
            dir.display()
        );
        return Ok(ExitCode::from(2));
    }
    let files = plan_figures(&p).map_err(anyhow::Error::msg)?;
    write_folder(dir, &files)?;
    println!(
        "wrote {}: {}",
        dir.display(),
        files
            .iter()
            .map(|f| f.0.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(ExitCode::SUCCESS)
}

/// The 1-D trial's target over time (as the participant sees it: height
/// on the screen), sampled at the protocol's frame rate, one panel per
/// segment and one for the whole trial; each 2-D task's path in the
/// workspace.
pub fn plan_figures(p: &Protocol) -> Result<Vec<(String, Vec<u8>)>, String> {
    let traj = p.trajectory_1d(p.seed());
    let dt = 1.0 / p.frame_rate_hz();
    let sample = |a: f64, b: f64| -> Vec<(f64, f64)> {
        let n = ((b - a) / dt).ceil() as usize;
        (0..=n)
            .map(|i| {
                let t = (a + i as f64 * dt).min(b);
                (t, 100.0 * (1.0 - traj.target_1d(t)))
            })
            .collect()
    };
    let mut panels = vec![LinePanel {
        title: format!("whole trial, {} s", traj.length_s()),
        x: (0.0, traj.length_s()),
        y: (0.0, 100.0),
        x_label: "time (s)".into(),
        y_label: "target height (% of screen)".into(),
        lines: vec![Line {
            colour: 7,
            points: sample(0.0, traj.length_s()),
        }],
        outline: Vec::new(),
    }];
    for (i, s) in traj.segments().iter().enumerate() {
        panels.push(LinePanel {
            title: format!("{} ({}), {}-{} s", s.id, s.kind.name(), s.start_s, s.end_s),
            x: (s.start_s, s.end_s),
            y: (0.0, 100.0),
            x_label: "time (s)".into(),
            y_label: "target height (% of screen)".into(),
            lines: vec![Line {
                colour: i,
                points: sample(s.start_s, s.end_s),
            }],
            outline: Vec::new(),
        });
    }
    let mut out = Vec::new();
    both(
        &mut out,
        "trial_1d",
        &figures::line_panels(
            &format!("{}: the 1-D target (seed {})", p.meta().id, p.seed()),
            &[],
            &panels,
            3,
            (420, 260),
        ),
    )?;
    if let Some(two) = p.two_dof() {
        let panels: Vec<LinePanel> = two
            .tasks
            .iter()
            .map(|t| {
                let d = t.duration_s();
                let n = (d / dt).ceil() as usize;
                LinePanel {
                    title: format!("{} ({}), {d:.1} s", t.id, t.kind.name()),
                    x: (-5.0, 105.0),
                    y: (-5.0, 105.0),
                    x_label: "right (% of screen)".into(),
                    y_label: "up (% of screen)".into(),
                    lines: vec![Line {
                        colour: 7,
                        points: (0..=n)
                            .map(|i| {
                                let (x, y) = t.target_2d((i as f64 * dt).min(d));
                                (100.0 * x, 100.0 * (1.0 - y))
                            })
                            .collect(),
                    }],
                    outline: vec![
                        (0.0, 0.0),
                        (100.0, 0.0),
                        (100.0, 100.0),
                        (0.0, 100.0),
                        (0.0, 0.0),
                    ],
                }
            })
            .collect();
        if !panels.is_empty() {
            both(
                &mut out,
                "tasks_2d",
                &figures::line_panels(
                    &format!("{}: the 2-D target paths", p.meta().id),
                    &[(7, "target path".into()), (figures::GREY, "screen".into())],
                    &panels,
                    3,
                    (340, 340),
                ),
            )?;
        }
    }
    Ok(out)
}

/// `<name>.svg` and `<name>.png` of one figure.
fn both(out: &mut Vec<(String, Vec<u8>)>, name: &str, fig: &figures::Figure) -> Result<(), String> {
    out.push((format!("{name}.svg"), fig.svg()?.into_bytes()));
    out.push((format!("{name}.png"), fig.png()?));
    Ok(())
}
