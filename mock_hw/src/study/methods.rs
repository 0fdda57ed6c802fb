//! The methods compared by the study: the paper's three, and improvements under their own
//! names, all on the same data budget (40 preplan + 20 transition samples).

use hips::estimate::{FitOptions, TransitionWeights, WeightPolicy};

use super::run::{FiducialSensor, MethodContext, MethodRun, StudyArm};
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
    /// Improvement: On-Line HIPS with exponentially growing transition weights
    /// W_j = growth^(j−1) (preplan W = 1): the newest, closest samples dominate the local fit.
    /// Same data as `Online`.
    OnlineExp {
        /// Ratio between consecutive transition weights.
        growth: f64,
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
        m.push(Method::OnlineExp { growth: 1.5 });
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
            Method::OnlineExp { growth } => format!("online_exp{growth}"),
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
            Method::OnlineExp { growth } => {
                let policy = WeightPolicy {
                    preplan: 1.0,
                    transition: TransitionWeights::Exponential { growth: *growth },
                };
                ctx.online(arm, sensor, policy, &FitOptions::default())
            }
            Method::OnlineBundle => ctx.online_bundle(arm, sensor),
        }
    }
}
