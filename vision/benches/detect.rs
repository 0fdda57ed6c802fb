//! Detection time: the AprilTag tracker against the bare C library on the same frames, and the
//! blob tracker with and without a region of interest. Run: `cargo bench -p vision`.

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;
use std::time::Duration;

use apriltag_sys as sys;
use common::{draw_ellipse, draw_tag, random_quad, Canvas};
use criterion::{criterion_group, criterion_main, Criterion};
use hips::hardware::FiducialTracker;
use image::GrayImage;
use nalgebra::Vector2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vision::apriltag::{AprilTagConfig, AprilTagTracker, TagFamily};
use vision::blob::{BlobConfig, BlobTracker};

fn tag_frame(w: u32, h: u32) -> GrayImage {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut canvas = Canvas::ramp(w, h, 120.0, 0.05, 0.03);
    let c = Vector2::new(w as f64 * 0.55, h as f64 * 0.45);
    let quad = random_quad(&mut rng, c, h as f64 / 5.0, 0.4, 2.0);
    draw_tag(&mut canvas, TagFamily::Tag36h11, 0, quad, 30.0, 220.0, &[]);
    canvas.blur(0.8);
    canvas.to_gray(3.0, &mut rng)
}

fn blob_frame(w: u32, h: u32) -> (GrayImage, Vector2<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut canvas = Canvas::ramp(w, h, 150.0, 0.05, 0.03);
    let c = Vector2::new(w as f64 * 0.4, h as f64 * 0.6);
    draw_ellipse(&mut canvas, c, h as f64 / 60.0, h as f64 / 70.0, 0.3, 40.0);
    canvas.blur(1.0);
    (canvas.to_gray(3.0, &mut rng), c)
}

/// The C detector alone, with the same settings as the tracker's defaults.
struct CDetector {
    td: *mut sys::apriltag_detector_t,
    family: *mut sys::apriltag_family_t,
    im: *mut sys::image_u8_t,
}

impl CDetector {
    fn new(img: &GrayImage) -> Self {
        let cfg = AprilTagConfig::default();
        // SAFETY: plain use of the C API; everything is destroyed in Drop.
        unsafe {
            let td = sys::apriltag_detector_create();
            let family = sys::tag36h11_create();
            sys::apriltag_detector_add_family_bits(td, family, i32::from(cfg.decode_hamming));
            (*td).quad_decimate = cfg.decimation;
            (*td).nthreads = i32::from(cfg.threads);
            (*td).refine_edges = i32::from(cfg.refine_edges);
            (*td).quad_sigma = cfg.sigma_px;
            (*td).decode_sharpening = cfg.decode_sharpening;
            let im = sys::image_u8_create_alignment(img.width(), img.height(), 96);
            let stride = (*im).stride as usize;
            for (y, row) in img.as_raw().chunks_exact(img.width() as usize).enumerate() {
                std::ptr::copy_nonoverlapping(row.as_ptr(), (*im).buf.add(y * stride), row.len());
            }
            CDetector { td, family, im }
        }
    }

    fn detect(&mut self) -> usize {
        // SAFETY: valid detector and image; the result is destroyed right away.
        unsafe {
            let z = sys::apriltag_detector_detect(self.td, self.im);
            let n = (*z).size as usize;
            sys::apriltag_detections_destroy(z);
            n
        }
    }
}

impl Drop for CDetector {
    fn drop(&mut self) {
        // SAFETY: each pointer was created in `new` and is destroyed once.
        unsafe {
            sys::apriltag_detector_destroy(self.td);
            sys::tag36h11_destroy(self.family);
            sys::image_u8_destroy(self.im);
        }
    }
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("detect");
    g.sample_size(20).measurement_time(Duration::from_secs(4));
    for (w, h) in [(640u32, 480u32), (1280, 960)] {
        let img = tag_frame(w, h);
        let mut t = AprilTagTracker::new(AprilTagConfig::default()).unwrap();
        assert!(
            t.find(&img, None).unwrap().is_some(),
            "bench frame must hold the tag"
        );
        g.bench_function(format!("apriltag_tracker_{w}x{h}"), |b| {
            b.iter(|| black_box(t.find(black_box(&img), None).unwrap()))
        });
        for (name, cfg) in [
            (
                "dec2",
                AprilTagConfig {
                    decimation: 2.0,
                    ..AprilTagConfig::default()
                },
            ),
            (
                "sigma0.8",
                AprilTagConfig {
                    sigma_px: 0.8,
                    ..AprilTagConfig::default()
                },
            ),
        ] {
            let mut t2 = AprilTagTracker::new(cfg).unwrap();
            assert!(t2.find(&img, None).unwrap().is_some());
            g.bench_function(format!("apriltag_tracker_{name}_{w}x{h}"), |b| {
                b.iter(|| black_box(t2.find(black_box(&img), None).unwrap()))
            });
        }
        let mut cdet = CDetector::new(&img);
        assert_eq!(cdet.detect(), 1);
        g.bench_function(format!("apriltag_c_library_{w}x{h}"), |b| {
            b.iter(|| black_box(cdet.detect()))
        });

        let (bimg, at) = blob_frame(w, h);
        let mut bt = BlobTracker::new(BlobConfig::default()).unwrap();
        assert!(
            bt.find(&bimg, None).unwrap().is_some(),
            "bench frame must hold the blob"
        );
        g.bench_function(format!("blob_full_image_{w}x{h}"), |b| {
            b.iter(|| black_box(bt.find(black_box(&bimg), None).unwrap()))
        });
        let predicted = at + Vector2::new(3.0, -2.0);
        g.bench_function(format!("blob_roi_{w}x{h}"), |b| {
            b.iter(|| black_box(bt.find(black_box(&bimg), Some(predicted)).unwrap()))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
