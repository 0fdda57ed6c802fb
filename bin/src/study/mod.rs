//! How `hips sim-study` shows a study (`hips_study`): the tables, JSON and plots.

pub mod plot;
pub mod report;
