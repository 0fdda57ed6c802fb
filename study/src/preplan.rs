//! The study's preplan (`paper-study.md`, "The preplanned trajectory"): poses from the
//! Halton candidates of `hips::preplan` over the set-up's [`PreplanFamily`], judged only by the
//! joint space, the reach and what the nominal chain and cameras say is visible, then chosen
//! ([`PreplanSelection`]) for the protocol's declared work volume
//! ([`hips::preplan_design`]) or spread out ([`hips::preplan::generate_preplan`]); no target.

use hips::preplan::{generate_preplan, visible_candidates, PreplanOptions};
use hips::preplan_design::{box_grid, design_preplan, reachable_work_points, PreplanSelection};
use hips::visibility::{Outline, VisibilityPolicy};
use mock_hw::render::RayModel;
use nalgebra::Vector3;

use crate::error::StudyError;
use crate::setup::{PreplanFamily, StudySetup};

/// The visibility rule of the study's preplan ([`hips::visibility::VisibilityPolicy`], the
/// rule `hips calibrate` uses): the fiducial's centre 20 px inside both nominal images; for a
/// flat fiducial (the realistic variant's plate) also its printed face (−x of the flange)
/// within `max_view_angle_rad` of the direction to both cameras and the whole plate (its
/// corners, a quarter of the side beyond the tag) 10 px inside both images; with
/// [`StudySetup::preplan_volume_m`] the tool point inside that volume.
pub fn study_visibility(setup: &StudySetup) -> VisibilityPolicy {
    VisibilityPolicy {
        image_margin_px: 20.0,
        facing: setup.max_view_angle_rad.map(|a| (-Vector3::x(), a)),
        workspace_m: setup.preplan_volume_m,
        outline: setup.plate_size_m.map(|side| {
            Outline::square(
                *setup.nominal_chain.fiducial(),
                Vector3::y(),
                Vector3::z(),
                1.25 * side,
                10.0,
            )
        }),
        ..VisibilityPolicy::default()
    }
}

/// Maps the preplan generator's coordinates to joint angles (rad).
type ToJoints = Box<dyn Fn(&[f64]) -> Vec<f64>>;

/// Work points of the design along each axis of the protocol's work volume
/// ([`StudySetup::target_volume_m`]): 0.10 m apart in x and y, 0.125 m in z.
pub const WORK_GRID: [usize; 3] = [4, 5, 3];

/// The study's preplan: 40 poses of the Halton candidates over the set-up's
/// [`PreplanFamily`] that are inside the joint limits and visible by [`study_visibility`] with
/// the nominal chain and cameras, chosen by the set-up's [`PreplanSelection`]:
/// [`PreplanSelection::Designed`] for the least predicted placement error of the bundle fit
/// over the [`WORK_GRID`] points of the protocol's work volume that the nominal kinematics
/// reach, [`PreplanSelection::Spread`] by farthest-point spread in both images and the joints.
pub fn study_preplan(setup: &StudySetup, candidates: usize) -> Result<Vec<Vec<f64>>, StudyError> {
    let limits = setup.arm.limits_rad.clone();
    // Generator coordinates → joints.
    let (coord_limits, to_joints): (Vec<(f64, f64)>, ToJoints) = match setup.preplan_family {
        PreplanFamily::FullJointSpace => (limits.clone(), Box::new(|u: &[f64]| u.to_vec())),
        PreplanFamily::WorkingBranch {
            pitch_min_rad,
            pitch_max_rad,
        } => {
            let mut l = limits.clone();
            if l.len() != 4 {
                return Err(StudyError::Config(format!(
                    "working-branch preplan needs the 4-joint paper arm, got {} joints",
                    l.len()
                )));
            }
            l[2] = (l[2].0.max(0.0), l[2].1);
            l[3] = (pitch_min_rad, pitch_max_rad);
            (
                l,
                Box::new(|u: &[f64]| {
                    vec![
                        u[0],
                        u[1],
                        u[2],
                        hips::kinematics::wrap_angle(u[3] - u[1] - u[2]),
                    ]
                }),
            )
        }
    };
    let options = PreplanOptions {
        poses: setup.preplan_poses,
        candidates,
        limits_rad: coord_limits,
        limit_margin_rad: 0.0,
        joint_weight: 0.5,
    };
    let size = setup.nominal_cameras[0].image_size();
    let within = |q: &[f64]| {
        q.iter()
            .zip(&limits)
            .all(|(v, (lo, hi))| v >= lo && v <= hi)
    };
    let visibility = study_visibility(setup);
    let feature = |u: &[f64]| {
        let q = to_joints(u);
        if !within(&q) {
            return None;
        }
        visibility.check(&setup.nominal_chain, &setup.nominal_cameras, &q)
    };
    if setup.preplan_selection == PreplanSelection::Spread {
        let poses = generate_preplan(&options, size, feature)?;
        return Ok(poses.into_iter().map(|p| to_joints(&p.q_rad)).collect());
    }
    let candidates: Vec<Vec<f64>> = visible_candidates(&options, feature)?
        .iter()
        .map(|p| to_joints(&p.q_rad))
        .collect();
    let (lo, hi) = setup.target_volume_m();
    let work = reachable_work_points(
        &setup.nominal_kinematics()?,
        &box_grid(&lo, &hi, WORK_GRID),
        &setup.arm.start_rad,
    );
    let bundle = crate::rig::loop_settings(setup, hips::loop_settings::TagCentre::default())
        .bundle_options(&setup.nominal_chain)?;
    let cameras = [&setup.nominal_cameras[0], &setup.nominal_cameras[1]];
    let design = design_preplan(
        &setup.nominal_chain,
        cameras,
        &bundle,
        &candidates,
        &work,
        setup.preplan_poses,
    )?;
    Ok(design
        .chosen
        .into_iter()
        .map(|i| candidates[i].clone())
        .collect())
}
