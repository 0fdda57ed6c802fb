//! The move loop of [`FeetechArm`]: poll the servos' state until the move has arrived (every
//! joint within the tolerance and not moving), a stop is requested, a joint stays over the load
//! limit for the overload time (a protective stop), or the timeout passes; and what the arm does
//! after a stop or a failed move (hold, or torque off).

use std::time::{Duration, Instant};

use super::arm::FeetechArm;
use super::registers as reg;
use crate::dynamixel::FaultAction;
use crate::DriverError;

impl FeetechArm {
    /// Leave the arm as `on_fault` says after a failed move; the words for the error.
    pub(super) fn after_fault(&mut self) -> String {
        let action = self.config.on_fault;
        let r = match action {
            FaultAction::Hold => self.hold(),
            FaultAction::TorqueOff => self.all_torque_off(),
        };
        match r {
            Ok(()) => action.describe().to_string(),
            Err(e) => format!("could not leave it {}: {e}", action.describe()),
        }
    }

    pub(super) fn all_torque_off(&mut self) -> Result<(), DriverError> {
        let mut first_err = None;
        for id in self.ids() {
            if let Err(e) = self.bus().write(
                id,
                reg::TORQUE_ENABLE.address,
                &[0],
                reg::TORQUE_ENABLE.name,
            ) {
                first_err.get_or_insert(e);
            }
        }
        first_err.map_or(Ok(()), Err)
    }

    /// Act on a stop request now ([`crate::stop::stop_now`]). Returns the error a move
    /// reports.
    pub(super) fn stop_now(&mut self) -> DriverError {
        let token = self.stop.clone();
        crate::stop::stop_now(self, &token)
    }

    pub(super) fn wait_arrival(
        &mut self,
        goal_rad: &[f64],
        goal: &[i32],
        timeout: Duration,
    ) -> Result<Vec<f64>, DriverError> {
        let start = Instant::now();
        let tol = self.config.tolerance;
        let mut over_since: Vec<Option<Instant>> = vec![None; goal.len()];
        loop {
            if self.stop.is_requested() {
                return Err(self.stop_now());
            }
            let state = self.read_state()?;
            let now = Instant::now();
            let errors: Vec<f64> = state
                .iter()
                .zip(goal)
                .zip(&self.config.joints)
                .map(|((s, &g), j)| (f64::from(s.counts - g) * j.rad_per_count()).abs())
                .collect();
            if errors.iter().all(|&e| e <= tol) && state.iter().all(|s| !s.moving) {
                return Ok(state.iter().map(|s| s.position).collect());
            }
            if let Some(limit) = self.config.max_load_percent {
                for (k, s) in state.iter().enumerate() {
                    let load_percent = s.load.abs() * 100.0;
                    if errors[k] <= tol || load_percent < limit {
                        over_since[k] = None;
                        continue;
                    }
                    let since = *over_since[k].get_or_insert(now);
                    if now - since >= self.config.overload_time {
                        let after = self.after_fault();
                        let j = &self.config.joints[k];
                        return Err(DriverError::Overload {
                            joint: j.name.clone(),
                            id: j.id,
                            load_percent,
                            limit_percent: limit,
                            over_ms: (now - since).as_millis() as u64,
                            present_deg: s.position.to_degrees(),
                            after,
                        });
                    }
                }
            }
            if now - start >= timeout {
                let (k, &e) = errors
                    .iter()
                    .enumerate()
                    .max_by(|a, b| a.1.total_cmp(b.1))
                    .unwrap_or((0, &0.0));
                let after = self.after_fault();
                let j = &self.config.joints[k];
                return Err(DriverError::MoveTimeout {
                    timeout_ms: timeout.as_millis() as u64,
                    joint: j.name.clone(),
                    id: j.id,
                    error_rad: e,
                    tolerance_rad: tol,
                    goal_deg: goal_rad.get(k).copied().unwrap_or(f64::NAN).to_degrees(),
                    present_deg: state[k].position.to_degrees(),
                    load_percent: state[k].load * 100.0,
                    after,
                });
            }
            std::thread::sleep(self.config.poll_interval);
        }
    }
}
