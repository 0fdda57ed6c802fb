//! Simulated hardware: arm, stereo cameras, and a byte-level Dynamixel emulator.

pub mod error;

pub use error::MockError;
