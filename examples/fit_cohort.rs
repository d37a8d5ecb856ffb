//! The model-only fit of the paper-like cohort (README, "Simulated
//! cohort"): every member alone against the paper protocol's 1-D
//! trajectory at every placement, both motions, two trials each, at the
//! session times the paper protocol reaches them; prints the per-segment
//! and per-placement mean absolute errors to set against the paper's
//! figures. `cargo run --release --example fit_cohort [-- SEED]`.

use smg::protocol::Protocol;
use smg::sim::cohort::{member, model_trial, PLACEMENTS};

fn main() {
    let seed: u64 = std::env::args()
        .nth(1)
        .map_or(1, |s| s.parse().expect("seed"));
    let protocol = Protocol::from_file("protocols/paper.toml").expect("paper.toml");
    let traj = protocol.trajectory_1d(protocol.seed());
    let ids: Vec<String> = traj.segments().iter().map(|s| s.id.clone()).collect();
    println!("seed {seed}; per participant: mean mae % per segment, then per placement");
    println!(
        "{:<4} {:>6} {:>6} {:>6} {:>6} | {}",
        "P",
        ids[0],
        ids[1],
        ids[2],
        ids[3],
        PLACEMENTS.join("   ")
    );
    let mut all = Vec::new();
    for n in 1..=9 {
        let m = member(n, seed);
        let mut seg = vec![0.0; ids.len()];
        let mut count = 0.0;
        let mut per_pl = Vec::new();
        // About 8 min of session per placement, as the paper protocol.
        for (i, pl) in PLACEMENTS.iter().enumerate() {
            let mut pl_sum = 0.0;
            for k in 0..4 {
                let t0 = 600.0 + 480.0 * i as f64 + 120.0 * k as f64;
                let mut p = m.profile.clone();
                p.seed = seed.wrapping_mul(1000) + (i * 4 + k) as u64;
                let r = model_trial(&p, pl, &traj, t0);
                for (j, (_, e)) in r.segments.iter().enumerate() {
                    seg[j] += e;
                }
                count += 1.0;
                pl_sum += r.mae;
            }
            per_pl.push(pl_sum / 4.0);
        }
        let segs: Vec<f64> = seg.iter().map(|s| 100.0 * s / count).collect();
        let mean = per_pl.iter().sum::<f64>() / 6.0;
        all.push((n, mean));
        println!(
            "P{n:<3} {:>6.2} {:>6.2} {:>6.2} {:>6.2} | {}  mean {:.2}",
            segs[0],
            segs[1],
            segs[2],
            segs[3],
            per_pl
                .iter()
                .map(|e| format!("{:>5.2}", 100.0 * e))
                .collect::<Vec<_>>()
                .join(" "),
            100.0 * mean
        );
    }
    all.sort_by(|a, b| a.1.total_cmp(&b.1));
    println!("median participant: P{}", all[4].0);
}
