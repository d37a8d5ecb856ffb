//! Per-frame costs at the paper's working size (512x512, 30 Hz): the
//! tracker's frame-to-frame step with up to 30 points (what must stay far
//! below the 33 ms frame interval), point selection, and the phantom's
//! rendering (what synthetic sessions and tests pay per frame).

use criterion::{criterion_group, criterion_main, Criterion};
use smg::frames::mat_from_gray;
use smg::frames::phantom::{Phantom, Pose};
use smg::frames::synthetic::SyntheticParams;
use smg::tracking::lk::LkTracker;
use smg::tracking::params::{LkParams, SelectParams};
use smg::tracking::select::select_points;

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

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(4));
    targets = bench
}
criterion_main!(benches);
