use super::*;
use crate::render::scene::{Fiducial, FiducialPattern, INK_REFLECTANCE, PLATE_REFLECTANCE};

use crate::testutil::Pinhole;

fn disc_scene(center: Vector3<f64>) -> Scene {
    Scene {
        fiducial: Some(Fiducial {
            center,
            s_axis: Vector3::x(),
            t_axis: Vector3::y(),
            size_m: 0.03,
            pattern: FiducialPattern::Disc,
        }),
        board: None,
        background: None,
        sky: PLATE_REFLECTANCE,
    }
}

#[test]
fn disc_centroid_matches_projection() {
    let model = Pinhole::new(400.0, (80, 60));
    let settings = RenderSettings {
        supersample: 4,
        roi_margin_px: 2.0,
        outside: Outside::Flat(PLATE_REFLECTANCE),
    };
    let mut r = Renderer::new(model, settings);
    for center in [
        Vector3::new(0.0, 0.0, 0.6),
        Vector3::new(0.0123, -0.0071, 0.55),
    ] {
        let img = r.render(&disc_scene(center));
        let (mut sx, mut sy, mut s) = (0.0, 0.0, 0.0);
        for y in 0..60u32 {
            for x in 0..80u32 {
                let dark = PLATE_REFLECTANCE - img[(y * 80 + x) as usize];
                sx += dark * f64::from(x);
                sy += dark * f64::from(y);
                s += dark;
            }
        }
        let centroid = Vector2::new(sx / s, sy / s);
        let want = r.model().pixel(&center).unwrap();
        assert!((centroid - want).norm() < 0.05, "{centroid} vs {want}");
        // The dark area matches the disc's projected area.
        let radius_px = 400.0 * 0.015 / center.z;
        let area = s / (PLATE_REFLECTANCE - INK_REFLECTANCE);
        let want_area = std::f64::consts::PI * radius_px * radius_px;
        assert!(
            (area - want_area).abs() / want_area < 0.02,
            "{area} vs {want_area}"
        );
    }
}

#[test]
fn roi_covers_the_plate_and_flat_elsewhere() {
    let model = Pinhole::new(400.0, (80, 60));
    let settings = RenderSettings {
        supersample: 2,
        roi_margin_px: 1.0,
        outside: Outside::Flat(0.123),
    };
    let mut r = Renderer::new(model, settings);
    let scene = disc_scene(Vector3::new(0.0, 0.0, 0.6));
    let rois = r.rois(&scene);
    assert_eq!(rois.len(), 1);
    let roi = rois[0];
    // Plate half width 0.03 m at 0.6 m: 20 px each side of 39.5, + 1 px margin, rounded out.
    assert_eq!((roi.x0, roi.x1), (18, 61));
    let img = r.render(&scene);
    assert_eq!(img[0], 0.123);
    assert!((img[(29 * 80 + 39) as usize] - INK_REFLECTANCE).abs() < 1e-12);
}

#[test]
fn single_sample_outside_traces_the_background() {
    let model = Pinhole::new(100.0, (20, 20));
    let mut r = Renderer::new(model, RenderSettings::default());
    let scene = Scene {
        fiducial: None,
        board: None,
        background: Some(crate::render::Background {
            point: Vector3::new(0.0, 0.0, 1.0),
            normal: Vector3::z(),
        }),
        sky: 1.0,
    };
    let img = r.render(&scene);
    let distinct = img.iter().filter(|v| (**v - img[0]).abs() > 1e-3).count();
    assert!(distinct > 100, "texture should vary, {distinct}");
    assert!(img.iter().all(|v| (0.2..=0.6).contains(v)));
}

#[test]
fn kept_background_is_retraced_when_the_background_changes() {
    let model = Pinhole::new(100.0, (40, 40));
    let mut r = Renderer::new(model, RenderSettings::default());
    let floor = |z: f64| crate::render::Background {
        point: Vector3::new(0.0, 0.0, z),
        normal: Vector3::z(),
    };
    let mut scene = disc_scene(Vector3::new(0.0, 0.0, 0.5));
    scene.background = Some(floor(1.0));
    let first = r.render(&scene);
    scene.background = Some(floor(1.37));
    let second = r.render(&scene);
    // A corner pixel is outside the plate's region: it must show the new floor, traced alone.
    let q = Vector2::new(0.0, 0.0);
    let (o, d) = r.model().ray(&q).unwrap();
    let want = Scene {
        fiducial: None,
        ..scene.clone()
    }
    .shade(&o, &d);
    assert!((second[0] - want).abs() < 1e-12, "{} vs {want}", second[0]);
    assert!((first[0] - second[0]).abs() > 1e-3, "the floor moved");
    // The plate's centre is drawn in both.
    assert!((second[(20 * 40 + 20) as usize] - INK_REFLECTANCE).abs() < 1e-9);
}
