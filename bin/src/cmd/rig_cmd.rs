//! `hips rig from-lerobot CALIB.json [--port P] --out RIG.toml`: a LeRobot SO-100/SO-101
//! follower calibration file into a hips rig file (driver `feetech`, kinematics `so101`), and
//! the way back: [`corrected_lerobot`] folds measured joint zero corrections into LeRobot's
//! homing offsets ([`lerobot_json`] writes the file).
//!
//! LeRobot stores, per motor name, `{"id", "drive_mode", "homing_offset", "range_min",
//! "range_max"}` (counts). What the conversion assumes is printed and written into the rig
//! file as comments; a file it does not understand is refused with an error naming the field.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::{Args, Subcommand};
use serde_json::Value;

/// Rig files from other tools.
#[derive(Debug, Args)]
pub struct RigArgs {
    #[command(subcommand)]
    command: RigCommand,
}

#[derive(Debug, Subcommand)]
enum RigCommand {
    /// A LeRobot SO-100/SO-101 follower calibration (JSON) into a rig file.
    FromLerobot {
        /// The calibration file, e.g. ~/.cache/huggingface/lerobot/calibration/robots/so101_follower/ID.json.
        calibration: PathBuf,
        /// Serial port of the arm.
        #[arg(long, default_value = "/dev/ttyACM0")]
        port: String,
        /// The rig file to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Fold joint zero corrections (deg, joint convention, the five arm joints in chain order)
    /// into a LeRobot calibration, for LeRobot's own teleoperation and policies.
    ToLerobot {
        /// The LeRobot calibration the arm was set up with.
        calibration: PathBuf,
        /// Measured zero corrections, e.g. 1.2,-0.4,0.8,0,2.1 (the corrected angle is q - c).
        #[arg(long, allow_hyphen_values = true)]
        zero_corrections_deg: String,
        /// Where to write the corrected file (e.g. lerobot-calibration.json).
        #[arg(long)]
        out: PathBuf,
    },
}

/// The five chain joints, in chain order, then the gripper.
pub const ARM_MOTORS: [&str; 5] = [
    "shoulder_pan",
    "shoulder_lift",
    "elbow_flex",
    "wrist_flex",
    "wrist_roll",
];
/// LeRobot's gripper motor name.
pub const GRIPPER: &str = "gripper";
/// Counts per turn of the STS3215.
const COUNTS: f64 = 4096.0;
/// The mid-range count that LeRobot's homing offset puts at the joint's middle, and that is
/// joint zero in `presets/so101.urdf`.
const MID: f64 = 2048.0;

/// One motor of a LeRobot calibration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LerobotMotor {
    /// Servo id.
    pub id: u8,
    /// 0 = same direction as the servo, 1 = reversed.
    pub drive_mode: u8,
    /// Homing Offset stored in the servo (counts, present = raw − offset).
    pub homing_offset: i32,
    /// Lowest position seen by hand (counts, after the homing offset).
    pub range_min: i32,
    /// Highest position seen by hand (counts).
    pub range_max: i32,
}

fn int_field(motor: &str, m: &Value, key: &str) -> anyhow::Result<i64> {
    let v = m
        .get(key)
        .with_context(|| format!("{motor}.{key}: missing"))?;
    v.as_i64()
        .with_context(|| format!("{motor}.{key}: {v} is not an integer"))
}

