//! Beyond the paper: a joint ("bundle") fit of kinematic corrections (link translations,
//! joint zero offsets) together with both cameras' models, from stereo observations of the
//! end-effector fiducial. Kept separate from [`crate::estimate::static_fit`] so the methods can
//! be compared on the same data.
//!
//! Residual of camera k at observation i: π_k(P(q_i; δ); x_k) − q_ik (px), with P the
//! fiducial by the chain corrected by δ (world frame, m). Jacobian blocks: ∂π_k/∂x_k from the
//! camera parametrisation and ∂π_k/∂P · ∂P/∂δ from `Chain::fk_param_jacobian`.
//!
//! Gauge: the cameras' poses are free, so kinematic corrections that move every fiducial
//! position rigidly (e.g. the base joint's translation) or scale them all (all link lengths
//! together) cannot be seen. The fit keeps only kinematic parameters that are identifiable
//! with the cameras' parameters: chosen in the order given by a rank test on the
//! column-scaled Jacobian at the start ([`KinematicSelection::Auto`]), or given explicitly.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{storage::Owned, DMatrix, DVector, Dyn, Vector2};

use crate::camera::{CameraModel, ModelParams, ParamSpec};
use crate::error::{HipsError, Result};
use crate::estimate::problem::LmSettings;
use crate::hips_loop::Observation;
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
}

