//! The camera controls a calibration needs, applied when a camera is opened and read back.
//!
//! A fitted camera model holds only while the lens and the imaging stay as they were, so
//! [`apply_calibration_controls`]:
//!
//! * turns **autofocus** off and fixes the focus to the rig's value or to the value the camera
//!   holds at open ([`FocusSetting::Hold`]); a camera whose focus cannot be locked is refused
//!   ([`DriverError::FocusNotLocked`]) unless the rig says `focus = "leave"`. A camera without
//!   focus controls has a fixed-focus lens ([`FocusState::FixedLens`]);
//! * turns **auto white balance** off (and records the temperature it holds);
//! * sets the **power-line frequency** the rig gives (anti-flicker);
//! * sets **exposure** as the rig says: a manual time, or auto — which is *set* (aperture
//!   priority, or plain auto where that is all the camera offers), not merely left, so a
//!   previous run's manual exposure does not survive. `exposure_auto_priority` is switched off
//!   either way so the camera keeps its frame rate;
//! * sets **gain** as the rig says, or restores automatic gain (or the device's default gain).
//!
//! Every control it touches is read back into the [`ControlReport`], which goes into the run's
//! record (`hips camera capture`'s `capture.json`, a calibration's `cameras.json`).

use std::time::Duration;

use serde::{Deserialize, Serialize};

use super::controls::*;
use super::hint_for_os_error;
use crate::DriverError;

/// What to do with the focus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum FocusSetting {
    /// Autofocus off, the focus kept where the camera holds it at open (the default).
    #[default]
    Hold,
    /// Autofocus off, focus set to this value (device units, `focus_absolute`).
    Fixed(i64),
    /// Leave autofocus and focus as they are (no lock; a refocus spoils the models).
    Leave,
}

/// What to do with the exposure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum ExposureSetting {
    /// Automatic exposure, explicitly switched on (the default).
    #[default]
    Auto,
    /// Manual exposure of this time (quantised to the 100 µs of `exposure_absolute`).
    Manual(Duration),
}

/// What to do with the gain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum GainSetting {
    /// Automatic gain where the camera has it, else the device's default gain (restored).
    #[default]
    Default,
    /// This gain, in the device's units (automatic gain off).
    Fixed(i64),
}

/// The control settings of one camera for a calibration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ControlSettings {
    /// Focus.
    pub focus: FocusSetting,
    /// Exposure.
    pub exposure: ExposureSetting,
    /// Gain.
    pub gain: GainSetting,
    /// Mains frequency for anti-flicker (0 = off, 50, 60); `None` leaves the control.
    pub power_line_hz: Option<u32>,
}

/// The focus after the controls were applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FocusState {
    /// Autofocus off; the focus value (device units) when the camera reports one.
    Locked(Option<i64>),
    /// No focus controls: a fixed-focus lens.
    FixedLens,
    /// Left as it was (`focus = "leave"`); autofocus may refocus between samples.
    Unlocked,
}

impl FocusState {
    /// The focus value to record with each sample: `Some` only for a locked focus with a value.
    pub fn value(&self) -> Option<i64> {
        match self {
            FocusState::Locked(v) => *v,
            _ => None,
        }
    }
}

/// One control as set and read back.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ControlRecord {
    /// V4L2 name, e.g. `focus_absolute`.
    pub name: String,
    /// V4L2 control id.
    pub id: u32,
    /// The value written, `None` when it was only read.
    pub set: Option<i64>,
    /// The value read back afterwards.
    pub read: i64,
}

/// What [`apply_calibration_controls`] did.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct ControlReport {
    /// Every control set or read, in order.
    pub controls: Vec<ControlRecord>,
    /// The focus after it.
    pub focus: Option<FocusState>,
    /// Whether exposure is automatic (then wait for it to settle before the first sample).
    pub auto_exposure: bool,
    /// The manual exposure as read back.
    pub exposure: Option<Duration>,
    /// The gain as read back (device units), when the camera has a gain control.
    pub gain: Option<i64>,
    /// Things that could not be done but do not stop a calibration (no white-balance control).
    pub warnings: Vec<String>,
}

impl ControlReport {
    /// The value read back of control `id`, if it was touched.
    pub fn read(&self, id: u32) -> Option<i64> {
        self.controls
            .iter()
            .rev()
            .find(|c| c.id == id)
            .map(|c| c.read)
    }
}

