//! Hardware drivers: Dynamixel protocol 2.0 arms and V4L2 stereo cameras, implementing the traits of `hips::hardware`.

pub mod camera;
pub mod dynamixel;
pub mod error;

pub use error::DriverError;
