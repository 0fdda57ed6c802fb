//! Predicted uncertainty of a triangulated 3-D target (`camera-models.md` §9, last bullet):
//! the cameras' parameter covariance and the pixel noise propagated to a 3×3 covariance,
//!
//! Σ_P = G Σc Gᵀ + (Jᵀ W J)⁻¹,  W = I/σ_q²,  G = −(JᵀWJ)⁻¹ JᵀW ∂π/∂θc,
//!
//! with J = [∂π₀/∂P; ∂π₁/∂P] (4×3) and ∂π/∂θc block-diagonal over the two cameras' fitted
//! parameters (their fits are independent, so Σc is block-diagonal too); and of a placement
//! after a bundle fit, where the cameras' and the corrected chain's errors are correlated
//! ([`predict_placement_uncertainty`]).

use nalgebra::{DMatrix, Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::ModelParams;
use crate::error::{HipsError, Result};
use crate::estimate::{BundleResult, FitResult};

/// A 3-D target's predicted covariance and the positioning precision it implies.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TargetUncertainty {
    /// Total covariance of the target (world frame, m²).
    pub covariance_m2: Matrix3<f64>,
    /// The part from the camera models' parameter covariance, G Σc Gᵀ (m²).
    pub model_covariance_m2: Matrix3<f64>,
    /// The part from the target's pixel noise, σ_q²(JᵀJ)⁻¹ (m²).
    pub pixel_covariance_m2: Matrix3<f64>,
    /// √trace Σ_P: the RSS standard deviation of the target position (mm).
    pub precision_rss_mm: f64,
    /// 3σ along the most uncertain axis: 3·√λ_max(Σ_P) (mm).
    pub largest_axis_3sigma_mm: f64,
}

impl TargetUncertainty {
    /// From a covariance split into its model and pixel parts (m²).
    pub fn from_parts(model_m2: Matrix3<f64>, pixel_m2: Matrix3<f64>) -> Self {
        let cov = model_m2 + pixel_m2;
        let sym = (cov + cov.transpose()) * 0.5;
        let lmax = sym
            .symmetric_eigen()
            .eigenvalues
            .iter()
            .fold(0.0f64, |a, e| a.max(*e));
        Self {
            covariance_m2: sym,
            model_covariance_m2: model_m2,
            pixel_covariance_m2: pixel_m2,
            precision_rss_mm: sym.trace().max(0.0).sqrt() * 1e3,
            largest_axis_3sigma_mm: 3.0 * lmax.max(0.0).sqrt() * 1e3,
        }
    }
}

/// Refuse a target pixel noise that is not a finite σ ≥ 0 (px).
fn check_pixel_sigma(target_pixel_sigma_px: f64) -> Result<()> {
    if !target_pixel_sigma_px.is_finite() || target_pixel_sigma_px < 0.0 {
        return Err(HipsError::InvalidSetting {
            what: "target pixel sigma (px)".into(),
            reason: format!("{target_pixel_sigma_px} must be finite and ≥ 0"),
        });
    }
    Ok(())
}

/// How the triangulation of `point` (world, m) from `fits` (left, right) responds to errors:
/// `(JᵀJ)⁻¹` (3×3, m²/px², J = ∂(pixels)/∂point) and G = −(JᵀJ)⁻¹ Jᵀ ∂π/∂θc (3 × both
/// cameras' parameter counts, the columns of `fits[0]` first): the point's error for the
/// cameras' parameter errors δθc is G δθc. With W = I/σ² the weights cancel in G.
fn triangulation_sensitivity(
    point: &Vector3<f64>,
    fits: [&FitResult; 2],
) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    let params = [fits[0].params()?, fits[1].params()?];
    for (k, (fit, p)) in fits.iter().zip(&params).enumerate() {
        if p.len() != fit.covariance.nrows() {
            return Err(HipsError::InvalidModel {
                reason: format!(
                    "camera {k}: {} parameters but a {}×{} covariance",
                    p.len(),
                    fit.covariance.nrows(),
                    fit.covariance.nrows()
                ),
            });
        }
    }
    triangulation_sensitivity_of(point, [&params[0], &params[1]])
}

