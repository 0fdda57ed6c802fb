//! A Feetech bus on `serial2` with bounded retries and errors that name the servo and the
//! register, the same contract as the Dynamixel link: every transaction waits at most the
//! reply's wire time plus `response_timeout` per attempt and makes at most `1 + retries`
//! attempts, so a silent servo or a dead port costs bounded time and never hangs.
//!
//! Alarm bits in a status packet's error byte are returned to the caller (the arm turns them
//! into errors naming the servo); they are not a transport failure and are never retried.

use std::io::ErrorKind;
use std::path::Path;
use std::time::{Duration, Instant};

use serial2::SerialPort;

use super::packet::{encode_instruction, instruction, Decoded, StatusDecoder, BROADCAST_ID};
use crate::dynamixel::LinkOptions;
use crate::DriverError;

/// A reply from one servo.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reply<T> {
    /// Servo id.
    pub id: u8,
    /// Alarm bits of the status packet (0 = none).
    pub alarm: u8,
    /// Payload.
    pub data: T,
}

/// Why one attempt failed.
enum Failure {
    Timeout,
    Garbled(String),
    Fatal(DriverError),
}

/// An open Feetech bus.
pub struct FeetechLink {
    port: SerialPort,
    device: String,
    baud: u32,
    options: LinkOptions,
    decoder: StatusDecoder,
}

impl std::fmt::Debug for FeetechLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FeetechLink")
            .field("device", &self.device)
            .field("baud", &self.baud)
            .field("options", &self.options)
            .finish()
    }
}

/// Bytes of a status packet with `params` parameters.
fn status_len(params: usize) -> usize {
    6 + params
}

impl FeetechLink {
    /// Open `port` (8N1, raw) at `baud` bit/s.
    pub fn open(port: &Path, baud: u32, options: LinkOptions) -> Result<Self, DriverError> {
        let device = port.display().to_string();
        let port = SerialPort::open(port, baud).map_err(|source| DriverError::Io {
            device: device.clone(),
            source,
        })?;
        Ok(Self {
            port,
            device,
            baud,
            options,
            decoder: StatusDecoder::new(),
        })
    }

    /// Device path as given to [`FeetechLink::open`].
    pub fn device(&self) -> &str {
        &self.device
    }

    /// Baud rate (bit/s).
    pub fn baud(&self) -> u32 {
        self.baud
    }

    /// Timing and retry settings.
    pub fn options(&self) -> LinkOptions {
        self.options
    }

    /// Change timing and retry settings.
    pub fn set_options(&mut self, options: LinkOptions) {
        self.options = options;
    }

    fn wire_time(&self, bytes: usize) -> Duration {
        let baud = u64::from(self.baud.max(1));
        Duration::from_nanos((bytes as u64 * 10).saturating_mul(1_000_000_000) / baud)
    }

    fn lost(&self, what: &str, source: std::io::Error) -> DriverError {
        DriverError::PortLost {
            device: self.device.clone(),
            what: what.to_string(),
            source,
        }
    }

    /// Send one instruction packet, after dropping whatever stale bytes were waiting.
    fn send(&mut self, id: u8, inst: u8, params: &[u8], what: &str) -> Result<(), DriverError> {
        let bytes = encode_instruction(id, inst, params).ok_or_else(|| DriverError::Config {
            field: what.to_string(),
            reason: format!("{} parameter bytes do not fit in one packet", params.len()),
        })?;
        self.decoder.clear();
        if let Err(e) = self.port.discard_input_buffer() {
            return Err(self.lost(what, e));
        }
        self.port.write_all(&bytes).map_err(|e| self.lost(what, e))
    }

