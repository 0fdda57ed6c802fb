//! A small test renderer: AprilTags through a homography and discs, with supersampled
//! anti-aliasing, Gaussian blur and seeded Gaussian noise. Pixel convention of the project:
//! pixel (c, r) covers [c − 0.5, c + 0.5] × [r − 0.5, r + 0.5].
#![allow(dead_code)]

use image::GrayImage;
use nalgebra::{Matrix3, SMatrix, SVector, Vector2, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use vision::apriltag::TagFamily;

/// A floating-point grey image (0..255 scale), row-major.
#[derive(Debug, Clone)]
pub struct Canvas {
    pub width: u32,
    pub height: u32,
    pub data: Vec<f64>,
}

impl Canvas {
    pub fn filled(width: u32, height: u32, value: f64) -> Self {
        Canvas {
            width,
            height,
            data: vec![value; (width * height) as usize],
        }
    }

    /// Fill with a linear ramp `a + gx·x + gy·y` (uneven lighting).
    pub fn ramp(width: u32, height: u32, a: f64, gx: f64, gy: f64) -> Self {
        let mut c = Canvas::filled(width, height, 0.0);
        for y in 0..height {
            for x in 0..width {
                c.data[(y * width + x) as usize] = a + gx * x as f64 + gy * y as f64;
            }
        }
        c
    }

    /// Separable Gaussian blur with standard deviation `sigma` px (no-op for sigma <= 0).
    pub fn blur(&mut self, sigma: f64) {
        if sigma <= 0.0 {
            return;
        }
        let r = (3.0 * sigma).ceil() as i64;
        let k: Vec<f64> = (-r..=r)
            .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
            .collect();
        let s: f64 = k.iter().sum();
        let k: Vec<f64> = k.iter().map(|v| v / s).collect();
        let (w, h) = (self.width as i64, self.height as i64);
        let mut tmp = vec![0.0; self.data.len()];
        for y in 0..h {
            for x in 0..w {
                let mut acc = 0.0;
                for (i, kv) in k.iter().enumerate() {
                    let xx = (x + i as i64 - r).clamp(0, w - 1);
                    acc += kv * self.data[(y * w + xx) as usize];
                }
                tmp[(y * w + x) as usize] = acc;
            }
        }
        for y in 0..h {
            for x in 0..w {
                let mut acc = 0.0;
                for (i, kv) in k.iter().enumerate() {
                    let yy = (y + i as i64 - r).clamp(0, h - 1);
                    acc += kv * tmp[(yy * w + x) as usize];
                }
                self.data[(y * w + x) as usize] = acc;
            }
        }
    }

    /// Add Gaussian noise of standard deviation `sigma` grey levels and quantise to 8 bits.
    pub fn to_gray(&self, noise_sigma: f64, rng: &mut ChaCha8Rng) -> GrayImage {
        let normal = Normal::new(0.0, noise_sigma.max(1e-12)).unwrap();
        let mut out = GrayImage::new(self.width, self.height);
        for (p, v) in out.pixels_mut().zip(&self.data) {
            let n = if noise_sigma > 0.0 {
                normal.sample(rng)
            } else {
                0.0
            };
            p.0[0] = (v + n).round().clamp(0.0, 255.0) as u8;
        }
        out
    }

    /// Paint, with `ss`×`ss` supersampling, every pixel whose area may touch the image-space
    /// bounding box `[x0, x1] × [y0, y1]`; `shade(x, y)` returns `Some(value)` inside the
    /// shape and `None` outside (the pixel keeps its value there).
    pub fn paint<F: Fn(f64, f64) -> Option<f64>>(&mut self, bbox: [f64; 4], ss: usize, shade: F) {
        self.paint_over(bbox, ss, |x, y, old| shade(x, y).unwrap_or(old));
    }

    /// As [`Canvas::paint`], but `shade(x, y, old)` maps the pixel's previous value to the
    /// sample's new value (for reflectance: `old * ratio` inside the shape).
    pub fn paint_over<F: Fn(f64, f64, f64) -> f64>(&mut self, bbox: [f64; 4], ss: usize, shade: F) {
        let [x0, y0, x1, y1] = bbox;
        let cx0 = (x0.floor() as i64 - 1).max(0);
        let cy0 = (y0.floor() as i64 - 1).max(0);
        let cx1 = (x1.ceil() as i64 + 1).min(self.width as i64 - 1);
        let cy1 = (y1.ceil() as i64 + 1).min(self.height as i64 - 1);
        for r in cy0..=cy1 {
            for c in cx0..=cx1 {
                let idx = (r * self.width as i64 + c) as usize;
                let old = self.data[idx];
                let mut acc = 0.0;
                for j in 0..ss {
                    for i in 0..ss {
                        let x = c as f64 - 0.5 + (i as f64 + 0.5) / ss as f64;
                        let y = r as f64 - 0.5 + (j as f64 + 0.5) / ss as f64;
                        acc += shade(x, y, old);
                    }
                }
                self.data[idx] = acc / (ss * ss) as f64;
            }
        }
    }
}

/// The homography mapping the four points `from` onto `to` (exact, via an 8×8 solve).
pub fn homography(from: &[Vector2<f64>; 4], to: &[Vector2<f64>; 4]) -> Matrix3<f64> {
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    let mut b = SVector::<f64, 8>::zeros();
    for k in 0..4 {
        let (x, y) = (from[k].x, from[k].y);
        let (u, v) = (to[k].x, to[k].y);
        let r = 2 * k;
        a.row_mut(r)
            .copy_from_slice(&[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y]);
        a.row_mut(r + 1)
            .copy_from_slice(&[0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y]);
        b[r] = u;
        b[r + 1] = v;
    }
    let h = a.lu().solve(&b).unwrap();
    Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], 1.0)
}

