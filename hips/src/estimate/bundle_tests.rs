//! Tests of the bundle fit.
use super::*;
use crate::estimate::{static_fit, FitOptions, Sample};
use crate::kinematics::PAPER_ARM_TRUTH_LENGTHS_M;
use crate::testutil::{left_truth, right_truth, visible_poses};
use rand::Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;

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
                corners: [None, None],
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

/// The SO-101 (presets/so101.urdf) with the mock rig's tag 50 mm behind and 45 mm above the
/// tool point, and the mock rig's nominal cameras (metres).
fn so101_setup() -> (Chain, [CameraModel; 2]) {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let chain = Chain::from_urdf_file(format!("{dir}/presets/so101.urdf"), "base", "gripperframe")
        .unwrap()
        .with_tool_axis(-nalgebra::Vector3::y())
        .unwrap()
        .with_fiducial(nalgebra::Vector3::new(0.0, 0.05, 0.045))
        .unwrap()
        // The rig's 30 mm tag facing +z, rows along +y (any order around the square).
        .with_fiducial_corners(
            [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                .map(|(a, b)| nalgebra::Vector3::new(0.015 * a, 0.05 + 0.015 * b, 0.045)),
        )
        .unwrap();
    let cam = |side: &str| {
        crate::camera::ModelFile::read(format!("{dir}/models/so101-{side}.cahvor"))
            .unwrap()
            .model
    };
    (chain, [cam("left"), cam("right")])
}

/// Table-top poses of the nominal SO-101 (IK to seeded points at seeded jaw pitch, seeded
/// wrist roll) whose fiducial on `truth` both `cams` see, with exact pixels.
fn so101_observations(
    nominal: &Chain,
    truth: &Chain,
    cams: &[CameraModel; 2],
    n: usize,
    seed: u64,
) -> Vec<Observation> {
    use crate::kinematics::IkOptions;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let in_image = |q: &Vector2<f64>| q.x > 20.0 && q.x < 620.0 && q.y > 20.0 && q.y < 460.0;
    let mut out = Vec::new();
    while out.len() < n {
        let p = nalgebra::Vector3::new(
            rng.gen_range(-0.08..0.12),
            rng.gen_range(-0.32..-0.18),
            rng.gen_range(0.03..0.15),
        );
        let opts = IkOptions::tool_pitch(rng.gen_range(0.2..1.2));
        let Ok(s) = nominal.solve_ik(&p, &[0.0, -0.5, 0.5, 0.8, 0.0], &opts) else {
            continue;
        };
        let mut q = s.q;
        q[4] = rng.gen_range(-0.8..0.8);
        let f = truth.fiducial_position(&q).unwrap();
        let px: Vec<Vector2<f64>> = cams
            .iter()
            .filter_map(|m| m.project(&f).ok().filter(in_image))
            .collect();
        if px.len() == 2 {
            // The corners as a detector would list them: its own start and direction.
            let pose = truth.pose(&q).unwrap();
            let corners = truth.fiducial_corners().unwrap();
            let seen = |m: &CameraModel| {
                let c: Vec<Vector2<f64>> = corners
                    .iter()
                    .map(|c| m.project(&pose.point(c)).unwrap())
                    .collect();
                Some([c[2], c[1], c[0], c[3]])
            };
            let corners = [seen(&cams[0]), seen(&cams[1])];
            out.push(Observation::stereo(q, px[0], px[1]).with_corners(corners));
        }
    }
    out
}

fn without_corners(obs: Vec<Observation>) -> Vec<Observation> {
    obs.into_iter()
        .map(|o| o.with_corners([None, None]))
        .collect()
}

/// Pixel distance, in each camera, between the tool point of `fit` (its chain and models) and
/// the true tool point through the true cameras, worst over `poses`: gauge-free.
fn worst_tool_px(
    fit: &BundleResult,
    truth: &Chain,
    cams: &[CameraModel; 2],
    obs: &[Observation],
) -> f64 {
    let mut worst = 0.0f64;
    for o in obs {
        let p = fit.chain.tool_position(&o.joints).unwrap();
        let t = truth.tool_position(&o.joints).unwrap();
        for (fitted, cam) in fit.models.iter().zip(cams) {
            let d = fitted.project(&p).unwrap() - cam.project(&t).unwrap();
            worst = worst.max(d.norm());
        }
    }
    worst
}

#[test]
fn so101_zero_offsets_and_lateral_origins_are_recovered_without_leaving_along_the_scale() {
    // Hand-calibration zeros (2–3°) and link origins off in every direction (mm), the tip left
    // where the URDF has it (see the next test for why).
    let (nominal, cams) = so101_setup();
    let mut d = Perturbation::zero(5);
    d.joint_offset = [2.0f64, -3.0, 2.5, -2.0, 3.0].map(f64::to_radians).to_vec();
    d.origin_xyz[1] = nalgebra::Vector3::new(1.7, -2.3, 0.9) * 1e-3;
    d.origin_xyz[2] = nalgebra::Vector3::new(1.3, 1.7, -0.8) * 1e-3;
    d.origin_xyz[3] = nalgebra::Vector3::new(0.4, 0.3, 1.9) * 1e-3;
    d.origin_xyz[4] = nalgebra::Vector3::new(-0.4, -1.1, 1.6) * 1e-3;
    let truth = nominal.with_perturbation(&d).unwrap();
    let obs = so101_observations(&nominal, &truth, &cams, 40, 5);
    let options = BundleOptions::with_corrections(&nominal, &Corrections::All).unwrap();
    let b = bundle_fit(&nominal, &obs, [&cams[0], &cams[1]], &options).unwrap();
    assert!(b.rms_px[0] < 1e-4 && b.rms_px[1] < 1e-4, "{:?}", b.rms_px);
    // Every zero but the base yaw's (camera gauge) is kept as a turn, and no correction runs
    // off (the translations-first order grew the links to kilometres).
    for j in ["shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll"] {
        let name = format!("{j}.zero_offset");
        assert!(
            b.kinematic_names.contains(&name),
            "{name}: {:?}",
            b.kinematic_names
        );
    }
    // (m and rad: a few mm, a few degrees.)
    assert!(
        b.perturbation.to_vector().amax() < 0.2,
        "{}",
        b.perturbation.to_vector()
    );
    let held = so101_observations(&nominal, &truth, &cams, 10, 6);
    assert!(worst_tool_px(&b, &truth, &cams, &held) < 1e-3);
}

#[test]
fn so101_gripper_offset_and_wrist_roll_zero_are_one_to_a_single_fiducial_but_not_to_a_tags_corners()
{
    // The gripper body 3 mm off where the URDF puts it (tag and jaws move together): a turn of
    // the wrist roll's zero with the fiducial kept in place explains the fiducial exactly, so
    // the fit cannot tell them apart, and the tool point 67 mm from the tag is off.
    let (nominal, cams) = so101_setup();
    let mut d = Perturbation::zero(5);
    d.tip_xyz = nalgebra::Vector3::new(-2.1, 1.2, -1.8) * 1e-3;
    let truth = nominal.with_perturbation(&d).unwrap();
    let with = so101_observations(&nominal, &truth, &cams, 40, 5);
    let obs = without_corners(with.clone());
    let options = BundleOptions::with_corrections(&nominal, &Corrections::All).unwrap();
    let b = bundle_fit(&nominal, &obs, [&cams[0], &cams[1]], &options).unwrap();
    assert!(b.rms_px[0] < 1e-4 && b.rms_px[1] < 1e-4, "{:?}", b.rms_px);
    assert!(b.dropped.iter().any(|c| c.name.starts_with("tip.origin")));
    let held = so101_observations(&nominal, &truth, &cams, 10, 6);
    assert!(worst_tool_px(&b, &truth, &cams, &held) > 1.0);
    // The tag's corners show the flange's orientation: the gripper's offset is kept and the
    // tool point found, whatever order the detector lists them in.
    let c = bundle_fit(&nominal, &with, [&cams[0], &cams[1]], &options).unwrap();
    assert!(c.rms_px[0] < 1e-4 && c.rms_px[1] < 1e-4, "{:?}", c.rms_px);
    let tips = |r: &BundleResult| {
        r.kinematic_names
            .iter()
            .filter(|n| n.starts_with("tip.origin"))
            .count()
    };
    assert!(tips(&c) > tips(&b), "{:?}", c.kinematic_names);
    assert!(worst_tool_px(&c, &truth, &cams, &held) < 1e-3);
    // Turned off, the corners are not used.
    let off = BundleOptions {
        tag_corners: false,
        ..options
    };
    let b2 = bundle_fit(&nominal, &with, [&cams[0], &cams[1]], &off).unwrap();
    assert!(worst_tool_px(&b2, &truth, &cams, &held) > 1.0);
}

#[test]
fn a_tag_face_that_is_not_the_printed_ones_is_named_in_the_corner_fit() {
    // The rig says the tag faces along flange x where it faces along z: its corners cannot be
    // fitted (unmatched, or fitted pixels worse than the centres). A wrong size alone is not
    // such a sign: with every translation corrected the scale gauge absorbs it (`docs/estimation.md`).
    let (nominal, cams) = so101_setup();
    let mut d = Perturbation::zero(5);
    d.joint_offset[4] = 0.03;
    let truth = nominal.with_perturbation(&d).unwrap();
    let obs = so101_observations(&nominal, &truth, &cams, 40, 5);
    let options = BundleOptions::with_corrections(&nominal, &Corrections::All).unwrap();
    let right = bundle_fit(&nominal, &obs, [&cams[0], &cams[1]], &options).unwrap();
    assert_eq!(right.corners.views_fitted, 80);
    assert!(right.corners.rms_px.unwrap() < 1e-4);
    assert_eq!(
        right.corners.warning(right.rms_px[0].max(right.rms_px[1])),
        None
    );
    let turned = nominal
        .clone()
        .with_fiducial_corners(
            [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                .map(|(a, b)| nalgebra::Vector3::new(0.0, 0.05 + 0.015 * a, 0.045 + 0.015 * b)),
        )
        .unwrap();
    let wrong = bundle_fit(&turned, &obs, [&cams[0], &cams[1]], &options).unwrap();
    let w = wrong
        .corners
        .warning(wrong.rms_px[0].max(wrong.rms_px[1]))
        .unwrap_or_else(|| panic!("no warning: {:?} centre {:?}", wrong.corners, wrong.rms_px));
    assert!(w.contains("normal"), "{w}");
}
