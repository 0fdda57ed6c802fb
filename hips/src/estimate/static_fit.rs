//! Static HIPS (eq. 1): fit one camera model to (nominal FK point, observed pixel) samples by
//! weighted Levenberg–Marquardt, from a nominal model or from a DLT initial CAHV solution.
//!
//! Deterministic: the samples are put in a canonical order before fitting, so the order they
//! are given in does not change the answer; results are reported in the given order.

use nalgebra::{DMatrix, DVector, Vector2};

use crate::camera::{CameraModel, FitSet, ModelKind, ModelParams, ParamSpec};
use crate::error::{HipsError, Result};
use crate::estimate::dlt::dlt_cahv;
use crate::estimate::normal_lm::solve_normal;
use crate::estimate::problem::{optimum_stats, solve, LmSettings, ParamModel};
use crate::estimate::robust::{OutlierRejection, RobustLoss};
use crate::estimate::sample::{check_geometry, validate_samples, Sample};

/// Options of a static fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    /// Which parameters are fitted (all, extrinsics only — the MER case —, or linear CAHV).
    pub spec: ParamSpec,
    /// Model kind to fit when no starting model is given (the DLT gives CAHV; O = A, R = 0,
    /// E = 0 are added for CAHVOR/CAHVORE).
    pub kind_without_start: ModelKind,
    /// Loss on the residuals (the paper: squared).
    pub loss: RobustLoss,
    /// Outlier rejection by k·MAD after the fit, then refit; `None` keeps every sample.
    pub outliers: Option<OutlierRejection>,
    /// IRLS rounds at most for a robust loss.
    pub max_irls_rounds: usize,
    /// Stopping rules of each LM solve.
    pub lm: LmSettings,
    /// Which Levenberg–Marquardt implementation solves the fit.
    pub solver: Solver,
}

/// The Levenberg–Marquardt implementation of a fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Solver {
    /// The `levenberg-marquardt` crate (minpack's lmder, QR of the whole Jacobian): robust
    /// from far starts. The Static fits use it.
    #[default]
    Minpack,
    /// LM on the n × n normal equations ([`crate::estimate::normal_lm`]): the same optimum,
    /// several times faster per iteration; for warm starts (the On-Line refit).
    NormalEquations,
}

impl Default for FitOptions {
    /// The paper's eq. 1: all CAHVOR parameters including the skew JPL models carry (θ may
    /// differ from −90°), no E, squared loss, no rejection.
    fn default() -> Self {
        Self {
            spec: ParamSpec {
                fit: FitSet::All,
                fit_skew: true,
                fit_e: false,
            },
            kind_without_start: ModelKind::Cahvor,
            loss: RobustLoss::Squared,
            outliers: None,
            max_irls_rounds: 20,
            lm: LmSettings::default(),
            solver: Solver::Minpack,
        }
    }
}

impl FitOptions {
    /// The default options with another fit set.
    pub fn with_fit_set(mut self, fit: FitSet) -> Self {
        self.spec.fit = fit;
        self
    }
}

/// The outcome of a fit.
#[derive(Debug, Clone)]
pub struct FitResult {
    /// The fitted model.
    pub model: CameraModel,
    /// The parameter spec it was fitted with (rebuild the parametrisation with
    /// [`FitResult::params`]).
    pub spec: ParamSpec,
    /// Parameter names of [`ModelParams`] at the fitted model, in covariance order.
    pub param_names: Vec<String>,
    /// σ² (JᵀWJ)⁻¹ over the parameters of `ModelParams::new(&model, spec)` (their units:
    /// m, rad, px, …), σ² from the residuals.
    pub covariance: DMatrix<f64>,
    /// Residual scale σ̂ (px): √(Σ W |r|² / (2N − n)).
    pub sigma_px: f64,
    /// RMS of the residual norms of the used samples (px), unweighted.
    pub rms_px: f64,
    /// Per given sample, predicted − observed pixel (px), in the order given; `None` where
    /// the point does not project with the fitted model.
    pub residuals_px: Vec<Option<Vector2<f64>>>,
    /// Indices (in the order given) of the samples rejected as outliers.
    pub rejected: Vec<usize>,
    /// The IRLS weight factor of each given sample (1 for a squared loss).
    pub robust_weights: Vec<f64>,
    /// Condition number of the column-scaled weighted Jacobian at the optimum.
    pub condition_number: f64,
    /// Number of samples used (weight > 0, not rejected).
    pub used: usize,
    /// Residual evaluations over all LM solves.
    pub evaluations: usize,
}

