//! The methods compared by the study: the paper's three, what a rig runs, and improvements
//! under their own names, all on the same data budget (40 preplan + 20 transition samples).

use hips::estimate::{FitOptions, LocalCorrection, TransitionWeights, WeightPolicy};

use crate::approach::{MethodContext, MethodRun};
use crate::error::StudyError;
use crate::run::{FiducialSensor, StudyArm};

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

    /// Run the method on one target; the arm ends where the method put the tool.
    pub fn run(
        &self,
        ctx: &MethodContext<'_>,
        arm: &mut StudyArm,
        sensor: &mut dyn FiducialSensor,
    ) -> Result<MethodRun, StudyError> {
        let placed = MethodRun {
            missed: 0,
            residuals: None,
        };
        match self {
            Method::Standard => {
                ctx.place(&ctx.setup.nominal_cameras, arm)?;
                Ok(placed)
            }
            Method::Static => {
                let Some(b) = ctx.bundle else {
                    return Err(StudyError::Config(
                        "static without a preplan bundle fit".into(),
                    ));
                };
                ctx.place_with(&b.models, &b.arm, arm)?;
                Ok(placed)
            }
            Method::StaticPaper => {
                ctx.place(ctx.static_models, arm)?;
                Ok(placed)
            }
            Method::OnlinePaper => {
                ctx.online(arm, sensor, WeightPolicy::paper(), &FitOptions::default())
            }
            Method::OnlineWeighted { transition } => {
                let policy = WeightPolicy {
                    preplan: 1.0,
                    transition: *transition,
                };
                ctx.online(arm, sensor, policy, &FitOptions::default())
            }
            Method::Online => ctx.online_bundle(arm, sensor, LocalCorrection::Shrunk),
            Method::OnlineGlobal => ctx.online_bundle(arm, sensor, LocalCorrection::Off),
        }
    }
}
