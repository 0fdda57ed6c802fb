//! The emulated control table of a Feetech servo: 128 bytes, the model's byte order, which
//! addresses are EEPROM, which are read-only, and the factory values. STS3215 values follow
//! the published table (model number 777 at address 3); the SCS0009 keeps words big-endian and
//! its Lock at 48.

/// A servo model the emulator can be.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FeetechModel {
    /// STS3215: little-endian, sync read, 4096 counts per turn.
    Sts3215,
    /// SCS0009: big-endian, no sync read, 1024 counts over 300°.
    Scs0009,
}

impl FeetechModel {
    /// All models.
    pub const ALL: [Self; 2] = [Self::Sts3215, Self::Scs0009];

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Sts3215 => "sts3215",
            Self::Scs0009 => "scs0009",
        }
    }

    /// Parse a name (case-insensitive).
    pub fn from_name(name: &str) -> Option<Self> {
        let n = name.trim().to_ascii_lowercase();
        Self::ALL.into_iter().find(|m| m.name() == n)
    }

    /// Model number as the servo stores it.
    pub fn number(self) -> u16 {
        match self {
            Self::Sts3215 => 777,
            Self::Scs0009 => 1284,
        }
    }

    /// Whether words are stored high byte first.
    pub fn big_endian(self) -> bool {
        matches!(self, Self::Scs0009)
    }

    /// Whether the servo answers sync read.
    pub fn sync_read(self) -> bool {
        matches!(self, Self::Sts3215)
    }

    /// Highest position count.
    pub fn max_count(self) -> i32 {
        match self {
            Self::Sts3215 => 4095,
            Self::Scs0009 => 1023,
        }
    }

    /// Address of the Lock register.
    pub fn lock_addr(self) -> u8 {
        match self {
            Self::Sts3215 => at::LOCK_STS,
            Self::Scs0009 => at::LOCK_SCS,
        }
    }
}

/// Addresses the emulator uses.
#[allow(missing_docs)]
pub mod at {
    pub const FW_MAJOR: u8 = 0;
    pub const FW_MINOR: u8 = 1;
    pub const MODEL: u8 = 3;
    pub const ID: u8 = 5;
    pub const BAUD: u8 = 6;
    pub const RETURN_DELAY: u8 = 7;
    pub const STATUS_LEVEL: u8 = 8;
    pub const MIN_LIMIT: u8 = 9;
    pub const MAX_LIMIT: u8 = 11;
    pub const MAX_TEMP: u8 = 13;
    pub const MAX_VOLT: u8 = 14;
    pub const MIN_VOLT: u8 = 15;
    pub const MAX_TORQUE: u8 = 16;
    pub const P: u8 = 21;
    pub const D: u8 = 22;
    pub const I: u8 = 23;
    pub const OFFSET: u8 = 31;
    pub const MODE: u8 = 33;
    pub const TORQUE: u8 = 40;
    pub const ACC: u8 = 41;
    pub const GOAL: u8 = 42;
    pub const GOAL_TIME: u8 = 44;
    pub const SPEED: u8 = 46;
    pub const TORQUE_LIMIT: u8 = 48;
    pub const LOCK_STS: u8 = 55;
    pub const LOCK_SCS: u8 = 48;
    pub const PRESENT: u8 = 56;
    pub const PRESENT_SPEED: u8 = 58;
    pub const LOAD: u8 = 60;
    pub const VOLTAGE: u8 = 62;
    pub const TEMP: u8 = 63;
    pub const STATUS: u8 = 65;
    pub const MOVING: u8 = 66;
    pub const CURRENT: u8 = 69;
}

/// Bytes in the table.
pub const SIZE: usize = 128;
/// First SRAM address.
pub const SRAM_START: u8 = 40;

/// Sign-magnitude raw word of `v` with the sign at `bit`, magnitude saturated.
pub fn sm_encode(v: i32, bit: u32) -> u16 {
    let max = (1i32 << bit) - 1;
    let m = v.abs().min(max) as u16;
    if v < 0 {
        m | (1u16 << bit)
    } else {
        m
    }
}

/// Value of a sign-magnitude raw word with the sign at `bit`.
pub fn sm_decode(raw: u16, bit: u32) -> i32 {
    let m = i32::from(raw & ((1u16 << bit) - 1));
    if raw >> bit & 1 == 1 {
        -m
    } else {
        m
    }
}

/// One servo's control table.
#[derive(Debug, Clone)]
pub struct Table {
    model: FeetechModel,
    bytes: [u8; SIZE],
}

