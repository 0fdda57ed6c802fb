//! The study's fixed set-up (`paper-study.md`): arms, cameras, noise, approach, per variant.

use hips::camera::{CameraModel, FitSet};
use hips::chain_kinematics::ChainKinematics;
use hips::estimate::Corrections;
use hips::kinematics::{Branch, Chain, IkOptions, JointSign};
use hips::preplan_design::PreplanSelection;
use nalgebra::Vector3;

use crate::error::StudyError;
use crate::targets::{GRID_X_M, GRID_Y_M, GRID_Z_M};
use mock_hw::paper_arm::{PaperArm, TRUTH_LENGTHS_M};
use mock_hw::paper_cameras::{drifted, paper_camera_pair};
use mock_hw::sim_arm::{GravitySag, SimArmConfig};
use mock_hw::unmodelled::{Unmodelled, SAG_RAD};

/// Which version of the study is run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// The paper's: exact cameras, link-length errors only, projected points + 0.5 px noise.
    Paper,
    /// As `Paper`, but the truth cameras are the nominal ones rotated 1° about their own V′ and
    /// moved 5 mm along their own H′.
    Drift,
    /// Drift, plus 0.25° backlash per joint, 4096-count encoders, rendered images and a real
    /// fiducial detector (the detector is supplied by the caller).
    Realistic,
    /// As `Paper` (exact cameras, oracle with 0.5 px), with truth-arm errors no method models
    /// ([`mock_hw::unmodelled`]): tilted pitch axes, a lateral elbow offset, a periodic gear
    /// error, and gravity sag ([`SimArmConfig::sag`], growing with the reach).
    Unmodelled,
}

impl Variant {
    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Paper => "paper",
            Variant::Drift => "drift",
            Variant::Realistic => "realistic",
            Variant::Unmodelled => "unmodelled",
        }
    }
}

/// Camera drift of the `drift` and `realistic` variants: rotation about V′ (rad).
pub const DRIFT_ANGLE_RAD: f64 = std::f64::consts::PI / 180.0;
/// Camera drift: shift along H′ (m).
pub const DRIFT_SHIFT_M: f64 = 0.005;
/// Backlash of the realistic variant (full dead band per joint, rad).
pub const REALISTIC_BACKLASH_RAD: f64 = 0.25 * std::f64::consts::PI / 180.0;
/// Side of the realistic variant's AprilTag (its black square, m).
pub const REALISTIC_TAG_SIZE_M: f64 = 0.06;
/// Encoder resolution of the realistic variant (counts per turn).
pub const REALISTIC_COUNTS_PER_TURN: u32 = 4096;

/// Which part of the arm's joint space the preplan samples (`paper-study.md`, "The
/// preplanned trajectory": only the joint space, the reach and the visibility, no target).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PreplanFamily {
    /// Every joint uniformly over its limits (±π): any branch, any tool pitch.
    FullJointSpace,
    /// The configurations the arm works in: the IK's elbow-up branch (`q3 ∈ (0, π)`) and the
    /// tool pitch `a4 = q2 + q3 + q4` within `[min, max]` (rad below horizontal); q1, q2 over
    /// their limits. The sampled coordinates are (q1, q2, q3, a4).
    WorkingBranch {
        /// Lowest tool pitch (rad).
        pitch_min_rad: f64,
        /// Highest tool pitch (rad).
        pitch_max_rad: f64,
    },
}

/// Everything fixed about one study run.
#[derive(Debug, Clone)]
pub struct StudySetup {
    /// The variant.
    pub variant: Variant,
    /// The nominal arm (link lengths 0.35, 0.30, 0.10 m), what every method uses:
    /// `hips::kinematics::Chain::paper_arm()`.
    pub nominal_chain: Chain,
    /// The truth arm (+10, +6, +5 mm), only the simulator knows it.
    pub truth_arm: PaperArm,
    /// Nominal camera models (left, right): the flight standard's, and the fits' start.
    pub nominal_cameras: [CameraModel; 2],
    /// Truth camera models (left, right).
    pub truth_cameras: [CameraModel; 2],
    /// The simulated arm's configuration (backlash, encoders, …).
    pub arm: SimArmConfig,
    /// Fiducial detection noise σ (px) of the oracle.
    pub sigma_px: f64,
    /// Preplan poses (the protocol: 40).
    pub preplan_poses: usize,
    /// Where the preplan's poses are drawn from.
    pub preplan_family: PreplanFamily,
    /// How they are chosen.
    pub preplan_selection: PreplanSelection,
    /// The volume where the work happens (min, max corners, world m): when set, the preplan
    /// keeps only poses whose tool point is inside it ([`StudySetup::target_volume_m`] is the
    /// protocol's); `None` (the default): anywhere the arm reaches and the cameras see.
    pub preplan_volume_m: Option<(Vector3<f64>, Vector3<f64>)>,
    /// The camera parameters every fit estimates (a rig's `[hips] fit`; the protocol: all).
    pub camera_fit: FitSet,
    /// The kinematic corrections the bundle may estimate (a rig's `[hips] corrections`; the
    /// rigs' default: link lengths and joint zero offsets).
    pub corrections: Corrections,
    /// Transition samples (the protocol: 20).
    pub transition_steps: usize,
    /// Start of the approach above the estimate (m, along −z).
    pub approach_height_m: f64,
    /// Tool pitch of every IK solution (rad below horizontal).
    pub tool_pitch_rad: f64,
    /// For a flat fiducial (realistic variant): the largest angle between the plate's printed
    /// face normal (−x of the flange) and the direction to each camera that the preplan accepts
    /// (rad); `None` for a point fiducial.
    pub max_view_angle_rad: Option<f64>,
    /// For a flat fiducial (realistic variant): the plate's side (m, centred on the tool
    /// point, in the flange's y–z plane). The preplan then wants all four corners inside both
    /// images, not only the centre; `None` for a point fiducial.
    pub plate_size_m: Option<f64>,
    /// Backlash take-up of every move (rad, 0 = off; `hips::planner::take_up_waypoint`): each
    /// joint arrives from below after at least this much travel. Not in the protocol; the
    /// realistic variant can be run with it to show what a rig with backlash gains.
    pub backlash_takeup_rad: f64,
}

