//! The weighted least-squares problem of eq. 1 / eq. 2 for one camera, solved by the
//! `levenberg-marquardt` crate with analytic Jacobians, and the statistics at its optimum.
//!
//! Residual of sample i: r_i = √W_i · (π(P_i; x) − q_i) (px), Jacobian √W_i · ∂π/∂x.
//! The parametrisation is anything that implements [`ParamModel`]; the camera's minimal
//! parametrisation [`crate::camera::ModelParams`] is the one used by the fits.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt, TerminationReason};
use nalgebra::{storage::Owned, DMatrix, DVector, Dyn, Vector2, Vector3};

use crate::error::{HipsError, Result};
use crate::estimate::sample::Sample;

/// A model with a parameter vector x and the pixel Jacobian ∂q/∂x.
pub trait ParamModel {
    /// Number of parameters.
    fn param_count(&self) -> usize;
    /// Parameter names, in vector order (for error messages and reports).
    fn param_names(&self) -> Vec<String>;
    /// The current parameter vector.
    fn param_values(&self) -> DVector<f64>;
    /// Set the parameter vector (errors for values outside the parametrisation's domain).
    fn set_param_values(&mut self, x: &DVector<f64>) -> Result<()>;
    /// Pixel (px) of a world point (m) and ∂q/∂x (2 × param_count).
    fn project_with_param_jacobian(&self, p: &Vector3<f64>)
        -> Result<(Vector2<f64>, DMatrix<f64>)>;
    /// Pixel (px) of a world point (m), writing `scale · ∂q/∂x` into rows `row`, `row + 1` of
    /// `jac` (param_count columns). The default allocates; implementations override it to
    /// keep the fits' inner loop free of allocation.
    fn write_param_jacobian(
        &self,
        p: &Vector3<f64>,
        scale: f64,
        jac: &mut DMatrix<f64>,
        row: usize,
    ) -> Result<Vector2<f64>> {
        let (q, jq) = self.project_with_param_jacobian(p)?;
        jac.view_mut((row, 0), (2, jq.ncols()))
            .zip_apply(&jq, |a, b| *a = scale * b);
        Ok(q)
    }
    /// Pixels (px) of many world points (m) at the current values, without Jacobians.
    fn project_points(&self, points: &[Vector3<f64>]) -> Vec<Result<Vector2<f64>>> {
        points
            .iter()
            .map(|p| self.project_with_param_jacobian(p).map(|(q, _)| q))
            .collect()
    }
}

/// Residual (px) given to a sample whose point does not project at a trial step: large, so
/// the trust region rejects the step.
const NO_PROJECTION_PENALTY_PX: f64 = 1e6;

/// Stopping rules of the Levenberg–Marquardt solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmSettings {
    /// Relative reduction of the cost below which it stops (ftol).
    pub ftol: f64,
    /// Relative step size below which it stops (xtol).
    pub xtol: f64,
    /// Cosine between residual and Jacobian columns below which it stops (gtol).
    pub gtol: f64,
    /// Evaluations at most: patience · (n + 1).
    pub patience: usize,
}

impl Default for LmSettings {
    fn default() -> Self {
        Self {
            ftol: 1e-12,
            xtol: 1e-12,
            gtol: 1e-12,
            patience: 100,
        }
    }
}

/// The LM problem: a parametrised model, samples and their effective weights.
struct CameraProblem<'a, P: ParamModel> {
    model: P,
    samples: &'a [Sample],
    points: Vec<Vector3<f64>>,
    sqrt_w: Vec<f64>,
    x: DVector<f64>,
    valid: bool,
}

impl<P: ParamModel> LeastSquaresProblem<f64, Dyn, Dyn> for CameraProblem<'_, P> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.x = x.clone();
        self.valid = self.model.set_param_values(x).is_ok();
    }

    fn params(&self) -> DVector<f64> {
        self.x.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let mut r = DVector::zeros(2 * self.samples.len());
        let projected = if self.valid {
            self.model.project_points(&self.points)
        } else {
            Vec::new()
        };
        for (i, s) in self.samples.iter().enumerate() {
            let w = self.sqrt_w[i];
            if w == 0.0 {
                continue;
            }
            match projected.get(i) {
                Some(Ok(q)) => {
                    r[2 * i] = w * (q[0] - s.pixel[0]);
                    r[2 * i + 1] = w * (q[1] - s.pixel[1]);
                }
                _ => {
                    r[2 * i] = w * NO_PROJECTION_PENALTY_PX;
                    r[2 * i + 1] = w * NO_PROJECTION_PENALTY_PX;
                }
            }
        }
        Some(r)
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let n = self.model.param_count();
        let mut j = DMatrix::zeros(2 * self.samples.len(), n);
        if !self.valid {
            return Some(j);
        }
        for (i, s) in self.samples.iter().enumerate() {
            let w = self.sqrt_w[i];
            if w == 0.0 {
                continue;
            }
            // A point that does not project keeps zero rows (its residual is the penalty).
            let _ = self.model.write_param_jacobian(&s.point, w, &mut j, 2 * i);
        }
        Some(j)
    }
}

