//! The preplanned trajectory of a rig (paper §2.2) and the file that keeps it in a run folder
//! (`plan.json`), so that `hips calibrate --resume` goes on with the very same poses.
//!
//! Poses come from [`hips::preplan::generate_preplan`] (Halton candidates in the joint limits,
//! farthest-point spread over both images and joint space), keeping those where the nominal
//! FK of the fiducial projects into both nominal images with a margin, with every guarded point
//! of the arm (moving joint origins, tool, fiducial) inside the safety workspace, and — for a
//! flat tag whose face direction is known — facing both cameras: the box from the rig's
//! `[safety]`, the rest the one rule [`hips::visibility::VisibilityPolicy`], which the study's
//! preplan uses too. They are then ordered so that every move between them stays in the box all
//! the way ([`order_by_safe_paths`]).

use std::path::Path;

use anyhow::{bail, Context, Result};
use hips::camera::CameraModel;
use hips::chain_kinematics::ChainKinematics;
use hips::estimate::FitOptions;
use hips::hardware::Arm;
use hips::loop_settings::LoopSettings;
use hips::planner::take_up_waypoint;
use hips::preplan::{generate_preplan, visible_candidates, PreplanOptions, PreplanPose};
use hips::preplan_design::{box_grid, design_preplan, reachable_work_points, PreplanSelection};
use hips::visibility::VisibilityPolicy;
use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::demo_targets::work_volume_m;
use super::fit_report::image_size;
use super::hardware::{guard_limits, RigHardware, SafetySettings};
use super::rig_settings::fit_set;
use crate::rig::Rig;

/// The plan file of a run folder.
pub const PLAN_FILE: &str = "plan.json";

/// How poses are chosen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanSettings {
    /// Number of poses.
    pub poses: usize,
    /// Halton candidates drawn.
    pub candidates: usize,
    /// The fiducial must project this far inside both image borders (px).
    pub image_margin_px: f64,
    /// For a flat fiducial: its printed face normal in the flange frame and the largest angle
    /// (rad) between it and the direction to each camera; `None` for a point-like fiducial.
    pub facing: Option<([f64; 3], f64)>,
    /// The fiducial's reach around its centre (m): points this far from the centre along
    /// each world axis must project inside both images too, so a tag near a border is whole
    /// in the image, not cut. 0 for a point.
    #[serde(default)]
    pub fiducial_radius_m: f64,
    /// The loop's backlash take-up (rad, `[hips] backlash_takeup_deg`; 0 = off): a pose is
    /// kept only when its take-up waypoint (every joint up to this much below it) is inside
    /// the box too, and the move order checks the path through the waypoint.
    #[serde(default)]
    pub backlash_takeup_rad: f64,
    /// The volume where the work happens (min, max corners, world m): the tool point must be
    /// inside it at every pose, so the calibration sees the arm in the configurations it works
    /// in ([`preplan_volume_m`]); `None`: anywhere in the `[safety]` box.
    #[serde(default)]
    pub work_volume_m: Option<([f64; 3], [f64; 3])>,
    /// `Some`: the poses are designed for the least predicted placement error over a volume
    /// (`[hips] preplan = "designed"`, [`PlanDesign`]); `None`: spread farthest apart.
    #[serde(default)]
    pub design: Option<PlanDesign>,
}

/// What a designed preplan is designed for ([`hips::preplan_design`]): placements in a volume,
/// after a bundle fit of the rig's camera parameters and corrections.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanDesign {
    /// The volume (min, max corners, world m): the rig's work volume and the approach starts
    /// above it ([`design_volume_m`]).
    pub volume_m: ([f64; 3], [f64; 3]),
    /// Work points along each axis of the volume (those the nominal IK reaches count).
    pub grid: [usize; 3],
    /// The camera parameters the fits estimate (`[hips] fit`).
    pub fit: String,
    /// The kinematic corrections the bundle estimates (`[hips] corrections`).
    pub corrections: String,
}

/// Work points of a rig's preplan design along each axis of its volume.
pub const DESIGN_GRID: [usize; 3] = [4, 4, 3];

impl PlanSettings {
    /// The visibility policy of these settings (the workspace box is checked beside it, by
    /// the rig's safety limits).
    pub fn visibility(&self) -> VisibilityPolicy {
        VisibilityPolicy {
            image_margin_px: self.image_margin_px,
            fiducial_radius_m: self.fiducial_radius_m,
            facing: self
                .facing
                .map(|(n, a)| (Vector3::new(n[0], n[1], n[2]).normalize(), a)),
            workspace_m: self
                .work_volume_m
                .map(|(lo, hi)| (Vector3::from(lo), Vector3::from(hi))),
            outline: None,
        }
    }
}

