//! Serving the emulated bus on a pseudo-terminal: the driver opens the pty's slave side (through
//! a symlink at a chosen path, like `/dev/ttyUSB0`) and exchanges the same bytes a real bus
//! carries; a thread on the master side answers until stopped.

use std::fs::File;
use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use super::bus::ServoBus;
use super::clock::ClockMode;
use super::control_table::ServoModel;
use super::faults::Fault;
use super::packet::Decoder;
use super::servo::PresentHook;
use crate::pty::{make_link, open_line, read_some, stopping, write_all, Served};
use crate::MockError;

/// How to build and serve an emulated bus.
#[derive(Debug, Clone)]
pub struct EmulatorConfig {
    /// Servos on the bus, `(model, id)`.
    pub servos: Vec<(ServoModel, u8)>,
    /// Baud Rate register value the servos start with (3 = 1 Mbps).
    pub baud_code: u8,
    /// How emulator time advances.
    pub clock: ClockMode,
    /// Return Delay Time register value the servos start with (units of 2 µs; the X-series
    /// factory value is 250 = 500 µs).
    pub return_delay_code: u8,
    /// Whether the serving thread really waits the return delay before each reply.
    pub honour_return_delay: bool,
    /// Where to put a symlink to the pty (`None`: no symlink; use the pty path).
    pub link: Option<PathBuf>,
}

impl EmulatorConfig {
    /// Servos of one model with the given ids, at 1 Mbps, Return Delay 0, simulated time
    /// advancing 5 ms per request, no symlink: the setup tests want.
    pub fn for_tests(model: ServoModel, ids: &[u8]) -> Self {
        Self {
            servos: ids.iter().map(|&id| (model, id)).collect(),
            baud_code: 3,
            clock: ClockMode::PerRequest(Duration::from_millis(5)),
            return_delay_code: 0,
            honour_return_delay: false,
            link: None,
        }
    }
}

/// Baud rate in bit/s of a Baud Rate register value, `None` for unknown codes.
pub fn baud_of_code(code: u8) -> Option<u32> {
    Some(match code {
        0 => 9_600,
        1 => 57_600,
        2 => 115_200,
        3 => 1_000_000,
        4 => 2_000_000,
        5 => 3_000_000,
        6 => 4_000_000,
        7 => 4_500_000,
        _ => return None,
    })
}

/// Baud Rate register value of a baud rate, `None` if X-series servos cannot run at it.
pub fn code_of_baud(baud: u32) -> Option<u8> {
    (0..=7).find(|&c| baud_of_code(c) == Some(baud))
}

/// A running emulator. Dropping it stops the thread and removes the symlink.
pub struct ServoEmulator {
    bus: Arc<Mutex<ServoBus>>,
    served: Served,
    pty_path: PathBuf,
    // Held open so the master never sees a hang-up while no client is connected.
    _slave: OwnedFd,
}

impl std::fmt::Debug for ServoEmulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServoEmulator")
            .field("pty_path", &self.pty_path)
            .field("link", &self.served.link())
            .finish_non_exhaustive()
    }
}

impl ServoEmulator {
    /// Create the pty (and symlink), and start answering on a thread.
    pub fn start(config: EmulatorConfig) -> Result<Self, MockError> {
        // Two servos may share an id (new servos all ship as id 1): their replies collide.
        let ids: Vec<u8> = config.servos.iter().map(|s| s.1).collect();
        if let Some(&id) = ids.iter().find(|&&id| id > 252) {
            return Err(MockError::EmulatorConfig {
                field: "servos".into(),
                reason: format!("id {id} is above 252"),
            });
        }
        if baud_of_code(config.baud_code).is_none() {
            return Err(MockError::EmulatorConfig {
                field: "baud_code".into(),
                reason: format!(
                    "{} is not a Baud Rate register value (0..=7)",
                    config.baud_code
                ),
            });
        }
        let mut bus = ServoBus::new(&config.servos, config.baud_code, config.clock);
        for &(_, id) in &config.servos {
            if let Some(s) = bus.servo_mut(id) {
                s.set_register(9, 1, i64::from(config.return_delay_code));
            }
        }
        let line = open_line()?;
        if let Some(link) = &config.link {
            make_link(link, &line.path)?;
        }
        let bus = Arc::new(Mutex::new(bus));
        let slave = line.slave.try_clone().map_err(|e| MockError::Pty {
            what: "dup",
            source: e,
        })?;
        let served = {
            let (bus, master) = (Arc::clone(&bus), line.master);
            let honour = config.honour_return_delay;
            Served::spawn("servo-emulator", config.link, move |stop| {
                serve(master, slave, bus, stop, honour)
            })?
        };
        Ok(Self {
            bus,
            served,
            pty_path: line.path,
            _slave: line.slave,
        })
    }

