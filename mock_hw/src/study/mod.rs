//! The paper's simulation study (`paper-study.md`): targets, preplan generator, the three
//! methods and their statistics, on simulated hardware.

pub mod cameras;
pub mod preplan;
pub mod stats;
pub mod targets;

pub use preplan::{generate_preplan, PreplanOptions, PreplanPose};
pub use stats::ErrorStats;
pub use targets::paper_target_grid;
