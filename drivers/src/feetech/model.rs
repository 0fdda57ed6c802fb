//! The Feetech servo models the driver knows, their family (STS/SMS or SCS) and what follows
//! from it: byte order, sync read, encoder resolution.
//!
//! Model numbers are what the servo's Model Number register (address 3) reads in its own byte
//! order: STS3215 = 777 (the SO-101's servo); STS3250 = 2825 and SCS0009 = 1284 as LeRobot's
//! motor tables list them.

use std::fmt;

use super::encoding::ByteOrder;

/// A servo family: what the protocol and control table look like.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Family {
    /// STS and SMS servos: little-endian words, sync read (0x82).
    Sts,
    /// SCS servos: big-endian words, no sync read, no broadcast ping.
    Scs,
}

impl Family {
    /// Byte order of 16-bit words.
    pub fn byte_order(self) -> ByteOrder {
        match self {
            Self::Sts => ByteOrder::Little,
            Self::Scs => ByteOrder::Big,
        }
    }

    /// Whether the servos answer the sync read instruction.
    pub fn has_sync_read(self) -> bool {
        matches!(self, Self::Sts)
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Sts => "sts",
            Self::Scs => "scs",
        }
    }
}

/// A Feetech servo model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Model {
    /// STS3215 (SO-100/SO-101 arm, 12 V or 7.4 V versions).
    Sts3215,
    /// STS3250 (higher torque, same table).
    Sts3250,
    /// SCS0009 (micro servo, 1024 counts over 300°).
    Scs0009,
}

impl Model {
    /// All known models.
    pub const ALL: [Model; 3] = [Self::Sts3215, Self::Sts3250, Self::Scs0009];

    /// Model Number register value.
    pub fn number(self) -> u16 {
        match self {
            Self::Sts3215 => 777,
            Self::Sts3250 => 2825,
            Self::Scs0009 => 1284,
        }
    }

    /// The model with this Model Number, if known.
    pub fn from_number(number: u16) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.number() == number)
    }

    /// Lower-case name, e.g. `sts3215`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Sts3215 => "sts3215",
            Self::Sts3250 => "sts3250",
            Self::Scs0009 => "scs0009",
        }
    }

    /// Parse a name, case-insensitive.
    pub fn from_name(name: &str) -> Option<Self> {
        let n = name.trim().to_ascii_lowercase();
        Self::ALL.into_iter().find(|m| m.name() == n)
    }

    /// The model's family.
    pub fn family(self) -> Family {
        match self {
            Self::Sts3215 | Self::Sts3250 => Family::Sts,
            Self::Scs0009 => Family::Scs,
        }
    }

    /// Encoder counts over the position range.
    pub fn counts(self) -> u32 {
        match self {
            Self::Sts3215 | Self::Sts3250 => 4096,
            Self::Scs0009 => 1024,
        }
    }

    /// The angle the position range covers (rad): a full turn for STS, 300° for SCS0009.
    pub fn range_rad(self) -> f64 {
        match self {
            Self::Sts3215 | Self::Sts3250 => std::f64::consts::TAU,
            Self::Scs0009 => 300f64.to_radians(),
        }
    }

    /// Radians per encoder count.
    pub fn rad_per_count(self) -> f64 {
        self.range_rad() / f64::from(self.counts())
    }
}

impl fmt::Display for Model {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name for any Model Number, known or not (for messages).
pub fn model_name(number: u16) -> String {
    Model::from_number(number).map_or_else(
        || format!("unknown model {number}"),
        |m| m.name().to_string(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_names_and_families() {
        for m in Model::ALL {
            assert_eq!(Model::from_number(m.number()), Some(m));
            assert_eq!(Model::from_name(m.name()), Some(m));
        }
        assert_eq!(Model::from_name("STS3215"), Some(Model::Sts3215));
        assert!(Model::Sts3215.family().has_sync_read());
        assert!(!Model::Scs0009.family().has_sync_read());
        assert_eq!(Model::Scs0009.family().byte_order(), ByteOrder::Big);
        assert_eq!(model_name(1), "unknown model 1");
    }
}
