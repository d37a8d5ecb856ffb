//! `smg report`'s content: the seed paper's results (section V, figures
//! 3–8) computed from any set of session folders, as figures (each as SVG
//! and as PNG, the PNG's text in the bundled font of `crate::figures`),
//! the numbers behind the main ones as CSV, and one self-contained
//! `report.html` (the SVGs inline, tables, no script, no network).
//!
//! What is drawn (each `<name>.svg` with its `<name>.png`), all from the
//! folders' own rows (read by
//! `session::folder`; the tables of `session::collect`):
//! - `error_by_placement.svg` (fig. 3): per participant, the mean absolute
//!   error of the complete 1-D trials per placement and motion, in % of the
//!   screen; `error_by_placement.csv` holds the bars' values in drawing
//!   order; the best placement per participant is a table;
//! - `error_by_segment.svg` (fig. 4): the error per trajectory segment, one
//!   series per cohort (`error_by_segment.csv`);
//! - `trials_<participant>.svg`: target against cursor over time, one small
//!   panel per 1-D trial (fig. 6);
//! - `paths_<participant>.svg`: the 2-D cursor paths against the target
//!   path and the reachable square (figs. 7–8);
//! - `survey_<instrument>.svg`: the mean response per placement and item
//!   (SAM, Likert, ranking, usefulness), with a table;
//! - `times.svg`: attach → accepted calibration and calibration → first
//!   trial per placement; a table of complete / interrupted / skipped / not
//!   viable counts per participant.
//!
//! Pure: sessions in, named files (bytes) out, in a fixed order. Not
//! responsible for choosing sessions or writing files (`crate::cli`).

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

use crate::figures::{self, BarGroup, BarPanel, Figure, Line, LinePanel};
use crate::protocol::Protocol;
use crate::session::collect::{self, Table};
use crate::session::folder::SessionFolder;
use crate::session::records::TrialStatus;
use crate::session::store::PROTOCOL_COPY_FILE;

/// The report's files, `report.html` last.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    pub files: Vec<(String, Vec<u8>)>,
    /// Figures drawn (each an SVG file and a PNG file).
    pub figures: usize,
}

