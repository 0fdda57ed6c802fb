//! AprilTag tracker against rendered tags with known ground truth.

mod common;

use common::{draw_tag, random_quad, rms, Canvas};
use hips::hardware::FiducialTracker;
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use vision::apriltag::{AprilTagConfig, AprilTagTracker, TagFamily, TagRejection};
use vision::VisionError;

const BLACK: f64 = 30.0;
const WHITE: f64 = 220.0;
const PLATE: f64 = 140.0;

fn tracker(id: u32) -> AprilTagTracker {
    AprilTagTracker::new(AprilTagConfig {
        follow_id: id,
        ..AprilTagConfig::default()
    })
    .unwrap()
}

fn axis_square(center: Vector2<f64>, side: f64) -> [Vector2<f64>; 4] {
    let h = side / 2.0;
    [(-h, -h), (h, -h), (h, h), (-h, h)].map(|(x, y)| center + Vector2::new(x, y))
}

/// The correspondence between detected and true corners: `(reversed, s)` such that truth
/// corner `k` is detected corner `(s + k) % 4` (or `(s + 4 - k) % 4` when reversed), and the RMS
/// corner error under it.
fn match_corners(det: &[Vector2<f64>; 4], truth: &[Vector2<f64>; 4]) -> ((bool, usize), f64) {
    let mut best = ((false, 0), f64::INFINITY);
    for reversed in [false, true] {
        for s in 0..4 {
            let e: Vec<f64> = (0..4)
                .map(|k| {
                    let j = if reversed {
                        (s + 4 - k) % 4
                    } else {
                        (s + k) % 4
                    };
                    (det[j] - truth[k]).norm()
                })
                .collect();
            if rms(&e) < best.1 {
                best = ((reversed, s), rms(&e));
            }
        }
    }
    best
}

#[test]
fn half_pixel_convention_is_removed() {
    // A tag centred exactly on pixel (160, 120); sharp and noise-free.
    let mut canvas = Canvas::filled(320, 240, PLATE);
    let truth = draw_tag(
        &mut canvas,
        TagFamily::Tag36h11,
        3,
        axis_square(Vector2::new(160.0, 120.0), 64.0),
        BLACK,
        WHITE,
        &[],
    );
    assert!((truth.center - Vector2::new(160.0, 120.0)).norm() < 1e-9);
    let img = canvas.to_gray(0.0, &mut ChaCha8Rng::seed_from_u64(1));
    let mut t = tracker(3);
    let d = t.find(&img, None).unwrap().expect("tag seen");
    let err = d.center - truth.center;
    eprintln!(
        "centre error with the conversion: ({:.4}, {:.4}) px",
        err.x, err.y
    );
    assert!(err.norm() < 0.1, "centre error {err:?}");

    // The C library itself, on the same pixels, reports the centre 0.5 px further right and
    // down: that is the convention difference the tracker removes.
    let mut raw = apriltag::Image::zeros_with_alignment(320, 240, 96).unwrap();
    let stride = raw.stride();
    for (row, src) in raw
        .as_slice_mut()
        .chunks_exact_mut(stride)
        .zip(img.as_raw().chunks_exact(320))
    {
        row[..320].copy_from_slice(src);
    }
    let mut det = apriltag::Detector::builder()
        .add_family_bits(apriltag::Family::tag_36h11(), 1)
        .build()
        .unwrap();
    det.set_decimation(1.0);
    let lib = det.detect(&raw);
    assert_eq!(lib.len(), 1);
    let c = lib[0].center();
    let lib_err = Vector2::new(c[0], c[1]) - truth.center;
    eprintln!(
        "library's own centre minus truth: ({:.4}, {:.4}) px",
        lib_err.x, lib_err.y
    );
    assert!(
        (lib_err - Vector2::new(0.5, 0.5)).norm() < 0.1,
        "library offset {lib_err:?}"
    );
    assert!((Vector2::new(c[0], c[1]) - d.center - Vector2::new(0.5, 0.5)).norm() < 1e-12);
}

