//! A simulated serial arm implementing [`hips::hardware::Arm`].
//!
//! What it models, per joint (chain order):
//! * **Truth kinematics**: the pose is computed with a [`TruthKinematics`] that differs from the
//!   nominal chain the methods use (link lengths), plus a per-joint zero offset between the
//!   encoder and the link (`joint_offset_rad`).
//! * **Servo rest position**: the goal is quantised to encoder counts and the motor comes to rest
//!   there plus seeded Gaussian noise (`rest_noise_rad`).
//! * **Backlash**: a dead band of full width `backlash_rad` between motor and link. The link is
//!   pushed by the motor only when the play is taken up, so the link angle reached depends on the
//!   approach direction (it lags the motor by half the band after a monotonic move).
//! * **Gravity sag** (optional): the link droops by `compliance_rad · cos(a)` where `a` is the
//!   absolute pitch of the link (the sum of the pitch-joint angles up to it).
//! * **Encoder quantisation**: reported angles are whole counts of `2π / counts_per_turn`.
//! * **Joint limits**: goals outside are refused before anything moves.
//! * **Motion time** on a [`SimClock`]: `max |Δq| / speed + settle`; nothing sleeps.
//! * **Faults** from a [`FaultPlan`].
//!
//! Angles in radians, positions in the truth chain's base frame (metres).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use hips::hardware::{Arm, StopLevel, StopToken};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::clock::SimClock;
use crate::error::MockError;
use crate::fault::{Fault, FaultPlan};

/// The true geometry of the simulated arm: where the fiducial and the tool point are for given
/// true link angles (rad), in the base frame (m).
pub trait TruthKinematics: Send {
    /// Number of joints.
    fn joint_count(&self) -> usize;
    /// True fiducial position (m, base frame) at link angles `q_rad`.
    fn fiducial_position(&self, q_rad: &[f64]) -> Result<Vector3<f64>, MockError>;
    /// True tool-point position (m, base frame) at link angles `q_rad`.
    fn tool_position(&self, q_rad: &[f64]) -> Result<Vector3<f64>, MockError>;
}

/// Gravity sag: joint `i` droops by `compliance_rad[i] · cos(a_i)`, `a_i` the sum of the link
/// angles of the joints flagged in `pitch_joints` up to and including `i`. Only pitch joints sag.
#[derive(Debug, Clone, PartialEq)]
pub struct GravitySag {
    /// Droop at horizontal, per joint (rad); positive adds to the joint angle.
    pub compliance_rad: Vec<f64>,
    /// Which joints pitch about a horizontal axis.
    pub pitch_joints: Vec<bool>,
}

/// Configuration of a [`SimArm`]. Every per-joint vector has one entry per joint.
#[derive(Debug, Clone, PartialEq)]
pub struct SimArmConfig {
    /// Joint limits (min, max) in rad, in the nominal convention.
    pub limits_rad: Vec<(f64, f64)>,
    /// Backlash dead band, full width (rad).
    pub backlash_rad: Vec<f64>,
    /// Link angle minus encoder angle at rest without backlash (rad).
    pub joint_offset_rad: Vec<f64>,
    /// Encoder counts per turn; `None` reports unquantised angles.
    pub counts_per_turn: Option<u32>,
    /// σ of where the motor comes to rest about the commanded count (rad).
    pub rest_noise_rad: f64,
    /// Optional gravity sag.
    pub sag: Option<GravitySag>,
    /// Joint speed (rad/s), the same for all joints.
    pub speed_rad_s: f64,
    /// Settling time added to every move.
    pub settle: Duration,
    /// Joint angles at start (rad), backlash centred.
    pub start_rad: Vec<f64>,
    /// Seed of the rest-position noise.
    pub seed: u64,
    /// Injected faults.
    pub faults: FaultPlan,
}