/// [`triangulation_sensitivity`] for the cameras' parametrisations `params` (left, right) at
/// their current values: `(JᵀJ)⁻¹` and G, the columns of `params[0]` first. Also what the
/// preplan design ([`crate::preplan_design`]) predicts a placement's error with.
pub(crate) fn triangulation_sensitivity_of(
    point: &Vector3<f64>,
    params: [&ModelParams; 2],
) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    let counts = [params[0].len(), params[1].len()];
    let mut j = DMatrix::<f64>::zeros(4, 3);
    let mut dpi_dtheta = DMatrix::<f64>::zeros(4, counts[0] + counts[1]);
    let mut rows = DMatrix::<f64>::zeros(2, counts[0] + counts[1]);
    for (k, p) in params.iter().enumerate() {
        let col = if k == 0 { 0 } else { counts[0] };
        rows.fill(0.0);
        let (_, jp) = p.project_with_jacobians_into(point, 1.0, &mut rows, 0, col)?;
        for r in 0..2 {
            for c in 0..3 {
                j[(2 * k + r, c)] = jp[(r, c)];
            }
        }
        dpi_dtheta.rows_mut(2 * k, 2).copy_from(&rows);
    }
    let jtj_inv = (j.transpose() * &j)
        .try_inverse()
        .ok_or_else(|| HipsError::DegenerateData {
            reason: format!(
                "the two cameras' rays at ({:.4}, {:.4}, {:.4}) m are parallel: no triangulation",
                point[0], point[1], point[2]
            ),
        })?;
    let g = -(&jtj_inv * j.transpose() * dpi_dtheta);
    Ok((jtj_inv, g))
}

/// The uncertainty from the 3×3 leading blocks of a model covariance and `(JᵀJ)⁻¹` scaled by
/// the target pixels' variance.
fn uncertainty_of(
    model: &DMatrix<f64>,
    jtj_inv: &DMatrix<f64>,
    target_pixel_sigma_px: f64,
) -> TargetUncertainty {
    let pixel = jtj_inv * target_pixel_sigma_px.powi(2);
    let m3 = Matrix3::from_fn(|r, c| model[(r, c)]);
    let p3 = Matrix3::from_fn(|r, c| pixel[(r, c)]);
    TargetUncertainty::from_parts(m3, p3)
}

/// Predict the covariance of the target at `point` (world, m) triangulated from the two
/// fitted models (`fits[0]` left, `fits[1]` right), whose image targets carry iid pixel noise
/// `target_pixel_sigma_px` (0 for a noise-free target, e.g. averaged cues).
pub fn predict_target_uncertainty(
    point: &Vector3<f64>,
    fits: [&FitResult; 2],
    target_pixel_sigma_px: f64,
) -> Result<TargetUncertainty> {
    check_pixel_sigma(target_pixel_sigma_px)?;
    let (jtj_inv, g) = triangulation_sensitivity(point, fits)?;
    let nc = g.ncols();
    let mut sigma_c = DMatrix::<f64>::zeros(nc, nc);
    let mut off = 0;
    for fit in fits {
        let n = fit.covariance.nrows();
        sigma_c
            .view_mut((off, off), (n, n))
            .copy_from(&fit.covariance);
        off += n;
    }
    let model = &g * sigma_c * g.transpose();
    Ok(uncertainty_of(&model, &jtj_inv, target_pixel_sigma_px))
}

