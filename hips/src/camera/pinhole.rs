//! Exact pinhole (with skew) ⇄ CAHV conversion (spec §2.4).

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{HipsError, Result};

use super::CameraModel;

/// A pinhole camera with skew: `p_cam = camera_from_world · P`, then
/// `x = fx·X/Z + skew·Y/Z + cx`, `y = fy·Y/Z + cy` (px). The camera frame is x right, y down,
/// z forward (`docs/conventions.md`); the rows of the rotation are the camera axes in world
/// coordinates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pinhole {
    /// Horizontal focal length (px).
    pub fx: f64,
    /// Vertical focal length (px).
    pub fy: f64,
    /// Principal point column (px).
    pub cx: f64,
    /// Principal point row (px).
    pub cy: f64,
    /// Skew (px): the x shift per unit Y/Z. `hs·cos θ` of the JPL internals.
    pub skew: f64,
    /// World → camera transform (world units).
    pub camera_from_world: Isometry3<f64>,
}

impl Pinhole {
    /// The exact pinhole of a model's linear core (C, A, H, V), skew included (spec §2.4).
    /// Distortion (O, R, E) is ignored. Errors with [`HipsError::InvalidModel`] for a
    /// mirrored model (`det R_cw = −1`, P5) or degenerate H, V.
    pub fn from_model(m: &CameraModel) -> Result<Self> {
        let a = m.a / m.a.norm();
        let cx = m.h.dot(&a);
        let cy = m.v.dot(&a);
        let vpp = m.v - cy * a;
        let fy = vpp.norm();
        if !(fy > 0.0) {
            return Err(HipsError::InvalidModel {
                reason: format!("V is parallel to A (|V − vc·A| = {fy})"),
            });
        }
        let r2 = vpp / fy;
        let hpp = m.h - cx * a;
        let skew = hpp.dot(&r2);
        let h1 = hpp - skew * r2;
        let fx = h1.norm();
        if !(fx > 0.0) {
            return Err(HipsError::InvalidModel {
                reason: format!("H lies in the plane of A and V (|H″ − s·r2| = {fx})"),
            });
        }
        let r1 = h1 / fx;
        let rot = Matrix3::from_rows(&[r1.transpose(), r2.transpose(), a.transpose()]);
        let det = rot.determinant();
        if det < 0.0 {
            return Err(HipsError::InvalidModel {
                reason: format!(
                    "the model is mirrored: det[H′ V′ A] = {det} (expected +1, (V×H)·A < 0)"
                ),
            });
        }
        let rotation = Rotation3::from_matrix_unchecked(rot);
        let t = -(rot * m.c);
        Ok(Self {
            fx,
            fy,
            cx,
            cy,
            skew,
            camera_from_world: Isometry3::from_parts(
                Translation3::from(t),
                UnitQuaternion::from_rotation_matrix(&rotation),
            ),
        })
    }

    /// The rows r1, r2, r3 of the world → camera rotation (camera axes in world coordinates).
    pub fn axes(&self) -> [Vector3<f64>; 3] {
        let r = self.camera_from_world.rotation.to_rotation_matrix();
        let m = r.matrix();
        [
            m.row(0).transpose(),
            m.row(1).transpose(),
            m.row(2).transpose(),
        ]
    }

    /// The equivalent CAHV model: `C = −R_cwᵀ t`, `A = r3`, `H = fx·r1 + s·r2 + cx·r3`,
    /// `V = fy·r2 + cy·r3` (spec §2.4).
    pub fn to_cahv(&self) -> Result<CameraModel> {
        let [r1, r2, r3] = self.axes();
        let c = self
            .camera_from_world
            .inverse_transform_point(&nalgebra::Point3::origin());
        CameraModel::cahv(
            c.coords,
            r3,
            self.fx * r1 + self.skew * r2 + self.cx * r3,
            self.fy * r2 + self.cy * r3,
        )
    }

    /// Pixel of a world point by the pinhole formula (no behind-camera test; Z must not be 0).
    pub fn project(&self, p: &Vector3<f64>) -> Vector2<f64> {
        let pc = self.camera_from_world.transform_point(&(*p).into());
        Vector2::new(
            self.fx * pc.x / pc.z + self.skew * pc.y / pc.z + self.cx,
            self.fy * pc.y / pc.z + self.cy,
        )
    }
}
