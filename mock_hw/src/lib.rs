//! Simulated hardware: arm, stereo cameras, and byte-level Dynamixel and Feetech emulators;
//! the simulator's truth (the paper arm in closed form, its unmodelled errors, drifted cameras).

pub mod chain_truth;
pub mod clock;
pub mod error;
pub mod fault;
pub mod feetech_emu;
pub mod look_at;
pub mod oracle;
pub mod oracle_camera;
pub mod paper_arm;
pub mod paper_cameras;
mod pty;
pub mod render;
pub mod servo_emu;
pub mod sim_arm;
pub mod sim_camera;
#[cfg(test)]
mod testutil;
pub mod unmodelled;

pub use clock::SimClock;
pub use error::MockError;
pub use fault::{Fault, FaultPlan};
pub use oracle::OracleStereo;
pub use oracle_camera::{OracleCameras, OracleTracker};
pub use paper_arm::PaperArm;
pub use sim_arm::{GravitySag, SimArm, SimArmConfig, TruthHandle, TruthKinematics};
pub use sim_camera::{SceneFn, SimStereo};
pub use unmodelled::Unmodelled;
