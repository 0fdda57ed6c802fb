//! Drawing detections onto a colour copy of an image, for people to look at.

use hips::hardware::Detection;
use image::{GrayImage, Rgb, RgbImage};
use nalgebra::Vector2;

/// Outline colour of tags (green).
const OUTLINE: Rgb<u8> = Rgb([0, 220, 0]);
/// Colour of the first corner and of the centre cross (red).
const MARK: Rgb<u8> = Rgb([255, 0, 0]);
/// Colour of blob circles (cyan).
const BLOB: Rgb<u8> = Rgb([0, 200, 255]);

/// A colour copy of `image` with each detection drawn: tags as their outline (green) with the
/// first corner marked (red), every centre as a red cross, blobs ringed (cyan). Coordinates are
/// the project's pixels, so a point at (x, y) lands on pixel (round(x), round(y)).
pub fn draw_detections(image: &GrayImage, detections: &[Detection]) -> RgbImage {
    let mut out = RgbImage::from_fn(image.width(), image.height(), |x, y| {
        let v = image.get_pixel(x, y).0[0];
        Rgb([v, v, v])
    });
    for d in detections {
        if let Some(c) = &d.corners {
            for k in 0..4 {
                line(&mut out, c[k], c[(k + 1) % 4], OUTLINE);
            }
            square(&mut out, c[0], 2, MARK);
        } else {
            circle(&mut out, d.center, 8.0, BLOB);
        }
        let (dx, dy) = (Vector2::new(4.0, 0.0), Vector2::new(0.0, 4.0));
        line(&mut out, d.center - dx, d.center + dx, MARK);
        line(&mut out, d.center - dy, d.center + dy, MARK);
    }
    out
}

fn put(img: &mut RgbImage, p: Vector2<f64>, c: Rgb<u8>) {
    let (x, y) = (p.x.round(), p.y.round());
    if x >= 0.0 && y >= 0.0 && x < f64::from(img.width()) && y < f64::from(img.height()) {
        img.put_pixel(x as u32, y as u32, c);
    }
}

/// A line from `a` to `b` (px), stepped at most half a pixel at a time.
fn line(img: &mut RgbImage, a: Vector2<f64>, b: Vector2<f64>, c: Rgb<u8>) {
    if !(a.iter().chain(b.iter()).all(|v| v.is_finite())) {
        return;
    }
    // Long lines far outside the image are clipped by `put`; cap the step count anyway.
    let n = ((b - a).norm() * 2.0).ceil().clamp(1.0, 100_000.0) as usize;
    for i in 0..=n {
        put(img, a + (b - a) * (i as f64 / n as f64), c);
    }
}

fn circle(img: &mut RgbImage, center: Vector2<f64>, r: f64, c: Rgb<u8>) {
    let n = (r * 8.0).ceil() as usize;
    for i in 0..n {
        let t = i as f64 / n as f64 * std::f64::consts::TAU;
        put(img, center + Vector2::new(t.cos(), t.sin()) * r, c);
    }
}

fn square(img: &mut RgbImage, center: Vector2<f64>, half: i32, c: Rgb<u8>) {
    for dy in -half..=half {
        for dx in -half..=half {
            put(img, center + Vector2::new(f64::from(dx), f64::from(dy)), c);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_where_the_detection_is() {
        let img = GrayImage::from_pixel(40, 30, image::Luma([100]));
        let tag = Detection {
            id: Some(1),
            center: Vector2::new(20.0, 15.0),
            corners: Some([
                Vector2::new(10.0, 5.0),
                Vector2::new(30.0, 5.0),
                Vector2::new(30.0, 25.0),
                Vector2::new(10.0, 25.0),
            ]),
            margin: 50.0,
        };
        let blob = Detection {
            id: None,
            center: Vector2::new(-50.0, 1e9),
            corners: None,
            margin: 50.0,
        };
        let out = draw_detections(&img, &[tag, blob]);
        assert_eq!(out.dimensions(), (40, 30));
        assert_eq!(*out.get_pixel(20, 15), MARK);
        assert_eq!(*out.get_pixel(20, 5), OUTLINE);
        assert_eq!(*out.get_pixel(10, 5), MARK);
        assert_eq!(*out.get_pixel(2, 2), Rgb([100, 100, 100]));
    }
}