/// Parse a LeRobot calibration (JSON text): the five arm motors and the gripper.
pub fn parse_lerobot(text: &str) -> anyhow::Result<(Vec<LerobotMotor>, LerobotMotor)> {
    let root: Value = serde_json::from_str(text).context("not JSON")?;
    let obj = root
        .as_object()
        .context("the top level is not an object of motor names")?;
    for name in obj.keys() {
        if !ARM_MOTORS.contains(&name.as_str()) && name != GRIPPER {
            bail!(
                "{name}: not an SO-100/SO-101 motor (expected {}, {GRIPPER})",
                ARM_MOTORS.join(", ")
            );
        }
    }
    let motor = |name: &str| -> anyhow::Result<LerobotMotor> {
        let m = obj.get(name).with_context(|| format!("{name}: missing"))?;
        if !m.is_object() {
            bail!("{name}: not an object");
        }
        if let Some(k) = m
            .as_object()
            .into_iter()
            .flatten()
            .map(|(k, _)| k)
            .find(|k| {
                ![
                    "id",
                    "drive_mode",
                    "homing_offset",
                    "range_min",
                    "range_max",
                ]
                .contains(&k.as_str())
            })
        {
            bail!("{name}.{k}: unknown field (expected id, drive_mode, homing_offset, range_min, range_max)");
        }
        let id = int_field(name, m, "id")?;
        let id = u8::try_from(id)
            .ok()
            .filter(|&i| i <= 252)
            .with_context(|| format!("{name}.id: {id} is not a servo id (0..=252)"))?;
        let drive_mode = int_field(name, m, "drive_mode")?;
        if drive_mode != 0 && drive_mode != 1 {
            bail!("{name}.drive_mode: {drive_mode} is not 0 or 1");
        }
        let homing_offset = int_field(name, m, "homing_offset")?;
        if homing_offset.abs() > 2047 {
            bail!("{name}.homing_offset: {homing_offset} is outside ±2047");
        }
        let range_min = int_field(name, m, "range_min")?;
        let range_max = int_field(name, m, "range_max")?;
        if !(0..=4095).contains(&range_min)
            || !(0..=4095).contains(&range_max)
            || range_min >= range_max
        {
            bail!("{name}.range_min/range_max: [{range_min}, {range_max}] is not an ordered range in 0..=4095");
        }
        Ok(LerobotMotor {
            id,
            drive_mode: drive_mode as u8,
            homing_offset: homing_offset as i32,
            range_min: range_min as i32,
            range_max: range_max as i32,
        })
    };
    let arm = ARM_MOTORS
        .iter()
        .map(|n| motor(n))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let gripper = motor(GRIPPER)?;
    let mut ids: Vec<u8> = arm.iter().map(|m| m.id).chain([gripper.id]).collect();
    ids.sort_unstable();
    if ids.windows(2).any(|w| w[0] == w[1]) {
        bail!("id: two motors share a servo id ({ids:?})");
    }
    Ok((arm, gripper))
}

/// Joint limits (deg) of a motor: its hand-recorded range about mid-range, in the joint's
/// direction.
pub fn limits_deg(m: &LerobotMotor) -> (f64, f64) {
    let deg = |c: i32| (f64::from(c) - MID) * 360.0 / COUNTS;
    let (a, b) = (deg(m.range_min), deg(m.range_max));
    if m.drive_mode == 1 {
        (-b, -a)
    } else {
        (a, b)
    }
}