/// A run's preplan: the settings, the rig it was made for, and the poses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// The rig's name.
    pub rig_name: String,
    /// The rig file (absolute), or `None` for the built-in mock rig.
    pub rig_file: Option<String>,
    /// How the poses were chosen.
    pub settings: PlanSettings,
    /// Joint goals (rad), in order.
    pub poses_rad: Vec<Vec<f64>>,
    /// Where the nominal models predicted the fiducial, left and right (px), per pose.
    pub predicted_px: Vec<[[f64; 2]; 2]>,
}

impl Plan {
    /// Write `plan.json` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let path = dir.join(PLAN_FILE);
        // fsync'ed before the rename and the folder after it: resume needs this file whole.
        super::durable::write_synced(&path, serde_json::to_string_pretty(self)?.as_bytes())
            .with_context(|| format!("writing {}", path.display()))
    }

    /// Read `plan.json` from `dir`.
    pub fn read(dir: &Path) -> Result<Self> {
        let path = dir.join(PLAN_FILE);
        let text = std::fs::read_to_string(&path).with_context(|| {
            format!(
                "reading {} (is this a calibrate run folder?)",
                path.display()
            )
        })?;
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
    }
}

/// One chosen pose: joint goals (rad) and the fiducial pixels the nominal models predict there,
/// left and right (px).
pub type PlannedPose = (Vec<f64>, [Vector2<f64>; 2]);

/// Choose the preplan poses of a rig. With `start_rad` (where the arm stands, rad) only poses
/// the arm reaches from there on a straight joint path inside the box are candidates: the
/// arm's own configuration family (on the paper arm, its elbow branch), not a mirror one that
/// the target moves never use and that no safe move reaches from the others.
pub fn make_plan(
    kinematics: &ChainKinematics,
    nominal: &[CameraModel; 2],
    safety: &SafetySettings,
    settings: &PlanSettings,
    start_rad: Option<&[f64]>,
) -> Result<Vec<PlannedPose>> {
    let chain = &kinematics.chain;
    let limits: Vec<(f64, f64)> = chain
        .joints()
        .iter()
        .map(|j| j.limits().sampling_interval())
        .collect();
    let options = PreplanOptions {
        poses: settings.poses,
        candidates: settings.candidates,
        limits_rad: limits,
        limit_margin_rad: 0.0,
        joint_weight: 0.5,
    };
    let size = image_size(&nominal[0]);
    if size.0 == 0 || image_size(&nominal[1]).0 == 0 {
        bail!("the nominal camera models do not give their image size (add it to the model files)");
    }
    let guard = guard_limits(kinematics, safety);
    let policy = settings.visibility();
    let takeup = settings.backlash_takeup_rad;
    let lower: Vec<f64> = chain.joints().iter().map(|j| j.limits().lower).collect();
    let safe = |a: &[f64], b: &[f64]| match take_up_waypoint(a, b, takeup, Some(&lower)) {
        Some(w) => {
            guard.check_path(kinematics, a, &w).is_ok()
                && guard.check_path(kinematics, &w, b).is_ok()
        }
        None => guard.check_path(kinematics, a, b).is_ok(),
    };
    let accept = |q: &[f64]| {
        // Every guarded point (moving joint origins, tool, fiducial) inside the box, at the
        // pose and at its farthest take-up waypoint.
        guard.check_goal(kinematics, q).ok()?;
        if takeup > 0.0 {
            let w: Vec<f64> = q
                .iter()
                .zip(&lower)
                .map(|(v, lo)| (v - takeup).max(*lo).min(*v))
                .collect();
            guard.check_goal(kinematics, &w).ok()?;
        }
        let px = policy.check(chain, nominal, q)?;
        match start_rad {
            Some(s) if !safe(s, q) => None,
            _ => Some(px),
        }
    };
    let zeros = vec![0.0; chain.dof()];
    let choose = |poses: usize| {
        let options = PreplanOptions {
            poses,
            ..options.clone()
        };
        match &settings.design {
            None => generate_preplan(&options, size, accept).map_err(anyhow::Error::from),
            Some(design) => designed_preplan(
                kinematics,
                nominal,
                design,
                &options,
                accept,
                start_rad.unwrap_or(&zeros),
            ),
        }
        .context("choosing the preplan poses")
    };
    // A pose no safe move order reaches is dropped: choose one more and order again, a few
    // times, before refusing.
    let mut dropped = Vec::new();
    let mut nearest_kept: Option<Vec<f64>> = None;
    for extra in 0..=settings.poses.div_ceil(4) {
        let poses: Vec<PlannedPose> = choose(settings.poses + extra)?
            .into_iter()
            .map(|p| (p.q_rad, p.predicted_px))
            .collect();
        let (mut ordered, left) = order_by_safe_paths(poses, |a, b| safe(a, b));
        if ordered.len() >= settings.poses {
            ordered.truncate(settings.poses);
            return Ok(ordered);
        }
        nearest_kept = left.first().and_then(|(q, _)| {
            ordered
                .iter()
                .map(|(k, _)| k)
                .min_by(|a, b| joint_distance(a, q).total_cmp(&joint_distance(b, q)))
                .cloned()
        });
        dropped = left;
    }
    // Why the first dropped pose cannot be reached from its nearest kept pose: the pose and
    // the point that leaves the box.
    let why = match (dropped.first(), nearest_kept) {
        (Some((q, _)), Some(from)) => guard
            .check_path(kinematics, &from, q)
            .err()
            .map(|e| format!("; from the pose nearest it: {e}"))
            .unwrap_or_default(),
        _ => String::new(),
    };
    bail!(
        "no order of {} preplan poses keeps every move inside the [safety] workspace box and the joint limits ({} poses cannot be reached safely from the others{why})",
        settings.poses,
        dropped.len()
    )
}

