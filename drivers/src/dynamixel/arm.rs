//! A serial arm of X-series Dynamixel servos on one protocol 2.0 bus, implementing
//! [`hips::hardware::Arm`].
//!
//! Connect checks every servo (ping, model, firmware), warns about what slows the bus (Return
//! Delay Time, FTDI latency timer), puts the servos in position mode with the configured
//! profile and turns torque on. Moves are a sync write of Goal Position and sync reads of
//! Moving..Present Position until arrival. A reply with the alert bit stops commanding: the
//! driver reads Hardware Error Status, holds the other servos and reports the servo and bits;
//! only [`DynamixelArm::reboot`] clears it.

use std::fmt;
use std::time::{Duration, Instant};

use super::config::ArmConfig;
use super::faults::describe_hardware_error;
use super::latency::latency_timer;
use super::link::{Reply, ServoLink};
use super::model::model_name;
use super::registers as reg;
use crate::DriverError;

/// One servo found on connect.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServoInfo {
    /// Joint name.
    pub joint: String,
    /// Servo id.
    pub id: u8,
    /// Model Number.
    pub model_number: u16,
    /// Firmware version.
    pub firmware: u8,
    /// Return Delay Time (µs).
    pub return_delay_us: u32,
}

/// Something on the bus that works but should be fixed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BusWarning {
    /// A servo waits before answering; every read pays it.
    ReturnDelay {
        /// Servo id.
        id: u8,
        /// Return Delay Time (µs).
        delay_us: u32,
    },
    /// The USB-serial latency timer is above 1 ms.
    LatencyTimer {
        /// Its value (ms).
        value_ms: u64,
        /// How to fix it.
        fix: String,
    },
    /// Drive Mode has the reverse bit set, so direction is flipped inside the servo too.
    ReverseDriveMode {
        /// Servo id.
        id: u8,
    },
}

impl fmt::Display for BusWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::ReturnDelay { id, delay_us } => write!(
                f,
                "servo {id}: Return Delay Time is {delay_us} us, paid on every reply; \
                 set return_delay_time (register 9) to 0 with torque off: \
                 hips servo write --ids {id} return_delay_time 0"
            ),
            Self::LatencyTimer { value_ms, fix } => {
                write!(f, "USB latency timer is {value_ms} ms (1 ms recommended): {fix}")
            }
            Self::ReverseDriveMode { id } => write!(
                f,
                "servo {id}: Drive Mode reverse bit is set; the joint direction in the config applies on top of it"
            ),
        }
    }
}

/// What connect found.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ConnectReport {
    /// Servos, in joint order.
    pub servos: Vec<ServoInfo>,
    /// Things to fix.
    pub warnings: Vec<BusWarning>,
}

/// State of one joint from one sync read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointState {
    /// Present joint angle (rad).
    pub position: f64,
    /// Present servo position (counts).
    pub counts: i32,
    /// The servo's Moving flag.
    pub moving: bool,
    /// Present velocity at the joint (rad/s).
    pub velocity: f64,
    /// Present Load / Current register (raw, model dependent).
    pub load_raw: i16,
}

/// A servo fault that stopped commanding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServoFault {
    /// Servo id.
    pub id: u8,
    /// Hardware Error Status bits.
    pub bits: u8,
}

impl ServoFault {
    fn error(self) -> DriverError {
        DriverError::HardwareError {
            id: self.id,
            bits: self.bits,
            decoded: describe_hardware_error(self.bits),
        }
    }
}

/// A connected Dynamixel arm.
#[derive(Debug)]
pub struct DynamixelArm {
    link: ServoLink,
    config: ArmConfig,
    report: ConnectReport,
    fault: Option<ServoFault>,
}

fn read_u(r: &Reply<Vec<u8>>) -> i64 {
    reg::decode(&r.data)
}

impl DynamixelArm {
    /// Open the port and bring the servos up (see the module docs). Fails before torque is
    /// turned on if a servo is missing, of the wrong model, or in hardware error.
    pub fn connect(config: ArmConfig) -> Result<Self, DriverError> {
        config.validate()?;
        let link = ServoLink::open(&config.port, config.baud, config.link)?;
        let mut arm = Self {
            link,
            config,
            report: ConnectReport::default(),
            fault: None,
        };
        arm.bring_up()?;
        Ok(arm)
    }

