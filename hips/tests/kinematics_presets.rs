//! The preset files in `presets/` agree with the code constructors, and the URDF and TOML
//! descriptions of the OpenManipulator-X give the same forward kinematics.

use hips::kinematics::Chain;
use hips::HipsError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn preset(name: &str) -> String {
    format!("{}/../presets/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// Joint vectors drawn uniformly within the chain's limits (±π where unlimited).
fn random_joints(chain: &Chain, rng: &mut ChaCha8Rng, count: usize) -> Vec<Vec<f64>> {
    (0..count)
        .map(|_| {
            chain
                .joints()
                .iter()
                .map(|j| {
                    let (lo, hi) = j.limits().sampling_interval();
                    rng.gen_range(lo..=hi)
                })
                .collect()
        })
        .collect()
}

fn assert_same_kinematics(a: &Chain, b: &Chain, seed: u64) {
    assert_eq!(a.dof(), b.dof());
    for (ja, jb) in a.joints().iter().zip(b.joints()) {
        assert_eq!(ja.name(), jb.name());
        assert!(
            (ja.limits().lower - jb.limits().lower).abs() < 1e-12,
            "{}",
            ja.name()
        );
        assert!(
            (ja.limits().upper - jb.limits().upper).abs() < 1e-12,
            "{}",
            ja.name()
        );
    }
    assert!((a.down().into_inner() - b.down().into_inner()).norm() < 1e-15);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for q in random_joints(a, &mut rng, 50) {
        let fa = a.world_from_flange(&q).unwrap();
        let fb = b.world_from_flange(&q).unwrap();
        assert!(
            (fa.translation.vector - fb.translation.vector).norm() < 1e-12,
            "{q:?}"
        );
        assert!(fa.rotation.angle_to(&fb.rotation) < 1e-12, "{q:?}");
        let d = a.fiducial_position(&q).unwrap() - b.fiducial_position(&q).unwrap();
        assert!(d.norm() < 1e-12);
        let d = a.tool_position(&q).unwrap() - b.tool_position(&q).unwrap();
        assert!(d.norm() < 1e-12);
    }
}

#[test]
fn paper_arm_file_matches_code() {
    let file = Chain::from_toml_file(preset("paper-arm.toml")).unwrap();
    assert_same_kinematics(&file, &Chain::paper_arm(), 1);
    assert_eq!(file.name(), "paper-arm");
}

#[test]
fn openmanipulator_toml_matches_code() {
    let file = Chain::from_toml_file(preset("openmanipulator-x.toml")).unwrap();
    assert_eq!(file, Chain::openmanipulator_x());
}

#[test]
fn openmanipulator_urdf_matches_toml() {
    let toml = Chain::from_toml_file(preset("openmanipulator-x.toml")).unwrap();
    let urdf = Chain::from_urdf_file(
        preset("openmanipulator-x.urdf"),
        "world",
        "end_effector_link",
    )
    .unwrap();
    assert_same_kinematics(&urdf, &toml, 2);
    // The joint origins come out identical (no fixed transform with a rotation to fold).
    for (a, b) in urdf.joints().iter().zip(toml.joints()) {
        assert!(
            (a.origin().xyz - b.origin().xyz).norm() < 1e-15,
            "{}",
            a.name()
        );
    }
    assert!((urdf.tip().xyz - toml.tip().xyz).norm() < 1e-15);
}

#[test]
fn openmanipulator_urdf_gripper_is_refused() {
    let e = Chain::from_urdf_file(
        preset("openmanipulator-x.urdf"),
        "world",
        "gripper_left_link",
    )
    .unwrap_err();
    match e {
        HipsError::UnsupportedJoint {
            joint,
            joint_type,
            file,
        } => {
            assert_eq!(joint, "gripper_left_joint");
            assert_eq!(joint_type, "prismatic");
            assert!(file.ends_with("openmanipulator-x.urdf"));
        }
        other => panic!("{other}"),
    }
}

#[test]
fn missing_file_names_the_path() {
    let e = Chain::from_toml_file(preset("no-such-arm.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no-such-arm.toml"), "{e}");
}

/// The SO-101 tool point from the spec table (`shared/spec/so101-feetech.md`), composed here
/// joint by joint with nalgebra, independently of the URDF loader. The angles are the URDF's own
/// rounded values (3.14159, 1.5708), not π: the test must compose what the file says.
#[allow(clippy::approx_constant)]
fn so101_tool_by_hand(q: &[f64; 5]) -> nalgebra::Vector3<f64> {
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
    let t = |xyz: [f64; 3], rpy: [f64; 3]| {
        Isometry3::from_parts(
            Translation3::new(xyz[0], xyz[1], xyz[2]),
            UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
        )
    };
    let joints = [
        t(
            [0.0207909, -0.0230745, 0.0948817],
            [-3.14159, 6.03684e-16, 1.5708],
        ),
        t([-0.0303992, -0.0182778, -0.0542], [-1.5708, -1.5708, 0.0]),
        t([-0.11257, -0.028, 2.46e-16], [-1.23e-15, 5.76e-16, 1.5708]),
        t([-0.1349, 0.0052, 1.65e-16], [3.25e-15, 2.86e-15, -1.5708]),
        t([0.0, -0.0611, 0.0181], [1.5708, -9.38e-08, 3.14159]),
    ];
    let mut pose = Isometry3::identity();
    for (origin, &angle) in joints.iter().zip(q) {
        pose = pose * origin * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle);
    }
    let frame = t(
        [-0.0079, -0.000218121, -0.0981274],
        [1.5708, 1.2e-16, 1.5708],
    );
    (pose * frame).translation.vector
}

#[test]
fn so101_urdf_is_the_spec_geometry_with_five_arm_joints() {
    let chain = Chain::from_urdf_file(preset("so101.urdf"), "base", "gripperframe").unwrap();
    let names: Vec<&str> = chain.joints().iter().map(|j| j.name()).collect();
    assert_eq!(
        names,
        [
            "shoulder_pan",
            "shoulder_lift",
            "elbow_flex",
            "wrist_flex",
            "wrist_roll"
        ]
    );
    assert!((chain.joints()[2].limits().upper - 1.69).abs() < 1e-12);
    assert!((chain.joints()[4].limits().lower + 2.74385).abs() < 1e-12);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for q in random_joints(&chain, &mut rng, 30) {
        let by_hand = so101_tool_by_hand(&[q[0], q[1], q[2], q[3], q[4]]);
        let loaded = chain.tool_position(&q).unwrap();
        // 1 nm: the loader keeps origins as xyz + rpy and rebuilds rotations from them.
        assert!(
            (loaded - by_hand).norm() < 1e-9,
            "{q:?}: {loaded:?} vs {by_hand:?}"
        );
    }
    // Wrist roll turns the jaws about the approach axis: it moves the tool point by less than
    // the 8 mm the jaw centre sits off that axis (so it stays free in a position + pitch target).
    let mut q = vec![0.3, 0.4, -0.5, 0.6, 0.0];
    let p0 = chain.tool_position(&q).unwrap();
    q[4] = 1.5;
    let p1 = chain.tool_position(&q).unwrap();
    assert!((p1 - p0).norm() < 0.017, "{}", (p1 - p0).norm());
    // The jaw is a separate servo: a chain through it has six joints, the last the gripper.
    let jaw = Chain::from_urdf_file(preset("so101.urdf"), "base", "moving_jaw").unwrap();
    assert_eq!(jaw.dof(), 6);
    assert_eq!(jaw.joints()[5].name(), "gripper");
}
