//! The rig file: one TOML file that describes a whole rig (arm, cameras, fiducial, HIPS
//! settings, safety). A person types it, so lengths are in mm and angles in degrees, with the
//! unit in every field name; everything is converted to SI (m, rad, s) on load.
//!
//! Every field has a default (see [`Rig::default`] and `rigs/mock.toml`, which lists them all
//! with their units). A wrong file is an error that names the file, the field, the value and
//! what is allowed.

mod validate;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use validate::RigError;

/// A whole rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Rig {
    /// A name for reports and run folders.
    pub name: String,
    /// The arm.
    pub arm: ArmSection,
    /// The stereo cameras.
    pub cameras: CameraSection,
    /// The end-effector fiducial.
    pub fiducial: FiducialSection,
    /// HIPS settings.
    pub hips: HipsSection,
    /// Safety limits.
    pub safety: SafetySection,
    /// The simulated rig, used when a driver is `mock`.
    pub mock: MockSection,
    /// The gripper servo, a rig action (`hips gripper`), never part of the chain.
    pub gripper: Option<GripperSection>,
}

/// The gripper: one servo on the arm's bus (`arm.driver` feetech or dynamixel), opened and
/// closed by `hips gripper`, never a joint of the chain. Positions are the servo's own, in
/// degrees from its count 0 (after its Homing Offset): 180 is mid-range, `hips gripper read`
/// prints them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GripperSection {
    /// Servo id on the arm's bus (not one of the arm joints').
    pub id: u8,
    /// Servo model, e.g. `sts3215` or `xl330-m288`.
    pub model: String,
    /// Servo position of the open jaws (deg).
    pub open_deg: f64,
    /// Servo position of the closed jaws, nothing between them (deg).
    pub closed_deg: f64,
    /// Speed of the jaws' servo (deg/s), at most `safety.max_joint_speed_deg_s`.
    pub speed_deg_s: f64,
    /// Load (% of the servo's maximum torque) at which closing stops and holds: an object is
    /// gripped. Opening above it is a fault (something is in the way).
    pub max_load_percent: f64,
    /// How long the load must stay above `max_load_percent` (ms).
    pub load_ms: u64,
    /// The servo's Homing Offset (counts), for the LeRobot calibration hips writes.
    pub homing_offset_counts: i32,
    /// Write the open/closed range into the servo's own Min/Max Position Limit at connect.
    pub write_servo_limits: bool,
}

impl Default for GripperSection {
    fn default() -> Self {
        Self {
            id: 6,
            model: "sts3215".into(),
            open_deg: 250.0,
            closed_deg: 180.0,
            speed_deg_s: 60.0,
            max_load_percent: 30.0,
            load_ms: 100,
            homing_offset_counts: 0,
            write_servo_limits: true,
        }
    }
}

/// Which arm driver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ArmDriver {
    /// The simulated arm of `mock_hw`.
    #[default]
    Mock,
    /// Dynamixel protocol 2.0 servos on a serial port.
    Dynamixel,
    /// Feetech STS/SCS servos on a serial port (the SO-100/SO-101).
    Feetech,
}

/// The arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmSection {
    /// `mock`, `dynamixel` or `feetech`.
    pub driver: ArmDriver,
    /// Kinematics: a preset name (`paper-arm`, `openmanipulator-x`, `so101`) or a path to a chain
    /// `.toml` or a `.urdf` file, relative to the rig file.
    pub kinematics: String,
    /// URDF only: base and tip links.
    pub urdf_base_link: Option<String>,
    /// URDF only: the tip link.
    pub urdf_tip_link: Option<String>,
    /// Serial port of the servo bus (dynamixel).
    pub port: String,
    /// Baud rate of the servo bus.
    pub baud: u32,
    /// One entry per joint, in chain order (dynamixel).
    pub joints: Vec<JointSection>,
    /// A move must arrive within this tolerance (deg).
    pub arrive_tolerance_deg: f64,
    /// A move that has not arrived after this long is an error (ms).
    pub move_timeout_ms: u64,
    /// Profile velocity written to the servos (deg/s): above 0, at most
    /// `safety.max_joint_speed_deg_s`.
    pub profile_velocity_deg_s: f64,
    /// Profile acceleration written to the servos (deg/s²): above 0, at most
    /// `safety.max_joint_accel_deg_s2`.
    pub profile_acceleration_deg_s2: f64,
    /// Dynamixel: a move has settled when the servos' profile is done and the positions have
    /// not changed over this many polls.
    pub settle_polls: u32,
    /// Dynamixel: host-side corrections per move at most (a settled joint outside
    /// `arrive_tolerance_deg` is re-commanded with its shortfall added; 0 = none).
    pub corrections: u32,
    /// Dynamixel: a correction asks for at most this much beyond the goal (deg).
    pub max_correction_deg: f64,
}

