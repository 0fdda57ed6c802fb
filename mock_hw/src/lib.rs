//! Simulated hardware: arm, stereo cameras, and a byte-level Dynamixel emulator.

pub mod error;
pub mod servo_emu;

pub use error::MockError;
