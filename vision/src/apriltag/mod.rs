//! AprilTag fiducials through the AprilTag 3 C library (crate `apriltag`).

mod family;
mod region;
mod tracker;

pub use family::TagFamily;
pub use tracker::{
    AprilTagConfig, AprilTagTracker, TagRejection, TagStats, LIBRARY_PIXEL_OFFSET_PX,
};
