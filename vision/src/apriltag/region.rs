//! Where the C library searches: the whole image, or a crop around a predicted tag, and
//! whether a tag found in a crop is whole in it.

use hips::hardware::Detection;
use image::GrayImage;
use nalgebra::Vector2;

/// A rectangle of an image (px, integer corner and size), where the library searches.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Region {
    pub(crate) x0: u32,
    pub(crate) y0: u32,
    pub(crate) width: u32,
    pub(crate) height: u32,
}

impl Region {
    /// All of `image`.
    pub(crate) fn whole(image: &GrayImage) -> Region {
        let (width, height) = image.dimensions();
        Region {
            x0: 0,
            y0: 0,
            width,
            height,
        }
    }

    /// The square of half side `half_px` around `centre` (project px), its corner aligned down
    /// to 8 px and clipped to the image. `None` for `half_px` 0, a centre that is not finite
    /// or outside the image, or a crop that would be the whole image anyway.
    pub(crate) fn around(image: &GrayImage, centre: Vector2<f64>, half_px: u32) -> Option<Region> {
        let (w, h) = image.dimensions();
        let inside = centre.x.is_finite()
            && centre.y.is_finite()
            && centre.x >= 0.0
            && centre.y >= 0.0
            && centre.x < f64::from(w)
            && centre.y < f64::from(h);
        if half_px == 0 || !inside {
            return None;
        }
        let half = f64::from(half_px);
        // In range: clamped to [0, w] / [0, h] before the cast.
        let lo = |c: f64, n: u32| ((c - half).floor().clamp(0.0, f64::from(n)) as u32) & !7;
        let hi = |c: f64, n: u32| (c + half).ceil().clamp(0.0, f64::from(n)) as u32;
        let (x0, y0) = (lo(centre.x, w), lo(centre.y, h));
        let (x1, y1) = (hi(centre.x, w), hi(centre.y, h));
        let r = Region {
            x0,
            y0,
            width: x1.saturating_sub(x0),
            height: y1.saturating_sub(y0),
        };
        (r.width < w || r.height < h).then_some(r)
    }

    /// Whether the tag `d` (found in this crop of `image`) lies inside it with a margin of
    /// half its longest side (at least 8 px) from every crop edge that is not the image's own
    /// edge: there the library's local threshold saw the same neighbourhood as in the whole
    /// image. A tag cut by the crop may still decode, with its corners pulled by the cut.
    pub(crate) fn holds_whole(&self, d: &Detection, image: &GrayImage) -> bool {
        let Some(c) = d.corners else {
            return false;
        };
        let m = (0.5 * longest_side_px(d)).max(8.0);
        let (w, h) = image.dimensions();
        let (x0, y0) = (f64::from(self.x0), f64::from(self.y0));
        let (x1, y1) = (x0 + f64::from(self.width), y0 + f64::from(self.height));
        c.iter().all(|p| {
            (self.x0 == 0 || p.x - x0 >= m)
                && (self.y0 == 0 || p.y - y0 >= m)
                && (self.x0 + self.width >= w || x1 - p.x >= m)
                && (self.y0 + self.height >= h || y1 - p.y >= m)
        })
    }
}

/// The longest side of a tag's quad (px), 0 without corners.
pub(crate) fn longest_side_px(d: &Detection) -> f64 {
    d.corners.map_or(0.0, |c| {
        (0..4)
            .map(|k| (c[k] - c[(k + 1) % 4]).norm())
            .fold(0.0, f64::max)
    })
}

#[cfg(test)]
mod region_tests {
    use super::*;

    #[test]
    fn a_crop_is_aligned_clipped_and_none_when_it_would_not_help() {
        let img = GrayImage::new(640, 480);
        let r = Region::around(&img, Vector2::new(300.3, 200.9), 100).unwrap();
        assert_eq!((r.x0, r.y0), (200, 96));
        assert_eq!((r.x0 + r.width, r.y0 + r.height), (401, 301));
        let edge = Region::around(&img, Vector2::new(5.0, 470.0), 50).unwrap();
        assert_eq!(
            (edge.x0, edge.y0, edge.width, edge.height),
            (0, 416, 55, 64)
        );
        assert_eq!(Region::around(&img, Vector2::new(300.0, 200.0), 0), None);
        assert_eq!(Region::around(&img, Vector2::new(-1.0, 200.0), 50), None);
        assert_eq!(Region::around(&img, Vector2::new(f64::NAN, 2.0), 50), None);
        assert_eq!(Region::around(&img, Vector2::new(320.0, 240.0), 400), None);
    }
}
