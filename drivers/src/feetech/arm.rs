//! A serial arm of Feetech STS/SMS or SCS servos on one bus, implementing
//! [`hips::hardware::Arm`].
//!
//! Connect checks every servo (ping and its alarm bits, model number, baud code, return
//! delay, operating mode), writes the joint limits into the servos' Min/Max Position Limit
//! under the Lock register when they differ, sets the torque limit, and turns torque on
//! holding the present position. A move is one sync write of acceleration, goal position and
//! goal speed, then a polling loop of state reads (position, speed, load, current, moving)
//! that ends on arrival, on a stop request, on a protective stop (load above the limit too long), on the
//! timeout, or on an alarm bit in any reply. Alarms stop commanding and hold the other servos.
//!
//! Stops follow [`hips::hardware::StopToken`]: a move checks the token before it sends and at
//! every poll (≤ 50 ms apart); `Hold` writes goal = present, `TorqueOff` turns every joint limp
//! and confirms it on the token.
//!
//! The STS has no bus watchdog (the Dynamixel's register 98): a servo keeps its last goal and
//! torque when the host goes away. What hips does instead: [`FeetechArm`] holds (goal =
//! present) and turns torque off where the config says it is safe when it is dropped (normal
//! exit, error unwinding); a signal during a move is acted on at the next poll, and between
//! moves by the idle keeper ([`super::keeper`]), which also watches load and alarm bits at
//! rest. The gap: a killed process (SIGKILL, a crash, a pulled USB cable) leaves the servos at
//! their last goal with torque on. The last goal is where the arm was already going (inside the
//! joint limits, which the servos also hold in EEPROM), never further.

use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use hips::hardware::{StopLevel, StopToken};

use super::alarms::{alarm_hints, describe_alarm};
use super::config::ArmConfig;
use super::encoding::ByteOrder;
use super::keeper::{self, Keeper, Shared, Watch};
use super::link::{FeetechLink, Reply};
use super::model::Family;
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
    /// Return delay (µs).
    pub return_delay_us: u32,
    /// The servo's Homing Offset (counts; STS only, 0 for SCS).
    pub homing_offset: i32,
    /// Whether connect rewrote EEPROM (mode or limits) on this servo.
    pub eeprom_written: bool,
}

/// What connect found.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ConnectReport {
    /// Servos, in joint order.
    pub servos: Vec<ServoInfo>,
    /// Things that work but should be fixed, as sentences.
    pub warnings: Vec<String>,
}

/// State of one joint from one read.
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
    /// Present load, signed fraction of the maximum torque (−1..=1).
    pub load: f64,
    /// Present motor current (A; STS only, 0 for SCS).
    pub current_a: f64,
    /// Present temperature (°C).
    pub temperature_c: f64,
    /// Present supply voltage (V).
    pub voltage_v: f64,
}

/// The alarm that stopped commanding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServoFault {
    /// Servo id.
    pub id: u8,
    /// Alarm bits.
    pub bits: u8,
    /// The transaction that reported it.
    pub what: String,
}

impl ServoFault {
    fn error(&self) -> DriverError {
        DriverError::ServoAlarm {
            id: self.id,
            bits: self.bits,
            decoded: describe_alarm(self.bits),
            what: self.what.clone(),
            hint: alarm_hints(self.bits),
        }
    }
}

/// Present Current unit of STS servos (A per count).
pub const CURRENT_UNIT_A: f64 = 0.0065;

/// Baud rate (bit/s) of a Feetech baud code.
pub fn baud_of_code(code: u8) -> Option<u32> {
    Some(match code {
        0 => 1_000_000,
        1 => 500_000,
        2 => 250_000,
        3 => 128_000,
        4 => 115_200,
        5 => 76_800,
        6 => 57_600,
        7 => 38_400,
        _ => return None,
    })
}

/// A connected Feetech arm. Dropping it holds the arm and turns torque off where safe.
#[derive(Debug)]
pub struct FeetechArm {
    link: Arc<Mutex<FeetechLink>>,
    shared: Arc<Shared>,
    keeper: Option<Keeper>,
    pub(super) config: ArmConfig,
    pub(super) family: Family,
    pub(super) report: ConnectReport,
    fault: Option<ServoFault>,
    pub(super) stop: StopToken,
    shut_down: bool,
}

