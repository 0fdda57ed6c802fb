//! Target frames from three or more cues (paper §3, eqs. 3–6).
//!
//! The cues' 3-D positions (world frame, m, triangulated with the HIPS models) define a local
//! tangent plane ψ(x) = a·x − 1 = 0 fitted by least squares (eq. 4), its unit normal
//! ê_n = ∇ψ/|∇ψ| = a/|a| (eq. 5), the in-plane axes ê_t (cue 0 → cue 1, projected into the
//! plane) and ê_s = ê_n × ê_t, and a target at offsets (a_x, a_y, a_z) from cue 0 (eq. 6).
//!
//! ψ = a·x − 1 cannot represent a plane through the world origin (|a| → ∞); when the plane
//! passes within a small distance of the origin compared with the cues' spread, the plane is
//! fitted by SVD of the centred cues instead (total least squares).

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{HipsError, Result};
use crate::estimate::sample::CloudShape;

/// How a plane was fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PlaneMethod {
    /// The paper's ψ = a·x − 1, linear least squares (eq. 4).
    InverseOffset,
    /// SVD of the centred points (for planes through or near the origin).
    Svd,
}

/// A plane n·x = d in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Plane {
    /// Unit normal (world frame). For [`PlaneMethod::InverseOffset`] it is ∇ψ/|∇ψ|, pointing
    /// away from the world origin; the SVD fit uses the same rule (ties: the cues' winding).
    pub normal: Vector3<f64>,
    /// Signed distance of the plane from the world origin along `normal` (m), ≥ 0.
    pub distance_m: f64,
    /// Which fit produced it.
    pub method: PlaneMethod,
    /// RMS of the points' distances from the plane (m).
    pub rms_m: f64,
}

/// Planes closer to the origin than this fraction of the points' spread use the SVD fit (as
/// do fits whose distances from the plane are much worse than the orthogonal fit's).
const ORIGIN_PLANE_RATIO: f64 = 1e-3;

fn check_points(points: &[Vector3<f64>]) -> Result<()> {
    if points.len() < 3 {
        return Err(HipsError::DegenerateData {
            reason: format!(
                "{} cues given, a target frame needs at least 3",
                points.len()
            ),
        });
    }
    for (i, p) in points.iter().enumerate() {
        for (k, x) in p.iter().enumerate() {
            if !x.is_finite() {
                return Err(HipsError::NotFinite {
                    what: format!("cue {i} position[{k}]"),
                    value: *x,
                });
            }
        }
    }
    let shape = CloudShape::of(points);
    if shape.is_linear() {
        let [s0, s1, _] = shape.singular_values;
        return Err(HipsError::DegenerateData {
            reason: format!(
                "the {} cues are collinear (singular values of the centred cues {s0:.3e}, \
                 {s1:.3e} m): they do not define a plane",
                points.len()
            ),
        });
    }
    Ok(())
}

fn rms_distance(points: &[Vector3<f64>], n: &Vector3<f64>, d: f64) -> f64 {
    (points.iter().map(|p| (n.dot(p) - d).powi(2)).sum::<f64>() / points.len() as f64).sqrt()
}

/// Fit the plane ψ = a·x − 1 = 0 to ≥ 3 non-collinear points by least squares (eq. 4), or by
/// SVD when the plane passes (nearly) through the origin.
pub fn fit_plane(points: &[Vector3<f64>]) -> Result<Plane> {
    check_points(points)?;
    let shape = CloudShape::of(points);
    let spread = shape.singular_values[0] / (points.len() as f64).sqrt();
    let mut xtx = Matrix3::zeros();
    let mut xt1 = Vector3::zeros();
    for p in points {
        xtx += p * p.transpose();
        xt1 += p;
    }
    let svd = fit_plane_svd(points)?;
    if let Some(a) = xtx.cholesky().map(|c| c.solve(&xt1)) {
        let na = a.norm();
        if na.is_finite() && na > 0.0 && 1.0 / na > ORIGIN_PLANE_RATIO * spread {
            let normal = a / na;
            let d = 1.0 / na;
            let rms_m = rms_distance(points, &normal, d);
            // ψ = a·x − 1 cannot fit a plane through the origin: its least-squares answer
            // is then far worse than the orthogonal fit.
            if rms_m <= 1.5 * svd.rms_m + 1e-9 * spread {
                return Ok(Plane {
                    normal,
                    distance_m: d,
                    method: PlaneMethod::InverseOffset,
                    rms_m,
                });
            }
        }
    }
    Ok(svd)
}

