//! Built-in chains: the paper-study arm and the ROBOTIS OpenManipulator-X.
//!
//! The same chains are written as files a user can copy in `presets/` at the repository root
//! (`paper-arm.toml`, `openmanipulator-x.toml`, `openmanipulator-x.urdf`); the tests check that
//! files and code agree.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::Vector3;

use super::chain::{Chain, Joint, JointLimits};
use super::origin::Origin;
use crate::error::{HipsError, Result};

/// Nominal link lengths of the paper-study arm (m): `L1, L2, L3` (spec `paper-study.md`).
pub const PAPER_ARM_LENGTHS_M: [f64; 3] = [0.35, 0.30, 0.10];

/// The "truth" link lengths of the paper study (m): nominal + (10, 6, 5) mm.
pub const PAPER_ARM_TRUTH_LENGTHS_M: [f64; 3] = [0.36, 0.306, 0.105];

impl Chain {
    /// The 4-DOF arm of the paper study (`paper-study.md`), nominal lengths
    /// [`PAPER_ARM_LENGTHS_M`].
    ///
    /// World frame x forward, y right, z down. Joint `yaw` about +z at the origin; `shoulder`
    /// (also at the origin), `elbow` and `wrist` pitch about the arm plane's normal (−y after
    /// the yaw), so that a positive angle points the link down (+z). With `a2 = q2`,
    /// `a3 = q2 + q3`, `a4 = q2 + q3 + q4`: `r = L1 cos a2 + L2 cos a3 + L3 cos a4`,
    /// `h = L1 sin a2 + L2 sin a3 + L3 sin a4`, tool point `(r cos q1, r sin q1, h)`. The
    /// flange is at the end of link 3; fiducial and tool point are at the flange origin, the
    /// tool axis is the flange's +x (so the tool pitch is `a4`), `down` is +z. Limits: ±π on
    /// every joint (the spec sets none).
    pub fn paper_arm() -> Chain {
        // Constant positive lengths: construction cannot fail (checked by the tests).
        match Self::paper_arm_with_lengths(PAPER_ARM_LENGTHS_M) {
            Ok(c) => c,
            Err(e) => unreachable!("paper arm with constant lengths: {e}"),
        }
    }

    /// The paper-study arm with link lengths `lengths_m = [L1, L2, L3]` (m), e.g.
    /// [`PAPER_ARM_TRUTH_LENGTHS_M`] for the simulator's truth arm. Refuses non-finite or
    /// non-positive lengths.
    pub fn paper_arm_with_lengths(lengths_m: [f64; 3]) -> Result<Chain> {
        for (i, l) in lengths_m.iter().enumerate() {
            if !l.is_finite() {
                return Err(HipsError::NotFinite {
                    what: format!("paper arm L{}", i + 1),
                    value: *l,
                });
            }
            if *l <= 0.0 {
                return Err(HipsError::InvalidChain {
                    field: format!("paper arm L{}", i + 1),
                    reason: format!("link length {l} m must be positive"),
                });
            }
        }
        let [l1, l2, l3] = lengths_m;
        let lim = JointLimits {
            lower: -PI,
            upper: PI,
        };
        let pitch = -Vector3::y();
        let joints = vec![
            Joint::revolute("yaw", Origin::identity(), Vector3::z(), lim)?,
            Joint::revolute("shoulder", Origin::identity(), pitch, lim)?,
            Joint::revolute("elbow", Origin::from_xyz(l1, 0.0, 0.0), pitch, lim)?,
            Joint::revolute("wrist", Origin::from_xyz(l2, 0.0, 0.0), pitch, lim)?,
        ];
        Chain::new("paper-arm", joints, Origin::from_xyz(l3, 0.0, 0.0))?.with_down(Vector3::z())
    }

    /// The ROBOTIS OpenManipulator-X (4 DOF + gripper; the gripper is not part of the chain),
    /// with the dimensions and joint limits of ROBOTIS' `open_manipulator_libs`
    /// (`OpenManipulator::initOpenManipulator`), the same as `presets/openmanipulator-x.toml`.
    ///
    /// World frame: ROBOTIS' `world`/`link1` frame, z up, x forward. `joint1` yaw about +z at
    /// (0.012, 0, 0.017) m; `joint2` pitch about +y 0.0595 m above it (so 0.0765 m above the
    /// base frame, the drawing's 77 mm); `joint3` at (0.024, 0, 0.128) m from joint 2 (the
    /// 0.130 m link with its 10.6° kink); `joint4` 0.124 m along x; the flange (ROBOTIS' tool
    /// frame, the gripper centre) 0.126 m along x. Positive pitch points the links down.
    /// Fiducial and tool point at the flange origin, tool axis +x, `down` −z.
    pub fn openmanipulator_x() -> Chain {
        match Self::build_openmanipulator_x() {
            Ok(c) => c,
            Err(e) => unreachable!("OpenManipulator-X with constant dimensions: {e}"),
        }
    }

