//! Beyond the paper: a joint ("bundle") fit of kinematic corrections (link translations,
//! joint zero offsets) together with both cameras' models, from stereo observations of the
//! end-effector fiducial. Kept separate from [`crate::estimate::static_fit()`] so the methods can
//! be compared on the same data.
//!
//! Residual of camera k at observation i: π_k(P(q_i; δ); x_k) − q_ik (px), with P the
//! fiducial by the chain corrected by δ (world frame, m). For a tag whose corners the chain
//! knows ([`Chain::fiducial_corners`]) and the detector gave, each corner adds its residual
//! the same way ([`crate::estimate::tag_corners`]): the rows of all centres come first, then
//! the corners'. Jacobian blocks: ∂π_k/∂x_k from the
//! camera parametrisation and ∂π_k/∂P · ∂P/∂δ from `Chain::fk_param_jacobian`.
//!
//! Gauge: the cameras' poses are free, so kinematic corrections that move every fiducial
//! position rigidly (e.g. the base joint's translation) or scale them all (all link lengths
//! together) cannot be seen. The fit keeps only kinematic parameters that are identifiable
//! with the cameras' parameters: chosen in the order given by a rank test on the
//! column-scaled Jacobian at the start ([`KinematicSelection::Auto`]), or given explicitly.

use nalgebra::{DMatrix, DVector, Matrix2x3, Vector2, Vector3};

use crate::camera::{CameraModel, ModelParams, ParamSpec};
use crate::error::{HipsError, Result};
use crate::estimate::corrections::{Corrections, DroppedCorrection};
use crate::estimate::normal_lm::{minimise_normal, NormalProblem, StartError};
use crate::estimate::observation::Observation;
use crate::estimate::problem::LmSettings;
use crate::estimate::rank::scaled_condition;
use crate::estimate::static_fit::FitResult;
use crate::estimate::tag_corners::{corner_rows, match_corners, CornerFit, CornerMatch};
use crate::kinematics::{Chain, Perturbation};

/// Which kinematic parameters (indices into `Chain::param_names()`) the bundle fit corrects.
#[derive(Debug, Clone, PartialEq)]
pub enum KinematicSelection {
    /// Every parameter that adds rank, tested in chain order.
    Auto,
    /// Candidates tested in this order; those that add rank are kept.
    Candidates(Vec<usize>),
    /// Exactly these (a rank-deficient choice is an error naming the parameter).
    Exactly(Vec<usize>),
}

/// Options of the bundle fit.
#[derive(Debug, Clone, PartialEq)]
pub struct BundleOptions {
    /// Camera parameters fitted (as in the static fit).
    pub spec: ParamSpec,
    /// Kinematic parameters to estimate.
    pub kinematics: KinematicSelection,
    /// Relative singular value under which a column does not add rank.
    pub rank_tolerance: f64,
    /// LM stopping rules.
    pub lm: LmSettings,
    /// Fit a tag's corners too, where the chain has them and the detector gave them (they
    /// show the flange's orientation).
    pub tag_corners: bool,
}

impl BundleOptions {
    /// The default options with the candidates of `corrections` for `chain`, tried in that
    /// order (those that add no rank are dropped). Errors naming an unknown parameter.
    pub fn with_corrections(chain: &Chain, corrections: &Corrections) -> Result<Self> {
        Ok(Self {
            kinematics: KinematicSelection::Candidates(corrections.candidates(chain)?),
            ..Self::default()
        })
    }
}

impl Default for BundleOptions {
    fn default() -> Self {
        Self {
            spec: crate::estimate::FitOptions::default().spec,
            kinematics: KinematicSelection::Auto,
            rank_tolerance: 1e-6,
            lm: LmSettings::default(),
            tag_corners: true,
        }
    }
}

