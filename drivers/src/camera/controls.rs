//! V4L2 controls addressed by id: their ids, ranges and units, and the [`ControlDevice`] trait
//! the calibration settings ([`super::calibration_controls`]) are written against.
//!
//! UVC cameras expose `exposure_auto` (a menu; 1 = manual, 3 = aperture priority, i.e. auto),
//! `exposure_absolute` (in units of 100 µs), `gain` (device units), `focus_auto` and
//! `focus_absolute` (device units), `white_balance_temperature_auto` and
//! `power_line_frequency` (a menu: 0 off, 1 50 Hz, 2 60 Hz).

use std::time::Duration;

use v4l::control::{Control, Value};
use v4l::Device;

use crate::DriverError;

/// V4L2 control id of `gain` (`V4L2_CID_GAIN`).
pub const CID_GAIN: u32 = 0x0098_0913;
/// V4L2 control id of `exposure_auto` (`V4L2_CID_EXPOSURE_AUTO`).
pub const CID_EXPOSURE_AUTO: u32 = 0x009a_0901;
/// V4L2 control id of `exposure_absolute` (`V4L2_CID_EXPOSURE_ABSOLUTE`, 100 µs units).
pub const CID_EXPOSURE_ABSOLUTE: u32 = 0x009a_0902;
/// V4L2 control id of `exposure_auto_priority` (`V4L2_CID_EXPOSURE_AUTO_PRIORITY`).
pub const CID_EXPOSURE_AUTO_PRIORITY: u32 = 0x009a_0903;
/// `exposure_auto` menu value for manual exposure (`V4L2_EXPOSURE_MANUAL`).
pub const EXPOSURE_MANUAL: i64 = 1;
/// `exposure_auto` menu value for automatic exposure (`V4L2_EXPOSURE_AUTO`).
pub const EXPOSURE_AUTO: i64 = 0;
/// `exposure_auto` menu value for aperture priority (`V4L2_EXPOSURE_APERTURE_PRIORITY`), the
/// automatic mode UVC cameras offer.
pub const EXPOSURE_APERTURE_PRIORITY: i64 = 3;
/// V4L2 control id of `focus_absolute` (`V4L2_CID_FOCUS_ABSOLUTE`, device units).
pub const CID_FOCUS_ABSOLUTE: u32 = 0x009a_090a;
/// V4L2 control id of `focus_auto` (`V4L2_CID_FOCUS_AUTO`, continuous autofocus).
pub const CID_FOCUS_AUTO: u32 = 0x009a_090c;
/// V4L2 control id of `white_balance_temperature_auto` (`V4L2_CID_AUTO_WHITE_BALANCE`).
pub const CID_AUTO_WHITE_BALANCE: u32 = 0x0098_090c;
/// V4L2 control id of `white_balance_temperature` (`V4L2_CID_WHITE_BALANCE_TEMPERATURE`, K).
pub const CID_WHITE_BALANCE_TEMPERATURE: u32 = 0x0098_091a;
/// V4L2 control id of `power_line_frequency` (`V4L2_CID_POWER_LINE_FREQUENCY`, a menu).
pub const CID_POWER_LINE_FREQUENCY: u32 = 0x0098_0918;
/// V4L2 control id of `gain_automatic` (`V4L2_CID_AUTOGAIN`).
pub const CID_AUTOGAIN: u32 = 0x0098_0912;

/// `V4L2_CTRL_FLAG_DISABLED`.
const FLAG_DISABLED: u32 = 0x0001;
/// `V4L2_CTRL_FLAG_READ_ONLY`.
const FLAG_READ_ONLY: u32 = 0x0004;

/// The range of one integer control as the device reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControlRange {
    /// Smallest value.
    pub min: i64,
    /// Largest value.
    pub max: i64,
    /// Step between values (≥ 1).
    pub step: u64,
    /// The device's default.
    pub default: i64,
}

/// `exposure_absolute` value (100 µs units) for an exposure time; refuses zero.
pub fn exposure_to_device_units(exposure: Duration) -> Result<i64, DriverError> {
    let units = (exposure.as_secs_f64() * 1e4).round();
    if units < 1.0 || units > i32::MAX as f64 {
        return Err(DriverError::CameraSetting {
            setting: "exposure".into(),
            what: format!(
                "{:.3} ms is outside 0.1 ms ..= 214748 s (exposure_absolute counts 100 µs)",
                exposure.as_secs_f64() * 1e3
            ),
        });
    }
    Ok(units as i64)
}

/// The exposure time of an `exposure_absolute` value (100 µs units).
pub fn exposure_from_device_units(units: i64) -> Duration {
    Duration::from_micros(units.max(0) as u64 * 100)
}

