//! A scripted [`FrameSource`] for tests: frames with chosen timestamps and sequence numbers,
//! stalls and unplugs, on a clock shared with the test.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use super::{FrameSource, PixelFormat, RawImage, SourceFrame};
use crate::DriverError;

/// A clock shared by scripted sources and the test driving them (a camera clock, not host time).
#[derive(Debug, Clone, Default)]
pub struct ScriptClock(Arc<Mutex<Duration>>);

impl ScriptClock {
    /// A clock reading `t`.
    pub fn at(t: Duration) -> Self {
        ScriptClock(Arc::new(Mutex::new(t)))
    }

    /// The present time.
    pub fn now(&self) -> Duration {
        *self.0.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Move the clock forward to `t` (never back).
    pub fn advance_to(&self, t: Duration) {
        let mut c = self.0.lock().unwrap_or_else(|p| p.into_inner());
        *c = (*c).max(t);
    }
}

/// One scripted happening of a [`ScriptedSource`].
#[derive(Debug, Clone)]
pub enum ScriptEvent {
    /// A frame, delivered at `arrival` on the clock (buffered if the clock is already past it).
    Frame {
        /// When the frame becomes available.
        arrival: Duration,
        /// The frame.
        frame: SourceFrame,
    },
    /// No frame within the timeout: `next_frame` fails with `CameraStalled`.
    Stall,
    /// The device disappears; `reopen` then fails `failed_reopens` times before it succeeds.
    Unplug {
        /// Reopen attempts that fail before one succeeds.
        failed_reopens: u32,
    },
}

/// A [`FrameSource`] that plays a script. After the script it stalls.
#[derive(Debug)]
pub struct ScriptedSource {
    name: String,
    clock: ScriptClock,
    events: VecDeque<ScriptEvent>,
    disconnected: bool,
    failing_reopens: u32,
    latest: Option<u64>,
    /// Calls to `reopen` so far.
    pub reopen_calls: u32,
    /// Frames after the newest delivered one that may still have been exposed before a request.
    pub margin: u64,
    /// The focus it reports.
    pub focus: Option<i64>,
}

impl ScriptedSource {
    /// A source named `name` on `clock` playing `events`.
    pub fn new(name: &str, clock: &ScriptClock, events: Vec<ScriptEvent>) -> Self {
        ScriptedSource {
            name: name.to_string(),
            clock: clock.clone(),
            events: events.into(),
            disconnected: false,
            failing_reopens: 0,
            latest: None,
            reopen_calls: 0,
            margin: 0,
            focus: None,
        }
    }

    /// The same with a freshness margin of `margin` frames.
    pub fn with_margin(mut self, margin: u64) -> Self {
        self.margin = margin;
        self
    }
}

/// A 2x1 GREY frame whose pixels are (`sequence` mod 256, `tag`), timestamped `t_ms` (its
/// exposure start), arriving 5 ms after it.
pub fn frame_at(t_ms: f64, sequence: u64, tag: u8) -> ScriptEvent {
    let t = Duration::from_secs_f64(t_ms / 1e3);
    ScriptEvent::Frame {
        arrival: t + Duration::from_millis(5),
        frame: SourceFrame {
            raw: RawImage {
                format: PixelFormat::Grey,
                width: 2,
                height: 1,
                stride: 0,
                data: vec![(sequence % 256) as u8, tag],
            },
            timestamp: t,
            sequence,
        },
    }
}

/// Frames every `period_ms` from `start_ms`, sequences from `first_seq`, `count` of them.
pub fn stream(
    start_ms: f64,
    period_ms: f64,
    first_seq: u64,
    count: u64,
    tag: u8,
) -> Vec<ScriptEvent> {
    (0..count)
        .map(|i| frame_at(start_ms + period_ms * i as f64, first_seq + i, tag))
        .collect()
}

impl FrameSource for ScriptedSource {
    fn name(&self) -> &str {
        &self.name
    }

    fn now(&self) -> Result<Duration, DriverError> {
        Ok(self.clock.now())
    }

    fn next_frame(&mut self, timeout: Duration) -> Result<SourceFrame, DriverError> {
        if self.disconnected {
            return Err(DriverError::CameraDisconnected {
                device: self.name.clone(),
                what: "dequeue buffer".into(),
            });
        }
        match self.events.pop_front() {
            Some(ScriptEvent::Frame { arrival, frame }) => {
                self.clock.advance_to(arrival);
                self.latest = Some(frame.sequence);
                Ok(frame)
            }
            Some(ScriptEvent::Unplug { failed_reopens }) => {
                self.disconnected = true;
                self.failing_reopens = failed_reopens;
                Err(DriverError::CameraDisconnected {
                    device: self.name.clone(),
                    what: "dequeue buffer".into(),
                })
            }
            Some(ScriptEvent::Stall) | None => {
                let now = self.clock.now();
                self.clock.advance_to(now + timeout);
                Err(DriverError::CameraStalled {
                    device: self.name.clone(),
                    waited_ms: timeout.as_secs_f64() * 1e3,
                    hint: String::new(),
                })
            }
        }
    }

    fn reopen(&mut self) -> Result<(), DriverError> {
        self.reopen_calls += 1;
        if !self.disconnected {
            return Ok(());
        }
        if self.failing_reopens > 0 {
            self.failing_reopens -= 1;
            return Err(DriverError::CameraIo {
                device: self.name.clone(),
                what: "open".into(),
                os_error: std::io::Error::from_raw_os_error(libc::ENOENT),
                hint: String::new(),
            });
        }
        self.disconnected = false;
        self.latest = None;
        Ok(())
    }

    fn first_fresh_sequence(&self) -> Result<u64, DriverError> {
        // Frames that arrived by now count as received, popped or not.
        let now = self.clock.now();
        let mut latest = self.latest;
        for e in &self.events {
            match e {
                ScriptEvent::Frame { arrival, frame } if *arrival <= now => {
                    latest = Some(frame.sequence)
                }
                _ => break,
            }
        }
        Ok(super::freshness::first_fresh_sequence(latest, self.margin))
    }

    fn focus(&self) -> Option<i64> {
        self.focus
    }
}
