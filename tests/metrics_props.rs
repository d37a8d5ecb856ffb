//! Properties of the trial metrics over random traces.

use nalgebra::Vector2;
use proptest::prelude::*;
use smg::session::metrics::{
    error_stats_1d, error_stats_2d, trial_errors, workspace_coverage, CoverageGrid, Sample1d,
    Segment,
};

fn unit() -> impl Strategy<Value = f64> {
    0.0f64..=1.0
}

fn trace_1d() -> impl Strategy<Value = Vec<(f64, f64)>> {
    prop::collection::vec((unit(), unit()), 1..200)
}

proptest! {
    #[test]
    fn mae_never_exceeds_rmse(trace in trace_1d()) {
        let (t, c): (Vec<f64>, Vec<f64>) = trace.into_iter().unzip();
        let s = error_stats_1d(&t, &c).unwrap().unwrap();
        // Cauchy-Schwarz, up to rounding
        prop_assert!(s.mae <= s.rmse * (1.0 + 1e-12) + 1e-15, "mae {} rmse {}", s.mae, s.rmse);
        let max = t.iter().zip(&c).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        prop_assert!(s.rmse <= max * (1.0 + 1e-12) + 1e-15);
    }

    #[test]
    fn mae_never_exceeds_rmse_2d(trace in prop::collection::vec((unit(), unit(), unit(), unit()), 1..100)) {
        let t: Vec<_> = trace.iter().map(|p| Vector2::new(p.0, p.1)).collect();
        let c: Vec<_> = trace.iter().map(|p| Vector2::new(p.2, p.3)).collect();
        let s = error_stats_2d(&t, &c).unwrap().unwrap();
        prop_assert!(s.mae <= s.rmse * (1.0 + 1e-12) + 1e-15);
        prop_assert!(s.rmse <= 2f64.sqrt() + 1e-12);
    }

    #[test]
    fn zero_error_gives_zero(t in prop::collection::vec(unit(), 1..100)) {
        let s = error_stats_1d(&t, &t).unwrap().unwrap();
        prop_assert_eq!((s.mae, s.rmse), (0.0, 0.0));
        let p: Vec<_> = t.iter().map(|&y| Vector2::new(1.0 - y, y)).collect();
        let s = error_stats_2d(&p, &p).unwrap().unwrap();
        prop_assert_eq!((s.mae, s.rmse), (0.0, 0.0));
    }

    #[test]
    fn two_d_with_equal_x_is_one_d(trace in trace_1d(), x in unit()) {
        let (t, c): (Vec<f64>, Vec<f64>) = trace.into_iter().unzip();
        let one = error_stats_1d(&t, &c).unwrap().unwrap();
        let t2: Vec<_> = t.iter().map(|&y| Vector2::new(x, y)).collect();
        let c2: Vec<_> = c.iter().map(|&y| Vector2::new(x, y)).collect();
        let two = error_stats_2d(&t2, &c2).unwrap().unwrap();
        prop_assert!((one.mae - two.mae).abs() < 1e-12);
        prop_assert!((one.rmse - two.rmse).abs() < 1e-12);
    }

    #[test]
    fn one_segment_over_the_whole_trial_is_the_overall(trace in trace_1d()) {
        let frames: Vec<Sample1d> = trace
            .iter()
            .enumerate()
            .map(|(i, &(t, c))| Sample1d { t_s: i as f64 / 30.0, target_y: t, cursor_y: c })
            .collect();
        let e = trial_errors(&frames, &[Segment::new("all", 0.0, f64::INFINITY)]);
        prop_assert_eq!(e.overall, e.segments[0].stats);
        prop_assert_eq!(e.overall.unwrap().samples, frames.len());
    }

    #[test]
    fn coverage_is_a_fraction_and_grows_with_samples(
        first in prop::collection::vec((-0.2f64..1.2, -0.2f64..1.2), 0..100),
        more in prop::collection::vec((-0.2f64..1.2, -0.2f64..1.2), 0..100),
        n in 1usize..20,
    ) {
        let a: Vec<_> = first.iter().map(|p| Vector2::new(p.0, p.1)).collect();
        let mut b = a.clone();
        b.extend(more.iter().map(|p| Vector2::new(p.0, p.1)));
        let ca = workspace_coverage(&a, n).unwrap();
        let cb = workspace_coverage(&b, n).unwrap();
        prop_assert!((0.0..=1.0).contains(&ca));
        prop_assert!((0.0..=1.0).contains(&cb));
        prop_assert!(cb >= ca);
        // never more cells than samples
        let mut g = CoverageGrid::new(n).unwrap();
        for p in &b { g.visit(p.x, p.y); }
        prop_assert!(g.cells_visited() <= b.len());
        prop_assert_eq!(g.fraction(), cb);
    }
}
