//! The bus keeper: a thread beside a connected [`super::DynamixelArm`] that keeps Bus Watchdog
//! (register 98) fed and acts on the arm's stop token while no move is running.
//!
//! Every `feed_interval` (a third of the watchdog period, at most 50 ms) it takes the bus and
//! sends one sync read of Moving to every servo: an instruction packet, which is what the
//! watchdog counts. If the stop token asks for torque off it turns torque off on every servo
//! (a sync write, no reply to wait for) and confirms it on the token; if it asks for a hold it
//! writes goal = present once. A move in progress does the same at its own polls; both are
//! idempotent. When the process dies, the feeding stops and the servos' watchdog stops them.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use hips::hardware::{StopLevel, StopToken};

use super::config::{ArmConfig, BUS_WATCHDOG_UNIT};
use super::link::ServoLink;
use super::registers as reg;
use crate::DriverError;

/// Lock the shared bus (a panic elsewhere does not make the bus unusable for stopping).
pub(super) fn lock(link: &Mutex<ServoLink>) -> MutexGuard<'_, ServoLink> {
    link.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// How often the keeper talks: a third of the watchdog period, at most 50 ms.
pub(super) fn feed_interval(config: &ArmConfig) -> Duration {
    let units = u32::from(config.bus_watchdog_units());
    let period = if units == 0 {
        Duration::from_millis(150)
    } else {
        BUS_WATCHDOG_UNIT * units
    };
    (period / 3).clamp(Duration::from_millis(5), Duration::from_millis(50))
}

/// Goal = present position on every servo in `ids`.
pub(super) fn hold(link: &mut ServoLink, ids: &[u8]) -> Result<(), DriverError> {
    let replies = link.sync_read(
        ids,
        reg::PRESENT_POSITION.address,
        4,
        reg::PRESENT_POSITION.name,
    )?;
    let data: Vec<(u8, Vec<u8>)> = replies.into_iter().map(|r| (r.id, r.data)).collect();
    link.sync_write(
        reg::GOAL_POSITION.address,
        4,
        &data,
        reg::GOAL_POSITION.name,
    )
}

/// Torque off on every servo in `ids`, in one sync write (no replies to wait for).
pub(super) fn torque_off(link: &mut ServoLink, ids: &[u8]) -> Result<(), DriverError> {
    let data: Vec<(u8, Vec<u8>)> = ids.iter().map(|&id| (id, vec![0u8])).collect();
    link.sync_write(
        reg::TORQUE_ENABLE.address,
        1,
        &data,
        reg::TORQUE_ENABLE.name,
    )
}

/// The running keeper thread.
#[derive(Debug)]
pub(super) struct Keeper {
    quit: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Keeper {
    /// Start feeding `ids` on `link` every `every`, watching the token in `stop`.
    pub(super) fn start(
        link: Arc<Mutex<ServoLink>>,
        ids: Vec<u8>,
        stop: Arc<Mutex<StopToken>>,
        every: Duration,
    ) -> Self {
        let quit = Arc::new(AtomicBool::new(false));
        let q = quit.clone();
        let thread = std::thread::Builder::new()
            .name("dynamixel-keeper".into())
            .spawn(move || run(&link, &ids, &stop, every, &q))
            .ok();
        Self { quit, thread }
    }

    /// Stop the thread and wait for it.
    pub(super) fn stop(mut self) {
        self.quit.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

impl Drop for Keeper {
    fn drop(&mut self) {
        self.quit.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

fn run(
    link: &Mutex<ServoLink>,
    ids: &[u8],
    stop: &Mutex<StopToken>,
    every: Duration,
    quit: &AtomicBool,
) {
    let mut held = false;
    while !quit.load(Ordering::SeqCst) {
        std::thread::park_timeout(every);
        if quit.load(Ordering::SeqCst) {
            break;
        }
        let token = stop
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone();
        let mut bus = lock(link);
        let result = match token.level() {
            StopLevel::TorqueOff if !token.torque_off_confirmed() => {
                let r = torque_off(&mut bus, ids);
                token.confirm_torque_off();
                r
            }
            StopLevel::Hold if !held => {
                held = true;
                hold(&mut bus, ids)
            }
            level => {
                held &= level != StopLevel::Run;
                bus.sync_read(ids, reg::MOVING.address, 1, "bus watchdog feed")
                    .map(|_| ())
            }
        };
        if let Err(e) = result {
            tracing::debug!("bus keeper: {e}");
        }
    }
}
