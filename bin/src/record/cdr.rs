//! A small CDR (XCDR1, little endian) encoder: what ROS 2 serialises messages with, for the few
//! message types a recording carries.
//!
//! The stream starts with the 4-byte encapsulation header `00 01 00 00` (CDR_LE); every
//! primitive is aligned to its own size counted from after that header; strings are a `u32`
//! length including the NUL terminator, the bytes and the NUL; sequences a `u32` count and the
//! elements; fixed arrays the elements only.

/// A CDR little-endian message being written.
#[derive(Debug, Clone)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    /// An empty message (the encapsulation header only).
    pub fn new() -> Self {
        Self {
            buf: vec![0x00, 0x01, 0x00, 0x00],
        }
    }

    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - 4;
        let pad = (n - pos % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    /// A `uint8` / `byte`.
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.buf.push(v);
        self
    }

    /// A `bool` (one byte, 0 or 1).
    pub fn bool(&mut self, v: bool) -> &mut Self {
        self.u8(u8::from(v))
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A `string`.
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.seq_len(s.len() + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        self
    }

    /// The `u32` length of a sequence (saturating: a message never holds 4 G elements).
    pub fn seq_len(&mut self, n: usize) -> &mut Self {
        self.u32(u32::try_from(n).unwrap_or(u32::MAX))
    }

    /// A `uint8[]` sequence.
    pub fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.seq_len(b.len());
        self.buf.extend_from_slice(b);
        self
    }

    /// A `float64[]` sequence.
    pub fn f64_seq(&mut self, v: &[f64]) -> &mut Self {
        self.seq_len(v.len());
        self.f64_array(v)
    }

    /// A fixed `float64[N]` array.
    pub fn f64_array(&mut self, v: &[f64]) -> &mut Self {
        for x in v {
            self.f64(*x);
        }
        self
    }

    /// A `string[]` sequence.
    pub fn string_seq<S: AsRef<str>>(&mut self, v: &[S]) -> &mut Self {
        self.seq_len(v.len());
        for s in v {
            self.string(s.as_ref());
        }
        self
    }

    /// The encoded message.
    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }
}