/// The preplan poses of `options` that `accept` lets through, designed for `design`: the
/// nominal IK (from `seed`, rad) of the volume's grid points gives the work points, the rig's
/// fit and corrections the bundle whose placement error the design predicts
/// ([`hips::preplan_design::design_preplan`]).
fn designed_preplan(
    kinematics: &ChainKinematics,
    nominal: &[CameraModel; 2],
    design: &PlanDesign,
    options: &PreplanOptions,
    accept: impl FnMut(&[f64]) -> Option<[Vector2<f64>; 2]>,
    seed: &[f64],
) -> Result<Vec<PreplanPose>> {
    let candidates = visible_candidates(options, accept)?;
    let (lo, hi) = (
        Vector3::from(design.volume_m.0),
        Vector3::from(design.volume_m.1),
    );
    let work = reachable_work_points(kinematics, &box_grid(&lo, &hi, design.grid), seed);
    if work.is_empty() {
        bail!(
            "[hips] preplan = \"designed\": the nominal IK reaches no point of the work volume \
             {:?}–{:?} m (its {:?} grid; set [hips] work_volume_min_mm/max_mm where the arm \
             works, or preplan = \"spread\")",
            design.volume_m.0,
            design.volume_m.1,
            design.grid
        );
    }
    let settings = LoopSettings {
        fit: FitOptions::default().with_fit_set(fit_set(&design.fit).context("hips.fit")?),
        corrections: design.corrections.parse().context("hips.corrections")?,
        ..LoopSettings::default()
    };
    let bundle = settings.bundle_options(&kinematics.chain)?;
    let joints: Vec<Vec<f64>> = candidates.iter().map(|p| p.q_rad.clone()).collect();
    let chosen = design_preplan(
        &kinematics.chain,
        [&nominal[0], &nominal[1]],
        &bundle,
        &joints,
        &work,
        options.poses,
    )?;
    tracing::info!(
        work_points = work.len(),
        candidates = candidates.len(),
        "preplan designed: predicted placement RMS {:.3} mm per px of detection noise",
        chosen.placement_rms_mm_per_px
    );
    Ok(chosen
        .chosen
        .into_iter()
        .map(|i| candidates[i].clone())
        .collect())
}

/// The largest joint difference between two poses (rad).
fn joint_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Order the poses so that the straight joint-space path from each to the next passes
/// `path_ok` (the arm's path check, every degree), and the moves are short: from the first pose
/// (which stays first; the move to it, from wherever the arm is, is checked when it is made),
/// always on to the nearest remaining pose (largest joint difference) that can be reached
/// safely. A pose left over when no remaining pose can be reached safely is put between two
/// neighbours it can safely go between; a pose that fits nowhere is returned second
/// (dropped). Farthest-point spreading makes every move of the chosen order a long one, and long
/// joint-space moves of an arm whose poses are all in the box can sweep through its floor.
pub fn order_by_safe_paths(
    mut rest: Vec<PlannedPose>,
    mut path_ok: impl FnMut(&[f64], &[f64]) -> bool,
) -> (Vec<PlannedPose>, Vec<PlannedPose>) {
    if rest.is_empty() {
        return (rest, Vec::new());
    }
    let distance = joint_distance;
    let mut ordered = vec![rest.remove(0)];
    loop {
        let from = &ordered[ordered.len() - 1].0;
        let mut by_distance: Vec<usize> = (0..rest.len()).collect();
        by_distance
            .sort_by(|a, b| distance(from, &rest[*a].0).total_cmp(&distance(from, &rest[*b].0)));
        match by_distance.into_iter().find(|i| path_ok(from, &rest[*i].0)) {
            Some(i) => ordered.push(rest.remove(i)),
            None => break,
        }
    }
    let mut dropped = Vec::new();
    for pose in rest {
        let at = (1..ordered.len())
            .find(|&i| path_ok(&ordered[i - 1].0, &pose.0) && path_ok(&pose.0, &ordered[i].0));
        match at {
            Some(i) => ordered.insert(i, pose),
            None => dropped.push(pose),
        }
    }
    (ordered, dropped)
}

