//! Estimation of the HIPS camera models (paper §2): Static HIPS (eq. 1), On-Line HIPS
//! (eq. 2), the linear DLT start, weights, robust losses.
//!
//! All points are in the world (arm base) frame in metres; pixels follow
//! `docs/conventions.md`.

pub mod dlt;
pub mod problem;
pub mod robust;
pub mod sample;
pub mod weights;

pub use dlt::{cahv_from_projection, dlt_cahv, dlt_projection_matrix};
pub use problem::{LmSettings, ParamModel};
pub use robust::{OutlierRejection, RobustLoss};
pub use sample::Sample;
pub use weights::{TransitionWeights, WeightPolicy};
