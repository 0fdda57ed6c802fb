//! The preplan generator (paper §2.2, the preplanned trajectory): chooses the poses of the preplanned trajectory without looking at any
//! target, only at the arm's joint space, its reach, and whether the fiducial is visible in both
//! images.
//!
//! How it chooses (deterministic, no seed):
//! 1. Candidates: the first `candidates` points of the Halton sequence (bases 2, 3, 5, 7, 11, …,
//!    one per joint), scaled into the joint limits (shrunk by `limit_margin_rad`).
//! 2. Filter: keep a candidate when the caller's `feature` closure accepts it: the nominal
//!    forward kinematics exists (reach) and the fiducial projects into both images at least
//!    `image_margin_px` inside the border (the closure returns the fiducial's pixels in both
//!    images, or `None`).
//! 3. Spread: farthest-point selection on a feature vector per candidate — the fiducial's pixel
//!    position in each image divided by the image width, and the normalised joint angles —
//!    starting from the candidate nearest the mean of all features. Each step adds the candidate
//!    whose nearest already-chosen pose is farthest away, so the poses cover the image planes and
//!    joint space evenly.

use nalgebra::{DVector, Vector2};

use crate::error::{HipsError, Result};

/// The first primes, one Halton base per joint.
const PRIMES: [u32; 10] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29];

/// Element `index` (≥ 1) of the van der Corput sequence in `base`, in [0, 1).
pub fn radical_inverse(mut index: u64, base: u32) -> f64 {
    let b = u64::from(base);
    let inv = 1.0 / f64::from(base);
    let mut f = inv;
    let mut r = 0.0;
    while index > 0 {
        r += f * (index % b) as f64;
        index /= b;
        f *= inv;
    }
    r
}

/// Options of the preplan generator.
#[derive(Debug, Clone, PartialEq)]
pub struct PreplanOptions {
    /// Number of poses to choose (the protocol: 40).
    pub poses: usize,
    /// Halton candidates to draw.
    pub candidates: usize,
    /// Joint limits (min, max) in rad, one per joint.
    pub limits_rad: Vec<(f64, f64)>,
    /// Margin kept inside each joint limit (rad).
    pub limit_margin_rad: f64,
    /// Weight of the joint-space part of the spread metric relative to the image part.
    pub joint_weight: f64,
}

/// A chosen preplan pose.
#[derive(Debug, Clone, PartialEq)]
pub struct PreplanPose {
    /// Joint angles (rad).
    pub q_rad: Vec<f64>,
    /// Where the caller predicted the fiducial in the left and right images (px).
    pub predicted_px: [Vector2<f64>; 2],
}

/// The Halton candidates of `options` that `feature(q)` accepts (reachable and visible with
/// margin: it returns the predicted fiducial pixels in both images, `None` otherwise), in draw
/// order. Errors when there are fewer than `options.poses`.
pub fn visible_candidates<F>(options: &PreplanOptions, feature: F) -> Result<Vec<PreplanPose>>
where
    F: FnMut(&[f64]) -> Option<[Vector2<f64>; 2]>,
{
    Ok(halton_candidates(options, feature)?
        .into_iter()
        .map(|(p, _)| p)
        .collect())
}

/// [`visible_candidates`] with each one's Halton coordinates in [0, 1) (one per joint).
fn halton_candidates<F>(
    options: &PreplanOptions,
    mut feature: F,
) -> Result<Vec<(PreplanPose, Vec<f64>)>>
where
    F: FnMut(&[f64]) -> Option<[Vector2<f64>; 2]>,
{
    let n = options.limits_rad.len();
    if n == 0 || n > PRIMES.len() {
        return Err(HipsError::InvalidSetting {
            what: "preplan".into(),
            reason: format!("{n} joints (1..={} supported)", PRIMES.len()),
        });
    }
    let mut poses = Vec::new();
    for k in 1..=options.candidates as u64 {
        let u: Vec<f64> = (0..n).map(|j| radical_inverse(k, PRIMES[j])).collect();
        let q: Vec<f64> = options
            .limits_rad
            .iter()
            .zip(&u)
            .map(|((lo, hi), u)| {
                let (lo, hi) = (lo + options.limit_margin_rad, hi - options.limit_margin_rad);
                lo + u * (hi - lo)
            })
            .collect();
        if let Some(px) = feature(&q) {
            let pose = PreplanPose {
                q_rad: q,
                predicted_px: px,
            };
            poses.push((pose, u));
        }
    }
    if poses.len() < options.poses {
        return Err(HipsError::DegenerateData {
            reason: format!(
                "preplan: only {} of {} Halton candidates are reachable and visible, {} needed",
                poses.len(),
                options.candidates,
                options.poses
            ),
        });
    }
    Ok(poses)
}

