//! Stereo correlation along the epipolar curve, on a rendered textured plane seen by a CAHV
//! (left) and a toed-in, distorted CAHVOR (right) camera.

mod common;

use common::rms;
use hips::camera::CameraModel;
use image::GrayImage;
use nalgebra::{Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use vision::stereo::{correlate, StereoConfig};
use vision::VisionError;

const W: u32 = 320;
const H: u32 = 240;

fn left_model() -> CameraModel {
    let (f, cx, cy) = (500.0, 159.5, 119.5);
    let a = Vector3::new(0.0, 0.0, 1.0);
    CameraModel::cahv(
        Vector3::zeros(),
        a,
        Vector3::new(f, 0.0, 0.0) + a * cx,
        Vector3::new(0.0, f, 0.0) + a * cy,
    )
    .unwrap()
}

fn right_model() -> CameraModel {
    let (f, cx, cy) = (510.0, 161.0, 118.0);
    let t = 4f64.to_radians();
    let a = Vector3::new(-t.sin(), 0.0, t.cos());
    let hx = Vector3::new(t.cos(), 0.0, t.sin());
    let vy = Vector3::new(0.0, 1.0, 0.0);
    CameraModel::cahvor(
        Vector3::new(0.12, 0.0, 0.0),
        a,
        hx * f + a * cx,
        vy * f + a * cy,
        a,
        Vector3::new(0.0, -0.04, 0.0),
    )
    .unwrap()
}

/// The plane z = 1 + 0.2·x (m).
fn hit(origin: &Vector3<f64>, dir: &Vector3<f64>) -> Vector3<f64> {
    let n = Vector3::new(-0.2, 0.0, 1.0);
    let t = (1.0 - n.dot(origin)) / n.dot(dir);
    origin + dir * t
}

type Texture = Box<dyn Fn(&Vector3<f64>) -> f64>;

/// Sum of random sinusoids on the plane, wavelengths 1.5–5 cm (~8–25 px at 1 m).
fn random_texture(seed: u64) -> Texture {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let waves: Vec<(f64, f64, f64, f64)> = (0..14)
        .map(|_| {
            let lambda = rng.gen_range(0.015..0.05);
            let th: f64 = rng.gen_range(0.0..std::f64::consts::PI);
            let k = std::f64::consts::TAU / lambda;
            (
                k * th.cos(),
                k * th.sin(),
                rng.gen_range(0.0..6.3),
                rng.gen_range(8.0..20.0),
            )
        })
        .collect();
    Box::new(move |p| {
        128.0
            + waves
                .iter()
                .map(|(kx, ky, ph, a)| a * (kx * p.x + ky * p.y + ph).sin())
                .sum::<f64>()
    })
}

fn render(model: &CameraModel, tex: &Texture, noise: f64, seed: u64) -> GrayImage {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = Normal::new(0.0, noise.max(1e-9)).unwrap();
    GrayImage::from_fn(W, H, |x, y| {
        // 2x2 supersampling.
        let mut acc = 0.0;
        for (dx, dy) in [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)] {
            let ray = model
                .unproject(&Vector2::new(x as f64 + dx, y as f64 + dy))
                .unwrap();
            acc += tex(&hit(&ray.origin, &ray.direction));
        }
        let v = acc / 4.0 + if noise > 0.0 { n.sample(&mut rng) } else { 0.0 };
        image::Luma([v.round().clamp(0.0, 255.0) as u8])
    })
}

fn truth(left: &CameraModel, right: &CameraModel, q: Vector2<f64>) -> (Vector2<f64>, f64) {
    let ray = left.unproject(&q).unwrap();
    let p = hit(&ray.origin, &ray.direction);
    (right.project(&p).unwrap(), (p - ray.origin).norm())
}