/// Render `n` random tags, sides in `side` px, blur σ `blur` px, noise σ `noise` grey levels;
/// returns (detection rate, centre errors (px), corner RMS (px), min margin).
fn sweep(
    seed: u64,
    n: usize,
    side: (f64, f64),
    blur: f64,
    noise: f64,
) -> (f64, Vec<f64>, Vec<f64>, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut t = tracker(7);
    let mut found = 0;
    let mut centre = Vec::new();
    let mut corner = Vec::new();
    let mut min_margin = f64::INFINITY;
    for _ in 0..n {
        let s = rng.gen_range(side.0..side.1);
        let c = Vector2::new(rng.gen_range(150.0..170.0), rng.gen_range(110.0..130.0));
        let a = rng.gen_range(-3.1..3.1);
        let quad = random_quad(&mut rng, c, s, a, 0.06 * s);
        let mut canvas = Canvas::filled(320, 240, PLATE);
        let truth = draw_tag(&mut canvas, TagFamily::Tag36h11, 7, quad, BLACK, WHITE, &[]);
        canvas.blur(blur);
        let img = canvas.to_gray(noise, &mut rng);
        if let Some(d) = t.find(&img, None).unwrap() {
            found += 1;
            centre.push((d.center - truth.center).norm());
            let (_, e) = match_corners(&d.corners.unwrap(), &truth.corners);
            corner.push(e);
            min_margin = min_margin.min(d.margin);
        }
    }
    (found as f64 / n as f64, centre, corner, min_margin)
}

#[test]
fn centre_accuracy_sharp() {
    let (rate, centre, corner, margin) = sweep(10, 16, (40.0, 100.0), 0.0, 0.0);
    eprintln!(
        "sharp, no noise, 40-100 px: rate {rate:.2}, centre RMS {:.4} px (max {:.4}), corner RMS {:.4} px, min margin {margin:.1}",
        rms(&centre),
        centre.iter().cloned().fold(0.0, f64::max),
        rms(&corner)
    );
    assert_eq!(rate, 1.0);
    assert!(rms(&centre) <= 0.1, "centre RMS {}", rms(&centre));
    assert!(rms(&corner) <= 0.2, "corner RMS {}", rms(&corner));
}

#[test]
fn centre_accuracy_blur_and_noise() {
    let (rate, centre, corner, margin) = sweep(11, 16, (40.0, 100.0), 0.8, 3.0);
    eprintln!(
        "blur 0.8 px, noise 3 grey, 40-100 px: rate {rate:.2}, centre RMS {:.4} px (max {:.4}), corner RMS {:.4} px, min margin {margin:.1}",
        rms(&centre),
        centre.iter().cloned().fold(0.0, f64::max),
        rms(&corner)
    );
    assert!(rate >= 0.9, "detection rate {rate}");
    assert!(rms(&centre) <= 0.1, "centre RMS {}", rms(&centre));
    assert!(rms(&corner) <= 0.3, "corner RMS {}", rms(&corner));
}

#[test]
fn corner_order_is_consistent() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut t = tracker(0);
    let mut shifts = Vec::new();
    for k in 0..4 {
        let quad = random_quad(
            &mut rng,
            Vector2::new(160.0, 120.0),
            70.0,
            k as f64 * 0.7,
            2.0,
        );
        let mut canvas = Canvas::filled(320, 240, PLATE);
        let truth = draw_tag(&mut canvas, TagFamily::Tag36h11, 0, quad, BLACK, WHITE, &[]);
        let img = canvas.to_gray(1.0, &mut rng);
        let d = t.find(&img, None).unwrap().unwrap();
        let (s, e) = match_corners(&d.corners.unwrap(), &truth.corners);
        assert!(e < 0.3, "corner RMS {e}");
        shifts.push(s);
    }
    // The library's corner order is tied to the tag's own orientation, whatever its rotation:
    // detected corner k is bitmap corner 3 − k, i.e. bottom-left, bottom-right, top-right,
    // top-left of the upright tag (counter-clockwise in a y-up view).
    assert!(
        shifts.iter().all(|&s| s == (true, 3)),
        "corner correspondences {shifts:?}"
    );
}

