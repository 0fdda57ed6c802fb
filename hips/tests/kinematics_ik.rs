//! Inverse kinematics: round trips, the closed form of the paper arm, unreachable targets,
//! joint limits, orientation constraints, singularity reporting.

use std::f64::consts::FRAC_PI_4;

use hips::kinematics::{
    paper_arm_ik, wrap_angle, Branch, Chain, IkOptions, Joint, JointLimits, JointSign,
    OrientationConstraint, Origin, PAPER_ARM_LENGTHS_M, PAPER_ARM_TRUTH_LENGTHS_M,
};
use hips::HipsError;
use nalgebra::{Unit, Vector3};
use proptest::prelude::*;

/// The paper study's elbow-up requirement: z down ⇒ q3 > 0.
const ELBOW_UP: Branch = Branch::Require(JointSign {
    joint: 2,
    positive: true,
});

fn spec_grid() -> Vec<Vector3<f64>> {
    let mut v = Vec::new();
    for z in [0.15, 0.30] {
        for y in [-0.20, -0.10, 0.0, 0.10, 0.20] {
            for x in [0.40, 0.46, 0.52, 0.58, 0.64, 0.70] {
                v.push(Vector3::new(x, y, z));
            }
        }
    }
    v
}

#[test]
fn dls_agrees_with_the_closed_form_on_the_spec_grid() {
    for (lengths, chain) in [
        (PAPER_ARM_LENGTHS_M, Chain::paper_arm()),
        (
            PAPER_ARM_TRUTH_LENGTHS_M,
            Chain::paper_arm_with_lengths(PAPER_ARM_TRUTH_LENGTHS_M).unwrap(),
        ),
    ] {
        let opts = IkOptions::tool_pitch(FRAC_PI_4).with_branch(ELBOW_UP);
        let mut reachable = 0;
        for t in spec_grid() {
            let exact = paper_arm_ik(lengths, &t, FRAC_PI_4, true);
            let dls = chain.solve_ik(&t, &[0.0; 4], &opts);
            match (exact, dls) {
                (Ok(qe), Ok(sol)) => {
                    reachable += 1;
                    for i in 0..4 {
                        let d = wrap_angle(sol.q[i] - qe[i]).abs();
                        assert!(d < 1e-5, "{t}: joint {i}: {:?} vs {qe:?}", sol.q);
                    }
                    assert!(sol.position_error_m < 1e-7);
                }
                (
                    Err(HipsError::Unreachable { distance_m: de, .. }),
                    Err(err @ HipsError::Unreachable { distance_m: dd, .. }),
                ) => {
                    let t = format!("{:?} {err}", t.as_slice());
                    // Both refuse; the DLS residual cannot be below the exact distance.
                    assert!(dd >= de - 1e-5, "{t}: dls {dd} < exact {de}");
                    assert!(dd <= de + 2e-3, "{t}: dls {dd} > exact {de}");
                }
                (e, d) => panic!("{t}: closed form {e:?} vs DLS {d:?}"),
            }
        }
        // The spec: the paper kept 50 of 60; with this arm a few more survive.
        assert!((50..60).contains(&reachable), "{reachable} reachable");
    }
}

#[test]
fn unreachable_reports_the_distance() {
    let c = Chain::paper_arm();
    // Position only: 1.0 m straight ahead, 0.75 m reach.
    let e = c
        .solve_ik(
            &Vector3::new(1.0, 0.0, 0.0),
            &[0.0; 4],
            &IkOptions::default(),
        )
        .unwrap_err();
    match e {
        HipsError::Unreachable {
            distance_m,
            target_m,
            ..
        } => {
            assert!((distance_m - 0.25).abs() < 1e-4, "{distance_m}");
            assert_eq!(target_m, [1.0, 0.0, 0.0]);
        }
        other => panic!("{other}"),
    }
    // A 45° pitch target beyond reach: same distance as the closed form.
    let t = Vector3::new(0.8, 0.1, 0.3);
    let exact = match paper_arm_ik(PAPER_ARM_LENGTHS_M, &t, FRAC_PI_4, true) {
        Err(HipsError::Unreachable { distance_m, .. }) => distance_m,
        other => panic!("{other:?}"),
    };
    let opts = IkOptions::tool_pitch(FRAC_PI_4).with_branch(ELBOW_UP);
    match c.solve_ik(&t, &[0.0; 4], &opts).unwrap_err() {
        HipsError::Unreachable { distance_m, .. } => {
            assert!(
                (distance_m - exact).abs() < 2e-3,
                "dls {distance_m} vs exact {exact}"
            )
        }
        other => panic!("{other}"),
    }
}

