//! Tests of the calibration controls on scripted cameras: a C920-like autofocus webcam, a
//! fixed-focus board camera, a camera whose autofocus will not switch off, one left in
//! manual exposure by a previous run.

use std::time::Duration;

use super::super::scripted_controls::ScriptedControls;
use super::*;

/// Controls of a C920-like webcam: continuous autofocus at 30, auto white balance, 60 Hz,
/// exposure left manual at 250 (25 ms) by a previous run, gain 100 (default 0), no autogain.
fn c920() -> ScriptedControls {
    ScriptedControls::default()
        .with(CID_FOCUS_AUTO, 0, 1, 1, 1)
        .with(CID_FOCUS_ABSOLUTE, 0, 250, 0, 30)
        .with(CID_AUTO_WHITE_BALANCE, 0, 1, 1, 1)
        .with(CID_WHITE_BALANCE_TEMPERATURE, 2000, 6500, 4000, 4600)
        .with(CID_POWER_LINE_FREQUENCY, 0, 2, 2, 2)
        .with(CID_EXPOSURE_AUTO, 0, 3, 3, EXPOSURE_MANUAL)
        .refusing(CID_EXPOSURE_AUTO, EXPOSURE_AUTO)
        .refusing(CID_EXPOSURE_AUTO, 2)
        .with(CID_EXPOSURE_ABSOLUTE, 3, 2047, 250, 250)
        .with(CID_EXPOSURE_AUTO_PRIORITY, 0, 1, 0, 1)
        .with(CID_GAIN, 0, 255, 0, 100)
}

fn apply(dev: &mut ScriptedControls, s: ControlSettings) -> Result<ControlReport, DriverError> {
    apply_calibration_controls(dev, "/dev/video0", &s)
}

#[test]
fn autofocus_is_switched_off_and_the_held_focus_kept() {
    let mut dev = c920();
    let r = apply(&mut dev, ControlSettings::default()).unwrap();
    assert_eq!(dev.value(CID_FOCUS_AUTO), Some(0));
    assert_eq!(dev.value(CID_FOCUS_ABSOLUTE), Some(30));
    assert_eq!(r.focus, Some(FocusState::Locked(Some(30))));
    assert_eq!(r.focus.unwrap().value(), Some(30));
    // Autofocus goes off before the focus is written (else the camera moves it again).
    let auto_off = dev.writes.iter().position(|w| *w == (CID_FOCUS_AUTO, 0));
    let fixed = dev.writes.iter().position(|w| w.0 == CID_FOCUS_ABSOLUTE);
    assert!(auto_off.unwrap() < fixed.unwrap(), "{:?}", dev.writes);
}

