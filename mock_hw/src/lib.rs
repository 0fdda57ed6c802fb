//! Simulated hardware: arm, stereo cameras, and a byte-level Dynamixel emulator.

pub mod clock;
pub mod error;
pub mod fault;
pub mod render;
pub mod sim_arm;
pub mod study;

pub use clock::SimClock;
pub use error::MockError;
pub use fault::{Fault, FaultPlan};
pub use sim_arm::{GravitySag, SimArm, SimArmConfig, TruthKinematics};
