//! What a rig file's `[arm]`, `[cameras]` and `[hips]` sections mean for the core: the nominal
//! kinematics and camera models, the fit and weight settings, and the HIPS loop's settings.
//! Lengths in the file are mm and angles degrees; everything returned is SI.

use std::f64::consts::FRAC_PI_4;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use hips::camera::{CameraModel, FitSet, ModelFile};
use hips::chain_kinematics::ChainKinematics;
use hips::estimate::{Corrections, EstimatorKind, FitOptions, TransitionWeights, WeightPolicy};
use hips::hips_loop::{LoopSettings, TagCentre};
use hips::kinematics::{Chain, IkOptions, OrientationConstraint};
use hips::planner::{ApproachDirection, PlannerSettings};
use nalgebra::Vector3;

use crate::rig::{ArmDriver, FiducialKind, LoadedRig, Rig};

/// The transition weight policy named by `[hips] weight_policy`: `linear` (the paper),
/// `constant`, `exponential`, or `TransitionWeights` text (`linear:S`, `const:W`, `exp:G`,
/// `last:K:W`), the same the study runs.
pub fn weight_policy(name: &str) -> Result<WeightPolicy> {
    let transition = match name {
        "linear" => TransitionWeights::Linear { scale: 1.0 },
        "constant" => TransitionWeights::Constant { weight: 1.0 },
        "exponential" => TransitionWeights::Exponential { growth: 1.2 },
        other => other.parse::<TransitionWeights>().with_context(|| {
            format!("hips.weight_policy '{other}': expected linear, constant, exponential or weights text")
        })?,
    };
    Ok(WeightPolicy {
        preplan: 1.0,
        transition,
    })
}

/// The estimator named by `[hips] estimator` (or `--estimator`): `bundle` or `camera`.
pub fn estimator(name: &str) -> Result<EstimatorKind> {
    name.parse::<EstimatorKind>()
        .with_context(|| format!("estimator '{name}'"))
}

/// The corrected kinematics a calibration wrote (`DIR/kinematics.urdf`), if the folder has
/// one: the nominal chain's fiducial, tool and `down`, the nominal IK settings.
pub fn calibrated_kinematics(
    nominal: &ChainKinematics,
    dir: &std::path::Path,
) -> Result<Option<ChainKinematics>> {
    let path = dir.join(KINEMATICS_FILE);
    if !path.exists() {
        return Ok(None);
    }
    let chain = Chain::from_calibration_urdf(&path, &nominal.chain)
        .with_context(|| format!("reading {}", path.display()))?;
    Ok(Some(ChainKinematics::new(chain, nominal.ik.clone())))
}

/// The corrected kinematics file of a calibration folder.
pub const KINEMATICS_FILE: &str = "kinematics.urdf";

/// The fit set named by `[hips] fit` (or `--fit`).
pub fn fit_set(name: &str) -> Result<FitSet> {
    Ok(match name {
        "all" => FitSet::All,
        "extrinsics" => FitSet::Extrinsics,
        "linear" => FitSet::Linear,
        other => bail!("fit '{other}': expected all, extrinsics or linear"),
    })
}

/// The SO-101 chain (`presets/so101.urdf`), built in so that `kinematics = "so101"` works from
/// any folder.
pub const SO101_URDF: &str = include_str!("../../../presets/so101.urdf");

