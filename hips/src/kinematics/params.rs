//! Kinematic parameters that can be perturbed and estimated: link translations and joint
//! zero offsets, as a flat vector.
//!
//! Layout of the parameter vector for a chain of `n` joints (`Chain::param_count() = 4n + 3`):
//!
//! | index | parameter | unit | frame |
//! |---|---|---|---|
//! | `3i .. 3i+3` (`i < n`) | translation of joint `i`'s origin (`parent_from_joint.xyz`) | m | parent of joint `i` |
//! | `3n .. 3n+3` | translation of the tip transform (`last_joint_from_flange.xyz`) | m | last joint |
//! | `3(n+1) + i` | zero offset of joint `i` | rad | — |
//!
//! Many chains have redundant parameters in this full set (a translation along a joint axis
//! of the next joint, the first joint's translation along its own axis, ...). The estimator
//! chooses the identifiable subset; [`Chain::param_names`] names every column.

use nalgebra::{DVector, Matrix3xX, Vector3};

use super::chain::Chain;
use super::fk::ChainPose;
use crate::error::{HipsError, Result};

/// A change of a chain's kinematic parameters (added to the nominal values).
#[derive(Debug, Clone, PartialEq)]
pub struct Perturbation {
    /// Added to each joint's origin translation, in the joint's parent frame (m), one per joint.
    pub origin_xyz: Vec<Vector3<f64>>,
    /// Added to the tip translation, in the last joint's frame (m).
    pub tip_xyz: Vector3<f64>,
    /// Added to each joint's zero offset (rad), one per joint.
    pub joint_offset: Vec<f64>,
}

impl Perturbation {
    /// No change, for a chain of `dof` joints.
    pub fn zero(dof: usize) -> Self {
        Self {
            origin_xyz: vec![Vector3::zeros(); dof],
            tip_xyz: Vector3::zeros(),
            joint_offset: vec![0.0; dof],
        }
    }

    /// Number of joints this perturbation is for.
    pub fn dof(&self) -> usize {
        self.joint_offset.len()
    }

    /// The parameter vector (layout in the [module docs](self)).
    pub fn to_vector(&self) -> DVector<f64> {
        let n = self.joint_offset.len();
        let mut v = DVector::zeros(4 * n + 3);
        for (i, d) in self.origin_xyz.iter().enumerate() {
            v.fixed_rows_mut::<3>(3 * i).copy_from(d);
        }
        v.fixed_rows_mut::<3>(3 * n).copy_from(&self.tip_xyz);
        for (i, d) in self.joint_offset.iter().enumerate() {
            v[3 * (n + 1) + i] = *d;
        }
        v
    }

    /// A perturbation from a parameter vector for a chain of `dof` joints. Refuses a vector
    /// of the wrong length or with non-finite values.
    pub fn from_vector(dof: usize, v: &DVector<f64>) -> Result<Self> {
        if v.len() != 4 * dof + 3 {
            return Err(HipsError::JointCount {
                what: format!(
                    "kinematic parameter vector (4·dof + 3 = {} values)",
                    4 * dof + 3
                ),
                expected: 4 * dof + 3,
                got: v.len(),
            });
        }
        if let Some((i, x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(HipsError::NotFinite {
                what: format!("kinematic parameter {i}"),
                value: *x,
            });
        }
        Ok(Self {
            origin_xyz: (0..dof)
                .map(|i| v.fixed_rows::<3>(3 * i).into_owned())
                .collect(),
            tip_xyz: v.fixed_rows::<3>(3 * dof).into_owned(),
            joint_offset: (0..dof).map(|i| v[3 * (dof + 1) + i]).collect(),
        })
    }
}

impl Chain {
    /// Number of kinematic parameters, `4·dof + 3` (layout in [`params`](self)).
    pub fn param_count(&self) -> usize {
        4 * self.dof() + 3
    }

    /// A name for each kinematic parameter, in vector order: `joint2.origin.x` (m),
    /// `tip.origin.z` (m), `joint3.zero_offset` (rad).
    pub fn param_names(&self) -> Vec<String> {
        let mut names = Vec::with_capacity(self.param_count());
        for j in self.joints() {
            for c in ["x", "y", "z"] {
                names.push(format!("{}.origin.{c}", j.name()));
            }
        }
        for c in ["x", "y", "z"] {
            names.push(format!("tip.origin.{c}"));
        }
        for j in self.joints() {
            names.push(format!("{}.zero_offset", j.name()));
        }
        names
    }

