//! The Dynamixel driver against the byte-level emulator of `mock_hw`, over a real pty: the
//! same bytes a U2D2 bus carries, through `dynamixel2` on one side and the emulator's own
//! codec on the other.

use std::time::{Duration, Instant};

use drivers::dynamixel::{
    registers as reg, ArmConfig, Direction, DynamixelArm, JointConfig, LinkOptions, Model,
    ServoLink,
};
use drivers::DriverError;
use hips::hardware::Arm;
use mock_hw::servo_emu::{hardware_error, EmulatorConfig, Fault, ServoEmulator, ServoModel};

/// Short enough that failure tests stay fast, long enough for a loaded 2-core CI machine.
const FAST: LinkOptions = LinkOptions {
    response_timeout: Duration::from_millis(50),
    retries: 2,
};

fn emulator(model: ServoModel, ids: &[u8]) -> ServoEmulator {
    ServoEmulator::start(EmulatorConfig::for_tests(model, ids)).unwrap()
}

fn config(emu: &ServoEmulator, model: Model, ids: &[u8]) -> ArmConfig {
    let joints = ids
        .iter()
        .map(|&id| JointConfig::new(&format!("j{id}"), id, model))
        .collect();
    let mut c = ArmConfig::new(emu.port(), joints);
    c.link = FAST;
    c.poll_interval = Duration::from_millis(1);
    c.profile_velocity = 5.0;
    c
}

fn connect4() -> (ServoEmulator, DynamixelArm) {
    let emu = emulator(ServoModel::Xm430W350, &[1, 2, 3, 4]);
    let arm = DynamixelArm::connect(config(&emu, Model::Xm430W350, &[1, 2, 3, 4])).unwrap();
    (emu, arm)
}

#[test]
fn connect_checks_and_sets_up_every_servo() {
    let (emu, arm) = connect4();
    let report = arm.connect_report();
    assert_eq!(
        report.servos.iter().map(|s| s.id).collect::<Vec<_>>(),
        vec![1, 2, 3, 4]
    );
    assert!(report
        .servos
        .iter()
        .all(|s| s.model_number == 1020 && s.firmware == 45));
    assert!(report.warnings.is_empty(), "{:?}", report.warnings);
    let bus = emu.bus();
    for s in bus.servos() {
        assert!(s.torque_on());
        assert_eq!(s.register(reg::OPERATING_MODE.address, 1), 3);
        assert_eq!(
            s.register(reg::PROFILE_VELOCITY.address, 4),
            i64::from(arm.config().profile_velocity_units())
        );
    }
}

#[test]
fn connect_warns_about_return_delay_and_sets_position_mode() {
    let mut cfg = EmulatorConfig::for_tests(ServoModel::Xl330M288, &[7]);
    cfg.return_delay_code = 250;
    let emu = ServoEmulator::start(cfg).unwrap();
    emu.bus()
        .servo_mut(7)
        .unwrap()
        .set_register(reg::OPERATING_MODE.address, 1, 5);
    let mut c = config(&emu, Model::Xl330M288, &[7]);
    c.allow_mode_change = true;
    c.joints[0].write_position_limits = true;
    c.joints[0].min = -1.0;
    c.joints[0].max = 0.5;
    let arm = DynamixelArm::connect(c).unwrap();
    let w = &arm.connect_report().warnings;
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].to_string().contains("Return Delay Time is 500 us"),
        "{}",
        w[0]
    );
    let bus = emu.bus();
    let s = bus.servo(7).unwrap();
    assert_eq!(s.register(reg::OPERATING_MODE.address, 1), 3);
    let (lo, hi) = arm.config().joints[0].limit_counts();
    assert_eq!(
        s.register(reg::MIN_POSITION_LIMIT.address, 4),
        i64::from(lo)
    );
    assert_eq!(
        s.register(reg::MAX_POSITION_LIMIT.address, 4),
        i64::from(hi)
    );
    assert!(lo > 1300 && hi < 2400, "{lo} {hi}");
}