    /// Path of the pty slave device (e.g. `/dev/pts/7`).
    pub fn pty_path(&self) -> &Path {
        &self.pty_path
    }

    /// The path a driver should open: the symlink if one was made, else the pty.
    pub fn port(&self) -> &Path {
        self.served.link().unwrap_or(&self.pty_path)
    }

    /// Lock the bus to inspect or change servos (keep the lock short: the server waits).
    pub fn bus(&self) -> MutexGuard<'_, ServoBus> {
        match self.bus.lock() {
            Ok(g) => g,
            Err(poisoned) => poisoned.into_inner(),
        }
    }

    /// Inject a fault.
    pub fn inject(&self, fault: Fault) {
        self.bus().inject(fault);
    }

    /// Install a present-position hook (see [`PresentHook`]).
    pub fn set_present_hook(&self, hook: Option<PresentHook>) {
        self.bus().set_present_hook(hook);
    }

    /// Force servo `id`'s present position (counts); `None` returns it to the motion model.
    /// Returns false if there is no such servo.
    pub fn set_present_override(&self, id: u8, counts: Option<i32>) -> bool {
        self.bus()
            .servo_mut(id)
            .map(|s| s.set_present_override(counts))
            .is_some()
    }

    /// Raise alarm bits on servo `id` now. Returns false if there is no such servo.
    pub fn raise_alarm(&self, id: u8, bits: u8) -> bool {
        self.bus()
            .servo_mut(id)
            .map(|s| s.raise_alarm(bits))
            .is_some()
    }

    /// Stall servo `id` (its shaft cannot move; see [`super::servo::Servo::set_stalled`]) or release it.
    /// Returns false if there is no such servo.
    pub fn set_stalled(&self, id: u8, stalled: bool) -> bool {
        self.bus()
            .servo_mut(id)
            .map(|s| s.set_stalled(stalled))
            .is_some()
    }

    /// Put a constant load on servo `id`: `percent` of its stall torque against the motor,
    /// toward lower counts (see [`super::servo::Servo::set_load_percent`]). Returns false if
    /// there is no such servo.
    pub fn set_load_percent(&self, id: u8, percent: f64) -> bool {
        self.bus()
            .servo_mut(id)
            .map(|s| s.set_load_percent(percent))
            .is_some()
    }

    /// Stop serving and remove the symlink.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.served.shutdown();
    }
}

impl Drop for ServoEmulator {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn lock(bus: &Mutex<ServoBus>) -> MutexGuard<'_, ServoBus> {
    match bus.lock() {
        Ok(g) => g,
        Err(poisoned) => poisoned.into_inner(),
    }
}

/// The line speed the client set on the pty (bit/s): termios2's output speed, which `serial2`
/// sets with `BOTHER` and the kernel fills for standard rates too; `None` where it cannot be
/// read (then every servo hears every packet).
#[cfg(target_os = "linux")]
pub fn line_baud(fd: &OwnedFd) -> Option<u32> {
    use std::os::fd::AsRawFd;
    // SAFETY: an all-zero termios2 is a valid value of this plain C struct.
    let mut t: nix::libc::termios2 = unsafe { std::mem::zeroed() };
    // SAFETY: TCGETS2 writes one termios2 into `t`, which we own; `fd` is open for the call.
    let r = unsafe { nix::libc::ioctl(fd.as_raw_fd(), nix::libc::TCGETS2, &mut t) };
    (r == 0 && t.c_ospeed > 0).then_some(t.c_ospeed)
}

/// The line speed the client set on the pty; not readable on this platform.
#[cfg(not(target_os = "linux"))]
pub fn line_baud(_fd: &OwnedFd) -> Option<u32> {
    None
}

fn serve(
    mut master: File,
    line: OwnedFd,
    bus: Arc<Mutex<ServoBus>>,
    stop: Arc<AtomicBool>,
    honour_delay: bool,
) {
    let mut decoder = Decoder::new();
    let mut buf = [0u8; 4096];
    while !stopping(&stop) {
        let Some(n) = read_some(&mut master, &mut buf, "servo emulator") else {
            lock(&bus).catch_up();
            continue;
        };
        decoder.push(&buf[..n]);
        let baud = line_baud(&line);
        while let Some(packet) = decoder.next_packet() {
            let replies = {
                let mut b = lock(&bus);
                b.set_line_baud(baud);
                b.handle(&packet)
            };
            for r in replies {
                if honour_delay || r.delay > Duration::from_millis(1) {
                    std::thread::sleep(r.delay);
                }
                write_all(&mut master, &r.bytes);
            }
        }
    }
}