/// A complete 1-D trial's numbers.
struct OneD {
    participant: String,
    cohort: String,
    placement: String,
    motion: String,
    mae: f64,
    segments: Vec<(String, f64)>,
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn num(v: Option<f64>) -> String {
    v.map_or_else(String::new, |x| x.to_string())
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn col(t: &Table, name: &str) -> Option<usize> {
    t.header.iter().position(|h| h == name)
}

/// The 1-D target and cursor as heights in % of the screen (0 at the
/// bottom), as the paper draws them.
fn height_pct(y: f64) -> f64 {
    100.0 * (1.0 - y)
}

/// Build the report of `sessions`; `notes` are lines about sessions left
/// out (shown in the page).
pub fn build(sessions: &[SessionFolder], notes: &[String]) -> Result<Report, String> {
    let protocols: Vec<Option<Protocol>> = sessions
        .iter()
        .map(|f| {
            let text = std::fs::read_to_string(f.path(PROTOCOL_COPY_FILE)).ok()?;
            Protocol::from_str(&text, PROTOCOL_COPY_FILE).ok()
        })
        .collect();
    let data = collect::collect(sessions);
    let mut files: Vec<(String, Vec<u8>)> = Vec::new();
    let mut html = String::new();
    let mut count = 0;
    // Each figure as `<name>.svg` (inline in the page) and `<name>.png`.
    let mut svg = |files: &mut Vec<(String, Vec<u8>)>,
                   html: &mut String,
                   name: &str,
                   fig: Figure|
     -> Result<(), String> {
        count += 1;
        let s = fig.svg()?;
        let body = s
            .trim_start()
            .strip_prefix("<?xml")
            .and_then(|r| r.split_once("?>").map(|(_, b)| b.to_string()))
            .unwrap_or_else(|| s.clone());
        let _ = writeln!(
            html,
            "<figure id=\"{}\">{}<figcaption>{}</figcaption></figure>",
            esc(name),
            body,
            esc(&format!("{name}.svg, {name}.png"))
        );
        files.push((format!("{name}.svg"), s.into_bytes()));
        files.push((format!("{name}.png"), fig.png()?));
        Ok(())
    };

    // Participants, cohorts, placements, motions, segments in a fixed order.
    let mut cohort_of: BTreeMap<String, String> = BTreeMap::new();
    for f in sessions {
        cohort_of
            .entry(f.manifest.participant.to_string())
            .or_insert_with(|| f.manifest.cohort.clone());
    }
    let mut placements: Vec<String> = Vec::new();
    for p in protocols.iter().flatten() {
        for pl in p.placements() {
            if !placements.contains(&pl.id) {
                placements.push(pl.id.clone());
            }
        }
    }
    let mut motions: Vec<String> = Vec::new();
    let mut segments: Vec<String> = Vec::new();
    let mut one_d: Vec<OneD> = Vec::new();
    for f in sessions {
        for id in &f.manifest.trial_segments {
            if !segments.contains(id) {
                segments.push(id.clone());
            }
        }
        for t in f.trials.values().filter(|t| t.task.is_empty()) {
            if !placements.contains(&t.placement) {
                placements.push(t.placement.clone());
            }
            if !motions.contains(&t.motion) {
                motions.push(t.motion.clone());
            }
            if let (TrialStatus::Complete, Some(mae)) = (t.status, t.mae) {
                one_d.push(OneD {
                    participant: f.manifest.participant.to_string(),
                    cohort: f.manifest.cohort.clone(),
                    placement: t.placement.clone(),
                    motion: t.motion.clone(),
                    mae,
                    segments: t
                        .segments
                        .iter()
                        .filter_map(|s| Some((s.name.clone(), s.mae?)))
                        .collect(),
                });
            }
        }
    }
    let participants: Vec<String> = cohort_of.keys().cloned().collect();
    let cohorts: Vec<String> = cohort_of
        .values()
        .cloned()
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();

    let _ = write!(
        html,
        "<h1>smg report</h1>\n<p>{} session(s), {} participant(s) ({}), made by smg {} from the sessions' own files. Errors are mean absolute errors in % of the screen (the paper's unit); only complete trials count.</p>\n",
        sessions.len(),
        participants.len(),
        esc(&cohorts
            .iter()
            .map(|c| format!("{}: {}", c, cohort_of.values().filter(|v| *v == c).count()))
            .collect::<Vec<_>>()
            .join(", ")),
        env!("CARGO_PKG_VERSION"),
    );
    // Protocol versions: trials are grouped by protocol id and sha256.
    let mut versions: BTreeMap<(String, String), Vec<String>> = BTreeMap::new();
    for (f, p) in sessions.iter().zip(&protocols) {
        versions
            .entry((
                p.as_ref()
                    .map_or_else(|| "?".into(), |p| p.meta().id.clone()),
                f.manifest.protocol.sha256.clone(),
            ))
            .or_default()
            .push(f.name());
    }
    html.push_str("<h2>Sessions</h2>\n");
    if versions.len() > 1 {
        let _ = writeln!(
            html,
            "<p class=\"warn\">{} protocol versions among these sessions: the figures pool them; the table says which session ran which.</p>",
            versions.len()
        );
    }
    html.push_str("<table><tr><th>protocol</th><th>sha256</th><th>sessions</th></tr>\n");
    for ((id, sha), names) in &versions {
        let _ = writeln!(
            html,
            "<tr><td>{}</td><td><code>{}</code></td><td>{}</td></tr>",
            esc(id),
            esc(&sha[..sha.len().min(12)]),
            esc(&names.join(", "))
        );
    }
    html.push_str("</table>\n");
    for n in notes {
        let _ = writeln!(html, "<p class=\"warn\">{}</p>", esc(n));
    }

    // Figure 3: error per placement and motion, per participant.
    html.push_str("<h2>Error per placement and motion (fig. 3)</h2>\n");
    let mut csv3 = String::from("participant,cohort,placement,motion,trials,mae_pct\n");
    let mut panels = Vec::new();
    let mut top: f64 = 0.0;
    let mut best_rows = String::new();
    for p in &participants {
        let mut groups = Vec::new();
        for pl in &placements {
            let mut values = Vec::new();
            let mut any = false;
            for m in &motions {
                let v: Vec<f64> = one_d
                    .iter()
                    .filter(|t| &t.participant == p && &t.placement == pl && &t.motion == m)
                    .map(|t| 100.0 * t.mae)
                    .collect();
                let has_row = sessions.iter().any(|f| {
                    f.manifest.participant.as_str() == p
                        && f.trials
                            .values()
                            .any(|t| t.task.is_empty() && &t.placement == pl && &t.motion == m)
                });
                let mv = mean(&v);
                if has_row {
                    any = true;
                    let _ = writeln!(
                        csv3,
                        "{p},{},{pl},{m},{},{}",
                        cohort_of[p],
                        v.len(),
                        num(mv)
                    );
                }
                top = top.max(mv.unwrap_or(0.0));
                values.push(mv);
            }
            if any {
                groups.push(BarGroup {
                    label: pl.clone(),
                    values,
                });
            }
        }
        let best = placements
            .iter()
            .filter_map(|pl| {
                let v: Vec<f64> = one_d
                    .iter()
                    .filter(|t| &t.participant == p && &t.placement == pl)
                    .map(|t| 100.0 * t.mae)
                    .collect();
                Some((pl, mean(&v)?))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let _ = writeln!(
            best_rows,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(p),
            esc(&cohort_of[p]),
            best.map_or("—".into(), |b| esc(b.0)),
            best.map_or("—".into(), |b| format!("{:.2}", b.1))
        );
        panels.push(BarPanel {
            title: format!("{p} ({})", cohort_of[p]),
            groups,
        });
    }
    let y3 = figures::nice_max(top * 1.05, 1.0);
    svg(
        &mut files,
        &mut html,
        "error_by_placement",
        figures::bar_panels(
            "Mean absolute error per placement and motion",
            "MAE (% of screen)",
            &motions,
            &panels,
            y3,
            3,
        ),
    )?;
    files.push(("error_by_placement.csv".into(), csv3.into_bytes()));
    let _ = write!(
        html,
        "<h3>Best placement per participant</h3>\n<table><tr><th>participant</th><th>cohort</th><th>best placement</th><th>MAE %</th></tr>\n{best_rows}</table>\n"
    );

    // Figure 4: error by trajectory segment, per cohort.
    html.push_str("<h2>Error by trajectory segment (fig. 4)</h2>\n");
    let mut csv4 = String::from("cohort,segment,trials,mae_pct\n");
    let mut groups = Vec::new();
    let mut top: f64 = 0.0;
    for s in &segments {
        let mut values = Vec::new();
        for c in &cohorts {
            let v: Vec<f64> = one_d
                .iter()
                .filter(|t| &t.cohort == c)
                .filter_map(|t| t.segments.iter().find(|(n, _)| n == s).map(|x| 100.0 * x.1))
                .collect();
            let mv = mean(&v);
            let _ = writeln!(csv4, "{c},{s},{},{}", v.len(), num(mv));
            top = top.max(mv.unwrap_or(0.0));
            values.push(mv);
        }
        groups.push(BarGroup {
            label: s.clone(),
            values,
        });
    }
    svg(
        &mut files,
        &mut html,
        "error_by_segment",
        figures::bar_panels(
            "Mean absolute error by trajectory segment, per cohort",
            "MAE (% of screen)",
            &cohorts,
            &[BarPanel {
                title: "all complete 1-D trials".into(),
                groups,
            }],
            figures::nice_max(top * 1.05, 1.0),
            1,
        ),
    )?;
    files.push(("error_by_segment.csv".into(), csv4.into_bytes()));

    // Target against cursor per trial, and the 2-D paths, per participant.
    html.push_str("<h2>Target and cursor, every trial (fig. 6)</h2>\n");
    let mut paths_html = String::new();
    for p in &participants {
        let mut one = Vec::new();
        let mut two = Vec::new();
        for f in sessions
            .iter()
            .filter(|f| f.manifest.participant.as_str() == p)
        {
            for t in f.trials.values().filter(|t| !t.frames_file.is_empty()) {
                let rows = f.frames(&t.frames_file);
                let rows: Vec<_> = rows.values().collect();
                let step = rows.len().div_ceil(400).max(1);
                let pick =
                    |get: &dyn Fn(&crate::session::records::FrameRow) -> Option<(f64, f64)>| {
                        rows.iter()
                            .step_by(step)
                            .filter_map(|r| get(r))
                            .collect::<Vec<_>>()
                    };
                let err = t.mae.map_or_else(
                    || t.status.as_str().to_string(),
                    |m| format!("MAE {:.1} %", 100.0 * m),
                );
                let run = t.run.map_or_else(String::new, |r| format!(" run {r:02}"));
                if t.task.is_empty() {
                    let end = rows.last().map_or(1.0, |r| r.t_s.max(1.0));
                    one.push(LinePanel {
                        title: format!(
                            "ses-{:02} {} {}{run}: {err}",
                            f.manifest.session, t.placement, t.motion
                        ),
                        x: (0.0, end),
                        y: (0.0, 100.0),
                        x_label: "time (s)".into(),
                        y_label: "height (% of screen)".into(),
                        lines: vec![
                            Line {
                                colour: 7,
                                points: pick(&|r| Some((r.t_s, height_pct(r.target_y?)))),
                            },
                            Line {
                                colour: 4,
                                points: pick(&|r| Some((r.t_s, height_pct(r.cursor_y?)))),
                            },
                        ],
                        outline: Vec::new(),
                    });
                } else {
                    two.push(LinePanel {
                        title: format!(
                            "ses-{:02} {} {}{run}: {err}",
                            f.manifest.session, t.placement, t.task
                        ),
                        x: (-5.0, 105.0),
                        y: (-5.0, 105.0),
                        x_label: "right (% of screen)".into(),
                        y_label: "up (% of screen)".into(),
                        lines: vec![
                            Line {
                                colour: 7,
                                points: pick(&|r| {
                                    Some((100.0 * r.target_x?, height_pct(r.target_y?)))
                                }),
                            },
                            Line {
                                colour: 3,
                                points: pick(&|r| {
                                    Some((100.0 * r.cursor_x?, height_pct(r.cursor_y?)))
                                }),
                            },
                        ],
                        outline: vec![
                            (0.0, 0.0),
                            (100.0, 0.0),
                            (100.0, 100.0),
                            (0.0, 100.0),
                            (0.0, 0.0),
                        ],
                    });
                }
            }
        }
        if !one.is_empty() {
            let s = figures::line_panels(
                &format!("{p} ({}): target and cursor over time", cohort_of[p]),
                &[(7, "target".into()), (4, "cursor".into())],
                &one,
                4,
                (300, 200),
            );
            svg(&mut files, &mut html, &format!("trials_{p}"), s)?;
        }
        if !two.is_empty() {
            let s = figures::line_panels(
                &format!("{p} ({}): 2-DOF paths", cohort_of[p]),
                &[
                    (7, "target path".into()),
                    (3, "cursor".into()),
                    (figures::GREY, "reachable square".into()),
                ],
                &two,
                4,
                (300, 300),
            );
            let mut h = String::new();
            svg(&mut files, &mut h, &format!("paths_{p}"), s)?;
            paths_html.push_str(&h);
        }
    }
    html.push_str("<h2>2-DOF workspace and letter U (figs. 7–8)</h2>\n");
    if paths_html.is_empty() {
        html.push_str("<p>No 2-DOF trials.</p>\n");
    }
    html.push_str(&paths_html);

    // Surveys: mean numeric response per instrument, placement and item.
    html.push_str("<h2>Surveys</h2>\n");
    let mut instruments: Vec<String> = Vec::new();
    let mut answers: BTreeMap<(String, String, String), Vec<String>> = BTreeMap::new();
    let mut item_order: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for f in sessions {
        for r in f.surveys.values() {
            if r.instrument == "intake" || r.response.is_empty() {
                continue;
            }
            if !instruments.contains(&r.instrument) {
                instruments.push(r.instrument.clone());
            }
            let items = item_order.entry(r.instrument.clone()).or_default();
            if !items.contains(&r.item) {
                items.push(r.item.clone());
            }
            answers
                .entry((r.instrument.clone(), r.placement.clone(), r.item.clone()))
                .or_default()
                .push(r.response.clone());
        }
    }
    let mut table = String::from(
        "<table><tr><th>instrument</th><th>placement</th><th>item</th><th>n</th><th>mean</th><th>other answers</th></tr>\n",
    );
    for ins in &instruments {
        let items = &item_order[ins];
        let mut groups: Vec<BarGroup> = Vec::new();
        let mut top: f64 = 0.0;
        let places: Vec<String> = {
            let mut v: Vec<String> = placements
                .iter()
                .filter(|pl| answers.keys().any(|k| &k.0 == ins && &k.1 == *pl))
                .cloned()
                .collect();
            if answers.keys().any(|k| &k.0 == ins && k.1.is_empty()) {
                v.push(String::new());
            }
            v
        };
        for pl in &places {
            let mut values = Vec::new();
            for it in items {
                let got = answers.get(&(ins.clone(), pl.clone(), it.clone()));
                let nums: Vec<f64> = got
                    .into_iter()
                    .flatten()
                    .filter_map(|a| a.parse::<f64>().ok())
                    .collect();
                let other: Vec<&String> = got
                    .into_iter()
                    .flatten()
                    .filter(|a| a.parse::<f64>().is_err())
                    .collect();
                let mv = mean(&nums);
                if got.is_some() {
                    let _ = writeln!(
                        table,
                        "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                        esc(ins),
                        esc(if pl.is_empty() { "—" } else { pl }),
                        esc(it),
                        nums.len(),
                        mv.map_or("—".into(), |m| format!("{m:.2}")),
                        esc(&other.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", "))
                    );
                }
                top = top.max(mv.unwrap_or(0.0));
                values.push(mv);
            }
            groups.push(BarGroup {
                label: if pl.is_empty() {
                    "session".into()
                } else {
                    pl.clone()
                },
                values,
            });
        }
        let s = figures::bar_panels(
            &format!("Survey {ins}: mean response"),
            "mean response",
            items,
            &[BarPanel {
                title: format!("{ins}, every participant"),
                groups,
            }],
            figures::nice_max(top, 1.0),
            1,
        );
        svg(&mut files, &mut html, &format!("survey_{ins}"), s)?;
    }
    table.push_str("</table>\n");
    html.push_str(&table);

    // Calibration and training times; status counts.
    html.push_str("<h2>Calibration and training times; trial outcomes</h2>\n");
    let t = &data.trials;
    let (cp, cpl, cm, cst, ca, cb) = (
        col(t, "participant"),
        col(t, "placement"),
        col(t, "motion"),
        col(t, "status"),
        col(t, "attach_to_calibration_s"),
        col(t, "calibration_to_first_trial_s"),
    );
    let cell =
        |r: &Vec<String>, c: Option<usize>| c.and_then(|c| r.get(c)).cloned().unwrap_or_default();
    // (participant, placement, motion) -> (attach → calibration, calibration → trial).
    type Times = (Option<f64>, Option<f64>);
    let mut per: BTreeMap<(String, String, String), Times> = BTreeMap::new();
    let mut counts: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
    for r in &t.rows {
        let key = (cell(r, cp), cell(r, cpl), cell(r, cm));
        let a = cell(r, ca).parse::<f64>().ok();
        let b = cell(r, cb).parse::<f64>().ok();
        let e = per.entry(key.clone()).or_default();
        e.0 = e.0.or(a);
        e.1 = e.1.or(b);
        *counts
            .entry(key.0)
            .or_default()
            .entry(cell(r, cst))
            .or_default() += 1;
    }
    let mut groups = Vec::new();
    let mut top: f64 = 0.0;
    let mut csv6 = String::from(
        "placement,combinations,attach_to_calibration_s,calibration_to_first_trial_s\n",
    );
    for pl in placements.iter().chain(std::iter::once(&String::new())) {
        let a: Vec<f64> = per
            .iter()
            .filter(|(k, _)| &k.1 == pl)
            .filter_map(|(_, v)| v.0)
            .collect();
        let b: Vec<f64> = per
            .iter()
            .filter(|(k, _)| &k.1 == pl)
            .filter_map(|(_, v)| v.1)
            .collect();
        if a.is_empty() && b.is_empty() {
            continue;
        }
        let (ma, mb) = (mean(&a), mean(&b));
        let _ = writeln!(
            csv6,
            "{pl},{},{},{}",
            a.len().max(b.len()),
            num(ma),
            num(mb)
        );
        top = top.max(ma.unwrap_or(0.0)).max(mb.unwrap_or(0.0));
        groups.push(BarGroup {
            label: if pl.is_empty() {
                "2-DOF".into()
            } else {
                pl.clone()
            },
            values: vec![ma, mb],
        });
    }
    if !groups.is_empty() {
        let s = figures::bar_panels(
            "Calibration and training times per placement (mean over participants and motions)",
            "time (s)",
            &[
                "attach → accepted calibration".into(),
                "calibration → first trial".into(),
            ],
            &[BarPanel {
                title: "from events.csv and calibrations.csv".into(),
                groups,
            }],
            figures::nice_max(top * 1.05, 1.0),
            1,
        );
        svg(&mut files, &mut html, "times", s)?;
        files.push(("times.csv".into(), csv6.into_bytes()));
    }
    let statuses = ["complete", "interrupted", "skipped", "not_viable"];
    html.push_str("<table><tr><th>participant</th>");
    for s in statuses {
        let _ = write!(html, "<th>{s}</th>");
    }
    html.push_str("</tr>\n");
    for (p, c) in &counts {
        let _ = write!(html, "<tr><td>{}</td>", esc(p));
        for s in statuses {
            let _ = write!(html, "<td>{}</td>", c.get(s).copied().unwrap_or(0));
        }
        html.push_str("</tr>\n");
    }
    html.push_str("</table>\n");

    let page = format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>smg report</title>\n<style>body{{font-family:sans-serif;margin:2em;max-width:1300px}}table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #999;padding:2px 8px;text-align:left}}figure{{margin:1em 0}}figure svg{{max-width:100%;height:auto}}.warn{{color:#D55E00}}</style></head>\n<body>\n{html}</body></html>\n"
    );
    files.push(("report.html".into(), page.into_bytes()));
    Ok(Report {
        files,
        figures: count,
    })
}
