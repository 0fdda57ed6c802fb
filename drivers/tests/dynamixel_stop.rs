//! Stopping a Dynamixel arm, against the byte-level emulator over a pty: a stop request during
//! a move, torque off while idle, Bus Watchdog armed / cleared, a stalled servo caught by the
//! load watch or the timeout, the EEPROM limits written at connect, Homing Offset checked, and
//! a rebooted joint configured again. Timings are printed (`--nocapture`), not asserted beyond
//! generous bounds.

use std::time::{Duration, Instant};

use drivers::dynamixel::{
    registers as reg, ArmConfig, BusWarning, DynamixelArm, FaultAction, JointConfig, LinkOptions,
    Model,
};
use drivers::DriverError;
use hips::hardware::{Arm, StopToken};
use mock_hw::servo_emu::{ClockMode, EmulatorConfig, ServoEmulator, ServoModel};

const FAST: LinkOptions = LinkOptions {
    response_timeout: Duration::from_millis(50),
    retries: 2,
};

/// Servos on the wall clock, so motion, load and timeouts run in real time.
fn emulator(model: ServoModel, ids: &[u8]) -> ServoEmulator {
    let mut c = EmulatorConfig::for_tests(model, ids);
    c.clock = ClockMode::RealTime;
    ServoEmulator::start(c).unwrap()
}

fn config(emu: &ServoEmulator, model: Model, ids: &[u8]) -> ArmConfig {
    let joints = ids
        .iter()
        .map(|&id| JointConfig::new(&format!("j{id}"), id, model))
        .collect();
    let mut c = ArmConfig::new(emu.port(), joints);
    c.link = FAST;
    c.poll_interval = Duration::from_millis(5);
    c.profile_velocity = 0.5;
    c
}

fn goal_equals_present(emu: &ServoEmulator, id: u8) -> bool {
    // A sync write has no reply: give the emulator's thread a moment to read it off the pty.
    let start = Instant::now();
    loop {
        let held = {
            let bus = emu.bus();
            let s = bus.servo(id).unwrap();
            (s.goal() - s.present()).abs() <= 1
        };
        if held || start.elapsed() > Duration::from_millis(200) {
            return held;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn a_stop_request_during_a_move_holds_within_one_poll() {
    let emu = emulator(ServoModel::Xm430W350, &[1, 2]);
    let mut arm = DynamixelArm::connect(config(&emu, Model::Xm430W350, &[1, 2])).unwrap();
    let token = StopToken::new();
    arm.set_stop_token(token.clone());
    let asker = token.clone();
    let t = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(300));
        asker.request_hold();
        Instant::now()
    });
    let err = arm
        .move_to(&[1.0, -1.0], Duration::from_secs(10))
        .unwrap_err();
    let returned = Instant::now();
    let asked = t.join().unwrap();
    let to_hold = returned - asked;
    println!(
        "stop request to held and returned: {:.1} ms",
        to_hold.as_secs_f64() * 1e3
    );
    assert!(
        matches!(&err, DriverError::Stopped { joints_deg, .. } if joints_deg.len() == 2),
        "{err}"
    );
    assert!(to_hold < Duration::from_millis(500), "{to_hold:?}");
    for id in [1, 2] {
        assert!(goal_equals_present(&emu, id), "servo {id} not held");
        assert!(emu.bus().servo(id).unwrap().torque_on());
    }
    let at = arm.read_joints().unwrap();
    assert!(at[0] > 0.02 && at[0] < 0.9, "{at:?}");
    // Further moves are refused while the request stands.
    assert!(matches!(
        arm.move_to(&[0.0, 0.0], Duration::from_secs(1)),
        Err(DriverError::Stopped { .. })
    ));
}

