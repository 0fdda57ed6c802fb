//! Stereo correlation: the match in the right image of a pixel of the left image, searched by
//! normalised cross-correlation (NCC) along the epipolar curve of the two camera models.
//!
//! The curve is exact for any model (CAHVOR distortion, noncentral CAHVORE): the left pixel is
//! unprojected to its ray, points along the ray over the configured depth range are projected
//! into the right camera, and the projected points are resampled at an even pixel step. Each
//! sample is scored by NCC of an axis-aligned square patch (bilinear interpolation in both
//! images), the best sample is refined to sub-pixel by a golden-section search of the NCC along
//! the curve, and the match is refused when it is weak (low NCC), repeated (a second, distant
//! peak nearly as good: periodic texture), or when the left patch has no texture.

use hips::camera::CameraModel;
use image::GrayImage;
use nalgebra::{Vector2, Vector3};

use crate::VisionError;

/// Settings of [`correlate`].
#[derive(Debug, Clone, PartialEq)]
pub struct StereoConfig {
    /// Half side (px) of the square correlation patch: side = 2·half + 1.
    pub patch_half_px: u32,
    /// Range of distances along the left ray searched (world units of the models, > 0).
    pub depth_range: (f64, f64),
    /// Step (px) between scored samples of the epipolar curve in the right image.
    pub curve_step_px: f64,
    /// Smallest NCC accepted (−1..1).
    pub min_score: f64,
    /// A second NCC peak further than the patch side along the curve must be at least this
    /// much below the best; otherwise the match is repeated.
    pub min_uniqueness: f64,
    /// Smallest standard deviation (grey levels) of the left patch.
    pub min_texture: f64,
}

impl Default for StereoConfig {
    fn default() -> Self {
        StereoConfig {
            patch_half_px: 7,
            depth_range: (0.1, 5.0),
            curve_step_px: 0.5,
            min_score: 0.8,
            min_uniqueness: 0.1,
            min_texture: 3.0,
        }
    }
}

impl StereoConfig {
    /// Check every setting; NaN and infinity are refused.
    pub fn validate(&self) -> Result<(), VisionError> {
        let bad = |field, value: String, reason| {
            Err(VisionError::InvalidConfig {
                field,
                value,
                reason,
            })
        };
        if self.patch_half_px == 0 || self.patch_half_px > 64 {
            return bad(
                "patch_half_px",
                self.patch_half_px.to_string(),
                "must be in 1..=64",
            );
        }
        let (d0, d1) = self.depth_range;
        if !(d0.is_finite() && d1.is_finite() && 0.0 < d0 && d0 < d1) {
            return bad(
                "depth_range",
                format!("{d0}..{d1}"),
                "need finite 0 < near < far",
            );
        }
        if !(self.curve_step_px.is_finite() && (0.05..=4.0).contains(&self.curve_step_px)) {
            return bad(
                "curve_step_px",
                self.curve_step_px.to_string(),
                "must be in 0.05..=4",
            );
        }
        if !(self.min_score.is_finite() && (-1.0..=1.0).contains(&self.min_score)) {
            return bad("min_score", self.min_score.to_string(), "must be in -1..=1");
        }
        if !(self.min_uniqueness.is_finite() && self.min_uniqueness >= 0.0) {
            return bad(
                "min_uniqueness",
                self.min_uniqueness.to_string(),
                "must be finite and >= 0",
            );
        }
        if !(self.min_texture.is_finite() && self.min_texture >= 0.0) {
            return bad(
                "min_texture",
                self.min_texture.to_string(),
                "must be finite and >= 0",
            );
        }
        Ok(())
    }
}

/// A stereo match of one left pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoMatch {
    /// The matching pixel in the right image (px, project convention).
    pub right_px: Vector2<f64>,
    /// NCC at the match (−1..1).
    pub score: f64,
    /// The best NCC of any other peak further than a patch side along the curve (−1 if none).
    pub second_score: f64,
    /// Distance along the left pixel's ray (world units) of the curve point matched.
    pub depth: f64,
    /// That point, `origin + depth·direction` of the left ray (world frame). Triangulating
    /// with the right ray is better; this is the point the curve was built from.
    pub point: Vector3<f64>,
}

/// Number of points of the dense inverse-depth sampling of the ray before resampling.
const DENSE_SAMPLES: usize = 4096;

/// A resampled point of the epipolar curve: right pixel and depth along the left ray.
#[derive(Debug, Clone, Copy)]
struct CurvePoint {
    q: Vector2<f64>,
    depth: f64,
}

