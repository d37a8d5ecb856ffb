//! The paper-like cohort's figures from its session folders (README,
//! "Simulated cohort", the real-pipeline column): per participant the mean
//! error per segment (the paper's figure 4) and per placement (figure 3),
//! the best workspace coverage (figure 6) and letter U (figure 7), and the
//! error against up–down motion over every complete 1-D trial (figure 5).
//! `cargo run --release --example cohort_figures -- SESSIONS_DIR...`, e.g.
//! after `smg demo --cohort paper --seed 1 --sessions DIR`.

use std::path::PathBuf;

use smg::sim::cohort::{cohort_figures, read_sessions, PLACEMENTS};

fn pct(x: f64) -> String {
    format!("{:>5.2}", 100.0 * x)
}

fn main() -> anyhow::Result<()> {
    let paths: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    anyhow::ensure!(
        !paths.is_empty(),
        "usage: cohort_figures SESSIONS_DIR... (a sessions root, sub-* or ses-* folders)"
    );
    let f = cohort_figures(&read_sessions(&paths)?);
    let ids: Vec<&str> = f
        .participants
        .iter()
        .find(|p| !p.segments.is_empty())
        .map(|p| p.segments.iter().map(|(s, _)| s.as_str()).collect())
        .unwrap_or_default();
    println!("mae % per segment | per placement | overall | workspace coverage, letter U mae %");
    println!(
        "{:<5} {:<9} {:>3} {} | {} | mean  | cov   U",
        "",
        "",
        "n",
        ids.join(" "),
        PLACEMENTS.join("   ")
    );
    for p in &f.participants {
        println!(
            "{:<5} {:<9} {:>3} {} | {} | {} | {} {}",
            p.participant,
            p.cohort,
            p.trials_1d,
            p.segments
                .iter()
                .map(|(_, e)| pct(*e))
                .collect::<Vec<_>>()
                .join(" "),
            p.placements
                .iter()
                .map(|e| e.map_or("    -".into(), pct))
                .collect::<Vec<_>>()
                .join(" "),
            pct(p.overall),
            p.workspace_coverage
                .map_or("    -".into(), |c| format!("{c:>5.2}")),
            p.letter_u_mae.map_or("    -".into(), pct),
        );
    }
    let m = &f.motion;
    println!(
        "error vs up-down distance (px at 512): n {}, slope {:+.4} %/px, R2 {:.4}, p {:.3}; \
         range {:.1}-{:.1} px; {} trials at <= 5 px, {} of them below the median error",
        m.n,
        100.0 * m.slope_per_px,
        m.r2,
        m.p,
        m.px_min,
        m.px_max,
        m.small_n,
        m.small_below_median
    );
    Ok(())
}