pub fn apply(h: &Matrix3<f64>, p: Vector2<f64>) -> Vector2<f64> {
    let q = h * Vector3::new(p.x, p.y, 1.0);
    Vector2::new(q.x / q.z, q.y / q.z)
}

/// Ground truth of a rendered tag (project pixels).
#[derive(Debug, Clone)]
pub struct TagTruth {
    pub center: Vector2<f64>,
    /// Corners of the black border square, in the bitmap order (0,0), (w,0), (w,w), (0,w).
    pub corners: [Vector2<f64>; 4],
    /// Width (px) of the black square, mean of its four sides.
    pub width_px: f64,
}

/// Render tag `id` of `family` so that its *black border square* lands on `corners` (project
/// pixels, order: bitmap top-left, top-right, bottom-right, bottom-left). Tag black = `black`,
/// white = `white`; `flip` lists bitmap cells (x, y) to invert (to fake bit errors).
pub fn draw_tag(
    canvas: &mut Canvas,
    family: TagFamily,
    id: u32,
    corners: [Vector2<f64>; 4],
    black: f64,
    white: f64,
    flip: &[(u32, u32)],
) -> TagTruth {
    let mut bitmap = family.bitmap(id).unwrap();
    for &(x, y) in flip {
        let p = bitmap.get_pixel_mut(x, y);
        p.0[0] = 255 - p.0[0];
    }
    let (tw, wb) = family.layout().unwrap();
    let b0 = (tw - wb) as f64 / 2.0;
    let b1 = b0 + wb as f64;
    let square = [
        Vector2::new(b0, b0),
        Vector2::new(b1, b0),
        Vector2::new(b1, b1),
        Vector2::new(b0, b1),
    ];
    let img_from_tag = homography(&square, &corners);
    let tag_from_img = img_from_tag.try_inverse().unwrap();
    let outer = [
        Vector2::new(0.0, 0.0),
        Vector2::new(tw as f64, 0.0),
        Vector2::new(tw as f64, tw as f64),
        Vector2::new(0.0, tw as f64),
    ]
    .map(|p| apply(&img_from_tag, p));
    let bbox = [
        outer.iter().map(|p| p.x).fold(f64::INFINITY, f64::min),
        outer.iter().map(|p| p.y).fold(f64::INFINITY, f64::min),
        outer.iter().map(|p| p.x).fold(f64::NEG_INFINITY, f64::max),
        outer.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max),
    ];
    let twf = tw as f64;
    canvas.paint(bbox, 8, |x, y| {
        let t = apply(&tag_from_img, Vector2::new(x, y));
        if t.x < 0.0 || t.y < 0.0 || t.x >= twf || t.y >= twf {
            return None;
        }
        let v = bitmap.get_pixel(t.x as u32, t.y as u32).0[0];
        Some(if v < 128 { black } else { white })
    });
    let width_px = (0..4)
        .map(|k| (corners[(k + 1) % 4] - corners[k]).norm())
        .sum::<f64>()
        / 4.0;
    TagTruth {
        center: apply(&img_from_tag, Vector2::new(twf / 2.0, twf / 2.0)),
        corners,
        width_px,
    }
}

/// Corners of a square of side `side` px centred at `center`, rotated by `angle` rad, with
/// each corner moved by up to `perspective` px at random (a mild perspective).
pub fn random_quad(
    rng: &mut ChaCha8Rng,
    center: Vector2<f64>,
    side: f64,
    angle: f64,
    perspective: f64,
) -> [Vector2<f64>; 4] {
    let (s, c) = angle.sin_cos();
    let h = side / 2.0;
    [(-h, -h), (h, -h), (h, h), (-h, h)].map(|(x, y)| {
        let j = Vector2::new(
            rng.gen_range(-perspective..=perspective),
            rng.gen_range(-perspective..=perspective),
        );
        center + Vector2::new(c * x - s * y, s * x + c * y) + j
    })
}

/// Paint a filled ellipse (semi-axes `a`, `b` px, rotated by `angle` rad) at `center`.
pub fn draw_ellipse(
    canvas: &mut Canvas,
    center: Vector2<f64>,
    a: f64,
    b: f64,
    angle: f64,
    value: f64,
) {
    let (s, c) = angle.sin_cos();
    let r = a.max(b);
    let bbox = [center.x - r, center.y - r, center.x + r, center.y + r];
    canvas.paint(bbox, 8, |x, y| {
        let (dx, dy) = (x - center.x, y - center.y);
        let u = c * dx + s * dy;
        let v = -s * dx + c * dy;
        ((u / a).powi(2) + (v / b).powi(2) <= 1.0).then_some(value)
    });
}

/// A filled ellipse of reflectance `ratio` relative to the plate: multiplies the lit plate's
/// value (a dark print under the same, possibly uneven, light).
pub fn draw_ellipse_print(
    canvas: &mut Canvas,
    center: Vector2<f64>,
    a: f64,
    b: f64,
    angle: f64,
    ratio: f64,
) {
    let (s, c) = angle.sin_cos();
    let r = a.max(b);
    let bbox = [center.x - r, center.y - r, center.x + r, center.y + r];
    canvas.paint_over(bbox, 8, |x, y, old| {
        let (dx, dy) = (x - center.x, y - center.y);
        let u = c * dx + s * dy;
        let v = -s * dx + c * dy;
        if (u / a).powi(2) + (v / b).powi(2) <= 1.0 {
            old * ratio
        } else {
            old
        }
    });
}

/// RMS of a list of errors.
pub fn rms(e: &[f64]) -> f64 {
    (e.iter().map(|v| v * v).sum::<f64>() / e.len().max(1) as f64).sqrt()
}