#[test]
fn a_rig_focus_value_is_set_and_read_back_and_checked_against_the_range() {
    let mut dev = c920();
    let s = ControlSettings {
        focus: FocusSetting::Fixed(45),
        ..ControlSettings::default()
    };
    let r = apply(&mut dev, s).unwrap();
    assert_eq!(r.focus, Some(FocusState::Locked(Some(45))));
    assert_eq!(r.read(CID_FOCUS_ABSOLUTE), Some(45));
    let e = apply(
        &mut c920(),
        ControlSettings {
            focus: FocusSetting::Fixed(400),
            ..s
        },
    )
    .unwrap_err();
    assert!(
        matches!(
            e,
            DriverError::CameraControlRange {
                value: 400,
                max: 250,
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn a_camera_that_cannot_lock_focus_is_refused_naming_it() {
    let mut dev = c920().ignoring(CID_FOCUS_AUTO);
    let e = apply(&mut dev, ControlSettings::default()).unwrap_err();
    assert!(matches!(e, DriverError::FocusNotLocked { .. }), "{e}");
    let s = e.to_string();
    assert!(
        s.contains("/dev/video0") && s.contains("focus_auto reads 1"),
        "{s}"
    );
    assert!(s.contains("focus = \"leave\""), "{s}");
    // A focus that drifts off the written value is refused too.
    let mut dev = c920().ignoring(CID_FOCUS_ABSOLUTE);
    let s = ControlSettings {
        focus: FocusSetting::Fixed(80),
        ..ControlSettings::default()
    };
    let e = apply(&mut dev, s).unwrap_err().to_string();
    assert!(e.contains("reads 30 after it was set to 80"), "{e}");
    // With focus = "leave" the same camera opens, reported unlocked.
    let mut dev = c920().ignoring(CID_FOCUS_AUTO);
    let s = ControlSettings {
        focus: FocusSetting::Leave,
        ..ControlSettings::default()
    };
    let r = apply(&mut dev, s).unwrap();
    assert_eq!(r.focus, Some(FocusState::Unlocked));
    assert_eq!(r.focus.unwrap().value(), None);
}

#[test]
fn a_camera_without_focus_controls_is_a_fixed_lens() {
    let mut dev = ScriptedControls::default()
        .with(CID_EXPOSURE_AUTO, 0, 3, 3, 3)
        .with(CID_EXPOSURE_ABSOLUTE, 1, 5000, 156, 156);
    let r = apply(&mut dev, ControlSettings::default()).unwrap();
    assert_eq!(r.focus, Some(FocusState::FixedLens));
    // No white-balance control: a warning, not an error.
    assert!(r.warnings.is_empty(), "{:?}", r.warnings);
    let s = ControlSettings {
        focus: FocusSetting::Fixed(10),
        ..ControlSettings::default()
    };
    let e = apply(&mut dev, s).unwrap_err().to_string();
    assert!(e.contains("fixed-focus lens"), "{e}");
}

#[test]
fn white_balance_goes_off_and_power_line_is_set() {
    let mut dev = c920();
    let s = ControlSettings {
        power_line_hz: Some(50),
        ..ControlSettings::default()
    };
    let r = apply(&mut dev, s).unwrap();
    assert_eq!(dev.value(CID_AUTO_WHITE_BALANCE), Some(0));
    assert_eq!(r.read(CID_WHITE_BALANCE_TEMPERATURE), Some(4600));
    assert_eq!(dev.value(CID_POWER_LINE_FREQUENCY), Some(1));
    assert_eq!(r.read(CID_POWER_LINE_FREQUENCY), Some(1));
    let bad = ControlSettings {
        power_line_hz: Some(55),
        ..s
    };
    assert!(apply(&mut c920(), bad)
        .unwrap_err()
        .to_string()
        .contains("55"));
    // Without the control it is a warning.
    let mut plain = ScriptedControls::default();
    let r = apply(&mut plain, s).unwrap();
    assert!(r
        .warnings
        .iter()
        .any(|w| w.contains("power_line_frequency")));
}

#[test]
fn auto_exposure_is_switched_back_on_not_left_manual() {
    let mut dev = c920();
    let r = apply(&mut dev, ControlSettings::default()).unwrap();
    // The previous run left it manual; auto (aperture priority on UVC) is restored.
    assert_eq!(
        dev.value(CID_EXPOSURE_AUTO),
        Some(EXPOSURE_APERTURE_PRIORITY)
    );
    assert_eq!(dev.value(CID_EXPOSURE_AUTO_PRIORITY), Some(0));
    assert!(r.auto_exposure);
    assert_eq!(r.read(CID_EXPOSURE_ABSOLUTE), Some(250));
    // A camera that has plain auto but not aperture priority.
    let mut other = c920()
        .with(CID_EXPOSURE_AUTO, 0, 3, 0, EXPOSURE_MANUAL)
        .refusing(CID_EXPOSURE_AUTO, EXPOSURE_APERTURE_PRIORITY);
    apply(&mut other, ControlSettings::default()).unwrap();
    assert_eq!(other.value(CID_EXPOSURE_AUTO), Some(EXPOSURE_AUTO));
    // One that stays manual whatever is written is an error, not a silent manual exposure.
    let mut stuck = c920().ignoring(CID_EXPOSURE_AUTO);
    let e = apply(&mut stuck, ControlSettings::default()).unwrap_err();
    assert!(
        e.to_string()
            .contains("auto exposure cannot be switched on"),
        "{e}"
    );
}

#[test]
fn manual_exposure_and_gain_are_set_and_read_back() {
    let mut dev = c920().with(CID_AUTOGAIN, 0, 1, 1, 1);
    let s = ControlSettings {
        exposure: ExposureSetting::Manual(Duration::from_millis(8)),
        gain: GainSetting::Fixed(40),
        ..ControlSettings::default()
    };
    let r = apply(&mut dev, s).unwrap();
    assert_eq!(dev.value(CID_EXPOSURE_AUTO), Some(EXPOSURE_MANUAL));
    assert_eq!(dev.value(CID_EXPOSURE_ABSOLUTE), Some(80));
    assert_eq!(r.exposure, Some(Duration::from_millis(8)));
    assert!(!r.auto_exposure);
    assert_eq!(dev.value(CID_AUTOGAIN), Some(0));
    assert_eq!(r.gain, Some(40));
    let e = apply(
        &mut c920(),
        ControlSettings {
            exposure: ExposureSetting::Manual(Duration::from_secs(1)),
            ..s
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("exposure_absolute") && e.contains("3..=2047"),
        "{e}"
    );
}

#[test]
fn default_gain_is_restored_not_left_from_the_last_run() {
    let mut dev = c920();
    let r = apply(&mut dev, ControlSettings::default()).unwrap();
    assert_eq!(dev.value(CID_GAIN), Some(0), "the device default");
    assert_eq!(r.gain, Some(0));
    let mut auto = c920().with(CID_AUTOGAIN, 0, 1, 1, 0);
    apply(&mut auto, ControlSettings::default()).unwrap();
    assert_eq!(auto.value(CID_AUTOGAIN), Some(1));
    assert_eq!(auto.value(CID_GAIN), Some(100), "auto gain owns the gain");
}

#[test]
fn every_touched_control_is_in_the_report_with_its_read_back_value() {
    let mut dev = c920();
    let s = ControlSettings {
        power_line_hz: Some(60),
        ..ControlSettings::default()
    };
    let r = apply(&mut dev, s).unwrap();
    for (id, _) in &dev.writes {
        let rec = r.controls.iter().rev().find(|c| c.id == *id).unwrap();
        assert_eq!(Some(rec.read), dev.value(*id), "{}", rec.name);
    }
    let json = serde_json::to_string(&r).unwrap();
    assert!(json.contains("focus_absolute") && json.contains("power_line_frequency"));
    let back: ControlReport = serde_json::from_str(&json).unwrap();
    assert_eq!(back, r);
}