    /// Wait for the next status packet until `deadline`.
    fn next_status(
        &mut self,
        deadline: Instant,
        what: &str,
    ) -> Result<super::packet::Status, Failure> {
        let mut buf = [0u8; 512];
        loop {
            match self.decoder.next_packet() {
                Some(Decoded::Status(s)) => return Ok(s),
                Some(Decoded::Garbled(d)) => return Err(Failure::Garbled(d)),
                None => {}
            }
            let now = Instant::now();
            if now >= deadline {
                if self.decoder.pending() > 0 {
                    let n = self.decoder.pending();
                    // Forget the fragment, so the next wait reports a plain timeout.
                    self.decoder.clear();
                    return Err(Failure::Garbled(format!("{n} bytes of a packet cut short")));
                }
                return Err(Failure::Timeout);
            }
            let wait = (deadline - now).max(Duration::from_micros(100));
            if let Err(e) = self.port.set_read_timeout(wait) {
                return Err(Failure::Fatal(self.lost(what, e)));
            }
            match self.port.read(&mut buf) {
                Ok(0) => {
                    return Err(Failure::Fatal(self.lost(
                        what,
                        std::io::Error::new(ErrorKind::UnexpectedEof, "end of file"),
                    )))
                }
                Ok(n) => self.decoder.push(&buf[..n]),
                Err(e) if e.kind() == ErrorKind::TimedOut || e.kind() == ErrorKind::WouldBlock => {}
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(Failure::Fatal(self.lost(what, e))),
            }
        }
    }

    /// Read the status packet expected from `id` with `params` parameters. Replies from other
    /// ids (late answers to an earlier instruction) are skipped until the deadline.
    fn read_one(&mut self, id: u8, what: &str, params: usize) -> Result<Reply<Vec<u8>>, Failure> {
        let deadline =
            Instant::now() + self.wire_time(status_len(params)) + self.options.response_timeout;
        loop {
            let s = self.next_status(deadline, what)?;
            if s.id != id {
                tracing::debug!(
                    "{what}: skipped a reply from servo {} while waiting for {id}",
                    s.id
                );
                continue;
            }
            if s.params.len() != params {
                return Err(Failure::Garbled(format!(
                    "{} parameter bytes where {params} were expected",
                    s.params.len()
                )));
            }
            return Ok(Reply {
                id,
                alarm: s.error,
                data: s.params,
            });
        }
    }

    fn give_up(&self, id: u8, what: &str, attempts: u32, last: Failure) -> DriverError {
        match last {
            Failure::Timeout => DriverError::NoReply {
                id,
                what: what.to_string(),
                attempts,
                timeout_ms: self.options.response_timeout.as_millis() as u64,
            },
            Failure::Garbled(detail) => DriverError::BadReply {
                id,
                what: what.to_string(),
                attempts,
                detail,
            },
            Failure::Fatal(e) => e,
        }
    }

    /// Send `inst` to `id` and wait for a reply with `params` parameters, up to `1 + retries` times.
    fn transact(
        &mut self,
        id: u8,
        inst: u8,
        args: &[u8],
        params: usize,
        what: &str,
    ) -> Result<Reply<Vec<u8>>, DriverError> {
        let attempts = 1 + self.options.retries;
        let mut last = Failure::Timeout;
        for n in 0..attempts {
            self.send(id, inst, args, what)?;
            match self.read_one(id, what, params) {
                Ok(r) => return Ok(r),
                Err(Failure::Fatal(e)) => return Err(e),
                Err(f) => {
                    if n + 1 < attempts {
                        tracing::debug!("servo {id}: {what}: attempt {} failed, retrying", n + 1);
                    }
                    last = f;
                }
            }
        }
        Err(self.give_up(id, what, attempts, last))
    }

    /// Ping servo `id`; the reply carries its alarm bits.
    pub fn ping(&mut self, id: u8) -> Result<Reply<()>, DriverError> {
        let r = self.transact(id, instruction::PING, &[], 0, "ping")?;
        Ok(Reply {
            id,
            alarm: r.alarm,
            data: (),
        })
    }

    /// Ping every id in `ids` once (no retries, `timeout` each): the servos that answer. Feetech
    /// SCS servos have no broadcast ping, so a scan asks one id at a time.
    pub fn scan(&mut self, ids: &[u8], timeout: Duration) -> Result<Vec<Reply<()>>, DriverError> {
        let saved = self.options;
        self.options = LinkOptions {
            response_timeout: timeout,
            retries: 0,
        };
        let mut found = Vec::new();
        let mut result = Ok(());
        for &id in ids {
            match self.ping(id) {
                Ok(r) => found.push(r),
                Err(DriverError::NoReply { .. } | DriverError::BadReply { .. }) => {}
                Err(e) => {
                    result = Err(e);
                    break;
                }
            }
        }
        self.options = saved;
        result.map(|()| found)
    }

