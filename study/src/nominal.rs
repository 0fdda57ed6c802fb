//! The study's nominal kinematics: the code users run, `hips::kinematics`, not the simulator's
//! own closed form ([`mock_hw::paper_arm`], which stays the truth).
//!
//! FK is `Chain::fiducial_position` of `Chain::paper_arm()` (or a corrected chain, e.g. from a
//! bundle fit). IK is `hips::kinematics::paper_arm_ik` (closed form, exact for the unperturbed
//! chain); for a corrected chain, whose geometry the closed form does not describe, the
//! closed-form solution of the nominal lengths seeds `Chain::solve_ik` (damped least squares
//! at the same tool pitch, elbow-up branch required). Frames: world = the arm's base frame,
//! x forward, y right, z down; metres and radians.

use hips::kinematics::{
    paper_arm_ik, Branch, Chain, IkOptions, JointSign, OrientationConstraint, PAPER_ARM_LENGTHS_M,
};
use nalgebra::{Rotation3, Vector3};

use crate::error::StudyError;
use mock_hw::paper_arm::PaperArm;
use mock_hw::MockError;

/// Tolerance of the damped-least-squares IK of a corrected chain (m; rad for the pitch).
const CORRECTED_IK_TOLERANCE: f64 = 1e-10;

/// The nominal paper arm as `hips::kinematics` describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct NominalArm {
    chain: Chain,
    /// `Some(lengths)` when `chain` is exactly `Chain::paper_arm_with_lengths(lengths)`: the
    /// closed-form IK is exact. `None` for a corrected chain.
    closed_form_lengths_m: Option<[f64; 3]>,
    /// Link lengths whose closed-form IK seeds the DLS of a corrected chain (m).
    seed_lengths_m: [f64; 3],
}

impl NominalArm {
    /// `Chain::paper_arm()`: the nominal lengths (0.35, 0.30, 0.10) m.
    pub fn paper() -> Self {
        Self {
            chain: Chain::paper_arm(),
            closed_form_lengths_m: Some(PAPER_ARM_LENGTHS_M),
            seed_lengths_m: PAPER_ARM_LENGTHS_M,
        }
    }

    /// `Chain::paper_arm_with_lengths(lengths_m)` (m).
    pub fn with_lengths(lengths_m: [f64; 3]) -> Result<Self, StudyError> {
        Ok(Self {
            chain: Chain::paper_arm_with_lengths(lengths_m)?,
            closed_form_lengths_m: Some(lengths_m),
            seed_lengths_m: lengths_m,
        })
    }

    /// A corrected chain (e.g. the nominal one with a bundle fit's kinematic corrections):
    /// FK by the chain, IK by damped least squares seeded with this arm's closed form.
    pub fn corrected(&self, chain: Chain) -> Self {
        Self {
            chain,
            closed_form_lengths_m: None,
            seed_lengths_m: self.seed_lengths_m,
        }
    }

    /// The chain.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// Joint limits (min, max) of the chain (rad).
    pub fn limits_rad(&self) -> Vec<(f64, f64)> {
        self.chain
            .joints()
            .iter()
            .map(|j| (j.limits().lower, j.limits().upper))
            .collect()
    }

    /// Fiducial (= tool point) position (m, world) at joints `q` (rad).
    pub fn fk(&self, q: &[f64]) -> Result<Vector3<f64>, StudyError> {
        Ok(self.chain.fiducial_position(q)?)
    }

    /// Orientation of the flange (world from flange): x along the last link.
    pub fn flange_rotation(&self, q: &[f64]) -> Result<Rotation3<f64>, StudyError> {
        Ok(self
            .chain
            .world_from_flange(q)?
            .rotation
            .to_rotation_matrix())
    }

