//! The HIPS camera models as the renderer's and the oracle's [`RayModel`].

use hips::camera::CameraModel;
use nalgebra::{Vector2, Vector3};

use super::raster::RayModel;

impl RayModel for CameraModel {
    /// The model's image size; (0, 0) when the model does not know it (nothing is rendered
    /// and nothing is visible).
    fn image_size(&self) -> (u32, u32) {
        self.image_size.map(|[w, h]| (w, h)).unwrap_or((0, 0))
    }

    fn ray(&self, q: &Vector2<f64>) -> Option<(Vector3<f64>, Vector3<f64>)> {
        self.unproject(q).ok().map(|r| (r.origin, r.direction))
    }

    fn pixel(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        self.project(p).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paper_cameras::{h_prime, paper_left_camera, v_prime};
    use crate::render::scene::{Fiducial, FiducialPattern, Scene, PLATE_REFLECTANCE};
    use crate::render::{Outside, RenderSettings, Renderer};

    #[test]
    fn rendered_disc_centre_matches_the_model_projection() {
        let cam = paper_left_camera().unwrap();
        let settings = RenderSettings {
            supersample: 4,
            roi_margin_px: 2.0,
            outside: Outside::Flat(PLATE_REFLECTANCE),
        };
        let mut r = Renderer::new(cam.clone(), settings);
        // Points across the image, including the strongly distorted corner region.
        for (ray_px, range) in [
            (Vector2::new(320.0, 240.0), 0.55),
            (Vector2::new(120.0, 90.0), 0.5),
            (Vector2::new(560.0, 400.0), 0.7),
        ] {
            let ray = cam.unproject(&ray_px).unwrap();
            let center = ray.origin + ray.direction * range;
            // Plate square to the camera axis.
            let scene = Scene {
                fiducial: Some(Fiducial {
                    center,
                    s_axis: h_prime(&cam),
                    t_axis: v_prime(&cam),
                    size_m: 0.01,
                    pattern: FiducialPattern::Disc,
                }),
                board: None,
                background: None,
                sky: PLATE_REFLECTANCE,
            };
            let img = r.render(&scene);
            let (w, _) = cam.image_size();
            let (mut sx, mut sy, mut s) = (0.0, 0.0, 0.0);
            for (i, v) in img.iter().enumerate() {
                let d = PLATE_REFLECTANCE - v;
                sx += d * (i as u32 % w) as f64;
                sy += d * (i as u32 / w) as f64;
                s += d;
            }
            let centroid = Vector2::new(sx / s, sy / s);
            let want = cam.project(&center).unwrap();
            assert!((want - ray_px).norm() < 1e-6);
            assert!(
                (centroid - want).norm() < 0.1,
                "at {ray_px}: centroid {centroid} vs projection {want}"
            );
        }
    }
}
