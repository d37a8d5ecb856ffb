//! `smg report`, `smg protocol plan` and the data manager's remaining
//! cases on real demo sessions: three simulated participants of the paper
//! cohort (`smg demo --cohort paper --participants 3`, the quick protocol,
//! recorded; P02 finds BIC not viable, as the paper's P2): the report's
//! figures against values computed from `smg collect`'s tables, the page
//! rendered by headless Chromium; collect with skipped and not-viable rows
//! (a skip that only `events.csv` records, as sessions of earlier smg
//! versions have); check of a missing placement; `--deep` against a
//! tampered per-frame file; a session still running (`smg demo --speed 1`).

mod support;

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use support::data::{demo, demo_command, smg, QUICK};
use support::{skip, TempDir};

fn out(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The three recorded sessions, made once per test binary.
fn cohort() -> &'static Path {
    static ROOT: OnceLock<PathBuf> = OnceLock::new();
    ROOT.get_or_init(|| {
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("data-report-cohort");
        let _ = fs::remove_dir_all(&dir);
        let root = dir.join("sessions");
        demo(
            &root,
            &["--cohort", "paper", "--participants", "3", "--record"],
        );
        root
    })
}

fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for e in fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let t = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &t);
        } else {
            fs::copy(e.path(), t).unwrap();
        }
    }
}

fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut v = Vec::new();
    for e in fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            v.extend(snapshot(&p));
        } else if let Ok(b) = fs::read(&p) {
            v.push((p, b));
        }
    }
    v.sort();
    v
}

/// Header and rows of a CSV file.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = r.headers().unwrap().iter().map(String::from).collect();
    let rows = r
        .records()
        .map(|x| x.unwrap().iter().map(String::from).collect())
        .collect();
    (header, rows)
}

fn get<'a>(header: &[String], row: &'a [String], name: &str) -> &'a str {
    let i = header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name} in {header:?}"));
    &row[i]
}

/// `(height, fill)` of every filled non-white `<rect>` of an SVG: the bars
/// (the figures' legends are text).
fn bars(svg: &str) -> Vec<(f64, String)> {
    svg.split("<rect")
        .skip(1)
        .filter_map(|t| {
            let t = t.split("/>").next()?;
            let attr = |name: &str| -> Option<String> {
                let i = t.find(&format!(" {name}=\""))? + name.len() + 3;
                Some(t[i..].split('"').next()?.to_string())
            };
            let fill = attr("fill")?;
            (fill.to_uppercase() != "#FFFFFF").then_some((attr("height")?.parse().ok()?, fill))
        })
        .collect()
}

