//! A byte-level emulator of Feetech STS3215 and SCS0009 servos on one line, with its own codec
//! ([`codec`]) so that it checks the hips Feetech driver rather than sharing its mistakes.
//!
//! The servos ([`servo`], [`table`]) answer ping, read, write, reg write, action, sync read
//! (STS, servo by servo) and sync write ([`bus`]); they move at the goal speed and acceleration
//! with 4096-count encoders and backlash, keep EEPROM under the Lock register, report load and
//! current, stall against a blocked shaft until the overload alarm, and take the Dynamixel
//! emulator's injected faults. [`pty`] serves the line on a pseudo-terminal.
//!
//! ```no_run
//! use mock_hw::feetech_emu::{FeetechEmulator, FeetechEmulatorConfig, FeetechModel};
//! let emu = FeetechEmulator::start(FeetechEmulatorConfig::for_tests(FeetechModel::Sts3215, &[1, 2])).unwrap();
//! println!("open {} at 1 Mbps", emu.port().display());
//! ```

pub mod bus;
pub mod codec;
pub mod pty;
pub mod servo;
pub mod table;

pub use bus::{FeetechBus, LineStats, WireReply};
pub use pty::{feetech_baud_of_code, feetech_code_of_baud, FeetechEmulator, FeetechEmulatorConfig};
pub use servo::{alarm, FeetechServo};
pub use table::FeetechModel;