impl Default for ArmSection {
    fn default() -> Self {
        Self {
            driver: ArmDriver::Mock,
            kinematics: "paper-arm".into(),
            urdf_base_link: None,
            urdf_tip_link: None,
            port: "/dev/ttyUSB0".into(),
            baud: 1_000_000,
            joints: Vec::new(),
            arrive_tolerance_deg: 0.5,
            move_timeout_ms: 5000,
            profile_velocity_deg_s: 30.0,
            profile_acceleration_deg_s2: 60.0,
            settle_polls: 3,
            corrections: 3,
            max_correction_deg: 5.0,
        }
    }
}

/// One servo joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JointSection {
    /// Servo id on the bus (0–252).
    pub id: u8,
    /// Servo model, e.g. `xm430-w350`, `xl430-w250`, `xl330-m288`.
    pub model: String,
    /// +1 when the servo's positive direction is the joint's, −1 otherwise.
    pub direction: i8,
    /// Servo position (deg, from the servo's zero) at which the joint angle is zero.
    pub zero_offset_deg: f64,
    /// Lower joint limit (deg).
    pub min_deg: f64,
    /// Upper joint limit (deg).
    pub max_deg: f64,
    /// Also write the limits into the servo's own Min/Max Position Limit registers (52/48)
    /// at connect, so the servo refuses goals outside them even if the host misbehaves.
    pub write_servo_limits: bool,
    /// The Homing Offset (counts) the servo must have. Dynamixel (register 20): connect refuses
    /// another. Feetech (register 31, LeRobot's `homing_offset`): connect warns about another.
    pub homing_offset_counts: i32,
    /// Dynamixel: a move fails if this joint settles farther than this from its goal after the
    /// host-side corrections (deg); between `arm.arrive_tolerance_deg` and this it is a
    /// warning.
    pub error_limit_deg: f64,
    /// Dynamixel: Position P, I, D gains (registers 84, 82, 80) written at connect, e.g.
    /// `[800, 100, 100]` (ROBOTIS' OpenManipulator-X values); absent leaves the servo's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position_gains: Option<[u16; 3]>,
    /// Dynamixel: `position` (mode 3, one turn) or `extended_position` (mode 4, multi-turn).
    pub operating_mode: String,
}

impl Default for JointSection {
    fn default() -> Self {
        Self {
            id: 1,
            model: "xm430-w350".into(),
            direction: 1,
            zero_offset_deg: 180.0,
            min_deg: -90.0,
            max_deg: 90.0,
            write_servo_limits: true,
            homing_offset_counts: 0,
            error_limit_deg: 2.0,
            position_gains: None,
            operating_mode: "position".into(),
        }
    }
}

/// Which camera driver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum CameraDriver {
    /// The rendering cameras of `mock_hw`.
    #[default]
    Mock,
    /// Two V4L2 USB cameras.
    V4l2,
    /// A recorded folder of pairs.
    Replay,
}

/// The rig's focus setting: `"hold"` (autofocus off, the focus kept where the camera holds
/// it at open), `"leave"` (no lock), or a `focus_absolute` value (device units).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum FocusField {
    /// `"hold"` or `"leave"`.
    Word(String),
    /// A fixed `focus_absolute` value.
    Value(i64),
}

impl Default for FocusField {
    fn default() -> Self {
        FocusField::Word("hold".into())
    }
}