/// Choose the preplan poses. `feature(q)` returns the predicted fiducial pixels in both images
/// when `q` is reachable and visible with margin, `None` otherwise. Of the
/// [`visible_candidates`], the poses spread farthest apart in both images and in the joint
/// space (normalised to the limits, weighted by `options.joint_weight`), by farthest-point
/// selection from the candidate nearest their mean.
pub fn generate_preplan<F>(
    options: &PreplanOptions,
    image_size: (u32, u32),
    feature: F,
) -> Result<Vec<PreplanPose>>
where
    F: FnMut(&[f64]) -> Option<[Vector2<f64>; 2]>,
{
    let candidates = halton_candidates(options, feature)?;
    let scale = f64::from(image_size.0.max(1));
    let feats: Vec<DVector<f64>> = candidates
        .iter()
        .map(|(p, u)| {
            let mut f = vec![
                p.predicted_px[0].x / scale,
                p.predicted_px[0].y / scale,
                p.predicted_px[1].x / scale,
                p.predicted_px[1].y / scale,
            ];
            f.extend(u.iter().map(|u| u * options.joint_weight));
            DVector::from_vec(f)
        })
        .collect();
    let mean = feats
        .iter()
        .fold(DVector::zeros(feats[0].len()), |a, f| a + f)
        / feats.len() as f64;
    let first = (0..feats.len())
        .min_by(|a, b| {
            (&feats[*a] - &mean)
                .norm()
                .total_cmp(&(&feats[*b] - &mean).norm())
        })
        .unwrap_or(0);
    let mut chosen = vec![first];
    let mut nearest: Vec<f64> = feats.iter().map(|f| (f - &feats[first]).norm()).collect();
    while chosen.len() < options.poses {
        let next = (0..feats.len())
            .max_by(|a, b| nearest[*a].total_cmp(&nearest[*b]))
            .unwrap_or(0);
        chosen.push(next);
        for (i, f) in feats.iter().enumerate() {
            nearest[i] = nearest[i].min((f - &feats[next]).norm());
        }
    }
    Ok(chosen
        .into_iter()
        .map(|i| candidates[i].0.clone())
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn van_der_corput_base_2_and_3() {
        assert_eq!(radical_inverse(1, 2), 0.5);
        assert_eq!(radical_inverse(2, 2), 0.25);
        assert_eq!(radical_inverse(3, 2), 0.75);
        assert!((radical_inverse(1, 3) - 1.0 / 3.0).abs() < 1e-15);
        assert!((radical_inverse(5, 3) - (2.0 / 3.0 + 1.0 / 9.0)).abs() < 1e-15);
    }

    fn options(poses: usize) -> PreplanOptions {
        PreplanOptions {
            poses,
            candidates: 500,
            limits_rad: vec![(-1.0, 1.0), (-1.0, 1.0)],
            limit_margin_rad: 0.0,
            joint_weight: 1.0,
        }
    }

    /// A "camera" that sees q scaled to pixels, only for q0 > -0.5.
    fn feature(q: &[f64]) -> Option<[Vector2<f64>; 2]> {
        (q[0] > -0.5).then(|| {
            let p = Vector2::new(320.0 + 200.0 * q[0], 240.0 + 200.0 * q[1]);
            [p, p]
        })
    }

    #[test]
    fn chooses_distinct_visible_spread_poses() {
        let poses = generate_preplan(&options(40), (640, 480), feature).unwrap();
        assert_eq!(poses.len(), 40);
        for p in &poses {
            assert!(p.q_rad[0] > -0.5);
        }
        // Spread: no two poses closer than a quarter of the ideal grid spacing, and the extremes
        // of the visible region are reached.
        let mut min_d = f64::INFINITY;
        for (i, a) in poses.iter().enumerate() {
            for b in &poses[i + 1..] {
                let d =
                    ((a.q_rad[0] - b.q_rad[0]).powi(2) + (a.q_rad[1] - b.q_rad[1]).powi(2)).sqrt();
                min_d = min_d.min(d);
            }
        }
        let ideal = (1.5f64 * 2.0 / 40.0).sqrt();
        assert!(min_d > 0.25 * ideal, "min distance {min_d}");
        assert!(poses.iter().any(|p| p.q_rad[0] > 0.9));
        assert!(poses.iter().any(|p| p.q_rad[1] < -0.9));
        // Deterministic.
        assert_eq!(
            poses,
            generate_preplan(&options(40), (640, 480), feature).unwrap()
        );
    }

    #[test]
    fn too_few_visible_is_an_error() {
        let r = generate_preplan(&options(40), (640, 480), |_| None);
        assert!(matches!(r, Err(HipsError::DegenerateData { .. })));
    }
}
