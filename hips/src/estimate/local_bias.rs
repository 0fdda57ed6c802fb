//! The local camera correction of the bundle estimator: what the kinematic model gets wrong
//! near the target, absorbed by the cameras the way HIPS intends.
//!
//! The bundle fit ([`crate::estimate::bundle`]) weights every sample alike. When the arm has
//! errors the corrections cannot express (tilted axes, lateral offsets, sag, gear error), its
//! global compromise leaves a residual that is systematic near the target: the newest
//! transition samples all sit on the same side of the prediction. The paper's eq. 2 absorbs
//! such an error by weighting the newest samples up (W_j = j) in a camera-only refit; doing
//! that to the bundle would throw away the preplan's information where the kinematic model
//! is right (every sample with the same weight is what lets the bundle beat eq. 2).
//!
//! So the bundle is left as it is and the local error is measured on top of it: the
//! W_j = j weighted mean b_k of the transition residuals (predicted − observed, px) of each
//! camera k, with the corrected chain and the bundle's models. Under the hypothesis that the
//! kinematic model is right, b_k is noise with covariance s² ΣW²/(ΣW)² per axis, s² the
//! weighted scatter of the same residuals about their means (the detection noise; the
//! bundle's σ̂ would hold the model error as well). The correction applied is the
//! positive-part James–Stein shrinkage of the stacked b = (b_left, b_right):
//!
//! b̃ = max(0, 1 − c / χ²) · b,   χ² = Σ_k |b_k|² (ΣW)² / (s² ΣW²),
//!
//! with c = [`SHRINK_C`]: an unbiased model keeps nearly no correction (χ² ≈ number of
//! components), a model error several times the noise is absorbed almost whole.
//!
//! A constant pixel shift of a CAHV(OR)(E) model is exact in its linear core: u = (P−C)·H /
//! (P−C)·A, so H′ = H − b_u A gives u′ = u − b_u (and V likewise), distortion unchanged. The
//! shifted models are what the loop triangulates with; the bundle's own models stay the warm
//! start of the next refit.

use std::fmt;
use std::str::FromStr;

use nalgebra::Vector2;

use crate::camera::CameraModel;
use crate::error::{HipsError, Result};
use crate::estimate::observation::Observation;
use crate::kinematics::Chain;

/// The shrinkage constant c of the factor max(0, 1 − c/χ²) (dimensionless). The classic
/// James–Stein p − 2 for p = 4 components would be 2; 8 (χ²₄ exceeds it with 9 % probability)
/// leaves an unbiased model nearly uncorrected: on the paper study (seeds 1–5) 4 gave
/// `online` 0.751 mm mean and 8 gave 0.743 mm (0.744 without the correction), on the
/// `unmodelled` study 1.24 and 1.30 mm (2.07 without), `docs/estimation.md`.
pub const SHRINK_C: f64 = 8.0;

/// Below this much weight in the local scatter (ΣW − ΣW²/ΣW summed over coordinates) the
/// noise comes from the bundle's σ̂ instead.
const MIN_NOISE_WEIGHT: f64 = 4.0;

/// Whether the bundle estimator corrects its cameras locally.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LocalCorrection {
    /// The bundle's models as fitted (every sample weighted alike).
    Off,
    /// The bundle's models shifted by the shrunk local bias of the transition residuals (see
    /// the module docs). The default.
    #[default]
    Shrunk,
}

impl LocalCorrection {
    /// The name in settings: `off` or `shrunk`.
    pub fn name(self) -> &'static str {
        match self {
            LocalCorrection::Off => "off",
            LocalCorrection::Shrunk => "shrunk",
        }
    }
}

impl fmt::Display for LocalCorrection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for LocalCorrection {
    type Err = HipsError;

    /// `off` or `shrunk`.
    fn from_str(text: &str) -> Result<Self> {
        match text.trim() {
            "off" => Ok(LocalCorrection::Off),
            "shrunk" => Ok(LocalCorrection::Shrunk),
            other => Err(HipsError::InvalidSetting {
                what: format!("local correction `{other}`"),
                reason: "expected off or shrunk".into(),
            }),
        }
    }
}

/// The local bias of both cameras and the part of it applied.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LocalBias {
    /// The W_j = j weighted mean residual (predicted − observed, px) of each camera over the
    /// transition samples; zero for a camera with none.
    pub estimated_px: [Vector2<f64>; 2],
    /// χ² of the estimate against the no-model-error hypothesis (dimensionless).
    pub chi2: f64,
    /// The noise per coordinate (px) χ² was taken against: the local scatter, or the bundle's
    /// σ̂ for the first few samples.
    pub noise_px: f64,
    /// Components in χ² (2 per camera with samples).
    pub components: usize,
    /// The shrinkage factor max(0, 1 − c/χ²) in [0, 1].
    pub factor: f64,
}

impl LocalBias {
    /// The shift applied to camera k (px): `factor · estimated_px[k]`.
    pub fn applied_px(&self, k: usize) -> Vector2<f64> {
        self.estimated_px[k] * self.factor
    }
}