impl FitResult {
    /// The parametrisation at the fitted model, in which `covariance` is expressed.
    pub fn params(&self) -> Result<ModelParams> {
        ModelParams::new(&self.model, self.spec)
    }

    /// Parameter standard deviations (√diag of the covariance), in `param_names` order.
    pub fn sigmas(&self) -> DVector<f64> {
        self.covariance.diagonal().map(|v| v.max(0.0).sqrt())
    }
}

/// Canonical order of the samples: lexicographic on (point, pixel, weight).
fn canonical_order(samples: &[Sample]) -> Vec<usize> {
    let key = |s: &Sample| {
        [
            s.point[0], s.point[1], s.point[2], s.pixel[0], s.pixel[1], s.weight,
        ]
    };
    let mut idx: Vec<usize> = (0..samples.len()).collect();
    idx.sort_by(|&a, &b| {
        let (ka, kb) = (key(&samples[a]), key(&samples[b]));
        ka.iter()
            .zip(kb.iter())
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    idx
}

/// A CAHV model extended to `kind`: O = A, R = 0, E = 0 (no distortion).
pub fn extend_cahv(cahv: &CameraModel, kind: ModelKind) -> Result<CameraModel> {
    let m = match kind {
        ModelKind::Cahv => CameraModel::cahv(cahv.c, cahv.a, cahv.h, cahv.v)?,
        ModelKind::Cahvor => CameraModel::cahvor(
            cahv.c,
            cahv.a,
            cahv.h,
            cahv.v,
            cahv.a,
            nalgebra::Vector3::zeros(),
        )?,
        ModelKind::Cahvore { linearity } => CameraModel::cahvore(
            cahv.c,
            cahv.a,
            cahv.h,
            cahv.v,
            cahv.a,
            nalgebra::Vector3::zeros(),
            nalgebra::Vector3::zeros(),
            linearity,
        )?,
    };
    Ok(match cahv.image_size {
        Some([w, h]) => m.with_image_size(w, h),
        None => m,
    })
}

/// The initial model when there is no nominal one: the DLT CAHV of the samples, refined as a
/// linear (distortion-free) model, then extended to `kind`.
pub fn initial_model(samples: &[Sample], kind: ModelKind, lm: &LmSettings) -> Result<CameraModel> {
    let cahv = dlt_cahv(samples)?;
    let spec = ParamSpec {
        fit: FitSet::Linear,
        fit_skew: true,
        fit_e: false,
    };
    let params = ModelParams::new(&cahv, spec)?;
    let weights: Vec<f64> = samples.iter().map(|s| s.weight).collect();
    let refined = match solve(
        params,
        samples,
        &weights,
        lm,
        "linear refinement of the DLT",
    ) {
        Ok((p, _)) => p.model(),
        Err(_) => cahv,
    };
    extend_cahv(&refined, kind)
}

/// Fit a camera model to the samples (eq. 1), starting from `start` or, when `None`, from
/// [`initial_model`]. See [`FitOptions`] for robust loss and outlier rejection.
///
/// Errors: NaN/inf in a sample ([`HipsError::NotFinite`]); too few samples, points on a line
/// (or a plane when intrinsics are fitted), points that do not project with the starting
/// model, a rank-deficient problem ([`HipsError::DegenerateData`]); a failed solve
/// ([`HipsError::FitFailed`]).
pub fn static_fit(
    samples: &[Sample],
    start: Option<&CameraModel>,
    options: &FitOptions,
) -> Result<FitResult> {
    validate_samples(samples)?;
    options.loss.validate()?;
    if let Some(o) = &options.outliers {
        o.validate()?;
    }
    let order = canonical_order(samples);
    let sorted: Vec<Sample> = order.iter().map(|&i| samples[i]).collect();

    let start_model = match start {
        Some(m) => m.clone(),
        None => initial_model(&sorted, options.kind_without_start, &options.lm)?,
    };
    let mut params = ModelParams::new(&start_model, options.spec)?;
    check_geometry(
        &sorted,
        params.param_count(),
        !matches!(options.spec.fit, FitSet::Extrinsics),
    )?;

    let n = sorted.len();
    let base: Vec<f64> = sorted.iter().map(|s| s.weight).collect();
    let start_model = params.model();
    for (k, &orig) in order.iter().enumerate() {
        if base[k] > 0.0 {
            if let Err(e) = start_model.project(&sorted[k].point) {
                let p = sorted[k].point;
                return Err(HipsError::DegenerateData {
                    reason: format!(
                        "sample {orig} at ({:.4}, {:.4}, {:.4}) m does not project with the \
                         starting model (behind the camera or outside its field): {e}",
                        p[0], p[1], p[2]
                    ),
                });
            }
        }
    }
    let mut active = vec![true; n];
    let mut robust = vec![1.0; n];
    if options.loss != RobustLoss::Squared {
        // IRLS starts from the starting model's residuals, so gross errors never get full
        // weight.
        for (i, s) in sorted.iter().enumerate() {
            if let Ok((q, _)) = params.project_with_param_jacobian(&s.point) {
                robust[i] = options.loss.irls_weight((q - s.pixel).norm());
            }
        }
    }
    let mut evaluations = 0;
    let rounds = options.outliers.map(|o| o.max_rounds).unwrap_or(0);
    let irls_rounds = match options.loss {
        RobustLoss::Squared => 1,
        _ => options.max_irls_rounds.max(1),
    };
    for round in 0..=rounds {
        for _ in 0..irls_rounds {
            let w: Vec<f64> = (0..n)
                .map(|i| if active[i] { base[i] * robust[i] } else { 0.0 })
                .collect();
            let (p, outcome) = match options.solver {
                Solver::Minpack => solve(params, &sorted, &w, &options.lm, "static fit")?,
                Solver::NormalEquations => {
                    solve_normal(params, &sorted, &w, &options.lm, "static fit")?
                }
            };
            params = p;
            evaluations += outcome.evaluations;
            if options.loss == RobustLoss::Squared {
                break;
            }
            let mut change: f64 = 0.0;
            for (i, s) in sorted.iter().enumerate() {
                if let Ok((q, _)) = params.project_with_param_jacobian(&s.point) {
                    let nw = options.loss.irls_weight((q - s.pixel).norm());
                    change = change.max((nw - robust[i]).abs());
                    robust[i] = nw;
                }
            }
            if change < 1e-9 {
                break;
            }
        }
        let Some(rej) = options.outliers else { break };
        if round == rounds {
            break;
        }
        let used: Vec<usize> = (0..n).filter(|&i| active[i] && base[i] > 0.0).collect();
        let norms: Vec<f64> = used
            .iter()
            .map(|&i| {
                params
                    .project_with_param_jacobian(&sorted[i].point)
                    .map(|(q, _)| (q - sorted[i].pixel).norm())
                    .unwrap_or(f64::INFINITY)
            })
            .collect();
        let out = rej.outliers(&norms);
        if out.is_empty() {
            break;
        }
        for k in out {
            active[used[k]] = false;
        }
        check_geometry(
            &(0..n)
                .filter(|&i| active[i])
                .map(|i| sorted[i])
                .collect::<Vec<_>>(),
            params.param_count(),
            !matches!(options.spec.fit, FitSet::Extrinsics),
        )?;
    }

    let model = params.model();
    let at_opt = ModelParams::new(&model, options.spec)?;
    let w: Vec<f64> = (0..n)
        .map(|i| if active[i] { base[i] * robust[i] } else { 0.0 })
        .collect();
    let stats = optimum_stats(&at_opt, &sorted, &w)?;

    let mut residuals_px = vec![None; n];
    let mut rejected = Vec::new();
    let mut robust_weights = vec![1.0; n];
    let mut sum2 = 0.0;
    let mut used = 0;
    for (k, &orig) in order.iter().enumerate() {
        let r = model
            .project(&sorted[k].point)
            .ok()
            .map(|q| q - sorted[k].pixel);
        residuals_px[orig] = r;
        robust_weights[orig] = robust[k];
        if !active[k] {
            rejected.push(orig);
        } else if base[k] > 0.0 {
            if let Some(r) = r {
                sum2 += r.norm_squared();
                used += 1;
            }
        }
    }
    rejected.sort_unstable();
    if used == 0 {
        return Err(HipsError::DegenerateData {
            reason: "no sample left after outlier rejection".into(),
        });
    }
    Ok(FitResult {
        param_names: at_opt.param_names(),
        model,
        spec: options.spec,
        covariance: stats.covariance,
        sigma_px: stats.sigma_px,
        rms_px: (sum2 / used as f64).sqrt(),
        residuals_px,
        rejected,
        robust_weights,
        condition_number: stats.condition_number,
        used,
        evaluations,
    })
}