#[test]
fn nothing_found_without_a_tag() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut t = tracker(0);
    for _ in 0..4 {
        let mut canvas = Canvas::filled(320, 240, PLATE);
        // Distractors: dark squares and discs, no code.
        for _ in 0..5 {
            let c = Vector2::new(rng.gen_range(40.0..280.0), rng.gen_range(40.0..200.0));
            let (side, angle) = (rng.gen_range(15.0..50.0), rng.gen_range(0.0..3.0));
            let quad = random_quad(&mut rng, c, side, angle, 1.0);
            let h = common::homography(
                &[
                    Vector2::new(0.0, 0.0),
                    Vector2::new(1.0, 0.0),
                    Vector2::new(1.0, 1.0),
                    Vector2::new(0.0, 1.0),
                ],
                &quad,
            );
            let inv = h.try_inverse().unwrap();
            canvas.paint(
                [c.x - 40.0, c.y - 40.0, c.x + 40.0, c.y + 40.0],
                2,
                |x, y| {
                    let p = common::apply(&inv, Vector2::new(x, y));
                    ((0.0..1.0).contains(&p.x) && (0.0..1.0).contains(&p.y)).then_some(BLACK)
                },
            );
            common::draw_ellipse(
                &mut canvas,
                c + Vector2::new(20.0, 5.0),
                6.0,
                4.0,
                0.3,
                WHITE,
            );
        }
        canvas.blur(0.7);
        let img = canvas.to_gray(4.0, &mut rng);
        assert_eq!(t.find(&img, None).unwrap(), None);
        assert!(t.detect_all(&img).unwrap().is_empty());
    }
}

#[test]
fn two_copies_of_the_followed_tag_are_ambiguous() {
    let mut canvas = Canvas::filled(320, 240, PLATE);
    draw_tag(
        &mut canvas,
        TagFamily::Tag36h11,
        4,
        axis_square(Vector2::new(80.0, 120.0), 60.0),
        BLACK,
        WHITE,
        &[],
    );
    draw_tag(
        &mut canvas,
        TagFamily::Tag36h11,
        4,
        axis_square(Vector2::new(240.0, 120.0), 60.0),
        BLACK,
        WHITE,
        &[],
    );
    let img = canvas.to_gray(1.0, &mut ChaCha8Rng::seed_from_u64(2));
    match tracker(4).find(&img, None) {
        Err(VisionError::Ambiguous { count, what }) => {
            assert_eq!(count, 2);
            assert_eq!(what, "tag36h11 id 4");
        }
        other => panic!("expected Ambiguous, got {other:?}"),
    }
}

#[test]
fn other_ids_do_not_disturb_the_followed_one() {
    let mut canvas = Canvas::filled(320, 240, PLATE);
    let truth = draw_tag(
        &mut canvas,
        TagFamily::Tag36h11,
        4,
        axis_square(Vector2::new(80.0, 120.0), 60.0),
        BLACK,
        WHITE,
        &[],
    );
    draw_tag(
        &mut canvas,
        TagFamily::Tag36h11,
        5,
        axis_square(Vector2::new(240.0, 120.0), 60.0),
        BLACK,
        WHITE,
        &[],
    );
    let img = canvas.to_gray(1.0, &mut ChaCha8Rng::seed_from_u64(2));
    let mut t = tracker(4);
    let d = t.find(&img, None).unwrap().unwrap();
    assert_eq!(d.id, Some(4));
    assert!((d.center - truth.center).norm() < 0.15);
    assert_eq!(t.last_stats().accepted, 2);
    assert_eq!(t.last_stats().followed, 1);
    let mut ids: Vec<_> = t
        .detect_all(&img)
        .unwrap()
        .iter()
        .map(|d| d.id.unwrap())
        .collect();
    ids.sort();
    assert_eq!(ids, vec![4, 5]);
}

