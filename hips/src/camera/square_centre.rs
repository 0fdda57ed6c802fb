//! The image of a planar square's centre from the images of its four corners, through a
//! distorting model.
//!
//! A tag detector (AprilTag) fits straight lines to the tag's edges and reports the centre as
//! the intersection of the quad's diagonals, the centre of the homography from the tag square
//! to the image. That is exact for a pinhole camera, where a plane maps to the image by a
//! homography. Through CAHVOR/CAHVORE distortion it is not: a 60 mm tag seen at 0.3 m by the
//! paper's camera (R₁ = −0.275) spans 130–230 px, and its diagonal intersection lies up to
//! 6 px from the projection of the tag's centre, an error that changes with the pose.
//!
//! [`CameraModel::square_centre_px`] removes the distortion first: each corner pixel is
//! unprojected through the full model and projected again through the model's linear CAHV
//! core (same C, A, H, V), where the square's image is a projective quadrilateral whose
//! diagonals meet at the image of the centre; that point goes back through the CAHV core and
//! the full model. For central models (CAHV, CAHVOR, CAHVORE with L = 1) the result is exact
//! given exact corners; for a noncentral CAHVORE the pixel-dependent ray origins are taken at
//! unit distance along each ray, which is an approximation of the order of the origin shift
//! over the range.

use nalgebra::{Matrix2, Vector2, Vector3};

use super::CameraModel;
use crate::error::{HipsError, Result};

/// Where lines p + s·d and q + t·e meet (px); `None` when they are (nearly) parallel.
fn intersect(
    p: &Vector2<f64>,
    d: &Vector2<f64>,
    q: &Vector2<f64>,
    e: &Vector2<f64>,
) -> Option<Vector2<f64>> {
    let m = Matrix2::new(d.x, -e.x, d.y, -e.y);
    let det = m.determinant();
    if det.abs() < 1e-12 * d.norm() * e.norm() {
        return None;
    }
    let st = m.try_inverse()? * (q - p);
    Some(p + d * st.x)
}

impl CameraModel {
    /// This model's linear core: a CAHV model with the same C, A, H, V (and image size).
    pub fn linear_core(&self) -> Result<CameraModel> {
        let core = CameraModel::cahv(self.c, self.a, self.h, self.v)?;
        Ok(match self.image_size {
            Some([w, h]) => core.with_image_size(w, h),
            None => core,
        })
    }

    /// The pixel of the centre of a planar square whose corners appear at `corners` (px, in
    /// order around the square, either direction), corrected for the model's distortion: see
    /// the module documentation. Errors when a corner does not unproject, a point falls
    /// behind the linear core, or the quadrilateral's diagonals do not cross.
    pub fn square_centre_px(&self, corners: &[Vector2<f64>; 4]) -> Result<Vector2<f64>> {
        let core = self.linear_core()?;
        let mut lin = [Vector2::zeros(); 4];
        for (k, q) in corners.iter().enumerate() {
            let ray = self.unproject(q).map_err(|e| HipsError::DegenerateData {
                reason: format!("square corner {k} at ({:.2}, {:.2}) px: {e}", q.x, q.y),
            })?;
            let p: Vector3<f64> = ray.origin + ray.direction;
            lin[k] = core.project(&p).map_err(|e| HipsError::DegenerateData {
                reason: format!("square corner {k} through the linear core: {e}"),
            })?;
        }
        let m = intersect(&lin[0], &(lin[2] - lin[0]), &lin[1], &(lin[3] - lin[1])).ok_or_else(
            || HipsError::DegenerateData {
                reason: "the square's diagonals do not cross (degenerate corners)".into(),
            },
        )?;
        let ray = core.unproject(&m)?;
        self.project(&(ray.origin + ray.direction))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's Table 1 camera (strong barrel distortion), 640 × 480.
    fn paper_camera() -> CameraModel {
        crate::testutil::left_truth()
    }

    /// Corners and centre of a `side` square at `centre`, spanned by unit `s`, `t`.
    fn square(
        centre: Vector3<f64>,
        s: Vector3<f64>,
        t: Vector3<f64>,
        side: f64,
    ) -> [Vector3<f64>; 4] {
        let (s, t) = (s * side / 2.0, t * side / 2.0);
        [
            centre - s - t,
            centre + s - t,
            centre + s + t,
            centre - s + t,
        ]
    }

    #[test]
    fn distorted_square_centre_is_the_projected_centre() {
        let m = paper_camera();
        let tilt = Vector3::new(0.3, 0.0, 1.0).normalize();
        let cases = [
            (Vector3::new(0.45, -0.15, 0.25), Vector3::y(), tilt),
            (
                Vector3::new(0.40, 0.10, 0.10),
                Vector3::new(0.2, 1.0, 0.1).normalize(),
                Vector3::z(),
            ),
            (Vector3::new(0.60, 0.00, 0.30), Vector3::y(), Vector3::z()),
        ];
        let mut worst_naive: f64 = 0.0;
        for (c, s, t) in cases {
            let t = (t - s * s.dot(&t)).normalize();
            let px: Vec<Vector2<f64>> = square(c, s, t, 0.06)
                .iter()
                .map(|p| m.project(p).unwrap())
                .collect();
            let corners = [px[0], px[1], px[2], px[3]];
            let want = m.project(&c).unwrap();
            let got = m.square_centre_px(&corners).unwrap();
            assert!((got - want).norm() < 1e-6, "{got} vs {want}");
            // The plain diagonal intersection (what a detector reports) is off.
            let naive = intersect(&px[0], &(px[2] - px[0]), &px[1], &(px[3] - px[1])).unwrap();
            worst_naive = worst_naive.max((naive - want).norm());
        }
        assert!(
            worst_naive > 0.5,
            "distortion should move the naive centre: {worst_naive}"
        );
    }

    #[test]
    fn pinhole_centre_is_the_diagonal_intersection() {
        let m = paper_camera().linear_core().unwrap();
        let corners = [
            Vector2::new(100.0, 100.0),
            Vector2::new(220.0, 110.0),
            Vector2::new(230.0, 260.0),
            Vector2::new(90.0, 240.0),
        ];
        let naive = intersect(
            &corners[0],
            &(corners[2] - corners[0]),
            &corners[1],
            &(corners[3] - corners[1]),
        )
        .unwrap();
        assert!((m.square_centre_px(&corners).unwrap() - naive).norm() < 1e-9);
    }

    #[test]
    fn degenerate_corners_are_refused() {
        let m = paper_camera();
        let q = Vector2::new(300.0, 200.0);
        let e = m.square_centre_px(&[q, q, q, q]).unwrap_err();
        assert!(e.to_string().contains("diagonals"), "{e}");
        let nan = Vector2::new(f64::NAN, 1.0);
        assert!(m.square_centre_px(&[nan, q, q, q]).is_err());
    }
}
