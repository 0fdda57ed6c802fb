//! Property tests: projection and unprojection are inverse to each other on random models
//! (all kinds, including noncentral CAHVORE, whose points must lie on the returned ray).

mod common;

use common::*;
use hips::camera::ModelKind;
use hips::HipsError;
use nalgebra::Vector2;
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn max_angle(kind: u32) -> f64 {
    if kind == 3 {
        1.65 // equidistant fisheye: beyond 90°
    } else {
        0.9
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// unproject ∘ project: the ray of a point's pixel passes through the point (exactly, for
    /// noncentral models too: the origin is the pixel's own pupil point).
    #[test]
    fn point_lies_on_the_ray_of_its_pixel(seed in any::<u64>(), kind in 0u32..5, range in 0.05f64..20.0) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let m = random_model(&mut rng, kind);
        let p = random_point(&mut rng, &m, max_angle(kind), range);
        let q = match m.project(&p) {
            Ok(q) => q,
            Err(HipsError::NoProjection { .. }) => return Err(TestCaseError::reject("not visible")),
            Err(e) => return Err(TestCaseError::fail(format!("{e}"))),
        };
        let ray = m.unproject(&q).map_err(|e| TestCaseError::fail(format!("{e}")))?;
        prop_assert!((ray.direction.norm() - 1.0).abs() < 1e-14);
        let v = p - ray.origin;
        let t = v.dot(&ray.direction);
        prop_assert!(t > 0.0, "point behind its ray origin: t = {}", t);
        let miss = (v - t * ray.direction).norm();
        prop_assert!(miss < 1e-9 * range.max(1.0), "point {} misses the ray by {}", p, miss);
        if !m.is_noncentral() {
            prop_assert_eq!(ray.origin, m.c);
        }
    }

    /// project ∘ unproject: every point along a pixel's ray projects back to the pixel.
    #[test]
    fn ray_points_project_to_their_pixel(seed in any::<u64>(), kind in 0u32..5, u in 0.0f64..1.0, w in 0.0f64..1.0) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let m = random_model(&mut rng, kind);
        let i = m.internal();
        let q = Vector2::new(2.0 * i.hc * u, 2.0 * i.vc * w);
        let ray = match m.unproject(&q) {
            Ok(r) => r,
            Err(HipsError::NoUnprojection { .. }) => return Err(TestCaseError::reject("beyond fold")),
            Err(e) => return Err(TestCaseError::fail(format!("{e}"))),
        };
        for t in [0.05, 0.5, 5.0, 100.0] {
            let p = ray.origin + t * ray.direction;
            let back = m.project(&p).map_err(|e| TestCaseError::fail(format!("t = {t}: {e}")))?;
            prop_assert!((back - q).norm() < 1e-7, "t = {}: {} vs {}", t, back, q);
        }
    }

    /// Noncentral CAHVORE: the same direction from C at different ranges gives different
    /// pixels, and each pixel's ray still passes through its point.
    #[test]
    fn noncentral_depends_on_range(seed in any::<u64>()) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let m = random_model(&mut rng, 3);
        prop_assert!(m.is_noncentral());
        let is_cahvore = matches!(m.kind, ModelKind::Cahvore { .. });
        prop_assert!(is_cahvore);
        let p = random_point(&mut rng, &m, 1.2, 1.0);
        let d = p - m.c;
        let near = m.c + 0.02 * d;
        let far = m.c + 100.0 * d;
        let (qn, qf) = match (m.project(&near), m.project(&far)) {
            (Ok(a), Ok(b)) => (a, b),
            _ => return Err(TestCaseError::reject("not visible")),
        };
        let rn = m.unproject(&qn).map_err(|e| TestCaseError::fail(format!("{e}")))?;
        let v = near - rn.origin;
        prop_assert!((v - v.dot(&rn.direction) * rn.direction).norm() < 1e-11);
        // |E| of a few mm, 2 cm away: visibly different unless the point is near the axis.
        let angle = d.normalize().dot(&m.o).acos();
        if angle > 0.3 && m.e[0].abs() > 1e-3 {
            prop_assert!((qn - qf).norm() > 1e-3, "{} vs {}", qn, qf);
        }
    }
}
