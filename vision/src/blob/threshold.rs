//! Local-mean (adaptive) thresholding with an integral image.

use image::GrayImage;

use super::{BlobPolarity, Rect};

/// Integral image (summed-area table) of a rectangle of a grey image, reused between frames.
#[derive(Debug, Default, Clone)]
pub(crate) struct IntegralImage {
    /// The covered rectangle, in image pixels.
    rect: Rect,
    /// `(rect.w + 1) × (rect.h + 1)` sums; entry (x, y) = sum of pixels with
    /// column < rect.x + x and row < rect.y + y inside the rectangle.
    sums: Vec<u64>,
}

impl IntegralImage {
    /// Recompute over `rect` (must lie inside `image`).
    pub(crate) fn compute(&mut self, image: &GrayImage, rect: Rect) {
        self.rect = rect;
        let stride = rect.w as usize + 1;
        self.sums.clear();
        self.sums.resize(stride * (rect.h as usize + 1), 0);
        let raw = image.as_raw();
        let iw = image.width() as usize;
        for y in 0..rect.h as usize {
            let row = &raw[(rect.y as usize + y) * iw + rect.x as usize..][..rect.w as usize];
            let mut acc = 0u64;
            for (x, &p) in row.iter().enumerate() {
                acc += u64::from(p);
                self.sums[(y + 1) * stride + x + 1] = self.sums[y * stride + x + 1] + acc;
            }
        }
    }

    /// Sum and pixel count over the image-pixel box `[x0, x1) × [y0, y1)`, clipped to the
    /// covered rectangle.
    pub(crate) fn box_sum(&self, x0: i64, y0: i64, x1: i64, y1: i64) -> (u64, u64) {
        let r = self.rect;
        let cx0 = (x0 - i64::from(r.x)).clamp(0, i64::from(r.w)) as usize;
        let cx1 = (x1 - i64::from(r.x)).clamp(0, i64::from(r.w)) as usize;
        let cy0 = (y0 - i64::from(r.y)).clamp(0, i64::from(r.h)) as usize;
        let cy1 = (y1 - i64::from(r.y)).clamp(0, i64::from(r.h)) as usize;
        if cx1 <= cx0 || cy1 <= cy0 {
            return (0, 0);
        }
        let s = r.w as usize + 1;
        let sum = self.sums[cy1 * s + cx1] + self.sums[cy0 * s + cx0]
            - self.sums[cy0 * s + cx1]
            - self.sums[cy1 * s + cx0];
        (sum, ((cx1 - cx0) * (cy1 - cy0)) as u64)
    }
}

/// Mark in `mask` (row-major over `rect`, 1 = foreground) the pixels of `rect` that differ
/// from the mean of the `window`×`window` box around them by more than `offset` grey levels
/// in the direction of `polarity`. `integral` must cover `rect` grown by `window / 2`.
pub(crate) fn local_mean_threshold(
    image: &GrayImage,
    integral: &IntegralImage,
    rect: Rect,
    window: u32,
    offset: f64,
    polarity: BlobPolarity,
    mask: &mut Vec<u8>,
) {
    let half = i64::from(window / 2);
    mask.clear();
    mask.resize(rect.w as usize * rect.h as usize, 0);
    let raw = image.as_raw();
    let iw = image.width() as usize;
    for y in 0..rect.h as usize {
        let gy = rect.y as i64 + y as i64;
        for x in 0..rect.w as usize {
            let gx = rect.x as i64 + x as i64;
            let (sum, n) = integral.box_sum(gx - half, gy - half, gx + half + 1, gy + half + 1);
            if n == 0 {
                continue;
            }
            let p = f64::from(raw[gy as usize * iw + gx as usize]) * n as f64;
            let limit = offset * n as f64;
            let fg = match polarity {
                BlobPolarity::Dark => p < sum as f64 - limit,
                BlobPolarity::Bright => p > sum as f64 + limit,
            };
            mask[y * rect.w as usize + x] = u8::from(fg);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_sums_match_brute_force() {
        let img = GrayImage::from_fn(13, 9, |x, y| image::Luma([((x * 7 + y * 13) % 251) as u8]));
        let rect = Rect {
            x: 2,
            y: 1,
            w: 10,
            h: 7,
        };
        let mut ii = IntegralImage::default();
        ii.compute(&img, rect);
        for (x0, y0, x1, y1) in [(2, 1, 12, 8), (3, 2, 5, 4), (0, 0, 20, 20), (5, 5, 5, 9)] {
            let mut s = 0u64;
            let mut n = 0u64;
            for y in y0.max(1)..y1.min(8) {
                for x in x0.max(2)..x1.min(12) {
                    s += u64::from(img.get_pixel(x as u32, y as u32).0[0]);
                    n += 1;
                }
            }
            assert_eq!(
                ii.box_sum(x0, y0, x1, y1),
                (s, n),
                "box {x0},{y0},{x1},{y1}"
            );
        }
    }

    #[test]
    fn dark_spot_on_a_ramp_is_found() {
        // Lighting ramp from 60 to 220 grey levels; a 3x3 spot 40 below the local level.
        let mut img = GrayImage::from_fn(64, 16, |x, _| image::Luma([(60 + x * 5 / 2) as u8]));
        for y in 6..9 {
            for x in 50..53 {
                let v = img.get_pixel(x, y).0[0] - 40;
                img.put_pixel(x, y, image::Luma([v]));
            }
        }
        let rect = Rect {
            x: 0,
            y: 0,
            w: 64,
            h: 16,
        };
        let mut ii = IntegralImage::default();
        ii.compute(&img, rect);
        let mut mask = Vec::new();
        local_mean_threshold(&img, &ii, rect, 15, 15.0, BlobPolarity::Dark, &mut mask);
        let on: Vec<(usize, usize)> = (0..16 * 64)
            .filter(|i| mask[*i] == 1)
            .map(|i| (i % 64, i / 64))
            .collect();
        assert_eq!(on.len(), 9, "{on:?}");
        assert!(on
            .iter()
            .all(|&(x, y)| (50..53).contains(&x) && (6..9).contains(&y)));
        // A global threshold would have marked the whole dark end of the ramp instead.
    }
}
