//! One-device stereo modules: both sensors side by side in one frame (e.g. 2560×720 → two
//! 1280×720 images), split into the left and right camera.
//!
//! One exposure serves both images, so the pair has no skew at all, which suits HIPS. The
//! frame goes through the same freshness, settling, stall and reopen logic as a pair of
//! cameras ([`super::pairing`]); the left half is camera 0, the right half camera 1.

use std::time::Instant;

use hips::hardware::{Frame, StereoCamera, StereoFrame};
use image::GrayImage;

use super::pairing::{next_fresh, settle_source, SideState};
use super::{CameraCounts, CaptureReport, FrameSource, PairingConfig, Settle};
use crate::DriverError;

/// Split a side-by-side frame into its left and right halves. Refuses an odd width.
pub fn split_side_by_side(
    image: &GrayImage,
    device: &str,
    sequence: u64,
) -> Result<(GrayImage, GrayImage), DriverError> {
    let (w, h) = image.dimensions();
    if !w.is_multiple_of(2) || w == 0 {
        return Err(DriverError::FrameDecode {
            device: device.into(),
            sequence,
            what: format!("a side-by-side frame must have an even width, this one is {w}x{h}"),
        });
    }
    let half = w / 2;
    let left = image::imageops::crop_imm(image, 0, 0, half, h).to_image();
    let right = image::imageops::crop_imm(image, half, 0, half, h).to_image();
    Ok((left, right))
}

/// A side-by-side stereo module as a [`StereoCamera`].
pub struct SideBySide<S: FrameSource> {
    source: S,
    config: PairingConfig,
    settled: bool,
    last: CaptureReport,
    total: CaptureReport,
}

impl<S: FrameSource> SideBySide<S> {
    /// The module on `source` (a frame of twice the width of one camera's image).
    pub fn new(source: S, config: PairingConfig) -> Result<Self, DriverError> {
        config.validate()?;
        Ok(SideBySide {
            source,
            config,
            settled: false,
            last: CaptureReport::default(),
            total: CaptureReport::default(),
        })
    }

    /// The device.
    pub fn source(&self) -> &S {
        &self.source
    }

    /// The pairing settings (skew does not apply).
    pub fn config(&self) -> &PairingConfig {
        &self.config
    }

    /// The counts of the last capture (the device's, under both `left` and `right`).
    pub fn last_report(&self) -> &CaptureReport {
        &self.last
    }

    /// The counts summed over all captures.
    pub fn total_report(&self) -> &CaptureReport {
        &self.total
    }

    /// Capture one fresh frame and split it: both halves exposed after this call started.
    pub fn capture(&mut self) -> Result<StereoFrame, DriverError> {
        let mut counts = CameraCounts::default();
        let result = self.capture_counting(&mut counts);
        self.last = CaptureReport {
            left: counts,
            right: counts,
            skew: std::time::Duration::ZERO,
        };
        self.total.left.add(&counts);
        self.total.right.add(&counts);
        result
    }

    fn capture_counting(&mut self, counts: &mut CameraCounts) -> Result<StereoFrame, DriverError> {
        let cfg = self.config.clone();
        for _ in 0..3 {
            if !self.settled {
                settle_source(&mut self.source, &cfg, counts)?;
                self.settled = true;
            }
            let mut state = SideState::at_request(&self.source)?;
            let deadline = Instant::now() + cfg.pair_window + 2 * cfg.frame_timeout;
            let result = next_fresh(&mut self.source, &mut state, &cfg, deadline);
            counts.add(&state.counts);
            let frame = result?;
            if frame.timestamp > state.request() + cfg.pair_window {
                return Err(DriverError::CameraStalled {
                    device: self.source.name().to_string(),
                    waited_ms: cfg.pair_window.as_secs_f64() * 1e3,
                    hint: "No fresh frame within the pairing window.".into(),
                });
            }
            if state.reopened && cfg.settle != Settle::Off {
                self.settled = false;
                continue;
            }
            let (left, right) =
                split_side_by_side(&frame.image, self.source.name(), frame.sequence)?;
            return Ok(StereoFrame {
                left: Frame {
                    image: left,
                    timestamp: frame.timestamp,
                    sequence: frame.sequence,
                },
                right: Frame {
                    image: right,
                    timestamp: frame.timestamp,
                    sequence: frame.sequence,
                },
            });
        }
        Err(DriverError::CameraStalled {
            device: self.source.name().to_string(),
            waited_ms: 0.0,
            hint: "The module was reopened during each of 3 captures in a row; check the cable \
                   and the USB power."
                .into(),
        })
    }
}