impl SimArmConfig {
    /// An ideal arm of `n` joints: no backlash, offsets, quantisation, noise or sag; limits ±π;
    /// 1 rad/s; 50 ms settle; starting at zero.
    pub fn ideal(n: usize) -> Self {
        Self {
            limits_rad: vec![(-std::f64::consts::PI, std::f64::consts::PI); n],
            backlash_rad: vec![0.0; n],
            joint_offset_rad: vec![0.0; n],
            counts_per_turn: None,
            rest_noise_rad: 0.0,
            sag: None,
            speed_rad_s: 1.0,
            settle: Duration::from_millis(50),
            start_rad: vec![0.0; n],
            seed: 0,
            faults: FaultPlan::none(),
        }
    }
}

/// A shared, read-only view of the simulated arm's true link angles (rad), for simulated cameras
/// that must draw the fiducial where the arm really is.
#[derive(Debug, Clone, Default)]
pub struct TruthHandle {
    link_angles: Arc<Mutex<Vec<f64>>>,
}

impl TruthHandle {
    /// The true link angles after the last motion (rad).
    pub fn link_angles(&self) -> Vec<f64> {
        match self.link_angles.lock() {
            Ok(g) => g.clone(),
            Err(poisoned) => poisoned.into_inner().clone(),
        }
    }

    /// Set the true link angles (rad). [`SimArm`] does this after every motion; other
    /// simulated arms (e.g. the servo emulator's present hook) publish through it too.
    pub fn publish(&self, q: Vec<f64>) {
        match self.link_angles.lock() {
            Ok(mut g) => *g = q,
            Err(poisoned) => *poisoned.into_inner() = q,
        }
    }
}

/// The simulated arm. See the module documentation for what it models.
pub struct SimArm<K: TruthKinematics> {
    truth: K,
    config: SimArmConfig,
    clock: SimClock,
    rng: ChaCha8Rng,
    /// Motor-side angles (rad), what the encoder sees before quantisation.
    motor_rad: Vec<f64>,
    /// Link-side angles after the backlash (rad), before offset and sag.
    output_rad: Vec<f64>,
    moves: usize,
    fail_next_read: bool,
    handle: TruthHandle,
    stop: StopToken,
    torque: bool,
}

fn check_len(what: &str, expected: usize, got: usize) -> Result<(), MockError> {
    if expected == got {
        Ok(())
    } else {
        Err(MockError::JointCount {
            what: what.into(),
            expected,
            got,
        })
    }
}

fn check_finite(what: &str, values: &[f64]) -> Result<(), MockError> {
    for (i, v) in values.iter().enumerate() {
        if !v.is_finite() {
            return Err(MockError::NotFinite {
                what: format!("{what}[{i}]"),
                value: *v,
            });
        }
    }
    Ok(())
}

impl<K: TruthKinematics> SimArm<K> {
    /// A simulated arm with true geometry `truth`, on `clock`.
    pub fn new(truth: K, config: SimArmConfig, clock: SimClock) -> Result<Self, MockError> {
        let n = truth.joint_count();
        check_len("limits_rad", n, config.limits_rad.len())?;
        check_len("backlash_rad", n, config.backlash_rad.len())?;
        check_len("joint_offset_rad", n, config.joint_offset_rad.len())?;
        check_len("start_rad", n, config.start_rad.len())?;
        check_finite("backlash_rad", &config.backlash_rad)?;
        check_finite("joint_offset_rad", &config.joint_offset_rad)?;
        check_finite("start_rad", &config.start_rad)?;
        if let Some(sag) = &config.sag {
            check_len("sag.compliance_rad", n, sag.compliance_rad.len())?;
            check_len("sag.pitch_joints", n, sag.pitch_joints.len())?;
            check_finite("sag.compliance_rad", &sag.compliance_rad)?;
        }
        if !(config.speed_rad_s.is_finite() && config.speed_rad_s > 0.0) {
            return Err(MockError::Config(format!(
                "speed_rad_s must be positive and finite, got {}",
                config.speed_rad_s
            )));
        }
        if !(config.rest_noise_rad.is_finite() && config.rest_noise_rad >= 0.0) {
            return Err(MockError::Config(format!(
                "rest_noise_rad must be ≥ 0 and finite, got {}",
                config.rest_noise_rad
            )));
        }
        if config.counts_per_turn == Some(0) {
            return Err(MockError::Config("counts_per_turn must be > 0".into()));
        }
        for (j, b) in config.backlash_rad.iter().enumerate() {
            if *b < 0.0 {
                return Err(MockError::Config(format!(
                    "backlash_rad[{j}] must be ≥ 0, got {b}"
                )));
            }
        }
        let rng = ChaCha8Rng::seed_from_u64(config.seed);
        let motor_rad = config.start_rad.clone();
        let output_rad = config.start_rad.clone();
        let arm = Self {
            truth,
            config,
            clock,
            rng,
            motor_rad,
            output_rad,
            moves: 0,
            fail_next_read: false,
            handle: TruthHandle::default(),
            stop: StopToken::new(),
            torque: true,
        };
        arm.handle.publish(arm.truth_link_angles());
        Ok(arm)
    }

