//! Linear initial CAHV model from (point, pixel) samples: the normalised direct linear
//! transform (Hartley & Zisserman, alg. 7.1) and the exact 3×4 P → CAHV decomposition.
//!
//! `P = [Hᵀ; Vᵀ; Aᵀ]·[I | −C]` up to scale (`camera-models.md` §2.1), so A = ±row3/|row3|,
//! H and V are rows 1 and 2 divided by the same factor, and C is the null vector of P. The sign
//! is chosen so the sample points are in front of the camera ((P − C)·A > 0).

use nalgebra::{DMatrix, Matrix3, Matrix3x4, Matrix4, Vector2, Vector3};

use crate::camera::CameraModel;
use crate::error::{HipsError, Result};
use crate::estimate::sample::{check_geometry, validate_samples, Sample};

/// Number of CAHV degrees of freedom (6 pose + 5 intrinsics), the DLT's count.
const CAHV_DOF: usize = 11;

/// Similarity that moves the centroid to the origin and makes the RMS distance `target`.
fn normalising_scale_shift(centroid_dist: f64, target: f64) -> f64 {
    if centroid_dist > 0.0 {
        target / centroid_dist
    } else {
        1.0
    }
}

/// The 3×4 projection matrix of the samples (weights > 0 used, each row scaled by √W),
/// by the normalised DLT. Pixels are (x, y) = (column, row).
pub fn dlt_projection_matrix(samples: &[Sample]) -> Result<Matrix3x4<f64>> {
    validate_samples(samples)?;
    check_geometry(samples, CAHV_DOF, true)?;
    let used: Vec<&Sample> = samples.iter().filter(|s| s.weight > 0.0).collect();
    let n = used.len() as f64;

    let cp = used.iter().fold(Vector3::zeros(), |a, s| a + s.point) / n;
    let cq = used.iter().fold(Vector2::zeros(), |a, s| a + s.pixel) / n;
    let dp = (used
        .iter()
        .map(|s| (s.point - cp).norm_squared())
        .sum::<f64>()
        / n)
        .sqrt();
    let dq = (used
        .iter()
        .map(|s| (s.pixel - cq).norm_squared())
        .sum::<f64>()
        / n)
        .sqrt();
    let kp = normalising_scale_shift(dp, 3f64.sqrt());
    let kq = normalising_scale_shift(dq, 2f64.sqrt());

    let mut a = DMatrix::<f64>::zeros(2 * used.len(), 12);
    for (i, s) in used.iter().enumerate() {
        let w = s.weight.sqrt();
        let x = (s.point - cp) * kp;
        let q = (s.pixel - cq) * kq;
        let xh = [x[0], x[1], x[2], 1.0];
        for j in 0..4 {
            // row 2i: q.x·(p3·X) − (p1·X) = 0 ; row 2i+1: q.y·(p3·X) − (p2·X) = 0
            a[(2 * i, j)] = -w * xh[j];
            a[(2 * i, 8 + j)] = w * q[0] * xh[j];
            a[(2 * i + 1, 4 + j)] = -w * xh[j];
            a[(2 * i + 1, 8 + j)] = w * q[1] * xh[j];
        }
    }
    // The smallest right singular vector; AᵀA (12×12) is enough at these sizes and keeps
    // the SVD small. Its eigenvalues are the squared singular values.
    let ata = a.transpose() * &a;
    let eig = ata.symmetric_eigen();
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))
        .ok_or_else(|| HipsError::DegenerateData {
            reason: "DLT system is empty".into(),
        })?;
    let mut sorted: Vec<f64> = eig.eigenvalues.iter().map(|e| e.max(0.0)).collect();
    sorted.sort_by(|x, y| x.total_cmp(y));
    // The second-smallest must be clearly above the smallest, or the solution is not unique.
    if sorted[1] <= 1e-20 * sorted[11] {
        return Err(HipsError::DegenerateData {
            reason: format!(
                "DLT null space is more than one-dimensional (second singular value {:.3e} of \
                 largest {:.3e})",
                sorted[1].sqrt(),
                sorted[11].sqrt()
            ),
        });
    }
    let v = eig.eigenvectors.column(imin);
    let pn = Matrix3x4::from_fn(|r, c| v[4 * r + c]);

    // Denormalise: P = Tq⁻¹ · Pn · Tp.
    let mut tp = Matrix4::identity() * kp;
    tp[(3, 3)] = 1.0;
    tp[(0, 3)] = -kp * cp[0];
    tp[(1, 3)] = -kp * cp[1];
    tp[(2, 3)] = -kp * cp[2];
    let mut tq_inv = Matrix3::identity() / kq;
    tq_inv[(2, 2)] = 1.0;
    tq_inv[(0, 2)] = cq[0];
    tq_inv[(1, 2)] = cq[1];
    Ok(tq_inv * pn * tp)
}

