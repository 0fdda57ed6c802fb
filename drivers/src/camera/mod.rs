//! Stereo USB cameras: V4L2 capture, frame decoding, pairing into fresh stereo pairs, and a
//! replay camera with its recorder.
//!
//! * [`PixelFormat`], [`RawImage`] — buffers and their decoding to grayscale.
//! * [`FrameSource`] — one camera delivering frames; [`StereoPair`] pairs two of them and
//!   implements [`hips::hardware::StereoCamera`].
//! * [`V4l2Source`], [`CameraConfig`], [`open_v4l2_stereo`] — real cameras.
//! * [`ReplayCamera`], [`PairRecorder`] — a folder of recorded pairs (layout in [`replay_index`]).
//! * [`list_cameras`] — what `hips camera list` shows.
//!
//! # Hardware tests
//! Tests that need real cameras are `#[ignore]`d and read the environment variable
//! `HIPS_TEST_CAMERAS=/dev/video0,/dev/video2` (left, right; by-id paths work). Run them with
//! `HIPS_TEST_CAMERAS=/dev/video0,/dev/video2 cargo test -p drivers -- --ignored camera`.
//! Optional `HIPS_TEST_CAMERA_FORMAT=mjpeg|yuyv|grey` (default mjpeg) and
//! `HIPS_TEST_CAMERA_SIZE=640x480` choose the mode.

mod clock;
mod config;
pub mod controls;
mod decode;
mod enumerate;
mod hint;
mod pairing;
mod pixel_format;
mod recorder;
pub mod replay;
pub mod replay_index;
mod ring;
mod source;
mod stereo_v4l2;
mod v4l2_source;

#[cfg(test)]
mod pairing_tests;
#[cfg(test)]
pub(crate) mod scripted;

pub use clock::monotonic_now;
pub use config::{exposure_from_ms, parse_size, CameraConfig};
pub use decode::RawImage;
pub use enumerate::{describe, list_cameras, usb_controller, CameraInfo, FormatInfo, SizeInfo};
pub use hint::hint_for_os_error;
pub use pairing::{CameraCounts, CaptureReport, PairingConfig, StereoPair};
pub use pixel_format::PixelFormat;
pub use recorder::PairRecorder;
pub use replay::ReplayCamera;
pub use replay_index::{parse_index, PairRecord, INDEX_FILE};
pub use source::{FrameSource, SourceFrame};
pub use stereo_v4l2::{open_v4l2_stereo, V4l2StereoCamera};
pub use v4l2_source::{to_source_frame, CapturedBuffer, NegotiatedMode, V4l2Source};
