//! A serial arm of X-series Dynamixel servos on one protocol 2.0 bus, implementing
//! [`hips::hardware::Arm`].
//!
//! Connect checks every servo (ping, model, firmware), warns about what slows the bus (Return
//! Delay Time, FTDI latency timer), puts the servos in position mode with the configured
//! profile and turns torque on. Moves are a sync write of Goal Position and sync reads of
//! Moving..Present Position until arrival. A reply with the alert bit stops commanding: the
//! driver reads Hardware Error Status, holds the other servos and reports the servo and bits;
//! only [`DynamixelArm::reboot`] clears it.
//!
//! Stopping (see [`hips::hardware::Arm`]): the move loop checks the arm's [`StopToken`] at
//! every poll (`poll_interval` ≤ 50 ms) and holds or turns torque off; a keeper thread
//! (`dynamixel::keeper`) feeds Bus Watchdog (98) and acts on the token while no move runs. A
//! move that times out or overloads leaves the arm as [`ArmConfig::on_fault`] says. Dropping
//! the arm holds every joint, disarms the watchdog and turns torque off where the config says
//! that is safe. Connect and reconfiguration are in `dynamixel::setup`, the move loop in
//! `dynamixel::motion`.

use std::fmt;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use hips::hardware::{StopLevel, StopToken};

