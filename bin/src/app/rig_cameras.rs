//! The stereo cameras of a rig behind one [`StereoCamera`]: rendered, oracle, V4L2 (two
//! cameras or a side-by-side module), a replay, each optionally recorded; and the V4L2 settings
//! of a rig file's `[cameras]`.

use std::time::Duration;

use anyhow::{Context, Result};
use drivers::camera::{
    open_v4l2_side_by_side, open_v4l2_stereo, CameraConfig, ControlSettings, ExposureSetting,
    FocusSetting, GainSetting, PairingConfig, PixelFormat, ReplayCamera, Settle,
    V4l2SideBySideCamera, V4l2Source, V4l2StereoCamera,
};
use hips::camera::CameraModel;
use hips::hardware::{StereoCamera, StereoFrame};
use hips_bin::record::Recorder;
use mock_hw::SimStereo;

use super::hardware::HardwareError;
use crate::rig::{identity_of, CameraSection, FocusField};
use mock_hw::OracleCameras;

/// The stereo cameras of a rig.
pub enum RigCameras {
    /// Rendered images of the simulated scene.
    Mock(Box<SimStereo<CameraModel>>),
    /// Projected truth points, no images (`mock.oracle = true`).
    Oracle(Box<OracleCameras>),
    /// Two V4L2 USB cameras.
    V4l2(Box<V4l2StereoCamera>),
    /// One V4L2 side-by-side stereo module.
    V4l2SideBySide(Box<V4l2SideBySideCamera>),
    /// A recorded folder of pairs.
    Replay(Box<ReplayCamera>),
    /// Any of the above, each pair also going to the recording (`--record`).
    Recorded(Box<RigCameras>, Recorder),
}

/// What the run's record says about one V4L2 camera: the mode and every control as read
/// back at open, its identity.
fn source_record(side: &str, src: &V4l2Source) -> serde_json::Value {
    let m = src.mode();
    serde_json::json!({
        "side": side,
        "device": src.config().device_name(),
        "usb": drivers::camera::usb_identity(&src.config().device, std::path::Path::new("/sys")),
        "card": m.card,
        "bus": m.bus,
        "format": m.format.name(),
        "width": m.width,
        "height": m.height,
        "fps": 1.0 / m.frame_interval.as_secs_f64(),
        "fresh_margin_frames": src.fresh_margin(),
        "latency_ms": src.config().latency.as_secs_f64() * 1e3,
        "controls": m.controls,
    })
}

impl RigCameras {
    /// The record of the cameras' settings as read back at open (V4L2 only).
    pub fn record(&self) -> Option<serde_json::Value> {
        match self {
            RigCameras::V4l2(c) => Some(serde_json::json!({
                "layout": "separate",
                "cameras": [source_record("left", c.left()), source_record("right", c.right())],
            })),
            RigCameras::V4l2SideBySide(c) => Some(serde_json::json!({
                "layout": "side-by-side",
                "cameras": [source_record("both", c.source())],
            })),
            RigCameras::Recorded(c, _) => c.record(),
            _ => None,
        }
    }
}

impl StereoCamera for RigCameras {
    type Error = HardwareError;

    fn capture(&mut self) -> Result<StereoFrame, HardwareError> {
        Ok(match self {
            RigCameras::Mock(c) => c.capture()?,
            RigCameras::Oracle(c) => c.capture()?,
            RigCameras::V4l2(c) => c.capture()?,
            RigCameras::V4l2SideBySide(c) => c.capture()?,
            RigCameras::Replay(c) => c.capture()?,
            RigCameras::Recorded(c, r) => {
                let pair = c.capture()?;
                r.frames_with_jpeg(&pair, super::recording::last_jpeg(c).as_ref());
                pair
            }
        })
    }

    fn focus(&self) -> [Option<i64>; 2] {
        match self {
            RigCameras::V4l2(c) => c.focus(),
            RigCameras::V4l2SideBySide(c) => c.focus(),
            RigCameras::Recorded(c, _) => c.focus(),
            _ => [None, None],
        }
    }
}

/// The camera settings of a rig's `[cameras]`: a configuration for `device` (focus,
/// exposure, gain, anti-flicker, latency) and the pairing (skew, stall timeout, replug time,
/// settling under auto exposure).
pub fn v4l2_settings(c: &CameraSection, device: &str) -> Result<(CameraConfig, PairingConfig)> {
    let format: PixelFormat = c.format.parse().context("cameras.format")?;
    let exposure = if c.exposure > 0 {
        ExposureSetting::Manual(drivers::camera::controls::exposure_from_device_units(
            c.exposure,
        ))
    } else {
        ExposureSetting::Auto
    };
    let focus = match &c.focus {
        FocusField::Value(v) => FocusSetting::Fixed(*v),
        FocusField::Word(w) if w == "leave" => FocusSetting::Leave,
        FocusField::Word(_) => FocusSetting::Hold,
    };
    let config = CameraConfig {
        format,
        width: c.width,
        height: c.height,
        fps: (c.fps > 0).then_some(c.fps),
        controls: ControlSettings {
            focus,
            exposure,
            gain: if c.gain >= 0 {
                GainSetting::Fixed(c.gain)
            } else {
                GainSetting::Default
            },
            power_line_hz: c.power_line_hz,
        },
        latency: Duration::from_millis(c.latency_ms),
        ..CameraConfig::new(device)
    };
    let defaults = PairingConfig::default();
    let settle = match (exposure, c.settle_frames) {
        (ExposureSetting::Manual(_), _) => Settle::Off,
        (ExposureSetting::Auto, 0) => Settle::auto_exposure(),
        (ExposureSetting::Auto, n) => Settle::Frames(n),
    };
    let pairing = PairingConfig {
        max_skew: Duration::from_millis(c.max_skew_ms),
        frame_timeout: Duration::from_millis(c.timeout_ms),
        max_reopen_attempts: (c.replug_timeout_ms as f64 / defaults.reopen_delay.as_millis() as f64)
            .ceil()
            .max(1.0) as u32,
        settle,
        ..defaults
    };
    Ok((config, pairing))
}

/// Open the V4L2 cameras of a `[cameras]` section (two cameras, or a side-by-side module),
/// checking the identities it records.
pub fn open_v4l2_cameras(c: &CameraSection) -> Result<RigCameras> {
    let identity = |field: &str, value: &str| -> Result<_> {
        if value.is_empty() {
            return Ok(None);
        }
        identity_of(value)
            .map(Some)
            .with_context(|| format!("{field} {value:?}: expected serial:SERIAL or usb:PORT"))
    };
    if c.layout == "side-by-side" {
        let (mut config, pairing) = v4l2_settings(c, &c.device)?;
        config.identity = identity("cameras.left_identity", &c.left_identity)?;
        let cam = open_v4l2_side_by_side(&config, pairing)
            .with_context(|| format!("cameras: opening the side-by-side module {}", c.device))?;
        return Ok(RigCameras::V4l2SideBySide(Box::new(cam)));
    }
    let (mut left, pairing) = v4l2_settings(c, &c.left_device)?;
    let (mut right, _) = v4l2_settings(c, &c.right_device)?;
    left.identity = identity("cameras.left_identity", &c.left_identity)?;
    right.identity = identity("cameras.right_identity", &c.right_identity)?;
    let cam = open_v4l2_stereo(&left, &right, pairing)
        .with_context(|| format!("cameras: opening {} and {}", c.left_device, c.right_device))?;
    Ok(RigCameras::V4l2(Box::new(cam)))
}