/// The paper arm with the yaw limited to ±0.5 rad.
fn yaw_limited_arm() -> Chain {
    let c = Chain::paper_arm();
    let mut joints: Vec<Joint> = c.joints().to_vec();
    joints[0] = Joint::revolute(
        "yaw",
        Origin::identity(),
        Vector3::z(),
        JointLimits::new(-0.5, 0.5, "yaw").unwrap(),
    )
    .unwrap();
    Chain::new("limited", joints, *c.tip())
        .unwrap()
        .with_down(Vector3::z())
        .unwrap()
}

#[test]
fn joint_limits_are_respected() {
    let c = yaw_limited_arm();
    // Reachable by distance, but at yaw 1.0 rad: the closest point is in the yaw = 0.5 plane.
    let r = 0.6;
    let t = Vector3::new(r * 1.0f64.cos(), r * 1.0f64.sin(), 0.1);
    match c
        .solve_ik(&t, &[0.0; 4], &IkOptions::default())
        .unwrap_err()
    {
        HipsError::Unreachable { distance_m, .. } => {
            let expect = r * 0.5f64.sin();
            assert!(
                (distance_m - expect).abs() < 1e-4,
                "{distance_m} vs {expect}"
            );
        }
        other => panic!("{other}"),
    }
    // A seed outside the limits is clamped; the solution is within them.
    let t = Vector3::new(0.5, 0.2, 0.1);
    let sol = c
        .solve_ik(&t, &[2.0, 0.0, 0.0, 0.0], &IkOptions::default())
        .unwrap();
    c.check_limits(&sol.q).unwrap();
    assert!((c.tool_position(&sol.q).unwrap() - t).norm() < 1e-6);
}

#[test]
fn branch_preference_and_requirement() {
    let c = Chain::paper_arm();
    let t = Vector3::new(0.5, 0.0, 0.2);
    let down = JointSign {
        joint: 2,
        positive: false,
    };
    let opts = IkOptions::tool_pitch(0.3).with_branch(Branch::Require(down));
    let sol = c.solve_ik(&t, &[0.0, 0.0, 0.5, 0.0], &opts).unwrap();
    assert!(sol.q[2] < 0.0);
    let exact = paper_arm_ik(PAPER_ARM_LENGTHS_M, &t, 0.3, false).unwrap();
    for (got, want) in sol.q.iter().zip(exact) {
        assert!(wrap_angle(got - want).abs() < 1e-5);
    }
    let opts = IkOptions::tool_pitch(0.3).with_branch(Branch::Prefer(JointSign {
        joint: 2,
        positive: true,
    }));
    let sol = c.solve_ik(&t, &[0.0, 0.0, -0.5, 0.0], &opts).unwrap();
    assert!(sol.q[2] > 0.0);
}

#[test]
fn same_input_same_answer() {
    let c = Chain::openmanipulator_x();
    let t = Vector3::new(0.2, -0.05, 0.1);
    let opts = IkOptions::tool_pitch(0.2);
    let a = c.solve_ik(&t, &[0.0; 4], &opts).unwrap();
    let b = c.solve_ik(&t, &[0.0; 4], &opts).unwrap();
    assert_eq!(a, b);
}

#[test]
fn near_singular_targets_report_the_condition() {
    let c = Chain::paper_arm();
    let easy = c
        .solve_ik(
            &Vector3::new(0.45, 0.1, 0.2),
            &[0.0; 4],
            &IkOptions::default(),
        )
        .unwrap();
    assert!(!easy.near_singular, "condition {}", easy.condition);
    let stretched = c
        .solve_ik(
            &Vector3::new(0.7499999, 0.0, 0.0),
            &[0.0, 0.1, 0.1, 0.1],
            &IkOptions::default(),
        )
        .unwrap();
    assert!(stretched.near_singular, "condition {}", stretched.condition);
    assert!(stretched.condition > 100.0 * easy.condition);
}

#[test]
fn bad_inputs_are_refused() {
    let c = Chain::paper_arm();
    let t = Vector3::new(0.5, 0.0, 0.2);
    assert!(matches!(
        c.solve_ik(&t, &[0.0; 3], &IkOptions::default()),
        Err(HipsError::JointCount {
            expected: 4,
            got: 3,
            ..
        })
    ));
    assert!(c
        .solve_ik(
            &Vector3::new(f64::NAN, 0.0, 0.0),
            &[0.0; 4],
            &IkOptions::default()
        )
        .is_err());
    assert!(c
        .solve_ik(&t, &[0.0; 4], &IkOptions::tool_pitch(2.0))
        .is_err());
    let bad_branch = IkOptions::default().with_branch(Branch::Require(JointSign {
        joint: 7,
        positive: true,
    }));
    assert!(c.solve_ik(&t, &[0.0; 4], &bad_branch).is_err());
}

