//! What to ask of one V4L2 camera: device, pixel format, size, frame rate, the calibration
//! controls (focus, exposure, gain, …), its latency and its expected identity.

use std::path::PathBuf;
use std::time::Duration;

use super::{ControlSettings, ExposureSetting, PixelFormat};
use crate::DriverError;

/// Settings for opening one camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraConfig {
    /// Device node: `/dev/videoN`, or better a stable `/dev/v4l/by-id/…-video-index0` link.
    pub device: PathBuf,
    /// Pixel format to stream.
    pub format: PixelFormat,
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Frame rate (frames per second); `None` keeps the device's default.
    pub fps: Option<u32>,
    /// Focus, exposure, gain, white balance and anti-flicker ([`super::apply_calibration_controls`]).
    pub controls: ControlSettings,
    /// Time from the end of a frame's exposure until the frame is in the host's buffers
    /// (sensor readout, JPEG encoding, USB transfer, driver). With the exposure it sets how
    /// many frames after a request may still have been exposed before it.
    pub latency: Duration,
    /// The USB serial number or port path the device must have (`None`: not checked).
    pub identity: Option<super::ExpectedIdentity>,
    /// Memory-mapped buffers to request from the driver (2..=32).
    pub buffers: u32,
}

impl CameraConfig {
    /// MJPEG 640x480 at the device's default rate, default controls (focus held, auto
    /// exposure, default gain), 100 ms latency, 4 buffers.
    pub fn new(device: impl Into<PathBuf>) -> Self {
        CameraConfig {
            device: device.into(),
            format: PixelFormat::Mjpeg,
            width: 640,
            height: 480,
            fps: None,
            controls: ControlSettings::default(),
            latency: Duration::from_millis(DEFAULT_LATENCY_MS),
            identity: None,
            buffers: 4,
        }
    }

    /// The device path as text, for messages.
    pub fn device_name(&self) -> String {
        self.device.display().to_string()
    }

    /// Refuse settings no camera can take (zero size or rate, too few buffers).
    pub fn validate(&self) -> Result<(), DriverError> {
        let bad = |setting: &str, what: String| {
            Err(DriverError::CameraSetting {
                setting: setting.into(),
                what,
            })
        };
        if self.width == 0 || self.height == 0 || self.width > 16384 || self.height > 16384 {
            return bad(
                "size",
                format!("{}x{} is not a usable image size", self.width, self.height),
            );
        }
        if self.fps == Some(0) {
            return bad("fps", "must be at least 1".into());
        }
        if !(2..=32).contains(&self.buffers) {
            return bad("buffers", format!("{} is outside 2..=32", self.buffers));
        }
        if let ExposureSetting::Manual(e) = self.controls.exposure {
            if e < Duration::from_micros(100) {
                return bad("exposure", format!("{:?} is below the 0.1 ms V4L2 step", e));
            }
        }
        Ok(())
    }
}

/// Default [`CameraConfig::latency`] (ms): a conservative bound for UVC webcams (readout of
/// one frame at 30 fps plus encoding and transfer); measure yours with the LED check of
/// `docs/cameras.md`.
pub const DEFAULT_LATENCY_MS: u64 = 100;

/// Parse `WxH` (e.g. `640x480`) into (width, height) in pixels.
pub fn parse_size(s: &str) -> Result<(u32, u32), DriverError> {
    let bad = || DriverError::CameraSetting {
        setting: "size".into(),
        what: format!("`{s}` is not WIDTHxHEIGHT, e.g. 640x480"),
    };
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if w == 0 || h == 0 {
        return Err(bad());
    }
    Ok((w, h))
}

/// An exposure time given in milliseconds at the command line; refuses NaN, infinity, ≤ 0.
pub fn exposure_from_ms(exposure_ms: f64) -> Result<Duration, DriverError> {
    if !exposure_ms.is_finite() || exposure_ms <= 0.0 || exposure_ms > 1e7 {
        return Err(DriverError::CameraSetting {
            setting: "exposure_ms".into(),
            what: format!("{exposure_ms} is not a positive, finite time in milliseconds"),
        });
    }
    Ok(Duration::from_secs_f64(exposure_ms / 1e3))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_and_bad_ones_are_named() {
        assert_eq!(parse_size("640x480").unwrap(), (640, 480));
        assert_eq!(parse_size("1280X720").unwrap(), (1280, 720));
        for bad in ["640", "x480", "640x", "0x480", "axb", "-1x2"] {
            let e = parse_size(bad).unwrap_err().to_string();
            assert!(e.contains(bad), "{e}");
        }
    }

    #[test]
    fn exposure_refuses_nan_and_non_positive() {
        assert_eq!(exposure_from_ms(10.0).unwrap(), Duration::from_millis(10));
        for bad in [f64::NAN, f64::INFINITY, 0.0, -3.0] {
            assert!(exposure_from_ms(bad).is_err());
        }
    }

    #[test]
    fn validate_refuses_unusable_settings() {
        let ok = CameraConfig::new("/dev/video0");
        assert!(ok.validate().is_ok());
        assert!(CameraConfig {
            width: 0,
            ..ok.clone()
        }
        .validate()
        .is_err());
        assert!(CameraConfig {
            fps: Some(0),
            ..ok.clone()
        }
        .validate()
        .is_err());
        assert!(CameraConfig {
            buffers: 1,
            ..ok.clone()
        }
        .validate()
        .is_err());
        let short = CameraConfig {
            controls: ControlSettings {
                exposure: ExposureSetting::Manual(Duration::from_micros(10)),
                ..ControlSettings::default()
            },
            ..ok
        };
        assert!(short.validate().is_err());
    }
}
