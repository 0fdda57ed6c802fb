//! Synthetic data for the estimation tests, made with the camera models themselves.

use nalgebra::{Vector2, Vector3};
use rand::Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::camera::CameraModel;
use crate::estimate::Sample;
use crate::kinematics::Chain;

/// The paper's Table 1 truth left camera (C in m), 640×480.
pub fn left_truth() -> CameraModel {
    CameraModel::cahvor(
        Vector3::new(0.09147, -0.05154, 0.13049),
        Vector3::new(0.932, 0.050, 0.359),
        Vector3::new(265.423, 355.507, 110.901),
        Vector3::new(36.251, 2.523, 367.422),
        Vector3::new(0.920, 0.048, 0.388),
        Vector3::new(0.000, -0.275, 0.0482),
    )
    .unwrap()
    .with_image_size(640, 480)
}

/// The right camera: the left translated by 0.10 m along H′ (paper-study.md).
pub fn right_truth() -> CameraModel {
    let l = left_truth();
    let hc = l.a.dot(&l.h);
    let hp = (l.h - l.a * hc).normalize();
    let mut r = l.clone();
    r.c += hp * 0.10;
    r
}

/// Whether a pixel is inside a 640×480 image.
pub fn inside(q: &Vector2<f64>) -> bool {
    q[0] > -0.5 && q[0] < 639.5 && q[1] > -0.5 && q[1] < 479.5
}

/// `n` random workspace points (m) that both truth cameras see, from `seed`.
pub fn workspace_points(n: usize, seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (l, r) = (left_truth(), right_truth());
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let p = Vector3::new(
            rng.gen_range(0.35..0.75),
            rng.gen_range(-0.25..0.25),
            rng.gen_range(0.0..0.35),
        );
        let ok = [&l, &r]
            .iter()
            .all(|m| m.project(&p).map(|q| inside(&q)).unwrap_or(false));
        if ok {
            out.push(p);
        }
    }
    out
}

/// Samples of `points` through `model`, with iid Gaussian pixel noise `sigma_px`.
pub fn samples(
    model: &CameraModel,
    points: &[Vector3<f64>],
    sigma_px: f64,
    seed: u64,
) -> Vec<Sample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, sigma_px.max(1e-300)).unwrap();
    points
        .iter()
        .map(|p| {
            let mut q = model.project(p).unwrap();
            if sigma_px > 0.0 {
                q += Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng));
            }
            Sample::new(*p, q)
        })
        .collect()
}

/// A perturbed copy of a model (moved 5 mm, turned a little, focal lengths 2 % off,
/// distortion changed).
pub fn perturbed(m: &CameraModel) -> CameraModel {
    let mut p = m.clone();
    p.c += Vector3::new(0.005, -0.003, 0.004);
    let rot = nalgebra::Rotation3::from_scaled_axis(Vector3::new(0.01, -0.008, 0.012));
    p.a = rot * p.a;
    p.h = rot * p.h * 1.02;
    p.v = rot * p.v * 0.98;
    p.o = (rot * p.o).normalize();
    p.r += Vector3::new(0.0, 0.03, -0.01);
    p
}

/// Largest pixel difference between two models over `points` (px).
pub fn max_pixel_difference(a: &CameraModel, b: &CameraModel, points: &[Vector3<f64>]) -> f64 {
    points
        .iter()
        .map(|p| (a.project(p).unwrap() - b.project(p).unwrap()).norm())
        .fold(0.0, f64::max)
}

/// Seeded random paper-arm poses (rad) whose fiducial on `truth` both truth cameras see.
pub fn visible_poses(truth: &Chain, n: usize, seed: u64) -> Vec<Vec<f64>> {
    visible_poses_from(&mut ChaCha8Rng::seed_from_u64(seed), truth, n)
}

/// [`visible_poses`] drawn from `rng` (which goes on from there).
pub fn visible_poses_from<R: Rng>(rng: &mut R, truth: &Chain, n: usize) -> Vec<Vec<f64>> {
    let cams = [left_truth(), right_truth()];
    let mut out = Vec::new();
    while out.len() < n {
        let q = vec![
            rng.gen_range(-0.5..0.5),
            rng.gen_range(-0.3..0.8),
            rng.gen_range(-1.2..1.2),
            rng.gen_range(-1.0..1.0),
        ];
        let p = truth.fiducial_position(&q).unwrap();
        if cams
            .iter()
            .all(|m| m.project(&p).map(|x| inside(&x)).unwrap_or(false))
        {
            out.push(q);
        }
    }
    out
}

/// Stereo observations of `truth`'s fiducial at `poses` (rad) by `cams` (left, right), each
/// pixel with iid Gaussian noise of `sigma_px` on u and on v drawn from `rng` (left u, v,
/// then right), in pose order.
pub fn noisy_stereo_observations<R: Rng>(
    truth: &Chain,
    cams: &[CameraModel; 2],
    poses: &[Vec<f64>],
    sigma_px: f64,
    rng: &mut R,
) -> Vec<crate::estimate::Observation> {
    let noise = Normal::new(0.0, sigma_px).unwrap();
    poses
        .iter()
        .map(|q| {
            let p = truth.fiducial_position(q).unwrap();
            let mut px = |k: usize| {
                let mut x = cams[k].project(&p).unwrap();
                x.x += noise.sample(rng);
                x.y += noise.sample(rng);
                Some(x)
            };
            let pixels = [px(0), px(1)];
            crate::estimate::Observation {
                joints: q.clone(),
                pixels,
                misses: [None, None],
                corners: [None, None],
            }
        })
        .collect()
}