    fn read_reg(&mut self, id: u8, r: reg::Register) -> Result<i64, DriverError> {
        let reply = self.link.read(id, r.address, r.size, r.name)?;
        if reply.alert {
            return Err(self.on_alert(id));
        }
        Ok(read_u(&reply))
    }

    fn write_reg(&mut self, id: u8, r: reg::Register, value: i64) -> Result<(), DriverError> {
        let bytes = reg::encode(value, r.size).ok_or_else(|| DriverError::Config {
            field: r.name.to_string(),
            reason: format!("{value} does not fit in {} bytes", r.size),
        })?;
        let reply = self.link.write(id, r.address, &bytes, r.name)?;
        if reply.alert {
            return Err(self.on_alert(id));
        }
        Ok(())
    }

    fn bring_up(&mut self) -> Result<(), DriverError> {
        if let Some(t) = latency_timer(&self.config.port) {
            if t.value > Duration::from_millis(1) {
                self.warn(BusWarning::LatencyTimer {
                    value_ms: t.value.as_millis() as u64,
                    fix: t.fix(),
                });
            }
        }
        let joints = self.config.joints.clone();
        for j in &joints {
            let ping = self.link.ping(j.id)?;
            if ping.model_number != j.model.number() {
                return Err(DriverError::ModelMismatch {
                    joint: j.name.clone(),
                    id: j.id,
                    expected: j.model.name().to_string(),
                    found: model_name(ping.model_number),
                    found_number: ping.model_number,
                });
            }
            if ping.alert {
                return Err(self.on_alert(j.id));
            }
            let delay_us = self.read_reg(j.id, reg::RETURN_DELAY_TIME)? as u32 * 2;
            if delay_us != 0 {
                self.warn(BusWarning::ReturnDelay { id: j.id, delay_us });
            }
            self.report.servos.push(ServoInfo {
                joint: j.name.clone(),
                id: j.id,
                model_number: ping.model_number,
                firmware: ping.firmware,
                return_delay_us: delay_us,
            });
            // EEPROM settings need torque off; only touch them when they differ.
            let drive_mode = self.read_reg(j.id, reg::DRIVE_MODE)?;
            let mode = self.read_reg(j.id, reg::OPERATING_MODE)?;
            let (lo, hi) = j.limit_counts();
            let limits_differ = j.write_position_limits
                && (self.read_reg(j.id, reg::MIN_POSITION_LIMIT)? != i64::from(lo)
                    || self.read_reg(j.id, reg::MAX_POSITION_LIMIT)? != i64::from(hi));
            if drive_mode & 0x01 != 0 {
                self.warn(BusWarning::ReverseDriveMode { id: j.id });
            }
            let time_based = drive_mode & 0x04 != 0;
            if mode != 3 || limits_differ || time_based {
                self.write_reg(j.id, reg::TORQUE_ENABLE, 0)?;
                if mode != 3 {
                    self.write_reg(j.id, reg::OPERATING_MODE, 3)?;
                }
                if time_based {
                    // Profiles are velocity based in this driver (units rad/s, not ms).
                    self.write_reg(j.id, reg::DRIVE_MODE, drive_mode & !0x04)?;
                }
                if limits_differ {
                    self.write_reg(j.id, reg::MIN_POSITION_LIMIT, i64::from(lo))?;
                    self.write_reg(j.id, reg::MAX_POSITION_LIMIT, i64::from(hi))?;
                }
            }
        }
        let ids = self.ids();
        let pv = self.config.profile_velocity_units();
        let pa = self.config.profile_acceleration_units();
        for &id in &ids {
            self.write_reg(id, reg::PROFILE_VELOCITY, i64::from(pv))?;
            self.write_reg(id, reg::PROFILE_ACCELERATION, i64::from(pa))?;
            self.write_reg(id, reg::TORQUE_ENABLE, 1)?;
        }
        self.read_state()?;
        Ok(())
    }

    fn warn(&mut self, w: BusWarning) {
        tracing::warn!("{w}");
        self.report.warnings.push(w);
    }