/// Bar heights are `k * value` for one `k` (the figure's y axis starts at
/// 0), within a pixel and a half of rounding.
fn assert_proportional(heights: &[f64], values: &[f64], what: &str) {
    assert_eq!(
        heights.len(),
        values.len(),
        "{what}: bars {heights:?} for values {values:?}"
    );
    let (i, vmax) = values
        .iter()
        .copied()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    let k = heights[i] / vmax;
    for (h, v) in heights.iter().zip(values) {
        assert!(
            (h - k * v).abs() <= 1.5,
            "{what}: a bar of {h} px for {v} (others {heights:?} for {values:?})"
        );
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// The report of the cohort, made once.
fn report() -> &'static (PathBuf, PathBuf) {
    static R: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    R.get_or_init(|| {
        let root = cohort();
        let base = root.parent().unwrap();
        let (ds, rep) = (base.join("dataset"), base.join("report"));
        let o = smg(&["collect", s(root), "--out", s(&ds)]);
        assert!(o.status.success(), "collect: {}", out(&o));
        let o = smg(&["report", s(root), "--out", s(&rep)]);
        assert!(o.status.success(), "report: {}", out(&o));
        assert!(
            out(&o).contains("report.html") && out(&o).contains(" s\n"),
            "the report says what it wrote and how long it took: {}",
            out(&o)
        );
        (ds, rep)
    })
}

#[test]
fn report_figures_show_the_collected_numbers() {
    let before = snapshot(cohort());
    let (ds, rep) = report();
    assert_eq!(
        snapshot(cohort()),
        before,
        "smg report wrote into the sessions"
    );
    let (th, trials) = read_csv(&ds.join("trials.csv"));
    let (ph, people) = read_csv(&ds.join("participants.csv"));
    let cohort_of: BTreeMap<String, String> = people
        .iter()
        .map(|r| {
            (
                get(&ph, r, "participant").to_string(),
                get(&ph, r, "cohort").to_string(),
            )
        })
        .collect();
    assert_eq!(cohort_of.len(), 3);
    let complete_1d =
        |r: &&Vec<String>| get(&th, r, "status") == "complete" && get(&th, r, "task").is_empty();

    // Figure 3: every (participant, placement, motion) with a 1-D row, the
    // mean MAE of its complete trials; the bars in that order.
    let (fh, fig3) = read_csv(&rep.join("error_by_placement.csv"));
    let mut expected: BTreeMap<(String, String, String), Vec<f64>> = BTreeMap::new();
    for r in trials.iter().filter(|r| get(&th, r, "task").is_empty()) {
        let v = expected
            .entry((
                get(&th, r, "participant").into(),
                get(&th, r, "placement").into(),
                get(&th, r, "motion").into(),
            ))
            .or_default();
        if complete_1d(&r) {
            v.push(100.0 * get(&th, r, "mae").parse::<f64>().unwrap());
        }
    }
    assert_eq!(fig3.len(), expected.len(), "{fig3:?}");
    let mut values = Vec::new();
    for r in &fig3 {
        let key = (
            get(&fh, r, "participant").to_string(),
            get(&fh, r, "placement").to_string(),
            get(&fh, r, "motion").to_string(),
        );
        let want = &expected[&key];
        assert_eq!(get(&fh, r, "trials"), want.len().to_string(), "{key:?}");
        assert_eq!(get(&fh, r, "cohort"), cohort_of[&key.0]);
        if want.is_empty() {
            assert_eq!(get(&fh, r, "mae_pct"), "", "{key:?}");
        } else {
            let got: f64 = get(&fh, r, "mae_pct").parse().unwrap();
            assert!(
                (got - mean(want)).abs() < 1e-9,
                "{key:?}: {got} vs {want:?}"
            );
            values.push(got);
        }
    }
    // P02's BIC is not viable: a row without a value, and no bar.
    assert!(fig3.iter().any(|r| get(&fh, r, "participant") == "P02"
        && get(&fh, r, "placement") == "BIC"
        && get(&fh, r, "mae_pct").is_empty()));
    let svg3 = fs::read_to_string(rep.join("error_by_placement.svg")).unwrap();
    let b3: Vec<f64> = bars(&svg3).iter().map(|b| b.0).collect();
    assert_proportional(&b3, &values, "error_by_placement.svg");
    assert!(
        svg3.contains("MAE (% of screen)"),
        "the axis names its unit"
    );

    // Figure 4: per cohort and segment, the mean of the trials' segment MAE.
    let (sh, fig4) = read_csv(&rep.join("error_by_segment.csv"));
    let cohorts: Vec<String> = {
        let mut c: Vec<String> = cohort_of.values().cloned().collect();
        c.sort();
        c.dedup();
        c
    };
    assert_eq!(cohorts, ["sci", "uninjured"], "the cohort has both");
    let segs: Vec<String> = th
        .iter()
        .filter_map(|h| h.strip_prefix("mae_").map(String::from))
        .collect();
    assert_eq!(segs, ["stair", "slow_sine", "fast_sine", "rapid"]);
    let mut values = Vec::new();
    let mut colours = Vec::new();
    for seg in &segs {
        for (ci, c) in cohorts.iter().enumerate() {
            let want: Vec<f64> = trials
                .iter()
                .filter(complete_1d)
                .filter(|r| cohort_of[get(&th, r, "participant")] == *c)
                .map(|r| 100.0 * get(&th, r, &format!("mae_{seg}")).parse::<f64>().unwrap())
                .collect();
            let row = fig4
                .iter()
                .find(|r| get(&sh, r, "cohort") == c && get(&sh, r, "segment") == seg)
                .unwrap_or_else(|| panic!("no {c} {seg} in {fig4:?}"));
            let got: f64 = get(&sh, row, "mae_pct").parse().unwrap();
            assert!(
                (got - mean(&want)).abs() < 1e-9,
                "{c} {seg}: {got} vs {want:?}"
            );
            values.push(got);
            colours.push(ci);
        }
    }
    let b4 = bars(&fs::read_to_string(rep.join("error_by_segment.svg")).unwrap());
    assert_proportional(
        &b4.iter().map(|b| b.0).collect::<Vec<_>>(),
        &values,
        "error_by_segment.svg",
    );
    // Cohorts told apart: one colour per cohort, the same in every group.
    for (b, ci) in b4.iter().zip(&colours) {
        assert_eq!(b.1, b4[*ci].1, "{b4:?}");
    }
    assert_ne!(b4[0].1, b4[1].1);

    // One time-series figure per participant with 1-D trials, one path
    // figure per participant with 2-DOF trials, the survey and time figures,
    // all inline in the page.
    let html = fs::read_to_string(rep.join("report.html")).unwrap();
    for p in cohort_of.keys() {
        for f in [format!("trials_{p}"), format!("paths_{p}")] {
            assert!(rep.join(format!("{f}.svg")).is_file(), "{f}.svg");
            assert!(
                html.contains(&format!("<figure id=\"{f}\"><svg")),
                "{f} inline"
            );
        }
    }
    for f in [
        "error_by_placement",
        "error_by_segment",
        "survey_sam",
        "survey_control",
        "survey_placement_ranking",
        "survey_usefulness",
        "times",
    ] {
        assert!(
            html.contains(&format!("<figure id=\"{f}\"><svg")),
            "{f} inline"
        );
    }
    assert!(
        !html.contains("http://") || !html.contains("<script"),
        "no network, no script"
    );
    assert!(!html.contains("<script") && !html.contains("src=\"http"));
    // Never over an existing report.
    let o = smg(&["report", s(cohort()), "--out", s(rep)]);
    assert_eq!(o.status.code(), Some(2), "{}", out(&o));
    assert!(out(&o).contains("never overwritten"), "{}", out(&o));
}

#[test]
fn report_page_renders_in_headless_chromium() {
    const TEST: &str = "report_page_renders_in_headless_chromium";
    if !Path::new("/usr/bin/chromium").exists() {
        skip(
            TEST,
            "chromium is not installed (apt install chromium; scripts/test does)",
        );
        return;
    }
    let (_, rep) = report();
    let tmp = TempDir::new("report-chromium");
    let url = format!("file://{}", rep.join("report.html").display());
    let chromium = |extra: &[&str]| {
        let mut args = vec![
            "--headless".to_string(),
            "--no-sandbox".into(),
            "--disable-gpu".into(),
            "--no-first-run".into(),
            "--enable-logging=stderr".into(),
            "--v=0".into(),
            format!("--user-data-dir={}", tmp.path().join("profile").display()),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        args.push(url.clone());
        let o = Command::new("/usr/bin/chromium")
            .args(&args)
            .env("HOME", tmp.path())
            .output()
            .expect("run chromium");
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(o.status.success(), "chromium {extra:?}: {err}");
        // The page has no script; any console message is a fault.
        assert!(!err.contains(":CONSOLE("), "console output: {err}");
        o
    };
    // The DOM as the browser built it: every figure is an SVG with its
    // bars and lines, and the tables are there.
    let dom = String::from_utf8_lossy(&chromium(&["--dump-dom"]).stdout).into_owned();
    let svgs = fs::read_dir(rep)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "svg")
        })
        .count();
    assert!(svgs >= 10, "{svgs} figures");
    assert_eq!(
        dom.matches("<svg").count(),
        svgs,
        "every figure inline in the DOM"
    );
    assert!(
        dom.matches("<polyline").count() >= 6,
        "the time series are lines"
    );
    assert!(dom.contains("Best placement per participant"));
    // A screenshot: not blank, with the palette's colours in it.
    let shot = tmp.path().join("shot.png");
    chromium(&[
        "--window-size=1300,2600",
        &format!("--screenshot={}", shot.display()),
    ]);
    let img = opencv::imgcodecs::imread(s(&shot), opencv::imgcodecs::IMREAD_COLOR).unwrap();
    use opencv::prelude::*;
    assert!(
        img.rows() > 1000 && img.cols() > 1000,
        "{}x{}",
        img.cols(),
        img.rows()
    );
    let (mut ink, mut orange) = (0usize, 0usize);
    for y in (0..img.rows()).step_by(2) {
        for x in (0..img.cols()).step_by(2) {
            let p = img.at_2d::<opencv::core::Vec3b>(y, x).unwrap();
            let (b, g, r) = (p[0] as i32, p[1] as i32, p[2] as i32);
            if b + g + r < 600 {
                ink += 1;
            }
            // The first series' Okabe–Ito orange (E69F00), the bars.
            if (r - 0xE6).abs() < 12 && (g - 0x9F).abs() < 12 && b < 20 {
                orange += 1;
            }
        }
    }
    let total = (img.rows() as usize / 2) * (img.cols() as usize / 2);
    assert!(
        ink * 50 > total,
        "the page is almost blank: {ink} of {total}"
    );
    assert!(
        orange > 500,
        "no bars drawn in the screenshot: {orange} orange pixels"
    );
}

