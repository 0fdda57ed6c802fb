//! Writing a [`Chain`] as a URDF robot description: what `hips calibrate` saves as
//! `kinematics.urdf` (the nominal chain with the fitted corrections applied), loadable by ROS
//! tools and by [`Chain::from_urdf_str`].
//!
//! Links `hips_base` (the world frame), one per joint (`<joint>_link`), and `hips_flange`
//! (the flange, after the tip transform, a fixed joint `hips_tip`). A joint's zero offset has
//! no URDF field: it is folded into the joint origin's rotation (origin · R(axis, offset)), so
//! the file's FK at q equals the chain's. Kinematics only (no meshes or inertia). What URDF
//! does not carry — fiducial and tool points, tool axis, `down` — is taken back from the
//! nominal chain by [`Chain::from_calibration_urdf`].

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};

use super::chain::Chain;
use super::origin::Origin;
use crate::error::{HipsError, Result};

/// Base link of a written chain.
pub const URDF_BASE_LINK: &str = "hips_base";
/// Tip link of a written chain (the flange).
pub const URDF_TIP_LINK: &str = "hips_flange";

fn origin_tag(o: &Origin) -> String {
    format!(
        "<origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/>",
        o.xyz.x, o.xyz.y, o.xyz.z, o.rpy.x, o.rpy.y, o.rpy.z
    )
}

fn xml_name(s: &str) -> String {
    s.chars()
        .map(|c| match c {
            '<' | '>' | '&' | '"' | '\'' => '_',
            c => c,
        })
        .collect()
}