    /// Joints putting the tool point on `target_m` (m, world) with tool pitch
    /// `tool_pitch_rad` below horizontal, elbow up (`q3 > 0`) or down. Unreachable targets are
    /// an error saying by how much.
    pub fn ik(
        &self,
        target_m: &Vector3<f64>,
        tool_pitch_rad: f64,
        elbow_up: bool,
    ) -> Result<[f64; 4], StudyError> {
        if let Some(l) = self.closed_form_lengths_m {
            return Ok(paper_arm_ik(l, target_m, tool_pitch_rad, elbow_up)?);
        }
        let seed = paper_arm_ik(self.seed_lengths_m, target_m, tool_pitch_rad, elbow_up)
            .unwrap_or([0.0, 0.3, if elbow_up { 1.0 } else { -1.0 }, 0.3]);
        let opts = IkOptions {
            orientation: Some(OrientationConstraint::ToolPitch(tool_pitch_rad)),
            position_tolerance_m: CORRECTED_IK_TOLERANCE,
            orientation_tolerance_rad: CORRECTED_IK_TOLERANCE,
            restarts: 8,
            ..IkOptions::default()
        }
        .with_branch(Branch::Require(JointSign {
            joint: 2,
            positive: elbow_up,
        }));
        let q = self.chain.solve_ik(target_m, &seed, &opts)?.q;
        q.try_into().map_err(|q: Vec<f64>| {
            StudyError::Mock(MockError::JointCount {
                what: "corrected paper arm IK".into(),
                expected: 4,
                got: q.len(),
            })
        })
    }
}

/// Kinematics the study's IK can be asked of: the nominal arm (`hips::kinematics`) and the
/// simulator's truth arm (closed form).
pub trait StudyKinematics {
    /// IK at `tool_pitch_rad`, elbow up or down (rad, m, world).
    fn ik_at(
        &self,
        target_m: &Vector3<f64>,
        tool_pitch_rad: f64,
        elbow_up: bool,
    ) -> Result<[f64; 4], StudyError>;
    /// Joint limits (rad).
    fn joint_limits_rad(&self) -> Vec<(f64, f64)>;
}

impl StudyKinematics for NominalArm {
    fn ik_at(
        &self,
        target_m: &Vector3<f64>,
        tool_pitch_rad: f64,
        elbow_up: bool,
    ) -> Result<[f64; 4], StudyError> {
        self.ik(target_m, tool_pitch_rad, elbow_up)
    }
    fn joint_limits_rad(&self) -> Vec<(f64, f64)> {
        self.limits_rad()
    }
}

impl StudyKinematics for PaperArm {
    fn ik_at(
        &self,
        target_m: &Vector3<f64>,
        tool_pitch_rad: f64,
        elbow_up: bool,
    ) -> Result<[f64; 4], StudyError> {
        Ok(self.ik(target_m, tool_pitch_rad, elbow_up)?)
    }
    fn joint_limits_rad(&self) -> Vec<(f64, f64)> {
        self.limits_rad()
    }
}

/// The study's nominal arm as `hips` kinematics ([`hips::planner::Kinematics`]): FK by the
/// chain, IK by [`NominalArm::ik`] at the study's tool pitch on the elbow-up branch, and a
/// chain that can be corrected — what the bundle estimator (`hips::estimate::BundleEstimator`)
/// needs to move with the corrected chain.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyIk {
    /// The arm (nominal or corrected).
    pub arm: NominalArm,
    /// Tool pitch of every IK solution (rad below horizontal).
    pub tool_pitch_rad: f64,
}

impl hips::planner::Kinematics for StudyIk {
    fn dof(&self) -> usize {
        self.arm.chain.dof()
    }

    fn fiducial_position(&self, q: &[f64]) -> hips::Result<Vector3<f64>> {
        self.arm.chain.fiducial_position(q)
    }