    /// Record a fault from servo `id`'s alert bit: read its Hardware Error Status, hold the
    /// arm, and return the error to report.
    fn on_alert(&mut self, id: u8) -> DriverError {
        let bits = match self.link.read(
            id,
            reg::HARDWARE_ERROR_STATUS.address,
            1,
            reg::HARDWARE_ERROR_STATUS.name,
        ) {
            Ok(r) => r.data.first().copied().unwrap_or(0),
            Err(e) => return e,
        };
        let fault = ServoFault { id, bits };
        self.fault = Some(fault);
        tracing::error!("{}", fault.error());
        fault.error()
    }

    /// Servo ids in joint order.
    pub fn ids(&self) -> Vec<u8> {
        self.config.joints.iter().map(|j| j.id).collect()
    }

    /// What connect found (servos, warnings).
    pub fn connect_report(&self) -> &ConnectReport {
        &self.report
    }

    /// The configuration in use.
    pub fn config(&self) -> &ArmConfig {
        &self.config
    }

    /// The fault that stopped commanding, if any.
    pub fn fault(&self) -> Option<ServoFault> {
        self.fault
    }

    /// The bus, for diagnostics.
    pub fn link_mut(&mut self) -> &mut ServoLink {
        &mut self.link
    }

    /// One sync read of every joint's state. An alert bit turns into
    /// [`DriverError::HardwareError`] (after holding the other servos).
    pub fn read_state(&mut self) -> Result<Vec<JointState>, DriverError> {
        let ids = self.ids();
        let replies =
            self.link
                .sync_read(&ids, reg::MOVING.address, 14, "moving..present_position")?;
        if let Some(r) = replies.iter().find(|r| r.alert) {
            let err = self.on_alert(r.id);
            if let Err(e) = self.hold() {
                tracing::error!("could not hold the servos after a fault: {e}");
            }
            return Err(err);
        }
        Ok(replies
            .iter()
            .zip(&self.config.joints)
            .map(|(r, j)| {
                let d = &r.data;
                let counts = i32::from_le_bytes([d[10], d[11], d[12], d[13]]);
                let vel_units = i32::from_le_bytes([d[6], d[7], d[8], d[9]]);
                JointState {
                    position: j.rad_from_counts(counts),
                    counts,
                    moving: d[0] != 0,
                    velocity: j.direction.sign()
                        * f64::from(vel_units)
                        * super::config::PROFILE_VELOCITY_UNIT,
                    load_raw: i16::from_le_bytes([d[4], d[5]]),
                }
            })
            .collect())
    }

    /// Check a goal (length, finite, limits) and convert it to counts; nothing is sent.
    pub fn goal_counts(&self, goal_rad: &[f64]) -> Result<Vec<i32>, DriverError> {
        if goal_rad.len() != self.config.joints.len() {
            return Err(DriverError::Config {
                field: "goal".into(),
                reason: format!(
                    "{} values for {} joints",
                    goal_rad.len(),
                    self.config.joints.len()
                ),
            });
        }
        self.config
            .joints
            .iter()
            .zip(goal_rad)
            .map(|(j, &g)| {
                if !g.is_finite() {
                    return Err(DriverError::NotFinite {
                        what: format!("goal of joint {}", j.name),
                        value: g,
                    });
                }
                if g < j.min || g > j.max {
                    return Err(DriverError::JointLimit {
                        joint: j.name.clone(),
                        goal_rad: g,
                        min_rad: j.min,
                        max_rad: j.max,
                    });
                }
                Ok(j.counts_from_rad(g))
            })
            .collect()
    }

    /// Send a goal without waiting (after the same checks as a move).
    pub fn command(&mut self, goal_rad: &[f64]) -> Result<(), DriverError> {
        if let Some(f) = self.fault {
            return Err(f.error());
        }
        let counts = self.goal_counts(goal_rad)?;
        let data: Vec<(u8, Vec<u8>)> = self
            .ids()
            .into_iter()
            .zip(counts)
            .map(|(id, c)| (id, c.to_le_bytes().to_vec()))
            .collect();
        self.link.sync_write(
            reg::GOAL_POSITION.address,
            4,
            &data,
            reg::GOAL_POSITION.name,
        )
    }

    /// Turn torque on or off on every servo.
    pub fn set_torque(&mut self, on: bool) -> Result<(), DriverError> {
        for id in self.ids() {
            self.write_reg(id, reg::TORQUE_ENABLE, i64::from(on))?;
        }
        Ok(())
    }