#[test]
fn a_torque_off_request_while_idle_is_done_by_the_keeper() {
    let emu = emulator(ServoModel::Xm430W350, &[1, 2, 3]);
    let mut arm = DynamixelArm::connect(config(&emu, Model::Xm430W350, &[1, 2, 3])).unwrap();
    let token = StopToken::new();
    arm.set_stop_token(token.clone());
    let asked = Instant::now();
    token.request_torque_off();
    while !token.torque_off_confirmed() && asked.elapsed() < Duration::from_secs(2) {
        std::thread::sleep(Duration::from_millis(1));
    }
    println!(
        "idle torque-off confirmed after {:.1} ms",
        asked.elapsed().as_secs_f64() * 1e3
    );
    assert!(token.torque_off_confirmed());
    // A sync write has no reply: give the emulator's thread a moment to read it off the pty.
    let start = Instant::now();
    while emu.bus().servos().iter().any(|s| s.torque_on()) {
        assert!(
            start.elapsed() < Duration::from_millis(500),
            "torque still on"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn bus_watchdog_is_armed_kept_fed_and_cleared_at_connect_when_tripped() {
    let emu = emulator(ServoModel::Xm430W350, &[1, 2]);
    // A previous host died with torque on: servo 2's watchdog reads -1.
    emu.bus()
        .servo_mut(2)
        .unwrap()
        .set_register(reg::BUS_WATCHDOG.address, 1, 255);
    let arm = DynamixelArm::connect(config(&emu, Model::Xm430W350, &[1, 2])).unwrap();
    assert!(
        arm.connect_report()
            .warnings
            .contains(&BusWarning::WatchdogTripped { id: 2 }),
        "{:?}",
        arm.connect_report().warnings
    );
    // 100 ms = 5 units, on every servo; idle for 0.4 s the keeper keeps it from tripping.
    std::thread::sleep(Duration::from_millis(400));
    for s in emu.bus().servos() {
        assert_eq!(s.register(reg::BUS_WATCHDOG.address, 1), 5);
        assert!(!s.watchdog_tripped() && s.torque_on());
    }
    // A clean close disarms it (and holds).
    drop(arm);
    std::thread::sleep(Duration::from_millis(300));
    for s in emu.bus().servos() {
        assert_eq!(s.register(reg::BUS_WATCHDOG.address, 1), 0);
        assert!(s.torque_on() && (s.goal() - s.present()).abs() <= 1);
    }
}

#[test]
fn a_stalled_joint_is_stopped_by_the_load_watch() {
    let emu = emulator(ServoModel::Xm430W350, &[1, 2]);
    let mut c = config(&emu, Model::Xm430W350, &[1, 2]);
    c.max_load_percent = Some(80.0);
    c.overload_time = Duration::from_millis(100);
    let mut arm = DynamixelArm::connect(c).unwrap();
    emu.set_stalled(2, true);
    let start = Instant::now();
    let err = arm
        .move_to(&[0.5, 0.5], Duration::from_secs(5))
        .unwrap_err();
    println!(
        "stall to protective stop: {:.0} ms",
        start.elapsed().as_secs_f64() * 1e3
    );
    match &err {
        DriverError::Overload {
            id, joint, after, ..
        } => assert!(
            *id == 2 && joint == "j2" && after.contains("holding"),
            "{err}"
        ),
        e => panic!("{e}"),
    }
    assert!(start.elapsed() < Duration::from_secs(1));
    assert!(goal_equals_present(&emu, 2) && goal_equals_present(&emu, 1));
    // Before the servo's own Overload alarm (1 s at the limit).
    assert_eq!(emu.bus().servo(2).unwrap().hardware_error(), 0);
}

#[test]
fn a_timed_out_move_is_held_or_limp_and_names_goal_present_and_load() {
    let emu = emulator(ServoModel::Xm430W350, &[1, 2]);
    let mut arm = DynamixelArm::connect(config(&emu, Model::Xm430W350, &[1, 2])).unwrap();
    emu.set_stalled(1, true);
    let start = Instant::now();
    let err = arm
        .move_to(&[0.3, 0.0], Duration::from_millis(400))
        .unwrap_err();
    println!(
        "stall to timeout error: {:.0} ms ({err})",
        start.elapsed().as_secs_f64() * 1e3
    );
    match &err {
        DriverError::MoveTimeout {
            id,
            goal_deg,
            present_deg,
            load_percent,
            after,
            ..
        } => {
            assert_eq!(*id, 1);
            assert!((goal_deg - 0.3f64.to_degrees()).abs() < 1e-9);
            assert!(present_deg.abs() < 0.2, "{present_deg}");
            assert!(*load_percent > 90.0, "{load_percent}");
            assert_eq!(after, "holding where it is");
        }
        e => panic!("{e}"),
    }
    assert!(goal_equals_present(&emu, 1));
    drop(arm);

    let mut c = config(&emu, Model::Xm430W350, &[1, 2]);
    c.on_fault = FaultAction::TorqueOff;
    let mut arm = DynamixelArm::connect(c).unwrap();
    let err = arm
        .move_to(&[0.3, 0.0], Duration::from_millis(200))
        .unwrap_err();
    assert!(err.to_string().contains("torque turned off"), "{err}");
    std::thread::sleep(Duration::from_millis(50));
    assert!(emu.bus().servos().iter().all(|s| !s.torque_on()));
}

#[test]
fn connect_writes_the_limits_and_skips_a_register_the_model_lacks() {
    let emu = emulator(ServoModel::Xm430W350, &[1]);
    let mut c = config(&emu, Model::Xm430W350, &[1]);
    c.current_limit_a = Some(1.0);
    c.pwm_limit_percent = Some(50.0);
    c.velocity_limit = Some(2.0);
    c.joints[0].min = -1.0;
    c.joints[0].max = 0.5;
    let arm = DynamixelArm::connect(c).unwrap();
    let written = arm.connect_report().written.join("\n");
    for name in [
        "min_position_limit",
        "max_position_limit",
        "current_limit",
        "pwm_limit",
        "velocity_limit",
    ] {
        assert!(written.contains(name), "{written}");
    }
    {
        let bus = emu.bus();
        let s = bus.servo(1).unwrap();
        assert_eq!(s.register(38, 2), 372); // 1 A / 2.69 mA
        assert_eq!(s.register(36, 2), 442); // 50 % / 0.113 %
        assert_eq!(s.register(44, 4), 83); // 2 rad/s / 0.02398 rad/s
        assert_eq!(s.register(52, 4), 2048 - 652);
        assert_eq!(s.register(48, 4), 2048 + 326);
        assert!(s.torque_on());
    }
    drop(arm);

    let emu = emulator(ServoModel::Xl430W250, &[1]);
    let mut c = config(&emu, Model::Xl430W250, &[1]);
    c.current_limit_a = Some(1.0);
    let arm = DynamixelArm::connect(c).unwrap();
    assert!(
        !arm.connect_report()
            .written
            .join("\n")
            .contains("current_limit"),
        "{:?}",
        arm.connect_report().written
    );
}

#[test]
fn a_homing_offset_the_rig_does_not_expect_is_refused() {
    let emu = emulator(ServoModel::Xm430W350, &[1, 2]);
    emu.bus().servo_mut(2).unwrap().set_register(20, 4, 100);
    let err = DynamixelArm::connect(config(&emu, Model::Xm430W350, &[1, 2])).unwrap_err();
    let s = err.to_string();
    assert!(
        s.contains("servo 2") && s.contains("homing_offset") && s.contains("100"),
        "{s}"
    );
    let mut c = config(&emu, Model::Xm430W350, &[1, 2]);
    c.joints[1].homing_offset_counts = 100;
    c.joints[1].shutdown_bits = Some(0x24);
    let err = DynamixelArm::connect(c).unwrap_err().to_string();
    assert!(err.contains("shutdown") && err.contains("0x34"), "{err}");
}

#[test]
fn a_rebooted_joint_is_configured_again_and_held() {
    let emu = emulator(ServoModel::Xm430W350, &[1, 2]);
    let mut arm = DynamixelArm::connect(config(&emu, Model::Xm430W350, &[1, 2])).unwrap();
    arm.move_to(&[0.1, 0.1], Duration::from_secs(5)).unwrap();
    emu.raise_alarm(2, mock_hw::servo_emu::hardware_error::OVERLOAD);
    assert!(arm.move_to(&[0.0, 0.0], Duration::from_secs(5)).is_err());
    arm.reboot(2).unwrap();
    {
        let bus = emu.bus();
        let s = bus.servo(2).unwrap();
        assert!(s.torque_on() && s.hardware_error() == 0);
        assert_eq!(s.register(reg::BUS_WATCHDOG.address, 1), 5);
        assert_eq!(s.register(reg::PROFILE_VELOCITY.address, 4), 21);
        assert!((s.goal() - s.present()).abs() <= 1);
    }
    arm.move_to(&[0.0, 0.0], Duration::from_secs(5)).unwrap();
}
