//! CRC-16 of Dynamixel protocol 2.0 (the emulator's own implementation).
//!
//! ROBOTIS uses CRC-16 with polynomial 0x8005, initial value 0, no reflection and no final xor
//! (the parameters also known as CRC-16/BUYPASS). It is computed over every byte of a packet
//! from the first header byte up to the last parameter, after byte stuffing, and sent little
//! endian after the parameters.

/// The generator polynomial x^16 + x^15 + x^2 + 1.
pub const POLYNOMIAL: u16 = 0x8005;

/// A 256-entry lookup table, built at compile time from [`POLYNOMIAL`].
const TABLE: [u16; 256] = build_table();

const fn build_table() -> [u16; 256] {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ POLYNOMIAL
            } else {
                crc << 1
            };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
}

/// Continue a CRC over `bytes`, starting from `crc` (0 for a new packet).
pub fn update(crc: u16, bytes: &[u8]) -> u16 {
    bytes.iter().fold(crc, |crc, &b| {
        let index = ((crc >> 8) as u8 ^ b) as usize;
        (crc << 8) ^ TABLE[index]
    })
}

/// The CRC of a whole byte sequence.
pub fn crc16(bytes: &[u8]) -> u16 {
    update(0, bytes)
}

/// Bit-by-bit reference form of the same CRC, used to check the table.
pub fn crc16_bitwise(bytes: &[u8]) -> u16 {
    let mut crc: u16 = 0;
    for &b in bytes {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ POLYNOMIAL
            } else {
                crc << 1
            };
        }
    }
    crc
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn ping_packet_from_the_e_manual() {
        // FF FF FD 00 01 03 00 01 | 19 4E (Protocol 2.0 e-manual, ping example).
        let body = [0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x03, 0x00, 0x01];
        assert_eq!(crc16(&body), 0x4E19);
    }

    #[test]
    fn ping_status_from_the_e_manual() {
        // Status of ID 1 to the ping: FF FF FD 00 01 07 00 55 00 06 04 26 | 65 5D
        // (model 1030 = 0x0406, firmware 0x26).
        let body = [
            0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x07, 0x00, 0x55, 0x00, 0x06, 0x04, 0x26,
        ];
        assert_eq!(crc16(&body), 0x5D65);
    }

    #[test]
    fn read_packet_from_the_e_manual() {
        // Read ID 1, address 132, length 4: FF FF FD 00 01 07 00 02 84 00 04 00 | 1D 15
        let body = [
            0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x07, 0x00, 0x02, 0x84, 0x00, 0x04, 0x00,
        ];
        assert_eq!(crc16(&body), 0x151D);
    }

    #[test]
    fn buypass_check_value() {
        assert_eq!(crc16(b"123456789"), 0xFEE8);
    }

    proptest! {
        #[test]
        fn table_matches_bitwise(bytes in proptest::collection::vec(any::<u8>(), 0..64)) {
            prop_assert_eq!(crc16(&bytes), crc16_bitwise(&bytes));
        }

        #[test]
        fn update_is_incremental(a in proptest::collection::vec(any::<u8>(), 0..32),
                                 b in proptest::collection::vec(any::<u8>(), 0..32)) {
            let mut all = a.clone();
            all.extend_from_slice(&b);
            prop_assert_eq!(update(crc16(&a), &b), crc16(&all));
        }
    }
}
