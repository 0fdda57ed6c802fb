//! Pairing the frames of two cameras into fresh stereo pairs (pure logic over [`FrameSource`]).
//!
//! HIPS samples are taken with the arm at rest, so a pair must never mix arm poses:
//! [`StereoPair::capture`] notes each camera's clock when it is called and discards every frame
//! whose exposure may have begun before that (stale buffers queued while the arm moved). It then
//! pairs the oldest fresh frames of both cameras whose timestamps differ by at most
//! [`PairingConfig::max_skew`], dropping the older frame of a pair that is too far apart (the
//! other camera's later frames can only be further from it).
//!
//! It also counts dropped frames (sequence-number gaps between consecutive frames read during
//! one call; gaps between calls are the host ring discarding idle frames and are not counted),
//! fails with [`DriverError::CameraStalled`] when a camera delivers nothing within
//! [`PairingConfig::frame_timeout`], and reopens a camera that disappeared (ENODEV) with at
//! most [`PairingConfig::max_reopen_attempts`] attempts per call.

use std::time::{Duration, Instant};

use hips::hardware::{Frame, StereoCamera, StereoFrame};

use super::{FrameSource, SourceFrame};
use crate::DriverError;

/// Settings of the pairing. All durations are on the cameras' clock except where noted.
#[derive(Debug, Clone, PartialEq)]
pub struct PairingConfig {
    /// Largest accepted difference between the two frames' timestamps.
    pub max_skew: Duration,
    /// Longest wait (host time) for any one frame before the camera counts as stalled.
    pub frame_timeout: Duration,
    /// How long after the request (camera clock) pairing is tried before giving up.
    pub pair_window: Duration,
    /// Reopen attempts allowed per camera and per `capture` call after a disconnect.
    pub max_reopen_attempts: u32,
    /// Pause (host time) before each reopen attempt, to let the device re-enumerate.
    pub reopen_delay: Duration,
    /// Consecutive undecodable frames tolerated from one camera before the decode error is returned.
    pub max_corrupt_in_row: u32,
}

impl Default for PairingConfig {
    /// 20 ms skew (under one frame at 30 fps; the arm is at rest, so this only bounds
    /// mismatched exposures), 2 s frame timeout, 3 s window, 5 reopen attempts 0.5 s apart,
    /// 3 corrupt frames in a row.
    fn default() -> Self {
        PairingConfig {
            max_skew: Duration::from_millis(20),
            frame_timeout: Duration::from_secs(2),
            pair_window: Duration::from_secs(3),
            max_reopen_attempts: 5,
            reopen_delay: Duration::from_millis(500),
            max_corrupt_in_row: 3,
        }
    }
}

impl PairingConfig {
    /// Refuse settings that cannot work (zero timeout or window, zero corrupt tolerance).
    pub fn validate(&self) -> Result<(), DriverError> {
        let bad = |setting: &str, what: &str| {
            Err(DriverError::CameraSetting {
                setting: setting.into(),
                what: what.into(),
            })
        };
        if self.frame_timeout.is_zero() {
            return bad("frame_timeout", "must be longer than zero");
        }
        if self.pair_window.is_zero() {
            return bad("pair_window", "must be longer than zero");
        }
        if self.max_corrupt_in_row == 0 {
            return bad("max_corrupt_in_row", "must be at least 1");
        }
        Ok(())
    }
}

/// What happened to one camera's frames during a `capture` call (or summed over calls).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CameraCounts {
    /// Frames missing from the sequence numbers between consecutive frames read.
    pub dropped: u64,
    /// Frames discarded because their exposure may have begun before the request.
    pub stale: u64,
    /// Fresh frames discarded because the other camera had no frame within the skew.
    pub unpaired: u64,
    /// Frames skipped because they could not be decoded (truncated, corrupt).
    pub corrupt: u64,
    /// Successful reopens after a disconnect.
    pub reopened: u64,
}

impl CameraCounts {
    fn add(&mut self, other: &CameraCounts) {
        self.dropped += other.dropped;
        self.stale += other.stale;
        self.unpaired += other.unpaired;
        self.corrupt += other.corrupt;
        self.reopened += other.reopened;
    }
}

