//! Packet codec of Dynamixel protocol 2.0, written for the emulator (it shares no code with the
//! driver, which uses the `dynamixel2` crate).
//!
//! Wire layout: `FF FF FD 00 | id | len_lo len_hi | instruction | parameters… | crc_lo crc_hi`,
//! where `len` counts instruction + stuffed parameters + CRC, and the CRC (see [`super::crc`])
//! covers everything before it.

use super::crc::crc16;
use super::stuffing::{stuff, unstuff};

/// The four bytes every packet starts with.
pub const HEADER: [u8; 4] = [0xFF, 0xFF, 0xFD, 0x00];
/// The broadcast packet id.
pub const BROADCAST_ID: u8 = 0xFE;
/// Largest length field the emulator accepts; longer claims are treated as noise.
pub const MAX_LENGTH: usize = 1024;

/// Instruction codes of protocol 2.0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Instruction {
    /// Ask a servo to answer with its model number and firmware version.
    Ping = 0x01,
    /// Read bytes from the control table.
    Read = 0x02,
    /// Write bytes to the control table.
    Write = 0x03,
    /// Write later, on [`Instruction::Action`].
    RegWrite = 0x04,
    /// Execute a registered write.
    Action = 0x05,
    /// Restore factory settings.
    FactoryReset = 0x06,
    /// Restart the servo.
    Reboot = 0x08,
    /// Several servos, same address, read.
    SyncRead = 0x82,
    /// Several servos, same address, write.
    SyncWrite = 0x83,
    /// Several servos, own addresses, read.
    BulkRead = 0x92,
    /// Several servos, own addresses, write.
    BulkWrite = 0x93,
    /// A status (reply) packet.
    Status = 0x55,
}

impl Instruction {
    /// Decode an instruction byte; `None` for codes the emulator does not know.
    pub fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            0x01 => Self::Ping,
            0x02 => Self::Read,
            0x03 => Self::Write,
            0x04 => Self::RegWrite,
            0x05 => Self::Action,
            0x06 => Self::FactoryReset,
            0x08 => Self::Reboot,
            0x82 => Self::SyncRead,
            0x83 => Self::SyncWrite,
            0x92 => Self::BulkRead,
            0x93 => Self::BulkWrite,
            0x55 => Self::Status,
            _ => return None,
        })
    }
}

/// Error numbers of a status packet (the low 7 bits of its error byte).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum StatusError {
    /// Failed to process the instruction.
    ResultFail = 0x01,
    /// Undefined instruction, or Action without Reg Write.
    Instruction = 0x02,
    /// The CRC of the received packet does not match.
    Crc = 0x03,
    /// The value to write is outside the register's range.
    DataRange = 0x04,
    /// The data is shorter or longer than the register.
    DataLength = 0x05,
    /// The value to write is outside a configured limit (e.g. position limits).
    DataLimit = 0x06,
    /// Write to a read-only or locked (EEPROM with torque on) register, or read of a
    /// write-only one.
    Access = 0x07,
}

/// The alert bit of the status error byte: the servo has a hardware error.
pub const ALERT_BIT: u8 = 0x80;

/// A decoded instruction packet (parameters unstuffed).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InstructionPacket {
    /// Target id (0..=252, or [`BROADCAST_ID`]).
    pub id: u8,
    /// Raw instruction code.
    pub instruction: u8,
    /// Unstuffed parameters.
    pub params: Vec<u8>,
}

/// What the stream decoder found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Decoded {
    /// A complete packet with a valid CRC.
    Packet(InstructionPacket),
    /// A complete packet whose CRC did not match: a servo with this id answers with a CRC
    /// error.
    BadCrc {
        /// The id field as received.
        id: u8,
    },
}

/// Incremental decoder of a byte stream into packets (resynchronises on garbage).
#[derive(Debug, Default)]
pub struct Decoder {
    buffer: Vec<u8>,
}

impl Decoder {
    /// An empty decoder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Add received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buffer.extend_from_slice(bytes);
    }

    /// Number of bytes held that are not yet a complete packet.
    pub fn pending(&self) -> usize {
        self.buffer.len()
    }

    /// Take the next complete packet out of the buffer, if there is one.
    pub fn next_packet(&mut self) -> Option<Decoded> {
        loop {
            let start = find_header(&self.buffer);
            self.buffer.drain(..start);
            if self.buffer.len() < 7 {
                return None;
            }
            let length = usize::from(u16::from_le_bytes([self.buffer[5], self.buffer[6]]));
            if !(3..=MAX_LENGTH).contains(&length) {
                // Not a real header: skip its first byte and look again.
                self.buffer.drain(..1);
                continue;
            }
            let total = 7 + length;
            if self.buffer.len() < total {
                return None;
            }
            let packet: Vec<u8> = self.buffer.drain(..total).collect();
            let crc_at = total - 2;
            let crc = u16::from_le_bytes([packet[crc_at], packet[crc_at + 1]]);
            if crc16(&packet[..crc_at]) != crc {
                return Some(Decoded::BadCrc { id: packet[4] });
            }
            return Some(Decoded::Packet(InstructionPacket {
                id: packet[4],
                instruction: packet[7],
                params: unstuff(&packet[8..crc_at]),
            }));
        }
    }
}