/// Predict the covariance of where the tool lands (world, m) when a target at `point`
/// (world, m), triangulated with the models of the bundle fit `bundle`, is reached by the IK of
/// its corrected chain at `joints` (rad). The tool's error is e = G δθc − H δθk: the target's
/// triangulation error from the cameras' parameter errors δθc, less the corrected chain's
/// fiducial error H δθk = (∂FK/∂θk) δθk at `joints`; its covariance is A Σ Aᵀ with A = [G, −H]
/// and Σ the bundle's joint covariance of cameras and corrections
/// ([`BundleResult::covariance`]). Cameras and corrections were fitted to the same
/// observations, so their errors are correlated: a camera pose error the kinematics share moves
/// the target and the tool alike, and cancels. Treating the cameras' blocks alone as
/// independent ([`predict_target_uncertainty`]) overstates a placement's error several times
/// (the demo over 11 grid targets, README). The target pixels carry iid noise
/// `target_pixel_sigma_px` (0 for a noise-free cue). The returned `model_covariance_m2` is
/// A Σ Aᵀ; joint positioning errors of the arm (encoder steps, backlash) are not in it.
pub fn predict_placement_uncertainty(
    point: &Vector3<f64>,
    bundle: &BundleResult,
    joints: &[f64],
    target_pixel_sigma_px: f64,
) -> Result<TargetUncertainty> {
    check_pixel_sigma(target_pixel_sigma_px)?;
    let counts = [
        bundle.fits[0].covariance.nrows(),
        bundle.fits[1].covariance.nrows(),
    ];
    let nc = counts[0] + counts[1];
    let nk = bundle.kinematic_indices.len();
    if bundle.covariance.nrows() != nc + nk || bundle.covariance.ncols() != nc + nk {
        return Err(HipsError::InvalidModel {
            reason: format!(
                "bundle covariance {}×{} for {nc} camera and {nk} kinematic parameters",
                bundle.covariance.nrows(),
                bundle.covariance.ncols()
            ),
        });
    }
    let (jtj_inv, g) = triangulation_sensitivity(point, [&bundle.fits[0], &bundle.fits[1]])?;
    let (_, h) = bundle.chain.fk_param_jacobian(joints)?;
    let mut a = DMatrix::<f64>::zeros(3, nc + nk);
    a.columns_mut(0, nc).copy_from(&g);
    for (c, &i) in bundle.kinematic_indices.iter().enumerate() {
        if i >= h.ncols() {
            return Err(HipsError::InvalidModel {
                reason: format!("kinematic parameter {i} of a chain with {}", h.ncols()),
            });
        }
        for r in 0..3 {
            a[(r, nc + c)] = -h[(r, i)];
        }
    }
    let model = &a * &bundle.covariance * a.transpose();
    Ok(uncertainty_of(&model, &jtj_inv, target_pixel_sigma_px))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn precision_numbers_from_a_diagonal_covariance() {
        let c = Matrix3::from_diagonal(&Vector3::new(1e-6, 4e-6, 0.0));
        let u = TargetUncertainty::from_parts(c, Matrix3::zeros());
        assert!((u.precision_rss_mm - 5f64.sqrt()).abs() < 1e-9);
        assert!((u.largest_axis_3sigma_mm - 6.0).abs() < 1e-9);
    }
}

#[cfg(test)]
mod monte_carlo {
    use super::*;
    use crate::estimate::{static_fit, FitOptions};
    use crate::target::triangulate_pixel;
    use crate::testutil::*;