impl FeetechArm {
    /// Open the port and bring the servos up (see the module docs). Fails before torque is
    /// turned on if a servo is missing, of the wrong model, at another baud code, or in alarm.
    pub fn connect(config: ArmConfig) -> Result<Self, DriverError> {
        config.validate()?;
        let link = FeetechLink::open(&config.port, config.baud, config.link)?;
        let family = config.joints[0].model.family();
        let mut arm = Self {
            link: Arc::new(Mutex::new(link)),
            shared: Arc::new(Shared::default()),
            keeper: None,
            config,
            family,
            report: ConnectReport::default(),
            fault: None,
            stop: StopToken::new(),
            shut_down: false,
        };
        arm.bring_up()?;
        if !arm.config.idle_interval.is_zero() {
            let watch = Watch {
                ids: arm.ids(),
                names: arm.config.joints.iter().map(|j| j.name.clone()).collect(),
                family: arm.family,
                max_load_percent: arm.config.max_load_percent,
                overload_time: arm.config.overload_time,
                on_fault: arm.config.on_fault,
                every: arm.config.idle_interval,
                tolerance_counts: arm
                    .config
                    .joints
                    .iter()
                    .map(|j| (arm.config.tolerance / j.rad_per_count()).round() as i32)
                    .max()
                    .unwrap_or(3),
            };
            arm.keeper = Some(Keeper::start(arm.link.clone(), arm.shared.clone(), watch));
        }
        Ok(arm)
    }