    /// Read `len` bytes from `address` of servo `id`. `what` names the register for errors.
    pub fn read(
        &mut self,
        id: u8,
        address: u8,
        len: u8,
        what: &str,
    ) -> Result<Reply<Vec<u8>>, DriverError> {
        let what = format!("read {what} ({address})");
        self.transact(
            id,
            instruction::READ,
            &[address, len],
            usize::from(len),
            &what,
        )
    }

    /// Write `data` at `address` of servo `id` and wait for its status.
    pub fn write(
        &mut self,
        id: u8,
        address: u8,
        data: &[u8],
        what: &str,
    ) -> Result<Reply<()>, DriverError> {
        let what = format!("write {what} ({address})");
        let mut args = vec![address];
        args.extend_from_slice(data);
        let r = self.transact(id, instruction::WRITE, &args, 0, &what)?;
        Ok(Reply {
            id,
            alarm: r.alarm,
            data: (),
        })
    }

    /// Sync read (STS/SMS): `len` bytes at `address` of every servo in `ids`, replies in `ids`
    /// order. Each servo answers with its own status packet in turn; replies are matched by id,
    /// so one servo missing its turn does not spoil the others', and only the missing ones are
    /// asked again (bounded by the retries).
    pub fn sync_read(
        &mut self,
        ids: &[u8],
        address: u8,
        len: u8,
        what: &str,
    ) -> Result<Vec<Reply<Vec<u8>>>, DriverError> {
        let what = format!("sync read {what} ({address})");
        let mut got: Vec<Option<Reply<Vec<u8>>>> = vec![None; ids.len()];
        let attempts = 1 + self.options.retries;
        let mut last = Failure::Timeout;
        for _ in 0..attempts {
            let pending: Vec<u8> = ids
                .iter()
                .zip(&got)
                .filter(|(_, g)| g.is_none())
                .map(|(&id, _)| id)
                .collect();
            if pending.is_empty() {
                break;
            }
            let mut args = vec![address, len];
            args.extend_from_slice(&pending);
            self.send(BROADCAST_ID, instruction::SYNC_READ, &args, &what)?;
            let per_reply = self.wire_time(status_len(usize::from(len)));
            let deadline =
                Instant::now() + per_reply * pending.len() as u32 + self.options.response_timeout;
            let mut answered = 0;
            while answered < pending.len() {
                match self.next_status(deadline, &what) {
                    Ok(s) => {
                        let Some(k) = ids.iter().position(|&id| id == s.id) else {
                            continue;
                        };
                        if s.params.len() != usize::from(len) {
                            last = Failure::Garbled(format!(
                                "servo {}: {} parameter bytes where {len} were expected",
                                s.id,
                                s.params.len()
                            ));
                            continue;
                        }
                        answered += 1;
                        got[k].get_or_insert(Reply {
                            id: s.id,
                            alarm: s.error,
                            data: s.params,
                        });
                    }
                    Err(Failure::Fatal(e)) => return Err(e),
                    Err(Failure::Timeout) => break,
                    Err(f @ Failure::Garbled(_)) => last = f,
                }
            }
        }
        match got.iter().position(Option::is_none) {
            None => Ok(got.into_iter().flatten().collect()),
            Some(k) => Err(self.give_up(ids[k], &what, attempts, last)),
        }
    }

    /// Read the same bytes of several servos one by one (for SCS servos, which have no sync
    /// read), each with its own retries.
    pub fn read_each(
        &mut self,
        ids: &[u8],
        address: u8,
        len: u8,
        what: &str,
    ) -> Result<Vec<Reply<Vec<u8>>>, DriverError> {
        ids.iter()
            .map(|&id| self.read(id, address, len, what))
            .collect()
    }

    /// Sync write: `len` bytes at `address` of several servos, one value each (no replies).
    pub fn sync_write(
        &mut self,
        address: u8,
        len: u8,
        data: &[(u8, Vec<u8>)],
        what: &str,
    ) -> Result<(), DriverError> {
        let what = format!("sync write {what} ({address})");
        let mut args = vec![address, len];
        for (id, bytes) in data {
            if bytes.len() != usize::from(len) {
                return Err(DriverError::Config {
                    field: what,
                    reason: format!(
                        "servo {id}: {} bytes where {len} were expected",
                        bytes.len()
                    ),
                });
            }
            args.push(*id);
            args.extend_from_slice(bytes);
        }
        self.send(BROADCAST_ID, instruction::SYNC_WRITE, &args, &what)
    }
}