/// The nominal kinematics of `[arm] kinematics` (preset name, chain `.toml` or `.urdf`), with
/// the fiducial offset of `[fiducial] offset_mm`. The paper arm's IK keeps the study's 45° tool
/// pitch, the SO-101's a 45° pitch of its jaws' axis with wrist roll free; other chains solve
/// for position only. `[hips] approach_pitch_deg` sets the pitch for any of them.
pub fn nominal_kinematics(loaded: &LoadedRig) -> Result<ChainKinematics> {
    let rig = &loaded.rig;
    let spec = rig.arm.kinematics.trim();
    let (chain, ik) = match spec {
        "paper-arm" => (Chain::paper_arm(), IkOptions::tool_pitch(FRAC_PI_4)),
        "openmanipulator-x" => (Chain::openmanipulator_x(), IkOptions::default()),
        "so101" => {
            // The jaws point along gripperframe −y (from the wrist to the tool point); a
            // target is a position plus this axis's pitch, wrist roll free.
            let chain = Chain::from_urdf_str(SO101_URDF, "base", "gripperframe")
                .and_then(|c| c.with_tool_axis(-Vector3::y()))
                .context("arm.kinematics so101: the built-in presets/so101.urdf")?;
            (chain.with_name("so101"), IkOptions::tool_pitch(FRAC_PI_4))
        }
        path if path.ends_with(".urdf") => {
            let (Some(base), Some(tip)) = (&rig.arm.urdf_base_link, &rig.arm.urdf_tip_link) else {
                bail!("arm.kinematics '{path}' is a URDF: set arm.urdf_base_link and arm.urdf_tip_link");
            };
            let file = loaded.resolve(path);
            let chain = Chain::from_urdf_file(&file, base, tip)
                .with_context(|| format!("arm.kinematics: reading {}", file.display()))?;
            (chain, IkOptions::default())
        }
        path if path.ends_with(".toml") => {
            let file = loaded.resolve(path);
            let chain = Chain::from_toml_file(&file)
                .with_context(|| format!("arm.kinematics: reading {}", file.display()))?;
            (chain, IkOptions::default())
        }
        other => bail!(
            "arm.kinematics '{other}': expected a preset (paper-arm, openmanipulator-x, so101) or a \
             path ending in .toml or .urdf"
        ),
    };
    let ik = match rig.hips.approach_pitch_deg {
        Some(p) => IkOptions {
            orientation: Some(OrientationConstraint::ToolPitch(p.to_radians())),
            ..ik
        },
        None => ik,
    };
    let o = rig.fiducial.offset_mm;
    let mut chain = chain
        .with_fiducial(Vector3::new(o[0], o[1], o[2]) / 1000.0)
        .context("fiducial.offset_mm")?;
    if rig.fiducial.kind == FiducialKind::Apriltag && rig.hips.tag_corners {
        chain = chain
            .with_fiducial_corners(tag_corners_m(rig))
            .context("fiducial: the tag's corners")?;
    }
    // A servo arm's joint limits are the rig's `[[arm.joints]]` limits within the chain's: the
    // planner, IK and the safety guard then never choose a goal the driver would refuse.
    if rig.arm.driver != ArmDriver::Mock && rig.arm.joints.len() == chain.dof() {
        let limits: Vec<(f64, f64)> = chain
            .joints()
            .iter()
            .zip(&rig.arm.joints)
            .map(|(cj, j)| {
                let l = cj.limits();
                (
                    l.lower.max(j.min_deg.to_radians()),
                    l.upper.min(j.max_deg.to_radians()),
                )
            })
            .collect();
        chain = chain
            .with_joint_limits(&limits)
            .context("arm.joints[].min_deg/max_deg against the chain's joint limits")?;
    }
    Ok(ChainKinematics::new(chain, ik))
}

/// A tag's four corners in the flange frame (m): its centre `offset_mm` ± half of `size_mm`
/// along the rows (`up`) and the columns (`normal × up`), in order around the square. The
/// directions are checked when the rig is loaded (non-zero, perpendicular).
fn tag_corners_m(rig: &Rig) -> [Vector3<f64>; 4] {
    let f = &rig.fiducial;
    let centre = Vector3::from(f.offset_mm) / 1000.0;
    let n = Vector3::from(f.normal).normalize();
    let t = Vector3::from(f.up).normalize();
    let s = n.cross(&t);
    let h = 0.5 * f.size_mm / 1000.0;
    [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(a, b)| centre + h * (a * s + b * t))
}

/// The nominal camera models of `[cameras]` (left, right), in metres.
pub fn nominal_models(loaded: &LoadedRig) -> Result<[CameraModel; 2]> {
    let c = &loaded.rig.cameras;
    let read = |field: &str, p: &str| -> Result<CameraModel> {
        let path = loaded.resolve(p);
        let file = ModelFile::read_in_metres(&path, c.model_unit_mm / 1000.0)
            .with_context(|| format!("cameras.{field}: reading {}", path.display()))?;
        Ok(file.model)
    };
    Ok([
        read("left_model", &c.left_model)?,
        read("right_model", &c.right_model)?,
    ])
}

/// Loop settings from `[arm]` and `[hips]`. The approach comes from above the target (against
/// the chain's `down`).
pub fn loop_settings(rig: &Rig, kinematics: &ChainKinematics) -> Result<LoopSettings> {
    let h = &rig.hips;
    let planner = PlannerSettings {
        steps: h.transition_steps,
        approach_distance_m: h.approach_distance_mm / 1000.0,
        direction: ApproachDirection::Standoff(-kinematics.chain.down().into_inner()),
        max_joint_step_rad: h.max_joint_step_deg.to_radians(),
        backlash_takeup_rad: h.backlash_takeup_deg.to_radians(),
        ..PlannerSettings::default()
    };
    planner.validate().context("[hips] approach settings")?;
    Ok(LoopSettings {
        move_timeout: Duration::from_millis(rig.arm.move_timeout_ms),
        fit: FitOptions::default().with_fit_set(fit_set(&h.fit)?),
        policy: weight_policy(&h.weight_policy)?,
        planner,
        tool_axis: None,
        tag_centre: match h.tag_centre.as_str() {
            "detector" => TagCentre::Detector,
            _ => TagCentre::UndistortedCorners,
        },
        estimator: estimator(&h.estimator)?,
        corrections: h
            .corrections
            .parse::<Corrections>()
            .context("hips.corrections")?,
        local_correction: Default::default(),
    })
}
