use super::*;
use crate::app::mock_rig::default_mock_rig;
use crate::app::rig_settings::{nominal_kinematics, nominal_models};

/// The rig's `[safety]` box in SI (1 rad/s).
fn box_of(rig: &Rig) -> SafetySettings {
    SafetySettings {
        workspace_min_m: Vector3::from(rig.safety.workspace_min_mm) / 1000.0,
        workspace_max_m: Vector3::from(rig.safety.workspace_max_mm) / 1000.0,
        max_joint_speed_rad_s: 1.0,
        torque_off_on_exit: false,
    }
}

fn pose(q: f64) -> PlannedPose {
    (vec![q], [Vector2::zeros(); 2])
}

#[test]
fn poses_are_ordered_around_paths_that_leave_the_box_and_unreachable_ones_dropped() {
    // One joint; a "wall" at 0.5 rad no path may cross, and 2.0 rad reachable from nowhere.
    let ok = |a: &[f64], b: &[f64]| (a[0] < 0.5) == (b[0] < 0.5) && a[0] != 2.0 && b[0] != 2.0;
    let poses = vec![pose(0.0), pose(0.9), pose(0.3), pose(2.0), pose(0.1)];
    let (ordered, dropped) = order_by_safe_paths(poses, ok);
    let q: Vec<f64> = ordered.iter().map(|p| p.0[0]).collect();
    // The first stays first; nearest safe next each time; 0.9 is behind the wall.
    assert_eq!(q, vec![0.0, 0.1, 0.3]);
    let d: Vec<f64> = dropped.iter().map(|p| p.0[0]).collect();
    assert_eq!(d, vec![0.9, 2.0]);
    for w in ordered.windows(2) {
        assert!(ok(&w[0].0, &w[1].0));
    }
    // A leftover that fits between two neighbours is put there.
    let near = |a: &[f64], b: &[f64]| (a[0] - b[0]).abs() <= 0.25;
    let (ordered, dropped) =
        order_by_safe_paths(vec![pose(0.0), pose(0.2), pose(0.4), pose(0.1)], near);
    let q: Vec<f64> = ordered.iter().map(|p| p.0[0]).collect();
    assert_eq!(q, vec![0.0, 0.1, 0.2, 0.4]);
    assert!(dropped.is_empty());
}

#[test]
fn every_pose_and_every_move_of_the_mock_rigs_plan_stays_in_the_box() {
    let loaded = default_mock_rig().unwrap();
    let kinematics = nominal_kinematics(&loaded).unwrap();
    let nominal = nominal_models(&loaded).unwrap();
    let rig = &loaded.rig;
    let safety = box_of(rig);
    let settings = plan_settings(true, 40, 4000, 0.04);
    let poses = make_plan(&kinematics, &nominal, &safety, &settings, None).unwrap();
    assert_eq!(poses.len(), 40);
    let guard = guard_limits(&kinematics, &safety);
    for (k, w) in poses.windows(2).enumerate() {
        guard
            .check_path(&kinematics, &w[0].0, &w[1].0)
            .unwrap_or_else(|e| panic!("move {k}: {e}"));
    }
}

#[test]
fn a_designed_plan_predicts_a_smaller_placement_error_and_stays_in_the_box() {
    let loaded = default_mock_rig().unwrap();
    let kinematics = nominal_kinematics(&loaded).unwrap();
    let nominal = nominal_models(&loaded).unwrap();
    let mut rig = loaded.rig.clone();
    rig.hips.preplan = "designed".into();
    let safety = box_of(&rig);
    let start = [0.0, -0.3, 1.2, 0.3];
    let spread = plan_settings(true, 40, 20_000, 0.04);
    let design = rig_design(&rig, &kinematics).expect("preplan = designed");
    // The paper grid's box, and the approach starts 100 mm above it (z down).
    let expected = [[0.4, -0.2, 0.05], [0.7, 0.2, 0.3]];
    for (got, want) in [design.volume_m.0, design.volume_m.1].iter().zip(expected) {
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{:?}", design.volume_m);
        }
    }
    let designed = spread.clone().with_design(Some(design.clone()));
    let guard = guard_limits(&kinematics, &safety);
    let mut predicted = Vec::new();
    for settings in [&spread, &designed] {
        let poses = make_plan(&kinematics, &nominal, &safety, settings, Some(&start)).unwrap();
        assert_eq!(poses.len(), 40);
        for (k, w) in poses.windows(2).enumerate() {
            guard
                .check_path(&kinematics, &w[0].0, &w[1].0)
                .unwrap_or_else(|e| panic!("move {k}: {e}"));
        }
        let (lo, hi) = (
            Vector3::from(design.volume_m.0),
            Vector3::from(design.volume_m.1),
        );
        let work = reachable_work_points(&kinematics, &box_grid(&lo, &hi, design.grid), &start);
        assert!(work.len() >= 40, "{} work points", work.len());
        let joints: Vec<Vec<f64>> = poses.into_iter().map(|p| p.0).collect();
        let bundle = LoopSettings::default()
            .bundle_options(&kinematics.chain)
            .unwrap();
        predicted.push(
            hips::preplan_design::predicted_placement_rms_mm_per_px(
                &kinematics.chain,
                [&nominal[0], &nominal[1]],
                &bundle,
                &joints,
                &work,
            )
            .unwrap(),
        );
    }
    eprintln!(
        "predicted placement RMS: spread {:.3}, designed {:.3} mm/px",
        predicted[0], predicted[1]
    );
    assert!(predicted[1] < 0.9 * predicted[0], "{predicted:?}");
    // The plan file keeps what the poses were designed for; an old file without it reads
    // as spread.
    let json = serde_json::to_string(&designed).unwrap();
    let back: PlanSettings = serde_json::from_str(&json).unwrap();
    assert_eq!(back.design, Some(design));
    let old = json.replace(
        &format!(
            ",\"design\":{}",
            serde_json::to_string(&back.design).unwrap()
        ),
        "",
    );
    let old: PlanSettings = serde_json::from_str(&old).unwrap();
    assert_eq!(old.design, None);
}

#[test]
fn a_design_for_a_volume_the_arm_cannot_reach_is_refused_naming_the_setting() {
    let loaded = default_mock_rig().unwrap();
    let kinematics = nominal_kinematics(&loaded).unwrap();
    let nominal = nominal_models(&loaded).unwrap();
    let rig = &loaded.rig;
    let safety = box_of(rig);
    let far = PlanDesign {
        volume_m: ([3.0, 3.0, 0.1], [3.5, 3.5, 0.3]),
        grid: DESIGN_GRID,
        fit: "all".into(),
        corrections: "lengths+offsets".into(),
    };
    let settings = plan_settings(true, 40, 4000, 0.04).with_design(Some(far));
    let e = make_plan(&kinematics, &nominal, &safety, &settings, None).unwrap_err();
    let s = format!("{e:#}");
    assert!(
        s.contains("reaches no point") && s.contains("work_volume_min_mm"),
        "{s}"
    );
}
