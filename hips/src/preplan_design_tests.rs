use super::*;
use crate::estimate::{bundle_fit, BundleOptions};
use crate::kinematics::Chain;
use crate::target::triangulate_pixel;
use crate::testutil::{left_truth, noisy_stereo_observations, right_truth, visible_poses};
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The paper arm, its Table 1 cameras, 300 visible candidate poses and 12 work points (the
/// fiducial at other visible poses, with those joints).
fn set_up() -> (Chain, [CameraModel; 2], Vec<Vec<f64>>, Vec<WorkPoint>) {
    let chain = Chain::paper_arm();
    let candidates = visible_poses(&chain, 300, 11);
    let work = visible_poses(&chain, 12, 12)
        .into_iter()
        .map(|q| WorkPoint {
            point_m: chain.fiducial_position(&q).unwrap(),
            joints_rad: q,
        })
        .collect();
    (chain, [left_truth(), right_truth()], candidates, work)
}

#[test]
fn the_woodbury_gain_is_the_drop_of_the_criterion() {
    let (chain, cams, candidates, work) = set_up();
    let design = Design::new(
        &chain,
        [&cams[0], &cams[1]],
        &BundleOptions::default(),
        &candidates,
        &work,
    )
    .unwrap();
    let set: Vec<usize> = (0..15).collect();
    let sigma = design.covariance(&set).unwrap();
    let gains = design.gains(&sigma);
    for c in [20, 77, 150, 299] {
        let mut with = set.clone();
        with.push(c);
        let drop = design.criterion(&sigma) - design.criterion(&design.covariance(&with).unwrap());
        assert!(drop > 0.0, "candidate {c}: {drop}");
        assert!(
            (gains[c] - drop).abs() <= 1e-6 * drop,
            "candidate {c}: gain {} against drop {drop}",
            gains[c]
        );
    }
}

#[test]
fn the_designed_preplan_predicts_less_than_any_forty_and_the_bundle_spreads_as_predicted() {
    let (chain, cams, candidates, work) = set_up();
    let models = [&cams[0], &cams[1]];
    let options = BundleOptions::default();
    let design = design_preplan(&chain, models, &options, &candidates, &work, 40).unwrap();
    assert_eq!(design.chosen.len(), 40);
    let mut unique = design.chosen.clone();
    unique.sort_unstable();
    unique.dedup();
    assert_eq!(unique.len(), 40);
    let first: Vec<Vec<f64>> = candidates[..40].to_vec();
    let arbitrary =
        predicted_placement_rms_mm_per_px(&chain, models, &options, &first, &work).unwrap();
    eprintln!(
        "predicted placement RMS: designed {:.3} mm/px, the first 40 candidates {arbitrary:.3}",
        design.placement_rms_mm_per_px
    );
    assert!(design.placement_rms_mm_per_px < 0.8 * arbitrary);
    let poses: Vec<Vec<f64>> = design
        .chosen
        .iter()
        .map(|&i| candidates[i].clone())
        .collect();
    let again = predicted_placement_rms_mm_per_px(&chain, models, &options, &poses, &work).unwrap();
    assert!((again - design.placement_rms_mm_per_px).abs() < 1e-6 * again);

    // Noisy observations of the designed poses, bundle-fitted: the tool's error at each work
    // point, triangulated target less the corrected chain's fiducial at its joints.
    let sigma_px = 0.5;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (runs, mut sum2) = (30, 0.0);
    for _ in 0..runs {
        let obs = noisy_stereo_observations(&chain, &cams, &poses, sigma_px, &mut rng);
        let b = bundle_fit(&chain, &obs, models, &options).unwrap();
        for w in &work {
            let cue = [
                cams[0].project(&w.point_m).unwrap(),
                cams[1].project(&w.point_m).unwrap(),
            ];
            let t = triangulate_pixel([&b.models[0], &b.models[1]], &cue).unwrap();
            sum2 += (t - b.chain.fiducial_position(&w.joints_rad).unwrap()).norm_squared();
        }
    }
    let observed_mm = (sum2 / (runs * work.len()) as f64).sqrt() * 1e3;
    let predicted_mm = design.placement_rms_mm_per_px * sigma_px;
    eprintln!("placement RMS observed {observed_mm:.3} mm, predicted {predicted_mm:.3} mm");
    assert!(
        (0.75..1.33).contains(&(observed_mm / predicted_mm)),
        "observed {observed_mm} mm against predicted {predicted_mm} mm"
    );
}

#[test]
fn too_few_candidates_or_no_work_point_is_named() {
    let (chain, cams, candidates, work) = set_up();
    let models = [&cams[0], &cams[1]];
    let options = BundleOptions::default();
    let few = design_preplan(&chain, models, &options, &candidates[..10], &work, 40);
    assert!(
        matches!(few, Err(HipsError::DegenerateData { reason }) if reason.contains("10 candidates"))
    );
    let none = design_preplan(&chain, models, &options, &candidates, &[], 40);
    assert!(
        matches!(none, Err(HipsError::DegenerateData { reason }) if reason.contains("0 work points"))
    );
}

#[test]
fn the_box_grid_has_its_edges_and_the_unreachable_points_are_left_out() {
    let (lo, hi) = (Vector3::new(0.4, -0.2, 0.05), Vector3::new(0.7, 0.2, 0.3));
    let grid = box_grid(&lo, &hi, [4, 5, 1]);
    assert_eq!(grid.len(), 20);
    assert_eq!(grid[0], Vector3::new(0.4, -0.2, 0.175));
    assert!((grid[19] - Vector3::new(0.7, 0.2, 0.175)).norm() < 1e-15);
    let kin = crate::chain_kinematics::ChainKinematics::new(
        Chain::paper_arm(),
        crate::kinematics::IkOptions::default(),
    );
    let far = [Vector3::new(0.5, 0.0, 0.2), Vector3::new(2.0, 0.0, 0.2)];
    let work = reachable_work_points(&kin, &far, &[0.0, -0.3, 1.2, 0.3]);
    assert_eq!(work.len(), 1);
    let reached = Chain::paper_arm()
        .fiducial_position(&work[0].joints_rad)
        .unwrap();
    assert!((reached - far[0]).norm() < 1e-6);
}