    /// The present values of the kinematic parameters, in vector order (m and rad): the
    /// joint origin translations, the tip translation, the joint zero offsets. A perturbed
    /// chain has `param_values() = nominal.param_values() + delta.to_vector()`.
    pub fn param_values(&self) -> DVector<f64> {
        let n = self.dof();
        let mut v = DVector::zeros(self.param_count());
        for (i, j) in self.joints().iter().enumerate() {
            v.fixed_rows_mut::<3>(3 * i).copy_from(&j.origin().xyz);
            v[3 * (n + 1) + i] = j.zero_offset();
        }
        v.fixed_rows_mut::<3>(3 * n).copy_from(&self.tip().xyz);
        v
    }

    /// The chain with `delta` added to its link translations and joint zero offsets.
    /// Refuses a perturbation for another number of joints or with non-finite values.
    pub fn with_perturbation(&self, delta: &Perturbation) -> Result<Chain> {
        let n = self.dof();
        if delta.origin_xyz.len() != n {
            return Err(HipsError::JointCount {
                what: "perturbation.origin_xyz".into(),
                expected: n,
                got: delta.origin_xyz.len(),
            });
        }
        if delta.joint_offset.len() != n {
            return Err(HipsError::JointCount {
                what: "perturbation.joint_offset".into(),
                expected: n,
                got: delta.joint_offset.len(),
            });
        }
        // Validates finiteness too.
        let _ = Perturbation::from_vector(n, &delta.to_vector())?;
        let mut out = self.clone();
        for (i, joint) in out.joints_mut().iter_mut().enumerate() {
            let xyz = joint.origin().xyz + delta.origin_xyz[i];
            joint.set_origin_xyz(xyz);
            let off = joint.zero_offset() + delta.joint_offset[i];
            *joint = joint.clone().with_zero_offset(off)?;
        }
        let tip = self.tip().xyz + delta.tip_xyz;
        out.set_tip_xyz(tip);
        Ok(out)
    }

    /// The fiducial position (m) at `q` and its Jacobian with respect to the kinematic
    /// parameters (3 × `param_count()`), in the world frame:
    /// `∂P/∂(origin_xyz_i) = R(world_from_parent_i)`, `∂P/∂(tip_xyz) = R(world_from_last_joint)`,
    /// `∂P/∂(zero_offset_i) = a_i × (P − o_i)`.
    pub fn fk_param_jacobian(&self, q: &[f64]) -> Result<(Vector3<f64>, Matrix3xX<f64>)> {
        self.point_param_jacobian(q, self.fiducial())
    }

    /// As [`fk_param_jacobian`](Self::fk_param_jacobian) for any point fixed in the flange
    /// frame (m), e.g. the tool point.
    pub fn point_param_jacobian(
        &self,
        q: &[f64],
        point_in_flange: &Vector3<f64>,
    ) -> Result<(Vector3<f64>, Matrix3xX<f64>)> {
        let pose = self.pose(q)?;
        Ok(self.point_param_jacobian_at(&pose, point_in_flange))
    }

