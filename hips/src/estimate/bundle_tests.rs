//! Tests of the bundle fit.
use super::*;
use crate::estimate::{static_fit, FitOptions, Sample};
use crate::kinematics::PAPER_ARM_TRUTH_LENGTHS_M;
use crate::testutil::{inside, left_truth, right_truth};
use rand::Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Random paper-arm poses whose true fiducial both true cameras see.
fn visible_poses(truth: &Chain, n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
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

fn observe(truth: &Chain, poses: &[Vec<f64>]) -> Vec<Observation> {
    let cams = [left_truth(), right_truth()];
    poses
        .iter()
        .map(|q| {
            let p = truth.fiducial_position(q).unwrap();
            Observation {
                joints: q.clone(),
                pixels: [cams[0].project(&p).ok(), cams[1].project(&p).ok()],
                misses: [None, None],
            }
        })
        .collect()
}

#[test]
fn bundle_fit_explains_link_length_errors_that_static_fit_cannot() {
    let nominal = Chain::paper_arm();
    let truth = Chain::paper_arm_with_lengths(PAPER_ARM_TRUTH_LENGTHS_M).unwrap();
    let obs = observe(&truth, &visible_poses(&truth, 40, 3));
    let (l, r) = (left_truth(), right_truth());
    let b = bundle_fit(&nominal, &obs, [&l, &r], &BundleOptions::default()).unwrap();
    assert!(b.rms_px[0] < 1e-6 && b.rms_px[1] < 1e-6, "{:?}", b.rms_px);
    // Gauge directions (the base translation and yaw offset) are not estimated.
    assert!(!b.kinematic_names.iter().any(|n| n == "yaw.origin.x"));
    assert!(!b.kinematic_names.iter().any(|n| n == "yaw.zero_offset"));
    assert!(!b.kinematic_names.is_empty());
    // Held-out poses: corrected chain + fitted models predict the true pixels.
    let held = observe(&truth, &visible_poses(&truth, 10, 4));
    for o in &held {
        let p = b.chain.fiducial_position(&o.joints).unwrap();
        for k in 0..2 {
            let q = b.models[k].project(&p).unwrap();
            assert!((q - o.pixels[k].unwrap()).norm() < 1e-5);
        }
    }
    // The static fit of the same data, on nominal FK, cannot absorb the error.
    let samples: Vec<Sample> = obs
        .iter()
        .map(|o| {
            Sample::new(
                nominal.fiducial_position(&o.joints).unwrap(),
                o.pixels[0].unwrap(),
            )
        })
        .collect();
    let s = static_fit(&samples, Some(&l), &FitOptions::default()).unwrap();
    assert!(
        s.rms_px > 100.0 * b.rms_px[0].max(1e-9),
        "static {} px",
        s.rms_px
    );
    // An explicit, unidentifiable choice is refused with its name.
    let e = bundle_fit(
        &nominal,
        &obs,
        [&l, &r],
        &BundleOptions {
            kinematics: KinematicSelection::Exactly(vec![0]),
            ..BundleOptions::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("yaw.origin.x"), "{e}");
}
