//! Per-frame costs at the paper's working size (512x512, 30 Hz): the
//! tracker's frame-to-frame step with up to 30 points (what must stay far
//! below the 33 ms frame interval), point selection, and the phantom's
//! rendering (what synthetic sessions and tests pay per frame); the default
//! `anchored` tracker's step with its per-frame median, p95 and p99; and
//! what the live suitability readout (issue 20) adds to a frame, beside the
//! tracker's step it rides on.

use criterion::{criterion_group, criterion_main, Criterion};
use smg::frames::mat_from_gray;
use smg::frames::phantom::{Phantom, Pose};
use smg::frames::synthetic::SyntheticParams;
use smg::tracking::lk::LkTracker;
use smg::tracking::params::{LkParams, SelectParams, TrackingParams};
use smg::tracking::robust::{AnchoredTracker, ChainedGuess, RobustParams, Solver};
use smg::tracking::select::select_points;
use smg::tracking::tracker::PointTracker;

fn frames(n: usize) -> Vec<opencv::core::Mat> {
    let p = SyntheticParams::default();
    let ph = Phantom::new(p.phantom_params());
    let mut buf = vec![];
    (0..n)
        .map(|i| {
            let t = i as f64 / 30.0;
            ph.render(
                Pose {
                    p: (t * 2.0).sin(),
                    q: 0.0,
                },
                i as u64,
                &mut buf,
            );
            mat_from_gray(&buf, 512, 512).unwrap()
        })
        .collect()
}

/// One tracker's per-frame times (ms, each frame timed on its own): the
/// median, p95 and p99 line.
fn print_per_frame(name: &str, points: usize, mut v: Vec<f64>) {
    v.sort_by(f64::total_cmp);
    let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    println!(
        "{name}_track_frame_512_{points}pts per frame: median {:.3} ms, p95 {:.3} ms, p99 {:.3} ms (2000 frames, alternating)",
        q(0.5),
        q(0.95),
        q(0.99)
    );
}