impl Table {
    /// Factory values for `model` with `id` and baud code `baud`.
    pub fn factory(model: FeetechModel, id: u8, baud: u8) -> Self {
        let mut t = Self {
            model,
            bytes: [0; SIZE],
        };
        t.set8(at::FW_MAJOR, 3);
        t.set8(at::FW_MINOR, 6);
        t.set16(at::MODEL, model.number());
        t.set8(at::ID, id);
        t.set8(at::BAUD, baud);
        t.set8(at::STATUS_LEVEL, 1);
        t.set16(at::MIN_LIMIT, 0);
        t.set16(at::MAX_LIMIT, model.max_count() as u16);
        t.set8(at::MAX_TEMP, 70);
        t.set8(at::MAX_VOLT, 140);
        t.set8(at::MIN_VOLT, 40);
        t.set16(at::MAX_TORQUE, 1000);
        t.set8(at::P, 32);
        t.set8(at::D, 32);
        if model == FeetechModel::Sts3215 {
            t.set16(at::TORQUE_LIMIT, 1000);
        }
        t.set8(model.lock_addr(), 1);
        t.set8(at::VOLTAGE, 120);
        t.set8(at::TEMP, 30);
        t
    }

    /// The model.
    pub fn model(&self) -> FeetechModel {
        self.model
    }

    /// One byte.
    pub fn get8(&self, a: u8) -> u8 {
        self.bytes.get(usize::from(a)).copied().unwrap_or(0)
    }

    /// Set one byte.
    pub fn set8(&mut self, a: u8, v: u8) {
        if let Some(b) = self.bytes.get_mut(usize::from(a)) {
            *b = v;
        }
    }

    /// A word in the model's byte order.
    pub fn get16(&self, a: u8) -> u16 {
        let (x, y) = (self.get8(a), self.get8(a.wrapping_add(1)));
        if self.model.big_endian() {
            u16::from(x) << 8 | u16::from(y)
        } else {
            u16::from(y) << 8 | u16::from(x)
        }
    }

    /// Set a word in the model's byte order.
    pub fn set16(&mut self, a: u8, v: u16) {
        let (hi, lo) = ((v >> 8) as u8, (v & 0xFF) as u8);
        if self.model.big_endian() {
            self.set8(a, hi);
            self.set8(a.wrapping_add(1), lo);
        } else {
            self.set8(a, lo);
            self.set8(a.wrapping_add(1), hi);
        }
    }

    /// A signed (sign-magnitude) word.
    pub fn get_signed(&self, a: u8, bit: u32) -> i32 {
        sm_decode(self.get16(a), bit)
    }

    /// Set a signed (sign-magnitude) word.
    pub fn set_signed(&mut self, a: u8, bit: u32, v: i32) {
        self.set16(a, sm_encode(v, bit));
    }

    /// `len` bytes from `a`, or `None` past the end.
    pub fn slice(&self, a: u8, len: u8) -> Option<&[u8]> {
        self.bytes
            .get(usize::from(a)..usize::from(a) + usize::from(len))
    }

    /// Whether a host may write address `a`.
    pub fn writable(&self, a: u8) -> bool {
        let ro = [at::FW_MAJOR, at::FW_MINOR, 2, at::MODEL, at::MODEL + 1];
        !(ro.contains(&a) || (at::PRESENT..=at::CURRENT + 1).contains(&a))
    }

    /// The EEPROM bytes (addresses below [`SRAM_START`]).
    pub fn eeprom(&self) -> [u8; SRAM_START as usize] {
        let mut e = [0u8; SRAM_START as usize];
        e.copy_from_slice(&self.bytes[..SRAM_START as usize]);
        e
    }

    /// Restore EEPROM bytes (a power cycle).
    pub fn restore_eeprom(&mut self, e: &[u8; SRAM_START as usize]) {
        self.bytes[..SRAM_START as usize].copy_from_slice(e);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn model_number_in_each_byte_order() {
        let t = Table::factory(FeetechModel::Sts3215, 1, 0);
        assert_eq!(t.slice(3, 2), Some(&[0x09, 0x03][..]));
        let s = Table::factory(FeetechModel::Scs0009, 1, 0);
        assert_eq!(s.slice(3, 2), Some(&[0x05, 0x04][..]));
        assert_eq!(s.get16(3), 1284);
        assert_eq!(sm_decode(sm_encode(-300, 10), 10), -300);
        assert_eq!(sm_encode(-5000, 10), 0x7FF);
    }
}
