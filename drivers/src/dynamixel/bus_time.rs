//! A model of how long one control cycle takes on a Dynamixel bus, to tell what control rate a
//! rig allows and which of the usual causes slows it down (FTDI latency timer, Return Delay
//! Time, low baud rate, reading servos one by one).
//!
//! Per byte: 10 bits on the wire (start, 8 data, stop). Packet sizes (no byte stuffing):
//! instruction = 10 + parameters, status = 11 + parameters. A sync read costs one instruction,
//! then each servo in turn waits its return delay and sends its status. The USB-serial adapter
//! (FTDI, as in the U2D2) holds received bytes until its latency timer expires, once per read
//! transaction; each USB transfer also waits for a bus frame (`usb_frame`).

use std::time::Duration;

/// What the bus time depends on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BusTiming {
    /// Baud rate (bit/s).
    pub baud: u32,
    /// Return Delay Time of each servo.
    pub return_delay: Duration,
    /// USB-serial latency timer (FTDI default 16 ms; 1 ms recommended).
    pub latency_timer: Duration,
    /// Wait per USB transfer for a bus frame (125 µs for a high-speed adapter like the U2D2's
    /// FT232H, 1 ms for full speed).
    pub usb_frame: Duration,
}

impl BusTiming {
    /// A well set-up U2D2 bus: `baud`, Return Delay 0, latency timer 1 ms, high-speed USB.
    pub fn tuned(baud: u32) -> Self {
        Self {
            baud,
            return_delay: Duration::ZERO,
            latency_timer: Duration::from_millis(1),
            usb_frame: Duration::from_micros(125),
        }
    }

    /// Time to send `bytes` bytes.
    pub fn wire(&self, bytes: usize) -> Duration {
        let baud = f64::from(self.baud.max(1));
        Duration::from_secs_f64(bytes as f64 * 10.0 / baud)
    }
}

/// The estimate for one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleEstimate {
    /// Bytes sent by the host per cycle.
    pub bytes_out: usize,
    /// Bytes sent by the servos per cycle.
    pub bytes_in: usize,
    /// Time all those bytes take on the wire.
    pub wire: Duration,
    /// Time spent in servo return delays.
    pub return_delays: Duration,
    /// Time spent waiting on the adapter (latency timer and USB frames).
    pub adapter: Duration,
    /// Whole cycle.
    pub cycle: Duration,
    /// Cycles per second the bus allows.
    pub rate_hz: f64,
}

fn finish(
    t: &BusTiming,
    bytes_out: usize,
    bytes_in: usize,
    reads: u32,
    transfers: u32,
    servos_answering: u32,
) -> CycleEstimate {
    let wire = t.wire(bytes_out + bytes_in);
    let return_delays = t.return_delay * servos_answering;
    let adapter = t.latency_timer * reads + t.usb_frame * transfers;
    let cycle = wire + return_delays + adapter;
    let rate_hz = if cycle.is_zero() {
        f64::INFINITY
    } else {
        1.0 / cycle.as_secs_f64()
    };
    CycleEstimate {
        bytes_out,
        bytes_in,
        wire,
        return_delays,
        adapter,
        cycle,
        rate_hz,
    }
}

/// One cycle of a sync write of `write_len` bytes plus a sync read of `read_len` bytes to
/// `servos` servos — what the arm driver does each control step.
pub fn sync_cycle(
    t: &BusTiming,
    servos: usize,
    read_len: usize,
    write_len: usize,
) -> CycleEstimate {
    let sync_write = 10 + 4 + servos * (1 + write_len);
    let sync_read = 10 + 4 + servos;
    let replies = servos * (11 + read_len);
    finish(t, sync_write + sync_read, replies, 1, 3, servos as u32)
}

/// The same cycle done the slow way: a sync write, then one read instruction per servo.
pub fn one_by_one_cycle(
    t: &BusTiming,
    servos: usize,
    read_len: usize,
    write_len: usize,
) -> CycleEstimate {
    let sync_write = 10 + 4 + servos * (1 + write_len);
    let reads = servos * (10 + 4);
    let replies = servos * (11 + read_len);
    finish(
        t,
        sync_write + reads,
        replies,
        servos as u32,
        1 + 2 * servos as u32,
        servos as u32,
    )
}

/// Bytes the driver reads per servo per cycle (Moving … Present Position, 122..136).
pub const DRIVER_READ_LEN: usize = 14;
/// Bytes the driver writes per servo per cycle (Goal Position).
pub const DRIVER_WRITE_LEN: usize = 4;

