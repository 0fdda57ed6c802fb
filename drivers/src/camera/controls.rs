//! Manual exposure and gain through V4L2 controls, addressed by control id.
//!
//! UVC cameras expose `exposure_auto` (a menu; 1 = manual), `exposure_absolute` (in units of
//! 100 µs) and `gain` (device units). HIPS wants fixed exposure and gain so both cameras keep a
//! constant frame rate and brightness while samples are taken; `exposure_auto_priority` is
//! switched off where present so the camera may not lower its frame rate.

use std::time::Duration;

use v4l::control::{Control, Value};
use v4l::Device;

use super::hint_for_os_error;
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

/// The range of control `id`, `None` when the device has no such control (or it is disabled).
pub fn query_control(dev: &Device, id: u32) -> std::io::Result<Option<ControlRange>> {
    // SAFETY: an all-zero v4l2_query_ext_ctrl is a valid argument; the kernel fills it.
    let mut q: v4l::v4l_sys::v4l2_query_ext_ctrl = unsafe { std::mem::zeroed() };
    q.id = id;
    // SAFETY: `q` is a live, writable v4l2_query_ext_ctrl, the type VIDIOC_QUERY_EXT_CTRL takes.
    let r = unsafe {
        v4l::v4l2::ioctl(
            dev.handle().fd(),
            v4l::v4l2::vidioc::VIDIOC_QUERY_EXT_CTRL,
            &mut q as *mut _ as *mut std::os::raw::c_void,
        )
    };
    match r {
        Ok(()) if q.id == id && q.flags & FLAG_DISABLED == 0 => Ok(Some(ControlRange {
            min: q.minimum,
            max: q.maximum,
            step: q.step.max(1),
            default: q.default_value,
        })),
        Ok(()) => Ok(None),
        Err(e) if e.raw_os_error() == Some(libc::EINVAL) => Ok(None),
        Err(e) => Err(e),
    }
}

fn read_only(dev: &Device, id: u32) -> bool {
    // SAFETY: as in `query_control`.
    let mut q: v4l::v4l_sys::v4l2_query_ext_ctrl = unsafe { std::mem::zeroed() };
    q.id = id;
    // SAFETY: as in `query_control`.
    let r = unsafe {
        v4l::v4l2::ioctl(
            dev.handle().fd(),
            v4l::v4l2::vidioc::VIDIOC_QUERY_EXT_CTRL,
            &mut q as *mut _ as *mut std::os::raw::c_void,
        )
    };
    r.is_ok() && q.flags & FLAG_READ_ONLY != 0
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

fn missing(device: &str, control: &str, id: u32, hint: &str) -> DriverError {
    DriverError::CameraControlMissing {
        device: device.into(),
        control: control.into(),
        id,
        hint: hint.into(),
    }
}

fn set(dev: &Device, device: &str, control: &str, id: u32, value: i64) -> Result<(), DriverError> {
    dev.set_control(Control {
        id,
        value: Value::Integer(value),
    })
    .map_err(|e| DriverError::CameraIo {
        device: device.into(),
        what: format!("set {control} = {value}"),
        hint: hint_for_os_error(e.raw_os_error(), "set control"),
        os_error: e,
    })
}

fn get(dev: &Device, device: &str, control: &str, id: u32) -> Result<i64, DriverError> {
    match dev.control(id) {
        Ok(Control {
            value: Value::Integer(v),
            ..
        }) => Ok(v),
        Ok(Control {
            value: Value::Boolean(b),
            ..
        }) => Ok(b as i64),
        Ok(other) => Err(DriverError::CameraFormat {
            device: device.into(),
            what: format!("{control} has an unexpected value {:?}", other.value),
            hint: String::new(),
        }),
        Err(e) => Err(DriverError::CameraIo {
            device: device.into(),
            what: format!("read {control}"),
            hint: hint_for_os_error(e.raw_os_error(), "read control"),
            os_error: e,
        }),
    }
}

fn query(
    dev: &Device,
    device: &str,
    control: &str,
    id: u32,
) -> Result<Option<ControlRange>, DriverError> {
    query_control(dev, id).map_err(|e| DriverError::CameraIo {
        device: device.into(),
        what: format!("query control {control}"),
        hint: hint_for_os_error(e.raw_os_error(), "query control"),
        os_error: e,
    })
}

/// Switch to manual exposure and set the exposure time; returns the time the device reports
/// back (exposure_absolute is quantised to 100 µs).
pub fn set_manual_exposure(
    dev: &Device,
    device: &str,
    exposure: Duration,
) -> Result<Duration, DriverError> {
    let units = exposure_to_device_units(exposure)?;
    let hint = "This camera cannot fix its exposure through V4L2; leave --exposure-ms out \
                (auto exposure) and keep the lighting constant.";
    if query(dev, device, "exposure_auto", CID_EXPOSURE_AUTO)?.is_none() {
        return Err(missing(device, "exposure_auto", CID_EXPOSURE_AUTO, hint));
    }
    set(
        dev,
        device,
        "exposure_auto",
        CID_EXPOSURE_AUTO,
        EXPOSURE_MANUAL,
    )?;
    if query(
        dev,
        device,
        "exposure_auto_priority",
        CID_EXPOSURE_AUTO_PRIORITY,
    )?
    .is_some()
        && !read_only(dev, CID_EXPOSURE_AUTO_PRIORITY)
    {
        set(
            dev,
            device,
            "exposure_auto_priority",
            CID_EXPOSURE_AUTO_PRIORITY,
            0,
        )?;
    }
    let range = query(dev, device, "exposure_absolute", CID_EXPOSURE_ABSOLUTE)?
        .ok_or_else(|| missing(device, "exposure_absolute", CID_EXPOSURE_ABSOLUTE, hint))?;
    check_range(device, "exposure_absolute (100 µs units)", units, &range)?;
    set(
        dev,
        device,
        "exposure_absolute",
        CID_EXPOSURE_ABSOLUTE,
        units,
    )?;
    let back = get(dev, device, "exposure_absolute", CID_EXPOSURE_ABSOLUTE)?;
    Ok(exposure_from_device_units(back))
}

/// Set the analogue gain (device units); returns the value the device reports back.
pub fn set_gain(dev: &Device, device: &str, gain: i64) -> Result<i64, DriverError> {
    let range = query(dev, device, "gain", CID_GAIN)?.ok_or_else(|| {
        missing(
            device,
            "gain",
            CID_GAIN,
            "This camera has no gain control; leave --gain out.",
        )
    })?;
    check_range(device, "gain", gain, &range)?;
    set(dev, device, "gain", CID_GAIN, gain)?;
    get(dev, device, "gain", CID_GAIN)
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
