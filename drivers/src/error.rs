//! The one error type of the `drivers` crate.

use thiserror::Error;

/// Everything that can go wrong in a hardware driver. Modules add their variants here.
#[derive(Debug, Error)]
pub enum DriverError {
    /// An I/O error on a device, with the device's path.
    #[error("{device}: {source}")]
    Io {
        /// Device path, e.g. `/dev/ttyUSB0` or `/dev/video0`.
        device: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The serial port stopped working mid-session (unplugged adapter, closed pty).
    #[error("{device}: serial port lost during {what}: {source} (is the U2D2 still plugged in?)")]
    PortLost {
        /// Device path.
        device: String,
        /// The transaction that failed.
        what: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A servo did not answer in time, after all retries.
    #[error(
        "servo {id}: no reply to {what} after {attempts} attempts ({timeout_ms} ms each); \
         check power, wiring, id and baud rate"
    )]
    NoReply {
        /// Servo id (254 = broadcast).
        id: u8,
        /// The instruction, with register, e.g. `read present_position (132)`.
        what: String,
        /// Attempts made.
        attempts: u32,
        /// Reply timeout of each attempt (ms).
        timeout_ms: u64,
    },
    /// Replies kept arriving corrupted (bad CRC, wrong id or length), after all retries.
    #[error("servo {id}: bad reply to {what} after {attempts} attempts: {detail}")]
    BadReply {
        /// Servo id.
        id: u8,
        /// The instruction.
        what: String,
        /// Attempts made.
        attempts: u32,
        /// What was wrong with the last reply.
        detail: String,
    },
    /// The servo answered with an error number in its status packet.
    #[error("servo {id}: {what} refused: {name} (status error {code})")]
    ServoStatus {
        /// Servo id.
        id: u8,
        /// The instruction, with register.
        what: String,
        /// Error number (low 7 bits of the status error byte).
        code: u8,
        /// Its name, e.g. `data limit error`.
        name: &'static str,
    },
    /// The servo raised its alert bit; Hardware Error Status says why. Commanding has stopped
    /// until the servo is rebooted (`hips servo reboot`).
    #[error(
        "servo {id}: hardware error {decoded} (hardware_error_status, register 70 = 0x{bits:02X}); \
         motion stopped; fix the cause, then reboot the servo (hips servo reboot --ids {id})"
    )]
    HardwareError {
        /// Servo id.
        id: u8,
        /// Hardware Error Status bits.
        bits: u8,
        /// Decoded bit names.
        decoded: String,
    },
    /// The servo at an id is not the model the configuration says.
    #[error("joint {joint}: servo {id} is a {found} (model number {found_number}), config says {expected}")]
    ModelMismatch {
        /// Joint name.
        joint: String,
        /// Servo id.
        id: u8,
        /// The configured model.
        expected: String,
        /// The model found.
        found: String,
        /// The Model Number read.
        found_number: u16,
    },
    /// A goal outside a joint's limits, refused before anything was sent.
    #[error("joint {joint}: goal {goal_rad} rad is outside its limits [{min_rad}, {max_rad}] rad; nothing was sent")]
    JointLimit {
        /// Joint name.
        joint: String,
        /// The refused goal (rad).
        goal_rad: f64,
        /// Lower limit (rad).
        min_rad: f64,
        /// Upper limit (rad).
        max_rad: f64,
    },
    /// A value that must be finite was NaN or infinite.
    #[error("{what} is not finite ({value})")]
    NotFinite {
        /// Where the value came from.
        what: String,
        /// The value.
        value: f64,
    },
    /// A configuration value that cannot be used.
    #[error("config: {field}: {reason}")]
    Config {
        /// The field, e.g. `joints[2].id`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A move did not arrive within tolerance before its timeout.
    #[error(
        "move timed out after {timeout_ms} ms: joint {joint} (servo {id}) is {error_rad} rad from its goal \
         (tolerance {tolerance_rad} rad); blocked, too slow a profile, or too tight a tolerance"
    )]
    MoveTimeout {
        /// The timeout (ms).
        timeout_ms: u64,
        /// The joint farthest from its goal.
        joint: String,
        /// Its servo id.
        id: u8,
        /// Its remaining error (rad).
        error_rad: f64,
        /// The tolerance (rad).
        tolerance_rad: f64,
    },
    /// A register name or address that the driver does not know.
    #[error("unknown register {name:?} (see `hips servo read --help` for names)")]
    UnknownRegister {
        /// What was asked for.
        name: String,
    },
}
