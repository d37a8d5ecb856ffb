//! Tracking throughput, like for like with the paper's Python pipeline
//! (`bench/lk_python.py`): the same frames (written here as PNGs for the
//! Python side to read), decoded into memory first, then
//! `goodFeaturesToTrack` (30 corners) and Lucas–Kanade frame to frame at
//! 512x512 with a 21x21 window, 3 pyramid levels, 30 iterations / 0.01 px.
//! The Rust side is smg's own `LkTracker` in batch mode
//! (`tracking::pipeline`), which builds each frame's pyramid once and keeps
//! it for the next frame. Prints `rust NAME frames=N seconds=S fps=F` per
//! data set (the best of `SMG_BENCH_PASSES` passes, default 7: the least
//! disturbed by the machine), and `rust anchored-NAME ...` for the default
//! `anchored` tracker on the same corners and frames (every calibration
//! pose a reference and keyframes, since issue 22), `rust
//! anchored-probe-NAME ...` for it with the fallback probe
//! (`fallback_probe` 5), `rust anchored-guess1-NAME ...` for it with the
//! anchored solve on the finest level only (`guess_levels` 1), `rust
//! anchored-lk-NAME ...` and `rust
//! anchored-predict-NAME ...` for the one-reference tracker it was before
//! (`RobustParams::one_reference`) with the chained guess made by LK and
//! carried on from the last motion (all of which `scripts/bench-python`
//! sets against the Python paper pipeline), then each stage's cost on one
//! thread. Run by `scripts/bench-python`, or alone with `cargo bench
//! --bench throughput` (`SMG_BENCH_SEQUENTIAL=1`: frame by frame on one
//! thread, as a live session tracks; `SMG_BENCH_STAGED=1`: one pyramid
//! thread and one tracking thread, the solves unsplit; `SMG_BENCH_GROUPS=N`:
//! the paper's tracker with its points in N groups, where the default takes
//! one group per core).

use std::path::{Path, PathBuf};
use std::time::Instant;

use opencv::core::{no_array, Mat, Point2f, Vector};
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

