//! The emulated Feetech line: servos that turn each received instruction into the status
//! packets they would send, in wire order. Sync read is answered servo by servo in the order
//! the ids were asked (STS only; SCS servos ignore it, as they have no sync read). Broadcast
//! writes get no reply; a bad checksum gets none either (Feetech servos have no error codes).
//!
//! Faults are the Dynamixel emulator's ([`crate::servo_emu::Fault`]): dropped, corrupted, cut
//! or delayed replies, silent servos, and alarms at a chosen time (the bits are Feetech alarm
//! bits here: 1 voltage, 2 angle sensor, 4 overheat, 8 over-current, 32 overload).

use std::time::Duration;

use super::codec::{status, Inst, Received, Request, BROADCAST};
use super::servo::FeetechServo;
use super::table::{at, FeetechModel};
use crate::servo_emu::faults::{FaultPlan, ReplyFate};
use crate::servo_emu::{Clock, ClockMode, Fault};

/// One status packet ready for the wire.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WireReply {
    /// Sender.
    pub id: u8,
    /// Encoded bytes.
    pub bytes: Vec<u8>,
    /// Wait before sending (return delay plus injected delay), real time.
    pub delay: Duration,
}

/// What the line saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LineStats {
    /// Packets with a good checksum.
    pub packets: u64,
    /// Packets with a bad checksum.
    pub bad_checksum: u64,
    /// Status packets sent.
    pub replies: u64,
    /// Replies withheld by faults.
    pub withheld: u64,
    /// Sync read instructions.
    pub sync_reads: u64,
    /// Sync write instructions.
    pub sync_writes: u64,
}

/// The servos on one emulated Feetech line.
#[derive(Debug)]
pub struct FeetechBus {
    servos: Vec<FeetechServo>,
    clock: Clock,
    faults: FaultPlan,
    stats: LineStats,
}

impl FeetechBus {
    /// Servos `(model, id)` at factory settings with baud code `baud`, at mid-range.
    pub fn new(servos: &[(FeetechModel, u8)], baud: u8, clock: ClockMode) -> Self {
        Self {
            servos: servos
                .iter()
                .map(|&(m, id)| FeetechServo::new(m, id, baud, (m.max_count() + 1) / 2))
                .collect(),
            clock: Clock::new(clock),
            faults: FaultPlan::new(),
            stats: LineStats::default(),
        }
    }

    /// Emulator time.
    pub fn now(&self) -> Duration {
        self.clock.now()
    }

    /// Counters.
    pub fn stats(&self) -> LineStats {
        self.stats
    }

    /// Inject a fault.
    pub fn inject(&mut self, fault: Fault) {
        self.faults.push(fault);
    }

    /// Remove every fault.
    pub fn clear_faults(&mut self) {
        self.faults.clear();
    }

    /// The servo with this id.
    pub fn servo(&self, id: u8) -> Option<&FeetechServo> {
        self.servos.iter().find(|s| s.id() == id)
    }

    /// The servo with this id, mutable.
    pub fn servo_mut(&mut self, id: u8) -> Option<&mut FeetechServo> {
        self.servos.iter_mut().find(|s| s.id() == id)
    }

    /// All servos.
    pub fn servos(&self) -> &[FeetechServo] {
        &self.servos
    }

    /// All servos, mutable.
    pub fn servos_mut(&mut self) -> &mut [FeetechServo] {
        &mut self.servos
    }

    /// Advance by `dt` of emulator time.
    pub fn advance(&mut self, dt: Duration) {
        self.clock.advance(dt);
        self.tick(dt);
    }

    /// Bring a real-time clock up to date.
    pub fn catch_up(&mut self) {
        let dt = self.clock.catch_up();
        self.tick(dt);
    }

    fn tick(&mut self, dt: Duration) {
        for (id, bits) in self.faults.take_due_alarms(self.clock.now()) {
            if let Some(s) = self.servo_mut(id) {
                s.raise_alarm(bits);
            }
        }
        for s in &mut self.servos {
            s.tick(dt.as_secs_f64());
        }
    }

    /// Handle one received packet; the replies in wire order.
    pub fn handle(&mut self, received: &Received) -> Vec<WireReply> {
        let dt = self.clock.on_request();
        self.tick(dt);
        let raw = match received {
            Received::BadSum { .. } => {
                self.stats.bad_checksum += 1;
                Vec::new()
            }
            Received::Request(r) => {
                self.stats.packets += 1;
                self.dispatch(r)
            }
        };
        let now = self.clock.now();
        let mut out = Vec::new();
        for (id, mut bytes) in raw {
            if self.faults.is_silent(id, now) {
                self.stats.withheld += 1;
                continue;
            }
            let delay = self.servo(id).map_or(Duration::ZERO, |s| {
                Duration::from_micros(u64::from(s.table().get8(at::RETURN_DELAY)) * 2)
            });
            let delay = match self.faults.fate(id) {
                ReplyFate::Drop => {
                    self.stats.withheld += 1;
                    continue;
                }
                ReplyFate::Corrupt => {
                    if let Some(b) = bytes.last_mut() {
                        *b ^= 0x5A;
                    }
                    delay
                }
                ReplyFate::Truncate => {
                    bytes.truncate(bytes.len() / 2);
                    delay
                }
                ReplyFate::BadHeader => {
                    bytes[1] = 0x00;
                    delay
                }
                ReplyFate::Delay(d) => delay + d,
                ReplyFate::Send => delay,
            };
            self.stats.replies += 1;
            out.push(WireReply { id, bytes, delay });
        }
        out
    }

    fn answers_all(&self, id: u8) -> bool {
        self.servo(id)
            .is_some_and(|s| s.table().get8(at::STATUS_LEVEL) >= 1)
    }