impl Default for BundleOptions {
    fn default() -> Self {
        Self {
            spec: crate::estimate::FitOptions::default().spec,
            kinematics: KinematicSelection::Auto,
            rank_tolerance: 1e-6,
            lm: LmSettings::default(),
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
    /// Condition number of the column-scaled Jacobian at the optimum.
    pub condition_number: f64,
}

struct BundleProblem<'a> {
    chain: &'a Chain,
    obs: &'a [Observation],
    cams: [ModelParams; 2],
    models: [CameraModel; 2],
    kin_idx: Vec<usize>,
    n_cam: [usize; 2],
    x: DVector<f64>,
    valid: bool,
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

    /// Residuals and (optionally) the Jacobian at the current values.
    fn evaluate(&self, want_jacobian: bool) -> Result<(DVector<f64>, DMatrix<f64>)> {
        let m = self.rows();
        let n = self.n();
        let mut r = DVector::zeros(m);
        let mut j = DMatrix::zeros(if want_jacobian { m } else { 0 }, n);
        let chain = self.chain.with_perturbation(&self.perturbation(&self.x)?)?;
        let off = [0, self.n_cam[0]];
        let koff = self.n_cam[0] + self.n_cam[1];
        let mut row = 0;
        for o in self.obs {
            let (p, jk) = chain.fk_param_jacobian(&o.joints)?;
            for cam in 0..2 {
                let Some(q) = o.pixels[cam] else { continue };
                match (
                    self.cams[cam].project_with_jacobian(&p),
                    self.models[cam].project_with_jacobian(&p),
                ) {
                    (Ok((pred, jx)), Ok((_, jp))) => {
                        r[row] = pred[0] - q[0];
                        r[row + 1] = pred[1] - q[1];
                        if want_jacobian {
                            for c in 0..self.n_cam[cam] {
                                j[(row, off[cam] + c)] = jx[(0, c)];
                                j[(row + 1, off[cam] + c)] = jx[(1, c)];
                            }
                            let jpk = jp * &jk;
                            for (k, &i) in self.kin_idx.iter().enumerate() {
                                j[(row, koff + k)] = jpk[(0, i)];
                                j[(row + 1, koff + k)] = jpk[(1, i)];
                            }
                        }
                    }
                    _ => {
                        r[row] = PENALTY_PX;
                        r[row + 1] = PENALTY_PX;
                    }
                }
                row += 2;
            }
        }
        Ok((r, j))
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for BundleProblem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.x = x.clone();
        self.valid = self.apply(x).is_ok();
    }

    fn params(&self) -> DVector<f64> {
        self.x.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        if !self.valid {
            return Some(DVector::from_element(self.rows(), PENALTY_PX));
        }
        match self.evaluate(false) {
            Ok((r, _)) => Some(r),
            Err(_) => Some(DVector::from_element(self.rows(), PENALTY_PX)),
        }
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        if !self.valid {
            return Some(DMatrix::zeros(self.rows(), self.n()));
        }
        match self.evaluate(true) {
            Ok((_, j)) => Some(j),
            Err(_) => Some(DMatrix::zeros(self.rows(), self.n())),
        }
    }
}

/// The camera values followed by `n` zeros (the kinematic corrections' start).
fn padded(x0: &[f64], n: usize) -> DVector<f64> {
    let mut v = x0.to_vec();
    v.resize(x0.len() + n, 0.0);
    DVector::from_vec(v)
}

/// Column-scaled singular values (min, max) and the V row of the weakest direction.
fn scaled_svd(j: &DMatrix<f64>) -> (f64, f64, DVector<f64>) {
    let mut js = j.clone();
    for mut c in js.column_iter_mut() {
        let s = c.norm();
        if s > 0.0 {
            c /= s;
        }
    }
    let svd = js.svd(false, true);
    let sv = svd.singular_values;
    let (mut imin, mut smin, mut smax) = (0, f64::INFINITY, 0.0f64);
    for (i, s) in sv.iter().enumerate() {
        if *s < smin {
            smin = *s;
            imin = i;
        }
        smax = smax.max(*s);
    }
    let dir = svd
        .v_t
        .map(|v| v.row(imin).transpose())
        .unwrap_or_else(|| DVector::zeros(j.ncols()));
    (smin, smax, dir)
}

/// Joint fit of both cameras and the identifiable kinematic corrections to stereo
/// observations (joints read back, fiducial pixels per camera), starting from `start` models
/// and the nominal `chain`. Errors: non-finite data, fewer residuals than parameters, a
/// rank-deficient explicit selection ([`HipsError::DegenerateData`]).
pub fn bundle_fit(
    chain: &Chain,
    observations: &[Observation],
    start: [&CameraModel; 2],
    options: &BundleOptions,
) -> Result<BundleResult> {
    for (i, o) in observations.iter().enumerate() {
        chain.check_joint_vector(&o.joints, &format!("observation {i} joints"))?;
        for (k, q) in o.pixels.iter().enumerate() {
            if let Some(q) = q {
                if let Some((c, x)) = q.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                    return Err(HipsError::NotFinite {
                        what: format!("observation {i} camera {k} pixel[{c}]"),
                        value: *x,
                    });
                }
            }
        }
    }
    let cams = [
        ModelParams::new(start[0], options.spec)?,
        ModelParams::new(start[1], options.spec)?,
    ];
    let n_cam = [cams[0].len(), cams[1].len()];
    let models = [cams[0].model(), cams[1].model()];
    let mut x0: Vec<f64> = cams[0].values().iter().copied().collect();
    x0.extend(cams[1].values().iter());
    let n_kin = chain.param_count();
    let mut problem = BundleProblem {
        chain,
        obs: observations,
        cams,
        models,
        kin_idx: (0..n_kin).collect(),
        n_cam,
        x: padded(&x0, n_kin),
        valid: true,
    };
    let (_, j_all) = problem.evaluate(true)?;
    let names = chain.param_names();
    let cam_cols = n_cam[0] + n_cam[1];
    // Rank selection of the kinematic columns.
    let candidates: Vec<usize> = match &options.kinematics {
        KinematicSelection::Auto => (0..n_kin).collect(),
        KinematicSelection::Candidates(c) | KinematicSelection::Exactly(c) => c.clone(),
    };
    if let Some(&bad) = candidates.iter().find(|&&i| i >= n_kin) {
        return Err(HipsError::InvalidSetting {
            what: "bundle kinematic parameter index".into(),
            reason: format!("{bad} ≥ {n_kin} parameters of chain `{}`", chain.name()),
        });
    }
    let mut cols: Vec<usize> = (0..cam_cols).collect();
    let base = j_all.select_columns(&cols);
    let (smin, smax, dir) = scaled_svd(&base);
    if smin <= options.rank_tolerance * smax {
        let worst = dir.iamax();
        return Err(HipsError::DegenerateData {
            reason: format!(
                "bundle fit: the cameras' parameters alone are not determined (scaled singular \
                 values {smin:.3e} / {smax:.3e}, column {worst})"
            ),
        });
    }
    let mut kin_idx = Vec::new();
    for &i in &candidates {
        cols.push(cam_cols + i);
        let (smin, smax, _) = scaled_svd(&j_all.select_columns(&cols));
        if smin > options.rank_tolerance * smax {
            kin_idx.push(i);
        } else {
            cols.pop();
            if matches!(options.kinematics, KinematicSelection::Exactly(_)) {
                return Err(HipsError::DegenerateData {
                    reason: format!(
                        "bundle fit: kinematic parameter `{}` is not identifiable with the \
                         cameras' parameters and the others chosen",
                        names[i]
                    ),
                });
            }
        }
    }
    let n = cam_cols + kin_idx.len();
    let m = problem.rows();
    if m <= n {
        return Err(HipsError::DegenerateData {
            reason: format!("bundle fit: {m} residuals for {n} parameters"),
        });
    }
    problem.kin_idx = kin_idx.clone();
    problem.x = padded(&x0, kin_idx.len());
    let lm = LevenbergMarquardt::new()
        .with_ftol(options.lm.ftol)
        .with_xtol(options.lm.xtol)
        .with_gtol(options.lm.gtol)
        .with_patience(options.lm.patience.max(1));
    let (mut problem, report) = lm.minimize(problem);
    if !(report.termination.was_successful()
        || matches!(
            report.termination,
            levenberg_marquardt::TerminationReason::LostPatience
                | levenberg_marquardt::TerminationReason::NoImprovementPossible(_)
        ))
    {
        return Err(HipsError::FitFailed {
            what: "bundle fit".into(),
            reason: format!("{:?}", report.termination),
        });
    }
    let x = problem.x.clone();
    problem.apply(&x)?;
    let (r, j) = problem.evaluate(true)?;
    let pert = problem.perturbation(&x)?;
    let corrected = chain.with_perturbation(&pert)?;
    // Per-camera RMS.
    let mut sums = [0.0; 2];
    let mut counts = [0usize; 2];
    let mut row = 0;
    for o in observations {
        for cam in 0..2 {
            if o.pixels[cam].is_some() {
                sums[cam] += Vector2::new(r[row], r[row + 1]).norm_squared();
                counts[cam] += 1;
                row += 2;
            }
        }
    }
    let sigma2 = r.norm_squared() / (m - n) as f64;
    let (smin, smax, _) = scaled_svd(&j);
    let jtj = j.transpose() * &j;
    let cov = jtj.try_inverse().ok_or_else(|| HipsError::DegenerateData {
        reason: "bundle fit: singular normal matrix at the optimum".into(),
    })? * sigma2;
    let kinematic_sigmas = (0..kin_idx.len())
        .map(|k| cov[(cam_cols + k, cam_cols + k)].max(0.0).sqrt())
        .collect();
    Ok(BundleResult {
        models: [problem.models[0].clone(), problem.models[1].clone()],
        chain: corrected,
        perturbation: pert,
        kinematic_names: kin_idx.iter().map(|&i| names[i].clone()).collect(),
        kinematic_indices: kin_idx,
        rms_px: [
            (sums[0] / counts[0].max(1) as f64).sqrt(),
            (sums[1] / counts[1].max(1) as f64).sqrt(),
        ],
        sigma_px: sigma2.sqrt(),
        kinematic_sigmas,
        condition_number: smax / smin,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::{static_fit, FitOptions, Sample};
    use crate::kinematics::PAPER_ARM_TRUTH_LENGTHS_M;
    use crate::testutil::{inside, left_truth, right_truth};
    use rand::Rng;
    use rand_chacha::rand_core::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Random paper-arm poses whose true fiducial both true cameras see.
    fn visible_poses(truth: &Chain, n: usize, seed: u64) -> Vec<Vec<f64>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let cams = [left_truth(), right_truth()];
        let mut out = Vec::new();
        while out.len() < n {
            let q = vec![
                rng.gen_range(-0.5..0.5),
                rng.gen_range(-0.3..0.8),
                rng.gen_range(-1.2..1.2),
                rng.gen_range(-1.0..1.0),
            ];
            let p = truth.fiducial_position(&q).unwrap();
            if cams
                .iter()
                .all(|m| m.project(&p).map(|x| inside(&x)).unwrap_or(false))
            {
                out.push(q);
            }
        }
        out
    }

    fn observe(truth: &Chain, poses: &[Vec<f64>]) -> Vec<Observation> {
        let cams = [left_truth(), right_truth()];
        poses
            .iter()
            .map(|q| {
                let p = truth.fiducial_position(q).unwrap();
                Observation {
                    joints: q.clone(),
                    pixels: [cams[0].project(&p).ok(), cams[1].project(&p).ok()],
                    misses: [None, None],
                }
            })
            .collect()
    }

    #[test]
    fn bundle_fit_explains_link_length_errors_that_static_fit_cannot() {
        let nominal = Chain::paper_arm();
        let truth = Chain::paper_arm_with_lengths(PAPER_ARM_TRUTH_LENGTHS_M).unwrap();
        let obs = observe(&truth, &visible_poses(&truth, 40, 3));
        let (l, r) = (left_truth(), right_truth());
        let b = bundle_fit(&nominal, &obs, [&l, &r], &BundleOptions::default()).unwrap();
        assert!(b.rms_px[0] < 1e-6 && b.rms_px[1] < 1e-6, "{:?}", b.rms_px);
        // Gauge directions (the base translation and yaw offset) are not estimated.
        assert!(!b.kinematic_names.iter().any(|n| n == "yaw.origin.x"));
        assert!(!b.kinematic_names.iter().any(|n| n == "yaw.zero_offset"));
        assert!(!b.kinematic_names.is_empty());
        // Held-out poses: corrected chain + fitted models predict the true pixels.
        let held = observe(&truth, &visible_poses(&truth, 10, 4));
        for o in &held {
            let p = b.chain.fiducial_position(&o.joints).unwrap();
            for k in 0..2 {
                let q = b.models[k].project(&p).unwrap();
                assert!((q - o.pixels[k].unwrap()).norm() < 1e-5);
            }
        }
        // The static fit of the same data, on nominal FK, cannot absorb the error.
        let samples: Vec<Sample> = obs
            .iter()
            .map(|o| {
                Sample::new(
                    nominal.fiducial_position(&o.joints).unwrap(),
                    o.pixels[0].unwrap(),
                )
            })
            .collect();
        let s = static_fit(&samples, Some(&l), &FitOptions::default()).unwrap();
        assert!(
            s.rms_px > 100.0 * b.rms_px[0].max(1e-9),
            "static {} px",
            s.rms_px
        );
        // An explicit, unidentifiable choice is refused with its name.
        let e = bundle_fit(
            &nominal,
            &obs,
            [&l, &r],
            &BundleOptions {
                kinematics: KinematicSelection::Exactly(vec![0]),
                ..BundleOptions::default()
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("yaw.origin.x"), "{e}");
    }
}