/// Find the match of `left_px` (left image) in the right image. See the module docs.
pub fn correlate(
    left_image: &GrayImage,
    right_image: &GrayImage,
    left_model: &CameraModel,
    right_model: &CameraModel,
    left_px: Vector2<f64>,
    config: &StereoConfig,
) -> Result<StereoMatch, VisionError> {
    config.validate()?;
    let at = [left_px.x, left_px.y];
    if !(left_px.x.is_finite() && left_px.y.is_finite()) {
        return Err(VisionError::NonFinitePrediction {
            x: left_px.x,
            y: left_px.y,
        });
    }
    let half = config.patch_half_px as f64;
    if !inside(left_image, left_px, half) {
        return Err(VisionError::PatchOutside {
            left_px: at,
            half_px: config.patch_half_px,
        });
    }
    let left_patch = Patch::sample(left_image, left_px, config.patch_half_px).ok_or(
        VisionError::PatchOutside {
            left_px: at,
            half_px: config.patch_half_px,
        },
    )?;
    if left_patch.std < config.min_texture {
        return Err(VisionError::NoTexture {
            left_px: at,
            std: left_patch.std,
            min: config.min_texture,
        });
    }
    let ray = left_model
        .unproject(&left_px)
        .map_err(|source| VisionError::Camera {
            which: "left",
            source,
        })?;
    let curve = epipolar_curve(right_model, &ray.origin, &ray.direction, config);
    // Score every curve sample whose patch fits in the right image.
    let scores: Vec<Option<f64>> = curve
        .iter()
        .map(|p| {
            inside(right_image, p.q, half)
                .then(|| left_patch.ncc(right_image, p.q))
                .flatten()
        })
        .collect();
    let best = scores
        .iter()
        .enumerate()
        .filter_map(|(i, s)| s.map(|s| (i, s)))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .ok_or(VisionError::NoEpipolarCurve {
            left_px: at,
            near: config.depth_range.0,
            far: config.depth_range.1,
        })?;
    // The best other local peak more than a patch side away along the curve.
    let exclusion = ((2.0 * half + 1.0) / config.curve_step_px).ceil() as usize;
    let second = (0..scores.len())
        .filter(|&i| i.abs_diff(best.0) > exclusion)
        .filter_map(|i| {
            let s = scores[i]?;
            let l = i.checked_sub(1).and_then(|j| scores[j]).unwrap_or(f64::MIN);
            let r = scores.get(i + 1).copied().flatten().unwrap_or(f64::MIN);
            (s >= l && s >= r).then_some(s)
        })
        .fold(-1.0, f64::max);
    // Sub-sample refinement along the curve.
    let (t, score) = refine(&curve, best.0, |q| {
        if inside(right_image, q, half) {
            left_patch.ncc(right_image, q)
        } else {
            None
        }
    });
    if score < config.min_score {
        return Err(VisionError::WeakMatch {
            left_px: at,
            score,
            min: config.min_score,
        });
    }
    if score - second < config.min_uniqueness {
        return Err(VisionError::RepeatedMatch {
            left_px: at,
            best: score,
            second,
            min_gap: config.min_uniqueness,
        });
    }
    let p = lerp_curve(&curve, t);
    Ok(StereoMatch {
        right_px: p.q,
        score,
        second_score: second,
        depth: p.depth,
        point: ray.origin + ray.direction * p.depth,
    })
}

/// True when a square of half side `half` around `q` is inside the image for bilinear sampling.
fn inside(img: &GrayImage, q: Vector2<f64>, half: f64) -> bool {
    q.x - half >= 0.0
        && q.y - half >= 0.0
        && q.x + half <= f64::from(img.width()) - 1.0
        && q.y + half <= f64::from(img.height()) - 1.0
}

/// Project points of the ray over the depth range (evenly in inverse depth) and resample the
/// projected curve at `curve_step_px`. Points that do not project break the curve; the pieces
/// are kept in order.
fn epipolar_curve(
    right: &CameraModel,
    origin: &Vector3<f64>,
    direction: &Vector3<f64>,
    cfg: &StereoConfig,
) -> Vec<CurvePoint> {
    let (near, far) = cfg.depth_range;
    let (inv_near, inv_far) = (1.0 / near, 1.0 / far);
    let mut out: Vec<CurvePoint> = Vec::new();
    let mut prev: Option<CurvePoint> = None;
    let mut carried = 0.0; // arc length since the last emitted sample
    for k in 0..DENSE_SAMPLES {
        let inv = inv_far + (inv_near - inv_far) * k as f64 / (DENSE_SAMPLES - 1) as f64;
        let depth = 1.0 / inv;
        let Ok(q) = right.project(&(origin + direction * depth)) else {
            prev = None;
            continue;
        };
        let cur = CurvePoint { q, depth };
        match prev {
            None => {
                out.push(cur);
                carried = 0.0;
            }
            Some(p) => {
                let seg = (cur.q - p.q).norm();
                let mut s = cfg.curve_step_px - carried;
                while s <= seg {
                    let f = s / seg;
                    out.push(CurvePoint {
                        q: p.q + (cur.q - p.q) * f,
                        depth: p.depth + (cur.depth - p.depth) * f,
                    });
                    s += cfg.curve_step_px;
                }
                carried = seg - (s - cfg.curve_step_px);
            }
        }
        prev = Some(cur);
    }
    out
}