/// The outcome of a bundle fit.
#[derive(Debug, Clone)]
pub struct BundleResult {
    /// Fitted models `[left, right]`.
    pub models: [CameraModel; 2],
    /// The corrected chain.
    pub chain: Chain,
    /// The kinematic correction (added to the nominal chain).
    pub perturbation: Perturbation,
    /// Indices of the estimated kinematic parameters (into `Chain::param_names()`).
    pub kinematic_indices: Vec<usize>,
    /// Their names.
    pub kinematic_names: Vec<String>,
    /// RMS residual per camera (px).
    pub rms_px: [f64; 2],
    /// Residual scale σ̂ (px) over all residuals.
    pub sigma_px: f64,
    /// Standard deviations of the estimated kinematic parameters (m or rad).
    pub kinematic_sigmas: Vec<f64>,
    /// The joint covariance of all estimated parameters, σ̂²(JᵀJ)⁻¹: the left camera's (in the
    /// order of `fits[0].param_names`), the right camera's, then the kinematic corrections (in
    /// the order of `kinematic_indices`; m or rad). What a placement's predicted precision
    /// needs ([`crate::uncertainty::predict_placement_uncertainty`]): camera and kinematic errors
    /// are correlated.
    pub covariance: DMatrix<f64>,
    /// Condition number of the column-scaled Jacobian at the optimum.
    pub condition_number: f64,
    /// Corrections asked for but not estimated, with the reason.
    pub dropped: Vec<DroppedCorrection>,
    /// How the tag's corners were used (views fitted and unmatched, their RMS residual).
    pub corners: CornerFit,
    /// Each camera's part of the fit as a [`FitResult`]: its model, its marginal block of the
    /// joint covariance (cameras and corrections together), its residuals in observation
    /// order (observations it saw). What [`crate::uncertainty`] predicts from.
    pub fits: [FitResult; 2],
}

struct BundleProblem<'a> {
    chain: &'a Chain,
    obs: &'a [Observation],
    cams: [ModelParams; 2],
    models: [CameraModel; 2],
    kin_idx: Vec<usize>,
    n_cam: [usize; 2],
    x: DVector<f64>,
    corners: CornerMatch,
}

const PENALTY_PX: f64 = 1e6;

