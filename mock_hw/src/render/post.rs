//! From reflectance to an 8-bit image: exposure (gain, black level), optical blur (Gaussian),
//! sensor noise (Gaussian, seeded), clipping.

use image::GrayImage;
use rand::Rng;
use rand_distr::StandardNormal;

use super::raster::Roi;

/// How the sensor turns reflectance into pixel values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exposure {
    /// Pixel value (DN) of reflectance 1 before clipping.
    pub gain_dn: f64,
    /// Pixel value of reflectance 0 (black level, DN).
    pub black_dn: f64,
    /// Gaussian blur σ (px); 0 for none.
    pub blur_sigma_px: f64,
    /// σ of additive pixel noise (DN); 0 for none.
    pub noise_sigma_dn: f64,
}

impl Default for Exposure {
    /// Gain 255, black level 8 DN, blur 0.6 px, noise 2 DN.
    fn default() -> Self {
        Self {
            gain_dn: 255.0,
            black_dn: 8.0,
            blur_sigma_px: 0.6,
            noise_sigma_dn: 2.0,
        }
    }
}

fn gaussian_kernel(sigma: f64) -> Vec<f64> {
    let radius = (3.0 * sigma).ceil() as i64;
    let mut k: Vec<f64> = (-radius..=radius)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f64 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    k
}

/// Separable Gaussian blur of a `w × h` row-major image, edges clamped.
pub fn blur(values: &[f64], w: usize, h: usize, sigma_px: f64) -> Vec<f64> {
    if sigma_px <= 0.0 || !sigma_px.is_finite() || w == 0 || h == 0 {
        return values.to_vec();
    }
    let k = gaussian_kernel(sigma_px);
    let mut out = vec![0.0; w * h];
    blur_block(values, w, h, &k, (0, w - 1), (0, h - 1), &mut out);
    out
}

/// The blurred pixels of columns `xs` and rows `ys` (inclusive, inside the image) of `values`
/// into `out`, by kernel `k`: the horizontal pass over the rows the vertical one reads, then
/// the vertical pass, the same sums in the same order wherever the block lies.
fn blur_block(
    values: &[f64],
    w: usize,
    h: usize,
    k: &[f64],
    (x0, x1): (usize, usize),
    (y0, y1): (usize, usize),
    out: &mut [f64],
) {
    let r = (k.len() / 2) as i64;
    let (t0, t1) = (y0.saturating_sub(r as usize), (y1 + r as usize).min(h - 1));
    let cols = x1 - x0 + 1;
    let mut tmp = vec![0.0; cols * (t1 - t0 + 1)];
    for y in t0..=t1 {
        for x in x0..=x1 {
            let mut s = 0.0;
            for (i, kv) in k.iter().enumerate() {
                let xx = (x as i64 + i as i64 - r).clamp(0, w as i64 - 1) as usize;
                s += kv * values[y * w + xx];
            }
            tmp[(y - t0) * cols + (x - x0)] = s;
        }
    }
    for y in y0..=y1 {
        for x in x0..=x1 {
            let mut s = 0.0;
            for (i, kv) in k.iter().enumerate() {
                let yy = (y as i64 + i as i64 - r).clamp(0, h as i64 - 1) as usize;
                s += kv * tmp[(yy - t0) * cols + (x - x0)];
            }
            out[y * w + x] = s;
        }
    }
}

/// [`blur`] of `values` where they differ from an image whose blur is `base_blurred` only
/// inside `changed`: `base_blurred` with the pixels within the kernel's reach of a changed
/// region blurred again, the same sums in the same order, so the result is [`blur`]'s to the
/// bit. `base_blurred` must be `w·h` values, else the whole image is blurred. Written into
/// `out` (a buffer a camera reuses frame after frame).
pub fn blur_changed(
    values: &[f64],
    w: usize,
    h: usize,
    sigma_px: f64,
    base_blurred: &[f64],
    changed: &[Roi],
    out: &mut Vec<f64>,
) {
    out.clear();
    if sigma_px <= 0.0 || !sigma_px.is_finite() || w == 0 || h == 0 {
        out.extend_from_slice(values);
        return;
    }
    if base_blurred.len() != w * h || values.len() != w * h {
        out.extend_from_slice(&blur(values, w, h, sigma_px));
        return;
    }
    let k = gaussian_kernel(sigma_px);
    let r = k.len() / 2;
    out.extend_from_slice(base_blurred);
    for roi in changed {
        // Output pixels the region reaches (the block reads the rows it needs).
        let xs = (
            (roi.x0 as usize).saturating_sub(r),
            (roi.x1 as usize + r).min(w - 1),
        );
        let ys = (
            (roi.y0 as usize).saturating_sub(r),
            (roi.y1 as usize + r).min(h - 1),
        );
        if xs.0 <= xs.1 && ys.0 <= ys.1 {
            blur_block(values, w, h, &k, xs, ys, out);
        }
    }
}

