//! The emulator's own Feetech packet codec (no code shared with the driver): instruction
//! packets in, status packets out. `FF FF ID LEN INST PARAMS… SUM`, `LEN` = params + 2,
//! `SUM` = bitwise not of the byte sum from ID to the last parameter.

/// Broadcast id.
pub const BROADCAST: u8 = 254;

/// Instructions the emulated servos know.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Inst {
    /// 0x01.
    Ping,
    /// 0x02.
    Read,
    /// 0x03.
    Write,
    /// 0x04.
    RegWrite,
    /// 0x05.
    Action,
    /// 0x82 (STS/SMS only).
    SyncRead,
    /// 0x83.
    SyncWrite,
    /// Anything else (ignored, as a real servo does).
    Other(u8),
}

impl Inst {
    fn from_byte(b: u8) -> Self {
        match b {
            0x01 => Self::Ping,
            0x02 => Self::Read,
            0x03 => Self::Write,
            0x04 => Self::RegWrite,
            0x05 => Self::Action,
            0x82 => Self::SyncRead,
            0x83 => Self::SyncWrite,
            other => Self::Other(other),
        }
    }
}

/// One received instruction packet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Request {
    /// Addressed id (254 = broadcast).
    pub id: u8,
    /// The instruction.
    pub inst: Inst,
    /// Its parameters.
    pub params: Vec<u8>,
}

/// What the decoder found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Received {
    /// A packet with a good checksum.
    Request(Request),
    /// A packet whose checksum was wrong (a real servo stays silent).
    BadSum {
        /// The id it was addressed to.
        id: u8,
    },
}

fn sum(bytes: &[u8]) -> u8 {
    let mut s: u8 = 0;
    for b in bytes {
        s = s.wrapping_add(*b);
    }
    s ^ 0xFF
}

/// Encode a status packet from servo `id` with error byte `error`.
pub fn status(id: u8, error: u8, params: &[u8]) -> Vec<u8> {
    let mut out = vec![0xFF, 0xFF, id, (params.len() + 2) as u8, error];
    out.extend_from_slice(params);
    let s = sum(&out[2..]);
    out.push(s);
    out
}

/// Splits the incoming byte stream into instruction packets.
#[derive(Debug, Default)]
pub struct RequestDecoder {
    bytes: Vec<u8>,
}

impl RequestDecoder {
    /// An empty decoder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Append received bytes.
    pub fn feed(&mut self, data: &[u8]) {
        self.bytes.extend_from_slice(data);
    }

    /// The next complete packet, if any.
    pub fn next_request(&mut self) -> Option<Received> {
        loop {
            let mut i = 0;
            while i + 1 < self.bytes.len() && !(self.bytes[i] == 0xFF && self.bytes[i + 1] == 0xFF)
            {
                i += 1;
            }
            self.bytes.drain(..i);
            if self.bytes.len() < 4 {
                return None;
            }
            if self.bytes[2] == 0xFF {
                self.bytes.remove(0);
                continue;
            }
            let len = self.bytes[3] as usize;
            if len < 2 {
                self.bytes.drain(..2);
                continue;
            }
            if self.bytes.len() < len + 4 {
                return None;
            }
            let packet: Vec<u8> = self.bytes.drain(..len + 4).collect();
            let id = packet[2];
            if sum(&packet[2..len + 3]) != packet[len + 3] {
                return Some(Received::BadSum { id });
            }
            return Some(Received::Request(Request {
                id,
                inst: Inst::from_byte(packet[4]),
                params: packet[5..len + 3].to_vec(),
            }));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_a_sync_read_and_encodes_a_status() {
        let mut d = RequestDecoder::new();
        // Sync read of 2 bytes at 56 from servos 1 and 2.
        let body = [0xFE, 0x06, 0x82, 0x38, 0x02, 0x01, 0x02];
        let chk = !body.iter().fold(0u8, |a, b| a.wrapping_add(*b));
        d.feed(&[0x55, 0xFF, 0xFF]);
        d.feed(&body);
        assert_eq!(d.next_request(), None);
        d.feed(&[chk]);
        assert_eq!(
            d.next_request(),
            Some(Received::Request(Request {
                id: 0xFE,
                inst: Inst::SyncRead,
                params: vec![0x38, 0x02, 0x01, 0x02]
            }))
        );
        assert_eq!(status(1, 0, &[]), [0xFF, 0xFF, 0x01, 0x02, 0x00, 0xFC]);
        d.feed(&[0xFF, 0xFF, 0x01, 0x02, 0x01, 0x00]);
        assert_eq!(d.next_request(), Some(Received::BadSum { id: 1 }));
    }
}
