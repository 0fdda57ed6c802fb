//! A guard between the HIPS loop (or any command) and an [`Arm`]: every goal is checked —
//! length, finite values, joint limits, and every guarded point of the arm (moving joint
//! origins, tool, fiducial; nominal kinematics) inside a workspace box — and refused before
//! anything is sent to the arm.
//!
//! Units: joint angles in radians (nominal convention), workspace corners in metres in the
//! world (arm base) frame. The joint speed limit is not a per-goal check: it bounds the
//! profile velocity the driver is configured with (see the rig file's `safety` section).

use std::time::Duration;

use nalgebra::Vector3;

use crate::error::{HipsError, Result};
use crate::hardware::Arm;
use crate::planner::Kinematics;

/// What a goal must satisfy before it is sent.
#[derive(Debug, Clone, PartialEq)]
pub struct SafetyLimits {
    /// Joint limits `(min, max)` per joint (rad), in chain order.
    pub joint_limits_rad: Vec<(f64, f64)>,
    /// Lower corner of the allowed workspace for the fiducial (m, world).
    pub workspace_min_m: Vector3<f64>,
    /// Upper corner of the allowed workspace for the fiducial (m, world).
    pub workspace_max_m: Vector3<f64>,
}

impl SafetyLimits {
    /// Check the limits themselves: finite, ordered.
    pub fn validate(&self) -> Result<()> {
        for (j, (lo, hi)) in self.joint_limits_rad.iter().enumerate() {
            for (what, v) in [("min", lo), ("max", hi)] {
                if v.is_nan() {
                    return Err(HipsError::NotFinite {
                        what: format!("safety joint_limits_rad[{j}].{what}"),
                        value: *v,
                    });
                }
            }
            if lo > hi {
                return Err(HipsError::InvalidSetting {
                    what: format!("safety joint_limits_rad[{j}]"),
                    reason: format!("min {lo} rad is above max {hi} rad"),
                });
            }
        }
        for k in 0..3 {
            let (lo, hi) = (self.workspace_min_m[k], self.workspace_max_m[k]);
            for (what, v) in [("workspace_min_m", lo), ("workspace_max_m", hi)] {
                if !v.is_finite() {
                    return Err(HipsError::NotFinite {
                        what: format!("safety {what}[{k}]"),
                        value: v,
                    });
                }
            }
            if lo >= hi {
                return Err(HipsError::InvalidSetting {
                    what: format!("safety workspace_min_m[{k}]"),
                    reason: format!("{lo} m is not below workspace_max_m[{k}] = {hi} m"),
                });
            }
        }
        Ok(())
    }

    /// Check one goal (rad) against the limits: its joints within the joint limits and every
    /// point `kinematics` guards ([`Kinematics::guarded_points`]: for a chain its moving joint
    /// origins, the tool and the fiducial) inside the box. A refusal names the point, where it
    /// is (mm) and the pose (deg). Nothing is sent anywhere.
    pub fn check_goal<K: Kinematics>(&self, kinematics: &K, goal_rad: &[f64]) -> Result<()> {
        if goal_rad.len() != self.joint_limits_rad.len() {
            return Err(HipsError::JointCount {
                what: "goal".into(),
                expected: self.joint_limits_rad.len(),
                got: goal_rad.len(),
            });
        }
        for (j, (g, (lo, hi))) in goal_rad.iter().zip(&self.joint_limits_rad).enumerate() {
            if !g.is_finite() {
                return Err(HipsError::NotFinite {
                    what: format!("goal joint {j}"),
                    value: *g,
                });
            }
            if g < lo || g > hi {
                return Err(HipsError::JointLimit {
                    joint: format!("{j}"),
                    value_rad: *g,
                    lower_rad: *lo,
                    upper_rad: *hi,
                });
            }
        }
        for (point, p) in kinematics.guarded_points(goal_rad)? {
            if !self.contains(&p) {
                return Err(HipsError::OutsideWorkspace {
                    point,
                    point_m: [p[0], p[1], p[2]],
                    pose_rad: goal_rad.into(),
                    min_m: self.workspace_min_m.into(),
                    max_m: self.workspace_max_m.into(),
                });
            }
        }
        Ok(())
    }

