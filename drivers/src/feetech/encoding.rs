//! How Feetech servos put numbers in their control table: 16-bit words in the family's byte
//! order (STS/SMS little-endian, SCS big-endian), and signed values as sign-magnitude with the
//! sign at a register-specific bit (not two's complement).

/// Byte order of 16-bit words in a servo's control table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ByteOrder {
    /// Low byte at the lower address (STS, SMS).
    Little,
    /// High byte at the lower address (SCS).
    Big,
}

impl ByteOrder {
    /// The two bytes of `word`, lower address first.
    pub fn word_bytes(self, word: u16) -> [u8; 2] {
        match self {
            Self::Little => word.to_le_bytes(),
            Self::Big => word.to_be_bytes(),
        }
    }

    /// The word stored in two bytes, lower address first.
    pub fn word(self, bytes: [u8; 2]) -> u16 {
        match self {
            Self::Little => u16::from_le_bytes(bytes),
            Self::Big => u16::from_be_bytes(bytes),
        }
    }
}

/// Sign-magnitude raw value of `value` with the sign at `sign_bit`; `None` when the magnitude
/// does not fit below the sign bit.
pub fn to_sign_magnitude(value: i32, sign_bit: u8) -> Option<u16> {
    if sign_bit > 15 {
        return None;
    }
    let limit = 1u32 << sign_bit;
    let magnitude = value.unsigned_abs();
    if magnitude >= limit {
        return None;
    }
    let sign = if value < 0 { limit } else { 0 };
    u16::try_from(magnitude | sign).ok()
}

/// The value of a sign-magnitude raw word with the sign at `sign_bit`. Bits above the sign bit
/// are ignored (the servo leaves them zero).
pub fn from_sign_magnitude(raw: u16, sign_bit: u8) -> i32 {
    let sign_bit = sign_bit.min(15);
    let magnitude = i32::from(raw & ((1u16 << sign_bit) - 1));
    if raw & (1u16 << sign_bit) != 0 {
        -magnitude
    } else {
        magnitude
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn golden_values() {
        // Present load of -100 (0.1 % units): sign at bit 10.
        assert_eq!(to_sign_magnitude(-100, 10), Some(0x0464));
        assert_eq!(from_sign_magnitude(0x0464, 10), -100);
        // Homing offset -2047: sign at bit 11.
        assert_eq!(to_sign_magnitude(-2047, 11), Some(0x0FFF));
        assert_eq!(to_sign_magnitude(2048, 11), None);
        // Goal position -1 (step mode): sign at bit 15, not 0xFFFF as two's complement.
        assert_eq!(to_sign_magnitude(-1, 15), Some(0x8001));
        assert_eq!(ByteOrder::Little.word_bytes(777), [0x09, 0x03]);
        assert_eq!(ByteOrder::Big.word_bytes(777), [0x03, 0x09]);
        assert_eq!(ByteOrder::Big.word([0x03, 0x09]), 777);
    }

    proptest! {
        #[test]
        fn sign_magnitude_round_trip(v in -32767i32..=32767, bit in 10u8..=15) {
            match to_sign_magnitude(v, bit) {
                Some(raw) => prop_assert_eq!(from_sign_magnitude(raw, bit), v),
                None => prop_assert!(v.unsigned_abs() >= 1 << bit),
            }
        }

        #[test]
        fn byte_orders_round_trip(w in any::<u16>()) {
            for o in [ByteOrder::Little, ByteOrder::Big] {
                prop_assert_eq!(o.word(o.word_bytes(w)), w);
            }
        }
    }
}
