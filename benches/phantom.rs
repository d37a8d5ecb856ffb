//! What the built-in phantom costs per frame (the `synthetic:` source that
//! `smg demo`, the tests and `smg bench accuracy` track): rendering one
//! frame at 512x512 (the paper's working size and the demo's default) and
//! at 256x256, the plain phantom and the scanner-like one of
//! `smg bench accuracy`, each with the AVX2 loops and with the scalar ones
//! (`_scalar`: what CPUs without AVX2 run, the same pixels). Not the
//! tracker's costs (`benches/tracking.rs`).

use criterion::{criterion_group, criterion_main, Criterion};
use smg::frames::phantom::{Phantom, Pose};
use smg::frames::synthetic::SyntheticParams;

fn bench(c: &mut Criterion) {
    for (name, query) in [
        ("phantom_render_512", "size=512x512"),
        ("phantom_render_256", "size=256x256"),
        (
            "phantom_render_512_scanner_like",
            "size=512x512,noise=18,decorr=0.3,oop=0.3,gain=0.15,clutter=6,motion=0.5",
        ),
    ] {
        let p = SyntheticParams::parse(query).unwrap();
        let ph = Phantom::new(p.phantom_params());
        let mut buf = vec![];
        let mut i = 0u64;
        // The vector loops (AVX2, where the CPU has it: what `render_at`
        // runs) and the scalar ones, one after the other on the same machine.
        for (suffix, scalar) in [("", false), ("_scalar", true)] {
            c.bench_function(&format!("{name}{suffix}"), |b| {
                b.iter(|| {
                    i += 1;
                    let t = i as f64 / 30.0;
                    let pose = Pose {
                        p: (t * 2.0).sin(),
                        q: 0.1,
                    };
                    if scalar {
                        ph.render_at_scalar(pose, i, t, 1.0, &mut buf);
                    } else {
                        ph.render_at(pose, i, t, 1.0, &mut buf);
                    }
                    buf[1000]
                })
            });
        }
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(4));
    targets = bench
}
criterion_main!(benches);
