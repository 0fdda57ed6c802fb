//! Application pieces shared by the commands that drive a rig: building the mock rig from a
//! rig file and running the HIPS method on it while recording every sample.
pub mod demo_targets;
pub mod durable;
pub mod feetech_rig;
pub mod fit_report;
pub mod hardware;
pub mod kinematics_file;
pub mod lerobot;
pub mod mock_hardware;
pub mod mock_rig;
pub mod motion;
pub mod plan;
pub mod recording;
pub mod rig_cameras;
pub mod rig_settings;
pub mod rig_study;
pub mod rig_tracker;
pub mod session;
pub mod signals;
