//! Serving the emulated Feetech line on a pseudo-terminal (through a symlink at a chosen path,
//! like `/dev/ttyACM0`): any client that speaks the protocol, the hips driver or scservo_sdk,
//! opens the pty's slave side and exchanges the bytes a real bus carries.

use std::fs::File;
use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use super::bus::FeetechBus;
use super::codec::RequestDecoder;
use super::table::{at, FeetechModel};
use crate::pty::{make_link, open_line, read_some, stopping, write_all, Served};
use crate::servo_emu::{ClockMode, Fault};
use crate::MockError;

/// Baud rate (bit/s) of a Feetech baud code.
pub fn feetech_baud_of_code(code: u8) -> Option<u32> {
    [
        1_000_000, 500_000, 250_000, 128_000, 115_200, 76_800, 57_600, 38_400,
    ]
    .get(usize::from(code))
    .copied()
}

/// Feetech baud code of a baud rate.
pub fn feetech_code_of_baud(baud: u32) -> Option<u8> {
    (0..8u8).find(|&c| feetech_baud_of_code(c) == Some(baud))
}

/// How to build and serve an emulated Feetech line.
#[derive(Debug, Clone)]
pub struct FeetechEmulatorConfig {
    /// Servos `(model, id)`.
    pub servos: Vec<(FeetechModel, u8)>,
    /// Baud code the servos start with (0 = 1 Mbps).
    pub baud_code: u8,
    /// How emulator time advances.
    pub clock: ClockMode,
    /// Return delay register value (2 µs units).
    pub return_delay_code: u8,
    /// Backlash of every servo (counts, full width).
    pub backlash_counts: f64,
    /// Where to put a symlink to the pty.
    pub link: Option<PathBuf>,
}

impl FeetechEmulatorConfig {
    /// Servos of one model at 1 Mbps, return delay 0, no backlash, 5 ms of emulator time per
    /// request, no symlink: what tests want.
    pub fn for_tests(model: FeetechModel, ids: &[u8]) -> Self {
        Self {
            servos: ids.iter().map(|&id| (model, id)).collect(),
            baud_code: 0,
            clock: ClockMode::PerRequest(Duration::from_millis(5)),
            return_delay_code: 0,
            backlash_counts: 0.0,
            link: None,
        }
    }
}

/// A running Feetech emulator. Dropping it stops the thread and removes the symlink.
pub struct FeetechEmulator {
    bus: Arc<Mutex<FeetechBus>>,
    served: Served,
    pty_path: PathBuf,
    _slave: OwnedFd,
}

impl std::fmt::Debug for FeetechEmulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FeetechEmulator")
            .field("pty_path", &self.pty_path)
            .field("link", &self.served.link())
            .finish_non_exhaustive()
    }
}

fn lock(bus: &Mutex<FeetechBus>) -> MutexGuard<'_, FeetechBus> {
    match bus.lock() {
        Ok(g) => g,
        Err(poisoned) => poisoned.into_inner(),
    }
}

impl FeetechEmulator {
    /// Create the pty (and symlink) and start answering on a thread.
    pub fn start(config: FeetechEmulatorConfig) -> Result<Self, MockError> {
        let mut ids: Vec<u8> = config.servos.iter().map(|s| s.1).collect();
        ids.sort_unstable();
        if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
            return Err(MockError::EmulatorConfig {
                field: "servos".into(),
                reason: format!("id {} twice", w[0]),
            });
        }
        if let Some(&id) = ids.iter().find(|&&id| id > 253) {
            return Err(MockError::EmulatorConfig {
                field: "servos".into(),
                reason: format!("id {id} is above 253"),
            });
        }
        if feetech_baud_of_code(config.baud_code).is_none() {
            return Err(MockError::EmulatorConfig {
                field: "baud_code".into(),
                reason: format!("{} is not a Feetech baud code (0..=7)", config.baud_code),
            });
        }
        let mut bus = FeetechBus::new(&config.servos, config.baud_code, config.clock);
        for s in bus.servos_mut() {
            s.poke(at::RETURN_DELAY, u16::from(config.return_delay_code), false);
            s.set_backlash(config.backlash_counts);
        }
        let line = open_line()?;
        if let Some(link) = &config.link {
            make_link(link, &line.path)?;
        }
        let bus = Arc::new(Mutex::new(bus));
        let served = {
            let (bus, master) = (Arc::clone(&bus), line.master);
            Served::spawn("feetech-emulator", config.link, move |stop| {
                serve(master, bus, stop)
            })?
        };
        Ok(Self {
            bus,
            served,
            pty_path: line.path,
            _slave: line.slave,
        })
    }

    /// Path of the pty slave (e.g. `/dev/pts/7`).
    pub fn pty_path(&self) -> &Path {
        &self.pty_path
    }

    /// The path a client should open: the symlink if one was made, else the pty.
    pub fn port(&self) -> &Path {
        self.served.link().unwrap_or(&self.pty_path)
    }

    /// Lock the line to inspect or change servos (keep it short: the server waits).
    pub fn bus(&self) -> MutexGuard<'_, FeetechBus> {
        lock(&self.bus)
    }

    /// Inject a fault.
    pub fn inject(&self, fault: Fault) {
        self.bus().inject(fault);
    }

    /// Stop serving and remove the symlink.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.served.shutdown();
    }
}

impl Drop for FeetechEmulator {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn serve(mut master: File, bus: Arc<Mutex<FeetechBus>>, stop: Arc<AtomicBool>) {
    let mut decoder = RequestDecoder::new();
    let mut buf = [0u8; 4096];
    while !stopping(&stop) {
        let Some(n) = read_some(&mut master, &mut buf, "feetech emulator") else {
            lock(&bus).catch_up();
            continue;
        };
        decoder.feed(&buf[..n]);
        while let Some(packet) = decoder.next_request() {
            let replies = lock(&bus).handle(&packet);
            for r in replies {
                if r.delay > Duration::from_micros(50) {
                    std::thread::sleep(r.delay);
                }
                write_all(&mut master, &r.bytes);
            }
        }
    }
}
