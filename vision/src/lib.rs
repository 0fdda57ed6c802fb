//! Vision: fiducial trackers (AprilTag, blob) and stereo correlation of natural targets.
//!
//! Every pixel coordinate in and out of this crate follows `docs/conventions.md`: 0-based,
//! (0, 0) the centre of the top-left pixel, x right, y down.

pub mod apriltag;
pub mod blob;
pub mod draw;
pub mod error;
pub mod stereo;

pub use error::VisionError;