    /// Whether `p_m` (m, world) is inside the workspace box (edges included).
    pub fn contains(&self, p_m: &Vector3<f64>) -> bool {
        (0..3).all(|k| p_m[k] >= self.workspace_min_m[k] && p_m[k] <= self.workspace_max_m[k])
    }
}

/// A point of the arm the workspace box must contain, named in a refusal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GuardedPoint {
    /// The origin of joint `k` (chain order, from 0).
    JointOrigin(usize),
    /// The tool point.
    Tool,
    /// The fiducial's centre.
    Fiducial,
}

impl std::fmt::Display for GuardedPoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::JointOrigin(k) => write!(f, "joint origin {k}"),
            Self::Tool => write!(f, "the tool point"),
            Self::Fiducial => write!(f, "the fiducial"),
        }
    }
}

impl SafetyLimits {
    /// Check the straight joint-space path from `from_rad` to `to_rad` (what a position-mode
    /// servo arm moves along, all joints starting and ending together) at least once per
    /// degree of the largest joint motion: every intermediate pose passes
    /// [`check_goal`](Self::check_goal). The error of a refused pose says which step of
    /// the path and the joint angles (deg). Nothing is sent anywhere.
    pub fn check_path<K: Kinematics>(
        &self,
        kinematics: &K,
        from_rad: &[f64],
        to_rad: &[f64],
    ) -> Result<()> {
        self.check_goal(kinematics, to_rad)?;
        if from_rad.len() != to_rad.len() || from_rad.iter().any(|v| !v.is_finite()) {
            // The start is what the arm reports; a bad reading is the caller's to refuse.
            return Ok(());
        }
        let largest = from_rad
            .iter()
            .zip(to_rad)
            .map(|(a, b)| (b - a).abs())
            .fold(0.0, f64::max);
        let steps = (largest.to_degrees().ceil() as usize).max(1);
        for i in 1..steps {
            let t = i as f64 / steps as f64;
            let q: Vec<f64> = from_rad
                .iter()
                .zip(to_rad)
                .map(|(a, b)| a + t * (b - a))
                .collect();
            self.check_goal(kinematics, &q).map_err(|e| {
                let deg: Vec<String> = q.iter().map(|v| format!("{:.2}", v.to_degrees())).collect();
                HipsError::InvalidSetting {
                    what: format!(
                        "the path to the goal, step {i} of {steps} at joints [{}] deg",
                        deg.join(", ")
                    ),
                    reason: e.to_string(),
                }
            })?;
        }
        Ok(())
    }
}

/// An [`Arm`] that checks every goal, and the straight joint path to it from where the arm
/// is, against [`SafetyLimits`] before passing it on; a refused goal never reaches the wrapped
/// arm. What every rig's arm is (`hips-bin`'s `open_rig`). Errors of the wrapped arm come back
/// as [`HipsError::Hardware`].
pub struct SafeArm<A, K> {
    arm: A,
    kinematics: K,
    limits: SafetyLimits,
}

impl<A: Arm, K: Kinematics> SafeArm<A, K> {
    /// Guard `arm` with `limits`, using `kinematics` for the workspace check. The limits must
    /// have one joint range per joint of the arm.
    pub fn new(arm: A, kinematics: K, limits: SafetyLimits) -> Result<Self> {
        limits.validate()?;
        if limits.joint_limits_rad.len() != arm.joint_count() {
            return Err(HipsError::JointCount {
                what: "safety joint_limits_rad".into(),
                expected: arm.joint_count(),
                got: limits.joint_limits_rad.len(),
            });
        }
        Ok(Self {
            arm,
            kinematics,
            limits,
        })
    }

    /// The wrapped arm.
    pub fn inner(&self) -> &A {
        &self.arm
    }

    /// The wrapped arm, mutably (for driver-specific calls such as a reboot).
    pub fn inner_mut(&mut self) -> &mut A {
        &mut self.arm
    }

    /// The limits in force.
    pub fn limits(&self) -> &SafetyLimits {
        &self.limits
    }
}

fn hardware<E: std::error::Error + Send + Sync + 'static>(
    what: &str,
) -> impl FnOnce(E) -> HipsError + '_ {
    move |e| HipsError::Hardware {
        what: what.to_string(),
        source: Box::new(e),
    }
}

