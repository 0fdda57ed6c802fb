//! One emulated Feetech servo: its control table under the Lock register, motion toward the
//! goal at the goal speed and acceleration, backlash between motor and output, load and
//! current, a blocked shaft (stall) that ends in an overload alarm, and alarm bits.
//!
//! Positions are counts (4096 per turn on the STS3215), speeds counts/s, time seconds of the
//! emulator's clock. The encoder reads the output shaft: present = output − homing offset.

use super::table::{at, FeetechModel, Table, SRAM_START};

/// Alarm bits (Status register 65 and the status packet's error byte).
#[allow(missing_docs)]
pub mod alarm {
    pub const VOLTAGE: u8 = 0x01;
    pub const ANGLE_SENSOR: u8 = 0x02;
    pub const OVERHEAT: u8 = 0x04;
    pub const OVER_CURRENT: u8 = 0x08;
    pub const OVERLOAD: u8 = 0x20;
}

/// Fastest goal speed (counts/s), used when the goal speed is 0.
pub const MAX_SPEED: f64 = 3400.0;
/// Acceleration used when the Acceleration register is 0 (counts/s²): effectively a step.
pub const MAX_ACCELERATION: f64 = 1.0e6;
/// Emulator seconds a blocked shaft may push at its torque limit before the overload alarm.
pub const OVERLOAD_AFTER_S: f64 = 2.0;

/// One emulated servo.
#[derive(Debug, Clone)]
pub struct FeetechServo {
    table: Table,
    saved: [u8; SRAM_START as usize],
    motor: f64,
    velocity: f64,
    output: f64,
    backlash: f64,
    /// Obstacle position (output counts) and the side (+1/−1) the output is on.
    block: Option<(f64, f64)>,
    pushing_s: f64,
    registered: Option<(u8, Vec<u8>)>,
}

impl FeetechServo {
    /// A servo at factory settings with `id` and baud code `baud`, its output at `start` counts.
    pub fn new(model: FeetechModel, id: u8, baud: u8, start: i32) -> Self {
        let table = Table::factory(model, id, baud);
        let saved = table.eeprom();
        let mut s = Self {
            table,
            saved,
            motor: f64::from(start),
            velocity: 0.0,
            output: f64::from(start),
            backlash: 0.0,
            block: None,
            pushing_s: 0.0,
            registered: None,
        };
        s.table.set_signed(at::GOAL, 15, start);
        s.refresh(0.0);
        s
    }

    /// The model.
    pub fn model(&self) -> FeetechModel {
        self.table.model()
    }

    /// The ID register.
    pub fn id(&self) -> u8 {
        self.table.get8(at::ID)
    }

    /// The control table (read-only view).
    pub fn table(&self) -> &Table {
        &self.table
    }

    /// Set a register behind the host's back (a test's door): one byte, or a word when `word`.
    pub fn poke(&mut self, address: u8, value: u16, word: bool) {
        if word {
            self.table.set16(address, value);
        } else {
            self.table.set8(address, value as u8);
        }
    }

    /// Free play between motor and output (counts, full width).
    pub fn set_backlash(&mut self, counts: f64) {
        self.backlash = counts.max(0.0);
    }

    /// Block the output shaft at `counts` of output position (`None`: free again).
    pub fn set_block(&mut self, counts: Option<f64>) {
        self.block = counts.map(|b| (b, if self.output >= b { 1.0 } else { -1.0 }));
        self.pushing_s = 0.0;
    }

    /// The alarm bits.
    pub fn alarms(&self) -> u8 {
        self.table.get8(at::STATUS)
    }

