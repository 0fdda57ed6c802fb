//! The paper-study arm in closed form (`paper-study.md`, "The arm"): yaw about +z, then three
//! pitch joints in the arm's vertical plane; x forward, y right, z down; a positive pitch angle
//! points the link down. With a2 = q2, a3 = q2 + q3, a4 = q2 + q3 + q4:
//! `r = L1 cos a2 + L2 cos a3 + L3 cos a4`, `h = L1 sin a2 + L2 sin a3 + L3 sin a4`, tool point
//! (= fiducial) `(r cos q1, r sin q1, h)`.
//!
//! The simulator keeps its own copy of this geometry so that the truth it scores against is
//! not the code under test.

use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::error::MockError;
use crate::render::{Background, Fiducial, FiducialPattern, Scene, TagPattern};
use crate::sim_arm::TruthKinematics;
use crate::sim_camera::SceneFn;
use crate::unmodelled::Unmodelled;

/// Nominal link lengths (m).
pub const NOMINAL_LENGTHS_M: [f64; 3] = [0.35, 0.30, 0.10];
/// Truth link lengths (m): nominal + (10, 6, 5) mm.
pub const TRUTH_LENGTHS_M: [f64; 3] = [0.36, 0.306, 0.105];

/// The paper arm with link lengths `lengths_m` (m) and joint limits ±π.
#[derive(Debug, Clone, PartialEq)]
pub struct PaperArm {
    /// L1, L2, L3 (m).
    pub lengths_m: [f64; 3],
    /// Errors beyond the link lengths that no method models (variant `unmodelled`); they
    /// change [`PaperArm::fk`] only (IK and flange orientation stay the closed form's).
    pub unmodelled: Option<Unmodelled>,
}

impl PaperArm {
    /// An arm with these link lengths; refuses non-finite or non-positive ones.
    pub fn new(lengths_m: [f64; 3]) -> Result<Self, MockError> {
        for (i, l) in lengths_m.iter().enumerate() {
            if !(l.is_finite() && *l > 0.0) {
                return Err(MockError::Config(format!(
                    "paper arm L{} = {l} m must be finite and positive",
                    i + 1
                )));
            }
        }
        Ok(Self {
            lengths_m,
            unmodelled: None,
        })
    }

    /// The same arm with the unmodelled errors `u`.
    pub fn with_unmodelled(mut self, u: Unmodelled) -> Self {
        self.unmodelled = Some(u);
        self
    }

    /// Joint limits (rad): ±π on every joint (the spec sets none).
    pub fn limits_rad(&self) -> Vec<(f64, f64)> {
        vec![(-std::f64::consts::PI, std::f64::consts::PI); 4]
    }

    fn check(q: &[f64]) -> Result<[f64; 4], MockError> {
        let q: [f64; 4] = q.try_into().map_err(|_| MockError::JointCount {
            what: "paper arm joints".into(),
            expected: 4,
            got: q.len(),
        })?;
        for (i, v) in q.iter().enumerate() {
            if !v.is_finite() {
                return Err(MockError::NotFinite {
                    what: format!("paper arm q{}", i + 1),
                    value: *v,
                });
            }
        }
        Ok(q)
    }

    /// Tool point = fiducial (m, base frame) at joints `q` (rad).
    pub fn fk(&self, q: &[f64]) -> Result<Vector3<f64>, MockError> {
        let [q1, q2, q3, q4] = Self::check(q)?;
        if let Some(u) = &self.unmodelled {
            return Ok(u.fk(self.lengths_m, [q1, q2, q3, q4]));
        }
        let [l1, l2, l3] = self.lengths_m;
        let (a2, a3, a4) = (q2, q2 + q3, q2 + q3 + q4);
        let r = l1 * a2.cos() + l2 * a3.cos() + l3 * a4.cos();
        let h = l1 * a2.sin() + l2 * a3.sin() + l3 * a4.sin();
        Ok(Vector3::new(r * q1.cos(), r * q1.sin(), h))
    }