/// The counts of one `capture` call, and the skew of the pair it returned.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CaptureReport {
    /// Left camera counts.
    pub left: CameraCounts,
    /// Right camera counts.
    pub right: CameraCounts,
    /// |t_left − t_right| of the returned pair (zero when the call failed).
    pub skew: Duration,
}

/// Per-camera state during one `capture` call.
#[derive(Default)]
struct SideState {
    last_sequence: Option<u64>,
    corrupt_in_row: u32,
    reopen_attempts: u32,
    counts: CameraCounts,
}

/// Two frame sources paired into a [`StereoCamera`]. For V4L2 cameras see
/// [`super::V4l2StereoCamera`]; any [`FrameSource`] works (the tests use scripted ones).
pub struct StereoPair<L: FrameSource, R: FrameSource> {
    left: L,
    right: R,
    config: PairingConfig,
    last: CaptureReport,
    total: CaptureReport,
}

impl<L: FrameSource, R: FrameSource> StereoPair<L, R> {
    /// Pair `left` (camera index 0) and `right` (camera index 1).
    pub fn new(left: L, right: R, config: PairingConfig) -> Result<Self, DriverError> {
        config.validate()?;
        Ok(StereoPair {
            left,
            right,
            config,
            last: CaptureReport::default(),
            total: CaptureReport::default(),
        })
    }

    /// The pairing settings.
    pub fn config(&self) -> &PairingConfig {
        &self.config
    }

    /// The counts of the last `capture` call (also filled in when it failed).
    pub fn last_report(&self) -> &CaptureReport {
        &self.last
    }

    /// The counts summed over all `capture` calls (`skew` is that of the last pair).
    pub fn total_report(&self) -> &CaptureReport {
        &self.total
    }

    /// The left source.
    pub fn left(&self) -> &L {
        &self.left
    }

    /// The right source.
    pub fn right(&self) -> &R {
        &self.right
    }

    /// Capture a fresh pair: both frames exposed after this call started, their timestamps at
    /// most `max_skew` apart. See the module documentation for what fails and how.
    pub fn capture(&mut self) -> Result<StereoFrame, DriverError> {
        let request_left = self.left.now()?;
        let request_right = self.right.now()?;
        let host_deadline =
            Instant::now() + self.config.pair_window + 2 * self.config.frame_timeout;
        let mut ls = SideState::default();
        let mut rs = SideState::default();
        let result = self.pair(request_left, request_right, host_deadline, &mut ls, &mut rs);
        self.last = CaptureReport {
            left: ls.counts,
            right: rs.counts,
            skew: result.as_ref().map(skew_of).unwrap_or_default(),
        };
        self.total.left.add(&ls.counts);
        self.total.right.add(&rs.counts);
        self.total.skew = self.last.skew;
        result
    }

    fn pair(
        &mut self,
        request_left: Duration,
        request_right: Duration,
        host_deadline: Instant,
        ls: &mut SideState,
        rs: &mut SideState,
    ) -> Result<StereoFrame, DriverError> {
        let cfg = self.config.clone();
        let mut left: Option<Frame> = None;
        let mut right: Option<Frame> = None;
        let mut best_skew: Option<Duration> = None;
        loop {
            if let (Some(l), Some(r)) = (&left, &right) {
                let (tl, tr) = (l.timestamp, r.timestamp);
                let skew = tl.abs_diff(tr);
                best_skew = Some(best_skew.map_or(skew, |b| b.min(skew)));
                if skew <= cfg.max_skew {
                    if let (Some(left), Some(right)) = (left.take(), right.take()) {
                        return Ok(StereoFrame { left, right });
                    }
                }
                if tl < tr {
                    left = None;
                    ls.counts.unpaired += 1;
                } else {
                    right = None;
                    rs.counts.unpaired += 1;
                }
                continue;
            }
            let (frame, request) = if left.is_none() {
                let f = next_fresh(&mut self.left, ls, request_left, &cfg, host_deadline)?;
                (left.insert(f).timestamp, request_left)
            } else {
                let f = next_fresh(&mut self.right, rs, request_right, &cfg, host_deadline)?;
                (right.insert(f).timestamp, request_right)
            };
            if frame > request + cfg.pair_window {
                return Err(DriverError::NoStereoPair {
                    left: self.left.name().to_string(),
                    right: self.right.name().to_string(),
                    max_skew_ms: cfg.max_skew.as_secs_f64() * 1e3,
                    window_ms: cfg.pair_window.as_secs_f64() * 1e3,
                    best_skew: best_skew.map_or("none".to_string(), |s| {
                        format!("{:.1} ms", s.as_secs_f64() * 1e3)
                    }),
                    hint: "Set both cameras to the same frame rate; if one runs slower \
                           (auto exposure in low light halves the rate), fix the exposure \
                           (--exposure-ms) or allow a larger skew."
                        .into(),
                });
            }
        }
    }
}

