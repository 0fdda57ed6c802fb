//! Tests of rig validation (`validate.rs`): a refused value is named with its field, line or limit.

use super::super::parse;
use super::*;

#[test]
fn the_default_rig_is_valid() {
    assert!(validate(&Rig::default(), "default").is_ok());
}

#[test]
fn an_unknown_field_is_named_with_its_line() {
    let e = parse("[arm]\ndriver = \"mock\"\nbaudd = 3\n", "r.toml").unwrap_err();
    let s = e.to_string();
    assert!(
        s.contains("r.toml") && s.contains("baudd") && s.contains("line 3"),
        "{s}"
    );
}

#[test]
fn a_bad_value_names_field_value_and_allowed() {
    let e = parse("[hips]\nweight_policy = \"quadratic\"\n", "r.toml").unwrap_err();
    let s = e.to_string();
    assert!(
        s.contains("hips.weight_policy") && s.contains("quadratic"),
        "{s}"
    );
    assert!(s.contains("linear, constant, exponential"), "{s}");
    let e = parse("[hips]\npreplan = \"optimal\"\n", "r.toml").unwrap_err();
    let s = e.to_string();
    assert!(
        s.contains("hips.preplan") && s.contains("optimal") && s.contains("designed, spread"),
        "{s}"
    );
    assert!(parse("[hips]\npreplan = \"designed\"\n", "r.toml").is_ok());
}

#[test]
fn camera_layout_focus_and_identity_are_checked() {
    let err = |cams: &str| {
        parse(&format!("[cameras]\ndriver = \"v4l2\"\n{cams}"), "r.toml")
            .unwrap_err()
            .to_string()
    };
    let e = err("layout = \"side-by-side\"\n");
    assert!(e.contains("cameras.device"), "{e}");
    let e = err("layout = \"side-by-side\"\ndevice = \"/dev/video0\"\nwidth = 1281\n");
    assert!(e.contains("cameras.width") && e.contains("even"), "{e}");
    let e = err("left_device = \"/dev/video0\"\nright_device = \"/dev/video0\"\n");
    assert!(
        e.contains("cameras.right_device") && e.contains("side-by-side"),
        "{e}"
    );
    let e = err("focus = \"auto\"\n");
    assert!(
        e.contains("cameras.focus") && e.contains("hold, leave"),
        "{e}"
    );
    let e = err("left_identity = \"1-2\"\n");
    assert!(
        e.contains("cameras.left_identity") && e.contains("usb:PORT"),
        "{e}"
    );
    let e = err("left_identity = \"usb:1-2\"\nright_identity = \"usb:1-2\"\n");
    assert!(e.contains("cameras.right_identity"), "{e}");
    let e = err("power_line_hz = 55\n");
    assert!(e.contains("cameras.power_line_hz"), "{e}");
    let e = err("replug_timeout_ms = 2500\n");
    assert!(e.contains("cameras.replug_timeout_ms"), "{e}");
    let ok = parse(
        "[cameras]\ndriver = \"v4l2\"\nfocus = 35\nleft_identity = \"serial:AB12\"\n\
         right_identity = \"usb:1-3.2\"\npower_line_hz = 60\n",
        "r.toml",
    )
    .unwrap();
    assert_eq!(ok.cameras.focus, super::super::FocusField::Value(35));
    assert_eq!(
        super::super::identity_of(&ok.cameras.right_identity),
        Some(drivers::camera::ExpectedIdentity::UsbPort("1-3.2".into()))
    );
}

#[test]
fn nan_is_refused_with_the_place_named() {
    let e = parse("[hips]\napproach_distance_mm = nan\n", "r.toml").unwrap_err();
    assert!(e.to_string().contains("hips.approach_distance_mm"), "{e}");
}

