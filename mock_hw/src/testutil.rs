//! Test doubles shared by the unit tests.

use nalgebra::{Vector2, Vector3};

use crate::render::RayModel;

/// A pinhole at `origin` looking along +z (x right, y down), focal `f` px, centre `c`.
pub struct Pinhole {
    pub f: f64,
    pub c: Vector2<f64>,
    pub size: (u32, u32),
    pub origin: Vector3<f64>,
}

impl Pinhole {
    pub fn new(f: f64, size: (u32, u32)) -> Self {
        Self {
            f,
            c: Vector2::new(f64::from(size.0) / 2.0 - 0.5, f64::from(size.1) / 2.0 - 0.5),
            size,
            origin: Vector3::zeros(),
        }
    }
}

impl RayModel for Pinhole {
    fn image_size(&self) -> (u32, u32) {
        self.size
    }
    fn ray(&self, q: &Vector2<f64>) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let d = Vector3::new((q.x - self.c.x) / self.f, (q.y - self.c.y) / self.f, 1.0);
        Some((self.origin, d.normalize()))
    }
    fn pixel(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        let p = p - self.origin;
        (p.z > 0.0).then(|| Vector2::new(self.f * p.x / p.z, self.f * p.y / p.z) + self.c)
    }
}
