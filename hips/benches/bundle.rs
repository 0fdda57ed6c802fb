//! Speed of the bundle estimator: one warm-started refit of 60 stereo observations (40
//! preplan + 20 transition) of the paper arm — both CAHVOR cameras and the kinematic
//! corrections (link lengths, zero offsets) — the step the On-Line approach runs 20 times.
//! The target of issue 14: ≤ 2 ms. A second bench has a 40 mm tag's four corners in every
//! observation as well (five points per camera and observation, `hips::estimate::tag_corners`).
//!
//! Run: `cargo bench -p hips --bench bundle`.

use criterion::{black_box, criterion_group, criterion_main, BatchSize, Criterion};
use hips::camera::CameraModel;
use hips::estimate::{bundle_fit, bundle_refit, BundleOptions, Corrections, Observation};
use hips::kinematics::{Chain, PAPER_ARM_TRUTH_LENGTHS_M};
use nalgebra::{Vector2, Vector3};

fn camera(c_y: f64) -> CameraModel {
    CameraModel::cahvor(
        Vector3::new(0.09147, c_y, 0.13049),
        Vector3::new(0.932, 0.050, 0.359),
        Vector3::new(265.423, 355.507, 110.901),
        Vector3::new(36.251, 2.523, 367.422),
        Vector3::new(0.920, 0.048, 0.388),
        Vector3::new(0.000, -0.275, 0.0482),
    )
    .expect("valid model")
}

/// A 40 mm tag facing back along the last link (flange −x), rows along +z.
fn tag_corners() -> [Vector3<f64>; 4] {
    [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
        .map(|(a, b)| Vector3::new(0.0, 0.02 * a, 0.02 * b))
}

/// Deterministic paper-arm poses, observed by the truth arm with a ±0.5 px pattern (the tag's
/// corners too when `corners`).
fn observations(
    cams: &[CameraModel; 2],
    n: usize,
    offset: usize,
    corners: bool,
) -> Vec<Observation> {
    let truth = Chain::paper_arm_with_lengths(PAPER_ARM_TRUTH_LENGTHS_M)
        .and_then(|c| c.with_fiducial_corners(tag_corners()))
        .expect("truth arm");
    let mut out = Vec::new();
    let mut k = offset;
    while out.len() < n {
        k += 1;
        let x = k as f64;
        let q = vec![
            0.3 * (x * 0.37).sin(),
            0.2 + 0.3 * (x * 0.73).cos(),
            0.9 + 0.3 * (x * 1.31).sin(),
            0.3 * (x * 0.53).cos(),
        ];
        let p = truth.fiducial_position(&q).expect("fk");
        let noise = Vector2::new(0.5 * (x * 2.1).sin(), 0.5 * (x * 3.7).cos());
        let (Ok(l), Ok(r)) = (cams[0].project(&p), cams[1].project(&p)) else {
            continue;
        };
        let mut o = Observation::stereo(q.clone(), l + noise, r - noise);
        if corners {
            let pose = truth.pose(&q).expect("fk");
            let seen = |cam: &CameraModel, sign: f64| {
                let c: Vec<Vector2<f64>> = tag_corners()
                    .iter()
                    .filter_map(|c| cam.project(&pose.point(c)).ok())
                    .map(|p| p + sign * noise)
                    .collect();
                <[Vector2<f64>; 4]>::try_from(c).ok()
            };
            o = o.with_corners([seen(&cams[0], 1.0), seen(&cams[1], -1.0)]);
        }
        out.push(o);
    }
    out
}

fn refit_bench(c: &mut Criterion, name: &str, corners: bool) {
    let cams = [camera(-0.05154), camera(0.05154)];
    let chain = Chain::paper_arm()
        .with_fiducial_corners(tag_corners())
        .expect("tag corners");
    let options =
        BundleOptions::with_corrections(&chain, &Corrections::default()).expect("corrections");
    let mut obs = observations(&cams, 59, 0, corners);
    let fit = bundle_fit(&chain, &obs, [&cams[0], &cams[1]], &options).expect("preplan fit");
    obs.extend(observations(&cams, 1, 5000, corners));
    c.bench_function(name, |b| {
        b.iter_batched(
            || fit.clone(),
            |f| {
                let r = bundle_refit(&chain, &obs, [&f.models[0], &f.models[1]], &f, &options)
                    .expect("refit");
                black_box(r.rms_px)
            },
            BatchSize::SmallInput,
        )
    });
}

fn bench(c: &mut Criterion) {
    refit_bench(c, "bundle_refit_60_observations_warm", false);
    refit_bench(
        c,
        "bundle_refit_60_observations_with_tag_corners_warm",
        true,
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