#[test]
fn model_mismatch_names_servo_and_models() {
    let emu = emulator(ServoModel::Xm430W350, &[1, 2]);
    let mut c = config(&emu, Model::Xm430W350, &[1, 2]);
    c.joints[1].model = Model::Xl430W250;
    match DynamixelArm::connect(c) {
        Err(DriverError::ModelMismatch {
            id,
            expected,
            found,
            found_number,
            ..
        }) => {
            assert_eq!(
                (id, expected.as_str(), found.as_str(), found_number),
                (2, "xl430-w250", "xm430-w350", 1020)
            );
        }
        other => panic!("expected ModelMismatch, got {other:?}"),
    }
    // Nothing was torqued on.
    assert!(emu.bus().servos().iter().all(|s| !s.torque_on()));
}

#[test]
fn move_arrives_within_tolerance() {
    let (emu, mut arm) = connect4();
    let goal = [0.3, -0.2, 0.1, 0.0];
    let at = arm.move_to(&goal, Duration::from_secs(5)).unwrap();
    for (a, g) in at.iter().zip(goal) {
        assert!((a - g).abs() <= arm.config().tolerance, "{at:?}");
    }
    let j = &arm.config().joints[0];
    assert_eq!(emu.bus().servo(1).unwrap().goal(), j.counts_from_rad(0.3));
    assert!((arm.read_joints().unwrap()[1] + 0.2).abs() < 2e-3);
}

#[test]
fn reversed_joint_moves_the_other_way() {
    let emu = emulator(ServoModel::Xh430W350, &[1]);
    let mut c = config(&emu, Model::Xh430W350, &[1]);
    c.joints[0].direction = Direction::Reverse;
    let mut arm = DynamixelArm::connect(c).unwrap();
    arm.move_to(&[0.5], Duration::from_secs(5)).unwrap();
    assert!(emu.bus().servo(1).unwrap().present() < 2048 - 300);
}

#[test]
fn goal_outside_limits_is_refused_before_sending() {
    let (emu, mut arm) = connect4();
    let before = emu.bus().stats().packets;
    let err = arm
        .move_to(&[0.0, 2.0, 0.0, 0.0], Duration::from_secs(1))
        .unwrap_err();
    assert!(
        matches!(&err, DriverError::JointLimit { joint, goal_rad, .. } if joint == "j2" && *goal_rad == 2.0),
        "{err}"
    );
    let err = arm
        .move_to(&[0.0, f64::NAN, 0.0, 0.0], Duration::from_secs(1))
        .unwrap_err();
    assert!(matches!(err, DriverError::NotFinite { .. }));
    assert_eq!(
        emu.bus().stats().packets,
        before,
        "nothing may reach the bus"
    );
}

#[test]
fn alert_stops_commanding_and_names_servo_and_bits() {
    let (emu, mut arm) = connect4();
    let now = emu.bus().now();
    emu.inject(Fault::Alarm {
        id: 3,
        at: now + Duration::from_millis(20),
        bits: hardware_error::OVERLOAD,
    });
    let err = arm
        .move_to(&[0.5, 0.5, 0.5, 0.5], Duration::from_secs(5))
        .unwrap_err();
    match &err {
        DriverError::HardwareError { id, bits, decoded } => {
            assert_eq!((*id, *bits), (3, 0x20));
            assert!(decoded.contains("overload"), "{decoded}");
        }
        other => panic!("expected HardwareError, got {other}"),
    }
    assert!(
        err.to_string().contains("hips servo reboot --ids 3"),
        "{err}"
    );
    // Commanding stays stopped; the other servos hold where they were. (The hold is a sync
    // write, which has no reply: give the emulator thread a moment to take it off the pty.)
    std::thread::sleep(Duration::from_millis(100));
    let packets = emu.bus().stats().packets;
    assert!(matches!(
        arm.move_to(&[0.0; 4], Duration::from_secs(1)),
        Err(DriverError::HardwareError { id: 3, .. })
    ));
    assert_eq!(emu.bus().stats().packets, packets);
    {
        let bus = emu.bus();
        let s1 = bus.servo(1).unwrap();
        // Held within one emulator step (16 counts at this profile) of where it was, far from
        // the commanded 0.5 rad (2374 counts).
        assert!(
            (s1.goal() - s1.present()).abs() <= 20,
            "servo 1 held: goal {} present {}",
            s1.goal(),
            s1.present()
        );
        assert!(s1.goal() < 2300, "servo 1 goal {}", s1.goal());
    }
    // Reboot only when asked; then the arm moves again.
    arm.reboot(3).unwrap();
    assert_eq!(arm.fault(), None);
    arm.move_to(&[0.1, 0.1, 0.1, 0.1], Duration::from_secs(5))
        .unwrap();
}

