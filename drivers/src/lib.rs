//! Hardware drivers: Dynamixel protocol 2.0 arms, Feetech STS/SCS arms and V4L2 stereo cameras, implementing the traits of `hips::hardware`.

pub mod camera;
pub mod dynamixel;
pub mod error;
pub mod feetech;
mod goal;
mod stop;

pub use error::DriverError;
