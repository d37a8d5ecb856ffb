//! Trial metrics against values worked out by hand on small cases.

use nalgebra::Vector2;
use smg::session::metrics::{
    error_stats_1d, error_stats_2d, mean_point_distance_px, trial_errors, workspace_coverage,
    CoverageGrid, MetricsError, Sample1d, Sample2d, Segment, DEFAULT_COVERAGE_GRID_N,
};

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-12
}

fn v(x: f64, y: f64) -> Vector2<f64> {
    Vector2::new(x, y)
}

#[test]
fn mae_and_rmse_1d_by_hand() {
    // errors 0.1, 0, 0.3, 0.4: mean 0.8 / 4 = 0.2; squares 0.01 + 0.09 + 0.16 = 0.26
    let s = error_stats_1d(&[0.0, 0.5, 1.0, 0.25], &[0.1, 0.5, 0.7, 0.65])
        .unwrap()
        .unwrap();
    assert_eq!(s.samples, 4);
    assert!(close(s.mae, 0.2), "{}", s.mae);
    assert!(close(s.rmse, (0.26f64 / 4.0).sqrt()), "{}", s.rmse);
    assert!(close(s.rmse, 0.254_950_975_679_639_2));
}

#[test]
fn the_papers_rmse_is_the_mae_not_the_rmse() {
    // One large error among small ones: the two differ clearly.
    let s = error_stats_1d(&[0.0; 4], &[0.0, 0.0, 0.0, 0.8])
        .unwrap()
        .unwrap();
    assert!(close(s.mae, 0.2));
    assert!(close(s.rmse, 0.4));
}

#[test]
fn error_2d_is_euclidean() {
    // (0,0)-(0.3,0.4) is 0.5 away; the second frame is on target.
    let s = error_stats_2d(&[v(0.0, 0.0), v(1.0, 1.0)], &[v(0.3, 0.4), v(1.0, 1.0)])
        .unwrap()
        .unwrap();
    assert!(close(s.mae, 0.25));
    assert!(close(s.rmse, (0.25f64 / 2.0).sqrt()));
}

#[test]
fn empty_trace_has_no_stats_and_mismatched_lengths_are_errors() {
    assert_eq!(error_stats_1d(&[], &[]).unwrap(), None);
    assert_eq!(
        error_stats_1d(&[0.0, 1.0], &[0.0]).unwrap_err(),
        MetricsError::LengthMismatch {
            what: "target and cursor positions",
            left: 2,
            right: 1
        }
    );
    assert_eq!(
        error_stats_2d(&[v(0.0, 0.0)], &[]).unwrap_err(),
        MetricsError::LengthMismatch {
            what: "target and cursor positions",
            left: 1,
            right: 0
        }
    );
}

#[test]
fn per_segment_errors_use_half_open_time_ranges() {
    let frames: Vec<Sample1d> = [(0.0, 0.1), (0.5, 0.3), (1.0, 0.2), (1.5, 0.0), (2.0, 0.9)]
        .iter()
        .map(|&(t_s, e)| Sample1d {
            t_s,
            target_y: 0.5,
            cursor_y: 0.5 + e,
        })
        .collect();
    let segs = [
        Segment::new("stair", 0.0, 1.0),
        Segment::new("slowsine", 1.0, 2.0),
        Segment::new("fastsine", 3.0, 4.0),
    ];
    let e = trial_errors(&frames, &segs);
    // overall: all five frames, errors 0.1 0.3 0.2 0 0.9
    let all = e.overall.unwrap();
    assert_eq!(all.samples, 5);
    assert!(close(all.mae, 1.5 / 5.0));
    assert!(close(all.rmse, (0.95f64 / 5.0).sqrt()));
    // stair: t 0 and 0.5
    let stair = e.segments[0].stats.unwrap();
    assert_eq!((e.segments[0].name.as_str(), stair.samples), ("stair", 2));
    assert!(close(stair.mae, 0.2));
    assert!(close(stair.rmse, (0.1f64 / 2.0).sqrt()));
    // slowsine: t 1.0 and 1.5 (t 2.0 is past its end)
    let slow = e.segments[1].stats.unwrap();
    assert_eq!(slow.samples, 2);
    assert!(close(slow.mae, 0.1));
    // nothing in fastsine
    assert_eq!(e.segments[2].name, "fastsine");
    assert_eq!(e.segments[2].stats, None);
}

#[test]
fn per_segment_errors_2d() {
    let frames = [
        Sample2d {
            t_s: 0.0,
            target: v(0.0, 0.0),
            cursor: v(0.6, 0.8),
        },
        Sample2d {
            t_s: 5.0,
            target: v(0.5, 0.5),
            cursor: v(0.5, 0.5),
        },
    ];
    let e = trial_errors(
        &frames,
        &[
            Segment::new("out", 0.0, 5.0),
            Segment::new("back", 5.0, 10.0),
        ],
    );
    assert!(close(e.overall.unwrap().mae, 0.5));
    assert!(close(e.segments[0].stats.unwrap().mae, 1.0));
    assert!(close(e.segments[1].stats.unwrap().rmse, 0.0));
}

#[test]
fn mean_up_down_distance_by_hand() {
    let up = [v(0.0, 0.0), v(10.0, 10.0)];
    let down = [v(3.0, 4.0), v(10.0, 20.0)];
    assert_eq!(mean_point_distance_px(&up, &down).unwrap(), Some(7.5));
    assert_eq!(mean_point_distance_px(&[], &[]).unwrap(), None);
    assert!(matches!(
        mean_point_distance_px(&up, &down[..1]),
        Err(MetricsError::LengthMismatch {
            left: 2,
            right: 1,
            ..
        })
    ));
}

#[test]
fn coverage_counts_cells_once_and_edges_belong_to_the_last_cell() {
    let pts = [
        v(0.1, 0.1),
        v(0.2, 0.2), // same cell as the first on a 2x2 grid
        v(0.9, 0.1),
        v(1.0, 1.0), // the far corner is in the last cell
        v(0.5, 0.5), // also the last cell: cells are [0.5, 1]
    ];
    assert_eq!(workspace_coverage(&pts, 2).unwrap(), 0.75);
    // outside the unit square, or not a number: no cell
    let outside = [
        v(-0.1, 0.5),
        v(0.5, 1.1),
        v(f64::NAN, 0.5),
        v(0.5, f64::INFINITY),
    ];
    assert_eq!(workspace_coverage(&outside, 2).unwrap(), 0.0);
}

#[test]
fn coverage_on_the_default_grid() {
    assert_eq!(DEFAULT_COVERAGE_GRID_N, 10);
    // the diagonal visits 10 of 100 cells
    let diag: Vec<_> = (0..10)
        .map(|i| v(i as f64 / 10.0 + 0.05, i as f64 / 10.0 + 0.05))
        .collect();
    assert!(close(
        workspace_coverage(&diag, DEFAULT_COVERAGE_GRID_N).unwrap(),
        0.1
    ));
    let mut g = CoverageGrid::new(DEFAULT_COVERAGE_GRID_N).unwrap();
    for i in 0..10 {
        for j in 0..10 {
            g.visit(i as f64 / 10.0, j as f64 / 10.0);
        }
    }
    assert_eq!(g.cells_visited(), 100);
    assert_eq!(g.fraction(), 1.0);
}

#[test]
fn zero_cell_grid_is_an_error() {
    assert_eq!(CoverageGrid::new(0).unwrap_err(), MetricsError::EmptyGrid);
    assert_eq!(
        workspace_coverage(&[v(0.5, 0.5)], 0).unwrap_err(),
        MetricsError::EmptyGrid
    );
}
