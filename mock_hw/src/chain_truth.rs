//! A truth arm for any serial chain (a URDF or chain-file arm such as the SO-101): the nominal
//! [`Chain`]'s geometry with each link origin moved by a seeded error of a given length, for
//! mock rigs whose `arm.kinematics` is not the paper arm.
//!
//! The forward kinematics here is the simulator's own product of transforms, written from the
//! chain's numbers (origins, axes, zero offsets, tip, tool point), so the truth it scores
//! against is not the code under test (`hips::kinematics::fk`). Joint zero errors are not part
//! of the geometry: they come through [`SimArmConfig::joint_offset_rad`](crate::SimArmConfig)
//! (link angle = encoder angle + offset), and the angles given here are link angles.
//!
//! Frames: world = the chain's base frame (m); the flange frame is the chain's (for the SO-101
//! `gripperframe`, the tool point between the jaws).

use hips::kinematics::{Chain, IkOptions, Joint, Origin};
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::MockError;
use crate::render::{Fiducial, FiducialPattern};
use crate::sim_arm::TruthKinematics;

/// One revolute joint of the truth arm: `parent_from_joint = origin · Rot(axis, q + zero)`.
#[derive(Debug, Clone, PartialEq)]
struct TruthJoint {
    origin: Isometry3<f64>,
    axis: Unit<Vector3<f64>>,
    zero_offset_rad: f64,
}

/// A printed tag fixed to the flange: where its centre sits and how it faces (flange frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlangeTag {
    /// Tag centre (m, flange frame).
    pub offset_m: Vector3<f64>,
    /// Normal of the printed face, pointing out of the print (unit, flange frame).
    pub normal: Vector3<f64>,
    /// Direction of the pattern's rows (unit, flange frame, ⊥ `normal`); the columns run
    /// along `normal × up`.
    pub up: Vector3<f64>,
}

/// The truth geometry of a serial arm: the nominal chain with its link origins moved.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainTruth {
    joints: Vec<TruthJoint>,
    /// `last_joint_from_flange`.
    tip: Isometry3<f64>,
    /// Tool point in the flange frame (m).
    tool_m: Vector3<f64>,
    /// Origin translation errors applied: joint origins 1.. then the tip (m, parent frames).
    errors_m: Vec<Vector3<f64>>,
    /// The perturbed geometry as a `hips` chain, for choosing reachable targets only
    /// ([`ChainTruth::ik`]); never used for the truth FK.
    chain: Chain,
    limits_rad: Vec<(f64, f64)>,
}

fn isometry(o: &Origin) -> Isometry3<f64> {
    // URDF rpy: R = Rz(yaw)·Ry(pitch)·Rx(roll), fixed axes.
    let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), o.rpy.z)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), o.rpy.y)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), o.rpy.x);
    Isometry3::from_parts(Translation3::from(o.xyz), r)
}

/// A seeded random direction (unit), uniform on the sphere.
fn direction(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        );
        let n = v.norm();
        if n > 0.1 && n <= 1.0 {
            return v / n;
        }
    }
}

