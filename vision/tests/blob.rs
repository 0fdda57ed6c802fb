//! Blob tracker against rendered discs with known centres.

mod common;

use common::{draw_ellipse, draw_ellipse_print, rms, Canvas};
use hips::hardware::FiducialTracker;
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use vision::blob::{BlobConfig, BlobPolarity, BlobRejection, BlobTracker};
use vision::VisionError;

fn dark() -> BlobTracker {
    BlobTracker::new(BlobConfig::default()).unwrap()
}

/// Random dark printed discs (radius 4–12 px, roundness ≥ 0.7, reflectance 0.25 of the plate)
/// on a plate under uneven light (a ramp of about ±25 % across the image);
/// returns (detection rate, centre errors (px)).
fn sweep(seed: u64, n: usize, blur: f64, noise: f64) -> (f64, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut t = dark();
    let mut errs = Vec::new();
    let mut found = 0;
    for _ in 0..n {
        let mut canvas = Canvas::ramp(200, 150, 150.0, 0.3, 0.2);
        let c = Vector2::new(rng.gen_range(60.0..140.0), rng.gen_range(50.0..100.0));
        let a = rng.gen_range(4.0..12.0);
        let b = a * rng.gen_range(0.7..1.0);
        draw_ellipse_print(&mut canvas, c, a, b, rng.gen_range(0.0..3.1), 0.25);
        canvas.blur(blur);
        let img = canvas.to_gray(noise, &mut rng);
        if let Some(d) = t.find(&img, None).unwrap() {
            found += 1;
            errs.push((d.center - c).norm());
            assert_eq!(d.id, None);
            assert_eq!(d.corners, None);
        }
    }
    (found as f64 / n as f64, errs)
}

#[test]
fn centre_accuracy_sharp() {
    let (rate, e) = sweep(1, 20, 0.0, 0.0);
    eprintln!(
        "blob sharp: rate {rate:.2}, centre RMS {:.4} px, max {:.4}",
        rms(&e),
        e.iter().cloned().fold(0.0, f64::max)
    );
    assert_eq!(rate, 1.0);
    assert!(rms(&e) <= 0.01, "RMS {}", rms(&e));
}

#[test]
fn centre_accuracy_blur_and_noise() {
    let (rate, e) = sweep(2, 20, 1.0, 3.0);
    eprintln!(
        "blob blur 1.0 px, noise 3 grey: rate {rate:.2}, centre RMS {:.4} px, max {:.4}",
        rms(&e),
        e.iter().cloned().fold(0.0, f64::max)
    );
    assert_eq!(rate, 1.0);
    assert!(rms(&e) <= 0.04, "RMS {}", rms(&e));
}

#[test]
fn bright_led_on_dark() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut t = BlobTracker::new(BlobConfig {
        polarity: BlobPolarity::Bright,
        ..BlobConfig::default()
    })
    .unwrap();
    let mut errs = Vec::new();
    for _ in 0..8 {
        let mut canvas = Canvas::filled(160, 120, 25.0);
        let c = Vector2::new(rng.gen_range(40.0..120.0), rng.gen_range(40.0..80.0));
        draw_ellipse(&mut canvas, c, 5.0, 5.0, 0.0, 230.0);
        canvas.blur(1.2);
        let img = canvas.to_gray(2.0, &mut rng);
        let d = t.find(&img, None).unwrap().expect("LED seen");
        errs.push((d.center - c).norm());
        assert!(d.margin > 150.0, "contrast {}", d.margin);
    }
    eprintln!(
        "bright LED r=5 blur 1.2 noise 2: centre RMS {:.4} px",
        rms(&errs)
    );
    assert!(rms(&errs) <= 0.05);
}

#[test]
fn nothing_found_on_an_empty_plate() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut canvas = Canvas::ramp(200, 150, 120.0, 0.4, 0.1);
    canvas.blur(1.0);
    let img = canvas.to_gray(4.0, &mut rng);
    let mut t = dark();
    assert_eq!(t.find(&img, None).unwrap(), None);
    assert_eq!(t.find(&img, Some(Vector2::new(100.0, 75.0))).unwrap(), None);
    assert!(t.last_stats().fell_back);
}