    /// [`point_param_jacobian`](Self::point_param_jacobian) at a pose already computed (one
    /// FK for several points of the flange, e.g. a tag's corners).
    pub fn point_param_jacobian_at(
        &self,
        pose: &ChainPose,
        point_in_flange: &Vector3<f64>,
    ) -> (Vector3<f64>, Matrix3xX<f64>) {
        let n = self.dof();
        let p = pose.point(point_in_flange);
        let mut jac = Matrix3xX::zeros(self.param_count());
        for i in 0..n {
            let r = pose.world_from_parent(i).rotation.to_rotation_matrix();
            jac.fixed_view_mut::<3, 3>(0, 3 * i).copy_from(r.matrix());
        }
        let r_last = pose.world_from_joint[n - 1].rotation.to_rotation_matrix();
        jac.fixed_view_mut::<3, 3>(0, 3 * n)
            .copy_from(r_last.matrix());
        let jq = self.position_jacobian_at(pose, &p);
        for i in 0..n {
            jac.set_column(3 * (n + 1) + i, &jq.column(i));
        }
        (p, jac)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vector_round_trip_and_names() {
        let c = Chain::paper_arm();
        let mut p = Perturbation::zero(4);
        p.origin_xyz[2] = Vector3::new(0.01, -0.002, 0.003);
        p.tip_xyz = Vector3::new(0.005, 0.0, 0.001);
        p.joint_offset[1] = 0.02;
        let v = p.to_vector();
        assert_eq!(v.len(), c.param_count());
        assert_eq!(Perturbation::from_vector(4, &v).unwrap(), p);
        let names = c.param_names();
        assert_eq!(names.len(), c.param_count());
        assert_eq!(names[6], "elbow.origin.x");
        assert_eq!(names[12], "tip.origin.x");
        assert_eq!(names[16], "shoulder.zero_offset");
        assert!(Perturbation::from_vector(3, &v).is_err());
    }

    #[test]
    fn param_jacobian_matches_finite_differences() {
        // A chain with rotations in its origins, so the frames matter.
        let c = Chain::openmanipulator_x()
            .with_fiducial(Vector3::new(0.01, 0.02, -0.01))
            .unwrap();
        let q = [0.4, -0.3, 0.5, 0.2];
        let (p0, jac) = c.fk_param_jacobian(&q).unwrap();
        assert!((p0 - c.fiducial_position(&q).unwrap()).norm() < 1e-15);
        let h = 1e-6;
        for k in 0..c.param_count() {
            let mut v = DVector::zeros(c.param_count());
            v[k] = h;
            let cp = c
                .with_perturbation(&Perturbation::from_vector(4, &v).unwrap())
                .unwrap();
            v[k] = -h;
            let cm = c
                .with_perturbation(&Perturbation::from_vector(4, &v).unwrap())
                .unwrap();
            let fd =
                (cp.fiducial_position(&q).unwrap() - cm.fiducial_position(&q).unwrap()) / (2.0 * h);
            assert!(
                (fd - jac.column(k)).norm() < 1e-8,
                "param {k}: {fd} vs {}",
                jac.column(k)
            );
        }
    }

    #[test]
    fn tool_point_param_jacobian_matches_finite_differences() {
        let c = Chain::paper_arm()
            .with_tool(Vector3::new(0.03, 0.01, -0.02))
            .unwrap();
        let q = [0.3, 0.2, 0.7, -0.5];
        let (p0, jac) = c.point_param_jacobian(&q, c.tool()).unwrap();
        assert!((p0 - c.tool_position(&q).unwrap()).norm() < 1e-15);
        let h = 1e-6;
        for k in 0..c.param_count() {
            let mut v = DVector::zeros(c.param_count());
            v[k] = h;
            let cp = c
                .with_perturbation(&Perturbation::from_vector(4, &v).unwrap())
                .unwrap();
            v[k] = -h;
            let cm = c
                .with_perturbation(&Perturbation::from_vector(4, &v).unwrap())
                .unwrap();
            let fd = (cp.tool_position(&q).unwrap() - cm.tool_position(&q).unwrap()) / (2.0 * h);
            assert!((fd - jac.column(k)).norm() < 1e-8, "param {k}");
        }
    }

    #[test]
    fn paper_truth_arm_is_a_perturbation() {
        let nominal = Chain::paper_arm();
        let truth = Chain::paper_arm_with_lengths([0.36, 0.306, 0.105]).unwrap();
        let mut p = Perturbation::zero(4);
        p.origin_xyz[2].x = 0.010;
        p.origin_xyz[3].x = 0.006;
        p.tip_xyz.x = 0.005;
        let perturbed = nominal.with_perturbation(&p).unwrap();
        let dv = perturbed.param_values() - nominal.param_values() - p.to_vector();
        assert!(dv.norm() < 1e-15);
        assert!((nominal.param_values()[6] - 0.35).abs() < 1e-15);
        let q = [0.2, 0.3, 0.8, -0.4];
        let a = perturbed.fiducial_position(&q).unwrap();
        let b = truth.fiducial_position(&q).unwrap();
        assert!((a - b).norm() < 1e-12);
    }
}
