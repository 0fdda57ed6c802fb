//! The methods compared by the study: the paper's three, what a rig runs, and improvements
//! under their own names, all on the same data budget (40 preplan + 20 transition samples).
//! Each is a configuration of the HIPS loop a rig runs: a calibration (the nominal models, the
//! Static fit's, or the bundle's with its corrected chain), then `hips move --static`'s
//! placement ([`plan_target_move`] + [`execute_target_move`]) or `hips move`'s On-Line approach
//! ([`hips::hips_loop::HipsLoop::approach`]) with an estimator and weights.

use hips::camera::CameraModel;
use hips::chain_kinematics::ChainKinematics;
use hips::estimate::{EstimatorKind, LocalCorrection, TransitionWeights, WeightPolicy};
use hips::hardware::{Arm, FiducialTracker, StereoCamera};
use hips::hips_loop::{ApproachReport, HipsLoop};
use hips::target::{StereoPixel, Target};
use hips::target_move::{execute_target_move, plan_target_move, MoveMode};

use crate::error::StudyError;

/// One positioning method. JSON names: `standard`, `static` (what `hips calibrate` + `hips
/// move --static` do on a rig), `static_paper` (eq. 1), `online` (what `hips move` does on a
/// rig by default: the bundle estimator), `online_paper` (eq. 2, W_j = j), and further
/// variants under their own names.
#[derive(Debug, Clone, PartialEq)]
pub enum Method {
    /// Triangulate with the nominal cameras, nominal IK.
    Standard,
    /// A rig's Static move after `hips calibrate`: the preplan's bundle fit (both cameras and
    /// the kinematic corrections), triangulate with its models, IK of the corrected chain.
    Static,
    /// The paper's Static HIPS: triangulate with the eq. 1 models, nominal IK.
    StaticPaper,
    /// A rig's default On-Line move: the bundle estimator (`hips::estimate::BundleEstimator`),
    /// cameras and kinematic corrections refitted warm at every one of the 20 steps from the
    /// same 40 + 20 samples, IK with the corrected chain.
    Online,
    /// `Online` without the estimator's local camera correction (`hips::estimate::local_bias`):
    /// the bundle's global fit, every sample weighted alike, as the rigs ran it before.
    OnlineGlobal,
    /// The paper's On-Line HIPS (eq. 2) with W_j = j, preplan W = 1.
    OnlinePaper,
    /// On-Line HIPS (eq. 2) with other transition weights (preplan W = 1), e.g. exponentially
    /// growing W_j = 1.5^(j−1): the newest, closest samples dominate the local fit. Same data
    /// as `OnlinePaper`; named `online_` + the weights (`online_exp1.5`, `online_const10`).
    OnlineWeighted {
        /// The transition weights.
        transition: TransitionWeights,
    },
}

impl Method {
    /// The paper's three methods.
    pub fn paper_methods() -> Vec<Method> {
        vec![Method::Standard, Method::StaticPaper, Method::OnlinePaper]
    }

    /// The paper's three, what a rig runs (`static`, `online`) and every improvement.
    pub fn all_methods() -> Vec<Method> {
        vec![
            Method::Standard,
            Method::Static,
            Method::StaticPaper,
            Method::Online,
            Method::OnlineGlobal,
            Method::OnlinePaper,
            Method::OnlineWeighted {
                transition: TransitionWeights::Exponential { growth: 1.5 },
            },
        ]
    }

    /// Whether the method needs the preplan's bundle fit.
    pub fn uses_bundle(&self) -> bool {
        matches!(self, Method::Online | Method::OnlineGlobal | Method::Static)
    }

    /// The report name.
    pub fn name(&self) -> String {
        match self {
            Method::Standard => "standard".into(),
            Method::Static => "static".into(),
            Method::StaticPaper => "static_paper".into(),
            Method::Online => "online".into(),
            Method::OnlineGlobal => "online_global".into(),
            Method::OnlinePaper => "online_paper".into(),
            Method::OnlineWeighted { transition } => {
                format!("online_{}", transition.to_string().replace(':', ""))
            }
        }
    }

