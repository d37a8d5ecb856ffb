//! Trial metrics: tracking error between target and cursor (overall and per
//! trajectory segment), the mean distance the tracked points travel between
//! the up and down poses, and 2-DOF workspace coverage.
//!
//! The paper (§V-A-1) calls its error "RMSE" but defines it as the mean
//! absolute (Euclidean) distance between target and cursor; here that number
//! is [`ErrorStats::mae`], and the true root mean square error is
//! [`ErrorStats::rmse`]. Both are unitless fractions of the screen (the
//! screen height is 1), as the cursor coordinates are (docs/architecture.md, Conventions). On 2-D the
//! error of a frame is the Euclidean distance between target and cursor.
//!
//! Pure functions over slices: no IO, no clock, and no knowledge of the
//! protocol (segments come in as named time ranges) or of the data store.

use nalgebra::Vector2;

/// Cells per side of the workspace coverage grid, unless a study says
/// otherwise.
pub const DEFAULT_COVERAGE_GRID_N: usize = 10;

/// Inputs that cannot give a metric.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    /// Two slices that must pair up element by element have different lengths.
    #[error(
        "{what}: {left} values on one side but {right} on the other; they must pair up one to one"
    )]
    LengthMismatch {
        what: &'static str,
        left: usize,
        right: usize,
    },
    /// A coverage grid of zero cells per side.
    #[error("workspace coverage grid must have at least 1 cell per side, got 0")]
    EmptyGrid,
}

/// A named time range of a trial, `[start_s, end_s)` in seconds since the
/// trial started; a sample at exactly `end_s` belongs to the next segment.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    pub name: String,
    pub start_s: f64,
    pub end_s: f64,
}

impl Segment {
    pub fn new(name: impl Into<String>, start_s: f64, end_s: f64) -> Segment {
        Segment {
            name: name.into(),
            start_s,
            end_s,
        }
    }

    /// Whether a sample at `t_s` falls in this segment.
    pub fn contains(&self, t_s: f64) -> bool {
        self.start_s <= t_s && t_s < self.end_s
    }
}

/// Error statistics over a set of frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorStats {
    /// Frames the statistics are computed over.
    pub samples: usize,
    /// Mean absolute error: mean of |target − cursor| (Euclidean on 2-D).
    /// The paper's "RMSE".
    pub mae: f64,
    /// Root mean square error: sqrt(mean of |target − cursor|²).
    pub rmse: f64,
}

impl ErrorStats {
    /// Statistics of absolute per-frame errors (distances, ≥ 0). `None` when
    /// there are no errors: a mean over nothing is not 0.
    pub fn from_errors(errors: impl IntoIterator<Item = f64>) -> Option<ErrorStats> {
        let (mut n, mut sum, mut sum_sq) = (0usize, 0.0f64, 0.0f64);
        for e in errors {
            n += 1;
            sum += e;
            sum_sq += e * e;
        }
        (n > 0).then(|| ErrorStats {
            samples: n,
            mae: sum / n as f64,
            rmse: (sum_sq / n as f64).sqrt(),
        })
    }
}

/// Error of one 1-D frame: |target − cursor|.
pub fn error_1d(target_y: f64, cursor_y: f64) -> f64 {
    (target_y - cursor_y).abs()
}

/// Error of one 2-D frame: Euclidean distance between target and cursor,
/// both `(x, y)` in screen fractions.
pub fn error_2d(target: Vector2<f64>, cursor: Vector2<f64>) -> f64 {
    (target - cursor).norm()
}

/// Error statistics of a 1-D trace, `target[i]` paired with `cursor[i]`.
pub fn error_stats_1d(target: &[f64], cursor: &[f64]) -> Result<Option<ErrorStats>, MetricsError> {
    same_len("target and cursor positions", target.len(), cursor.len())?;
    Ok(ErrorStats::from_errors(
        target.iter().zip(cursor).map(|(&t, &c)| error_1d(t, c)),
    ))
}

/// Error statistics of a 2-D trace, `target[i]` paired with `cursor[i]`.
pub fn error_stats_2d(
    target: &[Vector2<f64>],
    cursor: &[Vector2<f64>],
) -> Result<Option<ErrorStats>, MetricsError> {
    same_len("target and cursor positions", target.len(), cursor.len())?;
    Ok(ErrorStats::from_errors(
        target.iter().zip(cursor).map(|(&t, &c)| error_2d(t, c)),
    ))
}

/// One frame of a trial as the metrics see it.
pub trait TrackingSample {
    /// Seconds since the trial started.
    fn t_s(&self) -> f64;
    /// Absolute error of this frame, or `None` when the frame has no cursor
    /// or no target (it then counts in no statistic).
    fn error(&self) -> Option<f64>;
}

/// A 1-D frame: target and cursor `y`, screen fractions from the top.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample1d {
    pub t_s: f64,
    pub target_y: f64,
    pub cursor_y: f64,
}