#[test]
fn flipped_bits_are_rejected_with_the_reason() {
    let mut canvas = Canvas::filled(320, 240, PLATE);
    // Invert two data cells of tag 9 (the 6x6 data grid is cells 2..8).
    draw_tag(
        &mut canvas,
        TagFamily::Tag36h11,
        9,
        axis_square(Vector2::new(160.0, 120.0), 80.0),
        BLACK,
        WHITE,
        &[(3, 3), (6, 5)],
    );
    let img = canvas.to_gray(1.0, &mut ChaCha8Rng::seed_from_u64(4));
    let mut t = tracker(9);
    assert_eq!(t.find(&img, None).unwrap(), None);
    let s = t.last_stats();
    assert_eq!(s.decoded, 1);
    assert_eq!(
        s.rejected,
        vec![TagRejection::Hamming {
            id: 9,
            hamming: 2,
            max: 1
        }]
    );
    // Accepting two corrected bits finds it.
    let mut lenient = AprilTagTracker::new(AprilTagConfig {
        follow_id: 9,
        max_hamming: 2,
        ..AprilTagConfig::default()
    })
    .unwrap();
    assert_eq!(lenient.find(&img, None).unwrap().unwrap().id, Some(9));
}

#[test]
fn faint_tags_are_rejected_for_low_margin() {
    let mut canvas = Canvas::filled(320, 240, 128.0);
    draw_tag(
        &mut canvas,
        TagFamily::Tag36h11,
        2,
        axis_square(Vector2::new(160.0, 120.0), 80.0),
        112.0,
        140.0,
        &[],
    );
    let img = canvas.to_gray(0.0, &mut ChaCha8Rng::seed_from_u64(4));
    let mut t = tracker(2);
    assert_eq!(t.find(&img, None).unwrap(), None);
    let s = t.last_stats().clone();
    eprintln!("faint tag stats: {s:?}");
    assert!(
        matches!(
            s.rejected.as_slice(),
            [TagRejection::LowMargin { id: 2, .. }]
        ),
        "{s:?}"
    );
    // With a lower threshold it is accepted, with a margin below the default one.
    let mut lenient = AprilTagTracker::new(AprilTagConfig {
        follow_id: 2,
        min_margin: 0.0,
        ..AprilTagConfig::default()
    })
    .unwrap();
    let d = lenient.find(&img, None).unwrap().unwrap();
    assert!(d.margin < AprilTagConfig::default().min_margin);
}

#[test]
fn other_families_work() {
    for (family, id) in [
        (TagFamily::Tag25h9, 1),
        (TagFamily::Tag16h5, 2),
        (TagFamily::TagStandard41h12, 10),
    ] {
        let mut canvas = Canvas::filled(320, 240, PLATE);
        let truth = draw_tag(
            &mut canvas,
            family,
            id,
            axis_square(Vector2::new(150.3, 110.7), 70.0),
            BLACK,
            WHITE,
            &[],
        );
        let img = canvas.to_gray(1.0, &mut ChaCha8Rng::seed_from_u64(6));
        let mut t = AprilTagTracker::new(AprilTagConfig {
            family,
            follow_id: id,
            ..AprilTagConfig::default()
        })
        .unwrap();
        let d = t
            .find(&img, None)
            .unwrap()
            .unwrap_or_else(|| panic!("{family} not found: {:?}", t.last_stats()));
        assert!(
            (d.center - truth.center).norm() < 0.15,
            "{family}: {:?} vs {:?}",
            d.center,
            truth.center
        );
    }
}

