//! Feetech control-table registers by name, for the driver and `hips servo`. STS/SMS addresses
//! follow the STS3215 table (scservo_sdk, LeRobot's motor tables); SCS servos share most
//! addresses but keep Lock at 48 and have no Torque Limit, Homing Offset or Operating Mode.
//! Addresses below 40 are EEPROM: written only with Lock = 0, kept across power cycles.

use super::encoding::{from_sign_magnitude, to_sign_magnitude, ByteOrder};
use super::model::Family;

/// First SRAM address; everything below is EEPROM.
pub const EEPROM_END: u8 = 40;

/// One register.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Register {
    /// snake_case name, e.g. `present_position`.
    pub name: &'static str,
    /// Control-table address.
    pub address: u8,
    /// Size in bytes (1 or 2).
    pub size: u8,
    /// Sign-magnitude sign bit, for signed values.
    pub sign_bit: Option<u8>,
    /// Whether the register can be written.
    pub writable: bool,
    /// Unit of one count, for people.
    pub unit: &'static str,
}

const fn r(
    name: &'static str,
    address: u8,
    size: u8,
    writable: bool,
    unit: &'static str,
) -> Register {
    Register {
        name,
        address,
        size,
        sign_bit: None,
        writable,
        unit,
    }
}

const fn signed(reg: Register, bit: u8) -> Register {
    Register {
        sign_bit: Some(bit),
        ..reg
    }
}

impl Register {
    /// Whether the register lives in EEPROM (needs Lock = 0 to be written and kept).
    pub fn is_eeprom(&self) -> bool {
        self.address < EEPROM_END
    }

    /// Encode `value` for this register in `order`; `None` when it does not fit.
    pub fn encode(&self, value: i32, order: ByteOrder) -> Option<Vec<u8>> {
        let raw = match self.sign_bit {
            Some(bit) => to_sign_magnitude(value, bit)?,
            None => u16::try_from(value).ok()?,
        };
        match self.size {
            1 => u8::try_from(raw).ok().map(|b| vec![b]),
            _ => Some(order.word_bytes(raw).to_vec()),
        }
    }

    /// Decode this register's value from `bytes` (its own bytes, lower address first).
    pub fn decode(&self, bytes: &[u8], order: ByteOrder) -> i32 {
        let raw = match (self.size, bytes) {
            (1, [b, ..]) => u16::from(*b),
            (_, [a, b, ..]) => order.word([*a, *b]),
            _ => 0,
        };
        match self.sign_bit {
            Some(bit) => from_sign_magnitude(raw, bit),
            None => i32::from(raw),
        }
    }
}

/// Model Number.
pub const MODEL_NUMBER: Register = r("model_number", 3, 2, false, "");
/// ID.
pub const ID: Register = r("id", 5, 1, true, "");
/// Baud rate code (0 = 1 Mbps, 1 = 500k, 2 = 250k, 3 = 128k, 4 = 115200, 5 = 76800, 6 = 57600, 7 = 38400).
pub const BAUD_RATE: Register = r("baud_rate", 6, 1, true, "code");
/// Return Delay.
pub const RETURN_DELAY: Register = r("return_delay", 7, 1, true, "2 us");
/// Min Position Limit.
pub const MIN_POSITION_LIMIT: Register = r("min_position_limit", 9, 2, true, "count");
/// Max Position Limit.
pub const MAX_POSITION_LIMIT: Register = r("max_position_limit", 11, 2, true, "count");
/// Max Torque (EEPROM, the power-on torque limit).
pub const MAX_TORQUE: Register = r("max_torque", 16, 2, true, "0.1 %");
/// P gain.
pub const P_GAIN: Register = r("p_gain", 21, 1, true, "");
/// D gain.
pub const D_GAIN: Register = r("d_gain", 22, 1, true, "");
/// I gain.
pub const I_GAIN: Register = r("i_gain", 23, 1, true, "");
/// Homing Offset (STS): present = raw - offset.
pub const HOMING_OFFSET: Register = signed(r("homing_offset", 31, 2, true, "count"), 11);
/// Operating Mode (STS; 0 = position).
pub const OPERATING_MODE: Register = r("operating_mode", 33, 1, true, "mode");
/// Torque Enable.
pub const TORQUE_ENABLE: Register = r("torque_enable", 40, 1, true, "0/1");
/// Acceleration.
pub const ACCELERATION: Register = r("acceleration", 41, 1, true, "100 count/s^2");
/// Goal Position.
pub const GOAL_POSITION: Register = signed(r("goal_position", 42, 2, true, "count"), 15);
/// Goal Time.
pub const GOAL_TIME: Register = r("goal_time", 44, 2, true, "ms");
/// Goal Speed.
pub const GOAL_SPEED: Register = signed(r("goal_speed", 46, 2, true, "count/s"), 15);
/// Torque Limit (STS, SRAM).
pub const TORQUE_LIMIT: Register = r("torque_limit", 48, 2, true, "0.1 %");
/// Lock of an STS servo (0 = EEPROM writable).
pub const LOCK_STS: Register = r("lock", 55, 1, true, "0/1");
/// Lock of an SCS servo.
pub const LOCK_SCS: Register = r("lock", 48, 1, true, "0/1");
/// Present Position.
pub const PRESENT_POSITION: Register = signed(r("present_position", 56, 2, false, "count"), 15);
/// Present Speed.
pub const PRESENT_SPEED: Register = signed(r("present_speed", 58, 2, false, "count/s"), 15);
/// Present Load.
pub const PRESENT_LOAD: Register = signed(r("present_load", 60, 2, false, "0.1 %"), 10);
/// Present Voltage.
pub const PRESENT_VOLTAGE: Register = r("present_voltage", 62, 1, false, "0.1 V");
/// Present Temperature.
pub const PRESENT_TEMPERATURE: Register = r("present_temperature", 63, 1, false, "degC");
/// Status (the alarm bits, as in the status packet's error byte).
pub const STATUS: Register = r("status", 65, 1, false, "bits");
/// Moving.
pub const MOVING: Register = r("moving", 66, 1, false, "0/1");
/// Present Current.
pub const PRESENT_CURRENT: Register = signed(r("present_current", 69, 2, false, "6.5 mA"), 15);