    fn inverse(
        &self,
        target_m: &Vector3<f64>,
        _tool_axis: Option<&Vector3<f64>>,
        _seed: &[f64],
    ) -> hips::Result<Vec<f64>> {
        match self.arm.ik(target_m, self.tool_pitch_rad, true) {
            Ok(q) => Ok(q.to_vec()),
            Err(StudyError::Hips(e) | StudyError::Mock(MockError::Hips(e))) => Err(e),
            Err(e) => Err(hips::HipsError::Unreachable {
                target_m: [target_m[0], target_m[1], target_m[2]],
                distance_m: f64::NAN,
                reason: e.to_string(),
            }),
        }
    }

    fn lower_limits_rad(&self) -> Option<Vec<f64>> {
        Some(self.arm.limits_rad().iter().map(|l| l.0).collect())
    }

    fn chain(&self) -> Option<&Chain> {
        Some(&self.arm.chain)
    }

    fn with_chain(&self, chain: Chain) -> Option<Self> {
        Some(Self {
            arm: self.arm.corrected(chain),
            tool_pitch_rad: self.tool_pitch_rad,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hips::kinematics::Perturbation;
    use mock_hw::paper_arm::{NOMINAL_LENGTHS_M, TRUTH_LENGTHS_M};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Unperturbed, `hips::kinematics` and the simulator's closed form agree (to rounding)
    /// in FK, flange orientation and IK, for the nominal and the truth lengths.
    #[test]
    fn chain_and_simulator_closed_form_agree() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for lengths in [NOMINAL_LENGTHS_M, TRUTH_LENGTHS_M] {
            let sim = PaperArm::new(lengths).unwrap();
            let nom = if lengths == NOMINAL_LENGTHS_M {
                NominalArm::paper()
            } else {
                NominalArm::with_lengths(lengths).unwrap()
            };
            assert_eq!(nom.limits_rad(), sim.limits_rad());
            for _ in 0..500 {
                let q: Vec<f64> = (0..4).map(|_| rng.gen_range(-3.1..3.1)).collect();
                let (a, b) = (nom.fk(&q).unwrap(), sim.fk(&q).unwrap());
                assert!((a - b).norm() < 1e-14, "{q:?}: {a} vs {b}");
                let (ra, rb) = (
                    nom.flange_rotation(&q).unwrap(),
                    sim.flange_rotation(&q).unwrap(),
                );
                assert!((ra.matrix() - rb.matrix()).norm() < 1e-14);
                let t = Vector3::new(
                    rng.gen_range(0.3..0.7),
                    rng.gen_range(-0.25..0.25),
                    rng.gen_range(0.0..0.35),
                );
                for up in [true, false] {
                    match (
                        nom.ik(&t, std::f64::consts::FRAC_PI_4, up),
                        sim.ik(&t, std::f64::consts::FRAC_PI_4, up),
                    ) {
                        (Ok(a), Ok(b)) => {
                            for k in 0..4 {
                                assert!((a[k] - b[k]).abs() < 1e-12, "{t}: {a:?} vs {b:?}");
                            }
                        }
                        (Err(_), Err(_)) => {}
                        (a, b) => panic!("{t}: reachability differs: {a:?} vs {b:?}"),
                    }
                }
            }
        }
    }

    /// A corrected chain is solved by DLS to the tolerance, on the elbow-up branch.
    #[test]
    fn corrected_chain_ik_reaches_the_target() {
        let nom = NominalArm::paper();
        let mut p = Perturbation::zero(4);
        p.origin_xyz[2].x += 0.01;
        p.tip_xyz.x += 0.005;
        p.joint_offset[2] += 0.002;
        let c = nom.corrected(nom.chain().with_perturbation(&p).unwrap());
        let t = Vector3::new(0.52, 0.1, 0.15);
        let q = c.ik(&t, std::f64::consts::FRAC_PI_4, true).unwrap();
        assert!(q[2] > 0.0);
        assert!((c.fk(&q).unwrap() - t).norm() < 1e-9);
        assert!((nom.fk(&q).unwrap() - t).norm() > 1e-3);
    }
}
