//! Forward kinematics and the geometric Jacobian of a [`Chain`].

use nalgebra::{Isometry3, Matrix3xX, Matrix6xX, Translation3, UnitQuaternion, Vector3};

use super::chain::Chain;
use crate::error::Result;

/// Every frame of a chain at one joint vector, in the world frame: computed once, then
/// queried for points, axes and Jacobians.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainPose {
    /// `world_from_joint[i]`: the frame of joint `i` (after its rotation).
    pub world_from_joint: Vec<Isometry3<f64>>,
    /// `world_from_flange`.
    pub world_from_flange: Isometry3<f64>,
}

impl ChainPose {
    /// The world frame of the parent of joint `i` (world for `i = 0`).
    pub fn world_from_parent(&self, i: usize) -> Isometry3<f64> {
        if i == 0 {
            Isometry3::identity()
        } else {
            self.world_from_joint[i - 1]
        }
    }

    /// Position of a point given in the flange frame (m), in the world frame.
    pub fn point(&self, point_in_flange: &Vector3<f64>) -> Vector3<f64> {
        self.world_from_flange
            .transform_point(&(*point_in_flange).into())
            .coords
    }

    /// Origin of joint `i` in the world frame (m).
    pub fn joint_origin(&self, i: usize) -> Vector3<f64> {
        self.world_from_joint[i].translation.vector
    }

    /// Rotation axis of joint `i` in the world frame (unit).
    pub fn joint_axis(&self, chain: &Chain, i: usize) -> Vector3<f64> {
        self.world_from_joint[i].rotation * chain.joints()[i].axis().into_inner()
    }
}

impl Chain {
    /// All frames at joint values `q` (rad). Errors if `q` has the wrong length or a
    /// non-finite value. Limits are not checked (FK is valid anywhere).
    pub fn pose(&self, q: &[f64]) -> Result<ChainPose> {
        self.check_joint_vector(q, "joint angles")?;
        let mut frames = Vec::with_capacity(self.dof());
        let mut world_from_parent = Isometry3::identity();
        for (joint, &qi) in self.joints().iter().zip(q) {
            let rot = UnitQuaternion::from_axis_angle(joint.axis(), qi + joint.zero_offset());
            let world_from_joint = world_from_parent
                * joint.origin_isometry()
                * Isometry3::from_parts(Translation3::identity(), rot);
            frames.push(world_from_joint);
            world_from_parent = world_from_joint;
        }
        Ok(ChainPose {
            world_from_flange: world_from_parent * self.tip_isometry(),
            world_from_joint: frames,
        })
    }

    /// The flange pose `world_from_flange` at joint values `q` (rad).
    pub fn world_from_flange(&self, q: &[f64]) -> Result<Isometry3<f64>> {
        Ok(self.pose(q)?.world_from_flange)
    }

    /// World position (m) of a point given in the flange frame, at joint values `q` (rad).
    pub fn point_position(
        &self,
        q: &[f64],
        point_in_flange: &Vector3<f64>,
    ) -> Result<Vector3<f64>> {
        Ok(self.pose(q)?.point(point_in_flange))
    }

    /// World position of the fiducial (m) at joint values `q` (rad): the `P(Θ)` of the
    /// paper's eq. (1).
    pub fn fiducial_position(&self, q: &[f64]) -> Result<Vector3<f64>> {
        self.point_position(q, self.fiducial())
    }

    /// World position of the tool point (m) at joint values `q` (rad).
    pub fn tool_position(&self, q: &[f64]) -> Result<Vector3<f64>> {
        self.point_position(q, self.tool())
    }

    /// The tool axis in the world frame (unit) at joint values `q` (rad).
    pub fn tool_axis_world(&self, q: &[f64]) -> Result<Vector3<f64>> {
        Ok(self.pose(q)?.world_from_flange.rotation * self.tool_axis().into_inner())
    }

    /// Tool pitch (rad) at `q`: the angle of the tool axis below the plane normal to
    /// [`down`](Chain::down), positive below.
    pub fn tool_pitch(&self, q: &[f64]) -> Result<f64> {
        let t = self.tool_axis_world(q)?;
        Ok(t.dot(self.down()).clamp(-1.0, 1.0).asin())
    }

    /// Position Jacobian (3 × n, m/rad) of a point fixed in the flange frame: column `i` is
    /// `∂p/∂q_i = a_i × (p − o_i)` in the world frame.
    pub fn position_jacobian(
        &self,
        q: &[f64],
        point_in_flange: &Vector3<f64>,
    ) -> Result<Matrix3xX<f64>> {
        let pose = self.pose(q)?;
        Ok(self.position_jacobian_at(&pose, &pose.point(point_in_flange)))
    }

    /// Geometric Jacobian (6 × n) of a point fixed in the flange frame, in the world frame:
    /// rows 0–2 the point's linear velocity (m/rad), rows 3–5 the flange's angular velocity
    /// (rad/rad).
    pub fn geometric_jacobian(
        &self,
        q: &[f64],
        point_in_flange: &Vector3<f64>,
    ) -> Result<Matrix6xX<f64>> {
        let pose = self.pose(q)?;
        let p = pose.point(point_in_flange);
        let mut j = Matrix6xX::zeros(self.dof());
        for i in 0..self.dof() {
            let a = pose.joint_axis(self, i);
            let v = a.cross(&(p - pose.joint_origin(i)));
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
            j.fixed_view_mut::<3, 1>(3, i).copy_from(&a);
        }
        Ok(j)
    }

