//! Unprojection of pixels to rays (spec §6), with exact pixel derivatives (spec §6.5).

use nalgebra::{Matrix3x2, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{HipsError, Result};

use super::{cahv, cahvor, cahvore, CameraModel, ModelKind};

/// The ray of one pixel, in the world frame.
///
/// Every point `origin + t·direction` with t > 0 projects to the pixel. `origin` is C for
/// central models (CAHV, CAHVOR, CAHVORE with E = 0); for noncentral CAHVORE it is the
/// pixel's point on the O axis, `C + s(θ)·O`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ray {
    /// Ray origin, world units.
    pub origin: Vector3<f64>,
    /// Unit direction, world axes.
    pub direction: Vector3<f64>,
    /// ∂origin/∂q (world units per px); zero for central models.
    pub d_origin_d_q: Matrix3x2<f64>,
    /// ∂direction/∂q (per px): the exact derivative of the unit vector (⊥ direction).
    pub d_direction_d_q: Matrix3x2<f64>,
}

impl CameraModel {
    /// The ray of pixel `q` (px).
    ///
    /// Errors with [`HipsError::NoUnprojection`] past the fold of the radial distortion, when
    /// the pixel's linear ray points behind the distortion axis plane, or outside the CAHVORE
    /// field (θ ≥ π, or |L·χ| ≥ 1 for L < 0).
    pub fn unproject(&self, q: &Vector2<f64>) -> Result<Ray> {
        for (i, x) in q.iter().enumerate() {
            if !x.is_finite() {
                return Err(HipsError::NotFinite {
                    what: format!("unprojected pixel q[{i}]"),
                    value: *x,
                });
            }
        }
        match self.kind {
            ModelKind::Cahv => {
                let (r, dr) = cahv::ray(self, q)?;
                let (d, dd) = cahv::unit_jacobian(&r);
                Ok(Ray {
                    origin: self.c,
                    direction: d,
                    d_origin_d_q: Matrix3x2::zeros(),
                    d_direction_d_q: dd * dr,
                })
            }
            ModelKind::Cahvor => cahvor::unproject(self, q),
            ModelKind::Cahvore { linearity } => cahvore::unproject(self, linearity, q),
        }
    }
}
