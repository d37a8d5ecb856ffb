//! The model-only fit of the paper-like cohort (README, "Simulated
//! cohort"): every member alone against the paper protocol's 1-D
//! trajectory at every placement, four trials each, at the session times
//! the paper protocol reaches them ([`smg::sim::cohort::model_cohort`]);
//! prints the per-segment and per-placement mean absolute errors to set
//! against the paper's figures. `cargo run --release --example fit_cohort
//! [-- SEED]` (the README's table: seed 1).

use smg::protocol::Protocol;
use smg::sim::cohort::{linear_fit, model_cohort, PLACEMENTS};

fn main() {
    let seed: u64 = std::env::args()
        .nth(1)
        .map_or(1, |s| s.parse().expect("seed"));
    let protocol = Protocol::from_file("protocols/paper.toml").expect("paper.toml");
    let traj = protocol.trajectory_1d(protocol.seed());
    let cohort = model_cohort(&traj, seed);
    println!("seed {seed}; mean mae % per segment | per placement | mean");
    let ids: Vec<&str> = cohort[0].segments.iter().map(|(s, _)| s.as_str()).collect();
    println!(
        "{:<4} {:<9} {} | {}",
        "",
        "",
        ids.join(" "),
        PLACEMENTS.join("   ")
    );
    let mut means = Vec::new();
    for m in &cohort {
        let mean = m.placements.iter().sum::<f64>() / m.placements.len() as f64;
        means.push((m.number, mean));
        println!(
            "P{:<3} {:<9} {} | {} | {:.2}",
            m.number,
            m.cohort,
            m.segments
                .iter()
                .map(|(_, e)| format!("{:>5.2}", 100.0 * e))
                .collect::<Vec<_>>()
                .join(" "),
            m.placements
                .iter()
                .map(|e| format!("{:>5.2}", 100.0 * e))
                .collect::<Vec<_>>()
                .join(" "),
            100.0 * mean
        );
    }
    let (x, y): (Vec<f64>, Vec<f64>) = cohort.iter().flat_map(|m| m.trials.clone()).unzip();
    let (slope, _, r2, p) = linear_fit(&x, &y);
    let mut sorted = y.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let small: Vec<f64> = x
        .iter()
        .zip(&y)
        .filter(|(px, _)| **px <= 5.0)
        .map(|(_, e)| *e)
        .collect();
    println!(
        "error vs up-down distance (px at 512): n {}, slope {:+.4} %/px, R2 {:.4}, p {:.3}; \
         {} trials at <= 5 px, {} of them below the median error",
        x.len(),
        100.0 * slope,
        r2,
        p,
        small.len(),
        small.iter().filter(|e| **e < median).count()
    );
    means.sort_by(|a, b| a.1.total_cmp(&b.1));
    println!("median participant: P{}", means[4].0);
}