/// How a solve ended.
#[derive(Debug, Clone, PartialEq)]
pub struct LmOutcome {
    /// Residual evaluations used.
    pub evaluations: usize,
    /// The crate's termination reason, as text.
    pub termination: String,
    /// ½ Σ W |r|² at the end (px²).
    pub cost: f64,
}

/// Pixel residuals (predicted − observed, px) of every sample under `model`. Errors name the first sample that does not project.
pub fn residuals_px<P: ParamModel>(model: &P, samples: &[Sample]) -> Result<Vec<Vector2<f64>>> {
    samples
        .iter()
        .enumerate()
        .map(|(i, s)| match model.project_with_param_jacobian(&s.point) {
            Ok((q, _)) => Ok(q - s.pixel),
            Err(e) => Err(HipsError::DegenerateData {
                reason: format!(
                    "sample {i} at ({:.4}, {:.4}, {:.4}) m does not project with the model: {e}",
                    s.point[0], s.point[1], s.point[2]
                ),
            }),
        })
        .collect()
}

/// One weight per sample, or an error naming the fit (`what`).
pub(crate) fn check_weight_count(samples: &[Sample], weights: &[f64], what: &str) -> Result<()> {
    if weights.len() != samples.len() {
        return Err(HipsError::InvalidSetting {
            what: format!("{what} weights"),
            reason: format!("{} weights for {} samples", weights.len(), samples.len()),
        });
    }
    Ok(())
}

/// Minimise Σ w_i |π(P_i; x) − q_i|² from the model's current values. `weights[i]` is the
/// effective weight of sample i (0 = unused). The samples with weight > 0 must all project
/// at the start (checked, naming the sample); `what` names the fit in errors.
pub fn solve<P: ParamModel>(
    model: P,
    samples: &[Sample],
    weights: &[f64],
    settings: &LmSettings,
    what: &str,
) -> Result<(P, LmOutcome)> {
    check_weight_count(samples, weights, what)?;
    let points: Vec<Vector3<f64>> = samples.iter().map(|s| s.point).collect();
    let start = model.project_points(&points);
    for (i, s) in samples.iter().enumerate() {
        if weights[i] > 0.0 {
            if let Some(Err(e)) = start.get(i) {
                return Err(HipsError::DegenerateData {
                    reason: format!(
                        "{what}: sample {i} at ({:.4}, {:.4}, {:.4}) m does not project with \
                         the starting model (behind the camera or outside its field): {e}",
                        s.point[0], s.point[1], s.point[2]
                    ),
                });
            }
        }
    }
    let x = model.param_values();
    let problem = CameraProblem {
        model,
        samples,
        points,
        sqrt_w: weights.iter().map(|w| w.max(0.0).sqrt()).collect(),
        x: x.clone(),
        valid: true,
    };
    let lm = LevenbergMarquardt::new()
        .with_ftol(settings.ftol)
        .with_xtol(settings.xtol)
        .with_gtol(settings.gtol)
        .with_patience(settings.patience.max(1));
    let (mut problem, report) = lm.minimize(problem);
    let ok = report.termination.was_successful()
        || matches!(
            report.termination,
            TerminationReason::LostPatience | TerminationReason::NoImprovementPossible(_)
        );
    if !ok {
        return Err(HipsError::FitFailed {
            what: what.to_string(),
            reason: format!("Levenberg–Marquardt stopped: {:?}", report.termination),
        });
    }
    // The problem holds the last accepted parameters; make sure the model is there.
    let x_final = problem.x.clone();
    problem.model.set_param_values(&x_final)?;
    let outcome = LmOutcome {
        evaluations: report.number_of_evaluations,
        termination: format!("{:?}", report.termination),
        cost: report.objective_function,
    };
    Ok((problem.model, outcome))
}