impl TrackingSample for Sample1d {
    fn t_s(&self) -> f64 {
        self.t_s
    }
    fn error(&self) -> Option<f64> {
        Some(error_1d(self.target_y, self.cursor_y))
    }
}

/// A 2-D frame: target and cursor `(x, y)`, screen fractions from the top
/// left.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample2d {
    pub t_s: f64,
    pub target: Vector2<f64>,
    pub cursor: Vector2<f64>,
}

impl TrackingSample for Sample2d {
    fn t_s(&self) -> f64 {
        self.t_s
    }
    fn error(&self) -> Option<f64> {
        Some(error_2d(self.target, self.cursor))
    }
}

/// Error statistics of one segment; `stats` is `None` when no frame with an
/// error fell in it.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentErrors {
    pub name: String,
    pub stats: Option<ErrorStats>,
}

/// Error statistics of a whole trial and of each of its segments, in the
/// order the segments were given.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialErrors {
    pub overall: Option<ErrorStats>,
    pub segments: Vec<SegmentErrors>,
}

/// Errors of a trial, overall (every frame with an error, whatever its
/// segment) and per segment (frames whose time falls in the segment's range).
pub fn trial_errors<S: TrackingSample>(samples: &[S], segments: &[Segment]) -> TrialErrors {
    TrialErrors {
        overall: ErrorStats::from_errors(samples.iter().filter_map(S::error)),
        segments: segments
            .iter()
            .map(|seg| SegmentErrors {
                name: seg.name.clone(),
                stats: ErrorStats::from_errors(
                    samples
                        .iter()
                        .filter(|s| seg.contains(s.t_s()))
                        .filter_map(S::error),
                ),
            })
            .collect(),
    }
}

/// Mean Euclidean distance in px between each tracked point at the up pose
/// (`up[i]`) and the same point at the down pose (`down[i]`) — the "mean
/// distance between tracked points in their up and down positions" of the
/// paper's fig. 5. The caller leaves out points lost at either pose. `None`
/// when there are no points.
pub fn mean_point_distance_px(
    up: &[Vector2<f64>],
    down: &[Vector2<f64>],
) -> Result<Option<f64>, MetricsError> {
    same_len("points at the up and down poses", up.len(), down.len())?;
    if up.is_empty() {
        return Ok(None);
    }
    let sum: f64 = up.iter().zip(down).map(|(u, d)| (u - d).norm()).sum();
    Ok(Some(sum / up.len() as f64))
}

/// Which cells of an `n`×`n` grid over the unit square a 2-DOF cursor has
/// visited. Cell `(i, j)` covers `x ∈ [i/n, (i+1)/n)`, `y ∈ [j/n, (j+1)/n)`,
/// the last row and column also taking `x = 1` / `y = 1`. Positions outside
/// the unit square (or not finite) visit nothing.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CoverageGrid {
    n: usize,
    visited: Vec<bool>,
    cells_visited: usize,
}

impl CoverageGrid {
    pub fn new(n: usize) -> Result<CoverageGrid, MetricsError> {
        if n == 0 {
            return Err(MetricsError::EmptyGrid);
        }
        Ok(CoverageGrid {
            n,
            visited: vec![false; n * n],
            cells_visited: 0,
        })
    }

    /// Cells per side.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Mark the cell under the cursor at `(x, y)` (screen fractions).
    pub fn visit(&mut self, x: f64, y: f64) {
        let (Some(i), Some(j)) = (self.cell(x), self.cell(y)) else {
            return;
        };
        let cell = &mut self.visited[j * self.n + i];
        if !*cell {
            *cell = true;
            self.cells_visited += 1;
        }
    }

    fn cell(&self, v: f64) -> Option<usize> {
        // `contains` is false for NaN.
        (0.0..=1.0)
            .contains(&v)
            .then(|| ((v * self.n as f64) as usize).min(self.n - 1))
    }

    /// Number of cells visited.
    pub fn cells_visited(&self) -> usize {
        self.cells_visited
    }

    /// Fraction of the `n`×`n` cells visited, in `[0, 1]`.
    pub fn fraction(&self) -> f64 {
        self.cells_visited as f64 / (self.n * self.n) as f64
    }
}

/// Fraction of the cells of an `n`×`n` grid over the unit square visited by
/// the cursor positions `(x, y)`. See [`CoverageGrid`].
pub fn workspace_coverage(cursor: &[Vector2<f64>], n: usize) -> Result<f64, MetricsError> {
    let mut grid = CoverageGrid::new(n)?;
    for c in cursor {
        grid.visit(c.x, c.y);
    }
    Ok(grid.fraction())
}

fn same_len(what: &'static str, left: usize, right: usize) -> Result<(), MetricsError> {
    if left == right {
        Ok(())
    } else {
        Err(MetricsError::LengthMismatch { what, left, right })
    }
}