#[test]
fn buffer_follows_the_frame_size() {
    let mut t = tracker(1);
    for (w, h) in [(320u32, 240u32), (400, 300), (320, 240)] {
        let mut rng = ChaCha8Rng::seed_from_u64(w as u64);
        let c = Vector2::new(w as f64 / 2.0 + 0.3, h as f64 / 2.0 - 0.2);
        let quad = random_quad(&mut rng, c, 60.0, 0.5, 1.0);
        let mut canvas = Canvas::filled(w, h, PLATE);
        let truth = draw_tag(&mut canvas, TagFamily::Tag36h11, 1, quad, BLACK, WHITE, &[]);
        canvas.blur(0.6);
        let img = canvas.to_gray(1.0, &mut rng);
        let d = t.find(&img, None).unwrap().unwrap();
        assert!(
            (d.center - truth.center).norm() < 0.2,
            "{w}x{h}: {:?} vs {:?}",
            d.center,
            truth.center
        );
    }
}

/// Axis-aligned tags are the C library's worst case: its edge refinement locks to the pixel
/// grid, so the centre error depends on the sub-pixel phase of the edges.
#[test]
fn axis_aligned_phase_sweep() {
    let mut t = tracker(1);
    for blur in [0.0, 0.8] {
        let mut errs = Vec::new();
        for side in [60.0, 61.3] {
            for k in 0..10 {
                let off = k as f64 / 10.0;
                let mut canvas = Canvas::filled(320, 240, PLATE);
                let sq = axis_square(Vector2::new(160.0 + off, 120.0 - off / 2.0), side);
                let truth = draw_tag(&mut canvas, TagFamily::Tag36h11, 1, sq, BLACK, WHITE, &[]);
                canvas.blur(blur);
                let img = canvas.to_gray(0.0, &mut ChaCha8Rng::seed_from_u64(1));
                let d = t.find(&img, None).unwrap().unwrap();
                errs.push((d.center - truth.center).norm());
            }
        }
        let max = errs.iter().cloned().fold(0.0, f64::max);
        eprintln!(
            "axis-aligned 60-61 px, blur {blur}: centre RMS {:.4} px, max {max:.4} px",
            rms(&errs)
        );
        assert!(max < 0.35, "max {max}");
        assert!(rms(&errs) < 0.2, "rms {}", rms(&errs));
    }
}

/// Decimation 2 (the C library's own default) shifts the centre by about +0.1 px in x and y.
#[test]
fn decimation_two_bias_is_as_documented() {
    let mut canvas = Canvas::filled(320, 240, PLATE);
    let truth = draw_tag(
        &mut canvas,
        TagFamily::Tag36h11,
        3,
        axis_square(Vector2::new(160.0, 120.0), 64.0),
        BLACK,
        WHITE,
        &[],
    );
    let img = canvas.to_gray(0.0, &mut ChaCha8Rng::seed_from_u64(1));
    let mut t = AprilTagTracker::new(AprilTagConfig {
        follow_id: 3,
        decimation: 2.0,
        ..AprilTagConfig::default()
    })
    .unwrap();
    let e = t.find(&img, None).unwrap().unwrap().center - truth.center;
    eprintln!("decimation 2 centre error: ({:.4}, {:.4}) px", e.x, e.y);
    assert!(e.x > 0.05 && e.y > 0.05 && e.norm() < 0.2, "{e:?}");
}

#[test]
fn bad_settings_and_images_are_refused() {
    let bad = |c: AprilTagConfig| AprilTagTracker::new(c).unwrap_err();
    assert!(matches!(
        bad(AprilTagConfig {
            decimation: f32::NAN,
            ..Default::default()
        }),
        VisionError::InvalidConfig {
            field: "decimation",
            ..
        }
    ));
    assert!(matches!(
        bad(AprilTagConfig {
            threads: 0,
            ..Default::default()
        }),
        VisionError::InvalidConfig {
            field: "threads",
            ..
        }
    ));
    assert!(matches!(
        bad(AprilTagConfig {
            min_margin: f64::INFINITY,
            ..Default::default()
        }),
        VisionError::InvalidConfig {
            field: "min_margin",
            ..
        }
    ));
    assert!(matches!(
        bad(AprilTagConfig {
            max_hamming: 3,
            decode_hamming: 2,
            ..Default::default()
        }),
        VisionError::InvalidConfig {
            field: "max_hamming",
            ..
        }
    ));
    assert!(matches!(
        bad(AprilTagConfig {
            follow_id: 587,
            ..Default::default()
        }),
        VisionError::TagIdOutOfRange {
            id: 587,
            count: 587,
            ..
        }
    ));
    let mut t = tracker(0);
    assert!(matches!(
        t.find(&image::GrayImage::new(0, 10), None),
        Err(VisionError::BadImage { width: 0, .. })
    ));
}