/// The stereo cameras.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSection {
    /// `mock`, `v4l2` or `replay`.
    pub driver: CameraDriver,
    /// `separate` (two cameras, `left_device` and `right_device`) or `side-by-side` (one
    /// device, `device`, whose frame holds the left and right images side by side; `width` is
    /// the whole frame's, each camera's image is half of it).
    pub layout: String,
    /// The device of a side-by-side module.
    pub device: String,
    /// Nominal model of the left camera (`.cahvor`/`.cahvore`), relative to the rig file.
    pub left_model: String,
    /// Nominal model of the right camera.
    pub right_model: String,
    /// Length unit of the model files' C and E, in mm (1000 for metres, 10 for cm).
    pub model_unit_mm: f64,
    /// V4L2 device of the left camera (`/dev/video0`, `/dev/v4l/by-id/…`).
    pub left_device: String,
    /// V4L2 device of the right camera.
    pub right_device: String,
    /// Pixel format: `mjpeg`, `yuyv` or `grey`.
    pub format: String,
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Frame rate (frames/s).
    pub fps: u32,
    /// Manual exposure in the device's units (100 µs for UVC); 0 = auto exposure, explicitly
    /// switched on at open (and waited for to settle before the first sample).
    pub exposure: i64,
    /// Manual gain in the device's units; negative = automatic gain where the camera has it,
    /// else the device's default gain (restored at open, never left from a previous run).
    pub gain: i64,
    /// Focus: `"hold"` (autofocus off, kept where it is at open), `"leave"`, or a value.
    pub focus: FocusField,
    /// Mains frequency for the cameras' anti-flicker filter: 50 or 60 (0 = off); left out,
    /// the cameras keep theirs.
    pub power_line_hz: Option<u32>,
    /// Time from the end of a frame's exposure until it is in the host's buffers (ms); sets
    /// the freshness margin. Check it with the LED test of docs/cameras.md.
    pub latency_ms: u64,
    /// Under auto exposure, frames to skip before the first sample; 0 = wait until the
    /// brightness has settled.
    pub settle_frames: u32,
    /// How long a vanished or stalled camera is given to come back (ms, at least 10000).
    pub replug_timeout_ms: u64,
    /// The left camera's identity, checked at open: `serial:SERIAL` or `usb:PORT` (the USB
    /// port path, e.g. `usb:1-2.3`), as `hips camera list` shows them; empty = not checked.
    /// For a side-by-side module, the module's.
    pub left_identity: String,
    /// The right camera's identity.
    pub right_identity: String,
    /// Largest timestamp difference within a pair (ms).
    pub max_skew_ms: u64,
    /// A camera that delivers no frame for this long is an error (ms).
    pub timeout_ms: u64,
    /// Replay folder (replay driver), relative to the rig file.
    pub replay_dir: String,
}

impl Default for CameraSection {
    fn default() -> Self {
        Self {
            driver: CameraDriver::Mock,
            layout: "separate".into(),
            device: String::new(),
            left_model: "../models/paper-left.cahvor".into(),
            right_model: "../models/paper-right.cahvor".into(),
            model_unit_mm: 1000.0,
            left_device: "/dev/video0".into(),
            right_device: "/dev/video2".into(),
            format: "mjpeg".into(),
            width: 640,
            height: 480,
            fps: 30,
            exposure: 0,
            gain: -1,
            focus: FocusField::default(),
            power_line_hz: None,
            latency_ms: 100,
            settle_frames: 0,
            replug_timeout_ms: 12_000,
            left_identity: String::new(),
            right_identity: String::new(),
            max_skew_ms: 20,
            timeout_ms: 2000,
            replay_dir: String::new(),
        }
    }
}

/// What fiducial the arm carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum FiducialKind {
    /// An AprilTag.
    #[default]
    Apriltag,
    /// A dark disc on a light plate (or a bright LED with `blob_polarity = "bright"`).
    Blob,
}

