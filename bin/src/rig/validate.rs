//! Checks of a parsed rig file: every value in range, named when it is not.

use super::{ArmDriver, CameraDriver, Rig};

/// A rig file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Read {
        /// The rig file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// TOML syntax, an unknown field, or a value of the wrong type (the message names the
    /// line, column and field).
    #[error("{path}: {message}")]
    Syntax {
        /// The rig file.
        path: String,
        /// The parser's message, with line and column.
        message: String,
    },
    /// A value out of its allowed range.
    #[error("{path}: field `{field}` = {value}: {allowed}")]
    Value {
        /// The rig file.
        path: String,
        /// The dotted field name, e.g. `arm.joints[2].min_deg`.
        field: String,
        /// The value found.
        value: String,
        /// What is allowed.
        allowed: String,
    },
}

struct Checker<'a> {
    path: &'a str,
}

impl Checker<'_> {
    fn err(&self, field: &str, value: impl ToString, allowed: &str) -> RigError {
        RigError::Value {
            path: self.path.to_string(),
            field: field.to_string(),
            value: value.to_string(),
            allowed: allowed.to_string(),
        }
    }

    fn finite(&self, field: &str, v: f64) -> Result<(), RigError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(self.err(field, v, "must be a finite number"))
        }
    }

    fn range(&self, field: &str, v: f64, lo: f64, hi: f64) -> Result<(), RigError> {
        self.finite(field, v)?;
        if v < lo || v > hi {
            return Err(self.err(field, v, &format!("allowed range is {lo} to {hi}")));
        }
        Ok(())
    }

    fn positive(&self, field: &str, v: f64) -> Result<(), RigError> {
        self.finite(field, v)?;
        if v <= 0.0 {
            return Err(self.err(
                field,
                v,
                "must be above 0 (there is no built-in speed or acceleration to fall back on)",
            ));
        }
        Ok(())
    }

    fn one_of(&self, field: &str, v: &str, allowed: &[&str]) -> Result<(), RigError> {
        if allowed.contains(&v) {
            Ok(())
        } else {
            Err(self.err(
                field,
                format!("{v:?}"),
                &format!("allowed: {}", allowed.join(", ")),
            ))
        }
    }
}

/// The baud rates X-series servos support.
/// Baud rates a Feetech STS/SCS servo can be set to (bit/s).
pub const FEETECH_BAUDS: &[u32] = &[
    1_000_000, 500_000, 250_000, 128_000, 115_200, 76_800, 57_600, 38_400,
];

pub const DYNAMIXEL_BAUDS: &[u32] = &[
    9600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000,
];