    /// Raise alarm bits. Over-current and overload unload the motor (torque off).
    pub fn raise_alarm(&mut self, bits: u8) {
        self.table.set8(at::STATUS, self.alarms() | bits);
        if bits & alarm::OVERHEAT != 0 {
            let t = self.table.get8(at::MAX_TEMP);
            self.table.set8(at::TEMP, t.saturating_add(3));
        }
        if bits & alarm::VOLTAGE != 0 {
            let v = self.table.get8(at::MIN_VOLT);
            self.table.set8(at::VOLTAGE, v.saturating_sub(5));
        }
        if bits & (alarm::OVERLOAD | alarm::OVER_CURRENT) != 0 {
            self.table.set8(at::TORQUE, 0);
        }
    }

    /// Whether torque is on.
    pub fn torque_on(&self) -> bool {
        self.table.get8(at::TORQUE) == 1
    }

    /// Present position register (counts).
    pub fn present(&self) -> i32 {
        self.table.get_signed(at::PRESENT, 15)
    }

    /// Goal position register (counts).
    pub fn goal(&self) -> i32 {
        self.table.get_signed(at::GOAL, 15)
    }

    /// The output shaft position (counts, before the homing offset).
    pub fn output(&self) -> f64 {
        self.output
    }

    /// Power cycle: EEPROM back to what was saved under Lock = 0, SRAM to power-on values,
    /// alarms cleared, the shaft where it is.
    pub fn power_cycle(&mut self) {
        let model = self.model();
        let mut t = Table::factory(model, self.id(), self.table.get8(at::BAUD));
        t.restore_eeprom(&self.saved);
        self.table = t;
        self.motor = self.output;
        self.velocity = 0.0;
        self.registered = None;
        let present = self.present_from_output();
        self.table.set_signed(at::GOAL, 15, present);
        self.refresh(0.0);
    }

    fn offset(&self) -> i32 {
        match self.model() {
            FeetechModel::Sts3215 => self.table.get_signed(at::OFFSET, 11),
            FeetechModel::Scs0009 => 0,
        }
    }

    fn present_from_output(&self) -> i32 {
        self.output.round() as i32 - self.offset()
    }

    fn locked(&self) -> bool {
        self.table.get8(self.model().lock_addr()) != 0
    }

    /// Apply a host write of `data` at `address`. Read-only bytes are skipped; EEPROM bytes
    /// written with Lock = 0 are saved (they survive [`FeetechServo::power_cycle`]), with Lock = 1
    /// they change the live table only. The goal is clamped to the position limits.
    pub fn write(&mut self, address: u8, data: &[u8]) -> bool {
        if usize::from(address) + data.len() > super::table::SIZE {
            return false;
        }
        let was_on = self.torque_on();
        for (k, &b) in data.iter().enumerate() {
            let a = address + k as u8;
            if !self.table.writable(a) {
                continue;
            }
            self.table.set8(a, b);
            if a < SRAM_START && !self.locked() {
                self.saved[usize::from(a)] = b;
            }
        }
        let touches = |a: u8, n: u8| address < a + n && a < address + data.len() as u8;
        if touches(at::GOAL, 2) {
            let (lo, hi) = (
                i32::from(self.table.get16(at::MIN_LIMIT)),
                i32::from(self.table.get16(at::MAX_LIMIT)),
            );
            if lo != 0 || hi != 0 {
                let g = self.goal().clamp(lo, hi.max(lo));
                self.table.set_signed(at::GOAL, 15, g);
            }
        }
        if touches(at::TORQUE, 1) && self.torque_on() {
            // Re-enabling torque clears overload and over-current, as on the STS.
            let cleared = self.alarms() & !(alarm::OVERLOAD | alarm::OVER_CURRENT);
            self.table.set8(at::STATUS, cleared);
            self.pushing_s = 0.0;
            if !was_on {
                self.motor = self.output;
                self.velocity = 0.0;
            }
        }
        true
    }

    /// Register a write for Action.
    pub fn reg_write(&mut self, address: u8, data: &[u8]) {
        self.registered = Some((address, data.to_vec()));
    }

    /// Execute the registered write.
    pub fn action(&mut self) {
        if let Some((a, d)) = self.registered.take() {
            self.write(a, &d);
        }
    }