/// The rig file text for a LeRobot calibration, and the assumptions it made.
pub fn rig_text(
    arm: &[LerobotMotor],
    gripper: &LerobotMotor,
    port: &str,
    source: &str,
) -> (String, Vec<String>) {
    let assumptions = vec![
        "the arm is an SO-100/SO-101 follower of STS3215 servos at 1000000 bit/s (driver feetech, kinematics so101)".to_string(),
        "the homing offsets stay in the servos as LeRobot wrote them: present = raw - offset puts mid-range at 2048 counts, which is joint zero of presets/so101.urdf (zero_offset_deg = 180)".to_string(),
        "drive_mode 1 means the joint turns against the servo (direction = -1); 0 means direction = 1".to_string(),
        "joint limits are the hand-recorded range_min/range_max (counts about 2048, x 360/4096 deg), narrowed further by the URDF's limits at load".to_string(),
        format!("the gripper (servo {}) is not part of the chain and is not listed as a joint", gripper.id),
        "the camera models (left.cahvor, right.cahvor beside the rig file) and the [safety] box are placeholders for a table-top arm: calibrate the cameras and check the box before moving".to_string(),
    ];
    let mut t = String::new();
    t.push_str(&format!(
        "# SO-101 rig written by `hips rig from-lerobot` from {source}.\n# Assumed:\n"
    ));
    for a in &assumptions {
        t.push_str(&format!("#  - {a}\n"));
    }
    t.push_str(&format!(
        "name = \"so101 (lerobot)\"\n\n[arm]\ndriver = \"feetech\"\nkinematics = \"so101\"\nport = \"{port}\"\nbaud = 1000000\narrive_tolerance_deg = 0.5\nmove_timeout_ms = 5000\nprofile_velocity_deg_s = 30.0\nprofile_acceleration_deg_s2 = 90.0\n"
    ));
    for (name, m) in ARM_MOTORS.iter().zip(arm) {
        let (lo, hi) = limits_deg(m);
        t.push_str(&format!(
            "\n[[arm.joints]]                  # {name}: LeRobot homing_offset {} counts, range [{}, {}]\nid = {}\nmodel = \"sts3215\"\ndirection = {}\nzero_offset_deg = 180.0\nmin_deg = {lo:.3}\nmax_deg = {hi:.3}\n",
            m.homing_offset, m.range_min, m.range_max, m.id,
            if m.drive_mode == 1 { -1 } else { 1 },
        ));
    }
    t.push_str(&format!(
        "\n# gripper: servo {} (drive_mode {}, homing_offset {}, range [{}, {}]), not in the chain\n",
        gripper.id, gripper.drive_mode, gripper.homing_offset, gripper.range_min, gripper.range_max
    ));
    t.push_str("\n[cameras]\ndriver = \"v4l2\"\nleft_model = \"left.cahvor\"\nright_model = \"right.cahvor\"\nmodel_unit_mm = 1000.0\nleft_device = \"/dev/video0\"\nright_device = \"/dev/video2\"\nformat = \"mjpeg\"\nwidth = 640\nheight = 480\n");
    t.push_str(
        "\n[fiducial]\nkind = \"apriltag\"\nfamily = \"tag36h11\"\nid = 0\nsize_mm = 25.0\n",
    );
    t.push_str("\n[safety]\nworkspace_min_mm = [-350.0, -350.0, 20.0]\nworkspace_max_mm = [350.0, 350.0, 450.0]\nmax_joint_speed_deg_s = 60.0\nmax_joint_accel_deg_s2 = 180.0\nmax_load_percent = 40.0\noverload_ms = 300\non_fault = \"hold\"\ntorque_off_on_exit = false\n");
    (t, assumptions)
}

/// LeRobot's calibration with joint zero corrections folded in: `corrections_rad[k]` is how far
/// (rad, joint convention) the measured zero of arm joint `k` lies from the nominal one, so the
/// corrected joint angle is `q − correction`. Each servo's Homing Offset moves by the same
/// amount in counts (present = raw − offset), and its recorded range with it, so LeRobot's own
/// teleoperation and policies run on the corrected zeros. Rounded to whole counts (0.088°).
pub fn corrected_lerobot(
    arm: &[LerobotMotor],
    corrections_rad: &[f64],
) -> anyhow::Result<Vec<LerobotMotor>> {
    if arm.len() != corrections_rad.len() {
        bail!(
            "{} zero corrections for {} joints",
            corrections_rad.len(),
            arm.len()
        );
    }
    arm.iter()
        .zip(corrections_rad)
        .zip(ARM_MOTORS)
        .map(|((m, &d), name)| {
            if !d.is_finite() {
                bail!("{name}: zero correction {d} is not finite");
            }
            let dir = if m.drive_mode == 1 { -1.0 } else { 1.0 };
            let shift = (dir * d * COUNTS / std::f64::consts::TAU).round() as i32;
            let offset = m.homing_offset + shift;
            if offset.abs() > 2047 {
                bail!("{name}: the corrected homing offset {offset} is outside ±2047");
            }
            let (lo, hi) = (m.range_min - shift, m.range_max - shift);
            if lo < 0 || hi > 4095 {
                bail!("{name}: the corrected range [{lo}, {hi}] leaves 0..=4095");
            }
            Ok(LerobotMotor {
                homing_offset: offset,
                range_min: lo,
                range_max: hi,
                ..*m
            })
        })
        .collect()
}

