//! Point selection as the seed paper's §III-B describes it: 60 Shi–Tomasi
//! corners, those within 20 % of the image border removed, PCA of the rest,
//! and up to 30 points sampled from bounded regions around the principal
//! component vectors, so that the points spread through the tissue and are
//! unlikely to leave the image when it moves.
//!
//! `detect_corners` is the one OpenCV call; `sample_points` is pure geometry
//! with its own tests. Tracking the points is `lk`'s job, not this module's.

use nalgebra::{Matrix2, SymmetricEigen, Vector2};
use opencv::core::{no_array, Mat, Point2f, Vector};

use super::mapping::Point;
use super::params::SelectParams;

/// Why no usable point set could be chosen.
#[derive(Debug, thiserror::Error)]
pub enum SelectError {
    #[error(
        "too few trackable points: {found} corners, {inside} away from the border, {kept} \
         kept after PCA sampling (at least {needed} needed); is the probe on tissue, and the \
         ROI on the B-mode image?"
    )]
    TooFew {
        found: usize,
        inside: usize,
        kept: usize,
        needed: usize,
    },
    #[error("corner detection failed: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// What selection did, for the session log and the investigator.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// The chosen points, px.
    pub points: Vec<Point>,
    /// Corners found by Shi–Tomasi.
    pub corners_found: usize,
    /// Corners left after border removal.
    pub corners_inside: usize,
    /// Mean and principal directions (major first) with their standard
    /// deviations, px.
    pub pca: Option<Pca>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pca {
    pub mean: Point,
    pub axes: [Vector2<f64>; 2],
    pub sd: [f64; 2],
}

/// Shi–Tomasi corners of an 8-bit grayscale image, strongest first.
pub fn detect_corners(image: &Mat, p: &SelectParams) -> Result<Vec<Point>, opencv::Error> {
    let mut corners: Vector<Point2f> = Vector::new();
    opencv::imgproc::good_features_to_track(
        image,
        &mut corners,
        p.max_corners,
        p.quality_level,
        p.min_distance_px,
        &no_array(),
        p.block_size,
        false,
        0.04,
    )?;
    Ok(corners
        .iter()
        .map(|c| Point::new(c.x as f64, c.y as f64))
        .collect())
}

/// The full §III-B pipeline on one frame.
pub fn select_points(
    image: &Mat,
    width: i32,
    height: i32,
    p: &SelectParams,
) -> Result<Selection, SelectError> {
    let corners = detect_corners(image, p)?;
    let sel = sample_points(&corners, width as f64, height as f64, p);
    if sel.points.len() < p.min_points {
        return Err(SelectError::TooFew {
            found: sel.corners_found,
            inside: sel.corners_inside,
            kept: sel.points.len(),
            needed: p.min_points,
        });
    }
    Ok(sel)
}

/// Removes points within `border_frac` of any edge.
pub fn remove_border(corners: &[Point], width: f64, height: f64, border_frac: f64) -> Vec<usize> {
    let (bx, by) = (width * border_frac, height * border_frac);
    (0..corners.len())
        .filter(|&i| {
            let c = corners[i];
            c.x >= bx && c.x <= width - bx && c.y >= by && c.y <= height - by
        })
        .collect()
}

/// PCA of a point cloud: mean, unit principal directions (major first) and
/// the standard deviation along each. `None` for fewer than two points.
pub fn pca(points: &[Point]) -> Option<Pca> {
    if points.len() < 2 {
        return None;
    }
    let n = points.len() as f64;
    let mean = points.iter().fold(Point::zeros(), |a, b| a + b) / n;
    let cov = points.iter().fold(Matrix2::zeros(), |acc, q| {
        let d = q - mean;
        acc + d * d.transpose()
    }) / n;
    let eig = SymmetricEigen::new(cov);
    let (major, minor) = if eig.eigenvalues[0] >= eig.eigenvalues[1] {
        (0, 1)
    } else {
        (1, 0)
    };
    let axis = |k: usize| {
        let v: Vector2<f64> = eig.eigenvectors.column(k).into();
        // A fixed sign, so the same cloud always gives the same vectors.
        if v.x < 0.0 || (v.x == 0.0 && v.y < 0.0) {
            -v
        } else {
            v
        }
    };
    Some(Pca {
        mean,
        axes: [axis(major), axis(minor)],
        sd: [
            eig.eigenvalues[major].max(0.0).sqrt(),
            eig.eigenvalues[minor].max(0.0).sqrt(),
        ],
    })
}