    /// Advance by `dt` seconds: motion (1 ms substeps), backlash, stall, registers.
    pub fn tick(&mut self, dt: f64) {
        let mut left = dt.max(0.0);
        while left > 0.0 {
            let h = left.min(0.001);
            self.step(h);
            left -= h;
        }
        self.refresh(dt);
    }

    fn step(&mut self, h: f64) {
        if !self.torque_on() {
            self.velocity = 0.0;
            self.motor = self.output;
            return;
        }
        // The position loop closes on the output encoder: the motor goes on until the output,
        // not the motor, is at the goal, so backlash costs travel on reversal, not accuracy.
        let target = f64::from(self.goal() + self.offset()) + (self.motor - self.output);
        let speed = match self.table.get_signed(at::SPEED, 15).unsigned_abs() {
            0 => MAX_SPEED,
            v => f64::from(v).min(MAX_SPEED),
        };
        let acc = match self.table.get8(at::ACC) {
            0 => MAX_ACCELERATION,
            a => f64::from(a) * 100.0,
        };
        let d = target - self.motor;
        let v_want = d.signum() * speed.min((2.0 * acc * d.abs()).sqrt());
        let dv = (v_want - self.velocity).clamp(-acc * h, acc * h);
        self.velocity += dv;
        let next = self.motor + self.velocity * h;
        if (target - next).signum() != d.signum() || d == 0.0 {
            self.motor = target;
            self.velocity = 0.0;
        } else {
            self.motor = next;
        }
        let half = self.backlash / 2.0;
        let mut out = self.output.clamp(self.motor - half, self.motor + half);
        if let Some((b, side)) = self.block {
            // The obstacle: the output stays on its side of `b`, the motor within the free play.
            let (beyond, limit_motor) = if side > 0.0 {
                (out < b, self.motor < b - half)
            } else {
                (out > b, self.motor > b + half)
            };
            if beyond {
                out = b;
            }
            if limit_motor {
                self.motor = b - side * half;
                self.velocity = 0.0;
            }
            if (out - b).abs() < 0.5 && (target - b) * side < -(half + 1.0) {
                self.pushing_s += h;
            } else {
                self.pushing_s = 0.0;
            }
        }
        self.output = out;
        if self.pushing_s >= OVERLOAD_AFTER_S {
            self.raise_alarm(alarm::OVERLOAD);
            self.pushing_s = 0.0;
        }
    }

