//! Pairing the frames of two cameras into fresh stereo pairs (pure logic over [`FrameSource`]).
//!
//! HIPS samples are taken with the arm at rest, so a pair must never mix arm poses:
//! [`StereoPair::capture`] asks each camera, when it is called, for the first sequence number
//! certainly exposed after that moment ([`FrameSource::first_fresh_sequence`]: the newest
//! frame received + 1 + a margin covering exposure and latency, see [`super::freshness`]) and
//! discards every earlier frame, and every frame timestamped before the request (stale buffers
//! queued while the arm moved). It then pairs the oldest fresh frames of both cameras whose
//! timestamps differ by at most [`PairingConfig::max_skew`], dropping the older frame of a pair
//! that is too far apart (the other camera's later frames can only be further from it).
//!
//! It also counts dropped frames (sequence-number gaps between consecutive frames read during
//! one call; gaps between calls are the host ring discarding idle frames and are not counted).
//! A camera that delivers nothing within [`PairingConfig::frame_timeout`] (a stall, e.g. a USB
//! error −71 that never becomes ENODEV) is closed and reopened like one that disappeared; a
//! reopen is tried [`PairingConfig::max_reopen_attempts`] times, [`PairingConfig::reopen_delay`]
//! apart (12 s by default, time for a replug). Before the first pair, and after a reopen, it
//! waits for auto exposure to settle ([`PairingConfig::settle`]).

use std::time::{Duration, Instant};

use hips::hardware::{Frame, StereoCamera, StereoFrame};

use super::settle::{SettleStep, Settler};
use super::{FrameSource, RawImage, Settle, SourceFrame};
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
    /// Reopen attempts allowed per camera and per `capture` call after a disconnect or stall.
    pub max_reopen_attempts: u32,
    /// Pause (host time) before each reopen attempt, to let the device re-enumerate.
    pub reopen_delay: Duration,
    /// Consecutive undecodable frames tolerated from one camera before the decode error is returned.
    pub max_corrupt_in_row: u32,
    /// Close and reopen a camera that stalls for `frame_timeout` (else the stall is an error).
    pub reopen_on_stall: bool,
    /// How to wait for exposure to settle before the first pair and after a reopen.
    pub settle: Settle,
}