/// A copy of the cohort's sessions to damage.
fn copy_of_cohort(name: &str) -> TempDir {
    let tmp = TempDir::new(name);
    copy_dir(cohort(), &tmp.path().join("sessions"));
    tmp
}

fn ses(root: &Path, p: &str) -> PathBuf {
    root.join(format!("sub-{p}")).join("ses-01")
}

/// Drop the 1-D trial rows of `placement` from `trials.csv` and delete
/// their per-frame and recording files.
fn remove_trials(dir: &Path, placement: &str) {
    let path = dir.join("trials.csv");
    let text = fs::read_to_string(&path).unwrap();
    let mut kept = String::new();
    for (i, line) in text.lines().enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        if i > 0 && cells[2] == placement && cells[5].is_empty() {
            continue;
        }
        kept.push_str(line);
        kept.push('\n');
    }
    assert_ne!(kept, text, "{placement} rows found");
    fs::write(&path, kept).unwrap();
    for e in fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        let n = p.file_name().unwrap().to_string_lossy().into_owned();
        if n.contains(&format!("_place-{placement}_")) && !n.contains("_task-") {
            fs::remove_file(p).unwrap();
        }
    }
}

#[test]
fn collect_keeps_skipped_and_not_viable_rows_and_check_names_a_missing_placement() {
    let tmp = copy_of_cohort("skips");
    let root = tmp.path().join("sessions");
    // P01: its EXT trial made into a skip that only events.csv records, as
    // a session of an smg before skipped trials had rows.
    let p1 = ses(&root, "P01");
    remove_trials(&p1, "EXT");
    let events = p1.join("events.csv");
    let mut text = fs::read_to_string(&events).unwrap();
    let last_t = text
        .lines()
        .rev()
        .find_map(|l| l.split(',').next()?.parse::<f64>().ok())
        .unwrap();
    text.push_str(&format!(
        "{last_t},2026-01-01T00:00:00.000Z,decision,one_dof.EXT.prescribed.trial1.trial,skipped: cramp\n"
    ));
    fs::write(&events, text).unwrap();
    // P03: its EXT trial gone without a trace.
    remove_trials(&ses(&root, "P03"), "EXT");

    let o = smg(&["check", s(&root)]);
    let text = out(&o);
    assert_eq!(o.status.code(), Some(1), "{text}");
    assert!(
        text.contains("sub-P01/ses-01: ok — 3 trials, 1 skipped, 0 not viable"),
        "{text}"
    );
    assert!(
        text.contains("sub-P02/ses-01: ok — 3 trials, 0 skipped, 1 not viable"),
        "{text}"
    );
    assert!(
        text.contains(
            "sub-P03/ses-01: trials.csv: no trial, skip or not-viable for placement EXT motion prescribed"
        ),
        "{text}"
    );
    assert!(
        text.contains("checked 3 session(s): 2 ok, 1 with problems"),
        "{text}"
    );

    let ds = tmp.path().join("ds");
    let o = smg(&["collect", s(&root), "--out", s(&ds)]);
    assert!(o.status.success(), "{}", out(&o));
    assert!(out(&o).contains("left out: sub-P03/ses-01"), "{}", out(&o));
    let (h, rows) = read_csv(&ds.join("trials.csv"));
    let find = |p: &str, pl: &str| -> Vec<&Vec<String>> {
        rows.iter()
            .filter(|r| {
                get(&h, r, "participant") == p
                    && get(&h, r, "placement") == pl
                    && get(&h, r, "task").is_empty()
            })
            .collect()
    };
    let skipped = find("P01", "EXT");
    assert_eq!(skipped.len(), 1, "{rows:?}");
    assert_eq!(get(&h, skipped[0], "status"), "skipped");
    assert_eq!(get(&h, skipped[0], "reason"), "cramp");
    assert_eq!(get(&h, skipped[0], "motion"), "prescribed");
    let nv = find("P02", "BIC");
    assert_eq!(nv.len(), 1, "{rows:?}");
    assert_eq!(get(&h, nv[0], "status"), "not_viable");
    assert!(!get(&h, nv[0], "reason").is_empty(), "{:?}", nv[0]);
    assert_eq!(get(&h, nv[0], "mae"), "");
    assert!(find("P03", "BIC").is_empty(), "P03 left out");
}

