//! [`Kinematics`] of a [`Chain`] with IK options: the nominal kinematics the HIPS loop and
//! planner run on for a real (or simulated) serial arm; the kinematics a bundle fit corrects
//! ([`Kinematics::chain`], [`Kinematics::with_chain`]), for the paper arm and URDF arms alike.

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
    /// A chain with IK options. [`Kinematics::inverse`] refuses targets whose solution is near
    /// a singularity (condition number above `ik.singular_condition`) with
    /// [`HipsError::NearSingular`].
    pub fn new(chain: Chain, ik: IkOptions) -> Self {
        Self { chain, ik }
    }
}

impl Kinematics for ChainKinematics {
    fn dof(&self) -> usize {
        self.chain.dof()
    }

    fn lower_limits_rad(&self) -> Option<Vec<f64>> {
        Some(
            self.chain
                .joints()
                .iter()
                .map(|j| j.limits().lower)
                .collect(),
        )
    }

    fn fiducial_position(&self, q: &[f64]) -> Result<Vector3<f64>> {
        self.chain.fiducial_position(q)
    }

    fn chain(&self) -> Option<&Chain> {
        Some(&self.chain)
    }

    /// The corrected chain with the same IK options: IK by damped least squares on the
    /// corrected chain, seeded with the joints the loop passes (the current ones).
    fn with_chain(&self, chain: Chain) -> Option<Self> {
        Some(Self {
            chain,
            ik: self.ik.clone(),
        })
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
        let solution = self.chain.solve_ik(target_m, seed, &opts)?;
        if solution.near_singular {
            return Err(HipsError::NearSingular {
                target_m: [target_m[0], target_m[1], target_m[2]],
                condition: solution.condition,
                limit: opts.singular_condition,
            });
        }
        Ok(solution.q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_arm_reaches_a_target_with_its_tool_pitch() {
        let k = ChainKinematics::new(
            Chain::paper_arm(),
            IkOptions::tool_pitch(std::f64::consts::FRAC_PI_4),
        );
        assert_eq!(k.dof(), 4);
        let t = Vector3::new(0.5, 0.1, 0.2);
        let q = k.inverse(&t, None, &[0.0, 0.3, 0.3, 0.3]).unwrap();
        assert!((k.chain.tool_position(&q).unwrap() - t).norm() < 1e-6);
        assert!((k.chain.tool_pitch(&q).unwrap() - std::f64::consts::FRAC_PI_4).abs() < 1e-6);
        assert!((k.fiducial_position(&q).unwrap() - t).norm() < 1e-6);
        let bad = Vector3::new(f64::NAN, 0.0, 1.0);
        assert!(k.inverse(&t, Some(&bad), &q).is_err());
        assert!(k.inverse(&Vector3::new(3.0, 0.0, 0.0), None, &q).is_err());
    }

    #[test]
    fn near_singular_target_is_refused_with_the_condition() {
        // Fully stretched paper arm (reach 0.75 m): the arm could get there, but the Jacobian
        // is near rank-deficient, so the target is refused, naming the condition number.
        let k = ChainKinematics::new(Chain::paper_arm(), IkOptions::default());
        let e = k
            .inverse(
                &Vector3::new(0.7499999, 0.0, 0.0),
                None,
                &[0.0, 0.1, 0.1, 0.1],
            )
            .unwrap_err();
        match &e {
            HipsError::NearSingular {
                condition, limit, ..
            } => assert!(condition > limit, "{e}"),
            other => panic!("expected NearSingular, got {other}"),
        }
        assert!(e.to_string().contains("condition number"), "{e}");
        // A well-conditioned target is solved with the same options.
        let t = Vector3::new(0.45, 0.1, 0.2);
        let q = k.inverse(&t, None, &[0.0; 4]).unwrap();
        assert!((k.chain.tool_position(&q).unwrap() - t).norm() < 1e-6);
    }
}
