//! The one error type of the `hips` crate.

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