    fn read_reply(&self, id: u8, addr: u8, len: u8) -> Option<(u8, Vec<u8>)> {
        let s = self.servo(id)?;
        let data = s.table().slice(addr, len)?;
        Some((id, status(id, s.alarms(), data)))
    }

    fn dispatch(&mut self, r: &Request) -> Vec<(u8, Vec<u8>)> {
        let p = &r.params;
        match r.inst {
            Inst::Ping if r.id == BROADCAST => self
                .servos
                .iter()
                .filter(|s| s.model().sync_read())
                .map(|s| (s.id(), status(s.id(), s.alarms(), &[])))
                .collect(),
            Inst::Ping => self
                .servo(r.id)
                .map(|s| vec![(r.id, status(r.id, s.alarms(), &[]))])
                .unwrap_or_default(),
            Inst::Read if p.len() == 2 && r.id != BROADCAST => {
                self.read_reply(r.id, p[0], p[1]).into_iter().collect()
            }
            Inst::Write | Inst::RegWrite if !p.is_empty() => {
                let reg = r.inst == Inst::RegWrite;
                let targets: Vec<u8> = if r.id == BROADCAST {
                    self.servos.iter().map(FeetechServo::id).collect()
                } else {
                    vec![r.id]
                };
                for id in &targets {
                    if let Some(s) = self.servo_mut(*id) {
                        if reg {
                            s.reg_write(p[0], &p[1..]);
                        } else {
                            s.write(p[0], &p[1..]);
                        }
                    }
                }
                if r.id != BROADCAST && self.answers_all(r.id) {
                    let alarms = self.servo(r.id).map_or(0, FeetechServo::alarms);
                    vec![(r.id, status(r.id, alarms, &[]))]
                } else {
                    Vec::new()
                }
            }
            Inst::Action => {
                for s in &mut self.servos {
                    if r.id == BROADCAST || s.id() == r.id {
                        s.action();
                    }
                }
                if r.id != BROADCAST && self.answers_all(r.id) {
                    let alarms = self.servo(r.id).map_or(0, FeetechServo::alarms);
                    vec![(r.id, status(r.id, alarms, &[]))]
                } else {
                    Vec::new()
                }
            }
            Inst::SyncRead if r.id == BROADCAST && p.len() >= 2 => {
                self.stats.sync_reads += 1;
                let (addr, len) = (p[0], p[1]);
                p[2..]
                    .iter()
                    .filter(|&&id| self.servo(id).is_some_and(|s| s.model().sync_read()))
                    .filter_map(|&id| self.read_reply(id, addr, len))
                    .collect()
            }
            Inst::SyncWrite if r.id == BROADCAST && p.len() >= 2 => {
                self.stats.sync_writes += 1;
                let (addr, len) = (p[0], usize::from(p[1]));
                for chunk in p[2..].chunks(len + 1) {
                    if chunk.len() == len + 1 {
                        if let Some(s) = self.servo_mut(chunk[0]) {
                            s.write(addr, &chunk[1..]);
                        }
                    }
                }
                Vec::new()
            }
            _ => Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::feetech_emu::codec::RequestDecoder;

    fn packet(id: u8, inst: u8, params: &[u8]) -> Received {
        let mut b = vec![0xFF, 0xFF, id, params.len() as u8 + 2, inst];
        b.extend_from_slice(params);
        b.push(!b[2..].iter().fold(0u8, |a, x| a.wrapping_add(*x)));
        let mut d = RequestDecoder::new();
        d.feed(&b);
        d.next_request().unwrap()
    }

    #[test]
    fn sync_read_answers_in_the_asked_order_and_scs_stays_silent() {
        let clock = ClockMode::PerRequest(Duration::from_millis(1));
        let mut bus = FeetechBus::new(
            &[(FeetechModel::Sts3215, 1), (FeetechModel::Sts3215, 2)],
            0,
            clock,
        );
        let replies = bus.handle(&packet(BROADCAST, 0x82, &[3, 2, 2, 9, 1]));
        let ids: Vec<u8> = replies.iter().map(|r| r.id).collect();
        assert_eq!(ids, [2, 1]);
        assert_eq!(replies[0].bytes, status(2, 0, &[0x09, 0x03]));
        let mut scs = FeetechBus::new(&[(FeetechModel::Scs0009, 1)], 0, clock);
        assert!(scs.handle(&packet(BROADCAST, 0x82, &[3, 2, 1])).is_empty());
        assert_eq!(
            scs.handle(&packet(1, 0x02, &[3, 2]))[0].bytes,
            status(1, 0, &[0x05, 0x04])
        );
    }

    #[test]
    fn sync_write_and_faults() {
        let clock = ClockMode::PerRequest(Duration::from_millis(1));
        let mut bus = FeetechBus::new(
            &[(FeetechModel::Sts3215, 1), (FeetechModel::Sts3215, 2)],
            0,
            clock,
        );
        assert!(bus
            .handle(&packet(BROADCAST, 0x83, &[40, 1, 1, 1, 2, 1]))
            .is_empty());
        assert!(bus.servos().iter().all(FeetechServo::torque_on));
        bus.inject(Fault::DropReplies {
            id: Some(1),
            count: 1,
        });
        assert!(bus.handle(&packet(1, 0x01, &[])).is_empty());
        assert_eq!(bus.handle(&packet(1, 0x01, &[])).len(), 1);
        bus.inject(Fault::Alarm {
            id: 2,
            at: Duration::ZERO,
            bits: 0x20,
        });
        let r = bus.handle(&packet(2, 0x01, &[]));
        assert_eq!(r[0].bytes, status(2, 0x20, &[]));
    }
}
