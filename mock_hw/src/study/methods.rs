//! The methods compared by the study: the paper's three, and improvements under their own
//! names, all on the same data budget (40 preplan + 20 transition samples).

use hips::estimate::{FitOptions, TransitionWeights, WeightPolicy};

use super::approach::{MethodContext, MethodRun};
use super::run::{FiducialSensor, StudyArm};
use crate::error::MockError;

/// One positioning method.
#[derive(Debug, Clone, PartialEq)]
pub enum Method {
    /// Triangulate with the nominal cameras, nominal IK.
    Standard,
    /// Triangulate with the Static HIPS models (eq. 1), nominal IK.
    Static,
    /// On-Line HIPS (eq. 2) with the paper's weights W_j = j, preplan W = 1.
    Online,
    /// On-Line HIPS (eq. 2) with other transition weights (preplan W = 1), e.g. exponentially
    /// growing W_j = 1.5^(j−1): the newest, closest samples dominate the local fit. Same data
    /// as `Online`; named `online_` + the weights (`online_exp1.5`, `online_const10`).
    OnlineWeighted {
        /// The transition weights.
        transition: TransitionWeights,
    },
    /// Improvement: On-Line HIPS with the joint kinematic + camera ("bundle") fit: link and
    /// joint-offset corrections estimated together with both cameras from the same 40 + 20
    /// samples, IK with the corrected chain.
    OnlineBundle,
}

impl Method {
    /// The paper's three methods.
    pub fn paper_methods() -> Vec<Method> {
        vec![Method::Standard, Method::Static, Method::Online]
    }

    /// The paper's three and every improvement.
    pub fn all_methods() -> Vec<Method> {
        let mut m = Self::paper_methods();
        m.push(Method::OnlineWeighted {
            transition: TransitionWeights::Exponential { growth: 1.5 },
        });
        m.push(Method::OnlineBundle);
        m
    }

    /// Whether the method needs the preplan's bundle fit.
    pub fn uses_bundle(&self) -> bool {
        matches!(self, Method::OnlineBundle)
    }

    /// The report name.
    pub fn name(&self) -> String {
        match self {
            Method::Standard => "standard".into(),
            Method::Static => "static".into(),
            Method::Online => "online".into(),
            Method::OnlineWeighted { transition } => {
                format!("online_{}", transition.to_string().replace(':', ""))
            }
            Method::OnlineBundle => "online_bundle".into(),
        }
    }

    /// Run the method on one target; the arm ends where the method put the tool.
    pub fn run(
        &self,
        ctx: &MethodContext<'_>,
        arm: &mut StudyArm,
        sensor: &mut dyn FiducialSensor,
    ) -> Result<MethodRun, MockError> {
        match self {
            Method::Standard => {
                ctx.place(&ctx.setup.nominal_cameras, arm)?;
                Ok(MethodRun {
                    missed: 0,
                    residuals: None,
                })
            }
            Method::Static => {
                ctx.place(ctx.static_models, arm)?;
                Ok(MethodRun {
                    missed: 0,
                    residuals: None,
                })
            }
            Method::Online => {
                ctx.online(arm, sensor, WeightPolicy::paper(), &FitOptions::default())
            }
            Method::OnlineWeighted { transition } => {
                let policy = WeightPolicy {
                    preplan: 1.0,
                    transition: *transition,
                };
                ctx.online(arm, sensor, policy, &FitOptions::default())
            }
            Method::OnlineBundle => ctx.online_bundle(arm, sensor),
        }
    }
}