struct Ctl<'a, D: ControlDevice + ?Sized> {
    dev: &'a mut D,
    device: &'a str,
    report: ControlReport,
}

impl<D: ControlDevice + ?Sized> Ctl<'_, D> {
    fn io(&self, what: String, e: std::io::Error) -> DriverError {
        DriverError::CameraIo {
            device: self.device.into(),
            hint: hint_for_os_error(e.raw_os_error(), "set control"),
            what,
            os_error: e,
        }
    }

    fn query(&self, name: &str, id: u32) -> Result<Option<ControlInfo>, DriverError> {
        self.dev
            .query(id)
            .map_err(|e| self.io(format!("query control {name}"), e))
    }

    /// A control that exists and can be written.
    fn writable(&self, name: &str, id: u32) -> Result<Option<ControlInfo>, DriverError> {
        Ok(self.query(name, id)?.filter(|c| !c.read_only))
    }

    fn read(&mut self, name: &str, id: u32) -> Result<i64, DriverError> {
        let v = self
            .dev
            .get(id)
            .map_err(|e| self.io(format!("read {name}"), e))?;
        self.report.controls.push(ControlRecord {
            name: name.into(),
            id,
            set: None,
            read: v,
        });
        Ok(v)
    }

    /// Set and read back; returns the value read back.
    fn set(&mut self, name: &str, id: u32, value: i64) -> Result<i64, DriverError> {
        self.try_set(name, id, value)
            .map_err(|e| self.io(format!("set {name} = {value}"), e))?;
        let read = self
            .dev
            .get(id)
            .map_err(|e| self.io(format!("read {name}"), e))?;
        self.report.controls.push(ControlRecord {
            name: name.into(),
            id,
            set: Some(value),
            read,
        });
        Ok(read)
    }

    fn try_set(&mut self, _name: &str, id: u32, value: i64) -> std::io::Result<()> {
        self.dev.set(id, value)
    }

    fn focus(&mut self, setting: FocusSetting) -> Result<FocusState, DriverError> {
        let auto = self.query("focus_auto", CID_FOCUS_AUTO)?;
        let abs = self.query("focus_absolute", CID_FOCUS_ABSOLUTE)?;
        if setting == FocusSetting::Leave {
            if auto.is_some() {
                self.read("focus_auto", CID_FOCUS_AUTO)?;
            }
            if abs.is_some() {
                self.read("focus_absolute", CID_FOCUS_ABSOLUTE)?;
            }
            return Ok(if auto.is_none() && abs.is_none() {
                FocusState::FixedLens
            } else {
                FocusState::Unlocked
            });
        }
        if auto.is_none() && abs.is_none() {
            if let FocusSetting::Fixed(v) = setting {
                return Err(missing(
                    self.device,
                    "focus_absolute",
                    CID_FOCUS_ABSOLUTE,
                    &format!(
                        "The rig sets focus = {v}, but this camera has no focus control (a \
                         fixed-focus lens): remove `focus` from the rig."
                    ),
                ));
            }
            return Ok(FocusState::FixedLens);
        }
        let not_locked = |what: String| DriverError::FocusNotLocked {
            device: self.device.into(),
            what,
            hint: "A refocus between samples changes the lens and every fitted model. Use \
                   another camera, or set `focus = \"leave\"` in the rig's [cameras] to \
                   calibrate anyway."
                .into(),
        };
        // The value the camera holds now (its autofocus position, or the last fixed value).
        let held = match abs {
            Some(_) => Some(self.read("focus_absolute", CID_FOCUS_ABSOLUTE)?),
            None => None,
        };
        if let Some(info) = auto {
            if info.read_only {
                return Err(not_locked("focus_auto is read-only".into()));
            }
            let back = self.set("focus_auto", CID_FOCUS_AUTO, 0)?;
            if back != 0 {
                return Err(not_locked(format!(
                    "focus_auto reads {back} after it was set to 0 (autofocus stays on)"
                )));
            }
        }
        let Some(info) = abs else {
            if let FocusSetting::Fixed(v) = setting {
                return Err(missing(
                    self.device,
                    "focus_absolute",
                    CID_FOCUS_ABSOLUTE,
                    &format!(
                        "The rig sets focus = {v}, but this camera can only switch autofocus \
                         off: remove `focus` from the rig to hold its present focus."
                    ),
                ));
            }
            return Ok(FocusState::Locked(None));
        };
        let target = match setting {
            FocusSetting::Fixed(v) => {
                check_range(self.device, "focus_absolute", v, &info.range)?;
                v
            }
            _ => held.unwrap_or(info.range.default),
        };
        if info.read_only {
            return Err(not_locked("focus_absolute is read-only".into()));
        }
        let back = self.set("focus_absolute", CID_FOCUS_ABSOLUTE, target)?;
        if back.abs_diff(target) > info.range.step.saturating_sub(1) {
            return Err(not_locked(format!(
                "focus_absolute reads {back} after it was set to {target}"
            )));
        }
        Ok(FocusState::Locked(Some(back)))
    }

    fn white_balance(&mut self) -> Result<(), DriverError> {
        match self.writable("white_balance_temperature_auto", CID_AUTO_WHITE_BALANCE)? {
            Some(_) => {
                let back = self.set("white_balance_temperature_auto", CID_AUTO_WHITE_BALANCE, 0)?;
                if back != 0 {
                    self.report.warnings.push(format!(
                        "auto white balance stays on (white_balance_temperature_auto reads \
                         {back}); keep the lighting constant"
                    ));
                }
            }
            None => {
                if self
                    .query("white_balance_temperature_auto", CID_AUTO_WHITE_BALANCE)?
                    .is_some()
                {
                    self.report.warnings.push(
                        "white_balance_temperature_auto is read-only: auto white balance \
                         cannot be switched off"
                            .into(),
                    );
                }
            }
        }
        if self
            .query("white_balance_temperature", CID_WHITE_BALANCE_TEMPERATURE)?
            .is_some()
        {
            self.read("white_balance_temperature", CID_WHITE_BALANCE_TEMPERATURE)?;
        }
        Ok(())
    }

    fn power_line(&mut self, hz: Option<u32>) -> Result<(), DriverError> {
        let Some(hz) = hz else { return Ok(()) };
        let value = match hz {
            0 => 0,
            50 => 1,
            60 => 2,
            other => {
                return Err(DriverError::CameraSetting {
                    setting: "power_line_hz".into(),
                    what: format!("{other} is not 0 (off), 50 or 60"),
                })
            }
        };
        let Some(info) = self.writable("power_line_frequency", CID_POWER_LINE_FREQUENCY)? else {
            self.report.warnings.push(format!(
                "no writable power_line_frequency control: {hz} Hz anti-flicker not set"
            ));
            return Ok(());
        };
        check_range(
            self.device,
            "power_line_frequency (0 off, 1 50 Hz, 2 60 Hz)",
            value,
            &info.range,
        )?;
        self.set("power_line_frequency", CID_POWER_LINE_FREQUENCY, value)?;
        Ok(())
    }

    fn exposure(&mut self, setting: ExposureSetting) -> Result<(), DriverError> {
        let auto = self.writable("exposure_auto", CID_EXPOSURE_AUTO)?;
        match setting {
            ExposureSetting::Manual(t) => {
                let units = exposure_to_device_units(t)?;
                let hint = "This camera cannot fix its exposure through V4L2; use auto \
                            exposure and keep the lighting constant.";
                if auto.is_none() {
                    return Err(missing(
                        self.device,
                        "exposure_auto",
                        CID_EXPOSURE_AUTO,
                        hint,
                    ));
                }
                self.set("exposure_auto", CID_EXPOSURE_AUTO, EXPOSURE_MANUAL)?;
                self.no_priority()?;
                let range = self
                    .query("exposure_absolute", CID_EXPOSURE_ABSOLUTE)?
                    .ok_or_else(|| {
                        missing(
                            self.device,
                            "exposure_absolute",
                            CID_EXPOSURE_ABSOLUTE,
                            hint,
                        )
                    })?
                    .range;
                check_range(
                    self.device,
                    "exposure_absolute (100 µs units)",
                    units,
                    &range,
                )?;
                let back = self.set("exposure_absolute", CID_EXPOSURE_ABSOLUTE, units)?;
                self.report.exposure = Some(exposure_from_device_units(back));
            }
            ExposureSetting::Auto => {
                let Some(info) = auto else {
                    self.report.warnings.push(
                        "no writable exposure_auto control: exposure is as the camera has it"
                            .into(),
                    );
                    self.report.auto_exposure = true;
                    return Ok(());
                };
                // UVC cameras offer aperture priority as their auto mode; others plain auto.
                let mut back = None;
                for mode in [EXPOSURE_APERTURE_PRIORITY, EXPOSURE_AUTO] {
                    if mode < info.range.min || mode > info.range.max {
                        continue;
                    }
                    if self
                        .try_set("exposure_auto", CID_EXPOSURE_AUTO, mode)
                        .is_ok()
                    {
                        let read = self
                            .dev
                            .get(CID_EXPOSURE_AUTO)
                            .map_err(|e| self.io("read exposure_auto".into(), e))?;
                        self.report.controls.push(ControlRecord {
                            name: "exposure_auto".into(),
                            id: CID_EXPOSURE_AUTO,
                            set: Some(mode),
                            read,
                        });
                        if read != EXPOSURE_MANUAL {
                            back = Some(read);
                            break;
                        }
                    }
                }
                if back.is_none() {
                    return Err(DriverError::CameraSetting {
                        setting: "exposure".into(),
                        what: format!(
                            "{}: auto exposure cannot be switched on (exposure_auto stays \
                             manual); set a manual exposure in the rig",
                            self.device
                        ),
                    });
                }
                self.no_priority()?;
                self.report.auto_exposure = true;
            }
        }
        Ok(())
    }

    /// `exposure_auto_priority` off: the camera may not lower its frame rate.
    fn no_priority(&mut self) -> Result<(), DriverError> {
        if self
            .writable("exposure_auto_priority", CID_EXPOSURE_AUTO_PRIORITY)?
            .is_some()
        {
            self.set("exposure_auto_priority", CID_EXPOSURE_AUTO_PRIORITY, 0)?;
        }
        Ok(())
    }

    fn gain(&mut self, setting: GainSetting) -> Result<(), DriverError> {
        let autogain = self.writable("gain_automatic", CID_AUTOGAIN)?;
        let gain = self.query("gain", CID_GAIN)?;
        match setting {
            GainSetting::Fixed(g) => {
                let info = gain.ok_or_else(|| {
                    missing(
                        self.device,
                        "gain",
                        CID_GAIN,
                        "This camera has no gain control; leave the gain out.",
                    )
                })?;
                check_range(self.device, "gain", g, &info.range)?;
                if autogain.is_some() {
                    self.set("gain_automatic", CID_AUTOGAIN, 0)?;
                }
                self.report.gain = Some(self.set("gain", CID_GAIN, g)?);
            }
            GainSetting::Default => {
                if autogain.is_some() {
                    self.set("gain_automatic", CID_AUTOGAIN, 1)?;
                    if gain.is_some() {
                        self.report.gain = Some(self.read("gain", CID_GAIN)?);
                    }
                } else if let Some(info) = gain.filter(|g| !g.read_only) {
                    self.report.gain = Some(self.set("gain", CID_GAIN, info.range.default)?);
                }
            }
        }
        Ok(())
    }
}