/// Check every value of a rig; `path` names the file in errors.
pub fn validate(rig: &Rig, path: &str) -> Result<(), RigError> {
    let c = Checker { path };
    let arm = &rig.arm;
    if arm.kinematics.trim().is_empty() {
        return Err(c.err(
            "arm.kinematics",
            "\"\"",
            "a preset name (paper-arm, openmanipulator-x) or a path to a .toml or .urdf file",
        ));
    }
    c.range(
        "arm.arrive_tolerance_deg",
        arm.arrive_tolerance_deg,
        0.01,
        10.0,
    )?;
    c.range(
        "arm.move_timeout_ms",
        arm.move_timeout_ms as f64,
        10.0,
        600_000.0,
    )?;
    c.positive("arm.profile_velocity_deg_s", arm.profile_velocity_deg_s)?;
    c.range("arm.settle_polls", f64::from(arm.settle_polls), 1.0, 100.0)?;
    c.range("arm.corrections", f64::from(arm.corrections), 0.0, 20.0)?;
    c.range("arm.max_correction_deg", arm.max_correction_deg, 0.0, 30.0)?;
    c.positive(
        "arm.profile_acceleration_deg_s2",
        arm.profile_acceleration_deg_s2,
    )?;
    if arm.driver == ArmDriver::Feetech {
        if !FEETECH_BAUDS.contains(&arm.baud) {
            let allowed: Vec<String> = FEETECH_BAUDS.iter().map(|b| b.to_string()).collect();
            return Err(c.err(
                "arm.baud",
                arm.baud,
                &format!("allowed: {}", allowed.join(", ")),
            ));
        }
        if arm.joints.is_empty() {
            return Err(c.err(
                "arm.joints",
                "[]",
                "a feetech arm needs one [[arm.joints]] entry per joint",
            ));
        }
    }
    if arm.driver == ArmDriver::Dynamixel {
        if !DYNAMIXEL_BAUDS.contains(&arm.baud) {
            let allowed: Vec<String> = DYNAMIXEL_BAUDS.iter().map(|b| b.to_string()).collect();
            return Err(c.err(
                "arm.baud",
                arm.baud,
                &format!("allowed: {}", allowed.join(", ")),
            ));
        }
        if arm.joints.is_empty() {
            return Err(c.err(
                "arm.joints",
                "[]",
                "a dynamixel arm needs one [[arm.joints]] entry per joint",
            ));
        }
        // Below half a register unit the value would round to 0, which X-series read as
        // "unlimited"; the driver writes at least 1 unit, more than asked: refuse instead.
        let (v_unit, a_unit) = (0.229 * 360.0 / 60.0, 214.577 * 360.0 / 3600.0);
        if arm.profile_velocity_deg_s < v_unit / 2.0 {
            return Err(c.err(
                "arm.profile_velocity_deg_s",
                arm.profile_velocity_deg_s,
                &format!("at least {:.3} (half the register unit, 0.229 rev/min = {v_unit:.3} deg/s; 0 would mean unlimited)", v_unit / 2.0),
            ));
        }
        if arm.profile_acceleration_deg_s2 < a_unit / 2.0 {
            return Err(c.err(
                "arm.profile_acceleration_deg_s2",
                arm.profile_acceleration_deg_s2,
                &format!("at least {:.2} (half the register unit, 214.577 rev/min² = {a_unit:.2} deg/s²; 0 would mean unlimited)", a_unit / 2.0),
            ));
        }
    }
    let mut seen = std::collections::BTreeSet::new();
    for (i, j) in arm.joints.iter().enumerate() {
        let f = |name: &str| format!("arm.joints[{i}].{name}");
        if j.id > 252 {
            return Err(c.err(&f("id"), j.id, "servo ids are 0 to 252"));
        }
        if !seen.insert(j.id) {
            return Err(c.err(&f("id"), j.id, "each servo id may appear once"));
        }
        if j.direction != 1 && j.direction != -1 {
            return Err(c.err(&f("direction"), j.direction, "1 or -1"));
        }
        c.range(&f("zero_offset_deg"), j.zero_offset_deg, -360.0, 360.0)?;
        c.range(
            &f("error_limit_deg"),
            j.error_limit_deg,
            arm.arrive_tolerance_deg,
            90.0,
        )?;
        c.one_of(
            &f("operating_mode"),
            &j.operating_mode,
            &["position", "extended_position"],
        )?;
        if let Some(g) = j.position_gains {
            if let Some(v) = g.iter().find(|&&v| v > 16383) {
                return Err(c.err(
                    &f("position_gains"),
                    v,
                    "each of P, I, D is a register value 0 to 16383",
                ));
            }
        }
        c.range(&f("min_deg"), j.min_deg, -360.0, 360.0)?;
        c.range(&f("max_deg"), j.max_deg, -360.0, 360.0)?;
        if j.min_deg >= j.max_deg {
            return Err(c.err(
                &f("min_deg"),
                j.min_deg,
                &format!("must be below max_deg = {}", j.max_deg),
            ));
        }
    }
    if let Some(g) = &rig.gripper {
        if g.id > 252 || seen.contains(&g.id) {
            return Err(c.err(
                "gripper.id",
                g.id,
                "a servo id 0 to 252 that no arm joint uses",
            ));
        }
        c.range("gripper.open_deg", g.open_deg, 0.0, 360.0)?;
        c.range("gripper.closed_deg", g.closed_deg, 0.0, 360.0)?;
        if (g.open_deg - g.closed_deg).abs() < 1.0 {
            return Err(c.err(
                "gripper.open_deg",
                g.open_deg,
                &format!(
                    "must differ from closed_deg = {} by 1° at least",
                    g.closed_deg
                ),
            ));
        }
        c.range(
            "gripper.speed_deg_s",
            g.speed_deg_s,
            0.1,
            rig.safety.max_joint_speed_deg_s.max(0.1),
        )?;
        c.range("gripper.max_load_percent", g.max_load_percent, 1.0, 90.0)?;
        c.range("gripper.load_ms", g.load_ms as f64, 0.0, 5000.0)?;
        if rig.arm.driver == ArmDriver::Feetech {
            c.range(
                "gripper.homing_offset_counts",
                f64::from(g.homing_offset_counts),
                -2047.0,
                2047.0,
            )?;
        }
    }

    let cam = &rig.cameras;
    c.range("cameras.model_unit_mm", cam.model_unit_mm, 1e-3, 1e6)?;
    c.one_of("cameras.format", &cam.format, &["mjpeg", "yuyv", "grey"])?;
    c.range("cameras.width", cam.width as f64, 16.0, 16384.0)?;
    c.range("cameras.height", cam.height as f64, 16.0, 16384.0)?;
    c.range("cameras.fps", cam.fps as f64, 1.0, 1000.0)?;
    c.range("cameras.max_skew_ms", cam.max_skew_ms as f64, 0.0, 10_000.0)?;
    c.range("cameras.timeout_ms", cam.timeout_ms as f64, 10.0, 600_000.0)?;
    c.one_of("cameras.layout", &cam.layout, &["separate", "side-by-side"])?;
    if let super::FocusField::Word(w) = &cam.focus {
        c.one_of("cameras.focus", w, &["hold", "leave"])?;
    }
    if let Some(hz) = cam.power_line_hz {
        if ![0, 50, 60].contains(&hz) {
            return Err(c.err("cameras.power_line_hz", hz, "must be 50, 60 or 0 (off)"));
        }
    }
    c.range("cameras.latency_ms", cam.latency_ms as f64, 0.0, 10_000.0)?;
    c.range(
        "cameras.settle_frames",
        cam.settle_frames as f64,
        0.0,
        10_000.0,
    )?;
    c.range(
        "cameras.replug_timeout_ms",
        cam.replug_timeout_ms as f64,
        10_000.0,
        600_000.0,
    )?;
    for (field, v) in [
        ("cameras.left_identity", &cam.left_identity),
        ("cameras.right_identity", &cam.right_identity),
    ] {
        if !v.is_empty() && super::identity_of(v).is_none() {
            return Err(c.err(
                field,
                format!("{v:?}"),
                "must be serial:SERIAL or usb:PORT (e.g. usb:1-2.3), as `hips camera list` shows",
            ));
        }
    }
    if cam.driver == CameraDriver::V4l2 {
        if cam.layout == "side-by-side" {
            if cam.device.trim().is_empty() {
                return Err(c.err(
                    "cameras.device",
                    "\"\"",
                    "a side-by-side module needs its device",
                ));
            }
            if !cam.width.is_multiple_of(2) {
                return Err(c.err(
                    "cameras.width",
                    cam.width,
                    "a side-by-side frame must have an even width (each camera gets half)",
                ));
            }
        } else if cam.left_device == cam.right_device {
            return Err(c.err(
                "cameras.right_device",
                format!("{:?}", cam.right_device),
                "is the left device too; a one-device stereo module is layout = \"side-by-side\"",
            ));
        }
        if !cam.left_identity.is_empty() && cam.left_identity == cam.right_identity {
            return Err(c.err(
                "cameras.right_identity",
                format!("{:?}", cam.right_identity),
                "is the left camera's identity too",
            ));
        }
    }
    if cam.driver == CameraDriver::Replay && cam.replay_dir.trim().is_empty() {
        return Err(c.err(
            "cameras.replay_dir",
            "\"\"",
            "the replay driver needs the recorded folder",
        ));
    }
    let fid = &rig.fiducial;
    c.range("fiducial.size_mm", fid.size_mm, 1.0, 1000.0)?;
    for (k, v) in fid.offset_mm.iter().enumerate() {
        c.range(&format!("fiducial.offset_mm[{k}]"), *v, -1000.0, 1000.0)?;
    }
    let n = nalgebra::Vector3::from(fid.normal);
    let up = nalgebra::Vector3::from(fid.up);
    for (field, v) in [("fiducial.normal", n), ("fiducial.up", up)] {
        if !(v.iter().all(|x| x.is_finite()) && v.norm() > 1e-6) {
            return Err(c.err(
                field,
                format!("{:?}", v.as_slice()),
                "a direction: finite, not zero",
            ));
        }
    }
    if n.normalize().dot(&up.normalize()).abs() > 1e-3 {
        return Err(c.err(
            "fiducial.up",
            format!("{:?}", up.as_slice()),
            "perpendicular to fiducial.normal (the tag's rows lie in its face)",
        ));
    }
    c.one_of(
        "fiducial.blob_polarity",
        &fid.blob_polarity,
        &["dark", "bright"],
    )?;
    c.one_of(
        "fiducial.family",
        &fid.family,
        &[
            "tag36h11",
            "tag25h9",
            "tag16h5",
            "tagCircle21h7",
            "tagCircle49h12",
            "tagStandard41h12",
            "tagStandard52h13",
            "tagCustom48h12",
        ],
    )?;
    c.range("fiducial.min_margin", fid.min_margin, 0.0, 1000.0)?;
    c.range(
        "fiducial.locate_decimation",
        f64::from(fid.locate_decimation),
        1.0,
        8.0,
    )?;
    c.range(
        "fiducial.search_half_size_px",
        f64::from(fid.search_half_size_px),
        0.0,
        10_000.0,
    )?;

    let h = &rig.hips;
    c.range("hips.preplan_poses", h.preplan_poses as f64, 10.0, 10_000.0)?;
    c.range(
        "hips.transition_steps",
        h.transition_steps as f64,
        1.0,
        1000.0,
    )?;
    c.range(
        "hips.approach_distance_mm",
        h.approach_distance_mm,
        0.0,
        1000.0,
    )?;
    if !["linear", "constant", "exponential"].contains(&h.weight_policy.as_str()) {
        if let Err(e) = h.weight_policy.parse::<hips::estimate::TransitionWeights>() {
            return Err(c.err(
                "hips.weight_policy",
                format!("{:?}", h.weight_policy),
                &format!(
                    "allowed: linear, constant, exponential, or linear:S, const:W, exp:G, \
                     last:K:W ({e})"
                ),
            ));
        }
    }
    c.one_of("hips.estimator", &h.estimator, &["bundle", "camera"])?;
    c.one_of("hips.preplan", &h.preplan, &["designed", "spread"])?;
    if let Err(e) = h.corrections.parse::<hips::estimate::Corrections>() {
        return Err(c.err(
            "hips.corrections",
            format!("{:?}", h.corrections),
            &e.to_string(),
        ));
    }
    c.one_of("hips.fit", &h.fit, &["all", "extrinsics", "linear"])?;
    c.range("hips.pixel_sigma_px", h.pixel_sigma_px, 0.001, 100.0)?;
    c.range("hips.max_joint_step_deg", h.max_joint_step_deg, 0.01, 180.0)?;
    c.range("hips.backlash_takeup_deg", h.backlash_takeup_deg, 0.0, 10.0)?;
    c.one_of("hips.tag_centre", &h.tag_centre, &["model", "detector"])?;
    if let Some(p) = h.approach_pitch_deg {
        c.range("hips.approach_pitch_deg", p, -90.0, 90.0)?;
    }
    match (h.work_volume_min_mm, h.work_volume_max_mm) {
        (None, None) if h.preplan_in_work_volume => {
            return Err(c.err(
                "hips.preplan_in_work_volume",
                "true",
                "needs work_volume_min_mm and work_volume_max_mm",
            ))
        }
        (None, None) => {}
        (Some(lo), Some(hi)) => {
            for k in 0..3 {
                c.range(
                    &format!("hips.work_volume_min_mm[{k}]"),
                    lo[k],
                    -5000.0,
                    5000.0,
                )?;
                c.range(
                    &format!("hips.work_volume_max_mm[{k}]"),
                    hi[k],
                    lo[k],
                    5000.0,
                )?;
            }
        }
        (Some(_), None) => {
            return Err(c.err(
                "hips.work_volume_max_mm",
                "unset",
                "set with work_volume_min_mm",
            ))
        }
        (None, Some(_)) => {
            return Err(c.err(
                "hips.work_volume_min_mm",
                "unset",
                "set with work_volume_max_mm",
            ))
        }
    }

    let s = &rig.safety;
    for k in 0..3 {
        c.finite(
            &format!("safety.workspace_min_mm[{k}]"),
            s.workspace_min_mm[k],
        )?;
        c.finite(
            &format!("safety.workspace_max_mm[{k}]"),
            s.workspace_max_mm[k],
        )?;
        if s.workspace_min_mm[k] >= s.workspace_max_mm[k] {
            return Err(c.err(
                &format!("safety.workspace_min_mm[{k}]"),
                s.workspace_min_mm[k],
                &format!(
                    "must be below workspace_max_mm[{k}] = {}",
                    s.workspace_max_mm[k]
                ),
            ));
        }
    }
    c.range(
        "safety.max_joint_speed_deg_s",
        s.max_joint_speed_deg_s,
        0.1,
        1000.0,
    )?;
    c.range(
        "safety.max_joint_accel_deg_s2",
        s.max_joint_accel_deg_s2,
        0.1,
        100_000.0,
    )?;
    if rig.arm.profile_acceleration_deg_s2 > s.max_joint_accel_deg_s2 {
        return Err(c.err(
            "arm.profile_acceleration_deg_s2",
            rig.arm.profile_acceleration_deg_s2,
            &format!(
                "must not exceed safety.max_joint_accel_deg_s2 = {}",
                s.max_joint_accel_deg_s2
            ),
        ));
    }
    if s.bus_watchdog_ms != 0 && !(20..=2540).contains(&s.bus_watchdog_ms) {
        return Err(c.err(
            "safety.bus_watchdog_ms",
            s.bus_watchdog_ms,
            "0 (off) or 20 to 2540 (the register counts 20 ms units, 1 to 127)",
        ));
    }
    c.range("safety.max_load_percent", s.max_load_percent, 0.0, 100.0)?;
    c.range("safety.overload_ms", s.overload_ms as f64, 0.0, 60_000.0)?;
    c.one_of("safety.on_fault", &s.on_fault, &["hold", "torque_off"])?;
    c.range("safety.current_limit_ma", s.current_limit_ma, 0.0, 20_000.0)?;
    c.range("safety.pwm_limit_percent", s.pwm_limit_percent, 0.0, 100.0)?;
    if rig.arm.profile_velocity_deg_s > s.max_joint_speed_deg_s {
        return Err(c.err(
            "arm.profile_velocity_deg_s",
            rig.arm.profile_velocity_deg_s,
            &format!(
                "must not exceed safety.max_joint_speed_deg_s = {}",
                s.max_joint_speed_deg_s
            ),
        ));
    }

    let m = &rig.mock;
    for (k, v) in m.link_error_mm.iter().enumerate() {
        c.range(&format!("mock.link_error_mm[{k}]"), *v, -100.0, 100.0)?;
    }
    for (k, v) in m.joint_offset_error_deg.iter().enumerate() {
        c.range(
            &format!("mock.joint_offset_error_deg[{k}]"),
            *v,
            -30.0,
            30.0,
        )?;
    }
    for (k, v) in m.backlash_deg.iter().enumerate() {
        c.range(&format!("mock.backlash_deg[{k}]"), *v, 0.0, 10.0)?;
    }
    c.range("mock.encoder_counts", m.encoder_counts as f64, 16.0, 1e7)?;
    c.range("mock.camera_drift_deg", m.camera_drift_deg, -30.0, 30.0)?;
    c.range("mock.camera_drift_mm", m.camera_drift_mm, -500.0, 500.0)?;
    c.range("mock.image_noise", m.image_noise, 0.0, 100.0)?;
    Ok(())
}

/// A rig that drives real servos must say what is safe: without a `[safety]` table it is
/// refused (the defaults are no workspace box).
pub fn validate_real_arm(rig: &Rig, has_safety: bool, path: &str) -> Result<(), RigError> {
    if rig.arm.driver != ArmDriver::Mock && !has_safety {
        return Err(RigError::Value {
            path: path.to_string(),
            field: "safety".into(),
            value: "(missing)".into(),
            allowed: "a rig that drives real servos needs a [safety] table: workspace_min_mm, \
                      workspace_max_mm, max_joint_speed_deg_s, max_joint_accel_deg_s2 (see \
                      rigs/mock-servo.toml)"
                .into(),
        });
    }
    Ok(())
}

#[cfg(test)]
#[path = "validate_tests.rs"]
mod tests;

#[cfg(test)]
mod shipped {
    use std::path::Path;

    #[test]
    fn every_shipped_rig_file_loads() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../rigs");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                super::super::load(&path).unwrap_or_else(|e| panic!("{e}"));
                n += 1;
            }
        }
        assert!(n >= 3, "expected the three shipped rigs, found {n}");
    }
}