    #[test]
    fn predicted_sigma_matches_the_observed_spread() {
        let (l, r) = (left_truth(), right_truth());
        let target = Vector3::new(0.56, 0.02, 0.2);
        let px = [l.project(&target).unwrap(), r.project(&target).unwrap()];
        let pts = workspace_points(40, 77);
        let opts = FitOptions::default();
        let mut estimates = Vec::new();
        let mut predicted = Matrix3::zeros();
        let runs = 60;
        for seed in 0..runs {
            let fl = static_fit(&samples(&l, &pts, 0.5, 10 * seed), Some(&l), &opts).unwrap();
            let fr = static_fit(&samples(&r, &pts, 0.5, 10 * seed + 1), Some(&r), &opts).unwrap();
            let p = triangulate_pixel([&fl.model, &fr.model], &px).unwrap();
            let u = predict_target_uncertainty(&p, [&fl, &fr], 0.0).unwrap();
            predicted += u.covariance_m2 / runs as f64;
            estimates.push(p);
        }
        let mean = estimates.iter().fold(Vector3::zeros(), |a, p| a + p) / runs as f64;
        let observed = estimates.iter().fold(Matrix3::zeros(), |a, p| {
            a + (p - mean) * (p - mean).transpose()
        }) / (runs - 1) as f64;
        let ratio = (observed.trace() / predicted.trace()).sqrt();
        eprintln!(
            "target σ observed {:.3} mm, predicted {:.3} mm, ratio {ratio:.3}",
            observed.trace().sqrt() * 1e3,
            predicted.trace().sqrt() * 1e3
        );
        assert!(
            (0.7..1.4).contains(&ratio),
            "observed/predicted σ = {ratio}"
        );
        // The estimates are unbiased to well within their spread.
        assert!((mean - target).norm() < 0.5 * predicted.trace().sqrt());
        // Pixel noise on the target adds to the model part.
        let fl = static_fit(&samples(&l, &pts, 0.5, 5), Some(&l), &opts).unwrap();
        let fr = static_fit(&samples(&r, &pts, 0.5, 6), Some(&r), &opts).unwrap();
        let u0 = predict_target_uncertainty(&target, [&fl, &fr], 0.0).unwrap();
        let u1 = predict_target_uncertainty(&target, [&fl, &fr], 0.5).unwrap();
        assert!(u1.precision_rss_mm > u0.precision_rss_mm);
        assert!(u0.pixel_covariance_m2.norm() == 0.0);
    }
}

#[cfg(test)]
mod placement {
    use super::*;
    use crate::estimate::{bundle_fit, BundleOptions};
    use crate::kinematics::{Chain, PAPER_ARM_TRUTH_LENGTHS_M};
    use crate::target::triangulate_pixel;
    use crate::testutil::{left_truth, noisy_stereo_observations, right_truth};
    use rand_chacha::rand_core::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// The tool's error after a bundle fit, e ≈ T̂ − FK_corrected(q0) for a target at the
    /// truth fiducial of `q0` (the IK then moves by what separates the two), spreads as
    /// predicted over noise draws; the cameras' blocks alone predict more.
    #[test]
    fn predicted_placement_sigma_matches_the_observed_spread() {
        let nominal = Chain::paper_arm();
        let truth = Chain::paper_arm_with_lengths(PAPER_ARM_TRUTH_LENGTHS_M).unwrap();
        let cams = [left_truth(), right_truth()];
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let poses = crate::testutil::visible_poses_from(&mut rng, &truth, 40);
        let q0 = poses[7].clone();
        let p0 = truth.fiducial_position(&q0).unwrap();
        let cue = [cams[0].project(&p0).unwrap(), cams[1].project(&p0).unwrap()];
        let runs = 40;
        let (mut errors, mut predicted, mut camera_only) = (Vec::new(), Matrix3::zeros(), 0.0);
        for _ in 0..runs {
            let obs = noisy_stereo_observations(&truth, &cams, &poses, 0.5, &mut rng);
            let b = bundle_fit(
                &nominal,
                &obs,
                [&cams[0], &cams[1]],
                &BundleOptions::default(),
            )
            .unwrap();
            let t = triangulate_pixel([&b.models[0], &b.models[1]], &cue).unwrap();
            errors.push(t - b.chain.fiducial_position(&q0).unwrap());
            let u = predict_placement_uncertainty(&t, &b, &q0, 0.0).unwrap();
            predicted += u.covariance_m2 / runs as f64;
            camera_only += predict_target_uncertainty(&t, [&b.fits[0], &b.fits[1]], 0.0)
                .unwrap()
                .precision_rss_mm
                / runs as f64;
        }
        let observed: f64 = errors.iter().map(|e| e.norm_squared()).sum::<f64>() / runs as f64;
        let ratio = (observed / predicted.trace()).sqrt();
        eprintln!(
            "placement RMS observed {:.3} mm, predicted {:.3} mm (cameras alone {camera_only:.3})",
            observed.sqrt() * 1e3,
            predicted.trace().sqrt() * 1e3
        );
        assert!((0.7..1.4).contains(&ratio), "observed/predicted = {ratio}");
        assert!(camera_only > predicted.trace().sqrt() * 1e3);
    }
}
