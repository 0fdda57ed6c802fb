//! The linear CAHV core (spec §2.1, §6.1, §7.1): projection of an (already distorted) vector
//! p′ = P′ − C to pixels, its derivatives, and the pixel's linear ray.

use nalgebra::{Matrix2x3, Matrix3, Matrix3x2, Vector2, Vector3};

use crate::error::{HipsError, Result};

use super::CameraModel;

/// Pixel of the distorted camera-relative vector `pp` (world units, world axes):
/// `x = p′·H / p′·A`, `y = p′·V / p′·A`. Refuses `p′·A ≤ 0` (behind the camera, spec P6).
/// `point` is the world point, used only in the error message.
#[inline]
pub(crate) fn project(
    m: &CameraModel,
    pp: &Vector3<f64>,
    point: &Vector3<f64>,
) -> Result<Vector2<f64>> {
    let range = pp.dot(&m.a);
    if !(range > 0.0) {
        return Err(behind(point, range));
    }
    Ok(Vector2::new(pp.dot(&m.h) / range, pp.dot(&m.v) / range))
}

pub(crate) fn behind(point: &Vector3<f64>, range: f64) -> HipsError {
    HipsError::NoProjection {
        reason: format!(
            "point ({}, {}, {}) is behind the camera: (P′−C)·A = {range} ≤ 0",
            point.x, point.y, point.z
        ),
    }
}

/// Linear-projection derivatives at p′.
pub(crate) struct LinearJacobian {
    /// The pixel.
    pub q: Vector2<f64>,
    /// ∂q/∂p′ (px per world unit).
    pub d_pp: Matrix2x3<f64>,
    /// p′ / (p′·A): ∂x/∂H = ∂y/∂V = this, and ∂x/∂A = −x·this, ∂y/∂A = −y·this.
    pub pp_over_range: Vector3<f64>,
}

/// Pixel and derivatives of the linear projection of `pp` (spec §7.1, first and fourth lines).
pub(crate) fn project_jac(
    m: &CameraModel,
    pp: &Vector3<f64>,
    point: &Vector3<f64>,
) -> Result<LinearJacobian> {
    let range = pp.dot(&m.a);
    if !(range > 0.0) {
        return Err(behind(point, range));
    }
    let x = pp.dot(&m.h) / range;
    let y = pp.dot(&m.v) / range;
    let hx = (m.h - x * m.a) / range;
    let vy = (m.v - y * m.a) / range;
    let d_pp = Matrix2x3::from_rows(&[hx.transpose(), vy.transpose()]);
    Ok(LinearJacobian {
        q: Vector2::new(x, y),
        d_pp,
        pp_over_range: pp / range,
    })
}

/// The linear ray of pixel q with its derivative: `r = (H − xA) × (V − yA) / (A·(H×V))`,
/// scaled so that `r·A = 1` (spec §6.1). Returns `(r, ∂r/∂q)`.
pub(crate) fn ray(m: &CameraModel, q: &Vector2<f64>) -> Result<(Vector3<f64>, Matrix3x2<f64>)> {
    let den = m.a.dot(&m.h.cross(&m.v));
    if !(den.abs() > 0.0) || !den.is_finite() {
        return Err(HipsError::InvalidModel {
            reason: format!("A·(H×V) = {den}: H, V and A are linearly dependent"),
        });
    }
    let hx = m.h - q.x * m.a;
    let vy = m.v - q.y * m.a;
    let r = hx.cross(&vy) / den;
    let drx = -m.a.cross(&m.v) / den;
    let dry = m.a.cross(&m.h) / den;
    Ok((r, Matrix3x2::from_columns(&[drx, dry])))
}

/// Derivative of `w/|w|` with respect to w: `(I − d dᵀ)/|w|`.
#[inline]
pub(crate) fn unit_jacobian(w: &Vector3<f64>) -> (Vector3<f64>, Matrix3<f64>) {
    let n = w.norm();
    let d = w / n;
    (d, (Matrix3::identity() - d * d.transpose()) / n)
}
