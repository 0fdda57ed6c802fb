//! From reflectance to an 8-bit image: exposure (gain, black level), optical blur (Gaussian),
//! sensor noise (Gaussian, seeded), clipping.

use image::GrayImage;
use rand::Rng;
use rand_distr::StandardNormal;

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
    let r = (k.len() / 2) as i64;
    let mut tmp = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (i, kv) in k.iter().enumerate() {
                let xx = (x as i64 + i as i64 - r).clamp(0, w as i64 - 1) as usize;
                s += kv * values[y * w + xx];
            }
            tmp[y * w + x] = s;
        }
    }
    let mut out = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (i, kv) in k.iter().enumerate() {
                let yy = (y as i64 + i as i64 - r).clamp(0, h as i64 - 1) as usize;
                s += kv * tmp[yy * w + x];
            }
            out[y * w + x] = s;
        }
    }
    out
}

impl Exposure {
    /// Expose a `w × h` reflectance image into an 8-bit image, drawing noise from `rng`.
    pub fn apply<R: Rng>(&self, reflectance: &[f64], w: u32, h: u32, rng: &mut R) -> GrayImage {
        let blurred = blur(reflectance, w as usize, h as usize, self.blur_sigma_px);
        let mut img = GrayImage::new(w, h);
        for (p, r) in img.pixels_mut().zip(blurred) {
            let mut v = self.black_dn + r * (self.gain_dn - self.black_dn);
            if self.noise_sigma_dn > 0.0 {
                let n: f64 = rng.sample(StandardNormal);
                v += self.noise_sigma_dn * n;
            }
            p.0[0] = v.round().clamp(0.0, 255.0) as u8;
        }
        img
    }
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