#[test]
fn matches_land_on_the_true_pixel() {
    let (lm, rm) = (left_model(), right_model());
    let tex = random_texture(1);
    let li = render(&lm, &tex, 2.0, 10);
    let ri = render(&rm, &tex, 2.0, 11);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let cfg = StereoConfig {
        depth_range: (0.5, 3.0),
        ..StereoConfig::default()
    };
    let mut errs = Vec::new();
    let mut depth_errs = Vec::new();
    for _ in 0..12 {
        let q = Vector2::new(rng.gen_range(60.0..200.0), rng.gen_range(40.0..200.0));
        let (want, depth) = truth(&lm, &rm, q);
        let m = correlate(&li, &ri, &lm, &rm, q, &cfg).unwrap();
        errs.push((m.right_px - want).norm());
        depth_errs.push(m.depth - depth);
        assert!(m.score > 0.9, "score {}", m.score);
    }
    eprintln!(
        "stereo, noise 2 grey: match error RMS {:.4} px (max {:.4}), depth error RMS {:.5} m",
        rms(&errs),
        errs.iter().cloned().fold(0.0, f64::max),
        rms(&depth_errs)
    );
    assert!(rms(&errs) < 0.08, "RMS {}", rms(&errs));
    assert!(rms(&depth_errs) < 0.005);
}

#[test]
fn periodic_texture_is_refused_as_repeated() {
    let (lm, rm) = (left_model(), right_model());
    // Vertical stripes, 3 cm period (~15 px): every period along the epipolar line matches.
    let tex: Texture = Box::new(|p| 128.0 + 60.0 * (std::f64::consts::TAU * p.x / 0.03).sin());
    let li = render(&lm, &tex, 1.0, 1);
    let ri = render(&rm, &tex, 1.0, 2);
    let cfg = StereoConfig {
        depth_range: (0.5, 3.0),
        ..StereoConfig::default()
    };
    match correlate(&li, &ri, &lm, &rm, Vector2::new(150.0, 120.0), &cfg) {
        Err(VisionError::RepeatedMatch { best, second, .. }) => assert!(best - second < 0.1),
        other => panic!("expected RepeatedMatch, got {other:?}"),
    }
}

#[test]
fn unrelated_right_image_is_a_weak_match() {
    let (lm, rm) = (left_model(), right_model());
    let li = render(&lm, &random_texture(1), 1.0, 1);
    let ri = render(&rm, &random_texture(2), 1.0, 2);
    let cfg = StereoConfig {
        depth_range: (0.8, 1.5),
        min_score: 0.9,
        ..StereoConfig::default()
    };
    let r = correlate(&li, &ri, &lm, &rm, Vector2::new(150.0, 120.0), &cfg);
    assert!(matches!(r, Err(VisionError::WeakMatch { .. })), "{r:?}");
}

#[test]
fn flat_patches_and_bad_inputs_are_refused() {
    let (lm, rm) = (left_model(), right_model());
    let flat = GrayImage::from_pixel(W, H, image::Luma([120]));
    let ri = render(&rm, &random_texture(1), 1.0, 2);
    let cfg = StereoConfig::default();
    assert!(matches!(
        correlate(&flat, &ri, &lm, &rm, Vector2::new(150.0, 120.0), &cfg),
        Err(VisionError::NoTexture { .. })
    ));
    assert!(matches!(
        correlate(&ri, &ri, &lm, &rm, Vector2::new(2.0, 120.0), &cfg),
        Err(VisionError::PatchOutside { .. })
    ));
    assert!(matches!(
        correlate(&ri, &ri, &lm, &rm, Vector2::new(f64::NAN, 1.0), &cfg),
        Err(VisionError::NonFinitePrediction { .. })
    ));
    let bad = StereoConfig {
        depth_range: (2.0, 1.0),
        ..StereoConfig::default()
    };
    assert!(matches!(
        correlate(&ri, &ri, &lm, &rm, Vector2::new(150.0, 120.0), &bad),
        Err(VisionError::InvalidConfig {
            field: "depth_range",
            ..
        })
    ));
    // A depth range whose curve lies wholly outside the right image.
    let far_off = StereoConfig {
        depth_range: (0.01, 0.02),
        ..StereoConfig::default()
    };
    assert!(matches!(
        correlate(&ri, &ri, &lm, &rm, Vector2::new(150.0, 120.0), &far_off),
        Err(VisionError::NoEpipolarCurve { .. })
    ));
}
