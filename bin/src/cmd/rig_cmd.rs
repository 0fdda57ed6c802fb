//! `hips rig from-lerobot CALIB.json [--port P] --out RIG.toml`: a LeRobot SO-100/SO-101
//! follower calibration file into a hips rig file (driver `feetech`, kinematics `so101`).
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