impl<S: FrameSource> StereoCamera for SideBySide<S> {
    type Error = DriverError;

    fn capture(&mut self) -> Result<StereoFrame, DriverError> {
        SideBySide::capture(self)
    }

    fn focus(&self) -> [Option<i64>; 2] {
        let f = self.source.focus();
        [f, f]
    }
}

#[cfg(test)]
mod tests {
    use super::super::scripted::{frame_at, ScriptClock, ScriptEvent, ScriptedSource};
    use super::super::PixelFormat;
    use super::*;
    use std::time::Duration;

    fn ms(v: f64) -> Duration {
        Duration::from_secs_f64(v / 1e3)
    }

    /// A 4x1 GREY side-by-side frame: left half (a, a), right half (b, b).
    fn sbs_frame(t_ms: f64, seq: u64, a: u8, b: u8) -> ScriptEvent {
        let mut e = frame_at(t_ms, seq, 0);
        if let ScriptEvent::Frame { frame, .. } = &mut e {
            frame.raw.format = PixelFormat::Grey;
            frame.raw.width = 4;
            frame.raw.data = vec![a, a, b, b];
        }
        e
    }

    fn config() -> PairingConfig {
        PairingConfig {
            frame_timeout: ms(100.0),
            pair_window: ms(500.0),
            max_reopen_attempts: 3,
            reopen_delay: Duration::ZERO,
            ..PairingConfig::default()
        }
    }

    #[test]
    fn one_fresh_frame_is_split_into_left_and_right() {
        let clock = ScriptClock::at(ms(240.0));
        let events: Vec<ScriptEvent> = (0..10)
            .map(|i| sbs_frame(100.0 + 33.3 * i as f64, i, 10 + i as u8, 200 - i as u8))
            .collect();
        let src = ScriptedSource::new("/dev/video0", &clock, events).with_margin(1);
        let mut cam = SideBySide::new(src, config()).unwrap();
        let p = StereoCamera::capture(&mut cam).unwrap();
        // Frames 0..=4 arrived by 240 ms; margin 1: the first fresh one is 6.
        assert_eq!((p.left.sequence, p.right.sequence), (6, 6));
        assert_eq!(p.left.timestamp, p.right.timestamp);
        assert_eq!(p.left.image.as_raw(), &vec![16, 16]);
        assert_eq!(p.right.image.as_raw(), &vec![194, 194]);
        assert_eq!(p.left.image.dimensions(), (2, 1));
        assert_eq!(cam.last_report().left.stale, 6);
        assert_eq!(cam.last_report().skew, Duration::ZERO);
    }

    #[test]
    fn a_stalled_module_is_reopened_and_an_odd_width_refused() {
        let clock = ScriptClock::at(ms(0.0));
        let events = vec![
            ScriptEvent::Stall,
            sbs_frame(300.0, 0, 1, 2),
            sbs_frame(333.0, 1, 1, 2),
        ];
        let mut cam =
            SideBySide::new(ScriptedSource::new("/dev/sbs", &clock, events), config()).unwrap();
        let p = cam.capture().unwrap();
        assert_eq!(p.left.sequence, 0);
        assert_eq!(cam.last_report().left.reopened, 1);

        let odd = GrayImage::new(5, 2);
        let e = split_side_by_side(&odd, "/dev/sbs", 9)
            .unwrap_err()
            .to_string();
        assert!(e.contains("even width") && e.contains("5x2"), "{e}");
    }

    #[test]
    fn focus_of_the_module_is_that_of_both_halves() {
        let clock = ScriptClock::at(ms(0.0));
        let mut src = ScriptedSource::new("/dev/sbs", &clock, vec![]);
        src.focus = Some(12);
        let cam = SideBySide::new(src, config()).unwrap();
        assert_eq!(StereoCamera::focus(&cam), [Some(12), Some(12)]);
    }
}
