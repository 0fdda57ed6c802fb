//! Vision: fiducial trackers (AprilTag, blob) and stereo correlation of natural targets.

pub mod error;

pub use error::VisionError;
