//! Dynamixel protocol 2.0 arms of ROBOTIS X-series servos (XL330, XL430, XM430, XM540, XH430),
//! typically on a U2D2 adapter, using the `dynamixel2` crate.
//!
//! * [`config`]: joints (id, model, direction, zero, limits) and bus settings.
//! * [`link`]: the bus with bounded retries and errors naming servo and register.
//! * [`arm`]: [`DynamixelArm`], the [`hips::hardware::Arm`] implementation.
//! * [`registers`], [`model`], [`faults`]: the control table, model numbers, error names.
//! * [`bus_time`], [`latency`]: what control rate a bus allows and why.

pub mod arm;
pub mod bus_time;
pub mod config;
pub mod faults;
pub mod latency;
pub mod link;
pub mod model;
pub mod registers;

pub use arm::{BusWarning, ConnectReport, DynamixelArm, JointState, ServoFault, ServoInfo};
pub use config::{ArmConfig, Direction, JointConfig};
pub use link::{LinkOptions, PingInfo, Reply, ServoLink};
pub use model::Model;