/// The local bias of `models` (with the corrected `chain`) over the `transition`
/// observations in order (W_j = j, j = 1… per camera over the samples it saw), tested against
/// the noise of the residuals' own scatter (or `sigma_px`, px per coordinate, > 0, while
/// there are too few). A sample whose fiducial does not project is skipped.
pub fn local_bias(
    chain: &Chain,
    models: [&CameraModel; 2],
    transition: &[Observation],
    sigma_px: f64,
) -> Result<LocalBias> {
    if !(sigma_px.is_finite() && sigma_px > 0.0) {
        return Err(HipsError::InvalidSetting {
            what: "local bias".into(),
            reason: format!("residual scale {sigma_px} px is not > 0"),
        });
    }
    let mut out = LocalBias::default();
    // Per camera: weighted mean, and the weighted scatter about it (local noise).
    let mut parts = Vec::new();
    for (k, model) in models.iter().enumerate() {
        let mut rs = Vec::new();
        for o in transition {
            let Some(q) = o.pixels[k] else { continue };
            let p = chain.fiducial_position(&o.joints)?;
            let Ok(pred) = model.project(&p) else {
                continue;
            };
            rs.push(pred - q);
        }
        if rs.is_empty() {
            continue;
        }
        let (mut sw, mut sw2, mut sum) = (0.0, 0.0, Vector2::zeros());
        for (i, r) in rs.iter().enumerate() {
            let w = (i + 1) as f64;
            sw += w;
            sw2 += w * w;
            sum += r * w;
        }
        let b = sum / sw;
        let scatter: f64 = rs
            .iter()
            .enumerate()
            .map(|(i, r)| (i + 1) as f64 * (r - b).norm_squared())
            .sum();
        out.estimated_px[k] = b;
        parts.push((b, sw, sw2, scatter));
    }
    // Local noise per coordinate: the weighted scatter of both cameras' residuals about their
    // means (each coordinate's weight ΣW less the ΣW²/ΣW the mean takes). The bundle's σ̂
    // holds the model error too (1.7 px against 0.5 px of noise on the `unmodelled` study),
    // so it is only the fall-back for the first few samples.
    let (mut num, mut den) = (0.0, 0.0);
    for (_, sw, sw2, scatter) in &parts {
        num += scatter;
        den += 2.0 * (sw - sw2 / sw);
    }
    let var = if den >= MIN_NOISE_WEIGHT {
        num / den
    } else {
        sigma_px * sigma_px
    }
    .max(1e-12);
    out.noise_px = var.sqrt();
    for (b, sw, sw2, _) in &parts {
        out.chi2 += b.norm_squared() * sw * sw / (var * sw2);
        out.components += 2;
    }
    out.factor = if out.chi2 > 0.0 {
        (1.0 - SHRINK_C / out.chi2).max(0.0)
    } else {
        0.0
    };
    Ok(out)
}

/// `model` with every pixel shifted by `−bias_px` (a model that predicted `bias_px` too much
/// then predicts right): H′ = H − b_u A, V′ = V − b_v A.
pub fn shifted(model: &CameraModel, bias_px: &Vector2<f64>) -> CameraModel {
    let mut m = model.clone();
    m.h = model.h - model.a * bias_px[0];
    m.v = model.v - model.a * bias_px[1];
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::left_truth;
    use nalgebra::Vector3;

    #[test]
    fn a_shift_moves_every_pixel_by_the_bias() {
        let m = left_truth();
        let b = Vector2::new(1.5, -0.75);
        let s = shifted(&m, &b);
        for p in [
            Vector3::new(0.6, 0.0, 0.2),
            Vector3::new(0.5, 0.15, 0.35),
            Vector3::new(0.7, -0.2, 0.1),
        ] {
            let d = m.project(&p).unwrap() - s.project(&p).unwrap();
            assert!((d - b).norm() < 1e-9, "{d:?}");
        }
    }

    fn observations(chain: &Chain, cams: &[CameraModel; 2], off: Vector2<f64>) -> Vec<Observation> {
        (0..20)
            .map(|i| {
                let x = i as f64;
                let q = vec![0.1, 0.3 + 0.005 * x, 1.0 - 0.004 * x, 0.2];
                let p = chain.fiducial_position(&q).unwrap();
                // ±0.5 px alternating noise, plus a constant offset of the observed pixel.
                let n = Vector2::new(0.5, -0.5) * if i % 2 == 0 { 1.0 } else { -1.0 };
                Observation::stereo(
                    q,
                    cams[0].project(&p).unwrap() + off + n,
                    cams[1].project(&p).unwrap() + off - n,
                )
            })
            .collect()
    }

    #[test]
    fn a_systematic_offset_is_absorbed_and_noise_is_not() {
        let chain = Chain::paper_arm();
        let cams = [left_truth(), left_truth()];
        // Observed 2 px right of and 1 px below the prediction: the bias is −(2, 1).
        let off = Vector2::new(2.0, 1.0);
        let b = local_bias(
            &chain,
            [&cams[0], &cams[1]],
            &observations(&chain, &cams, off),
            0.5,
        )
        .unwrap();
        assert_eq!(b.components, 4);
        assert!(b.factor > 0.95, "{b:?}");
        for (k, cam) in cams.iter().enumerate() {
            assert!((b.estimated_px[k] + off).norm() < 0.1, "{b:?}");
            let s = shifted(cam, &b.applied_px(k));
            let p = chain.fiducial_position(&[0.1, 0.35, 0.96, 0.2]).unwrap();
            let truth = cam.project(&p).unwrap() + off;
            assert!((s.project(&p).unwrap() - truth).norm() < 0.15);
        }
        // Noise alone: shrunk to nothing.
        let z = local_bias(
            &chain,
            [&cams[0], &cams[1]],
            &observations(&chain, &cams, Vector2::zeros()),
            0.5,
        )
        .unwrap();
        assert_eq!(z.factor, 0.0, "{z:?}");
        assert!(local_bias(&chain, [&cams[0], &cams[1]], &[], 0.0).is_err());
        let none = local_bias(&chain, [&cams[0], &cams[1]], &[], 0.5).unwrap();
        assert_eq!((none.components, none.factor), (0, 0.0));
    }
}