    fn refresh(&mut self, _dt: f64) {
        let present = self.present_from_output();
        self.table.set_signed(at::PRESENT, 15, present);
        self.table
            .set_signed(at::PRESENT_SPEED, 15, self.velocity.round() as i32);
        let limit = match self.model() {
            FeetechModel::Sts3215 => i32::from(self.table.get16(at::TORQUE_LIMIT)),
            FeetechModel::Scs0009 => i32::from(self.table.get16(at::MAX_TORQUE)),
        };
        let target = f64::from(self.goal() + self.offset());
        let load = if !self.torque_on() {
            0
        } else if self.block.is_some() && self.pushing_s > 0.0 {
            // Pushing against the block: at the torque limit.
            limit * (target - self.output).signum() as i32
        } else if self.velocity != 0.0 {
            // A light arm in free motion: friction, 6 % of the maximum, against the motion.
            (60 * self.velocity.signum() as i32).clamp(-limit, limit)
        } else {
            0
        };
        self.table.set_signed(at::LOAD, 10, load);
        if self.model() == FeetechModel::Sts3215 {
            // 2.7 A at full load, 6.5 mA per count.
            let current = (f64::from(load.abs()) / 1000.0 * 2.7 / 0.0065).round() as i32;
            self.table.set_signed(at::CURRENT, 15, current);
        }
        let moving =
            self.torque_on() && (self.velocity != 0.0 || (target - self.output).abs() > 0.5);
        self.table.set8(at::MOVING, u8::from(moving));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn on(s: &mut FeetechServo) {
        assert!(s.write(at::TORQUE, &[1]));
    }

    #[test]
    fn moves_with_speed_and_acceleration() {
        let mut s = FeetechServo::new(FeetechModel::Sts3215, 1, 0, 2048);
        on(&mut s);
        // acceleration 10 (1000 counts/s²), goal 3048, speed 500 counts/s.
        s.write(at::ACC, &[10, 0xE8, 0x0B, 0, 0, 0xF4, 0x01]);
        assert_eq!(s.goal(), 3048);
        s.tick(0.2);
        // Accelerating: 0.5 · 1000 · 0.2² = 20 counts.
        assert!(
            (f64::from(s.present()) - 2068.0).abs() <= 1.5,
            "{}",
            s.present()
        );
        s.tick(0.8);
        // 0.5 s of ramp (125 counts) then cruise at 500 counts/s for 0.5 s: 2048 + 375.
        assert!(
            (f64::from(s.present()) - 2423.0).abs() <= 2.0,
            "{}",
            s.present()
        );
        assert_eq!(s.table().get8(at::MOVING), 1);
        s.tick(3.0);
        assert_eq!(s.present(), 3048);
        assert_eq!(s.table().get8(at::MOVING), 0);
    }

    #[test]
    fn backlash_costs_travel_on_reversal() {
        let mut s = FeetechServo::new(FeetechModel::Sts3215, 1, 0, 2048);
        s.set_backlash(100.0);
        on(&mut s);
        s.write(at::SPEED, &[0xF4, 0x01]); // 500 counts/s, acceleration 0 = a step
        s.write(at::GOAL, &[0x00, 0x09]); // 2304
        s.tick(2.0);
        assert_eq!(s.present(), 2304);
        s.write(at::GOAL, &[0x00, 0x08]); // 2048
        s.tick(0.15);
        // 75 counts of motor travel are still inside the 100-count gap: the output has not moved.
        assert_eq!(s.present(), 2304);
        assert_eq!(s.table().get8(at::MOVING), 1);
        s.tick(1.0);
        assert_eq!(s.present(), 2048);
    }

    #[test]
    fn lock_decides_what_survives_a_power_cycle() {
        let mut s = FeetechServo::new(FeetechModel::Sts3215, 1, 0, 2048);
        s.write(at::MIN_LIMIT, &[100, 0]);
        assert_eq!(s.table().get16(at::MIN_LIMIT), 100);
        s.power_cycle();
        assert_eq!(
            s.table().get16(at::MIN_LIMIT),
            0,
            "written under lock: lost"
        );
        s.write(at::LOCK_STS, &[0]);
        s.write(at::MIN_LIMIT, &[100, 0]);
        s.write(at::LOCK_STS, &[1]);
        s.power_cycle();
        assert_eq!(s.table().get16(at::MIN_LIMIT), 100);
        assert_eq!(s.table().get8(at::LOCK_STS), 1);
        // Model number is read-only.
        s.write(at::MODEL, &[0, 0]);
        assert_eq!(s.table().get16(at::MODEL), 777);
    }

    #[test]
    fn blocked_shaft_pushes_then_overloads() {
        let mut s = FeetechServo::new(FeetechModel::Sts3215, 1, 0, 2048);
        on(&mut s);
        s.set_block(Some(2100.0));
        s.write(at::GOAL, &[0x00, 0x09]);
        s.tick(1.0);
        assert_eq!(s.present(), 2100);
        assert_eq!(s.table().get_signed(at::LOAD, 10), 1000);
        assert_eq!(s.alarms(), 0);
        s.tick(1.5);
        assert_eq!(s.alarms(), alarm::OVERLOAD);
        assert!(!s.torque_on());
        on(&mut s);
        assert_eq!(s.alarms(), 0);
    }
}
