use super::*;
use crate::rig::{loop_settings, oracle_loop, StudyArm};
use crate::setup::{Variant, REALISTIC_BACKLASH_RAD};
use hips::hardware::Arm;
use hips::hips_loop::TagCentre;
use mock_hw::{SimArm, SimClock};
use nalgebra::Vector3;
use std::time::Duration;

fn run(variant: Variant, grid: Vec<usize>, methods: Vec<Method>) -> StudyReport {
    let setup = StudySetup::new(variant, 3).unwrap();
    let mut l = oracle_loop(&setup, 3).unwrap();
    let options = RunOptions {
        methods,
        grid_subset: Some(grid),
        trace_grid_index: None,
        preplan_candidates: 4000,
    };
    run_study(&setup, 3, &mut l, &options).unwrap()
}

#[test]
fn paper_ordering_standard_static_online() {
    // Four mid-workspace targets: both z levels, two ranges.
    let mut methods = Method::paper_methods();
    methods.push(Method::Static);
    let r = run(Variant::Paper, vec![22, 23, 32, 33], methods);
    assert_eq!(r.targets.len(), 4);
    assert_eq!(r.preplan.poses, 40);
    assert_eq!(r.preplan.observed, 40);
    let mean = |name: &str| {
        r.methods
            .iter()
            .find(|m| m.name == name)
            .map(|m| m.stats.mean_mm)
            .unwrap()
    };
    let (s, st, on) = (mean("standard"), mean("static_paper"), mean("online_paper"));
    assert!(s > 10.0, "flight standard {s} mm");
    assert!(s > st && st > on, "standard {s}, static {st}, online {on}");
    assert!(on < 3.0, "online {on} mm");
    // A rig's Static move (bundle models, corrected IK) beats the paper's eq. 1 placement.
    let sb = mean("static");
    assert!(sb < st, "static (bundle) {sb} mm vs static_paper {st} mm");
    for m in &r.methods {
        assert!(m.failures.is_empty(), "{}: {:?}", m.name, m.failures);
    }
    // One residual per transition sample seen (a sample above the image top is missed).
    let t = r.trace.as_ref().unwrap();
    assert!(t.left_px.len() >= 15 && t.left_px.len() <= 20);
}

#[test]
fn on_an_arm_with_unmodelled_errors_the_local_correction_beats_the_global_bundle() {
    // Seed 4 of `hips sim-study --variant unmodelled` (the designed preplan), four targets
    // where the global bundle's compromise leaves 1.6–2.9 mm; both methods meet the same noise
    // draws.
    let setup = StudySetup::new(Variant::Unmodelled, 4).unwrap();
    let mut l = oracle_loop(&setup, 4).unwrap();
    let options = RunOptions {
        methods: vec![Method::Online, Method::OnlineGlobal],
        grid_subset: Some(vec![1, 2, 13, 22]),
        ..RunOptions::default()
    };
    let r = run_study(&setup, 4, &mut l, &options).unwrap();
    let (local, global) = (r.methods[0].stats.mean_mm, r.methods[1].stats.mean_mm);
    assert!(global > 1.0, "online_global {global} mm");
    assert!(
        local < 0.5 * global,
        "online {local} mm vs online_global {global} mm"
    );
}

#[test]
fn the_methods_meet_the_same_noise_on_a_target() {
    // The same method twice on the same targets lands the same way: its noise stream is the
    // target's, not what the methods before it drew (another draw moves the tool by ~0.1 mm).
    let r = run(
        Variant::Paper,
        vec![22, 33],
        vec![Method::OnlinePaper, Method::Standard, Method::OnlinePaper],
    );
    // Not to the bit: the IK (damped least squares from the joints now, as on a rig) starts
    // from where the method before left the arm, and stops within its 0.1 µm tolerance.
    for (a, b) in r.methods[0].errors_mm.iter().zip(&r.methods[2].errors_mm) {
        assert!((a - b).abs() < 1e-5, "{a} mm vs {b} mm");
    }
}

#[test]
fn unreachable_targets_are_dropped() {
    let r = run(Variant::Paper, vec![0, 59], vec![Method::Standard]);
    // Counted either way, never silently lost.
    assert_eq!(
        r.targets.len() + r.unreachable.len() + r.not_visible.len(),
        2
    );
}

