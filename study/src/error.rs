//! The study's error: the simulator's, the core's, or the study's own set-up and sensor.

use hips::HipsError;
use mock_hw::MockError;

/// Why a study run failed.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The simulated hardware or the simulator's truth (a move, a joint limit, a capture).
    #[error(transparent)]
    Mock(#[from] MockError),
    /// The core (a fit, a triangulation, IK).
    #[error(transparent)]
    Hips(#[from] HipsError),
    /// An inconsistent study set-up or option.
    #[error("study set-up: {0}")]
    Config(String),
    /// The realistic variant's sensor (rendering or the AprilTag tracker).
    #[error("sensor: {0}")]
    Sensor(String),
}