use super::config::ArmConfig;
use super::faults::describe_hardware_error;
use super::keeper::{self, Keeper};
use super::link::{Reply, ServoLink};
use super::motion::{MoveReport, SettleSummary};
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
    /// Bus Watchdog had tripped (register 98 read −1): a host stopped talking to the servo
    /// with torque on. Connect cleared it.
    WatchdogTripped {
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
            Self::WatchdogTripped { id } => write!(
                f,
                "servo {id}: Bus Watchdog had tripped (an earlier host stopped talking with torque on); cleared"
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
    /// What connect wrote to the servos' EEPROM (position, current, PWM, velocity limits), one
    /// line each, for the user to see.
    pub written: Vec<String>,
}

/// State of one joint from one sync read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointState {
    /// Present joint angle (rad).
    pub position: f64,
    /// Present servo position (counts).
    pub counts: i32,
    /// The servo's Moving flag or its profile still running (Moving Status bit 1).
    pub moving: bool,
    /// Present velocity at the joint (rad/s).
    pub velocity: f64,
    /// Present Load / Current register (raw, model dependent).
    pub load_raw: i16,
    /// Load (% of the servo's maximum; see [`super::model::Model::load_percent`]).
    pub load_percent: f64,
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
    pub(super) fn error(self) -> DriverError {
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
    pub(super) link: Arc<Mutex<ServoLink>>,
    pub(super) config: ArmConfig,
    pub(super) report: ConnectReport,
    pub(super) fault: Option<ServoFault>,
    /// Current Limit register (38) per joint, for load in % on current-sensing models.
    pub(super) current_limit_raw: Vec<i64>,
    pub(super) stop: Arc<Mutex<StopToken>>,
    pub(super) keeper: Option<Keeper>,
    /// Set once shutdown has run, so drop does not repeat it.
    pub(super) finished: bool,
    /// The residuals of the last settled move.
    pub(super) last_move: Option<MoveReport>,
    /// Residuals over every settled move.
    pub(super) settling: SettleSummary,
}

pub(super) fn read_u(r: &Reply<Vec<u8>>) -> i64 {
    reg::decode(&r.data)
}

impl DynamixelArm {
    /// Open the port and bring the servos up (see the module docs). Fails before torque is
    /// turned on if a servo is missing, of the wrong model, in hardware error, or set up
    /// differently from what the config expects (Homing Offset, Shutdown).
    pub fn connect(config: ArmConfig) -> Result<Self, DriverError> {
        config.validate()?;
        let link = ServoLink::open(&config.port, config.baud, config.link)?;
        let n = config.joints.len();
        let mut arm = Self {
            link: Arc::new(Mutex::new(link)),
            config,
            report: ConnectReport::default(),
            fault: None,
            current_limit_raw: vec![0; n],
            stop: Arc::new(Mutex::new(StopToken::new())),
            keeper: None,
            finished: true,
            last_move: None,
            settling: SettleSummary::default(),
        };
        arm.bring_up()?;
        arm.finished = false;
        arm.keeper = Some(Keeper::start(
            arm.link.clone(),
            arm.ids(),
            arm.stop.clone(),
            keeper::feed_interval(&arm.config),
        ));
        Ok(arm)
    }

    /// The bus, locked (the keeper thread shares it).
    pub(super) fn bus(&self) -> MutexGuard<'_, ServoLink> {
        keeper::lock(&self.link)
    }

    /// The stop token in force.
    pub fn stop_token(&self) -> StopToken {
        self.stop
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
    }

    pub(super) fn read_reg(&mut self, id: u8, r: reg::Register) -> Result<i64, DriverError> {
        let reply = self.bus().read(id, r.address, r.size, r.name)?;
        if reply.alert {
            return Err(self.on_alert(id));
        }
        Ok(read_u(&reply))
    }

    pub(super) fn write_reg(
        &mut self,
        id: u8,
        r: reg::Register,
        value: i64,
    ) -> Result<(), DriverError> {
        let bytes = reg::encode(value, r.size).ok_or_else(|| DriverError::Config {
            field: r.name.to_string(),
            reason: format!("{value} does not fit in {} bytes", r.size),
        })?;
        let reply = self.bus().write(id, r.address, &bytes, r.name)?;
        if reply.alert {
            return Err(self.on_alert(id));
        }
        Ok(())
    }

    pub(super) fn warn(&mut self, w: BusWarning) {
        tracing::warn!("{w}");
        self.report.warnings.push(w);
    }

    /// Record a fault from servo `id`'s alert bit: read its Hardware Error Status, hold the
    /// arm, and return the error to report.
    pub(super) fn on_alert(&mut self, id: u8) -> DriverError {
        let bits = match self.bus().read(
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

    /// The residual errors of the last settled move (arrival by settling: see the `motion` module).
    pub fn last_move(&self) -> Option<&MoveReport> {
        self.last_move.as_ref()
    }

    /// Residuals over every settled move since connect.
    pub fn settle_summary(&self) -> &SettleSummary {
        &self.settling
    }

    /// The fault that stopped commanding, if any.
    pub fn fault(&self) -> Option<ServoFault> {
        self.fault
    }

    /// The bus, for diagnostics (locked while the guard lives; the keeper thread waits).
    pub fn link_mut(&mut self) -> MutexGuard<'_, ServoLink> {
        self.bus()
    }

    /// One sync read of every joint's state. An alert bit turns into
    /// [`DriverError::HardwareError`] (after holding the other servos).
    pub fn read_state(&mut self) -> Result<Vec<JointState>, DriverError> {
        let ids = self.ids();
        let replies =
            self.bus()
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
            .zip(&self.current_limit_raw)
            .map(|((r, j), &limit)| {
                let d = &r.data;
                let counts = i32::from_le_bytes([d[10], d[11], d[12], d[13]]);
                let vel_units = i32::from_le_bytes([d[6], d[7], d[8], d[9]]);
                JointState {
                    position: j.rad_from_counts(counts),
                    counts,
                    // Moving, or Moving Status bit 1: the profile is still running.
                    moving: d[0] != 0 || d[1] & 0x02 != 0,
                    velocity: j.direction.sign()
                        * f64::from(vel_units)
                        * super::config::PROFILE_VELOCITY_UNIT,
                    load_raw: i16::from_le_bytes([d[4], d[5]]),
                    load_percent: j
                        .model
                        .load_percent(i16::from_le_bytes([d[4], d[5]]), limit),
                }
            })
            .collect())
    }

    /// Check a goal (length, finite, limits) and convert it to counts; nothing is sent.
    pub fn goal_counts(&self, goal_rad: &[f64]) -> Result<Vec<i32>, DriverError> {
        let joints = &self.config.joints;
        crate::goal::check_goal(
            goal_rad,
            joints.iter().map(|j| (j.name.as_str(), j.min, j.max)),
        )?;
        Ok(joints
            .iter()
            .zip(goal_rad)
            .map(|(j, &g)| j.counts_from_rad(g))
            .collect())
    }

    /// Send a goal without waiting (after the same checks as a move).
    pub fn command(&mut self, goal_rad: &[f64]) -> Result<(), DriverError> {
        if let Some(f) = self.fault {
            return Err(f.error());
        }
        let counts = self.goal_counts(goal_rad)?;
        self.command_counts(&counts)
    }

    /// Sync write Goal Position (counts, joint order), checked by the caller.
    pub(super) fn command_counts(&mut self, counts: &[i32]) -> Result<(), DriverError> {
        let data: Vec<(u8, Vec<u8>)> = self
            .ids()
            .into_iter()
            .zip(counts)
            .map(|(id, c)| (id, c.to_le_bytes().to_vec()))
            .collect();
        self.bus().sync_write(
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

    /// Hold every servo where it is (goal = present position).
    pub fn hold(&mut self) -> Result<(), DriverError> {
        let ids = self.ids();
        keeper::hold(&mut self.bus(), &ids)
    }

    /// Stop and hold, disarm Bus Watchdog, then turn torque off on the joints whose config
    /// says that is safe (joints that would fall keep torque on). Dropping the arm does the
    /// same; this form reports errors.
    pub fn shutdown(mut self) -> Result<(), DriverError> {
        self.finish()
    }

    fn finish(&mut self) -> Result<(), DriverError> {
        if self.finished {
            return Ok(());
        }
        self.finished = true;
        if self.settling.moves > 0 {
            tracing::info!("servo settling: {}", self.settling);
        }
        if let Some(k) = self.keeper.take() {
            k.stop();
        }
        // A torque-off asked for (a second signal) wins over holding: the command may be
        // closing the arm while the signal handler waits for a driver to turn torque off.
        let token = self.stop_token();
        if crate::stop::closing_level(&token) == StopLevel::TorqueOff {
            let r = keeper::torque_off(&mut self.bus(), &self.ids());
            token.confirm_torque_off();
            return r;
        }
        let held = self.hold();
        let mut first_err = held.err();
        for j in self.config.joints.clone() {
            let mut bus = self.bus();
            let disarm = bus.write(
                j.id,
                reg::BUS_WATCHDOG.address,
                &[0],
                reg::BUS_WATCHDOG.name,
            );
            if let Err(e) = disarm {
                first_err.get_or_insert(e);
            }
            if j.torque_off_on_shutdown {
                let off = bus.write(
                    j.id,
                    reg::TORQUE_ENABLE.address,
                    &[0],
                    reg::TORQUE_ENABLE.name,
                );
                if let Err(e) = off {
                    first_err.get_or_insert(e);
                }
            }
        }
        first_err.map_or(Ok(()), Err)
    }

    /// Act on a stop request now ([`crate::stop::stop_now`]). Returns the error a move
    /// reports.
    pub(super) fn stop_now(&mut self, token: &StopToken) -> DriverError {
        crate::stop::stop_now(self, token)
    }
}

impl crate::stop::Stoppable for DynamixelArm {
    fn torque_off_all(&mut self) -> Result<(), DriverError> {
        let ids = self.ids();
        keeper::torque_off(&mut self.bus(), &ids)
    }

    fn hold_all(&mut self) -> Result<(), DriverError> {
        self.hold()
    }

    fn positions_rad(&mut self) -> Result<Vec<f64>, DriverError> {
        Ok(self.read_state()?.iter().map(|j| j.position).collect())
    }
}

impl Drop for DynamixelArm {
    /// Hold, disarm the watchdog, torque off where safe (see [`DynamixelArm::shutdown`]); torque
    /// off on every joint if the stop token asks for it.
    fn drop(&mut self) {
        if let Err(e) = self.finish() {
            tracing::warn!("closing the arm: {e}");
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
        let token = self.stop_token();
        if token.is_requested() {
            return Err(self.stop_now(&token));
        }
        if let Some(f) = self.fault {
            return Err(f.error());
        }
        let counts = self.goal_counts(goal_rad)?;
        self.command(goal_rad)?;
        self.wait_arrival(goal_rad, &counts, timeout, &token)
    }

    fn stop(&mut self) -> Result<(), DriverError> {
        self.hold()
    }

    fn torque_off(&mut self) -> Result<(), DriverError> {
        let ids = self.ids();
        keeper::torque_off(&mut self.bus(), &ids)
    }

    fn set_stop_token(&mut self, token: StopToken) {
        *self
            .stop
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = token;
    }
}
