//! The one error type of the `mock_hw` crate.

use std::path::PathBuf;

use thiserror::Error;

/// Everything that can go wrong in the simulated hardware (including injected faults, which are
/// reported as such). Modules add their variants here.
#[derive(Debug, Error)]
pub enum MockError {
    /// A move refused because a stop was requested on the arm's stop token.
    #[error("stopped on request; the arm is at {joints_rad:?} rad")]
    Stopped {
        /// Joint angles where the arm stopped (rad).
        joints_rad: Vec<f64>,
    },
    /// A fault injected on purpose by a test or a fault plan.
    #[error("injected fault: {0}")]
    Injected(String),
    /// A tag id whose code word is not embedded.
    #[error("tag36h11 id {id} is not embedded (ids 0..{available} are)")]
    UnknownTag {
        /// The requested id.
        id: u32,
        /// How many ids are embedded.
        available: u32,
    },
    /// A value that must be finite was NaN or infinite.
    #[error("{what} is not finite ({value})")]
    NotFinite {
        /// Where the value came from.
        what: String,
        /// The offending value.
        value: f64,
    },
    /// A goal or configuration with the wrong number of joints.
    #[error("{what}: expected {expected} joints, got {got}")]
    JointCount {
        /// What had the wrong length.
        what: String,
        /// Joints of the simulated arm.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// A goal outside a joint's limits; refused before anything moved.
    #[error("joint {joint} goal {goal_rad} rad is outside its limits [{min_rad}, {max_rad}] rad")]
    JointLimit {
        /// Joint index (0-based, chain order).
        joint: usize,
        /// The refused goal (rad).
        goal_rad: f64,
        /// Lower limit (rad).
        min_rad: f64,
        /// Upper limit (rad).
        max_rad: f64,
    },
    /// A move that did not arrive within its timeout (simulated time).
    #[error("move {move_index} timed out after {timeout_s} s (needed {needed_s} s): {reason}")]
    Timeout {
        /// 0-based index of the move on this arm.
        move_index: usize,
        /// The timeout given (s).
        timeout_s: f64,
        /// The time the move would have needed (s); infinite for a stall.
        needed_s: f64,
        /// Why.
        reason: String,
    },
    /// A simulated camera that stalled (injected) and gave no frame within its timeout.
    #[error("simulated camera stalled on capture {capture} (no frame within {timeout_s} s)")]
    CameraStall {
        /// 0-based capture index.
        capture: usize,
        /// Timeout waited (s).
        timeout_s: f64,
    },
    /// A target the arm cannot reach.
    #[error("target ({:.4}, {:.4}, {:.4}) m is unreachable: {reason}", target_m[0], target_m[1], target_m[2])]
    Unreachable {
        /// The target (m, base frame).
        target_m: [f64; 3],
        /// Why.
        reason: String,
    },
    /// A measurement device (e.g. the fiducial detector behind a simulated sensor) failed.
    #[error("sensor failed: {0}")]
    Sensor(String),
    /// The oracle tracker was asked for more images than the oracle cameras captured.
    #[error("oracle tracker: no oracle measurement pending (capture a pair first)")]
    OracleEmpty,
    /// A simulator configuration that cannot be used.
    #[error("invalid simulator configuration: {0}")]
    Config(String),
    /// An error from the HIPS core (camera model, kinematics).
    #[error(transparent)]
    Hips(#[from] hips::HipsError),
    /// Creating or configuring the pseudo-terminal of the servo emulator failed.
    #[error("servo emulator pty: {what} failed: {source}")]
    Pty {
        /// The step that failed (`openpty`, `tcsetattr`, …).
        what: &'static str,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The symlink to the emulator's pty could not be made.
    #[error("servo emulator link {}: {source}", path.display())]
    Link {
        /// Where the symlink was to go.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// An emulator configuration value that cannot be used.
    #[error("servo emulator config: {field}: {reason}")]
    EmulatorConfig {
        /// The offending field.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
}
