//! Real servos on a real bus. Ignored by default; run with
//!
//! ```text
//! HIPS_DXL_PORT=/dev/ttyUSB0 HIPS_DXL_IDS=1,2,3,4 HIPS_DXL_MODEL=xm430-w350 [HIPS_DXL_BAUD=1000000] \
//!   [HIPS_DXL_ALLOW_MOTION=1] cargo test -p drivers --test dynamixel_hardware -- --ignored
//! ```
//!
//! Without `HIPS_DXL_ALLOW_MOTION=1` it only connects and reads; with it, each joint moves
//! 0.05 rad and back (make sure the arm has room).

use std::time::Duration;

use drivers::dynamixel::{ArmConfig, DynamixelArm, JointConfig, Model};
use hips::hardware::Arm;

fn config_from_env() -> ArmConfig {
    let port = std::env::var("HIPS_DXL_PORT").expect("set HIPS_DXL_PORT, e.g. /dev/ttyUSB0");
    let ids: Vec<u8> = std::env::var("HIPS_DXL_IDS")
        .expect("set HIPS_DXL_IDS, e.g. 1,2,3,4")
        .split(',')
        .map(|s| {
            s.trim()
                .parse()
                .expect("HIPS_DXL_IDS: numbers separated by commas")
        })
        .collect();
    let model = Model::from_name(
        &std::env::var("HIPS_DXL_MODEL").expect("set HIPS_DXL_MODEL, e.g. xm430-w350"),
    )
    .expect("HIPS_DXL_MODEL: an X-series model name");
    let joints = ids
        .iter()
        .map(|&id| {
            let mut j = JointConfig::new(&format!("servo{id}"), id, model);
            // Wide limits: the test only moves 0.05 rad from where the servo is.
            j.min = -3.0;
            j.max = 3.0;
            j
        })
        .collect();
    let mut c = ArmConfig::new(port, joints);
    if let Ok(b) = std::env::var("HIPS_DXL_BAUD") {
        c.baud = b.parse().expect("HIPS_DXL_BAUD: bit/s");
    }
    c.profile_velocity = 0.5;
    c
}

#[test]
#[ignore = "needs servos: set HIPS_DXL_PORT, HIPS_DXL_IDS, HIPS_DXL_MODEL"]
fn connect_read_and_small_move_on_real_servos() {
    let mut arm = DynamixelArm::connect(config_from_env()).unwrap();
    for w in &arm.connect_report().warnings {
        eprintln!("warning: {w}");
    }
    let q0 = arm.read_joints().unwrap();
    eprintln!("joints (rad): {q0:?}");
    assert_eq!(q0.len(), arm.joint_count());
    if std::env::var("HIPS_DXL_ALLOW_MOTION").as_deref() == Ok("1") {
        let q1: Vec<f64> = q0.iter().map(|q| q + 0.05).collect();
        let at = arm.move_to(&q1, Duration::from_secs(5)).unwrap();
        for (a, g) in at.iter().zip(&q1) {
            assert!((a - g).abs() <= arm.config().tolerance, "{at:?} vs {q1:?}");
        }
        arm.move_to(&q0, Duration::from_secs(5)).unwrap();
    }
    arm.shutdown().unwrap();
}