/// The rig's visibility rule for one pose `q` (rad), as the preplan applies it: every guarded
/// point inside the safety box and the joint limits, a flat tag facing both cameras, the whole fiducial inside both images and its centre
/// `settings.image_margin_px` inside the borders. Returns the predicted centre pixels, left
/// and right, or `None` when the pose fails the rule.
pub fn pose_in_view(
    kinematics: &ChainKinematics,
    nominal: &[CameraModel; 2],
    safety: &SafetySettings,
    settings: &PlanSettings,
    q: &[f64],
) -> Option<[Vector2<f64>; 2]> {
    // Every guarded point inside the rig's `[safety]` box and the joint limits; the core's
    // visibility policy checks the rest (whole fiducial, facing, margins).
    guard_limits(kinematics, safety)
        .check_goal(kinematics, q)
        .ok()?;
    settings.visibility().check(&kinematics.chain, nominal, q)
}

/// The plan settings of a rig: `poses` poses from `candidates` Halton candidates, 20 px inside
/// the image borders; the mock cameras' tag is a printed plate facing −x of the flange, kept
/// within 55° of both cameras (real fiducials' face directions are not in the rig file). With
/// the mock's ±180° joint limits this also keeps the preplan to arm configurations like those
/// of the approach (no poses reaching backwards or wrist-flipped), which matters: the Static fit
/// absorbs the kinematic error of the configurations it saw (oracle demo, grid targets 5, 18,
/// 30, 36, 48: Static HIPS 2.5–6.3 mm with it, 5.9–17.3 mm without).
///
/// `fiducial_size_m` is the side of the tag's black square (or the disc's diameter): the
/// whole fiducial with its white border, 0.75 of the side around the centre (a tag turned
/// 45° reaches 0.71), must be in both images.
pub fn plan_settings(
    rendered_mock_tag: bool,
    poses: usize,
    candidates: usize,
    fiducial_size_m: f64,
) -> PlanSettings {
    PlanSettings {
        poses,
        candidates,
        image_margin_px: 20.0,
        facing: rendered_mock_tag.then_some(([-1.0, 0.0, 0.0], 55f64.to_radians())),
        fiducial_radius_m: 0.75 * fiducial_size_m.max(0.0),
        backlash_takeup_rad: 0.0,
        work_volume_m: None,
        design: None,
    }
}

/// The preplan settings of a rig: [`plan_settings`] with the rig's tag face, backlash take-up
/// and preplan volume ([`preplan_volume_m`]).
pub fn rig_plan_settings(
    rig: &Rig,
    kinematics: &ChainKinematics,
    rendered_mock_tag: bool,
    poses: usize,
    candidates: usize,
) -> PlanSettings {
    plan_settings(
        rendered_mock_tag,
        poses,
        candidates,
        rig.fiducial.size_mm / 1000.0,
    )
    .with_tag_normal(rig.fiducial.normal)
    .with_backlash_takeup(rig.hips.backlash_takeup_deg.to_radians())
    .with_work_volume(preplan_volume_m(rig, kinematics))
    .with_design(rig_design(rig, kinematics))
}

/// The design of a rig's preplan when its `[hips] preplan` is `designed`: its
/// [`design_volume_m`], [`DESIGN_GRID`], its fit and corrections.
pub fn rig_design(rig: &Rig, kinematics: &ChainKinematics) -> Option<PlanDesign> {
    let h = &rig.hips;
    (h.preplan.parse::<PreplanSelection>().ok()? == PreplanSelection::Designed).then(|| {
        PlanDesign {
            volume_m: design_volume_m(rig, kinematics),
            grid: DESIGN_GRID,
            fit: h.fit.clone(),
            corrections: h.corrections.clone(),
        }
    })
}