impl StudySetup {
    /// The protocol's set-up for `variant`, noise and arm seeded by `seed`.
    pub fn new(variant: Variant, seed: u64) -> Result<Self, StudyError> {
        let nominal_chain = Chain::paper_arm();
        let mut truth_arm = PaperArm::new(TRUTH_LENGTHS_M)?;
        if variant == Variant::Unmodelled {
            truth_arm = truth_arm.with_unmodelled(Unmodelled::for_seed(seed));
        }
        let nominal_cameras = paper_camera_pair()?;
        let truth_cameras = match variant {
            Variant::Paper | Variant::Unmodelled => nominal_cameras.clone(),
            Variant::Drift | Variant::Realistic => [
                drifted(&nominal_cameras[0], DRIFT_ANGLE_RAD, DRIFT_SHIFT_M),
                drifted(&nominal_cameras[1], DRIFT_ANGLE_RAD, DRIFT_SHIFT_M),
            ],
        };
        let n = 4;
        let mut arm = SimArmConfig::ideal(n);
        arm.limits_rad = nominal_chain
            .joints()
            .iter()
            .map(|j| (j.limits().lower, j.limits().upper))
            .collect();
        arm.seed = seed ^ 0x05ee_da77;
        // Start folded up, in front of the cameras.
        arm.start_rad = vec![0.0, -0.3, 1.2, 0.3];
        if variant == Variant::Unmodelled {
            arm.sag = Some(GravitySag {
                compliance_rad: vec![0.0, SAG_RAD[0], SAG_RAD[1], SAG_RAD[2]],
                pitch_joints: vec![false, true, true, true],
            });
        }
        if variant == Variant::Realistic {
            arm.backlash_rad = vec![REALISTIC_BACKLASH_RAD; n];
            arm.counts_per_turn = Some(REALISTIC_COUNTS_PER_TURN);
        }
        Ok(Self {
            variant,
            nominal_chain,
            truth_arm,
            nominal_cameras,
            truth_cameras,
            arm,
            sigma_px: 0.5,
            preplan_poses: 40,
            preplan_family: PreplanFamily::WorkingBranch {
                pitch_min_rad: 0.0,
                pitch_max_rad: std::f64::consts::FRAC_PI_2,
            },
            preplan_selection: PreplanSelection::Designed,
            preplan_volume_m: None,
            camera_fit: FitSet::All,
            corrections: Corrections::default(),
            transition_steps: 20,
            approach_height_m: 0.10,
            tool_pitch_rad: std::f64::consts::FRAC_PI_4,
            max_view_angle_rad: (variant == Variant::Realistic).then_some(55f64.to_radians()),
            plate_size_m: (variant == Variant::Realistic).then_some(REALISTIC_TAG_SIZE_M),
            backlash_takeup_rad: 0.0,
        })
    }

    /// The approach offset at the start (m, world): `(0, 0, −height)`.
    pub fn approach_offset(&self) -> Vector3<f64> {
        Vector3::new(0.0, 0.0, -self.approach_height_m)
    }

    /// The protocol's work volume (min, max corners, world m): the box of the 60 target grid
    /// points, extended up (−z) by the approach height, where the approaches start. Declared
    /// by the protocol, not computed from the kept targets.
    pub fn target_volume_m(&self) -> (Vector3<f64>, Vector3<f64>) {
        let (x, y, z) = (GRID_X_M, GRID_Y_M, GRID_Z_M);
        (
            Vector3::new(x[0], y[0], z[0] - self.approach_height_m),
            Vector3::new(x[x.len() - 1], y[y.len() - 1], z[z.len() - 1]),
        )
    }

    /// The nominal kinematics every method runs on, as a rig states them
    /// (`hips::chain_kinematics::ChainKinematics`): the nominal chain within the simulated
    /// arm's joint limits, IK at the study's tool pitch on the elbow-up branch (`q3 > 0`).
    pub fn nominal_kinematics(&self) -> Result<ChainKinematics, StudyError> {
        let chain = self
            .nominal_chain
            .clone()
            .with_joint_limits(&self.arm.limits_rad)?;
        let ik =
            IkOptions::tool_pitch(self.tool_pitch_rad).with_branch(Branch::Require(JointSign {
                joint: 2,
                positive: true,
            }));
        Ok(ChainKinematics::new(chain, ik))
    }
}
