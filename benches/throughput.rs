//! Tracking throughput, like for like with the paper's Python pipeline
//! (`bench/lk_python.py`): the same frames (written here as PNGs for the
//! Python side to read), decoded into memory first, then
//! `goodFeaturesToTrack` (30 corners) and Lucas–Kanade frame to frame at
//! 512x512 with a 21x21 window, 3 pyramid levels, 30 iterations / 0.01 px.
//! The Rust side is smg's own `LkTracker`, which builds each frame's pyramid
//! once and keeps it for the next frame. Prints `rust NAME frames=N
//! seconds=S fps=F` per data set (median of passes). Run by
//! `scripts/bench-python`, or alone with `cargo bench --bench throughput`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use opencv::core::{no_array, Mat, Point2f, Vector};
use opencv::prelude::*;
use smg::frames::{open_working, FrameSource, Roi, SourceEvent, SourceUri};
use smg::tracking::lk::LkTracker;
use smg::tracking::params::LkParams;
use smg::tracking::Point;

const PASSES: usize = 7;

fn load(uri: &str, roi: Option<Roi>) -> Vec<Mat> {
    let mut src = open_working(&SourceUri::parse(uri).unwrap(), roi, 512, 512).unwrap();
    let mut v = vec![];
    loop {
        match src.next_event() {
            SourceEvent::Frame(f) => v.push(f.image),
            SourceEvent::End => break,
            SourceEvent::Fault(f) => panic!("{f}"),
        }
    }
    v
}

fn write_pngs(frames: &[Mat], dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    for (i, f) in frames.iter().enumerate() {
        let p = dir.join(format!("{i:05}.png"));
        if !p.exists() {
            opencv::imgcodecs::imwrite(p.to_str().unwrap(), f, &Vector::new()).unwrap();
        }
    }
}

fn one_pass(frames: &[Mat]) -> f64 {
    let t0 = Instant::now();
    let mut corners: Vector<Point2f> = Vector::new();
    opencv::imgproc::good_features_to_track(
        &frames[0],
        &mut corners,
        30,
        0.01,
        7.0,
        &no_array(),
        3,
        false,
        0.04,
    )
    .unwrap();
    let pts: Vec<Point> = corners
        .iter()
        .map(|c| Point::new(c.x as f64, c.y as f64))
        .collect();
    let params = LkParams::default();
    let mut t = LkTracker::new(&frames[0], &pts, &params).unwrap();
    if std::env::var_os("SMG_BENCH_SEQUENTIAL").is_some() {
        for f in &frames[1..] {
            t.track(f).unwrap();
        }
    } else {
        let rest: Vec<&Mat> = frames[1..].iter().collect();
        smg::tracking::pipeline::track_frames(&mut t, &rest, &params).unwrap();
    }
    t0.elapsed().as_secs_f64()
}

/// Single-threaded cost of each stage, ms per frame: building the pyramids,
/// then tracking with every pyramid already built.
fn stages(frames: &[Mat], groups: usize) -> (f64, f64) {
    let params = LkParams::default();
    let threads = opencv::core::get_num_threads().unwrap();
    opencv::core::set_num_threads(1).unwrap();
    let t0 = Instant::now();
    let pyrs: Vec<_> = frames[1..]
        .iter()
        .map(|f| smg::tracking::lk::build_pyramid_for(f, &params).unwrap())
        .collect();
    let pyr_ms = t0.elapsed().as_secs_f64() * 1e3 / pyrs.len() as f64;
    // Full-image derivatives of every level, our way and OpenCV's.
    let t0 = Instant::now();
    let mut scratch = smg::tracking::lk::ScharrScratch::default();
    let mut derivs: Vec<Mat> = Vec::new();
    for p in &pyrs {
        for l in 0..p.len() {
            let img = p.get(l).unwrap();
            if derivs.len() <= l {
                derivs.push(
                    Mat::new_rows_cols_with_default(
                        img.rows(),
                        img.cols(),
                        opencv::core::CV_16SC2,
                        0.into(),
                    )
                    .unwrap(),
                );
            }
            smg::tracking::lk::scharr_regions(
                &img,
                &mut derivs[l],
                &[(0, 0, img.cols(), img.rows())],
                &mut scratch,
            )
            .unwrap();
        }
    }
    let full_ms = t0.elapsed().as_secs_f64() * 1e3 / pyrs.len() as f64;
    let t0 = Instant::now();
    for f in &frames[1..] {
        smg::tracking::lk::build_pyramid_with_derivatives(f, &params).unwrap();
    }
    let cv_ms = t0.elapsed().as_secs_f64() * 1e3 / pyrs.len() as f64;
    eprintln!("full-image derivatives: ours {full_ms:.3} ms/frame; OpenCV pyramid with derivatives {cv_ms:.3} ms/frame; our pyramid {pyr_ms:.3}");
    let mut corners: Vector<Point2f> = Vector::new();
    opencv::imgproc::good_features_to_track(
        &frames[0],
        &mut corners,
        30,
        0.01,
        7.0,
        &no_array(),
        3,
        false,
        0.04,
    )
    .unwrap();
    let pts: Vec<Point> = corners
        .iter()
        .map(|c| Point::new(c.x as f64, c.y as f64))
        .collect();
    let mut t = LkTracker::new(&frames[0], &pts, &params).unwrap();
    t.set_groups(groups).unwrap();
    let n = pyrs.len();
    let t0 = Instant::now();
    for p in pyrs {
        t.track_pyramid(p).unwrap();
    }
    let lk_ms = t0.elapsed().as_secs_f64() * 1e3 / n as f64;
    opencv::core::set_num_threads(threads).unwrap();
    (pyr_ms, lk_ms)
}

fn main() {
    // Skip criterion's own flags (`cargo bench` passes --bench).
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = root.join("target/bench-frames");
    let mut sets = vec![("phantom", load("synthetic:frames=600", None))];
    let clip = std::env::var_os("SMG_ULTRASOUND_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("../shared/data/ultrasound"))
        .join("drazan2019_mg_isometric_max_01_push_01.mp4");
    if clip.exists() {
        let roi = Roi::parse("210,43,727,578").unwrap();
        sets.push((
            "isometric",
            load(&format!("video:{}", clip.display()), Some(roi)),
        ));
    } else {
        eprintln!("SKIPPED isometric: {} not found", clip.display());
    }
    for (name, frames) in &sets {
        write_pngs(frames, &out.join(name));
        one_pass(frames); // warm up
        let passes = std::env::var("SMG_BENCH_PASSES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(PASSES);
        let mut times: Vec<f64> = (0..passes.max(1)).map(|_| one_pass(frames)).collect();
        times.sort_by(f64::total_cmp);
        let med = times[0];
        println!(
            "rust {name} frames={} seconds={med:.4} fps={:.1}",
            frames.len(),
            frames.len() as f64 / med
        );
    }
    for (name, frames) in &sets {
        let (p, l) = stages(frames, 1);
        let (_, l2) = stages(frames, 2);
        println!("stages {name} pyramid_ms={p:.3} lk_ms={l:.3} lk_2groups_ms={l2:.3}");
    }
    println!("frames written to {}", out.display());
}
