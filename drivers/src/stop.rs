//! What both servo arms (Dynamixel, Feetech) do on a stop request: act on it now (hold, or
//! torque off and confirm it), and, closing after a hold request, still honour a torque-off
//! asked for just after it.

use std::time::{Duration, Instant};

use hips::hardware::{StopLevel, StopToken};

use crate::DriverError;

/// The three things a servo arm does when a stop is requested.
pub(crate) trait Stoppable {
    /// Turn torque off on every joint.
    fn torque_off_all(&mut self) -> Result<(), DriverError>;
    /// Hold every joint where it is.
    fn hold_all(&mut self) -> Result<(), DriverError>;
    /// Where the joints are (rad), for the error.
    fn positions_rad(&mut self) -> Result<Vec<f64>, DriverError>;
}

/// Act on the stop request of `token` now: torque off (confirmed on the token, even if the
/// bus failed) when it asks for that, else hold. Returns the error a move reports: where the
/// arm stopped and what was done, or the bus error that kept it from being done.
pub(crate) fn stop_now<S: Stoppable>(arm: &mut S, token: &StopToken) -> DriverError {
    let after = if token.level() == StopLevel::TorqueOff {
        let r = arm.torque_off_all();
        token.confirm_torque_off();
        if let Err(e) = r {
            return e;
        }
        "torque turned off"
    } else {
        if let Err(e) = arm.hold_all() {
            return e;
        }
        "holding where it is"
    };
    let joints_deg = arm
        .positions_rad()
        .map(|q| q.iter().map(|v| v.to_degrees()).collect())
        .unwrap_or_default();
    DriverError::Stopped {
        joints_deg,
        after: after.into(),
    }
}

/// How long an arm being closed after a hold request waits for that request to become a
/// torque-off (a second signal: its handler may run just after the command, seeing its move
/// refused, has started to close the arm).
pub(crate) const STOP_ESCALATION_GRACE: Duration = Duration::from_millis(50);

/// The stop level to close the arm with: at once when nothing or a torque-off was asked for;
/// after a hold, the level once it has become a torque-off or [`STOP_ESCALATION_GRACE`] has
/// passed.
pub(crate) fn closing_level(token: &StopToken) -> StopLevel {
    let start = Instant::now();
    loop {
        let level = token.level();
        if level != StopLevel::Hold || start.elapsed() >= STOP_ESCALATION_GRACE {
            return level;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}
