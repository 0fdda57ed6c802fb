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
}
