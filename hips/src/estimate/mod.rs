//! Estimation of the HIPS camera models (paper §2): Static HIPS (eq. 1), On-Line HIPS
//! (eq. 2), the linear DLT start, weights, robust losses, and the joint kinematics-and-cameras
//! ("bundle") fit that goes beyond the paper.
//!
//! All points are in the world (arm base) frame in metres; pixels follow
//! `docs/conventions.md`.

pub mod bundle;
pub mod corrections;
pub mod dlt;
pub mod estimator;
pub mod local_bias;
pub mod model_params;
pub mod normal_lm;
pub mod observation;
pub mod online;
pub mod problem;
mod rank;
pub mod robust;
pub mod sample;
pub mod static_fit;
pub mod tag_corners;
pub mod weights;

#[cfg(test)]
mod fit_tests;

pub use bundle::{bundle_fit, bundle_refit, BundleOptions, BundleResult, KinematicSelection};
pub use corrections::{Corrections, DroppedCorrection};
pub use dlt::{cahv_from_projection, dlt_cahv, dlt_projection_matrix};
pub use estimator::{BundleEstimator, CameraEstimator, Estimator, EstimatorKind, Refit};
pub use local_bias::{LocalBias, LocalCorrection};
pub use observation::Observation;
pub use online::OnlineEstimator;
pub use problem::{LmSettings, ParamModel};
pub use robust::{OutlierRejection, RobustLoss};
pub use sample::Sample;
pub use static_fit::{initial_model, static_fit, FitOptions, FitResult, Solver};
pub use tag_corners::CornerFit;
pub use weights::{TransitionWeights, WeightPolicy};