/// Statistics of a least-squares optimum.
#[derive(Debug, Clone, PartialEq)]
pub struct OptimumStats {
    /// σ² (JᵀWJ)⁻¹: parameter covariance, σ² from the weighted residuals.
    pub covariance: DMatrix<f64>,
    /// σ̂ (px): √(Σ w |r|² / (2N − n)) over the samples with weight > 0.
    pub sigma_px: f64,
    /// Condition number of √W·J with its columns scaled to unit norm (unit-free).
    pub condition_number: f64,
}

/// Relative singular value (of the column-scaled Jacobian) below which a problem is rank
/// deficient.
pub const RANK_TOLERANCE: f64 = 1e-10;

/// Covariance, residual scale and conditioning at the model's current values.
/// A rank-deficient problem is [`HipsError::DegenerateData`] naming the parameter most
/// involved in the undetermined direction.
pub fn optimum_stats<P: ParamModel>(
    model: &P,
    samples: &[Sample],
    weights: &[f64],
) -> Result<OptimumStats> {
    let n = model.param_count();
    let used: Vec<usize> = (0..samples.len()).filter(|&i| weights[i] > 0.0).collect();
    let mut j = DMatrix::zeros(2 * used.len(), n);
    let mut ssr = 0.0;
    for (row, &i) in used.iter().enumerate() {
        let s = &samples[i];
        let q = model.write_param_jacobian(&s.point, weights[i].sqrt(), &mut j, 2 * row)?;
        ssr += weights[i] * (q - s.pixel).norm_squared();
    }
    let dof = 2 * used.len() as i64 - n as i64;
    if dof <= 0 {
        return Err(HipsError::DegenerateData {
            reason: format!(
                "{} samples give {} residuals for {n} parameters: no residual degrees of freedom",
                used.len(),
                2 * used.len()
            ),
        });
    }
    // Column scaling for a unit-free condition number and a stable inverse.
    let scale: Vec<f64> = (0..n)
        .map(|c| {
            let s = j.column(c).norm();
            if s > 0.0 {
                s
            } else {
                1.0
            }
        })
        .collect();
    let mut js = j.clone();
    for (c, s) in scale.iter().enumerate() {
        js.column_mut(c).scale_mut(1.0 / s);
    }
    // The singular values and right vectors of Js are those of its n × n R factor: a QR of
    // the 2N × n matrix and an SVD of R cost far less than an SVD of Js.
    let svd = js.qr().r().svd(false, true);
    let v_t = svd.v_t.ok_or_else(|| HipsError::FitFailed {
        what: "covariance".into(),
        reason: "SVD did not return V".into(),
    })?;
    let sv = &svd.singular_values;
    let smax = sv.iter().fold(0.0f64, |a, s| a.max(*s));
    let (imin, smin) =
        sv.iter().enumerate().fold(
            (0, f64::INFINITY),
            |a, (i, s)| if *s < a.1 { (i, *s) } else { a },
        );
    if smax <= 0.0 || smin <= RANK_TOLERANCE * smax || !smin.is_finite() {
        let names = model.param_names();
        let dir = v_t.row(imin);
        let (worst, _) =
            dir.iter().enumerate().fold(
                (0, 0.0f64),
                |a, (i, x)| if x.abs() > a.1 { (i, x.abs()) } else { a },
            );
        let name = names
            .get(worst)
            .cloned()
            .unwrap_or_else(|| format!("x[{worst}]"));
        return Err(HipsError::DegenerateData {
            reason: format!(
                "the samples do not determine the parameters: scaled Jacobian singular values \
                 {smin:.3e} / {smax:.3e}; the undetermined direction is mostly `{name}`"
            ),
        });
    }
    let sigma2 = ssr / dof as f64;
    // (JsᵀJs)⁻¹ = V S⁻² Vᵀ, then undo the column scaling.
    let mut scaled_vt = v_t.clone();
    for (k, mut row) in scaled_vt.row_iter_mut().enumerate() {
        row /= sv[k] * sv[k];
    }
    let mut cov = v_t.transpose() * scaled_vt;
    for r in 0..n {
        for c in 0..n {
            cov[(r, c)] *= sigma2 / (scale[r] * scale[c]);
        }
    }
    Ok(OptimumStats {
        covariance: cov,
        sigma_px: sigma2.sqrt(),
        condition_number: smax / smin,
    })
}
