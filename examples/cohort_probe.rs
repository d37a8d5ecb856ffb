//! Runs chosen members of the paper-like cohort on the real pipeline
//! (phantom, `anchored` tracker, runner, store) at the demo's 512x512 (or `COHORT_PROBE_SIZE`) and
//! prints each 1-D trial's error, its segments and its up–down distance:
//! how the README's "Simulated cohort" real-pipeline figures were looked
//! into member by member. With `--ideal` each member's motor behaviour is
//! replaced by an instant, noise-free one (its motion ranges and weak
//! placements kept), so what is left is the tracker's and the mapping's
//! share of the error at that motion range.
//!
//! `cargo run --release --example cohort_probe -- PROTOCOL SESSIONS SEED
//! [--ideal] MEMBER...`

use std::path::PathBuf;

use smg::sim::cohort::{member, participant_seed};
use smg::sim::participant::Profile;
use smg::sim::run_demo;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: cohort_probe PROTOCOL SESSIONS SEED [--ideal] MEMBER...";
    let protocol = PathBuf::from(args.next().expect(usage));
    let sessions = PathBuf::from(args.next().expect(usage));
    let seed: u64 = args.next().expect(usage).parse()?;
    let rest: Vec<String> = args.collect();
    let ideal = rest.iter().any(|a| a == "--ideal");
    // The working size (square), px: the demo's 512 unless COHORT_PROBE_SIZE.
    let size: usize = std::env::var("COHORT_PROBE_SIZE").map_or(Ok(512), |s| s.parse())?;
    for n in rest.iter().filter(|a| *a != "--ideal") {
        let n: usize = n.parse()?;
        let m = member(n, participant_seed(seed, n - 1));
        let label = format!("P{n:02}{}", if ideal { "i" } else { "" });
        let mut cfg = m.config(&protocol, &sessions, &label);
        cfg.width = size;
        cfg.height = size;
        cfg.amp_px *= size as f64 / 256.0;
        if ideal {
            cfg.profile = Profile {
                name: format!("{}-ideal", m.profile.name),
                placement_range: m.profile.placement_range.clone(),
                weak: m.profile.weak.clone(),
                seed: m.profile.seed,
                ..Profile::still()
            };
        }
        let r = run_demo(&cfg)?;
        for t in &r.trials {
            let f = |k: &str| {
                t.get(k)
                    .and_then(|v| v.parse::<f64>().ok())
                    .map_or("    -".to_string(), |v| format!("{:>5.2}", 100.0 * v))
            };
            let px = t
                .get("updown_distance_px")
                .and_then(|v| v.parse::<f64>().ok())
                .map_or("-".to_string(), |v| format!("{v:.1}"));
            println!(
                "{label} {:<4} {:<12} {:<10} mae {} | {} {} {} {} | px {px}",
                t.get("placement").map_or("", |s| s.as_str()),
                t.get("motion").map_or("", |s| s.as_str()),
                t.get("status").map_or("", |s| s.as_str()),
                f("mae"),
                f("mae_stair"),
                f("mae_slow_sine"),
                f("mae_fast_sine"),
                f("mae_rapid"),
            );
        }
        eprintln!("{label}: {:.0} s", r.elapsed.as_secs_f64());
    }
    Ok(())
}