/// A 6-DOF arm (PUMA-like, z up) for the tool-axis constraint.
fn six_dof() -> Chain {
    let lim = JointLimits::new(-2.8, 2.8, "j").unwrap();
    let j = |n: &str, xyz: [f64; 3], axis: [f64; 3]| {
        Joint::revolute(
            n,
            Origin::new(Vector3::from(xyz), Vector3::zeros()),
            Vector3::from(axis),
            lim,
        )
        .unwrap()
    };
    Chain::new(
        "six",
        vec![
            j("j1", [0.0, 0.0, 0.1], [0.0, 0.0, 1.0]),
            j("j2", [0.0, 0.0, 0.1], [0.0, 1.0, 0.0]),
            j("j3", [0.0, 0.0, 0.3], [0.0, 1.0, 0.0]),
            j("j4", [0.05, 0.0, 0.0], [1.0, 0.0, 0.0]),
            j("j5", [0.25, 0.0, 0.0], [0.0, 1.0, 0.0]),
            j("j6", [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
        ],
        Origin::from_xyz(0.08, 0.0, 0.0),
    )
    .unwrap()
    .with_tool(Vector3::new(0.02, 0.0, 0.0))
    .unwrap()
}

proptest! {
    // Fixed seed: the suite repeats exactly (docs/conventions.md, Randomness). Checked by hand
    // with random seeds and PROPTEST_CASES=500..1000.
    #![proptest_config(ProptestConfig {
        cases: 24,
        rng_seed: proptest::test_runner::RngSeed::Fixed(2007),
        ..ProptestConfig::default()
    })]

    /// Paper arm: FK of a random elbow-up pose, then IK with that pose's pitch, from zero.
    #[test]
    fn paper_arm_round_trip(q1 in -3.0f64..3.0, q2 in -1.0f64..1.5, q3 in 0.2f64..2.5, q4 in -1.5f64..1.5) {
        let c = Chain::paper_arm();
        let q = [q1, q2, q3, q4];
        let t = c.tool_position(&q).unwrap();
        let pitch = c.tool_pitch(&q).unwrap();
        let opts = IkOptions::tool_pitch(pitch).with_branch(ELBOW_UP);
        let sol = c.solve_ik(&t, &[0.0; 4], &opts).unwrap();
        prop_assert!((c.tool_position(&sol.q).unwrap() - t).norm() < 1e-6);
        prop_assert!((c.tool_pitch(&sol.q).unwrap() - pitch).abs() < 1e-6);
        prop_assert!(sol.q[2] > 0.0);
        c.check_limits(&sol.q).unwrap();
    }

    /// OpenManipulator-X: random pose within the limits, position + pitch, from its home pose.
    #[test]
    fn openmanipulator_round_trip(u in prop::array::uniform4(0.05f64..0.95)) {
        let c = Chain::openmanipulator_x();
        let q: Vec<f64> = c.joints().iter().zip(u).map(|(j, u)| {
            let l = j.limits();
            l.lower + u * (l.upper - l.lower)
        }).collect();
        let t = c.tool_position(&q).unwrap();
        let pitch = c.tool_pitch(&q).unwrap();
        let sol = c.solve_ik(&t, &[0.0; 4], &IkOptions::tool_pitch(pitch)).unwrap();
        prop_assert!((c.tool_position(&sol.q).unwrap() - t).norm() < 1e-6);
        prop_assert!((c.tool_pitch(&sol.q).unwrap() - pitch).abs() < 1e-6);
        c.check_limits(&sol.q).unwrap();
    }

    /// 6-DOF: position + tool axis.
    #[test]
    fn six_dof_tool_axis_round_trip(u in prop::array::uniform6(-0.8f64..0.8)) {
        let c = six_dof();
        let q = u.to_vec();
        let t = c.tool_position(&q).unwrap();
        // Away from the singularities (tool on the base axis, wrist axes aligned), where DLS
        // converges only linearly; those are covered by the condition-number test.
        prop_assume!(t.x.hypot(t.y) > 0.15 && q[4].abs() > 0.1);
        let axis = Unit::new_normalize(c.tool_axis_world(&q).unwrap());
        let opts = IkOptions { orientation: Some(OrientationConstraint::ToolAxis(axis)), ..IkOptions::default() };
        let sol = c.solve_ik(&t, &[0.0; 6], &opts).unwrap();
        prop_assert!((c.tool_position(&sol.q).unwrap() - t).norm() < 1e-6);
        let got = c.tool_axis_world(&sol.q).unwrap();
        prop_assert!(got.cross(&axis).norm().atan2(got.dot(&axis)) < 1e-6);
        c.check_limits(&sol.q).unwrap();
    }
}