/// Apply `settings` to a camera's controls and read every touched control back. `device`
/// names the camera in errors. Fails when the focus cannot be locked (unless
/// [`FocusSetting::Leave`]), when a requested value is out of the control's range, or when a
/// requested control is missing; missing white balance or power-line controls are warnings.
pub fn apply_calibration_controls<D: ControlDevice + ?Sized>(
    dev: &mut D,
    device: &str,
    settings: &ControlSettings,
) -> Result<ControlReport, DriverError> {
    let mut c = Ctl {
        dev,
        device,
        report: ControlReport::default(),
    };
    let focus = c.focus(settings.focus)?;
    c.report.focus = Some(focus);
    c.white_balance()?;
    c.power_line(settings.power_line_hz)?;
    c.exposure(settings.exposure)?;
    c.gain(settings.gain)?;
    if c.query("exposure_absolute", CID_EXPOSURE_ABSOLUTE)?
        .is_some()
        && settings.exposure == ExposureSetting::Auto
    {
        c.read("exposure_absolute", CID_EXPOSURE_ABSOLUTE)?;
    }
    for w in &c.report.warnings {
        tracing::warn!("camera {device}: {w}");
    }
    Ok(c.report)
}

#[cfg(test)]
#[path = "calibration_controls_tests.rs"]
mod tests;
