//! The model-only fit of the paper-like cohort (README, "Simulated
//! cohort"): every member alone against the paper protocol's 1-D
//! trajectory at every placement, four trials each, at the session times
//! the paper protocol reaches them ([`smg::sim::cohort::model_cohort`]);
//! prints the per-segment and per-placement mean absolute errors to set
//! against the paper's figures. `cargo run --release --example fit_cohort
//! [-- SEED] [--protocol PATH] [NAME=VALUE...]` (the README's table: seed
//! 1, `protocols/paper.toml`); `NAME=VALUE` tries another value of one of
//! the best participant's dynamics ([`smg::sim::cohort::Best`]'s fields,
//! e.g. `step_reaction_s=0.4`), `PN.amp=X` member N's motion at a full
//! pose and `PN.BIC=X` its motion range at a placement, without a rebuild.

use smg::protocol::Protocol;
use smg::sim::cohort::{linear_fit, member_with, model_cohort_with, BEST, PLACEMENTS};

fn main() -> anyhow::Result<()> {
    let mut seed = 1u64;
    let mut path = "protocols/paper.toml".to_string();
    let mut best = BEST;
    // (member, "amp" or a placement, value)
    let mut rows: Vec<(usize, String, f64)> = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--protocol" {
            path = args.next().expect("--protocol PATH");
        } else if let Some((name, value)) = a.split_once('=') {
            let value: f64 = value.parse()?;
            match name.strip_prefix('P').and_then(|r| r.split_once('.')) {
                Some((n, what)) => rows.push((n.parse()?, what.to_string(), value)),
                None => best.set(name, value)?,
            }
        } else {
            seed = a.parse()?;
        }
    }
    let protocol = Protocol::from_file(&path)?;
    let traj = protocol.trajectory_1d(protocol.seed());
    let make = |n: usize, seed: u64| {
        let mut m = member_with(&best, n, seed);
        for (_, what, value) in rows.iter().filter(|(k, _, _)| *k == n) {
            if what == "amp" {
                m.amp_px = *value;
            } else {
                m.profile.placement_range.insert(what.clone(), *value);
            }
        }
        m
    };
    let cohort = model_cohort_with(&make, &traj, seed);
    println!("{path}; {best:?}; {rows:?}");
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
    Ok(())
}