impl ChainTruth {
    /// The truth arm of `nominal` with link errors: entry `k` of `link_error_mm` is the length
    /// (mm) of the translation error of the `k`-th link origin after the base, in seeded
    /// random directions (uniform on the sphere, from `seed`) in the parent frame. The link
    /// origins are the origins of joints 1 … n−1 and then the tip (the flange): an n-joint
    /// chain has n of them (for the SO-101: shoulder_lift, elbow_flex, wrist_flex, wrist_roll,
    /// gripperframe). Missing entries are 0; the first joint's origin (the arm's place on its
    /// base) is not moved. Extra entries or non-finite values are refused.
    pub fn perturbed(nominal: &Chain, link_error_mm: &[f64], seed: u64) -> Result<Self, MockError> {
        let n = nominal.dof();
        if link_error_mm.len() > n {
            return Err(MockError::Config(format!(
                "mock.link_error_mm has {} values; chain `{}` has {n} link origins after the \
                 base (joints 1..{} and the tip)",
                link_error_mm.len(),
                nominal.name(),
                n - 1
            )));
        }
        if let Some(v) = link_error_mm.iter().find(|v| !v.is_finite()) {
            return Err(MockError::NotFinite {
                what: "mock.link_error_mm".into(),
                value: *v,
            });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let errors_m: Vec<Vector3<f64>> = (0..n)
            .map(|k| {
                // Draw for every origin so entry k's direction does not depend on the others.
                let d = direction(&mut rng);
                d * link_error_mm.get(k).copied().unwrap_or(0.0) / 1000.0
            })
            .collect();
        Self::with_errors(nominal, errors_m)
    }

    /// The nominal chain's geometry unchanged (the truth equals the nominal).
    pub fn nominal(nominal: &Chain) -> Result<Self, MockError> {
        Self::with_errors(nominal, vec![Vector3::zeros(); nominal.dof()])
    }

    fn with_errors(nominal: &Chain, errors_m: Vec<Vector3<f64>>) -> Result<Self, MockError> {
        let n = nominal.dof();
        let moved = |k: usize| errors_m.get(k).copied().unwrap_or_else(Vector3::zeros);
        let mut joints = Vec::with_capacity(n);
        let mut chain_joints: Vec<Joint> = Vec::with_capacity(n);
        for (i, j) in nominal.joints().iter().enumerate() {
            let mut origin = *j.origin();
            if i > 0 {
                origin.xyz += moved(i - 1);
            }
            joints.push(TruthJoint {
                origin: isometry(&origin),
                axis: *j.axis(),
                zero_offset_rad: j.zero_offset(),
            });
            chain_joints.push(
                Joint::revolute(j.name(), origin, j.axis().into_inner(), *j.limits())?
                    .with_zero_offset(j.zero_offset())?,
            );
        }
        let mut tip = *nominal.tip();
        tip.xyz += moved(n - 1);
        let chain = Chain::new(format!("{} (truth)", nominal.name()), chain_joints, tip)?
            .with_fiducial_of(nominal)
            .with_tool(*nominal.tool())?
            .with_tool_axis(nominal.tool_axis().into_inner())?
            .with_down(nominal.down().into_inner())?;
        let limits_rad = nominal
            .joints()
            .iter()
            .map(|j| (j.limits().lower, j.limits().upper))
            .collect();
        Ok(Self {
            joints,
            tip: isometry(&tip),
            tool_m: *nominal.tool(),
            errors_m,
            chain,
            limits_rad,
        })
    }

    /// The origin translation errors applied (m, each in its parent frame): joint origins
    /// 1 … n−1, then the tip.
    pub fn link_errors_m(&self) -> &[Vector3<f64>] {
        &self.errors_m
    }

    /// The joint limits of the nominal chain (rad), for the simulated servos.
    pub fn limits_rad(&self) -> Vec<(f64, f64)> {
        self.limits_rad.clone()
    }

    /// The perturbed geometry as a `hips` chain (for IK only, see [`ChainTruth::ik`]).
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// `world_from_flange` at link angles `q_rad` (m, rad), by the simulator's own product of
    /// transforms.
    pub fn world_from_flange(&self, q_rad: &[f64]) -> Result<Isometry3<f64>, MockError> {
        if q_rad.len() != self.joints.len() {
            return Err(MockError::JointCount {
                what: "chain truth arm joints".into(),
                expected: self.joints.len(),
                got: q_rad.len(),
            });
        }
        let mut pose = Isometry3::identity();
        for (i, (j, q)) in self.joints.iter().zip(q_rad).enumerate() {
            if !q.is_finite() {
                return Err(MockError::NotFinite {
                    what: format!("chain truth arm q{i}"),
                    value: *q,
                });
            }
            pose =
                pose * j.origin * UnitQuaternion::from_axis_angle(&j.axis, q + j.zero_offset_rad);
        }
        Ok(pose * self.tip)
    }

    /// The tool point (m, world) at link angles `q_rad`.
    pub fn tool_position(&self, q_rad: &[f64]) -> Result<Vector3<f64>, MockError> {
        Ok(self
            .world_from_flange(q_rad)?
            .transform_point(&self.tool_m.into())
            .coords)
    }

    /// The tag `tag` on the flange at link angles `q_rad`, as the renderer draws it; `None`
    /// where the pose cannot be computed (wrong joint count, NaN) or the tag's axes are not
    /// perpendicular unit directions.
    pub fn flange_fiducial(
        &self,
        q_rad: &[f64],
        tag: &FlangeTag,
        size_m: f64,
        pattern: FiducialPattern,
    ) -> Option<Fiducial> {
        let pose = self.world_from_flange(q_rad).ok()?;
        let n = tag.normal.try_normalize(1e-9)?;
        let up = tag.up.try_normalize(1e-9)?;
        if n.dot(&up).abs() > 1e-6 {
            return None;
        }
        Some(Fiducial {
            center: pose.transform_point(&tag.offset_m.into()).coords,
            s_axis: pose.rotation * n.cross(&up),
            t_axis: pose.rotation * up,
            size_m,
            pattern,
        })
    }

    /// Link angles (rad) that put the truth tool point on `target_m` (world, m) under `opts`
    /// (e.g. the approach pitch), from `seed`: `hips`' IK on the perturbed chain. For choosing
    /// targets the truth arm reaches; the simulation itself never uses it.
    pub fn ik(
        &self,
        target_m: &Vector3<f64>,
        seed: &[f64],
        opts: &IkOptions,
    ) -> Result<Vec<f64>, MockError> {
        let s = self.chain.solve_ik(target_m, seed, opts)?;
        if s.near_singular {
            return Err(MockError::Unreachable {
                target_m: [target_m.x, target_m.y, target_m.z],
                reason: format!("near a singular pose (condition {:.0})", s.condition),
            });
        }
        Ok(s.q)
    }
}

impl TruthKinematics for ChainTruth {
    fn joint_count(&self) -> usize {
        self.joints.len()
    }
    /// The flange origin (the fiducial of a [`ChainTruth`] is placed by the scene).
    fn fiducial_position(&self, q_rad: &[f64]) -> Result<Vector3<f64>, MockError> {
        Ok(self.world_from_flange(q_rad)?.translation.vector)
    }
    fn tool_position(&self, q_rad: &[f64]) -> Result<Vector3<f64>, MockError> {
        ChainTruth::tool_position(self, q_rad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hips::kinematics::OrientationConstraint;

    fn so101() -> Chain {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../presets/so101.urdf");
        Chain::from_urdf_file(path, "base", "gripperframe").unwrap()
    }

    const Q: [[f64; 5]; 3] = [
        [0.0, 0.0, 0.0, 0.0, 0.0],
        [0.3, -0.5, 0.7, 0.9, -1.1],
        [-1.2, 0.8, -1.0, 0.4, 2.0],
    ];

    #[test]
    fn without_errors_the_truth_is_the_nominal_chain() {
        let chain = so101();
        let truth = ChainTruth::perturbed(&chain, &[], 7).unwrap();
        for q in Q {
            let a = truth.world_from_flange(&q).unwrap();
            let b = chain.world_from_flange(&q).unwrap();
            assert!((a.translation.vector - b.translation.vector).norm() < 1e-12);
            assert!(a.rotation.angle_to(&b.rotation) < 1e-9);
            let t = truth.tool_position(&q).unwrap();
            assert!((t - chain.tool_position(&q).unwrap()).norm() < 1e-12);
        }
        assert_eq!(truth, ChainTruth::nominal(&chain).unwrap());
    }

    #[test]
    fn errors_are_seeded_of_the_asked_length_and_move_the_tool() {
        let chain = so101();
        let errors = [3.0, 2.0, 2.0, 1.5, 2.5];
        let a = ChainTruth::perturbed(&chain, &errors, 11).unwrap();
        let b = ChainTruth::perturbed(&chain, &errors, 11).unwrap();
        let c = ChainTruth::perturbed(&chain, &errors, 12).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        for (e, want) in a.link_errors_m().iter().zip(errors) {
            assert!((e.norm() * 1000.0 - want).abs() < 1e-9);
        }
        // The tool moves by no more than the sum of the errors, and by something.
        for q in Q {
            let d = (a.tool_position(&q).unwrap() - chain.tool_position(&q).unwrap()).norm();
            assert!(d > 1e-4 && d <= 0.011 + 1e-12, "{d}");
        }
        // The truth chain for IK holds the same geometry as the truth FK.
        for q in Q {
            let p = a.chain().tool_position(&q).unwrap();
            assert!((p - a.tool_position(&q).unwrap()).norm() < 1e-12);
        }
        assert!(ChainTruth::perturbed(&chain, &[1.0; 6], 1).is_err());
        assert!(ChainTruth::perturbed(&chain, &[f64::NAN], 1).is_err());
    }

    #[test]
    fn truth_ik_reaches_a_table_top_target_at_the_approach_pitch() {
        let chain = so101().with_tool_axis(-Vector3::y()).unwrap();
        let truth = ChainTruth::perturbed(&chain, &[3.0, 2.0, 2.0, 1.5, 2.5], 3).unwrap();
        let target = Vector3::new(0.03, -0.25, 0.06);
        let opts = IkOptions::tool_pitch(std::f64::consts::FRAC_PI_4);
        let seed = [0.0, -0.3, 0.3, 1.0, 0.0];
        let q = truth.ik(&target, &seed, &opts).unwrap();
        assert!((truth.tool_position(&q).unwrap() - target).norm() < 1e-6);
        let axis = truth.world_from_flange(&q).unwrap().rotation * -Vector3::y();
        let pitch = (-axis.z).asin();
        assert!(
            (pitch - std::f64::consts::FRAC_PI_4).abs() < 1e-5,
            "{pitch}"
        );
        assert!(matches!(
            opts.orientation,
            Some(OrientationConstraint::ToolPitch(_))
        ));
    }

    #[test]
    fn the_tag_turns_with_the_flange() {
        let chain = so101();
        let truth = ChainTruth::nominal(&chain).unwrap();
        let tag = FlangeTag {
            offset_m: Vector3::new(0.0, 0.05, 0.03),
            normal: Vector3::z(),
            up: -Vector3::y(),
        };
        let q = Q[1];
        let f = truth
            .flange_fiducial(&q, &tag, 0.03, FiducialPattern::Disc)
            .unwrap();
        let pose = chain.world_from_flange(&q).unwrap();
        assert!((f.center - pose.transform_point(&tag.offset_m.into()).coords).norm() < 1e-12);
        // The pattern's columns × rows point into the print: the face looks along −(s × t).
        assert!((f.s_axis.cross(&f.t_axis) + pose.rotation * tag.normal).norm() < 1e-12);
        let bad = FlangeTag {
            up: tag.normal,
            ..tag
        };
        assert!(truth
            .flange_fiducial(&q, &bad, 0.03, FiducialPattern::Disc)
            .is_none());
    }
}
