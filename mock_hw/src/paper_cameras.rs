//! The study's cameras (`paper-study.md`, "The cameras" and "Camera drift").

use hips::camera::CameraModel;
use nalgebra::{Rotation3, Unit, Vector3};

use crate::error::MockError;

/// Image size of the study's cameras (columns, rows).
pub const STUDY_IMAGE_SIZE: (u32, u32) = (640, 480);

/// Stereo baseline of the study's pair along the left camera's H′ (m).
pub const STUDY_BASELINE_M: f64 = 0.10;

/// The unit horizontal image direction H′ = (H − (A·H)A)/|A × H| of a model.
pub fn h_prime(model: &CameraModel) -> Vector3<f64> {
    let hc = model.a.dot(&model.h);
    (model.h - model.a * hc).normalize()
}

/// The unit vertical image direction V′ = (V − (A·V)A)/|A × V| of a model.
pub fn v_prime(model: &CameraModel) -> Vector3<f64> {
    let vc = model.a.dot(&model.v);
    (model.v - model.a * vc).normalize()
}

/// The paper's Table 1 truth left camera: C in metres, A and O normalised, H, V, R as printed
/// (with the skew they carry), 640 × 480.
pub fn paper_left_camera() -> Result<CameraModel, MockError> {
    let m = CameraModel::cahvor(
        Vector3::new(0.09147, -0.05154, 0.13049),
        Vector3::new(0.932, 0.050, 0.359),
        Vector3::new(265.423, 355.507, 110.901),
        Vector3::new(36.251, 2.523, 367.422),
        Vector3::new(0.920, 0.048, 0.388),
        Vector3::new(0.000, -0.275, 0.0482),
    )?;
    Ok(m.with_image_size(STUDY_IMAGE_SIZE.0, STUDY_IMAGE_SIZE.1))
}

/// The study's truth pair: the Table 1 left camera and the same camera moved +0.10 m along H′.
pub fn paper_camera_pair() -> Result<[CameraModel; 2], MockError> {
    let left = paper_left_camera()?;
    let mut right = left.clone();
    right.c += h_prime(&left) * STUDY_BASELINE_M;
    Ok([left, right])
}

/// A model rotated by `angle_rad` about its own vertical image axis V′ (through C) and then
/// moved by `shift_m` along its own H′ (the drift of `paper-study.md`: 1° and 5 mm).
pub fn drifted(model: &CameraModel, angle_rad: f64, shift_m: f64) -> CameraModel {
    let axis = Unit::new_normalize(v_prime(model));
    let h_dir = h_prime(model);
    let r = Rotation3::from_axis_angle(&axis, angle_rad);
    let mut out = model.clone();
    out.a = r * model.a;
    out.h = r * model.h;
    out.v = r * model.v;
    out.o = r * model.o;
    out.c = model.c + h_dir * shift_m;
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pair_geometry() {
        let [l, r] = paper_camera_pair().unwrap();
        assert!((l.a.norm() - 1.0).abs() < 1e-12);
        assert!(((r.c - l.c).norm() - 0.10).abs() < 1e-12);
        assert!((r.c - l.c).dot(&l.a).abs() < 1e-12);
        assert_eq!(r.a, l.a);
        assert_eq!(r.h, l.h);
        assert_eq!(l.image_size, Some([640, 480]));
    }

    #[test]
    fn drift_rotates_about_v_prime_and_shifts_along_h_prime() {
        let l = paper_left_camera().unwrap();
        let d = drifted(&l, 1f64.to_radians(), 0.005);
        assert!(((d.c - l.c).norm() - 0.005).abs() < 1e-12);
        assert!((d.a.dot(&l.a).acos().to_degrees() - 1.0).abs() < 1e-6);
        // V′ is the axis: unchanged.
        assert!((v_prime(&d) - v_prime(&l)).norm() < 1e-12);
        // Internal parameters unchanged.
        assert!((d.a.dot(&d.h) - l.a.dot(&l.h)).abs() < 1e-9);
        assert!((d.a.cross(&d.v).norm() - l.a.cross(&l.v).norm()).abs() < 1e-9);
    }
}
