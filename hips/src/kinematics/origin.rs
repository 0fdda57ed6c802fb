//! A fixed rigid transform written URDF style: a translation and fixed-axis roll–pitch–yaw.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::error::{HipsError, Result};

/// A fixed transform `parent_from_child`, URDF style: first rotate by roll about x, pitch
/// about y, yaw about z (fixed axes, `R = Rz(yaw)·Ry(pitch)·Rx(roll)`), then translate by
/// `xyz`. Translation in metres, angles in radians, both in the parent frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Origin {
    /// Translation of the child frame's origin in the parent frame (m).
    pub xyz: Vector3<f64>,
    /// Fixed-axis roll, pitch, yaw (rad).
    pub rpy: Vector3<f64>,
}

impl Origin {
    /// The identity transform.
    pub fn identity() -> Self {
        Self {
            xyz: Vector3::zeros(),
            rpy: Vector3::zeros(),
        }
    }

    /// A pure translation (m).
    pub fn from_xyz(x: f64, y: f64, z: f64) -> Self {
        Self {
            xyz: Vector3::new(x, y, z),
            rpy: Vector3::zeros(),
        }
    }

    /// A translation (m) and a fixed-axis roll, pitch, yaw (rad).
    pub fn new(xyz: Vector3<f64>, rpy: Vector3<f64>) -> Self {
        Self { xyz, rpy }
    }

    /// Refuses NaN and infinity; `what` names the field in the error.
    pub fn validate(&self, what: &str) -> Result<()> {
        for (i, v) in self.xyz.iter().enumerate() {
            if !v.is_finite() {
                return Err(HipsError::NotFinite {
                    what: format!("{what}.xyz[{i}]"),
                    value: *v,
                });
            }
        }
        for (i, v) in self.rpy.iter().enumerate() {
            if !v.is_finite() {
                return Err(HipsError::NotFinite {
                    what: format!("{what}.rpy[{i}]"),
                    value: *v,
                });
            }
        }
        Ok(())
    }

    /// The transform as an isometry (`parent_from_child`).
    pub fn isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.xyz),
            UnitQuaternion::from_euler_angles(self.rpy.x, self.rpy.y, self.rpy.z),
        )
    }

    /// The origin of an isometry: translation and the roll, pitch, yaw of its rotation.
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        let (r, p, y) = iso.rotation.euler_angles();
        Self {
            xyz: iso.translation.vector,
            rpy: Vector3::new(r, p, y),
        }
    }
}

impl Default for Origin {
    fn default() -> Self {
        Self::identity()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn rpy_is_fixed_axis_roll_then_pitch_then_yaw() {
        // Yaw 90° maps x to y; roll 90° maps y to z.
        let yaw = Origin::new(Vector3::zeros(), Vector3::new(0.0, 0.0, FRAC_PI_2)).isometry();
        let v = yaw * Vector3::x();
        assert!((v - Vector3::y()).norm() < 1e-12);
        let roll = Origin::new(Vector3::zeros(), Vector3::new(FRAC_PI_2, 0.0, 0.0)).isometry();
        assert!((roll * Vector3::y() - Vector3::z()).norm() < 1e-12);
        // Combined: R = Rz(yaw) Ry(pitch) Rx(roll): roll acts first.
        let both =
            Origin::new(Vector3::zeros(), Vector3::new(FRAC_PI_2, 0.0, FRAC_PI_2)).isometry();
        // y -roll-> z -yaw-> z.
        assert!((both * Vector3::y() - Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn isometry_round_trip() {
        let o = Origin::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.3, -0.4, 1.2));
        let back = Origin::from_isometry(&o.isometry());
        assert!((back.xyz - o.xyz).norm() < 1e-12);
        assert!((back.rpy - o.rpy).norm() < 1e-9);
    }

    #[test]
    fn non_finite_refused_with_field() {
        let o = Origin::from_xyz(0.0, f64::NAN, 0.0);
        let e = o.validate("joints[1].origin").unwrap_err().to_string();
        assert!(e.contains("joints[1].origin.xyz[1]"), "{e}");
    }
}