impl<A: Arm, K: Kinematics> Arm for SafeArm<A, K> {
    type Error = HipsError;

    fn joint_count(&self) -> usize {
        self.arm.joint_count()
    }

    fn read_joints(&mut self) -> Result<Vec<f64>> {
        self.arm
            .read_joints()
            .map_err(hardware("reading the joints"))
    }

    /// Check the goal, read where the arm is, check the straight joint path from there
    /// ([`SafetyLimits::check_path`], what position-mode servos move along), and only then
    /// send the goal. A refusal is [`HipsError::Refused`] and nothing was sent.
    fn move_to(&mut self, goal_rad: &[f64], timeout: Duration) -> Result<Vec<f64>> {
        let refused = |e: HipsError| HipsError::Refused(Box::new(e));
        self.limits
            .check_goal(&self.kinematics, goal_rad)
            .map_err(refused)?;
        let from = self
            .arm
            .read_joints()
            .map_err(hardware("reading the joints before a move"))?;
        self.limits
            .check_path(&self.kinematics, &from, goal_rad)
            .map_err(refused)?;
        self.arm
            .move_to(goal_rad, timeout)
            .map_err(hardware("moving to a checked goal"))
    }

    fn stop(&mut self) -> Result<()> {
        self.arm.stop().map_err(hardware("stopping"))
    }

    fn torque_off(&mut self) -> Result<()> {
        self.arm
            .torque_off()
            .map_err(hardware("turning torque off"))
    }

    fn set_stop_token(&mut self, token: crate::hardware::StopToken) {
        self.arm.set_stop_token(token);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("never")]
    struct Never;

    /// Records every goal it receives.
    #[derive(Default)]
    struct Recorder {
        sent: Vec<Vec<f64>>,
    }
    impl Arm for Recorder {
        type Error = Never;
        fn joint_count(&self) -> usize {
            2
        }
        fn read_joints(&mut self) -> std::result::Result<Vec<f64>, Never> {
            Ok(self.sent.last().cloned().unwrap_or(vec![0.0; 2]))
        }
        fn move_to(&mut self, g: &[f64], _t: Duration) -> std::result::Result<Vec<f64>, Never> {
            self.sent.push(g.to_vec());
            Ok(g.to_vec())
        }
        fn stop(&mut self) -> std::result::Result<(), Never> {
            Ok(())
        }
        fn torque_off(&mut self) -> std::result::Result<(), Never> {
            Ok(())
        }
        fn set_stop_token(&mut self, _token: crate::hardware::StopToken) {}
    }

    /// A planar gantry: the fiducial is at (q0, q1, 0).
    struct Gantry;
    impl Kinematics for Gantry {
        fn dof(&self) -> usize {
            2
        }
        fn fiducial_position(&self, q: &[f64]) -> Result<Vector3<f64>> {
            Ok(Vector3::new(q[0], q[1], 0.0))
        }
        fn inverse(
            &self,
            t: &Vector3<f64>,
            _: Option<&Vector3<f64>>,
            _: &[f64],
        ) -> Result<Vec<f64>> {
            Ok(vec![t[0], t[1]])
        }
    }

    fn limits() -> SafetyLimits {
        SafetyLimits {
            joint_limits_rad: vec![(-1.0, 1.0), (-1.0, 1.0)],
            workspace_min_m: Vector3::new(-0.5, -0.5, -0.1),
            workspace_max_m: Vector3::new(0.5, 0.5, 0.1),
        }
    }