/// The volume a rig's designed preplan is designed for (min, max corners, world m): its work
/// volume ([`work_volume_m`]: `[hips] work_volume_min_mm/max_mm`, or the `[safety]` box
/// shrunk by a quarter on every side) with the approach starts above it.
pub fn design_volume_m(rig: &Rig, kinematics: &ChainKinematics) -> ([f64; 3], [f64; 3]) {
    let (lo, hi) = work_volume_m(rig);
    with_approach_starts(rig, kinematics, lo, hi)
}

/// The box `lo`–`hi` (m) grown to hold itself moved by the approach distance along the
/// approach's standoff (against the chain's `down`), where the On-Line approaches start.
fn with_approach_starts(
    rig: &Rig,
    kinematics: &ChainKinematics,
    lo: Vector3<f64>,
    hi: Vector3<f64>,
) -> ([f64; 3], [f64; 3]) {
    let shift = -kinematics.chain.down().into_inner() * (rig.hips.approach_distance_mm / 1000.0);
    let (lo, hi) = (lo.inf(&(lo + shift)), hi.sup(&(hi + shift)));
    ([lo.x, lo.y, lo.z], [hi.x, hi.y, hi.z])
}

/// [`make_plan`] for an opened rig, from where its arm stands now: poses of the arm's own
/// configuration family.
pub fn plan_from_here(hw: &mut RigHardware, settings: &PlanSettings) -> Result<Vec<PlannedPose>> {
    let start = hw
        .arm
        .read_joints()
        .context("reading the joints before planning the preplan")?;
    make_plan(
        &hw.kinematics,
        &hw.nominal_models,
        &hw.safety,
        settings,
        Some(&start),
    )
}

/// The preplan of a run on a mock rig (`hips demo`, `hips sim-study --rig`): the rig's
/// preplan poses (rad) from where the arm stands, chosen with `candidates` Halton candidates
/// and the facing rule of the simulated tag plate (the same poses with the oracle).
pub fn mock_preplan(rig: &Rig, hw: &mut RigHardware, candidates: usize) -> Result<Vec<Vec<f64>>> {
    let settings = rig_plan_settings(
        rig,
        &hw.kinematics,
        true,
        rig.hips.preplan_poses,
        candidates,
    );
    Ok(plan_from_here(hw, &settings)?
        .into_iter()
        .map(|p| p.0)
        .collect())
}

/// The volume a rig's preplan covers (min, max corners, world m) when it asks for it
/// (`[hips] preplan_in_work_volume`): its declared work volume (`[hips]
/// work_volume_min_mm/max_mm`) and the same box moved by the approach distance along the
/// approach's standoff (against the chain's `down`), where the On-Line approaches start;
/// `None` otherwise (the `[safety]` box alone bounds the preplan). No target is looked at.
pub fn preplan_volume_m(rig: &Rig, kinematics: &ChainKinematics) -> Option<([f64; 3], [f64; 3])> {
    let (true, Some(lo), Some(hi)) = (
        rig.hips.preplan_in_work_volume,
        rig.hips.work_volume_min_mm,
        rig.hips.work_volume_max_mm,
    ) else {
        return None;
    };
    let (lo, hi) = (Vector3::from(lo) / 1000.0, Vector3::from(hi) / 1000.0);
    Some(with_approach_starts(rig, kinematics, lo, hi))
}

impl PlanSettings {
    /// The same settings with the tag's printed face normal `normal` (flange frame, the rig's
    /// `[fiducial] normal`), where the settings check facing at all.
    pub fn with_tag_normal(mut self, normal: [f64; 3]) -> Self {
        if let Some((_, angle)) = self.facing {
            self.facing = Some((normal, angle));
        }
        self
    }

    /// The same settings for a loop with this backlash take-up (rad, `[hips]
    /// backlash_takeup_deg`).
    pub fn with_backlash_takeup(mut self, takeup_rad: f64) -> Self {
        self.backlash_takeup_rad = takeup_rad.max(0.0);
        self
    }

    /// The same settings with the poses designed for `design` (`None`: spread).
    pub fn with_design(mut self, design: Option<PlanDesign>) -> Self {
        self.design = design;
        self
    }

    /// The same settings with the tool kept inside `volume_m` (min, max corners, world m;
    /// [`preplan_volume_m`]) at every pose.
    pub fn with_work_volume(mut self, volume_m: Option<([f64; 3], [f64; 3])>) -> Self {
        self.work_volume_m = volume_m;
        self
    }
}

#[cfg(test)]
#[path = "plan_tests.rs"]
mod tests;
