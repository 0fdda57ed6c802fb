//! Open a rig file into hardware: the arm, the stereo cameras, the fiducial tracker, the
//! nominal kinematics and camera models, and the loop settings — everything a
//! [`hips::hips_loop::HipsLoop`] needs, for every driver the rig file allows.
//!
//! [`open_rig`] is the one entry point. Drivers are erased behind small enums
//! ([`RigArm`], [`RigCameras`], [`RigTracker`]) that implement the `hips::hardware` traits, so a
//! command is written once over [`RigLoop`]:
//!
//! ```text
//! let hw = open_rig(&loaded, &OpenOptions::default())?;
//! let (mut hips_loop, truth) = hw.into_loop();
//! hips_loop.run_preplan(&poses)?;
//! ```
//!
//! Mock rigs (`arm.driver = "mock"`, `cameras.driver = "mock"`) simulate the paper arm or any
//! chain (the SO-101, a URDF): the truth arm's link lengths (or link origins), joint zeros and
//! backlash, and the truth cameras, are the nominal ones perturbed as `[mock]` says; the cameras render the fiducial where the truth arm puts
//! it (plus an optional target board and a textured floor) and the rig's tracker finds it, or,
//! with `mock.oracle = true`, the fiducial's truth projection plus `hips.pixel_sigma_px` noise
//! is reported without images. [`MockTruth`] gives the simulator's ground truth for scoring.
//!
//! Hardware in the loop without cameras: `arm.driver = "dynamixel"` with `cameras.driver =
//! "mock"` renders the `[mock]` truth arm at the joint angles the servos report (plus the
//! `[mock]` joint offset errors), so the whole program runs against real servos or `hips
//! mock-servo` before cameras are mounted.
//!
//! Every rig arm watches the process-wide stop token of [`super::signals`], so SIGINT/SIGTERM
//! stops any move of any command.
//!
//! Units: SI inside (m, rad, s); the rig file's mm/deg are converted here.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use drivers::camera::ReplayCamera;
use drivers::dynamixel::{
    ArmConfig, Direction, DynamixelArm, FaultAction, JointConfig, Model, PositionGains,
    PositionMode,
};
use drivers::feetech::FeetechArm;
use drivers::DriverError;
use hips::camera::CameraModel;
use hips::chain_kinematics::ChainKinematics;
use hips::hardware::{Arm, StopToken};
use hips::hips_loop::{HipsLoop, LoopSettings};
use hips::kinematics::Chain;
use hips::safety::{SafeArm, SafetyLimits};
use mock_hw::render::{Exposure, RenderSettings, Renderer};
use mock_hw::{MockError, OracleCameras, OracleStereo, SimArm, SimClock, SimStereo, TruthHandle};
use nalgebra::Vector3;
use vision::VisionError;

use super::mock_hardware::{mock_parts, mock_scene, oracle_corners};
pub use super::mock_hardware::{MockTruth, TruthArm};
pub use super::rig_cameras::{open_v4l2_cameras, RigCameras};
use super::rig_settings::{loop_settings, nominal_kinematics, nominal_models};
use super::rig_tracker::tracker_of;
pub use super::rig_tracker::RigTracker;
use hips_bin::record::Recorder;

use crate::rig::{ArmDriver, CameraDriver, LoadedRig, Rig};