    #[test]
    fn goals_beyond_joint_limits_or_workspace_are_refused_before_sending() {
        let mut arm = SafeArm::new(Recorder::default(), Gantry, limits()).unwrap();
        let t = Duration::from_secs(1);
        arm.move_to(&[0.2, -0.3], t).unwrap();
        let why = |e: HipsError| match e {
            HipsError::Refused(why) => *why,
            other => panic!("not a refusal: {other}"),
        };
        let e = why(arm.move_to(&[1.2, 0.0], t).unwrap_err());
        assert!(
            matches!(e, HipsError::JointLimit { value_rad, .. } if value_rad == 1.2),
            "{e}"
        );
        let e = arm.move_to(&[0.8, 0.0], t).unwrap_err();
        assert!(e.to_string().starts_with("refused before sending: "), "{e}");
        let e = why(e);
        assert!(matches!(e, HipsError::OutsideWorkspace { .. }), "{e}");
        assert!(
            e.to_string().contains("(800.0, 0.0, 0.0) mm")
                && e.to_string().contains("[45.84, 0.00] deg"),
            "{e}"
        );
        assert!(e.to_string().contains("the fiducial"), "{e}");
        let e = arm.move_to(&[f64::NAN, 0.0], t).unwrap_err();
        assert!(e.to_string().contains("goal joint 0"), "{e}");
        let e = why(arm.move_to(&[0.0], t).unwrap_err());
        assert!(matches!(e, HipsError::JointCount { got: 1, .. }), "{e}");
        // Only the one good goal reached the arm.
        assert_eq!(arm.inner().sent, vec![vec![0.2, -0.3]]);
    }

    #[test]
    fn a_path_that_leaves_the_box_between_good_ends_is_refused() {
        // A fiducial whose height is 0.4 cos(q0 - q1) - 0.35 m: highest halfway along a
        // path from (a, -a) to (-a, a).
        struct Bent;
        impl Kinematics for Bent {
            fn dof(&self) -> usize {
                2
            }
            fn fiducial_position(&self, q: &[f64]) -> Result<Vector3<f64>> {
                Ok(Vector3::new(
                    q[0] * 0.1,
                    q[1] * 0.1,
                    0.4 * (q[0] - q[1]).cos() - 0.35,
                ))
            }
            fn inverse(
                &self,
                t: &Vector3<f64>,
                _: Option<&Vector3<f64>>,
                _: &[f64],
            ) -> Result<Vec<f64>> {
                Ok(vec![t[0], t[1]])
            }
        }
        let l = limits();
        // A goal outside the box (z = 0.4 cos(1.8) - 0.35 = -0.44 m) is refused as before.
        let e = l.check_path(&Bent, &[0.0, 0.0], &[0.9, -0.9]).unwrap_err();
        assert!(e.to_string().contains("outside the workspace"), "{e}");
        // A path whose ends are inside but whose middle is not.
        let mut wide = limits();
        wide.workspace_min_m.z = -0.3;
        wide.workspace_max_m.z = 0.04;
        // Ends: q0 - q1 = ±0.8 → z = 0.4 cos(0.8) - 0.35 = -0.071 (inside); halfway q0 = q1
        // → z = 0.05 (outside).
        let e = wide
            .check_path(&Bent, &[0.4, -0.4], &[-0.4, 0.4])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("the path to the goal, step") && e.contains("joints ["),
            "{e}"
        );
        wide.check_goal(&Bent, &[-0.4, 0.4]).unwrap();
        wide.check_path(&Bent, &[0.4, -0.4], &[0.3, -0.3]).unwrap();
        // The guarded arm checks the path from where it is: the good goal is refused from
        // (0.4, −0.4), and nothing is sent.
        let at = Recorder {
            sent: vec![vec![0.4, -0.4]],
        };
        let mut arm = SafeArm::new(at, Bent, wide).unwrap();
        let t = Duration::from_secs(1);
        let e = arm.move_to(&[-0.4, 0.4], t).unwrap_err().to_string();
        assert!(
            e.contains("refused before sending") && e.contains("step"),
            "{e}"
        );
        arm.move_to(&[0.3, -0.3], t).unwrap();
        assert_eq!(arm.inner().sent, vec![vec![0.4, -0.4], vec![0.3, -0.3]]);
    }

    #[test]
    fn bad_limits_are_refused() {
        let mut l = limits();
        l.workspace_min_m.x = 0.6;
        assert!(SafeArm::new(Recorder::default(), Gantry, l).is_err());
        let mut l = limits();
        l.workspace_max_m.z = f64::INFINITY;
        let e = SafeArm::new(Recorder::default(), Gantry, l).err().unwrap();
        assert!(e.to_string().contains("workspace_max_m[2]"), "{e}");
        let mut l = limits();
        l.joint_limits_rad.pop();
        assert!(SafeArm::new(Recorder::default(), Gantry, l).is_err());
    }
}
