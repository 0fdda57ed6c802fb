//! [`Kinematics`] of a [`Chain`] with IK options: the nominal kinematics the HIPS loop and
//! planner run on for a real (or simulated) serial arm.

use nalgebra::{Unit, Vector3};

use crate::error::{HipsError, Result};
use crate::kinematics::{Chain, IkOptions, OrientationConstraint};
use crate::planner::Kinematics;

/// A chain and the IK settings used to reach targets (e.g. the paper arm's 45° tool pitch
/// and elbow-up branch).
#[derive(Debug, Clone, PartialEq)]
pub struct ChainKinematics {
    /// The nominal chain.
    pub chain: Chain,
    /// IK settings; a tool axis asked for by the planner replaces their orientation.
    pub ik: IkOptions,
}

impl ChainKinematics {
    /// A chain with IK options.
    pub fn new(chain: Chain, ik: IkOptions) -> Self {
        Self { chain, ik }
    }
}

impl Kinematics for ChainKinematics {
    fn dof(&self) -> usize {
        self.chain.dof()
    }

    fn fiducial_position(&self, q: &[f64]) -> Result<Vector3<f64>> {
        self.chain.fiducial_position(q)
    }

    fn inverse(
        &self,
        target_m: &Vector3<f64>,
        tool_axis: Option<&Vector3<f64>>,
        seed: &[f64],
    ) -> Result<Vec<f64>> {
        let mut opts = self.ik.clone();
        if let Some(a) = tool_axis {
            if !(a.iter().all(|x| x.is_finite()) && a.norm() > 0.0) {
                return Err(HipsError::InvalidSetting {
                    what: "tool axis".into(),
                    reason: format!("({}, {}, {}) is not a direction", a[0], a[1], a[2]),
                });
            }
            opts.orientation = Some(OrientationConstraint::ToolAxis(Unit::new_normalize(*a)));
        }
        Ok(self.chain.solve_ik(target_m, seed, &opts)?.q)
    }
}
