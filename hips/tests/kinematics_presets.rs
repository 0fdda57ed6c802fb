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