impl BundleProblem<'_> {
    fn n(&self) -> usize {
        self.n_cam[0] + self.n_cam[1] + self.kin_idx.len()
    }

    fn rows(&self) -> usize {
        2 * self
            .obs
            .iter()
            .map(|o| o.pixels.iter().filter(|p| p.is_some()).count())
            .sum::<usize>()
            + corner_rows(&self.corners)
    }

    fn perturbation(&self, x: &DVector<f64>) -> Result<Perturbation> {
        let mut full = DVector::zeros(self.chain.param_count());
        let off = self.n_cam[0] + self.n_cam[1];
        for (k, &i) in self.kin_idx.iter().enumerate() {
            full[i] = x[off + k];
        }
        Perturbation::from_vector(self.chain.dof(), &full)
    }

    fn apply(&mut self, x: &DVector<f64>) -> Result<()> {
        let (n0, n1) = (self.n_cam[0], self.n_cam[1]);
        self.cams[0].set_values(&x.rows(0, n0).into_owned())?;
        self.cams[1].set_values(&x.rows(n0, n1).into_owned())?;
        self.models = [self.cams[0].model(), self.cams[1].model()];
        Ok(())
    }

    /// Residuals and (optionally) the Jacobian at the current values. One projection per
    /// camera and observation gives the pixel, its camera-parameter block (written in place)
    /// and ∂q/∂P for the kinematic columns; without the Jacobian only FK and projection run.
    fn evaluate(&self, want_jacobian: bool) -> Result<(DVector<f64>, DMatrix<f64>)> {
        let m = self.rows();
        let n = self.n();
        let mut r = DVector::zeros(m);
        let mut j = DMatrix::zeros(if want_jacobian { m } else { 0 }, n);
        let chain = self.chain.with_perturbation(&self.perturbation(&self.x)?)?;
        let mut row = 0;
        for o in self.obs {
            let (p, jk) = if want_jacobian {
                let (p, jk) = chain.fk_param_jacobian(&o.joints)?;
                (p, Some(jk))
            } else {
                (chain.fiducial_position(&o.joints)?, None)
            };
            for cam in 0..2 {
                let Some(q) = o.pixels[cam] else { continue };
                self.point_rows(cam, &p, jk.as_ref(), &q, row, &mut r, &mut j);
                row += 2;
            }
        }
        self.evaluate_corners(&chain, want_jacobian, row, &mut r, &mut j)?;
        Ok((r, j))
    }

    /// The corners' rows from `row` on (see [`Self::evaluate`]).
    fn evaluate_corners(
        &self,
        chain: &Chain,
        want_jacobian: bool,
        mut row: usize,
        r: &mut DVector<f64>,
        j: &mut DMatrix<f64>,
    ) -> Result<()> {
        let Some(flange) = chain.fiducial_corners() else {
            return Ok(());
        };
        for (o, matched) in self.obs.iter().zip(&self.corners) {
            if matched.iter().all(Option::is_none) {
                continue;
            }
            let pose = chain.pose(&o.joints)?;
            for c in 0..4 {
                let (p, jk) = if want_jacobian {
                    let (p, jk) = chain.point_param_jacobian_at(&pose, &flange[c]);
                    (p, Some(jk))
                } else {
                    (pose.point(&flange[c]), None)
                };
                for (cam, (order, detected)) in matched.iter().zip(&o.corners).enumerate() {
                    let (Some(order), Some(detected)) = (order, detected) else {
                        continue;
                    };
                    self.point_rows(cam, &p, jk.as_ref(), &detected[order[c]], row, r, j);
                    row += 2;
                }
            }
        }
        Ok(())
    }

    /// The residual of world point `p` (m) observed at `observed` (px) in camera `cam` into rows
    /// `row`, `row + 1`; with `jk` (∂P/∂δ, 3 × parameters) also its Jacobian: the camera block
    /// in place and the kinematic columns through ∂q/∂P.
    #[allow(clippy::too_many_arguments)]
    fn point_rows(
        &self,
        cam: usize,
        p: &Vector3<f64>,
        jk: Option<&nalgebra::Matrix3xX<f64>>,
        observed: &Vector2<f64>,
        row: usize,
        r: &mut DVector<f64>,
        j: &mut DMatrix<f64>,
    ) {
        let col = if cam == 0 { 0 } else { self.n_cam[0] };
        let koff = self.n_cam[0] + self.n_cam[1];
        let projected = match jk {
            Some(jk) => self.cams[cam]
                .project_with_jacobians_into(p, 1.0, j, row, col)
                .map(|(pred, jp)| {
                    self.write_kinematic_columns(j, row, koff, &jp, jk);
                    pred
                }),
            None => self.models[cam].project(p),
        };
        write_residual(r, row, projected.ok(), observed);
    }

    /// ∂q/∂δ = ∂q/∂P · ∂P/∂δ of the estimated corrections into rows `row`, `row + 1`.
    fn write_kinematic_columns(
        &self,
        j: &mut DMatrix<f64>,
        row: usize,
        koff: usize,
        jp: &Matrix2x3<f64>,
        jk: &nalgebra::Matrix3xX<f64>,
    ) {
        for (k, &i) in self.kin_idx.iter().enumerate() {
            let d = jp * jk.column(i);
            j[(row, koff + k)] = d[0];
            j[(row + 1, koff + k)] = d[1];
        }
    }
}

impl NormalProblem for BundleProblem<'_> {
    fn param_count(&self) -> usize {
        self.n()
    }

    fn residual_count(&self) -> usize {
        self.rows()
    }

    fn values(&self) -> DVector<f64> {
        self.x.clone()
    }

    fn set_values(&mut self, x: &DVector<f64>) -> Result<()> {
        self.x = x.clone();
        self.apply(x)
    }

    /// A fiducial that does not project costs [`PENALTY_PX`] per coordinate (the step is
    /// rejected).
    fn cost(&self) -> Option<f64> {
        self.evaluate(false)
            .ok()
            .map(|(r, _)| 0.5 * r.norm_squared())
    }

    fn linearise(&self, j: &mut DMatrix<f64>, r: &mut DVector<f64>) -> Result<()> {
        let (rr, jj) = self.evaluate(true)?;
        r.copy_from(&rr);
        j.copy_from(&jj);
        Ok(())
    }
}

/// Predicted minus observed pixel into rows `row`, `row + 1`; a point that does not project
/// costs [`PENALTY_PX`] per coordinate.
fn write_residual(
    r: &mut DVector<f64>,
    row: usize,
    predicted: Option<Vector2<f64>>,
    q: &Vector2<f64>,
) {
    match predicted {
        Some(pred) => {
            r[row] = pred[0] - q[0];
            r[row + 1] = pred[1] - q[1];
        }
        None => {
            r[row] = PENALTY_PX;
            r[row + 1] = PENALTY_PX;
        }
    }
}