    /// A handle through which simulated cameras see the true link angles.
    pub fn truth_handle(&self) -> TruthHandle {
        self.handle.clone()
    }

    /// The simulation clock.
    pub fn clock(&self) -> &SimClock {
        &self.clock
    }

    /// Number of moves commanded so far (refused ones included).
    pub fn move_count(&self) -> usize {
        self.moves
    }

    /// Size of one encoder count (rad), if quantised.
    pub fn count_rad(&self) -> Option<f64> {
        self.config
            .counts_per_turn
            .map(|c| std::f64::consts::TAU / f64::from(c))
    }

    fn quantise(&self, q: f64) -> f64 {
        match self.count_rad() {
            Some(step) => (q / step).round() * step,
            None => q,
        }
    }

    /// The true link angles (rad): backlash output + zero offset + sag. Only the simulator
    /// knows them; for scoring.
    pub fn truth_link_angles(&self) -> Vec<f64> {
        let mut q: Vec<f64> = self
            .output_rad
            .iter()
            .zip(&self.config.joint_offset_rad)
            .map(|(o, off)| o + off)
            .collect();
        if let Some(sag) = &self.config.sag {
            let mut pitch = 0.0;
            let base = q.clone();
            for (i, qi) in q.iter_mut().enumerate() {
                if sag.pitch_joints[i] {
                    pitch += base[i];
                    *qi += sag.compliance_rad[i] * pitch.cos();
                }
            }
        }
        q
    }

    /// True fiducial position now (m, base frame).
    pub fn truth_fiducial_position(&self) -> Result<Vector3<f64>, MockError> {
        self.truth.fiducial_position(&self.truth_link_angles())
    }

    /// True tool-point position now (m, base frame).
    pub fn truth_tool_position(&self) -> Result<Vector3<f64>, MockError> {
        self.truth.tool_position(&self.truth_link_angles())
    }

    /// The truth kinematics.
    pub fn truth(&self) -> &K {
        &self.truth
    }

    fn reading(&self) -> Vec<f64> {
        self.motor_rad.iter().map(|m| self.quantise(*m)).collect()
    }

    /// Move the motors to `motor_goal` (monotonically per joint); the link follows through the
    /// backlash.
    fn travel(&mut self, motor_goal: &[f64]) {
        for (j, goal) in motor_goal.iter().enumerate() {
            let half = 0.5 * self.config.backlash_rad[j];
            self.output_rad[j] = self.output_rad[j].clamp(goal - half, goal + half);
            self.motor_rad[j] = *goal;
        }
        self.handle.publish(self.truth_link_angles());
    }

    fn check_goal(&self, goal_rad: &[f64]) -> Result<(), MockError> {
        check_len("goal", self.joint_count_inner(), goal_rad.len())?;
        check_finite("goal", goal_rad)?;
        for (j, (g, (lo, hi))) in goal_rad.iter().zip(&self.config.limits_rad).enumerate() {
            if g < lo || g > hi {
                return Err(MockError::JointLimit {
                    joint: j,
                    goal_rad: *g,
                    min_rad: *lo,
                    max_rad: *hi,
                });
            }
        }
        Ok(())
    }

    fn joint_count_inner(&self) -> usize {
        self.truth.joint_count()
    }
}

impl<K: TruthKinematics> Arm for SimArm<K> {
    type Error = MockError;