/// Position of the first (possibly partial, at the end) header in `buf`.
fn find_header(buf: &[u8]) -> usize {
    (0..buf.len())
        .find(|&i| {
            let n = HEADER.len().min(buf.len() - i);
            buf[i..i + n] == HEADER[..n]
        })
        .unwrap_or(buf.len())
}

/// Encode any packet: header, id, length, instruction, stuffed parameters, CRC.
pub fn encode(id: u8, instruction: u8, params: &[u8]) -> Vec<u8> {
    let body = stuff(params);
    let length = (body.len() + 3) as u16;
    let mut out = Vec::with_capacity(10 + body.len());
    out.extend_from_slice(&HEADER);
    out.push(id);
    out.extend_from_slice(&length.to_le_bytes());
    out.push(instruction);
    out.extend_from_slice(&body);
    let crc = crc16(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// Encode an instruction packet (used by tests and tools that drive the emulator directly).
pub fn encode_instruction(id: u8, instruction: Instruction, params: &[u8]) -> Vec<u8> {
    encode(id, instruction as u8, params)
}

/// Encode a status packet from servo `id` with the raw error byte `error` (error number and
/// optional [`ALERT_BIT`]).
pub fn encode_status(id: u8, error: u8, params: &[u8]) -> Vec<u8> {
    let mut p = Vec::with_capacity(params.len() + 1);
    p.push(error);
    p.extend_from_slice(params);
    // The error byte is part of the parameters region for stuffing purposes; it is never FF
    // after FF FF, so stuffing it with the parameters is identical to stuffing after it.
    encode(id, Instruction::Status as u8, &p)
}

/// A decoded status packet (parsing side, for tests and tools).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StatusPacket {
    /// Servo id.
    pub id: u8,
    /// Raw error byte.
    pub error: u8,
    /// Unstuffed parameters.
    pub params: Vec<u8>,
}

/// Decode one complete status packet; `None` if `bytes` is not exactly one valid status packet.
pub fn decode_status(bytes: &[u8]) -> Option<StatusPacket> {
    let mut d = Decoder::new();
    d.push(bytes);
    match d.next_packet()? {
        Decoded::Packet(p)
            if p.instruction == Instruction::Status as u8 && !p.params.is_empty() =>
        {
            Some(StatusPacket {
                id: p.id,
                error: p.params[0],
                params: p.params[1..].to_vec(),
            })
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn ping_packet_bytes_match_the_e_manual() {
        let bytes = encode_instruction(1, Instruction::Ping, &[]);
        assert_eq!(
            bytes,
            vec![0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x03, 0x00, 0x01, 0x19, 0x4E]
        );
    }

    #[test]
    fn ping_status_bytes_match_the_e_manual() {
        let bytes = encode_status(1, 0, &[0x06, 0x04, 0x26]);
        assert_eq!(
            bytes,
            vec![
                0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x07, 0x00, 0x55, 0x00, 0x06, 0x04, 0x26, 0x65, 0x5D
            ]
        );
    }

    #[test]
    fn decoder_skips_garbage_and_splits_packets() {
        let mut stream = vec![0x00, 0xFF, 0x12];
        stream.extend(encode_instruction(3, Instruction::Read, &[132, 0, 4, 0]));
        stream.extend(encode_instruction(4, Instruction::Ping, &[]));
        let mut d = Decoder::new();
        // Feed byte by byte: partial packets must wait.
        let mut found = Vec::new();
        for b in stream {
            d.push(&[b]);
            while let Some(p) = d.next_packet() {
                found.push(p);
            }
        }
        assert_eq!(found.len(), 2);
        assert_eq!(
            found[0],
            Decoded::Packet(InstructionPacket {
                id: 3,
                instruction: 0x02,
                params: vec![132, 0, 4, 0]
            })
        );
        assert_eq!(d.pending(), 0);
    }

    #[test]
    fn bad_crc_is_reported_with_the_id() {
        let mut bytes = encode_instruction(7, Instruction::Ping, &[]);
        let n = bytes.len();
        bytes[n - 1] ^= 0x55;
        let mut d = Decoder::new();
        d.push(&bytes);
        assert_eq!(d.next_packet(), Some(Decoded::BadCrc { id: 7 }));
    }

    proptest! {
        #[test]
        fn encode_decode_round_trip(id in 0u8..=253, instr in any::<u8>(),
                                    params in proptest::collection::vec(prop_oneof![Just(0xFFu8), Just(0xFDu8), any::<u8>()], 0..60)) {
            let bytes = encode(id, instr, &params);
            let mut d = Decoder::new();
            d.push(&bytes);
            prop_assert_eq!(d.next_packet(), Some(Decoded::Packet(InstructionPacket { id, instruction: instr, params })));
        }
    }
}