#[test]
fn two_discs_are_ambiguous_unless_the_roi_separates_them() {
    let mut canvas = Canvas::filled(240, 160, 180.0);
    draw_ellipse(&mut canvas, Vector2::new(50.3, 80.1), 7.0, 7.0, 0.0, 40.0);
    draw_ellipse(&mut canvas, Vector2::new(180.6, 70.4), 7.0, 7.0, 0.0, 40.0);
    let img = canvas.to_gray(2.0, &mut ChaCha8Rng::seed_from_u64(9));
    let mut t = dark();
    assert!(matches!(
        t.find(&img, None),
        Err(VisionError::Ambiguous { count: 2, .. })
    ));
    let d = t
        .find(&img, Some(Vector2::new(175.0, 75.0)))
        .unwrap()
        .unwrap();
    assert!((d.center - Vector2::new(180.6, 70.4)).norm() < 0.05);
    assert!(t.last_stats().searched_roi && !t.last_stats().fell_back);
    // A prediction far from either: the ROI is empty, the whole image is ambiguous.
    assert!(matches!(
        t.find(&img, Some(Vector2::new(115.0, 20.0))),
        Err(VisionError::Ambiguous { .. })
    ));
    assert!(t.last_stats().fell_back);
}

#[test]
fn roi_miss_falls_back_to_the_whole_image() {
    let mut canvas = Canvas::filled(240, 160, 180.0);
    draw_ellipse(
        &mut canvas,
        Vector2::new(60.25, 100.75),
        6.0,
        6.0,
        0.0,
        40.0,
    );
    let img = canvas.to_gray(1.0, &mut ChaCha8Rng::seed_from_u64(9));
    let mut t = dark();
    let d = t
        .find(&img, Some(Vector2::new(200.0, 30.0)))
        .unwrap()
        .unwrap();
    assert!((d.center - Vector2::new(60.25, 100.75)).norm() < 0.05);
    assert!(t.last_stats().fell_back);
    // A blob cut by the ROI edge is not taken from the ROI: the full search measures it whole.
    let d2 = t
        .find(&img, Some(Vector2::new(60.25 + 40.0, 100.75)))
        .unwrap()
        .unwrap();
    assert!((d2.center - d.center).norm() < 1e-9);
    assert!(t.last_stats().fell_back);
    assert!(t
        .last_stats()
        .rejected
        .iter()
        .any(|r| matches!(r, BlobRejection::AtEdge { .. })));
}

#[test]
fn shapes_that_are_not_discs_are_rejected_with_reasons() {
    let mut canvas = Canvas::filled(300, 120, 180.0);
    // A long bar (not round).
    draw_ellipse(&mut canvas, Vector2::new(40.0, 60.0), 20.0, 4.0, 0.2, 40.0);
    // A ring (bad fill).
    draw_ellipse(
        &mut canvas,
        Vector2::new(120.0, 60.0),
        14.0,
        14.0,
        0.0,
        40.0,
    );
    draw_ellipse(
        &mut canvas,
        Vector2::new(120.0, 60.0),
        11.0,
        11.0,
        0.0,
        180.0,
    );
    // A faint disc (low contrast but past the threshold offset).
    draw_ellipse(&mut canvas, Vector2::new(200.0, 60.0), 7.0, 7.0, 0.0, 150.0);
    // A disc cut by the image edge.
    draw_ellipse(&mut canvas, Vector2::new(297.0, 60.0), 8.0, 8.0, 0.0, 40.0);
    let img = canvas.to_gray(1.0, &mut ChaCha8Rng::seed_from_u64(10));
    let mut t = dark();
    assert_eq!(t.find(&img, None).unwrap(), None);
    let r = &t.last_stats().rejected;
    eprintln!("rejections: {r:?}");
    assert!(r
        .iter()
        .any(|r| matches!(r, BlobRejection::NotRound { .. })));
    assert!(r.iter().any(|r| matches!(r, BlobRejection::BadFill { .. })));
    assert!(r
        .iter()
        .any(|r| matches!(r, BlobRejection::LowContrast { .. })));
    assert!(r.iter().any(|r| matches!(r, BlobRejection::AtEdge { .. })));
}

#[test]
fn bad_settings_and_inputs_are_refused() {
    let bad = |c: BlobConfig| BlobTracker::new(c).unwrap_err();
    assert!(matches!(
        bad(BlobConfig {
            window_px: 40,
            ..Default::default()
        }),
        VisionError::InvalidConfig {
            field: "window_px",
            ..
        }
    ));
    assert!(matches!(
        bad(BlobConfig {
            offset: f64::NAN,
            ..Default::default()
        }),
        VisionError::InvalidConfig {
            field: "offset",
            ..
        }
    ));
    assert!(matches!(
        bad(BlobConfig {
            min_roundness: 1.5,
            ..Default::default()
        }),
        VisionError::InvalidConfig {
            field: "min_roundness",
            ..
        }
    ));
    let mut t = dark();
    let img = image::GrayImage::new(50, 50);
    assert!(matches!(
        t.find(&img, Some(Vector2::new(f64::NAN, 1.0))),
        Err(VisionError::NonFinitePrediction { .. })
    ));
    assert!(matches!(
        t.find(&image::GrayImage::new(2, 2), None),
        Err(VisionError::BadImage { .. })
    ));
}