    /// The bus, locked (the keeper thread shares it).
    pub(super) fn bus(&self) -> MutexGuard<'_, FeetechLink> {
        keeper::lock(&self.link)
    }

    /// What the idle keeper did while the arm was at rest (overloads), oldest first.
    pub fn idle_events(&self) -> Vec<String> {
        self.shared.idle_events()
    }

    /// Take an alarm the keeper saw at rest as the arm's fault.
    fn take_keeper_fault(&mut self) {
        if let Some(f) = keeper::lock(&self.shared.fault).take() {
            self.fault.get_or_insert(f);
        }
    }

    fn stop_keeper(&mut self) {
        drop(self.keeper.take());
    }

    fn order(&self) -> ByteOrder {
        self.family.byte_order()
    }

    /// Servo ids in joint order.
    pub fn ids(&self) -> Vec<u8> {
        self.config.joints.iter().map(|j| j.id).collect()
    }

    /// What connect found.
    pub fn connect_report(&self) -> &ConnectReport {
        &self.report
    }

    /// The configuration in use.
    pub fn config(&self) -> &ArmConfig {
        &self.config
    }

    /// The alarm that stopped commanding, if any.
    pub fn fault(&self) -> Option<&ServoFault> {
        self.fault.as_ref()
    }

    /// The bus, for diagnostics (locked while the guard lives; the keeper waits).
    pub fn link_mut(&mut self) -> MutexGuard<'_, FeetechLink> {
        self.bus()
    }

    /// Read one register of servo `id`; alarm bits in the reply become an error.
    pub fn read_reg(&mut self, id: u8, r: reg::Register) -> Result<i32, DriverError> {
        let reply = self.bus().read(id, r.address, r.size, r.name)?;
        self.check_alarm(&reply, &format!("read {}", r.name))?;
        Ok(r.decode(&reply.data, self.order()))
    }

    /// Write one register of servo `id`; alarm bits in the reply become an error.
    pub fn write_reg(&mut self, id: u8, r: reg::Register, value: i32) -> Result<(), DriverError> {
        let bytes = r
            .encode(value, self.order())
            .ok_or_else(|| DriverError::Config {
                field: r.name.to_string(),
                reason: format!(
                    "{value} does not fit in register {} ({} bytes)",
                    r.address, r.size
                ),
            })?;
        let reply = self.bus().write(id, r.address, &bytes, r.name)?;
        self.check_alarm(&reply, &format!("write {}", r.name))
    }

    pub(super) fn check_alarm<T>(
        &mut self,
        reply: &Reply<T>,
        what: &str,
    ) -> Result<(), DriverError> {
        if reply.alarm == 0 {
            return Ok(());
        }
        let fault = ServoFault {
            id: reply.id,
            bits: reply.alarm,
            what: what.to_string(),
        };
        let err = fault.error();
        tracing::error!("{err}");
        self.fault = Some(fault);
        Err(err)
    }

    pub(super) fn warn(&mut self, w: String) {
        tracing::warn!("{w}");
        self.report.warnings.push(w);
    }

    /// Write EEPROM registers of servo `id` under the Lock register: torque off, unlock,
    /// write, lock again (so the values survive a power cycle and stray writes cannot change them).
    pub fn write_eeprom(
        &mut self,
        id: u8,
        writes: &[(reg::Register, i32)],
    ) -> Result<(), DriverError> {
        let lock = reg::lock(self.family);
        self.write_reg(id, reg::TORQUE_ENABLE, 0)?;
        self.write_reg(id, lock, 0)?;
        let mut result = Ok(());
        for &(r, v) in writes {
            if let Err(e) = self.write_reg(id, r, v) {
                result = Err(e);
                break;
            }
        }
        let relock = self.write_reg(id, lock, 1);
        result.and(relock)
    }

    fn state_len(&self) -> u8 {
        match self.family {
            // present position (56) .. present current (69-70)
            Family::Sts => 15,
            // present position (56) .. moving (66)
            Family::Scs => 11,
        }
    }

    fn read_block(
        &mut self,
        address: u8,
        len: u8,
        what: &str,
    ) -> Result<Vec<Reply<Vec<u8>>>, DriverError> {
        let ids = self.ids();
        if self.family.has_sync_read() {
            self.bus().sync_read(&ids, address, len, what)
        } else {
            self.bus().read_each(&ids, address, len, what)
        }
    }

    /// One read of every joint's state (a sync read on STS, one read per servo on SCS). An alarm
    /// bit in any reply turns into [`DriverError::ServoAlarm`] after holding the servos.
    pub fn read_state(&mut self) -> Result<Vec<JointState>, DriverError> {
        let replies = self.read_block(56, self.state_len(), "present_position..")?;
        let order = self.order();
        let states: Vec<JointState> = replies
            .iter()
            .zip(&self.config.joints)
            .map(|(r, j)| {
                let at = |reg: reg::Register| {
                    let off = usize::from(reg.address - 56);
                    r.data
                        .get(off..off + usize::from(reg.size))
                        .map_or(0, |b| reg.decode(b, order))
                };
                let counts = at(reg::PRESENT_POSITION);
                JointState {
                    position: j.rad_from_counts(counts),
                    counts,
                    moving: at(reg::MOVING) != 0,
                    velocity: j.direction.sign()
                        * f64::from(at(reg::PRESENT_SPEED))
                        * j.rad_per_count(),
                    load: f64::from(at(reg::PRESENT_LOAD)) / 1000.0,
                    current_a: f64::from(at(reg::PRESENT_CURRENT)) * CURRENT_UNIT_A,
                    temperature_c: f64::from(at(reg::PRESENT_TEMPERATURE)),
                    voltage_v: f64::from(at(reg::PRESENT_VOLTAGE)) / 10.0,
                }
            })
            .collect();
        if let Some(r) = replies.iter().find(|r| r.alarm != 0) {
            let fault = ServoFault {
                id: r.id,
                bits: r.alarm,
                what: "state read".into(),
            };
            let err = fault.error();
            tracing::error!("{err}");
            self.fault = Some(fault);
            let counts: Vec<i32> = states.iter().map(|s| s.counts).collect();
            if let Err(e) = self.write_goals(&counts) {
                tracing::error!("could not hold the servos after an alarm: {e}");
            }
            return Err(err);
        }
        Ok(states)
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

    /// Sync write of goal position only (speed and acceleration unchanged).
    fn write_goals(&mut self, counts: &[i32]) -> Result<(), DriverError> {
        let order = self.order();
        let mut data = Vec::with_capacity(counts.len());
        for (&id, &c) in self.ids().iter().zip(counts) {
            let bytes = reg::GOAL_POSITION
                .encode(c, order)
                .ok_or_else(|| DriverError::Config {
                    field: "goal_position".into(),
                    reason: format!("servo {id}: {c} counts does not fit"),
                })?;
            data.push((id, bytes));
        }
        self.bus().sync_write(
            reg::GOAL_POSITION.address,
            2,
            &data,
            reg::GOAL_POSITION.name,
        )
    }

    /// Send a goal without waiting, after the same checks as a move: one sync write of
    /// acceleration, goal position, goal time (0) and goal speed (addresses 41..=47).
    pub fn command(&mut self, goal_rad: &[f64]) -> Result<(), DriverError> {
        self.take_keeper_fault();
        if let Some(f) = &self.fault {
            return Err(f.error());
        }
        let counts = self.goal_counts(goal_rad)?;
        let order = self.order();
        let mut data = Vec::with_capacity(counts.len());
        for (k, (&id, &c)) in self.ids().iter().zip(&counts).enumerate() {
            let mut bytes = vec![self.config.acceleration_units(k)];
            let goal = reg::GOAL_POSITION.encode(c, order);
            let time = reg::GOAL_TIME.encode(0, order);
            let speed = reg::GOAL_SPEED.encode(self.config.speed_units(k), order);
            let (Some(goal), Some(time), Some(speed)) = (goal, time, speed) else {
                return Err(DriverError::Config {
                    field: "goal".into(),
                    reason: format!("servo {id}: goal {c} counts or its speed does not fit"),
                });
            };
            bytes.extend(goal);
            bytes.extend(time);
            bytes.extend(speed);
            data.push((id, bytes));
        }
        self.bus().sync_write(
            reg::ACCELERATION.address,
            7,
            &data,
            "acceleration..goal_speed",
        )
    }

    /// Hold every servo where it is (goal = present position).
    pub fn hold(&mut self) -> Result<(), DriverError> {
        let replies =
            self.read_block(reg::PRESENT_POSITION.address, 2, reg::PRESENT_POSITION.name)?;
        let order = self.order();
        let counts: Vec<i32> = replies
            .iter()
            .map(|r| reg::PRESENT_POSITION.decode(&r.data, order))
            .collect();
        self.write_goals(&counts)
    }

    /// Turn torque on or off on every servo.
    pub fn set_torque(&mut self, on: bool) -> Result<(), DriverError> {
        for id in self.ids() {
            self.write_reg(id, reg::TORQUE_ENABLE, i32::from(on))?;
        }
        Ok(())
    }

    /// Turn torque off on the joints whose config says it is safe; hold the others.
    /// A torque-off asked for on the stop token (a second signal) wins: the command may be
    /// closing the arm while the signal handler waits for a driver to turn torque off.
    fn release_safe_joints(&mut self) -> Result<(), DriverError> {
        if crate::stop::closing_level(&self.stop) == StopLevel::TorqueOff {
            let r = self.all_torque_off();
            self.stop.confirm_torque_off();
            return r;
        }
        let held = self.hold();
        let mut first_err = held.err();
        for j in self.config.joints.clone() {
            if j.torque_off_on_shutdown {
                if let Err(e) = self.bus().write(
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

    /// Clear a recorded alarm after its cause is fixed: hold at present and turn torque back on
    /// (the STS clears overload when torque is re-enabled; other alarms clear with their cause).
    pub fn clear_fault(&mut self) -> Result<(), DriverError> {
        self.take_keeper_fault();
        self.fault = None;
        self.hold()?;
        self.set_torque(true)
    }

    /// Stop and hold, then turn torque off on the joints whose config says that is safe.
    pub fn shutdown(mut self) -> Result<(), DriverError> {
        self.stop_keeper();
        self.shut_down = true;
        self.release_safe_joints()
    }
}

impl crate::stop::Stoppable for FeetechArm {
    fn torque_off_all(&mut self) -> Result<(), DriverError> {
        self.all_torque_off()
    }

    fn hold_all(&mut self) -> Result<(), DriverError> {
        self.hold()
    }

    fn positions_rad(&mut self) -> Result<Vec<f64>, DriverError> {
        Ok(self.read_state()?.iter().map(|j| j.position).collect())
    }
}

impl Drop for FeetechArm {
    fn drop(&mut self) {
        self.stop_keeper();
        if self.shut_down {
            return;
        }
        if let Err(e) = self.release_safe_joints() {
            tracing::warn!("dropping the Feetech arm: could not hold/release the servos: {e}");
        }
    }
}

impl hips::hardware::Arm for FeetechArm {
    type Error = DriverError;

    fn joint_count(&self) -> usize {
        self.config.joints.len()
    }

    fn read_joints(&mut self) -> Result<Vec<f64>, DriverError> {
        Ok(self.read_state()?.iter().map(|s| s.position).collect())
    }

    fn move_to(&mut self, goal_rad: &[f64], timeout: Duration) -> Result<Vec<f64>, DriverError> {
        if self.stop.is_requested() {
            return Err(self.stop_now());
        }
        self.take_keeper_fault();
        if let Some(f) = &self.fault {
            return Err(f.error());
        }
        let counts = self.goal_counts(goal_rad)?;
        // The keeper stays out of the way while the move polls (it would only repeat it).
        self.shared.busy.store(true, Ordering::SeqCst);
        let r = self
            .command(goal_rad)
            .and_then(|()| self.wait_arrival(goal_rad, &counts, timeout));
        self.shared.busy.store(false, Ordering::SeqCst);
        r
    }

    fn stop(&mut self) -> Result<(), DriverError> {
        self.hold()
    }

    fn torque_off(&mut self) -> Result<(), DriverError> {
        self.all_torque_off()
    }

    fn set_stop_token(&mut self, token: StopToken) {
        *keeper::lock(&self.shared.stop) = token.clone();
        self.stop = token;
    }
}
