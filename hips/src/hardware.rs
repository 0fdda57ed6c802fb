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

use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;
use std::time::Duration;

use image::GrayImage;
use nalgebra::Vector2;

/// How hard a stop has been asked for, in increasing order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum StopLevel {
    /// Nothing asked: moves may run.
    Run,
    /// Stop: hold the present position (goal = present), torque stays on, refuse new moves.
    Hold,
    /// Stop now: turn torque off on every joint, refuse new moves.
    TorqueOff,
}

/// A request to stop motion, shared between whoever asks (a signal handler, another thread, a
/// test) and the arm driver that acts on it. Cloning gives another handle on the same request;
/// checking it is one atomic load, cheap enough for every bus poll.
///
/// A request only rises (`Run` → `Hold` → `TorqueOff`); [`StopToken::reset`] is for tests and
/// for a command that has dealt with the stop and wants to move again on purpose.
#[derive(Debug, Clone, Default)]
pub struct StopToken(Arc<AtomicU8>);

const LEVEL_HOLD: u8 = 1;
const LEVEL_TORQUE_OFF: u8 = 2;
/// Torque off asked and done by the driver.
const LEVEL_TORQUE_OFF_DONE: u8 = 3;

impl StopToken {
    /// A fresh token, not stopped.
    pub fn new() -> Self {
        Self::default()
    }

    /// Ask every arm holding this token to stop and hold where it is.
    pub fn request_hold(&self) {
        self.0.fetch_max(LEVEL_HOLD, Ordering::SeqCst);
    }

    /// Ask every arm holding this token to turn torque off now.
    pub fn request_torque_off(&self) {
        self.0.fetch_max(LEVEL_TORQUE_OFF, Ordering::SeqCst);
    }

    /// What has been asked.
    pub fn level(&self) -> StopLevel {
        match self.0.load(Ordering::SeqCst) {
            0 => StopLevel::Run,
            LEVEL_HOLD => StopLevel::Hold,
            _ => StopLevel::TorqueOff,
        }
    }

    /// Whether any stop has been asked.
    pub fn is_requested(&self) -> bool {
        self.level() != StopLevel::Run
    }

    /// A driver calls this after it has turned torque off for a [`StopLevel::TorqueOff`]
    /// request, so the asker (a signal handler waiting to exit) knows it may go.
    pub fn confirm_torque_off(&self) {
        self.0.fetch_max(LEVEL_TORQUE_OFF_DONE, Ordering::SeqCst);
    }

    /// Whether a driver has confirmed the torque-off.
    pub fn torque_off_confirmed(&self) -> bool {
        self.0.load(Ordering::SeqCst) >= LEVEL_TORQUE_OFF_DONE
    }

    /// Back to [`StopLevel::Run`].
    pub fn reset(&self) {
        self.0.store(0, Ordering::SeqCst);
    }
}

/// A serial arm that can be read and commanded in joint space.
///
/// Stopping: every arm is given a [`StopToken`] ([`Arm::set_stop_token`]). A driver checks it
/// before sending a goal (a requested stop refuses the move, nothing sent) and at every poll of
/// a running move, at most 50 ms apart: on [`StopLevel::Hold`] it writes goal = present
/// position and returns an error; on [`StopLevel::TorqueOff`] it turns torque off, calls
/// [`StopToken::confirm_torque_off`] and returns an error. The caller that owns the token
/// knows why the move failed, so no shared error type is needed. A driver dropped without a
/// shutdown holds its joints (no goal left in flight).
pub trait Arm {
    /// The error type of this arm's driver.
    type Error: std::error::Error + Send + Sync + 'static;

    /// Number of joints, in chain order.
    fn joint_count(&self) -> usize;

    /// Read the present joint angles (rad), as reported by the encoders.
    fn read_joints(&mut self) -> Result<Vec<f64>, Self::Error>;

    /// Command a move to `goal_rad` and block until the arm has arrived within the driver's
    /// tolerance, or until `timeout` has passed (an error), or until the stop token asks for a
    /// stop (an error, the arm held or limp as asked). Returns the joint angles read at rest
    /// after the move (rad). A driver refuses goals outside its joint limits before anything
    /// is sent. An arm that times out is left holding where it is.
    fn move_to(&mut self, goal_rad: &[f64], timeout: Duration) -> Result<Vec<f64>, Self::Error>;

    /// Stop all motion and hold the present position (goal = present).
    fn stop(&mut self) -> Result<(), Self::Error>;

    /// Turn torque off on every joint (the arm goes limp; it may fall under gravity).
    fn torque_off(&mut self) -> Result<(), Self::Error>;

    /// Watch `token` from now on (replacing any earlier token). See the trait docs.
    fn set_stop_token(&mut self, token: StopToken);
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

    /// [`Self::find`] in both images of a stereo capture (left, right), each with its own
    /// prediction; what the HIPS loop calls. The default searches the left image, then the
    /// right; a tracker may search both at once.
    fn find_pair(
        &mut self,
        images: [&GrayImage; 2],
        predicted_px: [Option<Vector2<f64>>; 2],
    ) -> [Result<Option<Detection>, Self::Error>; 2] {
        let left = self.find(images[0], predicted_px[0]);
        [left, self.find(images[1], predicted_px[1])]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stop_request_only_rises_and_is_shared_by_clones() {
        let t = StopToken::new();
        let other = t.clone();
        assert_eq!(t.level(), StopLevel::Run);
        other.request_torque_off();
        t.request_hold();
        assert_eq!(t.level(), StopLevel::TorqueOff);
        assert!(!t.torque_off_confirmed());
        other.confirm_torque_off();
        assert!(t.torque_off_confirmed() && t.level() == StopLevel::TorqueOff);
        t.reset();
        assert!(!other.is_requested());
    }
}
