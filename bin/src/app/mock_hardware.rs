//! The simulated side of a mock rig (`arm.driver = "mock"`, `cameras.driver = "mock"`): the
//! truth arm and cameras perturbed from the nominal ones as `[mock]` says, the scene the
//! rendering cameras draw, the oracle's tag corners, and [`MockTruth`] for scoring (the oracle
//! cameras are `mock_hw::OracleCameras`). Used by
//! [`super::hardware::open_rig`].

use std::sync::{Arc, Mutex};

use anyhow::{bail, Context, Result};
use hips::camera::CameraModel;
use hips::chain_kinematics::ChainKinematics;
use mock_hw::chain_truth::{ChainTruth, FlangeTag};
use mock_hw::paper_arm::NOMINAL_LENGTHS_M;
use mock_hw::paper_cameras::drifted;
use mock_hw::render::{Background, FiducialPattern, Scene, TagPattern, TargetBoard};
use mock_hw::PaperArm;
use mock_hw::{MockError, OracleStereo, SimArmConfig, SimClock, TruthHandle, TruthKinematics};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};

use super::hardware::arm_speed_rad_s;
use crate::rig::{FiducialKind, Rig};

/// The truth arm of a mock rig: the paper arm in closed form, or any chain (URDF or chain
/// file, e.g. the SO-101) perturbed as `[mock]` says.
#[derive(Debug, Clone)]
pub enum TruthArm {
    /// The paper's 4-DOF arm (`arm.kinematics = "paper-arm"`).
    Paper(PaperArm),
    /// Any other chain.
    Chain(Box<ChainTruth>),
}

impl TruthArm {
    /// The truth flange pose (`world_from_flange`, m) at link angles `q` (rad).
    pub fn world_from_flange(&self, q: &[f64]) -> Result<Isometry3<f64>, MockError> {
        match self {
            Self::Paper(a) => {
                let r = UnitQuaternion::from_rotation_matrix(&a.flange_rotation(q)?);
                Ok(Isometry3::from_parts(a.fk(q)?.into(), r))
            }
            Self::Chain(c) => c.world_from_flange(q),
        }
    }

    /// The truth tool point (m, world) at link angles `q` (rad).
    pub fn tool_position(&self, q: &[f64]) -> Result<Vector3<f64>, MockError> {
        match self {
            Self::Paper(a) => a.fk(q),
            Self::Chain(c) => c.tool_position(q),
        }
    }
}

impl TruthKinematics for TruthArm {
    fn joint_count(&self) -> usize {
        match self {
            Self::Paper(a) => a.joint_count(),
            Self::Chain(c) => c.joint_count(),
        }
    }
    fn fiducial_position(&self, q_rad: &[f64]) -> Result<Vector3<f64>, MockError> {
        match self {
            Self::Paper(a) => TruthKinematics::fiducial_position(a, q_rad),
            Self::Chain(c) => TruthKinematics::fiducial_position(c.as_ref(), q_rad),
        }
    }
    fn tool_position(&self, q_rad: &[f64]) -> Result<Vector3<f64>, MockError> {
        TruthArm::tool_position(self, q_rad)
    }
}

/// The simulator's ground truth of a mock rig (shared with the simulated cameras).
#[derive(Clone)]
pub struct MockTruth {
    /// The truth arm (nominal + `mock.link_error_mm`).
    pub arm: TruthArm,
    /// The truth cameras (nominal drifted by `mock.camera_drift_deg`/`_mm`), left and right.
    pub cameras: [CameraModel; 2],
    /// The fiducial's offset from the flange origin (m, flange frame).
    pub fiducial_offset_m: Vector3<f64>,
    /// The simulated clock shared by arm and cameras.
    pub clock: SimClock,
    pub(super) handle: TruthHandle,
    pub(super) board: Arc<Mutex<Option<TargetBoard>>>,
}

impl MockTruth {
    /// Where the fiducial truly is now (m, world).
    pub fn fiducial_position(&self) -> Result<Vector3<f64>, MockError> {
        let q = self.handle.link_angles();
        match &self.arm {
            TruthArm::Paper(a) => Ok(a.fk(&q)? + a.flange_rotation(&q)? * self.fiducial_offset_m),
            TruthArm::Chain(c) => Ok(c
                .world_from_flange(&q)?
                .transform_point(&self.fiducial_offset_m.into())
                .coords),
        }
    }

    /// The truth flange pose now (`world_from_flange`, m).
    pub fn world_from_flange(&self) -> Result<Isometry3<f64>, MockError> {
        self.arm.world_from_flange(&self.handle.link_angles())
    }

    /// Where the tool point truly is now (m, world).
    pub fn tool_position(&self) -> Result<Vector3<f64>, MockError> {
        self.arm.tool_position(&self.handle.link_angles())
    }

    /// Place (or remove) the target board the rendering cameras draw from the next capture on
    /// (its cues are what a board target is triangulated from).
    #[allow(dead_code)] // for board targets of `hips move` (branch app2); the demo uses a pixel target
    pub fn set_board(&self, board: Option<TargetBoard>) {
        match self.board.lock() {
            Ok(mut g) => *g = board,
            Err(poisoned) => *poisoned.into_inner() = board,
        }
    }

    fn board(&self) -> Option<TargetBoard> {
        match self.board.lock() {
            Ok(g) => g.clone(),
            Err(poisoned) => poisoned.into_inner().clone(),
        }
    }
}