/// The end-effector fiducial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FiducialSection {
    /// `apriltag` or `blob`.
    pub kind: FiducialKind,
    /// AprilTag family.
    pub family: String,
    /// AprilTag id to follow.
    pub id: u32,
    /// Side of the tag's black square (mm), or the disc's diameter.
    pub size_mm: f64,
    /// Offset of the fiducial centre from the flange, in the flange frame (mm).
    pub offset_mm: [f64; 3],
    /// Normal of the tag's printed face, out of the print, in the flange frame (unit after
    /// normalising; default the paper arm's, −x: the tag looks back along the last link).
    pub normal: [f64; 3],
    /// Direction of the tag's rows in the flange frame, ⊥ `normal` (default +z); the columns
    /// run along `normal × up`.
    pub up: [f64; 3],
    /// Blob polarity: `dark` (disc on light plate) or `bright` (LED).
    pub blob_polarity: String,
    /// Reject tag detections with a decision margin below this.
    pub min_margin: f64,
    /// The AprilTag tracker first searches a square of this half side (px) around where the
    /// current camera models predict the tag, and the whole image only when it is not there;
    /// 0 = always the whole image. A tag found in the crop counts only if it lies half its side
    /// (at least 8 px) inside the crop's edges; make the half side the tag's size in the image
    /// plus the prediction's error (the nominal models' before the Static fit) and that margin.
    pub search_half_size_px: u32,
    /// After a miss there, the whole image is first searched at this decimation (2: a quarter
    /// of the work) when the last tag seen was at least 32 px on a side, and a tag found is
    /// measured again at full resolution around it; 1 = the whole image at full resolution.
    pub locate_decimation: f32,
}

impl Default for FiducialSection {
    fn default() -> Self {
        Self {
            kind: FiducialKind::Apriltag,
            family: "tag36h11".into(),
            id: 0,
            size_mm: 40.0,
            offset_mm: [0.0; 3],
            normal: [-1.0, 0.0, 0.0],
            up: [0.0, 0.0, 1.0],
            blob_polarity: "dark".into(),
            min_margin: 30.0,
            search_half_size_px: 100,
            locate_decimation: 2.0,
        }
    }
}

/// HIPS settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HipsSection {
    /// Number of preplan poses (the paper: 40–50).
    pub preplan_poses: usize,
    /// Number of transition steps of an On-Line approach (the paper: 20).
    pub transition_steps: usize,
    /// Start of the approach, from the target along the approach direction (mm).
    pub approach_distance_mm: f64,
    /// Weight policy of transition samples for the camera estimator: `linear` (the paper,
    /// W_j = j), `constant`, `exponential`, or any weighting the study runs, as
    /// `TransitionWeights` text (`linear:S`, `const:W`, `exp:G`, `last:K:W`).
    pub weight_policy: String,
    /// The On-Line estimator of `hips move`: `bundle` (cameras and kinematic corrections
    /// together; the default, the better of the two in the study) or `camera` (the paper's
    /// eq. 2).
    pub estimator: String,
    /// Kinematic corrections the bundle fit may estimate: `lengths+offsets` (default),
    /// `all`, `none`, or parameter names (`elbow.origin.x,wrist.zero_offset`).
    pub corrections: String,
    /// What is fitted: `all`, `extrinsics`, `linear`.
    pub fit: String,
    /// Pixel noise assumed for predictions (px).
    pub pixel_sigma_px: f64,
    /// Largest joint step of one move of the approach (deg).
    pub max_joint_step_deg: f64,
    /// Backlash take-up (deg, 0 = off): every move that ends at a sample or the target ends
    /// with at least this much travel in each joint's increasing direction, so the gears rest
    /// on the same side at every stop. Set it above the backlash `hips backlash` measured.
    pub backlash_takeup_deg: f64,
    /// Where a tag's pixel comes from: `model` (recomputed from its corners through the
    /// cameras' model distortion) or `detector` (the AprilTag library's centre).
    pub tag_centre: String,
    /// Tool pitch of targets and approaches (deg below horizontal); unset: the preset's
    /// (paper-arm and so101 45°; other chains solve for position only).
    pub approach_pitch_deg: Option<f64>,
    /// Lower corner of the box `hips demo` draws targets from on a chain arm (mm, arm frame);
    /// unset: the `[safety]` box shrunk by a quarter on every side. The paper arm uses the
    /// paper's target grid. With `preplan_in_work_volume` also the preplan's volume.
    pub work_volume_min_mm: Option<[f64; 3]>,
    /// Upper corner of that box (mm).
    pub work_volume_max_mm: Option<[f64; 3]>,
    /// Keep the preplan's tool points inside the work volume (and the volume moved up by
    /// `approach_distance_mm`, where approaches start) instead of the whole `[safety]` box.
    /// Off by default: on the mock paper rig the bundle fit's kinematic corrections need the
    /// joint spread of the larger box (README, "What `hips demo` does").
    pub preplan_in_work_volume: bool,
    /// How the preplan's poses are chosen from the reachable, visible candidates: `spread`
    /// (farthest apart in both images and the joints) or `designed` (for the least predicted
    /// placement error of the bundle fit over the work volume and the approach starts above
    /// it, `hips::preplan_design`).
    pub preplan: String,
    /// Fit a tag's four corners too, not only its centre (bundle estimator; on by default):
    /// they show the flange's orientation, which a single point cannot (on the SO-101 the
    /// wrist roll's zero and the gripper's offset). They are only as good as
    /// `fiducial.size_mm`, `offset_mm`, `normal` and `up`: measure the printed tag's black
    /// square. Off: the centre only.
    pub tag_corners: bool,
}

