//! The frame-source trait the stereo pairing is written against.
//!
//! A V4L2 camera ([`super::V4l2Source`]) and the scripted test source both implement it, so
//! the pairing logic is tested without hardware.

use std::time::Duration;

use super::RawImage;
use crate::DriverError;

/// One undecoded frame with its timing, as delivered by a [`FrameSource`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SourceFrame {
    /// The frame buffer.
    pub raw: RawImage,
    /// The frame's timestamp on the source's clock ([`FrameSource::now`]); for V4L2 the kernel
    /// buffer timestamp (CLOCK_MONOTONIC). Used to pair the two cameras, and a fresh frame's
    /// timestamp is never before the request.
    pub timestamp: Duration,
    /// The device's frame sequence number (gaps mean dropped frames; restarts after a reopen).
    /// Freshness is counted in these ([`FrameSource::first_fresh_sequence`]).
    pub sequence: u64,
}

/// A camera that delivers frames in capture order.
pub trait FrameSource {
    /// The device's name for messages (its path).
    fn name(&self) -> &str;

    /// The present time on the clock of [`SourceFrame::timestamp`].
    fn now(&self) -> Result<Duration, DriverError>;

    /// The next frame in capture order (possibly one buffered before this call). Waits at most
    /// `timeout`; then fails with [`DriverError::CameraStalled`]. Fails with
    /// [`DriverError::CameraDisconnected`] when the device is gone (then [`Self::reopen`] may help).
    fn next_frame(&mut self, timeout: Duration) -> Result<SourceFrame, DriverError>;

    /// Close and reopen the device with the same settings (and the same locked focus), after
    /// a disconnect or a stall. Its sequence numbers then start again.
    fn reopen(&mut self) -> Result<(), DriverError>;

    /// The smallest sequence number whose exposure certainly began after this call: the newest
    /// sequence received so far + 1 + the margin covering exposure and latency (see
    /// [`super::freshness`]).
    fn first_fresh_sequence(&self) -> Result<u64, DriverError>;

    /// The locked focus value (device units), recorded with each sample; `None` when the camera
    /// has no focus value (fixed lens, or focus left unlocked).
    fn focus(&self) -> Option<i64> {
        None
    }
}