/// One control as the device describes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControlInfo {
    /// Its range and default.
    pub range: ControlRange,
    /// Whether it can only be read (`V4L2_CTRL_FLAG_READ_ONLY`).
    pub read_only: bool,
}

/// The controls of one camera, addressed by V4L2 control id. Implemented for a V4L2 device
/// ([`V4l2Controls`]) and by the scripted devices of the tests, so the settings logic of
/// [`super::calibration_controls`] is tested without a camera.
pub trait ControlDevice {
    /// The control `id`, `None` when the device has no such control (or it is disabled).
    fn query(&self, id: u32) -> std::io::Result<Option<ControlInfo>>;
    /// The present value of control `id`.
    fn get(&self, id: u32) -> std::io::Result<i64>;
    /// Set control `id` to `value`.
    fn set(&mut self, id: u32, value: i64) -> std::io::Result<()>;
}

/// A V4L2 device's controls.
pub struct V4l2Controls<'a>(pub &'a Device);

impl ControlDevice for V4l2Controls<'_> {
    fn query(&self, id: u32) -> std::io::Result<Option<ControlInfo>> {
        // SAFETY: an all-zero v4l2_query_ext_ctrl is a valid argument; the kernel fills it.
        let mut q: v4l::v4l_sys::v4l2_query_ext_ctrl = unsafe { std::mem::zeroed() };
        q.id = id;
        // SAFETY: `q` is a live, writable v4l2_query_ext_ctrl, the type VIDIOC_QUERY_EXT_CTRL takes.
        let r = unsafe {
            v4l::v4l2::ioctl(
                self.0.handle().fd(),
                v4l::v4l2::vidioc::VIDIOC_QUERY_EXT_CTRL,
                &mut q as *mut _ as *mut std::os::raw::c_void,
            )
        };
        match r {
            Ok(()) if q.id == id && q.flags & FLAG_DISABLED == 0 => Ok(Some(ControlInfo {
                range: ControlRange {
                    min: q.minimum,
                    max: q.maximum,
                    step: q.step.max(1),
                    default: q.default_value,
                },
                read_only: q.flags & FLAG_READ_ONLY != 0,
            })),
            Ok(()) => Ok(None),
            Err(e) if e.raw_os_error() == Some(libc::EINVAL) => Ok(None),
            Err(e) => Err(e),
        }
    }

    fn get(&self, id: u32) -> std::io::Result<i64> {
        match self.0.control(id)?.value {
            Value::Integer(v) => Ok(v),
            Value::Boolean(b) => Ok(i64::from(b)),
            other => Err(std::io::Error::other(format!(
                "unexpected control value {other:?}"
            ))),
        }
    }

    fn set(&mut self, id: u32, value: i64) -> std::io::Result<()> {
        self.0.set_control(Control {
            id,
            value: Value::Integer(value),
        })
    }
}

/// Check `value` against a control's range, naming the control on failure.
pub fn check_range(
    device: &str,
    control: &str,
    value: i64,
    range: &ControlRange,
) -> Result<(), DriverError> {
    if value < range.min || value > range.max {
        return Err(DriverError::CameraControlRange {
            device: device.into(),
            control: control.into(),
            value,
            min: range.min,
            max: range.max,
        });
    }
    Ok(())
}

pub(super) fn missing(device: &str, control: &str, id: u32, hint: &str) -> DriverError {
    DriverError::CameraControlMissing {
        device: device.into(),
        control: control.into(),
        id,
        hint: hint.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exposure_units_are_100_microseconds() {
        assert_eq!(
            exposure_to_device_units(Duration::from_millis(10)).unwrap(),
            100
        );
        assert_eq!(
            exposure_to_device_units(Duration::from_micros(160)).unwrap(),
            2
        );
        assert_eq!(exposure_from_device_units(100), Duration::from_millis(10));
        assert!(exposure_to_device_units(Duration::from_micros(20)).is_err());
        assert!(exposure_to_device_units(Duration::ZERO).is_err());
    }

    #[test]
    fn out_of_range_values_name_the_control_and_range() {
        let r = ControlRange {
            min: 3,
            max: 2047,
            step: 1,
            default: 250,
        };
        assert!(check_range("/dev/video0", "exposure_absolute", 250, &r).is_ok());
        let e = check_range("/dev/video0", "exposure_absolute", 5000, &r)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("/dev/video0") && e.contains("exposure_absolute"),
            "{e}"
        );
        assert!(e.contains("3..=2047") && e.contains("5000"), "{e}");
    }

    #[test]
    fn missing_control_message_has_id_and_hint() {
        let e = missing("/dev/video2", "gain", CID_GAIN, "leave --gain out").to_string();
        assert!(
            e.contains("no `gain` control") && e.contains("0x00980913"),
            "{e}"
        );
        assert!(e.contains("leave --gain out"), "{e}");
    }
}
