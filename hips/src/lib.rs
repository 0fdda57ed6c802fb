//! # hips — Hybrid Image Plane/Stereo manipulation
//!
//! The core of the HIPS stack (Robinson, Baumgartner, Nickels, Litwin 2007): camera models,
//! their estimation from (nominal forward kinematics, observed pixel) pairs, stereo
//! triangulation, target frames, kinematics, the move planner, and the HIPS loop written once
//! over the small traits of [`hardware`].
//!
//! This crate depends on no hardware crate; see `docs/architecture.md`.
//! Conventions (frames, units, pixels) are in `docs/conventions.md`.

pub mod backlash;
pub mod backlash_plan;
pub mod backlash_run;
pub mod camera;
pub mod chain_kinematics;
pub mod coverage;
pub mod dataset;
pub mod error;
pub mod estimate;
pub mod hardware;
pub mod hips_loop;
pub mod kinematics;
pub mod loop_report;
pub mod loop_settings;
pub mod planner;
pub mod preplan;
pub mod preplan_design;
pub mod safety;
pub mod target;
pub mod target_frame;
pub mod target_move;
pub mod uncertainty;
pub mod visibility;

#[cfg(test)]
mod hips_loop_bundle_tests;
#[cfg(test)]
mod hips_loop_tests;
#[cfg(test)]
mod testutil;

pub use error::{HipsError, Result};
