//! Loading a [`Chain`] from a URDF robot description (parsed with the `urdf-rs` crate).
//!
//! The chain runs from a chosen base link to a chosen tip link. Revolute and continuous joints
//! become chain joints (continuous: no limits); fixed joints are folded into the next joint's
//! origin, or into the tip transform after the last moving joint. Any other joint type on the
//! path (prismatic, floating, planar, spherical) and mimic joints are refused, naming the joint.
//! The world frame is the base link's frame; the flange is the tip link's frame. URDF is z-up
//! (REP 103), so `down` is −z; fiducial and tool start at the tip link's origin.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::chain::{Chain, Joint, JointLimits};
use super::origin::Origin;
use crate::error::{HipsError, Result};

fn pose_isometry(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [r, pi, ya] = p.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, pi, ya),
    )
}

fn type_name(t: &urdf_rs::JointType) -> &'static str {
    match t {
        urdf_rs::JointType::Revolute => "revolute",
        urdf_rs::JointType::Continuous => "continuous",
        urdf_rs::JointType::Prismatic => "prismatic",
        urdf_rs::JointType::Fixed => "fixed",
        urdf_rs::JointType::Floating => "floating",
        urdf_rs::JointType::Planar => "planar",
        urdf_rs::JointType::Spherical => "spherical",
    }
}

impl Chain {
    /// The chain from `base_link` to `tip_link` of the URDF document `xml`.
    /// Errors: [`HipsError::Urdf`] for unparsable XML, unknown links, a tip not below the base,
    /// unusable values; [`HipsError::UnsupportedJoint`] naming a prismatic (or other) joint on
    /// the path.
    pub fn from_urdf_str(xml: &str, base_link: &str, tip_link: &str) -> Result<Chain> {
        Self::from_urdf_named(xml, base_link, tip_link, "string")
    }