impl Default for HipsSection {
    fn default() -> Self {
        Self {
            preplan_poses: 40,
            transition_steps: 20,
            approach_distance_mm: 100.0,
            weight_policy: "linear".into(),
            estimator: "bundle".into(),
            corrections: "lengths+offsets".into(),
            fit: "all".into(),
            pixel_sigma_px: 0.5,
            max_joint_step_deg: 10.0,
            backlash_takeup_deg: 0.0,
            tag_centre: "model".into(),
            approach_pitch_deg: None,
            work_volume_min_mm: None,
            work_volume_max_mm: None,
            preplan_in_work_volume: false,
            preplan: "spread".into(),
            tag_corners: true,
        }
    }
}

/// Safety limits. A command outside them is refused before anything is sent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetySection {
    /// Lower corner of the allowed tool workspace in the arm frame (mm).
    pub workspace_min_mm: [f64; 3],
    /// Upper corner of the allowed tool workspace (mm).
    pub workspace_max_mm: [f64; 3],
    /// Largest joint speed (deg/s).
    pub max_joint_speed_deg_s: f64,
    /// Turn torque off when the command ends. Only safe when the arm cannot fall.
    pub torque_off_on_exit: bool,
    /// Largest joint acceleration (deg/s²): caps `arm.profile_acceleration_deg_s2`.
    pub max_joint_accel_deg_s2: f64,
    /// Bus Watchdog (Dynamixel register 98) while torque is on (ms, a multiple of 20; 0 off): a
    /// servo that hears nothing from the host for this long stops.
    pub bus_watchdog_ms: u64,
    /// Protective stop: a joint whose load stays above this (% of the servo's maximum) for
    /// `overload_ms` during a move stops the arm (0 = not watched).
    pub max_load_percent: f64,
    /// How long a load may stay above `max_load_percent` (ms).
    pub overload_ms: u64,
    /// What a move that times out or overloads leaves: `hold` (goal = present position,
    /// torque on) or `torque_off`.
    pub on_fault: String,
    /// Current Limit written to the servos at connect (mA; 0 leaves it; skipped on servos
    /// without one, such as XL430).
    pub current_limit_ma: f64,
    /// PWM Limit written to the servos at connect (% of the supply; 0 leaves it).
    pub pwm_limit_percent: f64,
    /// Dynamixel: connect may turn torque off on a servo that has it on to write EEPROM
    /// (limits, mode): the arm goes limp for a moment. Off: connect refuses and says what.
    pub allow_torque_off_at_connect: bool,
    /// Dynamixel: connect may change a servo's Operating Mode to the joint's (stays in the
    /// servo's EEPROM). Off: connect refuses and says what.
    pub allow_mode_change: bool,
}

impl Default for SafetySection {
    fn default() -> Self {
        Self {
            workspace_min_mm: [-800.0, -800.0, -800.0],
            workspace_max_mm: [800.0, 800.0, 800.0],
            max_joint_speed_deg_s: 60.0,
            torque_off_on_exit: false,
            max_joint_accel_deg_s2: 300.0,
            bus_watchdog_ms: 100,
            max_load_percent: 90.0,
            overload_ms: 200,
            on_fault: "hold".into(),
            current_limit_ma: 0.0,
            pwm_limit_percent: 0.0,
            allow_torque_off_at_connect: false,
            allow_mode_change: false,
        }
    }
}