/// An error of one of the erased drivers.
#[derive(Debug, thiserror::Error)]
pub enum HardwareError {
    /// The simulated arm, cameras or oracle.
    #[error("mock hardware: {0}")]
    Mock(#[from] MockError),
    /// A real driver (Dynamixel bus, V4L2 cameras, replay folder).
    #[error("driver: {0}")]
    Driver(#[from] DriverError),
    /// A fiducial tracker.
    #[error("tracker: {0}")]
    Vision(#[from] VisionError),
}

/// The arm driver of a rig.
pub enum RigArmDriver {
    /// The simulated arm (paper arm or chain).
    Mock(Box<SimArm<TruthArm>>),
    /// Dynamixel servos on a serial port.
    Dynamixel(Box<DynamixelArm>),
    /// Feetech servos on a serial port.
    Feetech(Box<FeetechArm>),
}

/// The arm of a rig. Angles in rad, in the nominal chain's convention.
///
/// The timeout given to [`Arm::move_to`] counts from when the move should have arrived: the
/// largest joint travel at `speed_rad_s` is added to it, so long preplan moves of a slow arm
/// do not time out while short ones still fail fast.
pub struct RigArm {
    /// The driver.
    pub driver: RigArmDriver,
    /// The joint speed moves are commanded with (rad/s).
    pub speed_rad_s: f64,
    /// Hardware in the loop: the simulated cameras' view of the arm, set to the joint angles
    /// the real servos report plus these offsets (rad, `[mock]` joint offset errors).
    pub hil: Option<(TruthHandle, Vec<f64>)>,
    /// `--record`: every joint reading also goes to the recording.
    pub recorder: Option<Recorder>,
    /// The last joints read or arrived at (rad), for the next move's timeout: the safety guard
    /// in front reads the joints just before every move, so the move need not read again.
    pub last_joints: Option<Vec<f64>>,
}

impl RigArm {
    fn publish(&self, q: &[f64]) {
        if let Some((handle, offsets)) = &self.hil {
            handle.publish(
                q.iter()
                    .zip(offsets.iter().chain(std::iter::repeat(&0.0)))
                    .map(|(a, b)| a + b)
                    .collect(),
            );
        }
    }
}

impl Arm for RigArm {
    type Error = HardwareError;

    fn joint_count(&self) -> usize {
        match &self.driver {
            RigArmDriver::Mock(a) => a.joint_count(),
            RigArmDriver::Dynamixel(a) => a.joint_count(),
            RigArmDriver::Feetech(a) => a.joint_count(),
        }
    }

    fn read_joints(&mut self) -> Result<Vec<f64>, HardwareError> {
        let q = match &mut self.driver {
            RigArmDriver::Mock(a) => a.read_joints()?,
            RigArmDriver::Dynamixel(a) => a.read_joints()?,
            RigArmDriver::Feetech(a) => a.read_joints()?,
        };
        self.publish(&q);
        if let Some(r) = &self.recorder {
            r.joints(&q);
        }
        self.last_joints = Some(q.clone());
        Ok(q)
    }

    fn move_to(&mut self, goal_rad: &[f64], timeout: Duration) -> Result<Vec<f64>, HardwareError> {
        let from = match self.last_joints.take() {
            Some(q) if q.len() == goal_rad.len() => q,
            _ => self.read_joints()?,
        };
        let travel = from
            .iter()
            .zip(goal_rad)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let expected = travel / self.speed_rad_s.max(1e-3);
        let timeout = timeout + Duration::from_secs_f64(expected.min(3600.0));
        let q = match &mut self.driver {
            RigArmDriver::Mock(a) => a.move_to(goal_rad, timeout)?,
            RigArmDriver::Dynamixel(a) => a.move_to(goal_rad, timeout)?,
            RigArmDriver::Feetech(a) => a.move_to(goal_rad, timeout)?,
        };
        self.publish(&q);
        if let Some(r) = &self.recorder {
            r.joints(&q);
        }
        self.last_joints = Some(q.clone());
        Ok(q)
    }

    fn stop(&mut self) -> Result<(), HardwareError> {
        self.last_joints = None;
        match &mut self.driver {
            RigArmDriver::Mock(a) => a.stop()?,
            RigArmDriver::Dynamixel(a) => a.stop()?,
            RigArmDriver::Feetech(a) => a.stop()?,
        }
        Ok(())
    }

    fn torque_off(&mut self) -> Result<(), HardwareError> {
        self.last_joints = None;
        match &mut self.driver {
            RigArmDriver::Mock(a) => a.torque_off()?,
            RigArmDriver::Dynamixel(a) => a.torque_off()?,
            RigArmDriver::Feetech(a) => a.torque_off()?,
        }
        Ok(())
    }

    fn set_stop_token(&mut self, token: StopToken) {
        match &mut self.driver {
            RigArmDriver::Mock(a) => a.set_stop_token(token),
            RigArmDriver::Dynamixel(a) => a.set_stop_token(token),
            RigArmDriver::Feetech(a) => a.set_stop_token(token),
        }
    }
}

/// Choices made by the command, not by the rig file.
#[derive(Debug, Clone, Default)]
pub struct OpenOptions {
    /// Use the oracle on a mock rig even when the rig file says `mock.oracle = false`.
    pub force_oracle: bool,
    /// The servo bus, overriding `arm.port` (`--port`).
    pub port: Option<PathBuf>,
}

/// The rig file's `[safety]`, in SI: the workspace box of [`guard_limits`] (the
/// [`hips::safety::SafetyLimits`] every goal and path is checked against, by the
/// [`SafeArm`] every rig's arm is), the joint speed cap and what to do on exit.
#[derive(Debug, Clone, PartialEq)]
pub struct SafetySettings {
    /// Lower corner of the allowed workspace of the arm's guarded points (m, arm base frame).
    pub workspace_min_m: Vector3<f64>,
    /// Upper corner of the allowed workspace of the arm's guarded points (m, arm base frame).
    pub workspace_max_m: Vector3<f64>,
    /// Largest joint speed (rad/s).
    pub max_joint_speed_rad_s: f64,
    /// Turn torque off when the command ends.
    pub torque_off_on_exit: bool,
}

/// What every goal and every path of a rig's arm is checked against before a byte is sent:
/// the nominal chain's joint limits and the rig's `[safety]` workspace box, for the chain's
/// moving joint origins, tool and fiducial ([`hips::planner::Kinematics::guarded_points`]).
pub fn guard_limits(kinematics: &ChainKinematics, safety: &SafetySettings) -> SafetyLimits {
    SafetyLimits {
        joint_limits_rad: kinematics
            .chain
            .joints()
            .iter()
            .map(|j| (j.limits().lower, j.limits().upper))
            .collect(),
        workspace_min_m: safety.workspace_min_m,
        workspace_max_m: safety.workspace_max_m,
    }
}

/// A rig's arm behind the safety guard: every goal, and the straight joint path to it, checked
/// against the chain's joint limits and the `[safety]` box before it reaches the driver.
pub type GuardedArm = SafeArm<RigArm, ChainKinematics>;

/// The HIPS loop over a rig's erased hardware.
pub type RigLoop = HipsLoop<GuardedArm, RigCameras, RigTracker, ChainKinematics>;

/// Everything opened from a rig file.
pub struct RigHardware {
    /// The arm, guarded.
    pub arm: GuardedArm,
    /// The stereo cameras.
    pub cameras: RigCameras,
    /// The fiducial tracker.
    pub tracker: RigTracker,
    /// The nominal kinematics (chain with the fiducial offset, IK settings).
    pub kinematics: ChainKinematics,
    /// Nominal camera models, left and right (m).
    pub nominal_models: [CameraModel; 2],
    /// Loop settings from `[arm]` and `[hips]`.
    pub settings: LoopSettings,
    /// Safety limits from `[safety]`.
    pub safety: SafetySettings,
    /// Ground truth, for a mock rig.
    pub truth: Option<MockTruth>,
    /// A short description of the drivers, for reports (`mock arm, rendered cameras, apriltag`).
    pub description: String,
}

impl RigHardware {
    /// The record of the cameras' settings as read back at open (V4L2 rigs), for the run
    /// folder's `cameras.json`.
    pub fn camera_record(&self) -> Option<serde_json::Value> {
        self.cameras.record()
    }

    /// Whether the arm is real hardware (ask before moving it).
    pub fn is_real_arm(&self) -> bool {
        !matches!(self.arm.inner().driver, RigArmDriver::Mock(_))
    }

    /// Put the hardware into a [`RigLoop`] started from the nominal models; the ground truth
    /// (mock rigs) is returned beside it.
    pub fn into_loop(self) -> (RigLoop, Option<MockTruth>) {
        let l = HipsLoop::new(
            self.arm,
            self.cameras,
            self.tracker,
            self.kinematics,
            self.settings,
        )
        .with_nominal_models(self.nominal_models);
        (l, self.truth)
    }
}

fn dynamixel_arm(rig: &Rig, chain: &Chain, port: Option<&PathBuf>) -> Result<DynamixelArm> {
    let a = &rig.arm;
    let s = &rig.safety;
    if a.joints.len() != chain.dof() {
        bail!(
            "arm.joints has {} entries but the kinematics '{}' has {} joints",
            a.joints.len(),
            a.kinematics,
            chain.dof()
        );
    }
    let mut joints = Vec::with_capacity(a.joints.len());
    for (k, (j, cj)) in a.joints.iter().zip(chain.joints()).enumerate() {
        let model = Model::from_name(&j.model).with_context(|| {
            format!(
                "arm.joints[{k}].model '{}': not a known servo model (xl330-m288, xl430-w250, \
                 xm430-w350, xm540-w270, xh430-w350)",
                j.model
            )
        })?;
        let mut c = JointConfig::new(cj.name(), j.id, model);
        c.direction = if j.direction < 0 {
            Direction::Reverse
        } else {
            Direction::Forward
        };
        c.zero_counts =
            (j.zero_offset_deg / 360.0 * f64::from(model.counts_per_turn())).round() as i32;
        c.min = j.min_deg.to_radians();
        c.max = j.max_deg.to_radians();
        c.write_position_limits = j.write_servo_limits;
        c.homing_offset_counts = j.homing_offset_counts;
        c.torque_off_on_shutdown = s.torque_off_on_exit;
        c.error_limit = j.error_limit_deg.to_radians();
        c.gains = j.position_gains.map(|[p, i, d]| PositionGains { p, i, d });
        c.mode = if j.operating_mode == "extended_position" {
            PositionMode::Extended
        } else {
            PositionMode::Position
        };
        joints.push(c);
    }
    let port = port.cloned().unwrap_or_else(|| PathBuf::from(&a.port));
    let mut config = ArmConfig::new(&port, joints);
    config.baud = a.baud;
    // Validated: above 0 and within [safety]'s caps; no built-in fallback.
    config.profile_velocity = a.profile_velocity_deg_s.to_radians();
    config.profile_acceleration = a.profile_acceleration_deg_s2.to_radians();
    config.velocity_limit = Some(s.max_joint_speed_deg_s.to_radians());
    config.tolerance = a.arrive_tolerance_deg.to_radians();
    config.settle_polls = a.settle_polls;
    config.max_corrections = a.corrections;
    config.max_correction = a.max_correction_deg.to_radians();
    config.allow_torque_off = s.allow_torque_off_at_connect;
    config.allow_mode_change = s.allow_mode_change;
    config.bus_watchdog = (s.bus_watchdog_ms > 0).then(|| Duration::from_millis(s.bus_watchdog_ms));
    config.max_load_percent = (s.max_load_percent > 0.0).then_some(s.max_load_percent);
    config.overload_time = Duration::from_millis(s.overload_ms);
    config.on_fault = if s.on_fault == "torque_off" {
        FaultAction::TorqueOff
    } else {
        FaultAction::Hold
    };
    config.current_limit_a = (s.current_limit_ma > 0.0).then(|| s.current_limit_ma / 1000.0);
    config.pwm_limit_percent = (s.pwm_limit_percent > 0.0).then_some(s.pwm_limit_percent);
    let arm = DynamixelArm::connect(config)
        .with_context(|| format!("arm: connecting on {}", port.display()))?;
    for line in &arm.connect_report().written {
        println!("  servo limits: {line}");
    }
    Ok(arm)
}

/// The joint speed of the rig's moves (rad/s): `arm.profile_velocity_deg_s` (validated above
/// 0 and within `safety.max_joint_speed_deg_s`).
pub(super) fn arm_speed_rad_s(rig: &Rig) -> f64 {
    rig.arm
        .profile_velocity_deg_s
        .min(rig.safety.max_joint_speed_deg_s)
        .to_radians()
}

/// Open the rig's hardware: connect the arm, open the cameras, build the tracker, load the
/// nominal kinematics and camera models. Nothing moves.
pub fn open_rig(loaded: &LoadedRig, options: &OpenOptions) -> Result<RigHardware> {
    let rig = &loaded.rig;
    let kinematics = nominal_kinematics(loaded)?;
    let nominal = nominal_models(loaded)?;
    let settings = loop_settings(rig, &kinematics)?;
    let s = &rig.safety;
    let mm = |v: [f64; 3]| Vector3::new(v[0], v[1], v[2]) / 1000.0;
    let safety = SafetySettings {
        workspace_min_m: mm(s.workspace_min_mm),
        workspace_max_m: mm(s.workspace_max_mm),
        max_joint_speed_rad_s: s.max_joint_speed_deg_s.to_radians(),
        torque_off_on_exit: s.torque_off_on_exit,
    };
    let oracle = options.force_oracle || rig.mock.oracle;

    let mut truth = None;
    let mut hil = None;
    let driver = match rig.arm.driver {
        ArmDriver::Mock => {
            let (truth_arm, config, truth_cameras) = mock_parts(rig, &nominal, &kinematics)?;
            let clock = SimClock::new();
            let arm = SimArm::new(truth_arm.clone(), config, clock.clone())
                .context("building the simulated arm from [mock]")?;
            let o = rig.fiducial.offset_mm;
            truth = Some(MockTruth {
                arm: truth_arm,
                cameras: truth_cameras,
                fiducial_offset_m: mm(o),
                clock,
                handle: arm.truth_handle(),
                board: Arc::new(Mutex::new(None)),
            });
            RigArmDriver::Mock(Box::new(arm))
        }
        ArmDriver::Dynamixel => {
            let arm = dynamixel_arm(rig, &kinematics.chain, options.port.as_ref())?;
            if rig.cameras.driver == CameraDriver::Mock {
                // Hardware in the loop: the simulated cameras draw the truth arm where the
                // servos say they are.
                let (truth_arm, config, truth_cameras) = mock_parts(rig, &nominal, &kinematics)?;
                let handle = TruthHandle::default();
                truth = Some(MockTruth {
                    arm: truth_arm,
                    cameras: truth_cameras,
                    fiducial_offset_m: mm(rig.fiducial.offset_mm),
                    clock: SimClock::new(),
                    handle: handle.clone(),
                    board: Arc::new(Mutex::new(None)),
                });
                hil = Some((handle, config.joint_offset_rad));
            }
            RigArmDriver::Dynamixel(Box::new(arm))
        }
        ArmDriver::Feetech => {
            if rig.cameras.driver == CameraDriver::Mock {
                bail!(
                    "arm.driver = \"feetech\" with cameras.driver = \"mock\": hardware in the loop \
                     is built for the Dynamixel paper arm only; use v4l2 or replay cameras"
                );
            }
            let arm =
                super::feetech_rig::feetech_arm(rig, &kinematics.chain, options.port.as_ref())?;
            RigArmDriver::Feetech(Box::new(arm))
        }
    };

    let mut arm = RigArm {
        driver,
        speed_rad_s: arm_speed_rad_s(rig),
        hil,
        recorder: None,
        last_joints: None,
    };
    arm.set_stop_token(super::signals::stop_token());
    super::signals::set_torque_off_on_exit(s.torque_off_on_exit);
    if arm.hil.is_some() {
        arm.read_joints()
            .context("reading the servos for the simulated cameras")?;
    }
    // Every goal and the straight joint path to it (once per degree), before the first byte,
    // on every rig: the simulated arm refuses what a real one would.
    let arm = SafeArm::new(arm, kinematics.clone(), guard_limits(&kinematics, &safety))
        .context("the rig's [safety] workspace box or the chain's joint limits")?;

    let (cameras, tracker) = match rig.cameras.driver {
        CameraDriver::Mock => {
            let Some(t) = truth.clone() else {
                bail!("cameras.driver = \"mock\": no simulated arm to draw");
            };
            if oracle {
                let oracle =
                    OracleStereo::new(t.cameras.clone(), rig.hips.pixel_sigma_px, rig.mock.seed)?;
                let at = t.clone();
                let (mut cams, tracker) = OracleCameras::new(
                    oracle,
                    Box::new(move || at.fiducial_position()),
                    t.clock.clone(),
                );
                if let Some((mut scene, noise)) = oracle_corners(rig, &t, &kinematics)? {
                    let handle = t.handle.clone();
                    cams = cams.with_corners(
                        Box::new(move || {
                            Ok(scene(&handle.link_angles()).fiducial.map(|f| f.corners()))
                        }),
                        noise,
                    );
                }
                (
                    RigCameras::Oracle(Box::new(cams)),
                    RigTracker::Oracle(tracker),
                )
            } else {
                let settings = RenderSettings::default();
                let renderers = [
                    Renderer::new(t.cameras[0].clone(), settings),
                    Renderer::new(t.cameras[1].clone(), settings),
                ];
                let exposure = Exposure {
                    noise_sigma_dn: rig.mock.image_noise,
                    ..Exposure::default()
                };
                let cams = SimStereo::new(
                    renderers,
                    exposure,
                    t.handle.clone(),
                    mock_scene(rig, t.clone(), &kinematics)?,
                    t.clock.clone(),
                    rig.mock.seed ^ 0x00ca_3e5a,
                );
                (RigCameras::Mock(Box::new(cams)), tracker_of(rig)?)
            }
        }
        CameraDriver::V4l2 => (open_v4l2_cameras(&rig.cameras)?, tracker_of(rig)?),
        CameraDriver::Replay => {
            if rig.cameras.replay_dir.trim().is_empty() {
                bail!("cameras.driver = \"replay\" needs cameras.replay_dir");
            }
            let dir = loaded.resolve(&rig.cameras.replay_dir);
            let cam = ReplayCamera::open(&dir)
                .with_context(|| format!("cameras.replay_dir: opening {}", dir.display()))?;
            (RigCameras::Replay(Box::new(cam)), tracker_of(rig)?)
        }
    };
    let description = format!(
        "{} arm, {} cameras, {}",
        match rig.arm.driver {
            ArmDriver::Mock => "mock",
            ArmDriver::Dynamixel => "dynamixel",
            ArmDriver::Feetech => "feetech",
        },
        match (&cameras, rig.cameras.driver) {
            (RigCameras::Oracle(_), _) => "oracle",
            (_, CameraDriver::Mock) => "rendered",
            (RigCameras::V4l2SideBySide(_), _) => "v4l2 side-by-side",
            (_, CameraDriver::V4l2) => "v4l2",
            (_, CameraDriver::Replay) => "replay",
        },
        match &tracker {
            RigTracker::AprilTag(_) => "apriltag",
            RigTracker::Blob(_) => "blob",
            RigTracker::Oracle(_) => "oracle",
            RigTracker::Recorded(..) => "recorded",
        }
    );
    Ok(RigHardware {
        arm,
        cameras,
        tracker,
        kinematics,
        nominal_models: nominal,
        settings,
        safety,
        truth,
        description,
    })
}