impl Exposure {
    /// Expose a `w × h` reflectance image into an 8-bit image, drawing noise from `rng`.
    pub fn apply<R: Rng>(&self, reflectance: &[f64], w: u32, h: u32, rng: &mut R) -> GrayImage {
        let blurred = blur(reflectance, w as usize, h as usize, self.blur_sigma_px);
        self.sense(&blurred, w, h, rng)
    }

    /// Gain, black level, noise and clipping of a blurred `w × h` reflectance image (what
    /// [`Self::apply`] does after the blur; with [`blur_changed`] for images that differ from a
    /// known one only in regions).
    pub fn sense<R: Rng>(&self, blurred: &[f64], w: u32, h: u32, rng: &mut R) -> GrayImage {
        let mut img = GrayImage::new(w, h);
        for (p, r) in img.pixels_mut().zip(blurred.iter().copied()) {
            let mut v = self.black_dn + r * (self.gain_dn - self.black_dn);
            if self.noise_sigma_dn > 0.0 {
                let n: f64 = rng.sample(StandardNormal);
                v += self.noise_sigma_dn * n;
            }
            p.0[0] = to_dn(v);
        }
        img
    }
}

/// `v.round().clamp(0.0, 255.0) as u8` (half away from zero; NaN is 0) without the `round`
/// library call and without a branch on the remainder (with sensor noise it is random, and a
/// mispredicted branch per pixel was a fifth of a rendered study's time): clamped to [−1, 256]
/// first (which changes no result), truncated, and the exact remainder decides. Below zero
/// every value clamps to 0 whichever way it rounds, so only a remainder ≥ ½ rounds up.
#[inline]
fn to_dn(v: f64) -> u8 {
    let c = v.clamp(-1.0, 256.0);
    let t = c as i64; // toward zero; NaN gives 0
    let r = t + i64::from(c - t as f64 >= 0.5);
    r.clamp(0, 255) as u8
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn blur_keeps_mean_and_smooths_a_step() {
        let (w, h) = (20, 5);
        let v: Vec<f64> = (0..w * h)
            .map(|i| if i % w < 10 { 0.0 } else { 1.0 })
            .collect();
        let b = blur(&v, w, h, 1.0);
        let mean_in: f64 = v.iter().sum::<f64>() / v.len() as f64;
        let mean_out: f64 = b.iter().sum::<f64>() / b.len() as f64;
        assert!((mean_in - mean_out).abs() < 1e-12);
        assert!(b[2 * w + 9] > 0.2 && b[2 * w + 9] < 0.5);
        assert!(b[2 * w + 10] > 0.5 && b[2 * w + 10] < 0.8);
    }

    #[test]
    fn blurring_only_the_changed_regions_gives_the_whole_blur_to_the_bit() {
        let (w, h) = (40, 30);
        let base: Vec<f64> = (0..w * h).map(|i| ((i * 37) % 11) as f64 / 10.0).collect();
        let mut now = base.clone();
        // Two regions drawn anew, one on the image's edge, one overlapping it.
        let rois = [
            Roi {
                x0: 0,
                y0: 3,
                x1: 6,
                y1: 9,
            },
            Roi {
                x0: 5,
                y0: 8,
                x1: 20,
                y1: 29,
            },
        ];
        for roi in &rois {
            for y in roi.y0..=roi.y1 {
                for x in roi.x0..=roi.x1 {
                    now[y as usize * w + x as usize] = ((x * 7 + y * 3) % 5) as f64 / 4.0;
                }
            }
        }
        for sigma in [0.6, 1.3] {
            let base_blurred = blur(&base, w, h, sigma);
            let whole = blur(&now, w, h, sigma);
            let mut out = vec![9.0; 3];
            blur_changed(&now, w, h, sigma, &base_blurred, &rois, &mut out);
            assert_eq!(out, whole);
            // A changed pixel left out of the regions shows (the test can fail).
            let mut other = now.clone();
            other[25 * w + 35] = 0.5;
            blur_changed(&other, w, h, sigma, &base_blurred, &rois, &mut out);
            assert_ne!(out, blur(&other, w, h, sigma));
        }
    }

    #[test]
    fn pixel_values_round_as_round_does() {
        let mut v = vec![
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            -0.5,
            0.5,
            1.5,
            2.5,
            254.5,
            255.4999999,
            255.5,
            0.49999999999999994,
            -0.49999999999999994,
            1e300,
            -1e300,
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        v.extend((0..100_000).map(|_| rng.gen_range(-20.0..280.0)));
        v.extend((0..1000).map(|i| f64::from(i) * 0.25 - 10.0));
        for x in v {
            assert_eq!(to_dn(x), x.round().clamp(0.0, 255.0) as u8, "{x}");
        }
    }

    #[test]
    fn exposure_maps_and_clips() {
        let e = Exposure {
            gain_dn: 300.0,
            black_dn: 10.0,
            blur_sigma_px: 0.0,
            noise_sigma_dn: 0.0,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let img = e.apply(&[0.0, 0.5, 1.0], 3, 1, &mut rng);
        assert_eq!(img.as_raw(), &vec![10, 155, 255]);
    }
}
