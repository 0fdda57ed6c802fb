//! The move loop of [`DynamixelArm`]: poll the servos until the goal is reached, a stop is
//! requested, a joint stays overloaded, or the timeout passes. Every poll is at most
//! `poll_interval` (≤ 50 ms) after the last one, so a stop request is acted on within one poll.

use std::time::{Duration, Instant};

use hips::hardware::StopToken;

use super::arm::DynamixelArm;
use super::config::FaultAction;
use super::keeper;
use crate::DriverError;

impl DynamixelArm {
    /// Leave the arm as [`super::ArmConfig::on_fault`] says after a failed move; returns
    /// what was done, for the error message.
    pub(super) fn after_fault(&mut self) -> String {
        let action = self.config.on_fault;
        let ids = self.ids();
        let r = match action {
            FaultAction::Hold => self.hold(),
            FaultAction::TorqueOff => keeper::torque_off(&mut self.bus(), &ids),
        };
        match r {
            Ok(()) => action.describe().to_string(),
            Err(e) => format!("could not leave it {}: {e}", action.describe()),
        }
    }

    pub(super) fn wait_arrival(
        &mut self,
        goal_rad: &[f64],
        goal: &[i32],
        timeout: Duration,
        token: &StopToken,
    ) -> Result<Vec<f64>, DriverError> {
        let start = Instant::now();
        let tol = self.config.tolerance;
        let n = goal.len();
        let mut over_since: Vec<Option<Instant>> = vec![None; n];
        loop {
            if token.is_requested() {
                return Err(self.stop_now(token));
            }
            let state = self.read_state()?;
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
                let now = Instant::now();
                for (k, s) in state.iter().enumerate() {
                    if s.load_percent <= limit {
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
                            load_percent: s.load_percent,
                            limit_percent: limit,
                            over_ms: (now - since).as_millis() as u64,
                            present_deg: s.position.to_degrees(),
                            after,
                        });
                    }
                }
            }
            if start.elapsed() >= timeout {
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
                    load_percent: state[k].load_percent,
                    after,
                });
            }
            std::thread::sleep(self.config.poll_interval);
        }
    }
}