/// The crop around the prediction finds the same tag as the whole image, to a small fraction of
/// a pixel (the library's threshold tiles see the same pixel grid); a wrong prediction falls
/// back to the whole image; a second copy of the followed tag outside the crop is not seen.
#[test]
fn the_crop_around_the_prediction_finds_what_the_whole_image_finds() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut whole = tracker(7);
    let mut cropped = AprilTagTracker::new(AprilTagConfig {
        follow_id: 7,
        roi_half_size_px: 130,
        ..AprilTagConfig::default()
    })
    .unwrap();
    let mut worst = 0.0_f64;
    for _ in 0..12 {
        let s = rng.gen_range(30.0..70.0);
        let c = Vector2::new(rng.gen_range(80.0..560.0), rng.gen_range(80.0..400.0));
        let a = rng.gen_range(-3.1..3.1);
        let quad = random_quad(&mut rng, c, s, a, 0.06 * s);
        let mut canvas = Canvas::filled(640, 480, PLATE);
        draw_tag(&mut canvas, TagFamily::Tag36h11, 7, quad, BLACK, WHITE, &[]);
        canvas.blur(0.8);
        let img = canvas.to_gray(2.0, &mut rng);
        let a = whole
            .find(&img, None)
            .unwrap()
            .expect("seen in the whole image");
        let guess = c + Vector2::new(rng.gen_range(-25.0..25.0), rng.gen_range(-25.0..25.0));
        let b = cropped
            .find(&img, Some(guess))
            .unwrap()
            .expect("seen in the crop");
        assert!(cropped.last_stats().searched_roi, "found in the crop");
        worst = worst.max((a.center - b.center).norm());
        for k in 0..4 {
            let (ca, cb) = (a.corners.unwrap()[k], b.corners.unwrap()[k]);
            worst = worst.max((ca - cb).norm());
        }
        // A prediction that puts the tag on the crop's edge: a cut tag is not taken from the
        // crop (its corners would be pulled by the cut), the whole image gives it.
        let edge = c + Vector2::new(130.0, 0.0);
        if edge.x < 630.0 {
            let e = cropped.find(&img, Some(edge)).unwrap().expect("found");
            assert!(
                !cropped.last_stats().searched_roi,
                "a cut tag taken from the crop"
            );
            // Located in the decimated whole image, measured in a crop around it.
            assert!(cropped.last_stats().located_decimated);
            worst = worst.max((e.center - a.center).norm());
        }
        // A prediction far from the tag: the crop misses, the whole image finds it.
        let far = Vector2::new(640.0 - c.x, 480.0 - c.y);
        if (far - c).norm() > 250.0 {
            let f = cropped
                .find(&img, Some(far))
                .unwrap()
                .expect("found by the fallback");
            assert!(!cropped.last_stats().searched_roi);
            assert!(cropped.last_stats().located_decimated);
            worst = worst.max((f.center - a.center).norm());
        }
    }
    eprintln!("largest crop vs whole-image difference: {worst:.2e} px");
    assert!(worst < 0.02, "crop differs by {worst} px");

    // Out of view after a large tag: the decimated whole image finds nothing, a miss.
    let empty = Canvas::filled(640, 480, PLATE).to_gray(2.0, &mut rng);
    assert!(cropped
        .find(&empty, Some(Vector2::new(-40.0, 100.0)))
        .unwrap()
        .is_none());
    assert!(cropped.last_stats().located_decimated);
    // After a small tag (under 32 px) the whole image is searched at full resolution.
    let mut canvas = Canvas::filled(640, 480, PLATE);
    draw_tag(
        &mut canvas,
        TagFamily::Tag36h11,
        7,
        axis_square(Vector2::new(300.0, 200.0), 24.0),
        BLACK,
        WHITE,
        &[],
    );
    let small = canvas.to_gray(1.0, &mut rng);
    let s = cropped
        .find(&small, Some(Vector2::new(300.0, 200.0)))
        .unwrap();
    assert!(s.is_some() && cropped.last_stats().searched_roi);
    assert!(cropped.find(&empty, None).unwrap().is_none());
    assert!(!cropped.last_stats().located_decimated);

    let mut canvas = Canvas::filled(640, 480, PLATE);
    for x in [120.0, 520.0] {
        draw_tag(
            &mut canvas,
            TagFamily::Tag36h11,
            7,
            axis_square(Vector2::new(x, 240.0), 60.0),
            BLACK,
            WHITE,
            &[],
        );
    }
    let img = canvas.to_gray(1.0, &mut rng);
    let near = cropped
        .find(&img, Some(Vector2::new(118.0, 238.0)))
        .unwrap();
    assert!((near.unwrap().center - Vector2::new(120.0, 240.0)).norm() < 0.2);
    assert!(matches!(
        cropped.find(&img, None),
        Err(VisionError::Ambiguous { count: 2, .. })
    ));
}