/// Border removal, PCA, and sampling from the two bands around the principal
/// component vectors. `corners` must be strongest first (as
/// `goodFeaturesToTrack` returns them); the sample alternates between the
/// bands, each time taking its strongest corner not yet taken, so both
/// directions of spread are represented and the result is deterministic.
pub fn sample_points(corners: &[Point], width: f64, height: f64, p: &SelectParams) -> Selection {
    let inside_idx = remove_border(corners, width, height, p.border_frac);
    let inside: Vec<Point> = inside_idx.iter().map(|&i| corners[i]).collect();
    let Some(pc) = pca(&inside) else {
        return Selection {
            points: inside.clone(),
            corners_found: corners.len(),
            corners_inside: inside.len(),
            pca: None,
        };
    };
    let in_band = |q: &Point, k: usize| {
        let d = q - pc.mean;
        let along = d.dot(&pc.axes[k]).abs();
        let across = d.dot(&pc.axes[1 - k]).abs();
        let half_width = (p.band_sd * pc.sd[1 - k]).max(p.band_min_px);
        along <= p.extent_sd * pc.sd[k].max(p.band_min_px) && across <= half_width
    };
    let bands: [Vec<usize>; 2] = [0, 1].map(|k| {
        (0..inside.len())
            .filter(|&i| in_band(&inside[i], k))
            .collect()
    });
    let mut taken = vec![false; inside.len()];
    let mut cursors = [0usize, 0usize];
    let mut points = Vec::new();
    'outer: while points.len() < p.max_points {
        let mut progressed = false;
        for k in 0..2 {
            while cursors[k] < bands[k].len() {
                let i = bands[k][cursors[k]];
                cursors[k] += 1;
                if !taken[i] {
                    taken[i] = true;
                    points.push(inside[i]);
                    progressed = true;
                    if points.len() == p.max_points {
                        break 'outer;
                    }
                    break;
                }
            }
        }
        if !progressed {
            break;
        }
    }
    Selection {
        points,
        corners_found: corners.len(),
        corners_inside: inside.len(),
        pca: Some(pc),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn p(x: f64, y: f64) -> Point {
        Point::new(x, y)
    }

    #[test]
    fn border_removal_keeps_the_central_sixty_percent() {
        let pts = [
            p(10., 250.),
            p(103., 250.),
            p(250., 250.),
            p(410., 250.),
            p(250., 500.),
        ];
        assert_eq!(remove_border(&pts, 512., 512., 0.2), vec![1, 2]);
    }

    #[test]
    fn pca_of_a_horizontal_line_points_along_x() {
        let pts: Vec<Point> = (0..10).map(|i| p(100. + 10. * i as f64, 200.)).collect();
        let pc = pca(&pts).unwrap();
        assert!((pc.mean - p(145., 200.)).norm() < 1e-9);
        assert!(
            (pc.axes[0] - Vector2::new(1., 0.)).norm() < 1e-9,
            "{:?}",
            pc.axes
        );
        assert!(pc.sd[1] < 1e-9);
        assert!((pc.sd[0] - (825.0f64).sqrt()).abs() < 1e-9);
    }

    #[test]
    fn sampling_keeps_the_bands_around_the_principal_axes() {
        // A cross of points along x and y through (256,256), and four corner
        // outliers off both bands, all strong: the outliers are not sampled.
        let mut pts = vec![p(160., 160.), p(350., 160.), p(160., 350.), p(350., 350.)];
        // The x arm is the longer, so the major axis is x.
        for i in (-8..=8).filter(|i| *i != 0) {
            pts.push(p(256. + 15. * i as f64, 256.));
        }
        for i in (-4..=4).filter(|i| *i != 0) {
            pts.push(p(256., 256. + 15. * i as f64));
        }
        let sel = sample_points(&pts, 512., 512., &SelectParams::default());
        assert_eq!(sel.corners_inside, pts.len());
        let pc = sel.pca.unwrap();
        assert!(pc.axes[0].x.abs() > 0.99, "{pc:?}");
        assert_eq!(sel.points.len(), 24);
        for q in &sel.points {
            assert!(
                (q.x - 256.).abs() < 1e-9 || (q.y - 256.).abs() < 1e-9,
                "{q:?}"
            );
        }
    }

    #[test]
    fn sampling_stops_at_max_points_and_alternates_bands() {
        let mut pts = vec![];
        for i in 0..40 {
            pts.push(p(110. + 7. * i as f64, 256.));
            pts.push(p(256., 110. + 7. * i as f64));
        }
        let params = SelectParams {
            max_points: 10,
            ..SelectParams::default()
        };
        let sel = sample_points(&pts, 512., 512., &params);
        assert_eq!(sel.points.len(), 10);
        let on_x = sel
            .points
            .iter()
            .filter(|q| (q.y - 256.).abs() < 1e-9)
            .count();
        assert!((4..=6).contains(&on_x), "{on_x} of 10 on the x band");
    }

    proptest! {
        #[test]
        fn sample_is_a_subset_inside_the_border(
            pts in proptest::collection::vec((0.0f64..512.0, 0.0f64..512.0), 0..80)
        ) {
            let pts: Vec<Point> = pts.into_iter().map(|(x, y)| p(x, y)).collect();
            let params = SelectParams::default();
            let sel = sample_points(&pts, 512., 512., &params);
            prop_assert!(sel.points.len() <= params.max_points);
            for q in &sel.points {
                prop_assert!(pts.contains(q));
                prop_assert!(q.x >= 102.4 && q.x <= 409.6 && q.y >= 102.4 && q.y <= 409.6);
            }
            // No point twice.
            for (i, a) in sel.points.iter().enumerate() {
                for b in &sel.points[i + 1..] {
                    prop_assert!(a != b);
                }
            }
        }
    }
}