/// Advice for a rig: which of the usual causes applies, and what fixing it buys, as lines for
/// people.
pub fn advice(t: &BusTiming, servos: usize) -> Vec<String> {
    let now = sync_cycle(t, servos, DRIVER_READ_LEN, DRIVER_WRITE_LEN);
    let mut lines = vec![format!(
        "{servos} servos at {} bit/s: one sync-write + sync-read cycle takes {:.2} ms (wire {:.2} ms, \
         return delays {:.2} ms, adapter {:.2} ms): up to {:.0} Hz",
        t.baud,
        ms(now.cycle),
        ms(now.wire),
        ms(now.return_delays),
        ms(now.adapter),
        now.rate_hz
    )];
    if t.latency_timer > Duration::from_millis(1) {
        let fixed = sync_cycle(
            &BusTiming {
                latency_timer: Duration::from_millis(1),
                ..*t
            },
            servos,
            DRIVER_READ_LEN,
            DRIVER_WRITE_LEN,
        );
        lines.push(format!(
            "the USB latency timer is {:.0} ms: set it to 1 ms for {:.0} Hz \
             (echo 1 | sudo tee /sys/bus/usb-serial/devices/ttyUSB0/latency_timer)",
            ms(t.latency_timer),
            fixed.rate_hz
        ));
    }
    if !t.return_delay.is_zero() {
        let fixed = sync_cycle(
            &BusTiming {
                return_delay: Duration::ZERO,
                ..*t
            },
            servos,
            DRIVER_READ_LEN,
            DRIVER_WRITE_LEN,
        );
        lines.push(format!(
            "Return Delay Time is {:.0} us per servo: write 0 to return_delay_time (register 9, torque off) for {:.0} Hz",
            t.return_delay.as_secs_f64() * 1e6,
            fixed.rate_hz
        ));
    }
    if t.baud < 1_000_000 {
        let fixed = sync_cycle(
            &BusTiming {
                baud: 1_000_000,
                ..*t
            },
            servos,
            DRIVER_READ_LEN,
            DRIVER_WRITE_LEN,
        );
        lines.push(format!(
            "the bus runs at {} bit/s: 1 Mbps (baud_rate register 8 = 3) gives {:.0} Hz",
            t.baud, fixed.rate_hz
        ));
    }
    let slow = one_by_one_cycle(t, servos, DRIVER_READ_LEN, DRIVER_WRITE_LEN);
    lines.push(format!(
        "reading the servos one by one instead of by sync read would give {:.0} Hz",
        slow.rate_hz
    ));
    lines
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_of_a_four_servo_cycle() {
        let e = sync_cycle(&BusTiming::tuned(1_000_000), 4, 14, 4);
        // sync write 10+4+4*5 = 34, sync read 10+4+4 = 18, replies 4*25 = 100.
        assert_eq!(e.bytes_out, 52);
        assert_eq!(e.bytes_in, 100);
        assert!((e.wire.as_secs_f64() - 152e-5).abs() < 1e-9);
        // 1.52 ms wire + 1 ms latency + 3 x 0.125 ms frames = 2.895 ms.
        assert!(
            (e.cycle.as_secs_f64() - 2.895e-3).abs() < 1e-6,
            "{:?}",
            e.cycle
        );
    }

    #[test]
    fn default_latency_timer_dominates() {
        let slow = BusTiming {
            latency_timer: Duration::from_millis(16),
            return_delay: Duration::from_micros(500),
            ..BusTiming::tuned(57_600)
        };
        let e = sync_cycle(&slow, 6, 14, 4);
        assert!(e.rate_hz < 20.0, "{}", e.rate_hz);
        let lines = advice(&slow, 6);
        assert!(lines.iter().any(|l| l.contains("latency timer is 16 ms")));
        assert!(lines
            .iter()
            .any(|l| l.contains("Return Delay Time is 500 us")));
        assert!(lines.iter().any(|l| l.contains("57600")));
        let tuned = advice(&BusTiming::tuned(1_000_000), 6);
        assert_eq!(tuned.len(), 2, "{tuned:?}");
    }

    #[test]
    fn one_by_one_is_slower() {
        let t = BusTiming::tuned(1_000_000);
        assert!(one_by_one_cycle(&t, 6, 14, 4).cycle > sync_cycle(&t, 6, 14, 4).cycle);
    }
}