impl Chain {
    /// The chain as a URDF document (links [`URDF_BASE_LINK`] … [`URDF_TIP_LINK`]); `comment`
    /// is written at the top (e.g. where the corrections came from).
    pub fn to_urdf_string(&self, comment: &str) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "<?xml version=\"1.0\"?>");
        let _ = writeln!(s, "<!-- {} -->", comment.replace("--", "- -"));
        let _ = writeln!(s, "<robot name=\"{}\">", xml_name(self.name()));
        let _ = writeln!(s, "  <link name=\"{URDF_BASE_LINK}\"/>");
        let mut parent = URDF_BASE_LINK.to_string();
        for j in self.joints() {
            let name = xml_name(j.name());
            let child = format!("{name}_link");
            let rot = UnitQuaternion::from_axis_angle(j.axis(), j.zero_offset());
            let iso = j.origin_isometry() * Isometry3::from_parts(Translation3::identity(), rot);
            let a = j.axis();
            let lim = j.limits();
            let continuous = !(lim.lower.is_finite() && lim.upper.is_finite());
            let _ = writeln!(s, "  <link name=\"{child}\"/>");
            let _ = writeln!(
                s,
                "  <joint name=\"{name}\" type=\"{}\">",
                if continuous { "continuous" } else { "revolute" }
            );
            let _ = writeln!(s, "    {}", origin_tag(&Origin::from_isometry(&iso)));
            let _ = writeln!(s, "    <parent link=\"{parent}\"/>");
            let _ = writeln!(s, "    <child link=\"{child}\"/>");
            let _ = writeln!(s, "    <axis xyz=\"{} {} {}\"/>", a.x, a.y, a.z);
            if !continuous {
                let _ = writeln!(
                    s,
                    "    <limit lower=\"{}\" upper=\"{}\" effort=\"1\" velocity=\"1\"/>",
                    lim.lower, lim.upper
                );
            }
            let _ = writeln!(s, "  </joint>");
            parent = child;
        }
        let _ = writeln!(s, "  <link name=\"{URDF_TIP_LINK}\"/>");
        let _ = writeln!(s, "  <joint name=\"hips_tip\" type=\"fixed\">");
        let _ = writeln!(s, "    {}", origin_tag(self.tip()));
        let _ = writeln!(s, "    <parent link=\"{parent}\"/>");
        let _ = writeln!(s, "    <child link=\"{URDF_TIP_LINK}\"/>");
        let _ = writeln!(s, "  </joint>");
        let _ = writeln!(s, "</robot>");
        s
    }

    /// Write [`Chain::to_urdf_string`] to `path`.
    pub fn write_urdf(&self, path: impl AsRef<Path>, comment: &str) -> Result<()> {
        let path = path.as_ref();
        std::fs::write(path, self.to_urdf_string(comment)).map_err(|e| HipsError::WriteFile {
            path: path.display().to_string(),
            reason: e.to_string(),
        })
    }

    /// A chain written by [`Chain::write_urdf`] (e.g. a calibration's `kinematics.urdf`),
    /// with what URDF does not carry — fiducial and tool points, tool axis, `down`, name —
    /// taken from `nominal`. Refuses a file whose joints (count, names) are not the nominal
    /// chain's.
    pub fn from_calibration_urdf(path: impl AsRef<Path>, nominal: &Chain) -> Result<Chain> {
        let path = path.as_ref();
        let c = Chain::from_urdf_file(path, URDF_BASE_LINK, URDF_TIP_LINK)?;
        let names =
            |c: &Chain| -> Vec<String> { c.joints().iter().map(|j| xml_name(j.name())).collect() };
        if names(&c) != names(nominal) {
            return Err(HipsError::Urdf {
                file: path.display().to_string(),
                reason: format!(
                    "joints [{}] are not the nominal chain's [{}]",
                    names(&c).join(", "),
                    names(nominal).join(", ")
                ),
            });
        }
        Ok(c.with_fiducial_of(nominal)
            .with_tool(*nominal.tool())?
            .with_tool_axis(nominal.tool_axis().into_inner())?
            .with_down(nominal.down().into_inner())?
            .with_name(nominal.name()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::Perturbation;
    use nalgebra::Vector3;

    #[test]
    fn corrected_chain_round_trips_through_urdf() {
        for nominal in [
            Chain::paper_arm()
                .with_fiducial(Vector3::new(0.01, 0.02, -0.005))
                .unwrap(),
            Chain::openmanipulator_x(),
        ] {
            let n = nominal.dof();
            let mut p = Perturbation::zero(n);
            p.origin_xyz[n - 1] += Vector3::new(0.004, -0.002, 0.001);
            p.tip_xyz.x += 0.003;
            for (i, o) in p.joint_offset.iter_mut().enumerate() {
                *o = 0.01 * (i as f64 + 1.0);
            }
            let corrected = nominal.with_perturbation(&p).unwrap();
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("kinematics.urdf");
            corrected.write_urdf(&path, "test -- corrections").unwrap();
            let back = Chain::from_calibration_urdf(&path, &nominal).unwrap();
            assert_eq!(back.name(), nominal.name());
            assert_eq!(back.down(), nominal.down());
            for k in 0..20 {
                let q: Vec<f64> = (0..n).map(|i| 0.1 * k as f64 - 0.3 * i as f64).collect();
                let a = corrected.fiducial_position(&q).unwrap();
                let b = back.fiducial_position(&q).unwrap();
                assert!((a - b).norm() < 1e-12, "{}: {a} vs {b}", nominal.name());
                let ra = corrected.world_from_flange(&q).unwrap().rotation;
                let rb = back.world_from_flange(&q).unwrap().rotation;
                assert!(ra.angle_to(&rb) < 1e-12);
            }
            for (a, b) in corrected.joints().iter().zip(back.joints()) {
                assert_eq!(a.limits(), b.limits());
            }
            // Another chain's file is refused, naming the joints.
            let e = Chain::from_calibration_urdf(
                &path,
                &Chain::paper_arm_with_lengths([0.3; 3]).unwrap(),
            )
            .map(|_| ())
            .err();
            if nominal.name() != "paper-arm" {
                assert!(e.unwrap().to_string().contains("joints"));
            }
        }
    }
}