/// Decompose a 3×4 projection matrix into a CAHV model, choosing the sign so that `points`
/// are in front of the camera. Errors when the left 3×3 block is singular (camera at
/// infinity) or when the points are not all on one side of the camera.
pub fn cahv_from_projection(p: &Matrix3x4<f64>, points: &[Vector3<f64>]) -> Result<CameraModel> {
    let m: Matrix3<f64> = p.fixed_view::<3, 3>(0, 0).into_owned();
    let p4: Vector3<f64> = p.column(3).into_owned();
    let r3: Vector3<f64> = m.row(2).transpose();
    let k = r3.norm();
    if !k.is_finite() || k == 0.0 {
        return Err(HipsError::DegenerateData {
            reason: "projection matrix has a zero third row".into(),
        });
    }
    let m_inv = m.try_inverse().ok_or_else(|| HipsError::DegenerateData {
        reason: "projection matrix has a singular left 3×3 block (camera centre at infinity)"
            .into(),
    })?;
    let c = -(m_inv * p4);
    let mut a = r3 / k;
    let mut h: Vector3<f64> = m.row(0).transpose() / k;
    let mut v: Vector3<f64> = m.row(1).transpose() / k;
    let front = points.iter().filter(|x| (*x - c).dot(&a) > 0.0).count();
    if front * 2 < points.len() {
        a = -a;
        h = -h;
        v = -v;
    }
    if let Some((i, _)) = points
        .iter()
        .enumerate()
        .find(|(_, x)| (*x - c).dot(&a) <= 0.0)
    {
        return Err(HipsError::DegenerateData {
            reason: format!(
                "sample point {i} is behind the DLT camera while most are in front: the \
                 points surround the camera"
            ),
        });
    }
    CameraModel::cahv(c, a, h, v)
}

/// Linear initial CAHV model of the samples: normalised DLT, then [`cahv_from_projection`].
/// Needs at least 6 samples with weight > 0 whose points are not coplanar.
pub fn dlt_cahv(samples: &[Sample]) -> Result<CameraModel> {
    let p = dlt_projection_matrix(samples)?;
    let points: Vec<Vector3<f64>> = samples
        .iter()
        .filter(|s| s.weight > 0.0)
        .map(|s| s.point)
        .collect();
    cahv_from_projection(&p, &points)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth() -> CameraModel {
        // The paper's Table 1 left camera core (m), with its skew.
        CameraModel::cahv(
            Vector3::new(0.09147, -0.05154, 0.13049),
            Vector3::new(0.932, 0.050, 0.359),
            Vector3::new(265.423, 355.507, 110.901),
            Vector3::new(36.251, 2.523, 367.422),
        )
        .unwrap()
    }

    fn cahv_project(m: &CameraModel, x: &Vector3<f64>) -> Vector2<f64> {
        let p = x - m.c;
        Vector2::new(p.dot(&m.h) / p.dot(&m.a), p.dot(&m.v) / p.dot(&m.a))
    }

    fn cloud() -> Vec<Vector3<f64>> {
        let mut pts = Vec::new();
        for i in 0..4 {
            for j in 0..4 {
                for k in 0..3 {
                    pts.push(Vector3::new(
                        0.45 + 0.08 * i as f64,
                        -0.15 + 0.1 * j as f64 + 0.01 * k as f64,
                        0.1 + 0.1 * k as f64 + 0.005 * i as f64,
                    ));
                }
            }
        }
        pts
    }

    #[test]
    fn dlt_recovers_the_cahv_core_from_exact_data() {
        let m = truth();
        let samples: Vec<Sample> = cloud()
            .iter()
            .map(|p| Sample::new(*p, cahv_project(&m, p)))
            .collect();
        let est = dlt_cahv(&samples).unwrap();
        assert!((est.c - m.c).norm() < 1e-8, "C {:?}", est.c);
        assert!((est.a - m.a).norm() < 1e-9, "A {:?}", est.a);
        assert!((est.h - m.h).norm() < 1e-6, "H {:?}", est.h);
        assert!((est.v - m.v).norm() < 1e-6, "V {:?}", est.v);
        for p in cloud() {
            assert!((cahv_project(&est, &p) - cahv_project(&m, &p)).norm() < 1e-7);
        }
    }

    #[test]
    fn dlt_sign_is_chosen_so_points_are_in_front() {
        let m = truth();
        let samples: Vec<Sample> = cloud()
            .iter()
            .map(|p| Sample::new(*p, cahv_project(&m, p)))
            .collect();
        let p = dlt_projection_matrix(&samples).unwrap();
        let flipped = -p;
        let est = cahv_from_projection(&flipped, &cloud()).unwrap();
        assert!(est.a.dot(&m.a) > 0.999);
    }

    #[test]
    fn dlt_refuses_planar_points() {
        let m = truth();
        let samples: Vec<Sample> = cloud()
            .iter()
            .map(|p| Vector3::new(p[0], p[1], 0.2))
            .map(|p| Sample::new(p, cahv_project(&m, &p)))
            .collect();
        let e = dlt_cahv(&samples).unwrap_err();
        assert!(matches!(e, HipsError::DegenerateData { .. }), "{e}");
    }
}
