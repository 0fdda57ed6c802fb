//! The paper's simulation study (`paper-study.md`): targets, preplan generator, the methods
//! and their statistics, on simulated hardware, every variant in one place (paper, drift,
//! unmodelled, and realistic with rendered images and the AprilTag tracker of `vision`). Every
//! method is a configuration of the HIPS loop a rig runs (`hips::hips_loop::HipsLoop`), over
//! simulated hardware: the simulator's truth (the paper arm, its unmodelled errors, drifted
//! cameras) and the oracle cameras are `mock_hw`'s. `hips sim-study` only parses arguments and
//! prints.

pub mod error;
pub mod methods;
pub mod preplan;
pub mod realistic;
pub mod rig;
pub mod run;
pub mod setup;
pub mod stats;
pub mod targets;

pub use error::StudyError;
pub use hips::preplan::{generate_preplan, PreplanOptions, PreplanPose};
pub use hips::preplan_design::PreplanSelection;
pub use methods::{Calibrations, Method, MethodRun};
pub use preplan::study_preplan;
pub use rig::{oracle_loop, study_loop, StudyArm, StudyCameras, StudyLoop};
pub use run::{
    noise_stream, run_study, MethodOutcome, PreplanSummary, ResidualTrace, RunOptions, StudyReport,
    StudyTarget,
};
pub use setup::{PreplanFamily, StudySetup, Variant, REALISTIC_TAG_SIZE_M};
pub use stats::ErrorStats;
pub use targets::paper_target_grid;
