//! How well a set of fiducial pixels covers an image: the fraction of the cells of a grid over
//! the image that hold at least one pixel, and the area of the pixels' convex hull as a
//! fraction of the image. A Static fit constrains the distortion only where it has samples,
//! so a preplan should reach every part of both images.
//!
//! Pixels follow `docs/conventions.md`: the image spans (−0.5, −0.5) … (w − 0.5, h − 0.5).

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// Coverage of one image by a set of pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageCoverage {
    /// Pixels counted (those inside the image).
    pub points: usize,
    /// Grid cells (columns, rows).
    pub grid: (u32, u32),
    /// Fraction of grid cells holding at least one pixel (0 … 1).
    pub cell_fraction: f64,
    /// Area of the convex hull of the pixels over the image area (0 … 1).
    pub hull_area_fraction: f64,
}

/// Coverage of an image of `image_size` (columns, rows) by `pixels` (px), on a `grid`
/// (columns, rows) of equal cells. Pixels outside the image or not finite are ignored; a zero
/// grid or image dimension gives zero coverage.
pub fn image_coverage(
    pixels: &[Vector2<f64>],
    image_size: (u32, u32),
    grid: (u32, u32),
) -> ImageCoverage {
    let (w, h) = (f64::from(image_size.0), f64::from(image_size.1));
    let inside: Vec<Vector2<f64>> = pixels
        .iter()
        .filter(|p| {
            p.iter().all(|x| x.is_finite())
                && p.x >= -0.5
                && p.y >= -0.5
                && p.x <= w - 0.5
                && p.y <= h - 0.5
        })
        .copied()
        .collect();
    let cells = u64::from(grid.0) * u64::from(grid.1);
    if cells == 0 || w <= 0.0 || h <= 0.0 {
        return ImageCoverage {
            points: inside.len(),
            grid,
            cell_fraction: 0.0,
            hull_area_fraction: 0.0,
        };
    }
    let mut hit = vec![false; cells as usize];
    for p in &inside {
        let cx = (((p.x + 0.5) / w * f64::from(grid.0)) as u32).min(grid.0 - 1);
        let cy = (((p.y + 0.5) / h * f64::from(grid.1)) as u32).min(grid.1 - 1);
        hit[(cy * grid.0 + cx) as usize] = true;
    }
    let filled = hit.iter().filter(|x| **x).count();
    ImageCoverage {
        points: inside.len(),
        grid,
        cell_fraction: filled as f64 / cells as f64,
        hull_area_fraction: (hull_area(&inside) / (w * h)).min(1.0),
    }
}

fn cross(o: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
}

/// Area of the convex hull of `points` (Andrew's monotone chain, then the shoelace formula).
pub fn hull_area(points: &[Vector2<f64>]) -> f64 {
    let mut p: Vec<Vector2<f64>> = points.to_vec();
    if p.len() < 3 {
        return 0.0;
    }
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    let mut hull: Vec<Vector2<f64>> = Vec::with_capacity(2 * p.len());
    for q in p.iter() {
        while hull.len() >= 2 && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], q) <= 0.0 {
            hull.pop();
        }
        hull.push(*q);
    }
    let lower = hull.len() + 1;
    for q in p.iter().rev().skip(1) {
        while hull.len() >= lower && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], q) <= 0.0 {
            hull.pop();
        }
        hull.push(*q);
    }
    hull.pop();
    let n = hull.len();
    let twice: f64 = (0..n)
        .map(|i| {
            let (a, b) = (&hull[i], &hull[(i + 1) % n]);
            a.x * b.y - b.x * a.y
        })
        .sum();
    0.5 * twice.abs()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_of_a_square_with_inner_points() {
        let pts = [
            Vector2::new(0.0, 0.0),
            Vector2::new(10.0, 0.0),
            Vector2::new(10.0, 10.0),
            Vector2::new(0.0, 10.0),
            Vector2::new(5.0, 5.0),
            Vector2::new(2.0, 7.0),
        ];
        assert!((hull_area(&pts) - 100.0).abs() < 1e-12);
        assert_eq!(hull_area(&pts[..2]), 0.0);
    }

    #[test]
    fn corners_cover_the_hull_but_few_cells() {
        let size = (640, 480);
        let corners = [
            Vector2::new(-0.5, -0.5),
            Vector2::new(639.5, -0.5),
            Vector2::new(639.5, 479.5),
            Vector2::new(-0.5, 479.5),
            Vector2::new(f64::NAN, 3.0),
            Vector2::new(700.0, 3.0),
        ];
        let c = image_coverage(&corners, size, (8, 6));
        assert_eq!(c.points, 4);
        assert!((c.hull_area_fraction - 1.0).abs() < 1e-12);
        assert!((c.cell_fraction - 4.0 / 48.0).abs() < 1e-12);
        // One pixel per cell centre fills the grid.
        let mut grid = Vec::new();
        for i in 0..8 {
            for j in 0..6 {
                grid.push(Vector2::new(40.0 + 80.0 * i as f64, 40.0 + 80.0 * j as f64));
            }
        }
        let c = image_coverage(&grid, size, (8, 6));
        assert_eq!(c.cell_fraction, 1.0);
        assert!(c.hull_area_fraction > 0.6 && c.hull_area_fraction < 0.8);
        assert_eq!(image_coverage(&grid, size, (0, 6)).cell_fraction, 0.0);
    }
}