#[test]
fn deep_check_replays_the_recordings_and_finds_a_changed_signal() {
    let tmp = copy_of_cohort("deep");
    let root = tmp.path().join("sessions");
    let p1 = ses(&root, "P01");
    let o = smg(&["check", "--deep", s(&p1)]);
    assert_eq!(o.status.code(), Some(0), "{}", out(&o));
    assert!(out(&o).starts_with("sub-P01/ses-01: ok — "), "{}", out(&o));
    // One logged cursor value changed, the row count kept: only the replay
    // can tell.
    let frames = fs::read_dir(&p1)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| {
            let n = p.file_name().unwrap().to_string_lossy();
            n.contains("_place-BIC_") && n.ends_with("_frames.csv") && !n.contains("_task-")
        })
        .unwrap();
    let text = fs::read_to_string(&frames).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut cells: Vec<String> = lines[100].split(',').map(String::from).collect();
    let y: f64 = cells[3].parse().unwrap();
    cells[3] = format!("{}", if y > 0.5 { y - 0.3 } else { y + 0.3 });
    lines[100] = cells.join(",");
    fs::write(&frames, lines.join("\n") + "\n").unwrap();
    let o = smg(&["check", s(&p1)]);
    assert_eq!(o.status.code(), Some(0), "without --deep: {}", out(&o));
    let o = smg(&["check", "--deep", s(&p1)]);
    let text = out(&o);
    assert_eq!(o.status.code(), Some(1), "{text}");
    assert!(text.contains("sub-P01/ses-01: replay: "), "{text}");
    assert!(text.contains("BIC"), "names the trial: {text}");
}