/// A LeRobot calibration file (JSON) of the arm motors and the gripper.
pub fn lerobot_json(arm: &[LerobotMotor], gripper: &LerobotMotor) -> String {
    let motor = |m: &LerobotMotor| {
        serde_json::json!({"id": m.id, "drive_mode": m.drive_mode, "homing_offset": m.homing_offset,
            "range_min": m.range_min, "range_max": m.range_max})
    };
    let mut map = serde_json::Map::new();
    for (name, m) in ARM_MOTORS.iter().zip(arm) {
        map.insert((*name).to_string(), motor(m));
    }
    map.insert(GRIPPER.to_string(), motor(gripper));
    serde_json::to_string_pretty(&Value::Object(map)).unwrap_or_default()
}

/// Run the command.
pub fn run(args: RigArgs) -> anyhow::Result<()> {
    match args.command {
        RigCommand::FromLerobot {
            calibration,
            port,
            out,
        } => {
            let text = std::fs::read_to_string(&calibration)
                .with_context(|| format!("reading {}", calibration.display()))?;
            let (arm, gripper) = parse_lerobot(&text).with_context(|| {
                format!(
                    "{}: not a LeRobot SO-100/SO-101 calibration",
                    calibration.display()
                )
            })?;
            let (rig, assumptions) =
                rig_text(&arm, &gripper, &port, &calibration.display().to_string());
            std::fs::write(&out, &rig).with_context(|| format!("writing {}", out.display()))?;
            crate::rig::load(&out)
                .with_context(|| format!("the written rig {} does not load", out.display()))?;
            println!(
                "wrote {} (driver feetech, kinematics so101, servos {:?}); assumed:",
                out.display(),
                arm.iter().map(|m| m.id).collect::<Vec<_>>()
            );
            for a in assumptions {
                println!("  - {a}");
            }
            Ok(())
        }
        RigCommand::ToLerobot {
            calibration,
            zero_corrections_deg,
            out,
        } => {
            let text = std::fs::read_to_string(&calibration)
                .with_context(|| format!("reading {}", calibration.display()))?;
            let (arm, gripper) = parse_lerobot(&text).with_context(|| {
                format!(
                    "{}: not a LeRobot SO-100/SO-101 calibration",
                    calibration.display()
                )
            })?;
            let corrections: Vec<f64> = zero_corrections_deg
                .split(',')
                .map(|v| v.trim().parse::<f64>().map(f64::to_radians))
                .collect::<Result<_, _>>()
                .with_context(|| {
                    format!("--zero-corrections-deg {zero_corrections_deg:?}: five numbers")
                })?;
            let fixed = corrected_lerobot(&arm, &corrections)?;
            std::fs::write(&out, lerobot_json(&fixed, &gripper))
                .with_context(|| format!("writing {}", out.display()))?;
            for ((name, old), new) in ARM_MOTORS.iter().zip(&arm).zip(&fixed) {
                println!(
                    "{name}: homing_offset {} -> {}, range [{}, {}] -> [{}, {}]",
                    old.homing_offset,
                    new.homing_offset,
                    old.range_min,
                    old.range_max,
                    new.range_min,
                    new.range_max
                );
            }
            println!(
                "wrote {}; write the new homing offsets to the servos with LeRobot (or hips servo write \
                 --protocol feetech --ids N homing_offset V) before using it",
                out.display()
            );
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CALIB: &str = r#"{
        "shoulder_pan": {"id": 1, "drive_mode": 0, "homing_offset": -1470, "range_min": 758, "range_max": 3292},
        "shoulder_lift": {"id": 2, "drive_mode": 0, "homing_offset": 153, "range_min": 817, "range_max": 3254},
        "elbow_flex": {"id": 3, "drive_mode": 1, "homing_offset": -1022, "range_min": 896, "range_max": 3126},
        "wrist_flex": {"id": 4, "drive_mode": 0, "homing_offset": 1990, "range_min": 870, "range_max": 3200},
        "wrist_roll": {"id": 5, "drive_mode": 0, "homing_offset": -32, "range_min": 162, "range_max": 3980},
        "gripper": {"id": 6, "drive_mode": 0, "homing_offset": 1108, "range_min": 2031, "range_max": 3530}
    }"#;

    #[test]
    fn a_lerobot_file_becomes_a_rig_that_loads() {
        let (arm, gripper) = parse_lerobot(CALIB).unwrap();
        assert_eq!(gripper.id, 6);
        let (text, assumed) = rig_text(&arm, &gripper, "/dev/ttyACM1", "test.json");
        assert!(assumed.iter().any(|a| a.contains("drive_mode 1")));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("so101.toml");
        std::fs::write(&path, &text).unwrap();
        let loaded = crate::rig::load(&path).unwrap();
        let j = &loaded.rig.arm.joints;
        assert_eq!(j.len(), 5);
        assert_eq!(loaded.rig.arm.port, "/dev/ttyACM1");
        assert_eq!(j[2].direction, -1);
        // elbow_flex, reversed: [896, 3126] counts -> [-(3126-2048), -(896-2048)] x 360/4096 deg.
        assert!((j[2].min_deg - (-(3126.0 - 2048.0) * 360.0 / 4096.0)).abs() < 1e-3);
        assert!((j[2].max_deg - (2048.0 - 896.0) * 360.0 / 4096.0).abs() < 1e-3);
        assert!((j[0].min_deg - (758.0 - 2048.0) * 360.0 / 4096.0).abs() < 1e-3);
    }

    /// The joint angle of a servo's raw position under a calibration (rad).
    fn joint_rad(m: &LerobotMotor, raw: i32) -> f64 {
        let dir = if m.drive_mode == 1 { -1.0 } else { 1.0 };
        dir * (f64::from(raw - m.homing_offset) - MID) * std::f64::consts::TAU / COUNTS
    }

    #[test]
    fn corrected_offsets_read_back_to_the_measured_zeros() {
        let (arm, gripper) = parse_lerobot(CALIB).unwrap();
        let corrections = [0.031, -0.052, 0.047, -0.018, 0.066]; // rad, a few degrees
        let fixed = corrected_lerobot(&arm, &corrections).unwrap();
        let text = lerobot_json(&fixed, &gripper);
        let (back, back_gripper) = parse_lerobot(&text).unwrap();
        assert_eq!(back, fixed);
        assert_eq!(back_gripper, gripper);
        for ((old, new), d) in arm.iter().zip(&back).zip(corrections) {
            // Where the old calibration read the measured zero (q = d), the new one reads 0.
            for raw in [900, 2048, 3000] {
                let err = joint_rad(new, raw) - (joint_rad(old, raw) - d);
                assert!(
                    err.abs() <= 0.5 * std::f64::consts::TAU / COUNTS + 1e-12,
                    "{err}"
                );
            }
        }
        assert!(corrected_lerobot(&arm, &[0.0; 4]).is_err());
        assert!(corrected_lerobot(&arm, &[f64::NAN, 0.0, 0.0, 0.0, 0.0]).is_err());
    }

    #[test]
    fn a_file_it_does_not_understand_names_the_field() {
        let cases = [
            (
                CALIB.replace("\"drive_mode\": 1", "\"drive_mode\": 2"),
                "elbow_flex.drive_mode",
            ),
            (
                CALIB.replace("\"wrist_roll\"", "\"wrist_twist\""),
                "wrist_twist",
            ),
            (
                CALIB.replace("\"range_min\": 870", "\"range_min\": 3300"),
                "wrist_flex.range_min",
            ),
            (CALIB.replace("\"id\": 6", "\"id\": 5"), "id: two motors"),
            (
                CALIB.replace("\"homing_offset\": 153", "\"homing_offset\": \"x\""),
                "shoulder_lift.homing_offset",
            ),
            (
                CALIB.replace("\"id\": 1,", "\"id\": 1, \"calib_mode\": 0,"),
                "shoulder_pan.calib_mode",
            ),
        ];
        for (text, field) in cases {
            let e = format!("{:#}", parse_lerobot(&text).unwrap_err());
            assert!(e.contains(field), "{field}: {e}");
        }
        assert!(parse_lerobot("[1, 2]").is_err());
    }
}