const COMMON: [Register; 21] = [
    MODEL_NUMBER,
    ID,
    BAUD_RATE,
    RETURN_DELAY,
    MIN_POSITION_LIMIT,
    MAX_POSITION_LIMIT,
    MAX_TORQUE,
    P_GAIN,
    D_GAIN,
    I_GAIN,
    TORQUE_ENABLE,
    ACCELERATION,
    GOAL_POSITION,
    GOAL_TIME,
    GOAL_SPEED,
    PRESENT_POSITION,
    PRESENT_SPEED,
    PRESENT_LOAD,
    PRESENT_VOLTAGE,
    PRESENT_TEMPERATURE,
    MOVING,
];

/// The registers of a family that differ from the common ones.
pub fn lock(family: Family) -> Register {
    match family {
        Family::Sts => LOCK_STS,
        Family::Scs => LOCK_SCS,
    }
}

/// Whether `family` has this register (by name).
fn family_extra(family: Family) -> &'static [Register] {
    match family {
        Family::Sts => &[
            HOMING_OFFSET,
            OPERATING_MODE,
            TORQUE_LIMIT,
            LOCK_STS,
            STATUS,
            PRESENT_CURRENT,
        ],
        Family::Scs => &[LOCK_SCS],
    }
}

/// Every register of a family, by address.
pub fn all(family: Family) -> Vec<Register> {
    let mut v: Vec<Register> = COMMON.iter().chain(family_extra(family)).copied().collect();
    v.sort_by_key(|r| r.address);
    v
}

/// Look a register up by name (case-insensitive; `-` and `_` alike).
pub fn by_name(family: Family, name: &str) -> Option<Register> {
    let n = name.trim().to_ascii_lowercase().replace('-', "_");
    all(family).into_iter().find(|r| r.name == n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_have_no_overlaps() {
        for f in [Family::Sts, Family::Scs] {
            let regs = all(f);
            for w in regs.windows(2) {
                assert!(
                    w[0].address + w[0].size <= w[1].address,
                    "{}: {} overlaps {}",
                    f.name(),
                    w[0].name,
                    w[1].name
                );
            }
        }
        assert_eq!(by_name(Family::Scs, "lock").map(|r| r.address), Some(48));
        assert_eq!(by_name(Family::Sts, "Lock").map(|r| r.address), Some(55));
        assert!(by_name(Family::Scs, "torque_limit").is_none());
    }

    #[test]
    fn encodes_in_each_byte_order() {
        assert_eq!(
            GOAL_POSITION.encode(2048, ByteOrder::Little),
            Some(vec![0x00, 0x08])
        );
        assert_eq!(
            GOAL_POSITION.encode(2048, ByteOrder::Big),
            Some(vec![0x08, 0x00])
        );
        assert_eq!(PRESENT_LOAD.decode(&[0x64, 0x04], ByteOrder::Little), -100);
        assert_eq!(PRESENT_LOAD.decode(&[0x04, 0x64], ByteOrder::Big), -100);
        assert_eq!(TORQUE_ENABLE.encode(256, ByteOrder::Little), None);
        assert_eq!(MODEL_NUMBER.encode(-1, ByteOrder::Little), None);
    }
}