/// The simulated arm of `[mock]`: truth arm (the paper arm's link lengths, or a chain's link
/// origins moved, see [`ChainTruth::perturbed`]), arm configuration (backlash, zeros, encoders,
/// speed, start) and truth cameras drifted from `nominal`.
pub(super) fn mock_parts(
    rig: &Rig,
    nominal: &[CameraModel; 2],
    kinematics: &ChainKinematics,
) -> Result<(TruthArm, SimArmConfig, [CameraModel; 2])> {
    let m = &rig.mock;
    let (truth, n, limits, start) = if rig.arm.kinematics.trim() == "paper-arm" {
        let mut lengths = NOMINAL_LENGTHS_M;
        for (k, l) in lengths.iter_mut().enumerate() {
            *l += m.link_error_mm.get(k).copied().unwrap_or(0.0) / 1000.0;
        }
        let truth = PaperArm::new(lengths).context("mock.link_error_mm")?;
        let limits = truth.limits_rad();
        // Start folded up, in front of the cameras (the study's start).
        (TruthArm::Paper(truth), 4, limits, vec![0.0, -0.3, 1.2, 0.3])
    } else {
        let chain = &kinematics.chain;
        let truth = ChainTruth::perturbed(chain, &m.link_error_mm, m.seed ^ 0x11c_e770)
            .context("mock.link_error_mm")?;
        let limits = truth.limits_rad();
        (
            TruthArm::Chain(Box::new(truth)),
            chain.dof(),
            limits,
            vec![0.0; chain.dof()],
        )
    };
    let per_joint = |v: &[f64]| -> Vec<f64> {
        (0..n)
            .map(|k| v.get(k).copied().unwrap_or(0.0).to_radians())
            .collect()
    };
    let mut config = SimArmConfig::ideal(n);
    config.limits_rad = limits;
    config.seed = m.seed ^ 0x05ee_da77;
    config.start_rad = if m.start_deg.is_empty() {
        start
    } else if m.start_deg.len() == n {
        per_joint(&m.start_deg)
    } else {
        bail!(
            "mock.start_deg has {} values for an arm of {n} joints",
            m.start_deg.len()
        );
    };
    config.backlash_rad = per_joint(&m.backlash_deg);
    config.joint_offset_rad = per_joint(&m.joint_offset_error_deg);
    config.counts_per_turn = (m.encoder_counts > 0).then_some(m.encoder_counts);
    config.speed_rad_s = arm_speed_rad_s(rig);
    let angle = m.camera_drift_deg.to_radians();
    let shift = m.camera_drift_mm / 1000.0;
    let cameras = [
        drifted(&nominal[0], angle, shift),
        drifted(&nominal[1], angle, shift),
    ];
    Ok((truth, config, cameras))
}

/// The floor the rendering cameras see behind the arm: 0.45 m below the base (z down).
pub(super) fn floor() -> Background {
    Background {
        point: Vector3::new(0.0, 0.0, 0.45),
        normal: Vector3::z(),
    }
}

/// The background of a chain arm: the table its base stands on, the plane through the base
/// origin normal to the chain's `down` (z = 0 for a z-up table-top arm).
fn table(down: Vector3<f64>) -> Background {
    Background {
        point: Vector3::zeros(),
        normal: down,
    }
}

/// Where the oracle cameras take a tag's corners from: the scene the rendering cameras would
/// draw and a second noise stream (seed `mock.seed ^ 0xc0e7`, σ `hips.pixel_sigma_px`);
/// `None` (centres only) for a fiducial that is not a tag36h11 tag.
pub(super) fn oracle_corners(
    rig: &Rig,
    truth: &MockTruth,
    kinematics: &ChainKinematics,
) -> Result<Option<(mock_hw::SceneFn, OracleStereo<CameraModel>)>> {
    let f = &rig.fiducial;
    if f.kind != FiducialKind::Apriltag || !f.family.eq_ignore_ascii_case("tag36h11") {
        return Ok(None);
    }
    let scene = mock_scene(rig, truth.clone(), kinematics)?;
    let noise = OracleStereo::new(
        truth.cameras.clone(),
        rig.hips.pixel_sigma_px,
        rig.mock.seed ^ 0xc0e7,
    )?;
    Ok(Some((scene, noise)))
}

/// The scene of a mock rig: the tag on its plate at the flange (the paper arm: printed face
/// towards −x of the flange, columns along +y, rows along +z; a chain arm: as `[fiducial]
/// normal` and `up` say), the board placed through [`MockTruth::set_board`], the floor.
pub(super) fn mock_scene(
    rig: &Rig,
    truth: MockTruth,
    kinematics: &ChainKinematics,
) -> Result<mock_hw::SceneFn> {
    let f = &rig.fiducial;
    if f.kind != FiducialKind::Apriltag || !f.family.eq_ignore_ascii_case("tag36h11") {
        bail!(
            "fiducial: the mock cameras draw tag36h11 AprilTags only (fiducial.kind = \
             \"apriltag\", fiducial.family = \"tag36h11\"), or set mock.oracle = true"
        );
    }
    let tag = TagPattern::tag36h11(f.id).context("fiducial.id")?;
    let size_m = f.size_mm / 1000.0;
    let flange_tag = FlangeTag {
        offset_m: truth.fiducial_offset_m,
        normal: Vector3::from(f.normal),
        up: Vector3::from(f.up),
    };
    let background = match truth.arm {
        TruthArm::Paper(_) => floor(),
        TruthArm::Chain(_) => table(kinematics.chain.down().into_inner()),
    };
    Ok(Box::new(move |q: &[f64]| {
        let pattern = FiducialPattern::Tag(tag.clone());
        let fiducial = match &truth.arm {
            TruthArm::Paper(a) => a.flange_fiducial(q, truth.fiducial_offset_m, size_m, pattern),
            TruthArm::Chain(c) => c.flange_fiducial(q, &flange_tag, size_m, pattern),
        };
        Scene {
            fiducial,
            board: truth.board(),
            background: Some(background.clone()),
            sky: 0.7,
        }
    }))
}