/// The camera values followed by `n` zeros (the kinematic corrections' start).
fn padded(x0: &[f64], n: usize) -> DVector<f64> {
    let mut v = x0.to_vec();
    v.resize(x0.len() + n, 0.0);
    DVector::from_vec(v)
}

fn check_observations(chain: &Chain, observations: &[Observation]) -> Result<()> {
    for (i, o) in observations.iter().enumerate() {
        chain.check_joint_vector(&o.joints, &format!("observation {i} joints"))?;
        o.validate(i)?;
    }
    Ok(())
}

/// Joint fit of both cameras and the identifiable kinematic corrections to stereo
/// observations (joints read back, fiducial pixels per camera), starting from `start` models
/// and the nominal `chain` (corrections at zero). Candidates that add no rank are dropped
/// (listed with the reason in [`BundleResult::dropped`]). Errors: non-finite data, fewer
/// residuals than parameters, a rank-deficient explicit selection
/// ([`HipsError::DegenerateData`]).
pub fn bundle_fit(
    chain: &Chain,
    observations: &[Observation],
    start: [&CameraModel; 2],
    options: &BundleOptions,
) -> Result<BundleResult> {
    let (kin_idx, dropped) = select_corrections(chain, observations, start, options)?;
    let zero = DVector::zeros(kin_idx.len());
    solve(chain, observations, start, kin_idx, &zero, dropped, options)
}

/// The warm-started refit of the On-Line approach: the kinematic corrections of `previous`
/// (same selection, their values as the start) and the `start` models (normally
/// `previous.models`), refitted to `observations` (e.g. the previous ones plus the newest).
/// No rank selection is repeated; the normal matrix at the optimum must still be regular.
pub fn bundle_refit(
    chain: &Chain,
    observations: &[Observation],
    start: [&CameraModel; 2],
    previous: &BundleResult,
    options: &BundleOptions,
) -> Result<BundleResult> {
    check_observations(chain, observations)?;
    if previous.perturbation.dof() != chain.dof() {
        return Err(HipsError::JointCount {
            what: "bundle refit: the previous corrections".into(),
            expected: chain.dof(),
            got: previous.perturbation.dof(),
        });
    }
    let full = previous.perturbation.to_vector();
    let kin0 = DVector::from_iterator(
        previous.kinematic_indices.len(),
        previous.kinematic_indices.iter().map(|&i| full[i]),
    );
    solve(
        chain,
        observations,
        start,
        previous.kinematic_indices.clone(),
        &kin0,
        previous.dropped.clone(),
        options,
    )
}