fn bench(c: &mut Criterion) {
    let fr = frames(64);
    let sel = select_points(
        &fr[0],
        512,
        512,
        &SelectParams {
            max_points: 30,
            ..SelectParams::default()
        },
    )
    .unwrap();
    c.bench_function("select_points_512", |b| {
        b.iter(|| select_points(&fr[0], 512, 512, &SelectParams::default()).unwrap())
    });
    // The tracker's per-frame step: build this frame's pyramid, LK from the
    // kept previous pyramid. Frames cycle forwards and back so motion stays
    // frame-to-frame sized.
    let mut tracker = LkTracker::new(&fr[0], &sel.points, &LkParams::default()).unwrap();
    let mut k = 0usize;
    c.bench_function(
        &format!("lk_track_frame_512_{}pts", sel.points.len()),
        |b| {
            b.iter(|| {
                k += 1;
                let i = k % 126;
                let idx = if i < 64 { i } else { 126 - i };
                tracker.track(&fr[idx.min(63)]).unwrap().len()
            })
        },
    );
    // The default `anchored` tracker's live step (three solves, the
    // reference's pyramid kept). Criterion gives the mean; a live session
    // cares about the slow frames too, so first each of 2000 frames is
    // timed on its own and the median, p95 and p99 printed.
    let params = TrackingParams::default();
    let mut anchored = PointTracker::new(&fr[0], &sel.points, &params).unwrap();
    let idx = |k: usize| {
        let i = k % 126;
        (if i < 64 { i } else { 126 - i }).min(63)
    };
    // `paper` frame by frame alongside, so that both see the same machine.
    let mut paper = PointTracker::new(
        &fr[0],
        &sel.points,
        &TrackingParams::for_config(smg::tracking::TrackerConfig::Paper),
    )
    .unwrap();
    // And the anchored tracker on OpenCV's calls and pyramids (what it was
    // before `lkflow`; the same numbers).
    let mut before = AnchoredTracker::with_solver(
        &fr[0],
        &sel.points,
        &params.lk,
        &params.robust,
        Solver::OpenCv,
    )
    .unwrap();
    // What each solve costs: without re-finding (chained step, anchored
    // solve, backward check), and the chained step alone (no anchoring).
    let part = |rp: RobustParams| AnchoredTracker::new(&fr[0], &sel.points, &params.lk, &rp);
    let mut no_refind = part(RobustParams {
        refind: false,
        ..RobustParams::default()
    })
    .unwrap();
    let mut chained = part(RobustParams {
        anchor: false,
        ..RobustParams::default()
    })
    .unwrap();
    // The cheaper guesses (`ChainedGuess`): the chained step on the
    // full-size level alone, and no chained step (the last motion).
    let mut chain_l1 = part(RobustParams {
        chained: ChainedGuess::Levels(1),
        ..RobustParams::default()
    })
    .unwrap();
    let mut predict = part(RobustParams {
        chained: ChainedGuess::Predict,
        ..RobustParams::default()
    })
    .unwrap();
    let mut per: [Vec<f64>; 7] = Default::default();
    let time = |out: &mut Vec<f64>, f: &mut dyn FnMut()| {
        let t0 = std::time::Instant::now();
        f();
        out.push(t0.elapsed().as_secs_f64() * 1e3);
    };
    for k in 1..=2000 {
        let f = &fr[idx(k)];
        time(&mut per[0], &mut || {
            anchored.track(f).unwrap();
        });
        time(&mut per[1], &mut || {
            paper.track(f).unwrap();
        });
        time(&mut per[2], &mut || {
            before.track(f).unwrap();
        });
        time(&mut per[3], &mut || {
            no_refind.track(f).unwrap();
        });
        time(&mut per[4], &mut || {
            chained.track(f).unwrap();
        });
        time(&mut per[5], &mut || {
            chain_l1.track(f).unwrap();
        });
        time(&mut per[6], &mut || {
            predict.track(f).unwrap();
        });
    }
    let [per_a, per_p, per_b, per_n, per_c, per_l1, per_pr] = per;
    for (name, v) in [
        ("anchored", per_a),
        ("paper", per_p),
        ("anchored-on-opencv-calls", per_b),
        ("anchored-without-refinding", per_n),
        ("anchored-chained-step-only", per_c),
        ("anchored-chain-L1", per_l1),
        ("anchored-predict", per_pr),
    ] {
        print_per_frame(name, sel.points.len(), v);
    }
    let mut k = 0usize;
    c.bench_function(
        &format!("anchored_track_frame_512_{}pts", sel.points.len()),
        |b| {
            b.iter(|| {
                k += 1;
                anchored.track(&fr[idx(k)]).unwrap().len()
            })
        },
    );
    let ph = Phantom::new(SyntheticParams::default().phantom_params());
    let mut buf = vec![];
    let mut i = 0u64;
    c.bench_function("phantom_render_512", |b| {
        b.iter(|| {
            i += 1;
            ph.render(Pose { p: 0.3, q: 0.1 }, i, &mut buf);
            buf[1000]
        })
    });
}

/// The live suitability readout's cost on the tracking thread: the
/// `anchored` tracker's points fed to `LiveReadout` frame by frame (the
/// newest 15 s kept, assessed every 15th frame once 2 s are in), each
/// frame's push timed on its own beside the tracker's step. The readout
/// adds its median to every frame and its slowest (an assessment) to one
/// frame in 15.
fn bench_suitability(c: &mut Criterion) {
    use smg::tracking::suitability::{
        corner_quality, AssessWorker, LiveReadout, SuitabilityParams,
    };
    let fr = frames(64);
    let sel = select_points(&fr[0], 512, 512, &SelectParams::default()).unwrap();
    let params = TrackingParams::default();
    let worker = AssessWorker::spawn().unwrap();
    let idx = |k: usize| {
        let i = k % 126;
        (if i < 64 { i } else { 126 - i }).min(63)
    };
    // The tracking thread's cost per frame, the assessment on it
    // (synchronous, as before issue 20 item 1) and on the worker (the
    // session's live tracker now).
    let mut last = None;
    for mode in ["sync", "worker"] {
        let mut tracker = PointTracker::new(&fr[0], &sel.points, &params).unwrap();
        let live = LiveReadout::new(
            sel.points.clone(),
            corner_quality(&fr[0], &sel.points).unwrap(),
            1,
            SuitabilityParams::default(),
        );
        let mut live = if mode == "worker" {
            live.with_worker(&worker)
        } else {
            live
        };
        let (mut track_ms, mut push_ms, mut due_ms) = (vec![], vec![], vec![]);
        for k in 1..=2000 {
            let t0 = std::time::Instant::now();
            tracker.track(&fr[idx(k)]).unwrap();
            track_ms.push(t0.elapsed().as_secs_f64() * 1e3);
            let t0 = std::time::Instant::now();
            live.push(tracker.positions(), tracker.ok());
            let ms = t0.elapsed().as_secs_f64() * 1e3;
            // Every EVERY-th frame once MIN_FRAMES are in the window is
            // handed over (worker) or assessed (sync).
            if k >= LiveReadout::MIN_FRAMES
                && (k - LiveReadout::MIN_FRAMES).is_multiple_of(LiveReadout::EVERY)
            {
                due_ms.push(ms);
            } else {
                push_ms.push(ms);
            }
        }
        assert!(live.wait_worker(std::time::Duration::from_secs(30)));
        assert!(live.readout().is_some());
        for (name, mut v) in [
            ("anchored track", track_ms),
            ("suitability push", push_ms),
            ("suitability push+assess (or hand-over)", due_ms),
        ] {
            v.sort_by(f64::total_cmp);
            let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
            println!(
                "[{mode}] {name} {}pts: median {:.4} ms, p95 {:.4} ms, p99 {:.4} ms, max {:.4} ms ({} frames)",
                sel.points.len(),
                q(0.5),
                q(0.95),
                q(0.99),
                q(1.0),
                v.len()
            );
        }
        let positions = tracker.positions().to_vec();
        let ok = tracker.ok().to_vec();
        c.bench_function(
            &format!("live_suitability_frame_{}pts_{mode}", positions.len()),
            |b| b.iter(|| live.push(&positions, &ok)),
        );
        last = Some(live);
    }
    drop(last);
}