/// The curve point at fractional index `t` (linear between samples).
fn lerp_curve(curve: &[CurvePoint], t: f64) -> CurvePoint {
    let i = (t.floor().max(0.0) as usize).min(curve.len().saturating_sub(1));
    let j = (i + 1).min(curve.len() - 1);
    let f = (t - i as f64).clamp(0.0, 1.0);
    CurvePoint {
        q: curve[i].q + (curve[j].q - curve[i].q) * f,
        depth: curve[i].depth + (curve[j].depth - curve[i].depth) * f,
    }
}

/// Golden-section maximisation of the NCC over fractional index t ∈ [best − 1, best + 1].
fn refine<F: Fn(Vector2<f64>) -> Option<f64>>(
    curve: &[CurvePoint],
    best: usize,
    score: F,
) -> (f64, f64) {
    let f = |t: f64| score(lerp_curve(curve, t).q).unwrap_or(-1.0);
    let lo = best.saturating_sub(1) as f64;
    let hi = (best + 1).min(curve.len() - 1) as f64;
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = (lo, hi);
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..30 {
        if fc > fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = f(d);
        }
    }
    let t = (a + b) / 2.0;
    let ft = f(t);
    let f0 = f(best as f64);
    if f0 > ft {
        (best as f64, f0)
    } else {
        (t, ft)
    }
}

/// Bilinear sample of `img` at `(x, y)` (px); the caller keeps it inside.
fn bilinear(img: &GrayImage, x: f64, y: f64) -> f64 {
    let w = img.width() as usize;
    let raw = img.as_raw();
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (x0, y0) = (x0 as usize, y0 as usize);
    let x1 = (x0 + 1).min(w - 1);
    let y1 = (y0 + 1).min(img.height() as usize - 1);
    let p = |xx: usize, yy: usize| f64::from(raw[yy * w + xx]);
    (p(x0, y0) * (1.0 - fx) + p(x1, y0) * fx) * (1.0 - fy)
        + (p(x0, y1) * (1.0 - fx) + p(x1, y1) * fx) * fy
}

/// A mean-subtracted left patch.
struct Patch {
    half: i64,
    values: Vec<f64>,
    norm: f64,
    std: f64,
}

impl Patch {
    fn sample(img: &GrayImage, c: Vector2<f64>, half: u32) -> Option<Patch> {
        let half = i64::from(half);
        let mut values = Vec::with_capacity(((2 * half + 1) * (2 * half + 1)) as usize);
        for dy in -half..=half {
            for dx in -half..=half {
                values.push(bilinear(img, c.x + dx as f64, c.y + dy as f64));
            }
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        values.iter_mut().for_each(|v| *v -= mean);
        let ss: f64 = values.iter().map(|v| v * v).sum();
        if !ss.is_finite() {
            return None;
        }
        Some(Patch {
            half,
            values,
            norm: ss.sqrt(),
            std: (ss / n).sqrt(),
        })
    }

    /// NCC with the right image's patch centred at `c`; `None` for a flat right patch.
    fn ncc(&self, img: &GrayImage, c: Vector2<f64>) -> Option<f64> {
        let mut k = 0;
        let (mut sr, mut srr, mut slr) = (0.0, 0.0, 0.0);
        for dy in -self.half..=self.half {
            for dx in -self.half..=self.half {
                let r = bilinear(img, c.x + dx as f64, c.y + dy as f64);
                sr += r;
                srr += r * r;
                slr += self.values[k] * r;
                k += 1;
            }
        }
        let n = k as f64;
        let var_r = srr - sr * sr / n;
        if var_r <= 1e-9 || self.norm <= 0.0 {
            return None;
        }
        // Σ l·(r − mean r) = Σ l·r since Σ l = 0.
        Some(slr / (self.norm * var_r.sqrt()))
    }
}