fn skew_of(pair: &StereoFrame) -> Duration {
    pair.left.timestamp.abs_diff(pair.right.timestamp)
}

/// The next frame of `src` exposed after `request`, decoded; stale and (tolerably) corrupt
/// frames are counted and skipped.
fn next_fresh<S: FrameSource>(
    src: &mut S,
    state: &mut SideState,
    request: Duration,
    cfg: &PairingConfig,
    host_deadline: Instant,
) -> Result<Frame, DriverError> {
    loop {
        if Instant::now() > host_deadline {
            return Err(DriverError::CameraStalled {
                device: src.name().to_string(),
                waited_ms: (cfg.pair_window + 2 * cfg.frame_timeout).as_secs_f64() * 1e3,
                hint: "The camera delivers frames, but none timestamped after the request: its \
                       timestamps are not on the monotonic clock. Report this camera model."
                    .into(),
            });
        }
        let f = fetch(src, state, cfg)?;
        if f.exposure_start < request {
            state.counts.stale += 1;
            continue;
        }
        match f.raw.decode(src.name(), f.sequence) {
            Ok(image) => {
                state.corrupt_in_row = 0;
                return Ok(Frame {
                    image,
                    timestamp: f.timestamp,
                    sequence: f.sequence,
                });
            }
            Err(e) => {
                state.counts.corrupt += 1;
                state.corrupt_in_row += 1;
                if state.corrupt_in_row >= cfg.max_corrupt_in_row {
                    return Err(e);
                }
                tracing::warn!("skipping undecodable frame: {e}");
            }
        }
    }
}

/// The next frame of `src` in capture order, reopening it after a disconnect and counting
/// sequence gaps.
fn fetch<S: FrameSource>(
    src: &mut S,
    state: &mut SideState,
    cfg: &PairingConfig,
) -> Result<SourceFrame, DriverError> {
    loop {
        match src.next_frame(cfg.frame_timeout) {
            Ok(f) => {
                if let Some(last) = state.last_sequence {
                    if f.sequence > last {
                        state.counts.dropped += f.sequence - last - 1;
                    }
                }
                state.last_sequence = Some(f.sequence);
                return Ok(f);
            }
            Err(DriverError::CameraDisconnected { device, what }) => {
                tracing::warn!("camera {device} disconnected ({what}); reopening");
                reopen(src, state, cfg, what)?;
                state.counts.reopened += 1;
                state.last_sequence = None;
            }
            Err(e) => return Err(e),
        }
    }
}

fn reopen<S: FrameSource>(
    src: &mut S,
    state: &mut SideState,
    cfg: &PairingConfig,
    mut last_error: String,
) -> Result<(), DriverError> {
    while state.reopen_attempts < cfg.max_reopen_attempts {
        state.reopen_attempts += 1;
        std::thread::sleep(cfg.reopen_delay);
        match src.reopen() {
            Ok(()) => return Ok(()),
            Err(e) => {
                tracing::warn!(
                    "reopening {} (attempt {}): {e}",
                    src.name(),
                    state.reopen_attempts
                );
                last_error = e.to_string();
            }
        }
    }
    Err(DriverError::CameraUnplugged {
        device: src.name().to_string(),
        attempts: state.reopen_attempts,
        last_error,
        hint: "Check the cable and `hips camera list`. Open cameras by their \
               /dev/v4l/by-id/… path: /dev/videoN numbers change when a camera is replugged."
            .into(),
    })
}

impl<L: FrameSource, R: FrameSource> StereoCamera for StereoPair<L, R> {
    type Error = DriverError;

    fn capture(&mut self) -> Result<StereoFrame, DriverError> {
        StereoPair::capture(self)
    }
}