    /// Run the method on the target whose cue pixels are `cue_px` (the noise-free truth
    /// projection), from `calibrations`, on any HIPS loop over a chain (the protocol's
    /// simulated rig, or a mock rig's own loop, `hips sim-study --rig`); the arm ends where the
    /// method put the tool.
    pub fn run<A: Arm, C: StereoCamera, T: FiducialTracker>(
        &self,
        l: &mut HipsLoop<A, C, T, ChainKinematics>,
        calibrations: &Calibrations,
        cue_px: &StereoPixel,
    ) -> Result<MethodRun, StudyError> {
        let target = Target::Image(*cue_px);
        let (models, corrected) = match self {
            Method::Standard => (calibrations.nominal.clone(), None),
            Method::StaticPaper | Method::OnlinePaper | Method::OnlineWeighted { .. } => {
                (calibrations.static_models.clone(), None)
            }
            Method::Static | Method::Online | Method::OnlineGlobal => {
                let (m, k) = calibrations
                    .bundle
                    .clone()
                    .ok_or_else(|| StudyError::Config(format!("{}: no bundle fit", self.name())))?;
                (m, Some(k))
            }
        };
        l.set_calibration(models, corrected);
        // The camera estimator has no local correction; the bundle's ignores the weights.
        let (estimator, policy, local) = match self {
            Method::Standard | Method::StaticPaper | Method::Static => {
                let plan = plan_target_move(l, &target, MoveMode::Static)?;
                // The cue is the truth projection: no pixel noise on the target itself.
                execute_target_move(l, &target, plan, 0.0)?;
                return Ok(MethodRun::default());
            }
            Method::OnlinePaper => (
                EstimatorKind::Camera,
                WeightPolicy::paper(),
                l.settings.local_correction,
            ),
            Method::OnlineWeighted { transition } => (
                EstimatorKind::Camera,
                WeightPolicy {
                    preplan: 1.0,
                    transition: *transition,
                },
                l.settings.local_correction,
            ),
            Method::Online => (
                EstimatorKind::Bundle,
                l.settings.policy,
                LocalCorrection::Shrunk,
            ),
            Method::OnlineGlobal => (
                EstimatorKind::Bundle,
                l.settings.policy,
                LocalCorrection::Off,
            ),
        };
        let saved = l.settings.clone();
        l.settings.estimator = estimator;
        l.settings.policy = policy;
        l.settings.local_correction = local;
        let report = l.approach(&target);
        l.settings = saved;
        Ok(MethodRun::of(&report?))
    }
}

/// The calibrations the methods start from, all from one preplan.
#[derive(Debug, Clone)]
pub struct Calibrations {
    /// The nominal models (left, right): the flight standard's.
    pub nominal: [CameraModel; 2],
    /// The Static fit's (eq. 1) models, with the nominal chain.
    pub static_models: [CameraModel; 2],
    /// The bundle fit's models and corrected chain (what `hips calibrate` writes), when a
    /// method needs it.
    pub bundle: Option<([CameraModel; 2], ChainKinematics)>,
}

impl Calibrations {
    /// The bundle calibration of `l` after its [`HipsLoop::bundle_fit`]: the loop's models and
    /// corrected chain; `None` when no bundle fit has succeeded.
    pub fn bundle_of<A: Arm, C: StereoCamera, T: FiducialTracker>(
        l: &HipsLoop<A, C, T, ChainKinematics>,
    ) -> Option<([CameraModel; 2], ChainKinematics)> {
        l.bundle()?;
        l.models().cloned().zip(l.corrected_kinematics().cloned())
    }
}

/// What a method run returns besides the final arm position.
#[derive(Debug, Clone, Default)]
pub struct MethodRun {
    /// Approach samples the sensor missed in either image.
    pub missed: usize,
    /// Per approach sample seen, its residual with the refitted models (px), per camera; for
    /// methods with an approach.
    pub residuals: Option<[Vec<f64>; 2]>,
}

impl MethodRun {
    /// The misses and residuals of an approach.
    fn of(report: &ApproachReport) -> Self {
        let mut residuals = [Vec::new(), Vec::new()];
        let mut missed = 0;
        for s in &report.steps {
            if !(s.sampled[0] && s.sampled[1]) {
                missed += 1;
            }
            for (into, r) in residuals.iter_mut().zip(s.newest_residual_px) {
                into.extend(r);
            }
        }
        Self {
            missed,
            residuals: Some(residuals),
        }
    }
}
