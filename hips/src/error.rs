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
}

/// Result alias of the `hips` crate.
pub type Result<T, E = HipsError> = std::result::Result<T, E>;