    fn joint_count(&self) -> usize {
        self.joint_count_inner()
    }

    fn read_joints(&mut self) -> Result<Vec<f64>, MockError> {
        if self.fail_next_read {
            self.fail_next_read = false;
            return Err(MockError::Injected(format!(
                "joint read failed after move {}",
                self.moves.saturating_sub(1)
            )));
        }
        Ok(self.reading())
    }

    fn move_to(&mut self, goal_rad: &[f64], timeout: Duration) -> Result<Vec<f64>, MockError> {
        if self.stop.is_requested() {
            if self.stop.level() == StopLevel::TorqueOff {
                self.torque = false;
                self.stop.confirm_torque_off();
            }
            return Err(MockError::Stopped {
                joints_rad: self.reading(),
            });
        }
        if !self.torque {
            return Err(MockError::Injected("torque is off".into()));
        }
        let move_index = self.moves;
        self.moves += 1;
        self.check_goal(goal_rad)?;
        let fault = self.config.faults.fault_for(move_index).cloned();
        if fault == Some(Fault::FailMove) {
            return Err(MockError::Injected(format!("move {move_index} refused")));
        }
        // Commanded counts, then where the motor comes to rest.
        let normal = Normal::new(0.0, self.config.rest_noise_rad.max(f64::MIN_POSITIVE))
            .map_err(|e| MockError::Config(format!("rest noise: {e}")))?;
        let mut motor_goal: Vec<f64> = goal_rad.iter().map(|g| self.quantise(*g)).collect();
        if self.config.rest_noise_rad > 0.0 {
            for m in motor_goal.iter_mut() {
                *m += normal.sample(&mut self.rng);
            }
        }
        let max_delta = motor_goal
            .iter()
            .zip(&self.motor_rad)
            .map(|(g, m)| (g - m).abs())
            .fold(0.0, f64::max);
        let needed =
            Duration::from_secs_f64(max_delta / self.config.speed_rad_s) + self.config.settle;
        if let Some(Fault::Stall { joint, fraction }) = fault {
            let f = fraction.clamp(0.0, 1.0);
            let mut partial = motor_goal.clone();
            if let Some(p) = partial.get_mut(joint) {
                *p = self.motor_rad[joint] + f * (motor_goal[joint] - self.motor_rad[joint]);
            }
            self.travel(&partial);
            self.clock.advance(timeout);
            return Err(MockError::Timeout {
                move_index,
                timeout_s: timeout.as_secs_f64(),
                needed_s: f64::INFINITY,
                reason: format!("joint {joint} stalled (injected)"),
            });
        }
        if needed > timeout {
            // The arm moves for the whole timeout and is caught on its way.
            let f = timeout.as_secs_f64() / needed.as_secs_f64();
            let partial: Vec<f64> = motor_goal
                .iter()
                .zip(&self.motor_rad)
                .map(|(g, m)| m + f * (g - m))
                .collect();
            self.travel(&partial);
            self.clock.advance(timeout);
            return Err(MockError::Timeout {
                move_index,
                timeout_s: timeout.as_secs_f64(),
                needed_s: needed.as_secs_f64(),
                reason: "too slow for the timeout".into(),
            });
        }
        self.travel(&motor_goal);
        self.clock.advance(needed);
        match fault {
            Some(Fault::ReportError(msg)) => {
                return Err(MockError::Injected(format!("move {move_index}: {msg}")))
            }
            Some(Fault::ReadError) => self.fail_next_read = true,
            _ => {}
        }
        self.read_joints()
    }

    fn stop(&mut self) -> Result<(), MockError> {
        Ok(())
    }

    /// The simulated arm goes limp in name only (it has no gravity model for a fall); further
    /// moves are refused.
    fn torque_off(&mut self) -> Result<(), MockError> {
        self.torque = false;
        Ok(())
    }

    /// Moves are instantaneous in simulated time, so the token is checked before each move.
    fn set_stop_token(&mut self, token: StopToken) {
        self.stop = token;
    }
}

#[cfg(test)]
#[path = "sim_arm_tests.rs"]
mod tests;