/// Total-least-squares plane through the centroid (smallest singular vector of the centred
/// points), oriented away from the origin (ties: right-handed with the cue order 0, 1, 2).
pub fn fit_plane_svd(points: &[Vector3<f64>]) -> Result<Plane> {
    check_points(points)?;
    let centroid = CloudShape::of(points).centroid;
    let mut scatter = Matrix3::zeros();
    for p in points {
        let d = p - centroid;
        scatter += d * d.transpose();
    }
    let eig = scatter.symmetric_eigen();
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .fold(
            (0, f64::INFINITY),
            |a, (i, e)| if *e < a.1 { (i, *e) } else { a },
        );
    let mut normal: Vector3<f64> = eig.eigenvectors.column(imin).into_owned().normalize();
    let mut d = normal.dot(&centroid);
    let tie = d.abs() <= 1e-12 * centroid.norm().max(1e-12);
    let winding = (points[1] - points[0]).cross(&(points[2] - points[0]));
    if (tie && normal.dot(&winding) < 0.0) || (!tie && d < 0.0) {
        normal = -normal;
        d = -d;
    }
    Ok(Plane {
        normal,
        distance_m: d.max(0.0),
        method: PlaneMethod::Svd,
        rms_m: rms_distance(points, &normal, d),
    })
}

/// A local target frame (paper §3): origin at cue 0, axes ê_t, ê_s, ê_n.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetFrame {
    /// Origin: cue 0 (world frame, m).
    pub origin: Vector3<f64>,
    /// ê_t: unit in-plane axis from cue 0 toward cue 1 (world frame).
    pub e_t: Vector3<f64>,
    /// ê_s = ê_n × ê_t (world frame).
    pub e_s: Vector3<f64>,
    /// ê_n: the plane's unit normal (world frame), see [`Plane::normal`].
    pub e_n: Vector3<f64>,
    /// The fitted plane.
    pub plane: Plane,
}

impl TargetFrame {
    /// Build the frame from ≥ 3 non-collinear cue positions (world frame, m), cue 0 the origin
    /// and cue 1 the direction of ê_t.
    pub fn from_cues(cues: &[Vector3<f64>]) -> Result<Self> {
        let plane = fit_plane(cues)?;
        Self::from_plane(cues, plane)
    }

    /// Build the frame from cues and an already fitted plane.
    pub fn from_plane(cues: &[Vector3<f64>], plane: Plane) -> Result<Self> {
        check_points(cues)?;
        let n = plane.normal;
        let d01 = cues[1] - cues[0];
        let in_plane = d01 - n * n.dot(&d01);
        let len = in_plane.norm();
        if len <= 1e-9 * d01.norm().max(1e-300) || len == 0.0 {
            return Err(HipsError::DegenerateData {
                reason: format!(
                    "cue 1 is {:.3e} m from cue 0 within the plane: ê_t is undefined",
                    len
                ),
            });
        }
        let e_t = in_plane / len;
        let e_s = n.cross(&e_t);
        Ok(Self {
            origin: cues[0],
            e_t,
            e_s,
            e_n: n,
            plane,
        })
    }