/// The paper's Python: `goodFeaturesToTrack` with 30 corners.
fn corners(first: &Mat) -> Vec<Point> {
    let mut corners: Vector<Point2f> = Vector::new();
    opencv::imgproc::good_features_to_track(
        first,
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
    corners
        .iter()
        .map(|c| Point::new(c.x as f64, c.y as f64))
        .collect()
}

/// The default `anchored` tracker on the same corners, as `smg track`
/// runs it in a batch (`pipeline::track_frames`: frame by frame in a pool
/// of one thread per core, the next frame's pyramid and the pieces of each
/// solve on whichever is free), frame by frame on one thread with
/// `SMG_BENCH_SEQUENTIAL`, or on one pyramid thread and one tracking thread
/// (as before issue 26's split solves) with `SMG_BENCH_STAGED`.
fn one_pass_anchored(frames: &[Mat]) -> f64 {
    anchored_pass(frames, smg::tracking::TrackingParams::default())
}

/// The default with the fallback probe (`fallback_probe` 5: while the last
/// frame fell back, every fifth point first).
fn one_pass_probe(frames: &[Mat]) -> f64 {
    let mut p = smg::tracking::TrackingParams::default();
    p.robust.fallback_probe = 5;
    anchored_pass(frames, p)
}

/// The default with the anchored solve from the predicted guess on the
/// finest level only (`guess_levels` 1).
fn one_pass_guess1(frames: &[Mat]) -> f64 {
    let mut p = smg::tracking::TrackingParams::default();
    p.robust.guess_levels = 1;
    anchored_pass(frames, p)
}

/// The one-reference tracker with the chained guess made by LK on every
/// level (`ChainedGuess::Lk`: three solves a frame; the default before
/// issues 22 and 26).
fn one_pass_lk(frames: &[Mat]) -> f64 {
    anchored_pass(frames, with(smg::tracking::robust::ChainedGuess::Lk, 0))
}

/// The one-reference tracker with the chained guess carried on from the
/// last motion (`ChainedGuess::Predict`: two solves a frame, not three).
fn one_pass_predict(frames: &[Mat]) -> f64 {
    anchored_pass(
        frames,
        with(smg::tracking::robust::ChainedGuess::Predict, 0),
    )
}

/// The one-reference tracker (`RobustParams::one_reference`, the default
/// before issue 22) with this chained guess and fallback probe.
fn with(chained: smg::tracking::robust::ChainedGuess, probe: u32) -> smg::tracking::TrackingParams {
    smg::tracking::TrackingParams {
        robust: smg::tracking::robust::RobustParams {
            chained,
            fallback_probe: probe,
            ..smg::tracking::robust::RobustParams::one_reference()
        },
        ..smg::tracking::TrackingParams::default()
    }
}

fn anchored_pass(frames: &[Mat], params: smg::tracking::TrackingParams) -> f64 {
    let t0 = Instant::now();
    let pts = corners(&frames[0]);
    let mut t = smg::tracking::tracker::PointTracker::new(&frames[0], &pts, &params).unwrap();
    let rest: Vec<&Mat> = frames[1..].iter().collect();
    if std::env::var_os("SMG_BENCH_SEQUENTIAL").is_some() {
        for f in &frames[1..] {
            t.track(f).unwrap();
        }
    } else if std::env::var_os("SMG_BENCH_STAGED").is_some() {
        smg::tracking::pipeline::track_frames_staged(&mut t, &rest, &params.lk).unwrap();
    } else {
        smg::tracking::pipeline::track_frames(&mut t, &rest, &params.lk).unwrap();
    }
    t0.elapsed().as_secs_f64()
}

fn one_pass(frames: &[Mat]) -> f64 {
    let t0 = Instant::now();
    let pts = corners(&frames[0]);
    let params = LkParams::default();
    let mut t = LkTracker::new(&frames[0], &pts, &params).unwrap();
    if std::env::var_os("SMG_BENCH_SEQUENTIAL").is_some() {
        for f in &frames[1..] {
            t.track(f).unwrap();
        }
    } else if std::env::var_os("SMG_BENCH_STAGED").is_some() {
        let rest: Vec<&Mat> = frames[1..].iter().collect();
        opencv::core::set_num_threads(1).unwrap();
        smg::tracking::pipeline::track_frames_staged(&mut t, &rest, &params).unwrap();
    } else if let Some(g) = std::env::var("SMG_BENCH_GROUPS")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        let rest: Vec<&Mat> = frames[1..].iter().collect();
        opencv::core::set_num_threads(1).unwrap();
        t.track_batch(&rest, g).unwrap();
    } else {
        let rest: Vec<&Mat> = frames[1..].iter().collect();
        smg::tracking::pipeline::track_frames(&mut t, &rest, &params).unwrap();
    }
    t0.elapsed().as_secs_f64()
}

/// Single-threaded cost of each stage, ms per frame: building the pyramids,
/// then tracking with every pyramid already built.
fn stages(frames: &[Mat]) -> (f64, f64) {
    let params = LkParams::default();
    let threads = opencv::core::get_num_threads().unwrap();
    opencv::core::set_num_threads(1).unwrap();
    let t0 = Instant::now();
    let pyrs: Vec<_> = frames[1..]
        .iter()
        .map(|f| smg::tracking::lk::build_pyramid_for(f, &params).unwrap())
        .collect();
    let pyr_ms = t0.elapsed().as_secs_f64() * 1e3 / pyrs.len() as f64;
    let pts = corners(&frames[0]);
    let mut t = LkTracker::new(&frames[0], &pts, &params).unwrap();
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
        let passes = std::env::var("SMG_BENCH_PASSES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(PASSES);
        for (row, pass) in [
            (name.to_string(), one_pass as fn(&[Mat]) -> f64),
            (format!("anchored-{name}"), one_pass_anchored),
            (format!("anchored-probe-{name}"), one_pass_probe),
            (format!("anchored-guess1-{name}"), one_pass_guess1),
            (format!("anchored-lk-{name}"), one_pass_lk),
            (format!("anchored-predict-{name}"), one_pass_predict),
        ] {
            pass(frames); // warm up
                          // Alternating, so that both rows see the same machine.
            let mut times: Vec<f64> = (0..passes.max(1)).map(|_| pass(frames)).collect();
            times.sort_by(f64::total_cmp);
            let best = times[0];
            println!(
                "rust {row} frames={} seconds={best:.4} fps={:.1}",
                frames.len(),
                frames.len() as f64 / best
            );
        }
    }
    for (name, frames) in &sets {
        let (p, l) = stages(frames);
        println!("stages {name} pyramid_ms={p:.3} lk_ms={l:.3} (one thread each)");
    }
    println!("frames written to {}", out.display());
}
