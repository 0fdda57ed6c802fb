//! [`Kinematics`] of a [`Chain`] with IK options: the nominal kinematics the HIPS loop and
//! planner run on for a real (or simulated) serial arm; the kinematics a bundle fit corrects
//! ([`Kinematics::chain`], [`Kinematics::with_chain`]), for the paper arm and URDF arms alike.

use nalgebra::{Unit, Vector3};

use crate::error::{HipsError, Result};
use crate::kinematics::{Chain, IkOptions, OrientationConstraint};
use crate::planner::Kinematics;
use crate::safety::GuardedPoint;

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

    /// The joints whose origin motion can move (indices, chain order): joint `k`'s origin
    /// moves unless it lies on the axis of every joint before it (within 1 µm). Such a point —
    /// the base joint's origin, or a shoulder on the base's yaw axis — stays where it is
    /// whatever the joints do (a rotation about an axis through a point keeps the point, and
    /// keeps it on the other axes through it), so it cannot leave or enter the workspace box
    /// by motion, and a rig's box may leave it out (e.g. `rigs/paper-arm.toml`'s box starts
    /// 200 mm in front of the base).
    pub fn moving_origins(&self) -> Vec<usize> {
        let zero = vec![0.0; self.chain.dof()];
        let Ok(pose) = self.chain.pose(&zero) else {
            return (1..self.chain.dof()).collect();
        };
        (1..self.chain.dof())
            .filter(|&k| {
                let o = pose.joint_origin(k);
                (0..k).any(|j| {
                    let a = pose.joint_axis(&self.chain, j);
                    let d = o - pose.joint_origin(j);
                    (d - a * a.dot(&d)).norm() > 1e-6
                })
            })
            .collect()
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

    /// The origins of the joints that motion can move ([`ChainKinematics::moving_origins`]),
    /// then the tool point and the fiducial (m, world).
    fn guarded_points(&self, q: &[f64]) -> Result<Vec<(GuardedPoint, Vector3<f64>)>> {
        let pose = self.chain.pose(q)?;
        let mut points: Vec<(GuardedPoint, Vector3<f64>)> = self
            .moving_origins()
            .into_iter()
            .map(|k| (GuardedPoint::JointOrigin(k), pose.joint_origin(k)))
            .collect();
        points.push((GuardedPoint::Tool, pose.point(self.chain.tool())));
        points.push((GuardedPoint::Fiducial, pose.point(self.chain.fiducial())));
        Ok(points)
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
    fn a_chain_guards_its_moving_joint_origins_the_tool_and_the_fiducial() {
        let k = ChainKinematics::new(
            Chain::paper_arm()
                .with_tool(Vector3::new(0.02, 0.0, 0.0))
                .unwrap(),
            IkOptions::default(),
        );
        // Yaw and shoulder sit at the base, on the yaw axis: no motion moves them.
        assert_eq!(k.moving_origins(), vec![2, 3]);
        // Shoulder 0.6 rad down, elbow back up: the elbow (joint origin 2) is at z = 0.35 sin
        // 0.6 = 198 mm, the wrist, tool and fiducial well above it.
        let q = [0.0, 0.6, -1.2, 0.0];
        let points = k.guarded_points(&q).unwrap();
        let names: Vec<String> = points.iter().map(|(p, _)| p.to_string()).collect();
        assert_eq!(
            names,
            [
                "joint origin 2",
                "joint origin 3",
                "the tool point",
                "the fiducial"
            ]
        );
        assert!(
            (points[0].1 - Vector3::new(0.35 * 0.6f64.cos(), 0.0, 0.35 * 0.6f64.sin())).norm()
                < 1e-12
        );
        assert!((points[2].1 - k.chain.tool_position(&q).unwrap()).norm() < 1e-12);
        assert!((points[3].1 - k.chain.fiducial_position(&q).unwrap()).norm() < 1e-12);
        let limits = crate::safety::SafetyLimits {
            joint_limits_rad: vec![(-3.0, 3.0); 4],
            workspace_min_m: Vector3::new(0.2, -0.4, -0.2),
            workspace_max_m: Vector3::new(0.8, 0.4, 0.1),
        };
        // Only the elbow is out: the fiducial-only check would pass this pose.
        assert!(limits.contains(&k.fiducial_position(&q).unwrap()));
        let e = limits.check_goal(&k, &q).unwrap_err();
        match &e {
            HipsError::OutsideWorkspace { point, point_m, .. } => {
                assert_eq!(*point, GuardedPoint::JointOrigin(2));
                assert!((point_m[2] - 0.35 * 0.6f64.sin()).abs() < 1e-12);
            }
            other => panic!("{other}"),
        }
        let text = e.to_string();
        assert!(
            text.contains("[0.00, 34.38, -68.75, 0.00] deg")
                && text.contains("joint origin 2 at (288.9, 0.0, 197.6) mm")
                && text.contains("[200.0, 800.0] × [-400.0, 400.0] × [-200.0, 100.0] mm"),
            "{text}"
        );
    }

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