    /// Position Jacobian (3 × n) of the fiducial.
    pub fn fiducial_jacobian(&self, q: &[f64]) -> Result<Matrix3xX<f64>> {
        self.position_jacobian(q, self.fiducial())
    }

    /// Position Jacobian (3 × n) of the tool point.
    pub fn tool_jacobian(&self, q: &[f64]) -> Result<Matrix3xX<f64>> {
        self.position_jacobian(q, self.tool())
    }

    /// Position Jacobian (3 × n) of the world point `p` (rigidly attached to the flange) at an
    /// already computed pose.
    pub fn position_jacobian_at(&self, pose: &ChainPose, p: &Vector3<f64>) -> Matrix3xX<f64> {
        let mut j = Matrix3xX::zeros(self.dof());
        for i in 0..self.dof() {
            let a = pose.joint_axis(self, i);
            j.set_column(i, &a.cross(&(p - pose.joint_origin(i))));
        }
        j
    }
}

#[cfg(test)]
mod tests {
    use super::super::chain::{Joint, JointLimits};
    use super::super::origin::Origin;
    use super::*;

    /// A 5-joint chain with non-trivial rotations and offsets everywhere.
    fn twisted_chain() -> Chain {
        let mk = |n: &str, xyz: [f64; 3], rpy: [f64; 3], axis: [f64; 3]| {
            Joint::revolute(
                n,
                Origin::new(Vector3::from(xyz), Vector3::from(rpy)),
                Vector3::from(axis),
                JointLimits::unlimited(),
            )
            .unwrap()
        };
        let joints = vec![
            mk("a", [0.01, 0.02, 0.1], [0.1, 0.0, 0.3], [0.0, 0.0, 1.0]),
            mk("b", [0.0, 0.05, 0.2], [0.0, 0.4, 0.0], [0.0, 1.0, 0.0]),
            mk("c", [0.3, 0.0, 0.01], [0.2, -0.1, 0.5], [1.0, 1.0, 0.0]),
            mk("d", [0.2, -0.03, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
            mk("e", [0.05, 0.0, 0.02], [0.3, 0.2, 0.1], [1.0, 0.0, 0.2]),
        ];
        Chain::new(
            "twisted",
            joints,
            Origin::new(Vector3::new(0.04, 0.01, 0.0), Vector3::new(0.0, 0.5, 0.0)),
        )
        .unwrap()
        .with_fiducial(Vector3::new(0.01, 0.02, 0.03))
        .unwrap()
    }

    #[test]
    fn jacobians_match_finite_differences() {
        let c = twisted_chain();
        let q = [0.3, -0.7, 1.1, 0.4, -0.2];
        let pf = *c.fiducial();
        let j6 = c.geometric_jacobian(&q, &pf).unwrap();
        let j3 = c.fiducial_jacobian(&q).unwrap();
        let h = 1e-6;
        let r0 = c.world_from_flange(&q).unwrap().rotation;
        for i in 0..c.dof() {
            let mut qp = q;
            let mut qm = q;
            qp[i] += h;
            qm[i] -= h;
            let fd =
                (c.fiducial_position(&qp).unwrap() - c.fiducial_position(&qm).unwrap()) / (2.0 * h);
            assert!(
                (fd - j3.column(i)).norm() < 1e-8,
                "joint {i}: {fd} vs {}",
                j3.column(i)
            );
            assert!((fd - j6.fixed_view::<3, 1>(0, i)).norm() < 1e-8);
            // Angular: R(q+h) R(q)^T ≈ exp(ω h).
            let rp = c.world_from_flange(&qp).unwrap().rotation;
            let w = (rp * r0.inverse()).scaled_axis() / h;
            assert!(
                (w - j6.fixed_view::<3, 1>(3, i)).norm() < 1e-5,
                "joint {i} angular"
            );
        }
    }

    #[test]
    fn wrong_length_and_nan_refused() {
        let c = twisted_chain();
        assert!(c.pose(&[0.0; 4]).is_err());
        assert!(c.pose(&[0.0, 0.0, f64::INFINITY, 0.0, 0.0]).is_err());
    }

    #[test]
    fn zero_offset_shifts_the_joint() {
        let c = twisted_chain();
        let mut c2 = c.clone();
        c2.joints_mut()[2] = c.joints()[2].clone().with_zero_offset(0.25).unwrap();
        let q = [0.1, 0.2, 0.3, 0.4, 0.5];
        let q_shift = [0.1, 0.2, 0.55, 0.4, 0.5];
        let a = c2.fiducial_position(&q).unwrap();
        let b = c.fiducial_position(&q_shift).unwrap();
        assert!((a - b).norm() < 1e-12);
        assert!((a - c.fiducial_position(&q).unwrap()).norm() > 1e-3);
    }
}
