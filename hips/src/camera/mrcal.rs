//! mrcal's parametrisation of CAHVOR/CAHVORE and the conversion to and from the JPL vectors
//! (spec §3.3, §5). mrcal has no skew: importing a skewed JPL model forces V′ = A × H′, as
//! `mrcal.cahvor.read` does, and reports how much skew was discarded.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{HipsError, Result};

use super::{CameraModel, ModelKind};

/// A model in mrcal form.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MrcalModel {
    /// Which model (CAHV maps to mrcal's `LENSMODEL_PINHOLE`).
    pub kind: ModelKind,
    /// `[fx, fy, cx, cy]` (px) for CAHV; `[fx, fy, cx, cy, α, β, r0, r1, r2]` for CAHVOR
    /// (α, β in rad); plus `[e0, e1, e2]` (world units) for CAHVORE.
    pub intrinsics: Vec<f64>,
    /// `R_ref_cam`: columns H′, V′, A (camera axes in the world frame).
    pub ref_from_cam: Matrix3<f64>,
    /// `t_ref_cam` = C (world units).
    pub t_ref_cam: Vector3<f64>,
}

/// `o(α, β) = (sin α cos β, sin β, cos α cos β)` and its partials ∂o/∂α, ∂o/∂β (spec §5).
pub fn o_from_alpha_beta(alpha: f64, beta: f64) -> [Vector3<f64>; 3] {
    let (sa, ca) = alpha.sin_cos();
    let (sb, cb) = beta.sin_cos();
    [
        Vector3::new(sa * cb, sb, ca * cb),
        Vector3::new(ca * cb, 0.0, -sa * cb),
        Vector3::new(-sa * sb, cb, -ca * sb),
    ]
}

/// `(α, β)` of a camera-frame unit vector o: `α = atan2(o_x, o_z)`, `β = asin(o_y)`.
pub fn alpha_beta_from_o(o: &Vector3<f64>) -> (f64, f64) {
    let o = o / o.norm();
    (o.x.atan2(o.z), o.y.clamp(-1.0, 1.0).asin())
}

impl CameraModel {
    /// mrcal form of this model, as `mrcal.cahvor.read` converts it (spec §5). Returns the
    /// model and the skew discarded, `θ + π/2` (rad; 0 for an unskewed model). Errors with
    /// [`HipsError::InvalidModel`] for a mirrored model (`(V×H)·A > 0`, P5).
    pub fn to_mrcal(&self) -> Result<(MrcalModel, f64)> {
        let a = self.a;
        let vxh_a = self.v.cross(&self.h).dot(&a);
        if vxh_a >= 0.0 {
            return Err(HipsError::InvalidModel {
                reason: format!("the model is mirrored: (V×H)·A = {vxh_a} ≥ 0"),
            });
        }
        let hc = self.h.dot(&a);
        let hpp = self.h - hc * a;
        let hs = hpp.norm();
        let vc = self.v.dot(&a);
        let vs = (self.v - vc * a).norm();
        let hp = hpp / hs;
        let vp = a.cross(&hp);
        let r = Matrix3::from_columns(&[hp, vp, a]);
        let mut intrinsics = vec![hs, vs, hc, vc];
        if !matches!(self.kind, ModelKind::Cahv) {
            let o_cam = r.transpose() * self.o;
            let (alpha, beta) = alpha_beta_from_o(&o_cam);
            intrinsics.extend([alpha, beta, self.r[0], self.r[1], self.r[2]]);
        }
        if matches!(self.kind, ModelKind::Cahvore { .. }) {
            intrinsics.extend(self.e.iter().copied());
        }
        let skew = self.internal().theta + std::f64::consts::FRAC_PI_2;
        Ok((
            MrcalModel {
                kind: self.kind,
                intrinsics,
                ref_from_cam: r,
                t_ref_cam: self.c,
            },
            skew,
        ))
    }
}

impl MrcalModel {
    /// The JPL vector form (spec §5, mrcal → JPL): `C = t`, `A = R[:,2]`,
    /// `H = fx·R[:,0] + cx·A`, `V = fy·R[:,1] + cy·A`, `O = R·o(α, β)`.
    /// Errors with [`HipsError::InvalidModel`] when the intrinsics have the wrong length.
    pub fn to_model(&self) -> Result<CameraModel> {
        let want = match self.kind {
            ModelKind::Cahv => 4,
            ModelKind::Cahvor => 9,
            ModelKind::Cahvore { .. } => 12,
        };
        let k = &self.intrinsics;
        if k.len() != want {
            return Err(HipsError::InvalidModel {
                reason: format!(
                    "mrcal {:?} intrinsics need {want} numbers, got {}",
                    self.kind,
                    k.len()
                ),
            });
        }
        let r = &self.ref_from_cam;
        let a: Vector3<f64> = r.column(2).into();
        let h = k[0] * r.column(0) + k[2] * a;
        let v = k[1] * r.column(1) + k[3] * a;
        let c = self.t_ref_cam;
        match self.kind {
            ModelKind::Cahv => CameraModel::cahv(c, a, h, v),
            ModelKind::Cahvor | ModelKind::Cahvore { .. } => {
                let o = r * o_from_alpha_beta(k[4], k[5])[0];
                let rr = Vector3::new(k[6], k[7], k[8]);
                match self.kind {
                    ModelKind::Cahvore { linearity } => CameraModel::cahvore(
                        c,
                        a,
                        h,
                        v,
                        o,
                        rr,
                        Vector3::new(k[9], k[10], k[11]),
                        linearity,
                    ),
                    _ => CameraModel::cahvor(c, a, h, v, o, rr),
                }
            }
        }
    }
}