#[test]
fn joint_limits_must_be_ordered_and_ids_unique() {
    let text =
        "[arm]\ndriver = \"dynamixel\"\n[[arm.joints]]\nid = 1\nmin_deg = 10\nmax_deg = -10\n";
    let e = parse(text, "r.toml").unwrap_err();
    assert!(e.to_string().contains("arm.joints[0].min_deg"), "{e}");
    let text = "[arm]\ndriver = \"dynamixel\"\n[[arm.joints]]\nid = 1\n[[arm.joints]]\nid = 1\n";
    let e = parse(text, "r.toml").unwrap_err();
    assert!(e.to_string().contains("arm.joints[1].id"), "{e}");
}

#[test]
fn a_profile_velocity_above_the_speed_limit_is_refused() {
    let text = "[arm]\nprofile_velocity_deg_s = 90.0\n[safety]\nmax_joint_speed_deg_s = 60.0\n";
    let e = parse(text, "r.toml").unwrap_err().to_string();
    assert!(
        e.contains("r.toml")
            && e.contains("arm.profile_velocity_deg_s")
            && e.contains("max_joint_speed_deg_s = 60"),
        "{e}"
    );
    let ok = "[arm]\nprofile_velocity_deg_s = 60.0\n[safety]\nmax_joint_speed_deg_s = 60.0\n";
    assert!(parse(ok, "r.toml").is_ok());
}

#[test]
fn caps_must_be_positive_and_within_safety() {
    let e = parse("[arm]\nprofile_velocity_deg_s = 0.0\n", "r.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("arm.profile_velocity_deg_s") && e.contains("above 0"),
        "{e}"
    );
    let e = parse("[arm]\nprofile_acceleration_deg_s2 = 0.0\n", "r.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("arm.profile_acceleration_deg_s2"), "{e}");
    let text =
        "[arm]\nprofile_acceleration_deg_s2 = 500.0\n[safety]\nmax_joint_accel_deg_s2 = 200.0\n";
    let e = parse(text, "r.toml").unwrap_err().to_string();
    assert!(
        e.contains("arm.profile_acceleration_deg_s2") && e.contains("max_joint_accel_deg_s2 = 200"),
        "{e}"
    );
    let e = parse("[safety]\nbus_watchdog_ms = 5\n", "r.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("safety.bus_watchdog_ms"), "{e}");
}

#[test]
fn a_real_arm_without_a_safety_table_is_refused() {
    let text = "[arm]\ndriver = \"dynamixel\"\n[[arm.joints]]\nid = 1\n";
    let e = parse(text, "r.toml").unwrap_err().to_string();
    assert!(
        e.contains("`safety`") && e.contains("[safety] table"),
        "{e}"
    );
    let with = format!("{text}[safety]\nmax_joint_speed_deg_s = 30.0\n");
    assert!(parse(&with, "r.toml").is_ok());
}

#[test]
fn dynamixel_profile_values_never_round_to_unlimited() {
    let text = "[arm]\ndriver = \"dynamixel\"\nprofile_acceleration_deg_s2 = 5.0\n[[arm.joints]]\nid = 1\n";
    let e = parse(text, "r.toml").unwrap_err().to_string();
    assert!(
        e.contains("arm.profile_acceleration_deg_s2") && e.contains("10.73"),
        "{e}"
    );
    let text =
        "[arm]\ndriver = \"dynamixel\"\nprofile_velocity_deg_s = 0.5\n[[arm.joints]]\nid = 1\n";
    let e = parse(text, "r.toml").unwrap_err().to_string();
    assert!(e.contains("arm.profile_velocity_deg_s"), "{e}");
}

#[test]
fn a_dynamixel_arm_needs_a_supported_baud() {
    let text = "[arm]\ndriver = \"dynamixel\"\nbaud = 12345\n[[arm.joints]]\nid = 1\n";
    let e = parse(text, "r.toml").unwrap_err();
    assert!(
        e.to_string().contains("arm.baud") && e.to_string().contains("1000000"),
        "{e}"
    );
}