    /// As [`from_urdf_str`](Self::from_urdf_str), reading the file at `path`.
    pub fn from_urdf_file(
        path: impl AsRef<Path>,
        base_link: &str,
        tip_link: &str,
    ) -> Result<Chain> {
        let path = path.as_ref();
        let xml = std::fs::read_to_string(path).map_err(|e| HipsError::ReadFile {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_urdf_named(&xml, base_link, tip_link, &path.display().to_string())
    }

    fn from_urdf_named(xml: &str, base_link: &str, tip_link: &str, file: &str) -> Result<Chain> {
        let err = |reason: String| HipsError::Urdf {
            file: file.to_string(),
            reason,
        };
        let robot = urdf_rs::read_from_string(xml).map_err(|e| err(e.to_string()))?;
        for link in [base_link, tip_link] {
            if !robot.links.iter().any(|l| l.name == link) {
                return Err(err(format!("no link named `{link}`")));
            }
        }
        let by_child: HashMap<&str, &urdf_rs::Joint> = robot
            .joints
            .iter()
            .map(|j| (j.child.link.as_str(), j))
            .collect();
        let mut path = Vec::new();
        let mut cur = tip_link;
        while cur != base_link {
            let Some(j) = by_child.get(cur) else {
                return Err(err(format!(
                    "tip link `{tip_link}` is not below base link `{base_link}` (reached root link `{cur}`)"
                )));
            };
            if path.len() > robot.joints.len() {
                return Err(err(format!("the joints above `{tip_link}` form a cycle")));
            }
            path.push(*j);
            cur = j.parent.link.as_str();
        }
        path.reverse();

        let mut joints = Vec::new();
        let mut acc = Isometry3::identity();
        for j in path {
            let origin = pose_isometry(&j.origin);
            if origin.translation.vector.iter().any(|v| !v.is_finite())
                || origin.rotation.coords.iter().any(|v| !v.is_finite())
            {
                return Err(err(format!("joint `{}` has a non-finite origin", j.name)));
            }
            match j.joint_type {
                urdf_rs::JointType::Fixed => acc *= origin,
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    if j.mimic.is_some() {
                        return Err(err(format!(
                            "joint `{}` mimics another joint; a serial chain needs independent joints",
                            j.name
                        )));
                    }
                    let limits = if j.joint_type == urdf_rs::JointType::Continuous {
                        JointLimits::unlimited()
                    } else {
                        let (lo, hi) = (j.limit.lower, j.limit.upper);
                        if lo == 0.0 && hi == 0.0 {
                            return Err(err(format!(
                                "revolute joint `{}` has no usable <limit> (lower = upper = 0)",
                                j.name
                            )));
                        }
                        JointLimits::new(lo, hi, &format!("joint `{}` limit", j.name))
                            .map_err(|e| err(e.to_string()))?
                    };
                    let axis = Vector3::from(j.axis.xyz.0);
                    let joint = Joint::revolute(
                        j.name.clone(),
                        Origin::from_isometry(&(acc * origin)),
                        axis,
                        limits,
                    )
                    .map_err(|e| err(e.to_string()))?;
                    joints.push(joint);
                    acc = Isometry3::identity();
                }
                ref other => {
                    return Err(HipsError::UnsupportedJoint {
                        file: file.to_string(),
                        joint: j.name.clone(),
                        joint_type: type_name(other).to_string(),
                    })
                }
            }
        }
        if joints.is_empty() {
            return Err(err(format!(
                "no revolute or continuous joint between `{base_link}` and `{tip_link}`"
            )));
        }
        Chain::new(robot.name.clone(), joints, Origin::from_isometry(&acc))
            .map_err(|e| err(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = r#"<?xml version="1.0"?>
<robot name="small">
  <link name="world"/>
  <link name="base"/>
  <link name="l1"/>
  <link name="l2"/>
  <link name="hand"/>
  <link name="finger"/>
  <joint name="mount" type="fixed">
    <parent link="world"/><child link="base"/>
    <origin xyz="0 0 0.05" rpy="0 0 0.3"/>
  </joint>
  <joint name="j1" type="continuous">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0.01 0 0.02"/>
    <axis xyz="0 0 1"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.1" rpy="0.2 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1" upper="1.5" effort="1" velocity="1"/>
  </joint>
  <joint name="wristmount" type="fixed">
    <parent link="l2"/><child link="hand"/>
    <origin xyz="0.2 0 0" rpy="0 0.1 0"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="hand"/><child link="finger"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.02" effort="1" velocity="1"/>
  </joint>
</robot>"#;

    #[test]
    fn folds_fixed_joints() {
        let c = Chain::from_urdf_str(SMALL, "world", "hand").unwrap();
        assert_eq!(c.dof(), 2);
        assert_eq!(c.joints()[0].name(), "j1");
        assert_eq!(c.joints()[0].limits(), &JointLimits::unlimited());
        assert_eq!(c.joints()[1].limits().upper, 1.5);
        // Compare with the transforms composed by hand.
        let q = [0.4, -0.6];
        let rot = |axis: Vector3<f64>, a: f64| {
            Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), a),
            )
        };
        let o = |x: f64, y: f64, z: f64, r: f64, p: f64, yw: f64| {
            Origin::new(Vector3::new(x, y, z), Vector3::new(r, p, yw)).isometry()
        };
        let expect = o(0.0, 0.0, 0.05, 0.0, 0.0, 0.3)
            * o(0.01, 0.0, 0.02, 0.0, 0.0, 0.0)
            * rot(Vector3::z(), q[0])
            * o(0.0, 0.0, 0.1, 0.2, 0.0, 0.0)
            * rot(Vector3::y(), q[1])
            * o(0.2, 0.0, 0.0, 0.0, 0.1, 0.0);
        let got = c.world_from_flange(&q).unwrap();
        assert!((got.translation.vector - expect.translation.vector).norm() < 1e-12);
        assert!(got.rotation.angle_to(&expect.rotation) < 1e-12);
        // Sub-chain from an inner link.
        let c2 = Chain::from_urdf_str(SMALL, "l1", "l2").unwrap();
        assert_eq!(c2.dof(), 1);
    }

    #[test]
    fn prismatic_names_the_joint() {
        let e = Chain::from_urdf_str(SMALL, "world", "finger").unwrap_err();
        match e {
            HipsError::UnsupportedJoint {
                joint, joint_type, ..
            } => {
                assert_eq!(joint, "slide");
                assert_eq!(joint_type, "prismatic");
            }
            other => panic!("{other}"),
        }
    }

    #[test]
    fn bad_links_and_xml() {
        let e = Chain::from_urdf_str(SMALL, "world", "nope")
            .unwrap_err()
            .to_string();
        assert!(e.contains("nope"), "{e}");
        let e = Chain::from_urdf_str(SMALL, "hand", "l1")
            .unwrap_err()
            .to_string();
        assert!(e.contains("not below"), "{e}");
        assert!(Chain::from_urdf_str("<robot", "a", "b").is_err());
        let e = Chain::from_urdf_str(SMALL, "hand", "hand")
            .unwrap_err()
            .to_string();
        assert!(e.contains("no revolute"), "{e}");
    }
}