    /// Reboot servo `id` (clears its hardware error), then restore its profile and torque.
    /// Only on request: a fault never reboots by itself.
    pub fn reboot(&mut self, id: u8) -> Result<(), DriverError> {
        if !self.ids().contains(&id) {
            return Err(DriverError::Config {
                field: "id".into(),
                reason: format!("servo {id} is not in this arm"),
            });
        }
        self.link.reboot(id)?;
        // A real servo needs a moment to restart before it answers again.
        let deadline = Instant::now() + Duration::from_secs(2);
        loop {
            match self.link.ping(id) {
                Ok(_) => break,
                Err(e) if Instant::now() >= deadline => return Err(e),
                Err(_) => std::thread::sleep(Duration::from_millis(50)),
            }
        }
        if self.fault.is_some_and(|f| f.id == id) {
            self.fault = None;
        }
        self.write_reg(
            id,
            reg::PROFILE_VELOCITY,
            i64::from(self.config.profile_velocity_units()),
        )?;
        self.write_reg(
            id,
            reg::PROFILE_ACCELERATION,
            i64::from(self.config.profile_acceleration_units()),
        )?;
        self.write_reg(id, reg::TORQUE_ENABLE, 1)
    }

    /// Hold every servo where it is (goal = present position).
    pub fn hold(&mut self) -> Result<(), DriverError> {
        let ids = self.ids();
        let replies = self.link.sync_read(
            &ids,
            reg::PRESENT_POSITION.address,
            4,
            reg::PRESENT_POSITION.name,
        )?;
        let data: Vec<(u8, Vec<u8>)> = replies.into_iter().map(|r| (r.id, r.data)).collect();
        self.link.sync_write(
            reg::GOAL_POSITION.address,
            4,
            &data,
            reg::GOAL_POSITION.name,
        )
    }

    /// Stop and hold, then turn torque off on the joints whose config says that is safe.
    /// Joints that would fall keep torque on.
    pub fn shutdown(mut self) -> Result<(), DriverError> {
        let held = self.hold();
        let mut first_err = held.err();
        for j in self.config.joints.clone() {
            if j.torque_off_on_shutdown {
                if let Err(e) = self.link.write(
                    j.id,
                    reg::TORQUE_ENABLE.address,
                    &[0],
                    reg::TORQUE_ENABLE.name,
                ) {
                    first_err.get_or_insert(e);
                }
            }
        }
        first_err.map_or(Ok(()), Err)
    }

    fn wait_arrival(&mut self, goal: &[i32], timeout: Duration) -> Result<Vec<f64>, DriverError> {
        let start = Instant::now();
        let tol = self.config.tolerance;
        loop {
            let state = self.read_state()?;
            let errors: Vec<f64> = state
                .iter()
                .zip(goal)
                .zip(&self.config.joints)
                .map(|((s, &g), j)| (f64::from(s.counts - g) * j.rad_per_count()).abs())
                .collect();
            if errors.iter().all(|&e| e <= tol) && state.iter().all(|s| !s.moving) {
                return Ok(state.iter().map(|s| s.position).collect());
            }
            if start.elapsed() >= timeout {
                let (k, &e) = errors
                    .iter()
                    .enumerate()
                    .max_by(|a, b| a.1.total_cmp(b.1))
                    .unwrap_or((0, &0.0));
                let j = &self.config.joints[k];
                return Err(DriverError::MoveTimeout {
                    timeout_ms: timeout.as_millis() as u64,
                    joint: j.name.clone(),
                    id: j.id,
                    error_rad: e,
                    tolerance_rad: tol,
                });
            }
            std::thread::sleep(self.config.poll_interval);
        }
    }
}

impl hips::hardware::Arm for DynamixelArm {
    type Error = DriverError;

    fn joint_count(&self) -> usize {
        self.config.joints.len()
    }

    fn read_joints(&mut self) -> Result<Vec<f64>, DriverError> {
        Ok(self.read_state()?.iter().map(|s| s.position).collect())
    }

    fn move_to(&mut self, goal_rad: &[f64], timeout: Duration) -> Result<Vec<f64>, DriverError> {
        if let Some(f) = self.fault {
            return Err(f.error());
        }
        let counts = self.goal_counts(goal_rad)?;
        self.command(goal_rad)?;
        self.wait_arrival(&counts, timeout)
    }

    fn stop(&mut self) -> Result<(), DriverError> {
        self.hold()
    }
}