#[test]
fn online_bundle_estimates_link_corrections_and_places_the_tool() {
    let setup = StudySetup::new(Variant::Paper, 3).unwrap();
    let mut l = oracle_loop(&setup, 3).unwrap();
    let preplan = study_preplan(&setup, 4000).unwrap();
    let obs = l.run_preplan(&preplan).unwrap();
    assert!(obs.iter().all(|o| o.pixels.iter().all(Option::is_some)));
    let fits = l.static_fit().unwrap();
    let names = l.bundle_fit().unwrap().kinematic_names.clone();
    // Link lengths are among the corrections; the cameras' gauge (one overall scale) leaves
    // at most two of the three.
    let lengths = names.iter().filter(|n| n.ends_with("origin.x")).count();
    assert!((1..=2).contains(&lengths), "{names:?}");
    let calibrations = Calibrations {
        nominal: setup.nominal_cameras.clone(),
        static_models: [fits[0].model.clone(), fits[1].model.clone()],
        bundle: Calibrations::bundle_of(&l),
    };
    let t = Vector3::new(0.52, 0.0, 0.15);
    let cue_px = crate::targets::truth_cues(&setup, &t).unwrap();
    let run = Method::Online.run(&mut l, &calibrations, &cue_px).unwrap();
    // The approach comes down from above: its first samples can be above the image top.
    assert!(
        run.missed <= 6,
        "{} of 20 transition samples missed",
        run.missed
    );
    let err_mm = (l.arm.truth_tool_position().unwrap() - t).norm() * 1000.0;
    assert!(err_mm < 2.0, "online {err_mm} mm");
    // The loop comes back to the calibration for the next method.
    let standard = Method::Standard
        .run(&mut l, &calibrations, &cue_px)
        .unwrap();
    assert!(standard.residuals.is_none());
    let err_mm = (l.arm.truth_tool_position().unwrap() - t).norm() * 1000.0;
    assert!(err_mm > 10.0, "standard {err_mm} mm");
}

#[test]
fn working_branch_preplan_is_elbow_up_within_the_pitch_window() {
    let setup = StudySetup::new(Variant::Paper, 3).unwrap();
    let poses = study_preplan(&setup, 4000).unwrap();
    assert_eq!(poses.len(), 40);
    for q in &poses {
        assert!(q[2] > 0.0, "{q:?}");
        let a4 = q[1] + q[2] + q[3];
        let a4 = hips::kinematics::wrap_angle(a4);
        assert!(
            (-1e-9..=std::f64::consts::FRAC_PI_2 + 1e-9).contains(&a4),
            "{q:?}"
        );
    }
}

#[test]
fn backlash_take_up_makes_a_pose_independent_of_the_way_in() {
    let mut setup = StudySetup::new(Variant::Realistic, 1).unwrap();
    let goal = [0.1, -0.2, 1.0, 0.3];
    // The loop's moves as the study sets them up (`rig::loop_settings`).
    let arrive = |setup: &StudySetup, from: [f64; 4]| {
        let mut arm: StudyArm =
            SimArm::new(setup.truth_arm.clone(), setup.arm.clone(), SimClock::new()).unwrap();
        let planner = loop_settings(setup, TagCentre::default()).planner;
        let lower: Vec<f64> = setup.arm.limits_rad.iter().map(|l| l.0).collect();
        for to in [&from[..], &goal[..]] {
            let now = arm.read_joints().unwrap();
            for q in planner.moves(&now, to, Some(&lower)).unwrap() {
                arm.move_to(&q, Duration::from_secs(60)).unwrap();
            }
        }
        arm.truth_link_angles()
    };
    let below = [0.0, -0.3, 0.9, 0.2];
    let above = [0.2, -0.1, 1.1, 0.4];
    // Without take-up the 0.25° dead band shows: the link angles differ by the backlash.
    let (a, b) = (arrive(&setup, below), arrive(&setup, above));
    let band = REALISTIC_BACKLASH_RAD;
    for j in 0..4 {
        assert!(
            ((a[j] - b[j]).abs() - band).abs() < 1e-9,
            "joint {j}: {} {}",
            a[j],
            b[j]
        );
    }
    setup.backlash_takeup_rad = 2.0 * band;
    let (a, b) = (arrive(&setup, below), arrive(&setup, above));
    for j in 0..4 {
        assert!((a[j] - b[j]).abs() < 1e-12, "joint {j}: {} {}", a[j], b[j]);
    }
}