struct Child(std::process::Child);
impl Drop for Child {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn a_running_session_is_read_as_in_progress_and_never_written() {
    let tmp = TempDir::new("live");
    let root = tmp.path().join("sessions");
    copy_dir(&ses(cohort(), "P01"), &ses(&root, "P01"));
    // A session running in real time beside it.
    let demo = Child(
        demo_command(&root, &["--speed", "1", "--participant", "P05"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let live = ses(&root, "P05");
    // Wait for its first trial to be running (a per-frame file, no row).
    let started = Instant::now();
    let running = || {
        fs::read_dir(&live).is_ok_and(|d| {
            d.filter_map(|e| e.ok())
                .any(|e| e.file_name().to_string_lossy().ends_with("_frames.csv"))
        })
    };
    while !running() {
        assert!(
            started.elapsed() < Duration::from_secs(90),
            "the live demo started no trial"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    std::thread::sleep(Duration::from_millis(500));
    let lock = fs::read(live.join(".lock")).expect("the running session holds its lock");
    let o = smg(&["check", s(&root)]);
    let text = out(&o);
    assert_eq!(o.status.code(), Some(0), "{text}");
    assert!(
        text.contains("sub-P05/ses-01: ok (in progress) — "),
        "{text}"
    );
    assert!(text.contains(", 1 running"), "{text}");
    assert!(text.contains("1 in progress"), "{text}");
    let ds = tmp.path().join("ds");
    let o = smg(&["collect", s(&root), "--out", s(&ds)]);
    assert!(o.status.success(), "{}", out(&o));
    assert!(
        out(&o).contains("left out: sub-P05/ses-01 (in progress;"),
        "{}",
        out(&o)
    );
    let (h, rows) = read_csv(&ds.join("participants.csv"));
    assert_eq!(rows.len(), 1);
    assert_eq!(get(&h, &rows[0], "participant"), "P01");
    let rep = tmp.path().join("rep");
    let o = smg(&["report", s(&root), "--out", s(&rep)]);
    assert!(o.status.success(), "{}", out(&o));
    assert!(out(&o).contains("left out: sub-P05/ses-01 (in progress;"));
    let html = fs::read_to_string(rep.join("report.html")).unwrap();
    assert!(
        html.contains("sub-P05/ses-01 (in progress"),
        "the page says so"
    );
    // The readers took no lock of their own and left the session's alone.
    assert_eq!(fs::read(live.join(".lock")).unwrap(), lock);
    drop(demo);
}

/// The points of every `<polyline>` of an SVG.
fn polylines(svg: &str) -> Vec<Vec<(f64, f64)>> {
    svg.split("<polyline")
        .skip(1)
        .filter_map(|t| {
            let i = t.find(" points=\"")? + 9;
            let pts = t[i..].split('"').next()?;
            Some(
                pts.split_whitespace()
                    .filter_map(|p| {
                        let (x, y) = p.split_once(',')?;
                        Some((x.parse().ok()?, y.parse().ok()?))
                    })
                    .collect(),
            )
        })
        .collect()
}

/// The `width` and `height` of an SVG's root element, in pixels.
fn svg_size(svg: &str) -> (i32, i32) {
    let head = &svg[svg.find("<svg").expect("an <svg> element")..];
    let head = &head[..head.find('>').unwrap()];
    let attr = |name: &str| -> i32 {
        let i = head.find(&format!(" {name}=\"")).unwrap() + name.len() + 3;
        head[i..].split('"').next().unwrap().parse().unwrap()
    };
    (attr("width"), attr("height"))
}

/// `<name>.png` beside `<name>.svg` draws the same picture: a PNG of the
/// SVG's size, and at the middle of every filled non-white rectangle of
/// the SVG (the bars) a pixel of that rectangle's colour. Returns how many
/// rectangles were compared.
fn assert_png_matches_svg(svg_path: &Path) -> usize {
    use opencv::prelude::*;
    let svg = fs::read_to_string(svg_path).unwrap();
    let png = svg_path.with_extension("png");
    let bytes = fs::read(&png).unwrap_or_else(|e| panic!("{}: {e}", png.display()));
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", png.display());
    let img = opencv::imgcodecs::imdecode(
        &opencv::core::Vector::<u8>::from_slice(&bytes),
        opencv::imgcodecs::IMREAD_COLOR,
    )
    .unwrap();
    assert_eq!(
        (img.cols(), img.rows()),
        svg_size(&svg),
        "{}: the PNG's size is the SVG's",
        png.display()
    );
    let mut compared = 0;
    for t in svg.split("<rect").skip(1) {
        let t = t.split("/>").next().unwrap();
        let attr = |name: &str| -> Option<String> {
            let i = t.find(&format!(" {name}=\""))? + name.len() + 3;
            Some(t[i..].split('"').next()?.to_string())
        };
        let num = |name: &str| attr(name).and_then(|v| v.parse::<f64>().ok());
        let (Some(fill), Some(x), Some(y), Some(w), Some(h)) = (
            attr("fill"),
            num("x"),
            num("y"),
            num("width"),
            num("height"),
        ) else {
            continue;
        };
        if fill.to_uppercase() == "#FFFFFF" || w < 4.0 || h < 4.0 {
            continue;
        }
        let want: Vec<i32> = (0..3)
            .map(|k| i32::from_str_radix(&fill[1 + 2 * k..3 + 2 * k], 16).unwrap())
            .collect();
        let p = img
            .at_2d::<opencv::core::Vec3b>((y + h / 2.0) as i32, (x + w / 2.0) as i32)
            .unwrap();
        let got = [p[2] as i32, p[1] as i32, p[0] as i32];
        assert!(
            got.iter().zip(&want).all(|(g, w)| (g - w).abs() <= 2),
            "{}: {got:?} at the middle of the SVG's {fill} bar at ({x}, {y})",
            png.display()
        );
        compared += 1;
    }
    // Text is drawn in the PNG too (the bundled font): ink in the title
    // band at the top left, where the SVG has its title.
    let mut ink = 0;
    for yy in 6..26 {
        for xx in 10..200.min(img.cols()) {
            let p = img.at_2d::<opencv::core::Vec3b>(yy, xx).unwrap();
            ink += usize::from(p.iter().map(|&c| c as u32).sum::<u32>() < 3 * 128);
        }
    }
    assert!(ink > 50, "{}: no title drawn ({ink} px)", png.display());
    compared
}

#[test]
fn every_report_figure_is_also_a_png_of_the_same_picture() {
    let (_, rep) = report();
    let (mut figures, mut bars) = (0, 0);
    for e in fs::read_dir(rep).unwrap() {
        let path = e.unwrap().path();
        if path.extension().is_some_and(|x| x == "svg") {
            figures += 1;
            bars += assert_png_matches_svg(&path);
        }
    }
    assert!(figures >= 10, "{figures} figures");
    assert!(bars >= 20, "{bars} bars compared");
    let pngs = fs::read_dir(rep)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "png")
        })
        .count();
    assert_eq!(pngs, figures, "one PNG per SVG, no other");
}

#[test]
fn protocol_plan_prints_the_steps_and_draws_the_targets() {
    let tmp = TempDir::new("plan");
    let figs = tmp.path().join("figs");
    let o = smg(&["protocol", "plan", QUICK, "--figures", s(&figs)]);
    let text = out(&o);
    assert!(o.status.success(), "{text}");
    let p = smg::protocol::Protocol::from_file(QUICK).unwrap();
    let plan = p.plan();
    for st in &plan {
        assert!(text.contains(&st.id), "{} missing: {text}", st.id);
    }
    assert!(
        text.contains("attempts at most 2"),
        "the recalibration limit: {text}"
    );
    assert!(text.contains("stair stair 0-"), "segments: {text}");
    assert!(text.contains("valence \""), "survey items: {text}");
    let trial_s: f64 = smg::protocol::outline::trial_seconds(&p);
    let secs = trial_s.round() as u64;
    assert!(
        text.contains("of target following; whole session about")
            && text.contains(&format!(
                "{}:{:02}:{:02} of target",
                secs / 3600,
                secs / 60 % 60,
                secs % 60
            )),
        "{trial_s} s of trials: {text}"
    );
    // The 1-D figure's first line is the whole trial, one point per frame,
    // each at the target's height.
    let svg = fs::read_to_string(figs.join("trial_1d.svg")).unwrap();
    let lines = polylines(&svg);
    let traj = p.trajectory_1d(p.seed());
    let dt = 1.0 / p.frame_rate_hz();
    let n = (traj.length_s() / dt).ceil() as usize + 1;
    let whole = lines
        .iter()
        .find(|l| l.len() == n)
        .expect("the whole trial's line");
    let heights: Vec<f64> = (0..n)
        .map(|i| 1.0 - traj.target_1d((i as f64 * dt).min(traj.length_s())))
        .collect();
    let (lo, hi) = (
        (0..n)
            .min_by(|&a, &b| heights[a].total_cmp(&heights[b]))
            .unwrap(),
        (0..n)
            .max_by(|&a, &b| heights[a].total_cmp(&heights[b]))
            .unwrap(),
    );
    let k = (whole[hi].1 - whole[lo].1) / (heights[hi] - heights[lo]);
    assert!(k < 0.0, "higher targets are drawn higher (smaller pixel y)");
    for (pt, h) in whole.iter().zip(&heights) {
        let want = whole[lo].1 + k * (h - heights[lo]);
        assert!((pt.1 - want).abs() <= 1.5, "{pt:?} for height {h}");
    }
    let tasks = fs::read_to_string(figs.join("tasks_2d.svg")).unwrap();
    assert!(
        polylines(&tasks).len() >= p.two_dof().unwrap().tasks.len(),
        "one path per task"
    );
    // Each also as a PNG of the same size, its text drawn.
    for f in ["trial_1d.svg", "tasks_2d.svg"] {
        assert_png_matches_svg(&figs.join(f));
    }
    // Never over an existing folder.
    let o = smg(&["protocol", "plan", QUICK, "--figures", s(&figs)]);
    assert_eq!(o.status.code(), Some(2), "{}", out(&o));
}