/// Issue #22's trackers' live per-frame cost beside the default's: every
/// calibration pose a reference (two further references, the frames the
/// points are furthest up and down, with 0.05 px/px), and that with the
/// online keyframes (`RobustParams::keyframes`, a keyframe made, its
/// pyramid and derivatives computed whole, on the frames that qualify).
/// Each of 2000 frames timed on its own: median, p95, p99.
fn bench_multi_reference(c: &mut Criterion) {
    use smg::tracking::robust::KeyframeParams;
    let fr = frames(64);
    let sel = select_points(&fr[0], 512, 512, &SelectParams::default()).unwrap();
    let idx = |k: usize| {
        let i = k % 126;
        (if i < 64 { i } else { 126 - i }).min(63)
    };
    let mut multi = TrackingParams::default();
    multi.robust.multi_reference = true;
    multi.robust.fb_per_px = 0.05;
    let mut keys = multi.clone();
    keys.robust.keyframes = Some(KeyframeParams::default());
    // A first pass: where the points are furthest up and down.
    let mut pass = PointTracker::new(&fr[0], &sel.points, &multi).unwrap();
    let mut seen = vec![];
    for (k, f) in fr.iter().enumerate().skip(1) {
        pass.track(f).unwrap();
        let dy = pass
            .positions()
            .iter()
            .zip(&sel.points)
            .map(|(p, q)| p.y - q.y)
            .sum::<f64>();
        seen.push((dy, k, pass.positions().to_vec(), pass.ok().to_vec()));
    }
    seen.sort_by(|a, b| a.0.total_cmp(&b.0));
    let ends = [seen[0].clone(), seen[seen.len() - 1].clone()];
    let make = |p: &TrackingParams| {
        let mut t = PointTracker::new(&fr[0], &sel.points, p).unwrap();
        for (_, k, pos, ok) in &ends {
            t.add_reference(&fr[*k], pos, ok).unwrap();
        }
        t
    };
    let mut trackers = [
        (
            "anchored",
            PointTracker::new(&fr[0], &sel.points, &TrackingParams::default()).unwrap(),
        ),
        ("anchored-multi-ref", make(&multi)),
        ("anchored-multi-ref-keyframes", make(&keys)),
    ];
    let mut per: [Vec<f64>; 3] = Default::default();
    for k in 1..=2000 {
        for (j, (_, t)) in trackers.iter_mut().enumerate() {
            let t0 = std::time::Instant::now();
            t.track(&fr[idx(k)]).unwrap();
            per[j].push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    for ((name, _), v) in trackers.iter().zip(per) {
        print_per_frame(name, sel.points.len(), v);
    }
    let mut k = 0usize;
    let t = &mut trackers[2].1;
    c.bench_function(
        &format!(
            "anchored_multi_ref_keyframes_track_frame_512_{}pts",
            sel.points.len()
        ),
        |b| {
            b.iter(|| {
                k += 1;
                t.track(&fr[idx(k)]).unwrap().len()
            })
        },
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(4));
    targets = bench_suitability, bench, bench_multi_reference
}
criterion_main!(benches);
