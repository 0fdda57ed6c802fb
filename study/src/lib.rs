//! The paper's simulation study (`paper-study.md`): targets, preplan generator, the methods
//! and their statistics, on simulated hardware, every variant in one place (paper, drift,
//! unmodelled, and realistic with rendered images and the AprilTag tracker of `vision`). The
//! simulator's truth (the paper arm, its unmodelled errors, drifted cameras) is `mock_hw`'s;
//! `hips sim-study` only parses arguments and prints.

pub mod approach;
pub mod error;
pub mod methods;
pub mod nominal;
pub mod realistic;
pub mod run;
pub mod setup;
pub mod stats;
pub mod targets;

pub use error::StudyError;
pub use hips::preplan::{generate_preplan, PreplanOptions, PreplanPose};
pub use methods::Method;
pub use nominal::{NominalArm, StudyKinematics};
pub use run::{
    noise_stream, run_study, FiducialSensor, MethodOutcome, ResidualTrace, RunOptions, StereoPx,
    StudyArm, StudyReport,
};
pub use setup::{PreplanFamily, StudySetup, Variant, REALISTIC_TAG_SIZE_M};
pub use stats::ErrorStats;
pub use targets::paper_target_grid;
