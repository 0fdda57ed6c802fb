//! The one error type of the `hips` crate.

use std::path::PathBuf;

use thiserror::Error;

/// Everything that can go wrong in the HIPS core. Each variant carries the values that explain
/// the failure. Modules add their variants here.
#[derive(Debug, Error)]
pub enum HipsError {
    /// A value that must be finite was NaN or infinite.
    #[error("{what} is not finite ({value})")]
    NotFinite {
        /// Where the value came from (field, parameter, sample index).
        what: String,
        /// The offending value.
        value: f64,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Samples taken with different focus values: the lens changed between them, so no one
    /// camera model fits them all.
    #[error("{what}: camera {camera} was focused at {first:?} for the earlier samples but at {now:?} for this one; a fit cannot mix them (lock the focus: the rig's [cameras] focus)")]
    MixedFocus {
        /// Where (a dataset line, a pose).
        what: String,
        /// Which camera (`left`, `right`).
        camera: String,
        /// The focus of the earlier samples (device units; `None`: no focus value).
        first: Option<i64>,
        /// The focus of this sample.
        now: Option<i64>,
    },
    /// A dataset record that cannot be used.
    #[error("{path}: line {line}: {reason}")]
    Dataset {
        /// The dataset file.
        path: String,
        /// The line (1-based).
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A backlash characterisation that cannot give a result.
    #[error("backlash of joint {joint}: {reason}")]
    Backlash {
        /// The joint (chain index).
        joint: usize,
        /// Why.
        reason: String,
    },
    /// A camera model that cannot be used as given.
    #[error("invalid camera model: {reason}")]
    InvalidModel {
        /// What is wrong with it.
        reason: String,
    },
    /// Data that cannot determine what was asked of them (too few samples, points on a line or
    /// a plane, points behind the camera, a rank-deficient problem, collinear cues).
    #[error("degenerate data: {reason}")]
    DegenerateData {
        /// What makes the data degenerate, with the numbers that show it.
        reason: String,
    },
    /// An iterative estimate that did not converge or ended in a numerical failure.
    #[error("{what} failed: {reason}")]
    FitFailed {
        /// Which estimate (e.g. "static fit of camera 0").
        what: String,
        /// Why it stopped.
        reason: String,
    },
    /// An option or configuration value outside its valid range.
    #[error("invalid setting {what}: {reason}")]
    InvalidSetting {
        /// Which setting.
        what: String,
        /// What is wrong with its value.
        reason: String,
    },
    /// A goal the safety guard ([`crate::safety::SafeArm`]) refused before anything was sent
    /// to the arm, and why (a joint limit, the workspace box at the goal or on the way).
    #[error("refused before sending: {0}")]
    Refused(Box<HipsError>),
    /// An error from a hardware driver (arm, cameras, tracker), with what was being done.
    #[error("hardware error while {what}: {source}")]
    Hardware {
        /// What the loop was doing (e.g. "moving to preplan pose 3").
        what: String,
        /// The driver's own error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync + 'static>,
    },
    /// A camera model file (`.cahvor` / `.cahvore`) that cannot be read as written.
    #[error("{}:{line}: expected {expected}", path.display())]
    ModelFile {
        /// The file (or the name given for text that did not come from a file).
        path: PathBuf,
        /// 1-based line number of the problem (one past the last line for a missing field).
        line: usize,
        /// What the reader expected to find there.
        expected: String,
    },
    /// Reading or writing a camera model file failed at the operating-system level.
    #[error("{}: {source}", path.display())]
    ModelFileIo {
        /// The file being read or written.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// Stereo triangulation has no meaningful answer for these rays.
    #[error("cannot triangulate: {reason}")]
    Triangulation {
        /// Why (parallel rays, point behind a camera, no convergence, …), with the values.
        reason: String,
    },
    /// A point has no pixel in a camera model: behind the camera, outside the model's field of
    /// view, beyond the distortion fold, or the CAHVORE angle solve failed.
    #[error("no projection: {reason}")]
    NoProjection {
        /// Why, with the point and the failing quantity.
        reason: String,
    },
    /// A pixel has no ray in a camera model: beyond a distortion fold, outside the field of
    /// view, or an iterative solve failed.
    #[error("no unprojection: {reason}")]
    NoUnprojection {
        /// Why, with the pixel and the failing quantity.
        reason: String,
    },
    /// A parameter vector of the wrong length was given to a camera parametrisation.
    #[error("parameter vector has length {got}, expected {expected}")]
    ParamLength {
        /// Number of parameters the parametrisation has.
        expected: usize,
        /// Number given.
        got: usize,
    },
    /// A joint vector whose length does not match the kinematic chain.
    #[error("{what}: expected {expected} joint values, got {got}")]
    JointCount {
        /// What the vector was (e.g. `joint angles`, `perturbation.joint_offset`).
        what: String,
        /// Number of joints of the chain.
        expected: usize,
        /// Length that was given.
        got: usize,
    },
    /// A joint value outside the joint's limits.
    #[error(
        "joint `{joint}` at {value_rad} rad is outside its limits [{lower_rad}, {upper_rad}] rad"
    )]
    JointLimit {
        /// Name of the joint.
        joint: String,
        /// The offending value (rad).
        value_rad: f64,
        /// Lower limit (rad).
        lower_rad: f64,
        /// Upper limit (rad).
        upper_rad: f64,
    },
    /// A target position the arm cannot reach (under the requested orientation constraint,
    /// branch and joint limits).
    #[error(
        "target ({:.4}, {:.4}, {:.4}) m is unreachable: the closest reachable point is {distance_m:.4} m away ({reason})",
        target_m[0], target_m[1], target_m[2]
    )]
    Unreachable {
        /// The target, in the chain's world frame (m).
        target_m: [f64; 3],
        /// Distance from the target to the closest point the solver could reach (m).
        distance_m: f64,
        /// Why: `beyond reach`, `inside the minimum reach`, `joint limits`, `no solution on the
        /// requested branch`, or the solver's best residual.
        reason: String,
    },
    /// A target the IK reaches only near a singular configuration, where a small error in the
    /// target becomes a large joint motion; refused rather than commanded.
    #[error(
        "target ({:.4}, {:.4}, {:.4}) m is near a singularity: Jacobian condition number {condition:.3e} exceeds {limit:.3e}",
        target_m[0], target_m[1], target_m[2]
    )]
    NearSingular {
        /// The target, in the chain's world frame (m).
        target_m: [f64; 3],
        /// Condition number of the task Jacobian at the solution.
        condition: f64,
        /// The largest condition number allowed (`IkOptions::singular_condition`).
        limit: f64,
    },
    /// A commanded pose that puts a point of the arm (a joint origin, the tool or the
    /// fiducial, nominal kinematics) outside the allowed workspace box; refused before anything
    /// is sent. Shown in mm and deg; the fields are SI.
    #[error(
        "the pose [{}] deg puts {point} at ({:.1}, {:.1}, {:.1}) mm, outside the workspace box [{:.1}, {:.1}] × [{:.1}, {:.1}] × [{:.1}, {:.1}] mm",
        pose_rad.iter().map(|v| format!("{:.2}", v.to_degrees())).collect::<Vec<_>>().join(", "),
        point_m[0] * 1e3, point_m[1] * 1e3, point_m[2] * 1e3,
        min_m[0] * 1e3, max_m[0] * 1e3, min_m[1] * 1e3, max_m[1] * 1e3, min_m[2] * 1e3, max_m[2] * 1e3
    )]
    OutsideWorkspace {
        /// Which point left the box (shown as "joint origin 2", "the tool point", "the
        /// fiducial").
        point: crate::safety::GuardedPoint,
        /// Where it is (m, world).
        point_m: [f64; 3],
        /// The refused pose (rad).
        pose_rad: Box<[f64]>,
        /// Lower corner of the workspace (m, world).
        min_m: [f64; 3],
        /// Upper corner of the workspace (m, world).
        max_m: [f64; 3],
    },
    /// A kinematic chain description that cannot be used.
    #[error("invalid kinematic chain: {field}: {reason}")]
    InvalidChain {
        /// The field, as a path (`arm.joints[2].axis`).
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A TOML document that cannot be parsed into the expected structure.
    #[error("{what}: TOML error{}: {message}", line.map(|l| format!(" at line {l}")).unwrap_or_default())]
    Toml {
        /// Which document (file name or `string`).
        what: String,
        /// 1-based line of the error, when known.
        line: Option<usize>,
        /// The parser's message (names the key for unknown or mistyped fields).
        message: String,
    },
    /// A URDF document that cannot be read or used.
    #[error("URDF {file}: {reason}")]
    Urdf {
        /// File name, or `string` for in-memory documents.
        file: String,
        /// What went wrong.
        reason: String,
    },
    /// A URDF joint of a type the serial-chain kinematics does not support.
    #[error(
        "URDF {file}: joint `{joint}` is {joint_type}; only revolute, continuous and fixed joints are supported"
    )]
    UnsupportedJoint {
        /// File name, or `string` for in-memory documents.
        file: String,
        /// Name of the joint.
        joint: String,
        /// Its type (`prismatic`, `floating`, `planar`, ...).
        joint_type: String,
    },

    /// A file that cannot be read.
    #[error("cannot read {path}: {reason}")]
    ReadFile {
        /// The file's path.
        path: String,
        /// The operating system's message.
        reason: String,
    },

    /// A file could not be written.
    #[error("cannot write {path}: {reason}")]
    WriteFile {
        /// The file's path.
        path: String,
        /// The operating system's message.
        reason: String,
    },
}

/// Result alias of the `hips` crate.
pub type Result<T, E = HipsError> = std::result::Result<T, E>;
