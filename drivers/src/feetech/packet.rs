//! The driver's Feetech packet codec: `FF FF ID LEN INST PARAMS… CHK` instructions, and a
//! decoder that finds `FF FF ID LEN ERR PARAMS… CHK` status packets in a byte stream.
//!
//! `LEN` counts the parameters plus 2 (instruction or error byte, and the checksum);
//! `CHK = !(ID + LEN + INST/ERR + Σ params)`.

/// The broadcast id (no status packets come back, except for sync read).
pub const BROADCAST_ID: u8 = 0xFE;

/// Instruction codes.
pub mod instruction {
    /// Ping.
    pub const PING: u8 = 0x01;
    /// Read.
    pub const READ: u8 = 0x02;
    /// Write.
    pub const WRITE: u8 = 0x03;
    /// Registered write (executed by action).
    pub const REG_WRITE: u8 = 0x04;
    /// Action.
    pub const ACTION: u8 = 0x05;
    /// Sync read (STS/SMS only).
    pub const SYNC_READ: u8 = 0x82;
    /// Sync write.
    pub const SYNC_WRITE: u8 = 0x83;
}

/// The checksum of the bytes from ID through the last parameter.
pub fn checksum(bytes: &[u8]) -> u8 {
    !bytes.iter().fold(0u8, |acc, &b| acc.wrapping_add(b))
}

/// Encode an instruction packet; `None` if the parameters do not fit in one packet.
pub fn encode_instruction(id: u8, instruction: u8, params: &[u8]) -> Option<Vec<u8>> {
    let len = u8::try_from(params.len() + 2).ok()?;
    let mut p = Vec::with_capacity(params.len() + 6);
    p.extend_from_slice(&[0xFF, 0xFF, id, len, instruction]);
    p.extend_from_slice(params);
    p.push(checksum(&p[2..]));
    Some(p)
}

/// A decoded status packet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Status {
    /// Sending servo.
    pub id: u8,
    /// Error byte: alarm bits.
    pub error: u8,
    /// Parameters.
    pub params: Vec<u8>,
}

/// What the decoder found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Decoded {
    /// A well-formed status packet.
    Status(Status),
    /// A packet-shaped run of bytes that was wrong (bad checksum, impossible length).
    Garbled(String),
}

/// Finds status packets in the bytes received so far.
#[derive(Debug, Default)]
pub struct StatusDecoder {
    buf: Vec<u8>,
}

impl StatusDecoder {
    /// An empty decoder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Add received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// Forget everything received (before a new instruction).
    pub fn clear(&mut self) {
        self.buf.clear();
    }

    /// Bytes held that do not yet form a packet.
    pub fn pending(&self) -> usize {
        self.buf.len()
    }

    /// The next packet, if a whole one has arrived. Noise before a header is dropped.
    pub fn next_packet(&mut self) -> Option<Decoded> {
        loop {
            let start = self.buf.windows(2).position(|w| w == [0xFF, 0xFF]);
            match start {
                Some(s) => {
                    self.buf.drain(..s);
                }
                None => {
                    // Keep a trailing 0xFF: it may be the first half of a header.
                    let keep = usize::from(self.buf.last() == Some(&0xFF));
                    let n = self.buf.len() - keep;
                    self.buf.drain(..n);
                    return None;
                }
            }
            if self.buf.len() < 4 {
                return None;
            }
            if self.buf[2] == 0xFF {
                // FF FF FF: the header starts one byte later.
                self.buf.remove(0);
                continue;
            }
            let len = usize::from(self.buf[3]);
            if len < 2 {
                self.buf.drain(..2);
                return Some(Decoded::Garbled(format!("length byte {len} below 2")));
            }
            let total = 4 + len;
            if self.buf.len() < total {
                return None;
            }
            let chk = self.buf[total - 1];
            let expect = checksum(&self.buf[2..total - 1]);
            if chk != expect {
                let id = self.buf[2];
                // Drop only the header: the bytes after it may hold the real packet.
                self.buf.drain(..2);
                return Some(Decoded::Garbled(format!(
                    "servo {id}: checksum 0x{chk:02X} where 0x{expect:02X} was expected"
                )));
            }
            let status = Status {
                id: self.buf[2],
                error: self.buf[4],
                params: self.buf[5..total - 1].to_vec(),
            };
            self.buf.drain(..total);
            return Some(Decoded::Status(status));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn golden_instructions() {
        // Ping of servo 1 (scservo_sdk documentation example).
        assert_eq!(
            encode_instruction(1, instruction::PING, &[]).unwrap(),
            [0xFF, 0xFF, 0x01, 0x02, 0x01, 0xFB]
        );
        // Read 2 bytes at 56 (present position) of servo 1.
        assert_eq!(
            encode_instruction(1, instruction::READ, &[56, 2]).unwrap(),
            [0xFF, 0xFF, 0x01, 0x04, 0x02, 0x38, 0x02, 0xBE]
        );
        assert!(encode_instruction(1, instruction::WRITE, &[0; 254]).is_none());
    }

    #[test]
    fn decodes_across_noise_and_split_reads() {
        let mut d = StatusDecoder::new();
        let pkt = [0xFF, 0xFF, 0x01, 0x03, 0x20, 0x09, 0xD2];
        assert_eq!(checksum(&pkt[2..6]), 0xD2);
        d.push(&[0x00, 0x13, 0xFF]);
        assert_eq!(d.next_packet(), None);
        d.push(&pkt[..3]);
        assert_eq!(d.next_packet(), None);
        d.push(&pkt[3..]);
        assert!(matches!(d.next_packet(), Some(Decoded::Status(s)) if s.id == 1));
        // The stray FF before the header is skipped.
        let mut d2 = StatusDecoder::new();
        d2.push(&[0xFF]);
        d2.push(&pkt);
        assert_eq!(
            d2.next_packet(),
            Some(Decoded::Status(Status {
                id: 1,
                error: 0x20,
                params: vec![0x09]
            }))
        );
    }

    #[test]
    fn bad_checksum_is_reported_and_resynchronised() {
        let mut d = StatusDecoder::new();
        d.push(&[0xFF, 0xFF, 0x02, 0x02, 0x00, 0x00]);
        d.push(&[0xFF, 0xFF, 0x02, 0x02, 0x00, 0xFB]);
        assert!(matches!(d.next_packet(), Some(Decoded::Garbled(m)) if m.contains("checksum")));
        assert_eq!(
            d.next_packet(),
            Some(Decoded::Status(Status {
                id: 2,
                error: 0,
                params: vec![]
            }))
        );
        assert_eq!(d.pending(), 0);
    }
}