    /// Orientation of the last link (world from flange): x along the link, y the pitch axis's
    /// horizontal normal (right of the arm plane), z = x × y.
    pub fn flange_rotation(&self, q: &[f64]) -> Result<Rotation3<f64>, MockError> {
        let [q1, q2, q3, q4] = Self::check(q)?;
        let a4 = q2 + q3 + q4;
        let x = Vector3::new(a4.cos() * q1.cos(), a4.cos() * q1.sin(), a4.sin());
        let y = Vector3::new(-q1.sin(), q1.cos(), 0.0);
        let z = x.cross(&y);
        Ok(Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
            x, y, z,
        ])))
    }

    /// The end-effector fiducial at link angles `q` (rad): centred at the flange plus
    /// `offset_m` (flange frame, m), its pattern's columns along the flange's +y and rows along
    /// +z, so its printed face looks back along the last link (−x). `None` where the pose
    /// cannot be computed (wrong joint count, NaN).
    pub fn flange_fiducial(
        &self,
        q: &[f64],
        offset_m: Vector3<f64>,
        size_m: f64,
        pattern: FiducialPattern,
    ) -> Option<Fiducial> {
        let center = self.fk(q).ok()?;
        let rot = self.flange_rotation(q).ok()?;
        Some(Fiducial {
            center: center + rot * offset_m,
            s_axis: rot * Vector3::y(),
            t_axis: rot * Vector3::z(),
            size_m,
            pattern,
        })
    }

    /// The scene the rendering cameras draw of this arm: tag36h11 `id` of side `size_m` (m)
    /// on the flange ([`PaperArm::flange_fiducial`], centred on the flange origin) over
    /// `background` (e.g. a floor), a sky of 0.7, no target board.
    pub fn tag_scene(
        &self,
        id: u32,
        size_m: f64,
        background: Option<Background>,
    ) -> Result<SceneFn, MockError> {
        let tag = TagPattern::tag36h11(id)?;
        let arm = self.clone();
        Ok(Box::new(move |q: &[f64]| Scene {
            fiducial: arm.flange_fiducial(
                q,
                Vector3::zeros(),
                size_m,
                FiducialPattern::Tag(tag.clone()),
            ),
            board: None,
            background: background.clone(),
            sky: 0.7,
        }))
    }

    /// Closed-form IK: joints putting the tool point on `target_m` with tool pitch
    /// `a4 = tool_pitch_rad` below horizontal, elbow up (`q3 ≥ 0`) or down. Unreachable targets
    /// are an error saying by how much.
    pub fn ik(
        &self,
        target_m: &Vector3<f64>,
        tool_pitch_rad: f64,
        elbow_up: bool,
    ) -> Result<[f64; 4], MockError> {
        for (i, v) in target_m.iter().enumerate() {
            if !v.is_finite() {
                return Err(MockError::NotFinite {
                    what: format!("IK target[{i}]"),
                    value: *v,
                });
            }
        }
        let [l1, l2, l3] = self.lengths_m;
        let r = target_m.x.hypot(target_m.y);
        let q1 = if r > 0.0 {
            target_m.y.atan2(target_m.x)
        } else {
            0.0
        };
        let rw = r - l3 * tool_pitch_rad.cos();
        let hw = target_m.z - l3 * tool_pitch_rad.sin();
        let c3 = (rw * rw + hw * hw - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
        if !(-1.0..=1.0).contains(&c3) {
            return Err(MockError::Unreachable {
                target_m: [target_m.x, target_m.y, target_m.z],
                reason: format!(
                    "wrist point at {:.4} m from the shoulder, reach {:.4}…{:.4} m",
                    rw.hypot(hw),
                    (l1 - l2).abs(),
                    l1 + l2
                ),
            });
        }
        let s3 = (1.0 - c3 * c3).sqrt() * if elbow_up { 1.0 } else { -1.0 };
        let q3 = s3.atan2(c3);
        let q2 = hw.atan2(rw) - (l2 * s3).atan2(l1 + l2 * c3);
        let q4 = tool_pitch_rad - q2 - q3;
        let wrap = |a: f64| {
            (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
        };
        Ok([wrap(q1), wrap(q2), wrap(q3), wrap(q4)])
    }
}

impl TruthKinematics for PaperArm {
    fn joint_count(&self) -> usize {
        4
    }
    fn fiducial_position(&self, q_rad: &[f64]) -> Result<Vector3<f64>, MockError> {
        self.fk(q_rad)
    }
    fn tool_position(&self, q_rad: &[f64]) -> Result<Vector3<f64>, MockError> {
        self.fk(q_rad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn outstretched_and_known_pose() {
        let a = PaperArm::new(NOMINAL_LENGTHS_M).unwrap();
        let p = a.fk(&[0.0, 0.0, 0.0, 0.0]).unwrap();
        assert!((p - Vector3::new(0.75, 0.0, 0.0)).norm() < 1e-15);
        let p = a
            .fk(&[
                std::f64::consts::FRAC_PI_2,
                std::f64::consts::FRAC_PI_2,
                0.0,
                0.0,
            ])
            .unwrap();
        assert!((p - Vector3::new(0.0, 0.0, 0.75)).norm() < 1e-12);
        assert!(a.ik(&Vector3::new(1.0, 0.0, 0.0), 0.0, true).is_err());
        assert!(PaperArm::new([0.3, -0.1, 0.1]).is_err());
    }

    proptest! {
        /// IK then FK returns the target, on the elbow-up branch at the asked tool pitch.
        #[test]
        fn ik_fk_round_trip(x in 0.3f64..0.7, y in -0.2f64..0.2, z in 0.0f64..0.3) {
            let a = PaperArm::new(NOMINAL_LENGTHS_M).unwrap();
            let t = Vector3::new(x, y, z);
            if let Ok(q) = a.ik(&t, std::f64::consts::FRAC_PI_4, true) {
                prop_assert!(q[2] >= 0.0);
                prop_assert!((a.fk(&q).unwrap() - t).norm() < 1e-12);
                let a4 = q[1] + q[2] + q[3];
                let d = (a4 - std::f64::consts::FRAC_PI_4).rem_euclid(std::f64::consts::TAU);
                prop_assert!(d < 1e-12 || (std::f64::consts::TAU - d) < 1e-12);
                let rot = a.flange_rotation(&q).unwrap();
                prop_assert!((rot.matrix().determinant() - 1.0).abs() < 1e-12);
            }
        }
    }
}