impl Default for PairingConfig {
    /// 20 ms skew (under one frame at 30 fps; the arm is at rest, so this only bounds
    /// mismatched exposures), 2 s frame timeout, 3 s window, 24 reopen attempts 0.5 s apart
    /// (12 s for a replug), stalls reopened, 3 corrupt frames in a row, no settling.
    fn default() -> Self {
        PairingConfig {
            max_skew: Duration::from_millis(20),
            frame_timeout: Duration::from_secs(2),
            pair_window: Duration::from_secs(3),
            max_reopen_attempts: 24,
            reopen_delay: Duration::from_millis(500),
            max_corrupt_in_row: 3,
            reopen_on_stall: true,
            settle: Settle::Off,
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
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct CameraCounts {
    /// Frames missing from the sequence numbers between consecutive frames read.
    pub dropped: u64,
    /// Frames discarded because their exposure may have begun before the request.
    pub stale: u64,
    /// Fresh frames discarded because the other camera had no frame within the skew.
    pub unpaired: u64,
    /// Frames skipped because they could not be decoded (truncated, corrupt).
    pub corrupt: u64,
    /// Successful reopens after a disconnect or a stall.
    pub reopened: u64,
    /// Frames read while waiting for exposure to settle.
    pub settling: u64,
}

impl CameraCounts {
    pub(super) fn add(&mut self, other: &CameraCounts) {
        self.dropped += other.dropped;
        self.stale += other.stale;
        self.unpaired += other.unpaired;
        self.corrupt += other.corrupt;
        self.reopened += other.reopened;
        self.settling += other.settling;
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
pub(super) struct SideState {
    last_sequence: Option<u64>,
    corrupt_in_row: u32,
    reopen_attempts: u32,
    /// The first sequence number fresh for this request (0 after a reopen: a new stream).
    fresh_from: u64,
    /// The request time on the source's clock; fresh frames are not timestamped before it.
    request: Duration,
    /// Set by a reopen: exposure must settle again.
    pub(super) reopened: bool,
    /// The undecoded buffer of the last frame [`next_fresh`] returned.
    pub(super) last_raw: Option<RawImage>,
    pub(super) counts: CameraCounts,
}

impl SideState {
    /// Note the request: now, and the first fresh sequence number.
    pub(super) fn at_request<S: FrameSource>(src: &S) -> Result<Self, DriverError> {
        Ok(SideState {
            request: src.now()?,
            fresh_from: src.first_fresh_sequence()?,
            ..SideState::default()
        })
    }

    /// The request time.
    pub(super) fn request(&self) -> Duration {
        self.request
    }
}

/// Two frame sources paired into a [`StereoCamera`]. For V4L2 cameras see
/// [`super::V4l2StereoCamera`]; any [`FrameSource`] works (the tests use scripted ones).
pub struct StereoPair<L: FrameSource, R: FrameSource> {
    left: L,
    right: R,
    config: PairingConfig,
    last: CaptureReport,
    total: CaptureReport,
    settled: [bool; 2],
    last_raw: Option<[RawImage; 2]>,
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
            settled: [false; 2],
            last_raw: None,
        })
    }

    /// The undecoded buffers (e.g. the camera's own MJPEG bytes) of the last pair returned.
    pub fn last_raw(&self) -> Option<&[RawImage; 2]> {
        self.last_raw.as_ref()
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
        let mut counts = [CameraCounts::default(); 2];
        let result = self.capture_counting(&mut counts);
        self.last = CaptureReport {
            left: counts[0],
            right: counts[1],
            skew: result.as_ref().map(skew_of).unwrap_or_default(),
        };
        self.total.left.add(&counts[0]);
        self.total.right.add(&counts[1]);
        self.total.skew = self.last.skew;
        result
    }

    fn capture_counting(
        &mut self,
        counts: &mut [CameraCounts; 2],
    ) -> Result<StereoFrame, DriverError> {
        let cfg = self.config.clone();
        // A reopen during pairing restarts auto exposure: settle and pair again (bounded).
        for _ in 0..3 {
            if !self.settled[0] {
                settle_source(&mut self.left, &cfg, &mut counts[0])?;
                self.settled[0] = true;
            }
            if !self.settled[1] {
                settle_source(&mut self.right, &cfg, &mut counts[1])?;
                self.settled[1] = true;
            }
            let mut ls = SideState::at_request(&self.left)?;
            let mut rs = SideState::at_request(&self.right)?;
            let host_deadline = Instant::now() + cfg.pair_window + 2 * cfg.frame_timeout;
            let result = self.pair(host_deadline, &mut ls, &mut rs);
            counts[0].add(&ls.counts);
            counts[1].add(&rs.counts);
            let pair = result?;
            let needs_settle = cfg.settle != Settle::Off;
            self.settled = [
                !(ls.reopened && needs_settle),
                !(rs.reopened && needs_settle),
            ];
            if self.settled == [true, true] {
                self.last_raw = ls
                    .last_raw
                    .take()
                    .zip(rs.last_raw.take())
                    .map(|(l, r)| [l, r]);
                return Ok(pair);
            }
        }
        Err(DriverError::CameraStalled {
            device: format!("{} / {}", self.left.name(), self.right.name()),
            waited_ms: 0.0,
            hint: "The cameras were reopened during each of 3 captures in a row; check the \
                   cables and the USB power."
                .into(),
        })
    }

    fn pair(
        &mut self,
        host_deadline: Instant,
        ls: &mut SideState,
        rs: &mut SideState,
    ) -> Result<StereoFrame, DriverError> {
        let (request_left, request_right) = (ls.request, rs.request);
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
                let f = next_fresh(&mut self.left, ls, &cfg, host_deadline)?;
                (left.insert(f).timestamp, request_left)
            } else {
                let f = next_fresh(&mut self.right, rs, &cfg, host_deadline)?;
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

/// Wait for `src`'s exposure to settle as `cfg.settle` says, counting the frames read.
pub(super) fn settle_source<S: FrameSource>(
    src: &mut S,
    cfg: &PairingConfig,
    counts: &mut CameraCounts,
) -> Result<(), DriverError> {
    if cfg.settle == Settle::Off {
        return Ok(());
    }
    let mut settler = Settler::new(cfg.settle);
    let mut state = SideState::default();
    let result = loop {
        let f = match fetch(src, &mut state, cfg) {
            Ok(f) => f,
            Err(e) => break Err(e),
        };
        let image = match f.raw.decode(src.name(), f.sequence) {
            Ok(i) => i,
            Err(e) => {
                state.counts.corrupt += 1;
                state.corrupt_in_row += 1;
                if state.corrupt_in_row >= cfg.max_corrupt_in_row {
                    break Err(e);
                }
                continue;
            }
        };
        state.corrupt_in_row = 0;
        state.counts.settling += 1;
        match settler.feed(&image) {
            SettleStep::Settled => break Ok(()),
            SettleStep::Waiting => {}
            SettleStep::GaveUp => {
                break Err(DriverError::CameraNotSettled {
                    device: src.name().to_string(),
                    frames: settler.seen(),
                    spread: settler.spread(),
                    hint: "Flickering light? Set the rig's power_line_hz to your mains \
                           frequency, or use a manual exposure (exposure_ms), or skip a fixed \
                           number of frames (settle_frames)."
                        .into(),
                })
            }
        }
    };
    counts.add(&state.counts);
    result
}

/// The next fresh frame of `src` (sequence at least the request's first fresh one, and not
/// timestamped before the request), decoded; stale and (tolerably) corrupt frames are counted
/// and skipped.
pub(super) fn next_fresh<S: FrameSource>(
    src: &mut S,
    state: &mut SideState,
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
        if f.sequence < state.fresh_from || f.timestamp < state.request {
            state.counts.stale += 1;
            continue;
        }
        match f.raw.decode(src.name(), f.sequence) {
            Ok(image) => {
                state.corrupt_in_row = 0;
                let frame = Frame {
                    image,
                    timestamp: f.timestamp,
                    sequence: f.sequence,
                };
                state.last_raw = Some(f.raw);
                return Ok(frame);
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

/// The next frame of `src` in capture order, reopening it after a disconnect or a stall and
/// counting sequence gaps.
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
                reopened(state);
            }
            Err(stall @ DriverError::CameraStalled { .. }) => {
                if !cfg.reopen_on_stall || state.reopen_attempts >= cfg.max_reopen_attempts {
                    return Err(stall);
                }
                tracing::warn!("{stall}; closing and reopening it");
                reopen(src, state, cfg, stall.to_string())?;
                reopened(state);
            }
            Err(e) => return Err(e),
        }
    }
}

/// After a reopen the stream is new: every frame of it was exposed after the request.
fn reopened(state: &mut SideState) {
    state.counts.reopened += 1;
    state.last_sequence = None;
    state.fresh_from = 0;
    state.reopened = true;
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

    fn focus(&self) -> [Option<i64>; 2] {
        [self.left.focus(), self.right.focus()]
    }
}