#[test]
fn a_pair_is_found_at_once_as_find_finds_each_image() {
    // Two different images (left, right), each with its own prediction: `find_pair`, which
    // searches the right image on a second thread with its own detector, answers what `find`
    // of a tracker that only ever sees that camera's images answers (each camera keeps its
    // own last tag size, which decides the decimated whole-image search), and says per image
    // what it searched.
    let mut rng = ChaCha8Rng::seed_from_u64(33);
    let config = AprilTagConfig {
        follow_id: 7,
        roi_half_size_px: 130,
        ..AprilTagConfig::default()
    };
    let mut pair = AprilTagTracker::new(config.clone()).unwrap();
    let mut single = [
        AprilTagTracker::new(config.clone()).unwrap(),
        AprilTagTracker::new(config).unwrap(),
    ];
    for round in 0..6 {
        let mut images = Vec::new();
        let mut centres = Vec::new();
        for _ in 0..2 {
            let c = Vector2::new(rng.gen_range(100.0..540.0), rng.gen_range(100.0..380.0));
            let angle = rng.gen_range(-3.1..3.1);
            let quad = random_quad(&mut rng, c, 50.0, angle, 3.0);
            let mut canvas = Canvas::filled(640, 480, PLATE);
            draw_tag(&mut canvas, TagFamily::Tag36h11, 7, quad, BLACK, WHITE, &[]);
            canvas.blur(0.8);
            images.push(canvas.to_gray(2.0, &mut rng));
            centres.push(c);
        }
        // The right prediction misses on even rounds: that image falls back to the whole.
        let predicted = [
            Some(centres[0]),
            Some(if round % 2 == 0 {
                Vector2::new(640.0 - centres[1].x, 480.0 - centres[1].y)
            } else {
                centres[1]
            }),
        ];
        let found = pair.find_pair([&images[0], &images[1]], predicted);
        for (k, f) in found.into_iter().enumerate() {
            let f = f.unwrap().expect("seen");
            let s = single[k]
                .find(&images[k], predicted[k])
                .unwrap()
                .expect("seen");
            assert_eq!(f, s, "round {round}, image {k}: {f:?} vs {s:?}");
            assert!(
                (f.center - centres[k]).norm() < 4.0,
                "round {round}, image {k}"
            );
        }
        let [left, right] = pair.last_pair_stats();
        assert!(left.searched_roi);
        let far = (predicted[1].unwrap() - centres[1]).norm() > 200.0;
        assert_eq!(right.searched_roi, !far, "round {round}");
        // From the second round on, the right camera's fallback is the decimated search.
        assert_eq!(right.located_decimated, far && round > 0, "round {round}");
    }
}