#[test]
fn overheating_on_connect_is_reported() {
    let emu = emulator(ServoModel::Xm540W270, &[1, 2]);
    emu.raise_alarm(
        2,
        hardware_error::OVERHEATING | hardware_error::INPUT_VOLTAGE,
    );
    let err = DynamixelArm::connect(config(&emu, Model::Xm540W270, &[1, 2])).unwrap_err();
    assert!(
        matches!(
            &err,
            DriverError::HardwareError {
                id: 2,
                bits: 0x05,
                ..
            }
        ),
        "{err}"
    );
    assert!(
        err.to_string()
            .contains("input voltage (0x01), overheating (0x04)"),
        "{err}"
    );
}

#[test]
fn dropped_replies_are_retried() {
    let (emu, mut arm) = connect4();
    emu.inject(Fault::DropReplies {
        id: Some(2),
        count: 2,
    });
    let q = arm.read_joints().unwrap();
    assert_eq!(q.len(), 4);
    assert!(emu.bus().stats().withheld >= 2);
}

#[test]
fn corrupted_replies_are_retried_then_reported() {
    let (emu, mut arm) = connect4();
    emu.inject(Fault::CorruptReplies {
        id: Some(4),
        count: 1,
    });
    arm.read_joints().unwrap();
    emu.inject(Fault::CorruptReplies {
        id: Some(4),
        count: 100,
    });
    let t = Instant::now();
    let err = arm.read_joints().unwrap_err();
    assert!(
        matches!(
            &err,
            DriverError::BadReply {
                id: 4,
                attempts: 3,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("checksum"), "{err}");
    assert!(t.elapsed() < Duration::from_secs(2));
}

#[test]
fn a_crc_status_error_is_retried_then_reported_as_a_bad_reply() {
    let (emu, mut arm) = connect4();
    // The servo saw a corrupted instruction once: the retry succeeds.
    emu.inject(Fault::CorruptInstructions { id: 3, count: 1 });
    let r = arm
        .link_mut()
        .read(3, reg::PRESENT_POSITION.address, 4, "present_position")
        .unwrap();
    assert_eq!(r.data.len(), 4);
    // Every attempt corrupted: a bad reply naming the servo and the CRC, not a status code.
    emu.inject(Fault::CorruptInstructions { id: 3, count: 100 });
    let err = arm
        .link_mut()
        .read(3, reg::PRESENT_POSITION.address, 4, "present_position")
        .unwrap_err();
    assert!(
        matches!(
            &err,
            DriverError::BadReply {
                id: 3,
                attempts: 3,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("CRC"), "{err}");
}

#[test]
fn silent_servo_times_out_in_bounded_time() {
    let (emu, mut arm) = connect4();
    let now = emu.bus().now();
    emu.inject(Fault::Silent { id: 3, from: now });
    let t = Instant::now();
    let err = arm.read_joints().unwrap_err();
    let elapsed = t.elapsed();
    assert!(
        matches!(
            &err,
            DriverError::NoReply {
                id: 3,
                attempts: 3,
                ..
            }
        ),
        "{err}"
    );
    // 3 attempts of 50 ms, plus scheduling slack.
    assert!(elapsed < Duration::from_millis(600), "{elapsed:?}");
    assert!(err
        .to_string()
        .contains("check power, wiring, id and baud rate"));
}

#[test]
fn delayed_reply_past_timeout_is_retried() {
    let (emu, mut arm) = connect4();
    emu.inject(Fault::DelayReplies {
        id: Some(1),
        count: 1,
        delay: Duration::from_millis(70),
    });
    assert_eq!(arm.read_joints().unwrap().len(), 4);
    // A reply later than every attempt's window is an error, in bounded time.
    emu.inject(Fault::DelayReplies {
        id: Some(1),
        count: 1,
        delay: Duration::from_millis(400),
    });
    let t = Instant::now();
    assert!(matches!(
        arm.read_joints(),
        Err(DriverError::NoReply { id: 1, .. })
    ));
    assert!(
        t.elapsed() < Duration::from_millis(400),
        "{:?}",
        t.elapsed()
    );
}

#[test]
fn status_errors_are_named() {
    let emu = emulator(ServoModel::Xl430W250, &[1]);
    let mut link = ServoLink::open(emu.port(), 1_000_000, FAST).unwrap();
    let err = link
        .write(
            1,
            reg::PRESENT_POSITION.address,
            &[0, 0, 0, 0],
            "present_position",
        )
        .unwrap_err();
    assert!(
        matches!(
            &err,
            DriverError::ServoStatus {
                id: 1,
                code: 7,
                name: "access error",
                ..
            }
        ),
        "{err}"
    );
    let err = link
        .write(
            1,
            reg::GOAL_POSITION.address,
            &5000i32.to_le_bytes(),
            "goal_position",
        )
        .unwrap_err();
    assert!(
        matches!(
            &err,
            DriverError::ServoStatus {
                code: 6,
                name: "data limit error",
                ..
            }
        ),
        "{err}"
    );
    let err = link
        .write(1, reg::OPERATING_MODE.address, &[2], "operating_mode")
        .unwrap_err();
    assert!(
        matches!(
            &err,
            DriverError::ServoStatus {
                code: 4,
                name: "data range error",
                ..
            }
        ),
        "{err}"
    );
    let err = link
        .write(1, reg::GOAL_POSITION.address, &[0, 8], "goal_position")
        .unwrap_err();
    assert!(
        matches!(
            &err,
            DriverError::ServoStatus {
                code: 5,
                name: "data length error",
                ..
            }
        ),
        "{err}"
    );
    assert!(
        err.to_string().contains("write goal_position (116)"),
        "{err}"
    );
    let p = link.ping(1).unwrap();
    assert_eq!((p.model_number, p.firmware), (1060, 45));
    assert_eq!(link.scan().unwrap().len(), 1);
}

#[test]
fn lost_port_is_an_error_not_a_hang() {
    let (emu, mut arm) = connect4();
    emu.stop();
    let t = Instant::now();
    let err = arm.read_joints().unwrap_err();
    assert!(
        matches!(
            err,
            DriverError::PortLost { .. } | DriverError::NoReply { .. }
        ),
        "{err}"
    );
    assert!(t.elapsed() < Duration::from_secs(1));
}

#[test]
fn shutdown_turns_torque_off_only_where_safe() {
    let emu = emulator(ServoModel::Xm430W350, &[1, 2]);
    let mut c = config(&emu, Model::Xm430W350, &[1, 2]);
    c.joints[0].torque_off_on_shutdown = true;
    let mut arm = DynamixelArm::connect(c).unwrap();
    arm.stop().unwrap();
    arm.shutdown().unwrap();
    let bus = emu.bus();
    assert!(!bus.servo(1).unwrap().torque_on());
    assert!(bus.servo(2).unwrap().torque_on());
}

#[test]
fn move_timeout_names_the_stuck_joint() {
    let (emu, mut arm) = connect4();
    // Servo 2's encoder reports a fixed position: it never arrives.
    emu.set_present_override(2, Some(2048));
    let err = arm
        .move_to(&[0.0, 0.4, 0.0, 0.0], Duration::from_millis(150))
        .unwrap_err();
    assert!(
        matches!(&err, DriverError::MoveTimeout { id: 2, .. }),
        "{err}"
    );
}

#[test]
fn present_hook_ties_servos_to_a_model() {
    let (emu, mut arm) = connect4();
    // 3 counts of backlash-like offset on every servo: within a 4-count tolerance.
    emu.set_present_hook(Some(Box::new(|_, p| p - 3.0)));
    let mut c = arm.config().clone();
    c.tolerance = 4.0 * std::f64::consts::TAU / 4096.0;
    drop(arm);
    arm = DynamixelArm::connect(c).unwrap();
    let at = arm
        .move_to(&[0.2, 0.2, 0.2, 0.2], Duration::from_secs(5))
        .unwrap();
    // The goal is 0.2 rad rounded to counts; the present reads 3 counts short of the shaft.
    let goal = arm.config().joints[0].rad_from_counts(arm.config().joints[0].counts_from_rad(0.2));
    assert!(
        at.iter()
            .all(|a| (a - goal).abs() > 1e-3 && (a - goal).abs() <= 4.0 * 0.00154),
        "{at:?}"
    );
}

#[test]
fn port_lost_mid_run_errors_in_bounded_time_and_keeps_the_dataset() {
    use hips::dataset::{read_dataset, DatasetWriter, Phase, SampleRecord};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("samples.jsonl");
    let (emu, mut arm) = connect4();
    let mut w = DatasetWriter::create(&path).unwrap();
    let goals = [
        [0.1, 0.0, 0.0, 0.0],
        [0.1, 0.1, 0.0, 0.0],
        [0.1, 0.1, 0.1, 0.0],
    ];
    let mut written = Vec::new();
    for (i, g) in goals.iter().enumerate() {
        let joints = arm.move_to(g, Duration::from_secs(5)).unwrap();
        let r = SampleRecord {
            index: i,
            phase: Phase::Preplan,
            goal_rad: g.to_vec(),
            joints_rad: joints,
            left_px: Some([100.0 + i as f64, 200.0]),
            right_px: None,
            time_s: i as f64,
            note: String::new(),
            focus: [None, None],
            left_corners_px: None,
            right_corners_px: None,
        };
        w.write(&r).unwrap();
        written.push(r);
    }
    // The adapter is unplugged during the run: the next move fails within a bounded time.
    emu.stop();
    let t = Instant::now();
    let err = arm
        .move_to(&[0.2, 0.2, 0.2, 0.2], Duration::from_secs(5))
        .unwrap_err();
    assert!(
        matches!(
            err,
            DriverError::PortLost { .. } | DriverError::NoReply { .. }
        ),
        "{err}"
    );
    assert!(t.elapsed() < Duration::from_secs(2), "{:?}", t.elapsed());
    // Every sample written before the loss is in the file, intact.
    drop(w);
    assert_eq!(read_dataset(&path).unwrap(), written);
}

#[test]
fn partial_and_bad_header_replies_are_retried_then_reported() {
    let (emu, mut arm) = connect4();
    // One reply cut short, one with a broken header: the retries get the right values.
    let before = arm.read_joints().unwrap();
    emu.inject(Fault::TruncateReplies {
        id: Some(2),
        count: 1,
    });
    assert_eq!(arm.read_joints().unwrap(), before);
    emu.inject(Fault::BadHeaderReplies {
        id: Some(3),
        count: 1,
    });
    assert_eq!(arm.read_joints().unwrap(), before);
    // Every attempt cut short or unreadable: a clear error naming the servo, in bounded time,
    // never a value.
    for fault in [
        Fault::TruncateReplies {
            id: Some(2),
            count: 100,
        },
        Fault::BadHeaderReplies {
            id: Some(2),
            count: 100,
        },
    ] {
        emu.inject(fault);
        let t = Instant::now();
        let err = arm.read_joints().unwrap_err();
        assert!(
            matches!(
                &err,
                DriverError::NoReply { id: 2, .. } | DriverError::BadReply { id: 2, .. }
            ),
            "{err}"
        );
        assert!(t.elapsed() < Duration::from_secs(1), "{:?}", t.elapsed());
        emu.bus().clear_faults();
    }
}

#[test]
fn a_status_error_inside_a_sync_read_names_the_servo() {
    let (emu, mut arm) = connect4();
    emu.inject(Fault::StatusErrorReplies {
        id: 3,
        code: 7,
        count: 1000,
    });
    let err = arm.read_state().unwrap_err();
    emu.bus().clear_faults();
    assert!(
        matches!(err, DriverError::ServoStatus { id: 3, code: 7, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("servo 3"), "{err}");
}

#[test]
fn the_emulator_answers_only_at_its_own_baud() {
    let mut cfg = EmulatorConfig::for_tests(ServoModel::Xm430W350, &[1]);
    cfg.baud_code = 1; // 57600, the factory setting
    let emu = ServoEmulator::start(cfg).unwrap();
    let mut wrong = ServoLink::open(emu.port(), 1_000_000, FAST).unwrap();
    assert!(matches!(
        wrong.ping(1),
        Err(DriverError::NoReply { id: 1, .. })
    ));
    drop(wrong);
    let mut right = ServoLink::open(emu.port(), 57_600, FAST).unwrap();
    assert_eq!(right.ping(1).unwrap().model_number, 1020);
}
