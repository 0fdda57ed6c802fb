//! The small hardware traits the HIPS loop is written against.
//!
//! Real drivers (crate `drivers`) and simulations (crate `mock_hw`) implement these. They are
//! kept deliberately small, in the spirit of `embedded-hal`: a loop that needs more from
//! hardware than this is a loop that will not run on a second rig.
//!
//! Units: joint angles in radians, in the arm's *nominal kinematic* convention (the zero and
//! direction the kinematic chain uses, not servo counts); durations in seconds via
//! [`std::time::Duration`]; pixels per `docs/conventions.md` (0-based, (0,0) the centre of the
//! top-left pixel, x right, y down).

use std::time::Duration;

use image::GrayImage;
use nalgebra::Vector2;

/// A serial arm that can be read and commanded in joint space.
pub trait Arm {
    /// The error type of this arm's driver.
    type Error: std::error::Error + Send + Sync + 'static;

    /// Number of joints, in chain order.
    fn joint_count(&self) -> usize;

    /// Read the present joint angles (rad), as reported by the encoders.
    fn read_joints(&mut self) -> Result<Vec<f64>, Self::Error>;

    /// Command a move to `goal_rad` and block until the arm has arrived within the driver's
    /// tolerance, or until `timeout` has passed (an error). Returns the joint angles read at
    /// rest after the move (rad). A driver refuses goals outside its joint limits before
    /// anything is sent.
    fn move_to(&mut self, goal_rad: &[f64], timeout: Duration) -> Result<Vec<f64>, Self::Error>;

    /// Stop all motion and hold the present position.
    fn stop(&mut self) -> Result<(), Self::Error>;
}

/// One grayscale frame from one camera.
#[derive(Debug, Clone)]
pub struct Frame {
    /// 8-bit grayscale pixels.
    pub image: GrayImage,
    /// Capture time on the camera's clock (kernel timestamp for V4L2, simulated clock for mocks).
    pub timestamp: Duration,
    /// Frame sequence number from the device (gaps mean dropped frames).
    pub sequence: u64,
}

/// A pair of frames taken with the arm at rest at one pose.
#[derive(Debug, Clone)]
pub struct StereoFrame {
    /// Frame of the left camera (camera index 0).
    pub left: Frame,
    /// Frame of the right camera (camera index 1).
    pub right: Frame,
}

/// A synchronised pair of cameras.
pub trait StereoCamera {
    /// The error type of this camera pair's driver.
    type Error: std::error::Error + Send + Sync + 'static;

    /// Capture a fresh pair: both frames must have been exposed after this call started, so a
    /// pair never mixes arm poses. Returns an error when a camera stalls past its timeout.
    fn capture(&mut self) -> Result<StereoFrame, Self::Error>;

    /// The locked focus of each camera `[left, right]` (device units), recorded with every
    /// sample so that a fit can refuse samples taken at different focus values; `None` where a
    /// camera has no focus value (simulated, fixed-focus lens, or focus left unlocked).
    fn focus(&self) -> [Option<i64>; 2] {
        [None, None]
    }
}

/// One fiducial detection in one image, in the project's pixel convention.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// Tag id for AprilTag detections; `None` for blobs.
    pub id: Option<u32>,
    /// Centre of the fiducial (px).
    pub center: Vector2<f64>,
    /// The four corners for tags (px), in the library's order; `None` for blobs.
    pub corners: Option<[Vector2<f64>; 4]>,
    /// Detector confidence: the decision margin for tags, the contrast for blobs.
    pub margin: f64,
}

/// Finds the end-effector fiducial in an image.
pub trait FiducialTracker {
    /// The error type of this tracker.
    type Error: std::error::Error + Send + Sync + 'static;

    /// Find the followed fiducial. `predicted_px` is where the current models expect it; a
    /// tracker may search there first. Returns `Ok(None)` when the fiducial is not seen with
    /// enough confidence, and an error when the result would be ambiguous or the image is unusable.
    fn find(
        &mut self,
        image: &GrayImage,
        predicted_px: Option<Vector2<f64>>,
    ) -> Result<Option<Detection>, Self::Error>;
}