    /// world_from_target rotation: columns ê_t, ê_s, ê_n (right-handed).
    pub fn world_from_target(&self) -> Rotation3<f64> {
        Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[self.e_t, self.e_s, self.e_n]))
    }

    /// The target at offsets (a_x, a_y, a_z) (m) along (ê_t, ê_s, ê_n) from the origin
    /// (eq. 6), in the world frame (m).
    pub fn target_point(&self, offsets_m: &Vector3<f64>) -> Vector3<f64> {
        self.origin + self.e_t * offsets_m[0] + self.e_s * offsets_m[1] + self.e_n * offsets_m[2]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn plane_of_three_cues() {
        let cues = [
            Vector3::new(0.5, 0.0, 0.2),
            Vector3::new(0.5, 0.1, 0.2),
            Vector3::new(0.6, 0.0, 0.2),
        ];
        let p = fit_plane(&cues).unwrap();
        assert_eq!(p.method, PlaneMethod::InverseOffset);
        assert!((p.normal - Vector3::z()).norm() < 1e-12);
        assert!((p.distance_m - 0.2).abs() < 1e-12);
        let f = TargetFrame::from_cues(&cues).unwrap();
        assert!((f.e_t - Vector3::y()).norm() < 1e-12);
        assert!((f.e_s - Vector3::z().cross(&Vector3::y())).norm() < 1e-12);
        let r = f.world_from_target();
        assert!((r.matrix().determinant() - 1.0).abs() < 1e-12);
        let t = f.target_point(&Vector3::new(0.02, 0.03, -0.01));
        assert!((t - Vector3::new(0.5 - 0.03, 0.02, 0.19)).norm() < 1e-12);
    }

    #[test]
    fn plane_through_origin_uses_svd() {
        let cues = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 1.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(1.0, 1.0, 1.0),
        ];
        let p = fit_plane(&cues).unwrap();
        assert_eq!(p.method, PlaneMethod::Svd);
        let expect = Vector3::new(1.0, 0.0, -1.0).normalize();
        assert!((p.normal.dot(&expect)).abs() > 1.0 - 1e-12);
        assert!(p.distance_m.abs() < 1e-12 && p.rms_m < 1e-12);
    }

    #[test]
    fn collinear_cues_are_an_error() {
        let cues = [
            Vector3::new(0.5, 0.0, 0.2),
            Vector3::new(0.5, 0.1, 0.2),
            Vector3::new(0.5, 0.2, 0.2),
        ];
        let e = TargetFrame::from_cues(&cues).unwrap_err().to_string();
        assert!(e.contains("collinear"), "{e}");
        assert!(TargetFrame::from_cues(&cues[..2]).is_err());
    }

    proptest! {
        #[test]
        fn frame_is_orthonormal_and_normal_fits_the_plane(
            nx in -1.0f64..1.0, ny in -1.0f64..1.0, nz in 0.2f64..1.0,
            d in 0.05f64..1.0,
            u in prop::collection::vec((-0.2f64..0.2, -0.2f64..0.2), 3..6),
        ) {
            let n = Vector3::new(nx, ny, nz).normalize();
            let a = n.cross(&Vector3::x()).try_normalize(1e-6).unwrap_or_else(|| n.cross(&Vector3::y()).normalize());
            let b = n.cross(&a);
            let mut cues: Vec<_> = u.iter().map(|(s, t)| n * d + a * *s + b * *t).collect();
            cues.push(n * d + a * 0.3);
            cues.push(n * d + b * 0.3);
            let f = TargetFrame::from_cues(&cues).unwrap();
            prop_assert!((f.e_n - n).norm() < 1e-9);
            let m = f.world_from_target().into_inner();
            prop_assert!((m.transpose() * m - Matrix3::identity()).norm() < 1e-12);
            prop_assert!((m.determinant() - 1.0).abs() < 1e-12);
            // eq. 6 round trip: the offsets of a target are its coordinates in the frame.
            let off = Vector3::new(0.01, -0.02, 0.03);
            let t = f.target_point(&off);
            prop_assert!((m.transpose() * (t - f.origin) - off).norm() < 1e-12);
        }
    }
}