/// LM from `start` models and the corrections `kin0` of the parameters `kin_idx`.
fn solve(
    chain: &Chain,
    observations: &[Observation],
    start: [&CameraModel; 2],
    kin_idx: Vec<usize>,
    kin0: &DVector<f64>,
    dropped: Vec<DroppedCorrection>,
    options: &BundleOptions,
) -> Result<BundleResult> {
    let names = chain.param_names();
    let cams = [
        ModelParams::new(start[0], options.spec)?,
        ModelParams::new(start[1], options.spec)?,
    ];
    let n_cam = [cams[0].len(), cams[1].len()];
    let cam_cols = n_cam[0] + n_cam[1];
    let mut x0: Vec<f64> = cams[0].values().iter().copied().collect();
    x0.extend(cams[1].values().iter());
    x0.extend(kin0.iter());
    let models = [cams[0].model(), cams[1].model()];
    let mut start_correction = DVector::zeros(chain.param_count());
    for (k, &i) in kin_idx.iter().enumerate() {
        start_correction[i] = kin0[k];
    }
    let start_chain =
        chain.with_perturbation(&Perturbation::from_vector(chain.dof(), &start_correction)?)?;
    let corners = match_corners(&start_chain, &models, observations, options.tag_corners);
    let problem = BundleProblem {
        chain,
        obs: observations,
        cams,
        models,
        kin_idx: kin_idx.clone(),
        n_cam,
        x: DVector::from_vec(x0),
        corners,
    };
    let n = cam_cols + kin_idx.len();
    let m = problem.rows();
    if m <= n {
        return Err(HipsError::DegenerateData {
            reason: format!("bundle fit: {m} residuals for {n} parameters"),
        });
    }
    // Normal-equations LM (`normal_lm`): the refit starts next to the optimum, and the n × n
    // Cholesky is a fraction of the QR of the whole m × n Jacobian (`cargo bench -p hips
    // --bench bundle`).
    let mut problem = problem;
    let outcome = minimise_normal(&mut problem, &options.lm).map_err(|e| match e {
        StartError::Linearise(e) => HipsError::FitFailed {
            what: "bundle fit".into(),
            reason: format!("not defined at the start: {e}"),
        },
        StartError::Other(e) => e,
    })?;
    let x = problem.x.clone();
    problem.apply(&x)?;
    let pert = problem.perturbation(&x)?;
    // Re-express the cameras in the parametrisation at the optimum (where a static fit's
    // covariance lives) before the covariance is taken.
    let fitted = [problem.models[0].clone(), problem.models[1].clone()];
    problem.cams = [
        ModelParams::new(&fitted[0], options.spec)?,
        ModelParams::new(&fitted[1], options.spec)?,
    ];
    let mut xo: Vec<f64> = problem.cams[0].values().iter().copied().collect();
    xo.extend(problem.cams[1].values().iter());
    xo.extend(x.rows(cam_cols, kin_idx.len()).iter());
    problem.x = DVector::from_vec(xo);
    let (r, j) = problem.evaluate(true)?;
    let corrected = chain.with_perturbation(&pert)?;
    // Per-camera residuals, RMS.
    let mut residuals: [Vec<Option<Vector2<f64>>>; 2] = [Vec::new(), Vec::new()];
    let mut row = 0;
    for o in observations {
        for (cam, res) in residuals.iter_mut().enumerate() {
            if o.pixels[cam].is_some() {
                res.push(Some(Vector2::new(r[row], r[row + 1])));
                row += 2;
            }
        }
    }
    let corners = CornerFit::of(
        &problem.corners,
        observations,
        chain.fiducial_corners().is_some() && options.tag_corners,
        &r.as_slice()[row..],
    );
    let rms = |v: &[Option<Vector2<f64>>]| {
        let s: f64 = v.iter().flatten().map(|e| e.norm_squared()).sum();
        (s / v.len().max(1) as f64).sqrt()
    };
    let sigma2 = r.norm_squared() / (m - n) as f64;
    let jtj = j.transpose() * &j;
    let condition_number = scaled_condition(&jtj);
    let cov = jtj.try_inverse().ok_or_else(|| HipsError::DegenerateData {
        reason: "bundle fit: singular normal matrix at the optimum".into(),
    })? * sigma2;
    let kinematic_sigmas = (0..kin_idx.len())
        .map(|k| cov[(cam_cols + k, cam_cols + k)].max(0.0).sqrt())
        .collect();
    let off = [0, n_cam[0]];
    let fits: Vec<FitResult> = (0..2)
        .map(|k| {
            let used = residuals[k].len();
            FitResult {
                model: fitted[k].clone(),
                spec: options.spec,
                param_names: problem.cams[k].names(),
                covariance: cov
                    .view((off[k], off[k]), (n_cam[k], n_cam[k]))
                    .into_owned(),
                sigma_px: sigma2.sqrt(),
                rms_px: rms(&residuals[k]),
                residuals_px: residuals[k].clone(),
                rejected: Vec::new(),
                robust_weights: vec![1.0; used],
                condition_number,
                used,
                evaluations: outcome.evaluations,
            }
        })
        .collect();
    let rms_px = [fits[0].rms_px, fits[1].rms_px];
    Ok(BundleResult {
        models: fitted,
        chain: corrected,
        perturbation: pert,
        kinematic_names: kin_idx.iter().map(|&i| names[i].clone()).collect(),
        kinematic_indices: kin_idx,
        dropped,
        rms_px,
        sigma_px: sigma2.sqrt(),
        kinematic_sigmas,
        covariance: cov,
        condition_number,
        corners,
        fits: [fits[0].clone(), fits[1].clone()],
    })
}

#[path = "bundle_start.rs"]
mod start;
use start::select_corrections;
pub(crate) use start::start_jacobian;

#[cfg(test)]
#[path = "bundle_tests.rs"]
mod tests;
