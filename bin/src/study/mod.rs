//! The parts of `hips sim-study` that need more than `hips` and `mock_hw`: the realistic
//! variant's image sensor (rendered frames + the AprilTag tracker of `vision`), the tables,
//! JSON and plots.

pub mod plot;
pub mod realistic;
pub mod report;
