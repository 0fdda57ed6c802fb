//! Vision: fiducial trackers (AprilTag, blob) and stereo correlation of natural targets.
//!
//! Every pixel coordinate in and out of this crate follows `docs/conventions.md`: 0-based,
//! (0, 0) the centre of the top-left pixel, x right, y down.
//!
//! * [`apriltag`]: AprilTag 3 through the C library (crates `apriltag` 0.4 / `apriltag-sys`
//!   0.3, linked against the system `libapriltag` found by pkg-config; on Debian/Ubuntu install
//!   `libapriltag-dev`, whose image helpers live in `libapriltag-utils`, linked by `build.rs`).
//! * [`blob`]: round blobs (dark printed disc or bright LED), pure Rust.
//! * [`stereo`]: NCC matching of a left pixel along its epipolar curve in the right image.
//! * [`draw`]: detections drawn on a colour copy, for people.
//!
//! The prebuilt `apriltag-sys` 0.3 bindings declare `refine_edges` and `debug` of the detector
//! as `int` where the 3.3 header has `bool`; the field offsets are the same, and the extra
//! bytes written fall into the struct's padding, so setting them is safe on x86-64 and aarch64.

pub mod apriltag;
pub mod blob;
pub mod draw;
pub mod error;
pub mod stereo;

pub use error::VisionError;
