//! The preplanned trajectory of a rig (paper §2.2) and the file that keeps it in a run folder
//! (`plan.json`), so that `hips calibrate --resume` goes on with the very same poses.
//!
//! Poses come from [`hips::preplan::generate_preplan`] (Halton candidates in the joint limits,
//! farthest-point spread over both images and joint space), keeping those where the nominal
//! FK of the fiducial projects into both nominal images with a margin, inside the safety
//! workspace, and — for a flat tag whose face direction is known — facing both cameras: the
//! one rule [`hips::visibility::VisibilityPolicy`], which the study's preplan uses too.

use std::path::Path;

use anyhow::{bail, Context, Result};
use hips::camera::CameraModel;
use hips::chain_kinematics::ChainKinematics;
use hips::preplan::{generate_preplan, PreplanOptions};
use hips::visibility::VisibilityPolicy;
use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::fit_report::image_size;
use super::hardware::SafetyLimits;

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
}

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
            workspace_m: None,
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

/// Choose the preplan poses of a rig.
pub fn make_plan(
    kinematics: &ChainKinematics,
    nominal: &[CameraModel; 2],
    safety: &SafetyLimits,
    settings: &PlanSettings,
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
    let poses = generate_preplan(&options, size, |q| {
        pose_in_view(kinematics, nominal, safety, settings, q)
    })
    .context("choosing the preplan poses")?;
    Ok(poses
        .into_iter()
        .map(|p| (p.q_rad, p.predicted_px))
        .collect())
}

/// The rig's visibility rule for one pose `q` (rad): the tool inside the safety box, a flat
/// tag facing both cameras, the whole fiducial inside both images and its centre
/// `settings.image_margin_px` inside the borders. Returns the predicted centre pixels, left
/// and right, or `None` when the pose fails the rule.
pub fn pose_in_view(
    kinematics: &ChainKinematics,
    nominal: &[CameraModel; 2],
    safety: &SafetyLimits,
    settings: &PlanSettings,
    q: &[f64],
) -> Option<[Vector2<f64>; 2]> {
    let chain = &kinematics.chain;
    // The workspace box stays the rig's `SafetyLimits`; the core's visibility policy checks
    // the rest (whole fiducial, facing, margins).
    if !safety.contains(&chain.tool_position(q).ok()?) {
        return None;
    }
    settings.visibility().check(chain, nominal, q)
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
    }
}
