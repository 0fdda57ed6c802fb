//! The one error type of the `vision` crate.

use thiserror::Error;

/// Everything that can go wrong in a tracker or the stereo correlator. Modules add their
/// variants here.
#[derive(Debug, Error)]
pub enum VisionError {
    /// The followed fiducial was found more than once in one image.
    #[error("ambiguous: {count} detections of the followed fiducial {what}")]
    Ambiguous {
        /// How many were found.
        count: usize,
        /// Which fiducial (e.g. `tag36h11 id 3`).
        what: String,
    },
}