    fn build_openmanipulator_x() -> Result<Chain> {
        let joints = vec![
            Joint::revolute(
                "joint1",
                Origin::from_xyz(0.012, 0.0, 0.017),
                Vector3::z(),
                JointLimits::new(-PI, PI, "joint1")?,
            )?,
            Joint::revolute(
                "joint2",
                Origin::from_xyz(0.0, 0.0, 0.0595),
                Vector3::y(),
                JointLimits::new(-2.05, FRAC_PI_2, "joint2")?,
            )?,
            Joint::revolute(
                "joint3",
                Origin::from_xyz(0.024, 0.0, 0.128),
                Vector3::y(),
                JointLimits::new(-FRAC_PI_2, 1.53, "joint3")?,
            )?,
            Joint::revolute(
                "joint4",
                Origin::from_xyz(0.124, 0.0, 0.0),
                Vector3::y(),
                JointLimits::new(-1.8, 2.0, "joint4")?,
            )?,
        ];
        Chain::new(
            "openmanipulator-x",
            joints,
            Origin::from_xyz(0.126, 0.0, 0.0),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The spec's closed form, written independently of the chain code.
    fn paper_closed_form(l: [f64; 3], q: [f64; 4]) -> Vector3<f64> {
        let a2 = q[1];
        let a3 = q[1] + q[2];
        let a4 = q[1] + q[2] + q[3];
        let r = l[0] * a2.cos() + l[1] * a3.cos() + l[2] * a4.cos();
        let h = l[0] * a2.sin() + l[1] * a3.sin() + l[2] * a4.sin();
        Vector3::new(r * q[0].cos(), r * q[0].sin(), h)
    }

    #[test]
    fn paper_arm_matches_closed_form() {
        let c = Chain::paper_arm();
        let t = Chain::paper_arm_with_lengths(PAPER_ARM_TRUTH_LENGTHS_M).unwrap();
        let qs = [
            [0.0, 0.0, 0.0, 0.0],
            [0.3, 0.2, 0.9, -0.3],
            [-1.2, -0.5, 1.7, 0.4],
            [2.5, 1.0, -2.0, 2.9],
        ];
        for q in qs {
            let p = c.tool_position(&q).unwrap();
            assert!(
                (p - paper_closed_form(PAPER_ARM_LENGTHS_M, q)).norm() < 1e-12,
                "{q:?}"
            );
            assert!((c.fiducial_position(&q).unwrap() - p).norm() < 1e-15);
            let pt = t.tool_position(&q).unwrap();
            assert!((pt - paper_closed_form(PAPER_ARM_TRUTH_LENGTHS_M, q)).norm() < 1e-12);
            let a4 = q[1] + q[2] + q[3];
            let pitch = c.tool_pitch(&q).unwrap();
            // asin folds pitches beyond ±90°.
            assert!((pitch - a4.sin().asin()).abs() < 1e-12);
        }
        // Outstretched: 0.75 m along x; positive shoulder points down (+z).
        let p = c.tool_position(&[0.0; 4]).unwrap();
        assert!((p - Vector3::new(0.75, 0.0, 0.0)).norm() < 1e-12);
        let p = c.tool_position(&[0.0, 0.1, 0.0, 0.0]).unwrap();
        assert!(p.z > 0.07);
    }

    #[test]
    fn paper_arm_refuses_bad_lengths() {
        assert!(Chain::paper_arm_with_lengths([0.35, 0.0, 0.1]).is_err());
        assert!(Chain::paper_arm_with_lengths([0.35, f64::NAN, 0.1]).is_err());
    }

    #[test]
    fn openmanipulator_x_home_pose() {
        let c = Chain::openmanipulator_x();
        // All zero: upper link up (kinked forward), forearm and hand horizontal.
        let p = c.tool_position(&[0.0; 4]).unwrap();
        let expect = Vector3::new(0.012 + 0.024 + 0.124 + 0.126, 0.0, 0.017 + 0.0595 + 0.128);
        assert!((p - expect).norm() < 1e-12, "{p}");
        // Positive joint2 tips the arm forward and down.
        let p2 = c.tool_position(&[0.0, 0.3, 0.0, 0.0]).unwrap();
        assert!(p2.z < p.z);
        // Kinked link: 0.130 m at 10.6° from vertical.
        let kink = (0.024f64).atan2(0.128).to_degrees();
        assert!((kink - 10.62).abs() < 0.01);
        assert!(((0.024f64).hypot(0.128) - 0.1302).abs() < 1e-4);
    }
}