/// The simulated rig (used by the `mock` drivers).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MockSection {
    /// Seed of all simulated noise.
    pub seed: u64,
    /// Error of each link length of the truth arm against the nominal one (mm).
    pub link_error_mm: Vec<f64>,
    /// Error of each joint zero of the truth arm (deg).
    pub joint_offset_error_deg: Vec<f64>,
    /// Backlash of each joint: the width of the dead band (deg).
    pub backlash_deg: Vec<f64>,
    /// Encoder counts per turn.
    pub encoder_counts: u32,
    /// Truth cameras rotated about their vertical axis against the nominal models (deg).
    pub camera_drift_deg: f64,
    /// Truth cameras moved against the nominal models (mm).
    pub camera_drift_mm: f64,
    /// Pixel noise of the rendered images (grey levels, σ).
    pub image_noise: f64,
    /// Use the oracle (projected points + noise) instead of rendered images.
    pub oracle: bool,
    /// Where the simulated arm stands at power-up (deg, encoder angles, one per joint);
    /// empty: the paper arm folded up in front of its cameras, a chain arm at joint zero.
    pub start_deg: Vec<f64>,
}

impl Default for MockSection {
    fn default() -> Self {
        Self {
            seed: 1,
            link_error_mm: vec![10.0, 6.0, 5.0],
            joint_offset_error_deg: Vec::new(),
            backlash_deg: vec![0.25; 4],
            encoder_counts: 4096,
            camera_drift_deg: 1.0,
            camera_drift_mm: 5.0,
            image_noise: 2.0,
            oracle: false,
            start_deg: Vec::new(),
        }
    }
}

/// A rig identity field (`serial:SERIAL` or `usb:PORT`) as the driver checks it.
pub fn identity_of(field: &str) -> Option<drivers::camera::ExpectedIdentity> {
    use drivers::camera::ExpectedIdentity;
    let (kind, value) = field.split_once(':')?;
    let value = value.trim();
    if value.is_empty() {
        return None;
    }
    match kind.trim() {
        "serial" => Some(ExpectedIdentity::Serial(value.into())),
        "usb" => Some(ExpectedIdentity::UsbPort(value.into())),
        _ => None,
    }
}

/// A loaded rig, with the folder its relative paths are resolved against.
#[derive(Debug, Clone)]
pub struct LoadedRig {
    /// The rig.
    pub rig: Rig,
    /// The file it came from (`None` for the built-in mock rig).
    pub path: Option<PathBuf>,
}

impl LoadedRig {
    /// Resolve a path written in the rig file against the rig file's folder.
    pub fn resolve(&self, p: &str) -> PathBuf {
        let p = Path::new(p);
        if p.is_absolute() {
            return p.to_path_buf();
        }
        match self.path.as_ref().and_then(|f| f.parent()) {
            Some(dir) => dir.join(p),
            None => Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../rigs")
                .join(p),
        }
    }
}

/// Read and validate a rig file.
pub fn load(path: &Path) -> Result<LoadedRig, RigError> {
    let text = std::fs::read_to_string(path).map_err(|source| RigError::Read {
        path: path.display().to_string(),
        source,
    })?;
    let rig = parse(&text, &path.display().to_string())?;
    Ok(LoadedRig {
        rig,
        path: Some(path.to_path_buf()),
    })
}

/// Parse and validate rig text; `origin` names it in errors.
pub fn parse(text: &str, origin: &str) -> Result<Rig, RigError> {
    let rig: Rig = toml::from_str(text).map_err(|e| RigError::Syntax {
        path: origin.to_string(),
        message: e.to_string(),
    })?;
    let has_safety = toml::from_str::<toml::Table>(text)
        .map(|t| t.contains_key("safety"))
        .unwrap_or(false);
    validate::validate(&rig, origin)?;
    validate::validate_real_arm(&rig, has_safety, origin)?;
    Ok(rig)
}
