//! What the HIPS loop reports: each observation as it happens (to an [`Observer`]) and each
//! approach's log ([`ApproachReport`]). Re-exported by [`crate::hips_loop`].

use nalgebra::Vector3;

use crate::estimate::{EstimatorKind, Observation};
use crate::target::TargetEstimate;
use crate::uncertainty::TargetUncertainty;

/// Which stop of the arm an [`ObservationEvent`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    /// Preplan pose `index` (0-based, in the order of the pose list).
    Preplan {
        /// Index of the pose in the preplan list.
        index: usize,
    },
    /// Approach step `step` (1 … N) of an On-Line approach.
    Transition {
        /// Step number j.
        step: usize,
    },
}

/// One observation as it happens, handed to the loop's observer before the loop uses it.
#[derive(Debug, Clone, Copy)]
pub struct ObservationEvent<'a> {
    /// Which stop this is.
    pub kind: EventKind,
    /// The joint goal commanded for this stop (rad).
    pub goal_rad: &'a [f64],
    /// What was observed there (joints read back, pixels).
    pub observation: &'a Observation,
    /// The cameras' locked focus `[left, right]` at this stop ([`crate::hardware::StereoCamera::focus`]).
    pub focus: [Option<i64>; 2],
}

/// The error an observer returns to stop the loop (e.g. the dataset cannot be written, or the
/// user pressed Ctrl-C).
pub type ObserverError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// A callback told about every preplan and transition observation as soon as it is made
/// (e.g. to append it to a flushed dataset). An error stops the loop with
/// [`crate::HipsError::Hardware`] naming the stop.
pub type Observer =
    Box<dyn FnMut(&ObservationEvent<'_>) -> std::result::Result<(), ObserverError> + Send>;

/// The log of one approach step.
#[derive(Debug, Clone, PartialEq)]
pub struct StepLog {
    /// Step number j (1 … N).
    pub step: usize,
    /// The Cartesian goal of this step (world, m).
    pub goal_m: Vector3<f64>,
    /// Joints read back after the move (rad).
    pub joints: Vec<f64>,
    /// Number of joint moves the step was subdivided into.
    pub moves: usize,
    /// Whether the fiducial gave a sample, per camera.
    pub sampled: [bool; 2],
    /// Newest sample's residual with the refitted model (px), per camera.
    pub newest_residual_px: [Option<f64>; 2],
    /// RMS of the refit (px), per camera (when refitted).
    pub rms_px: [Option<f64>; 2],
    /// The target estimate after the refit.
    pub target: TargetEstimate,
    /// How far the target estimate moved in this step (m).
    pub target_change_m: f64,
    /// Predicted uncertainty of this step's target estimate from the step's refits (as
    /// [`ApproachReport::predicted`]); `None` before both cameras have been refitted.
    pub predicted: Option<TargetUncertainty>,
}

/// The outcome of an approach.
#[derive(Debug, Clone, PartialEq)]
pub struct ApproachReport {
    /// The final joint angles read back (rad).
    pub final_joints: Vec<f64>,
    /// The final target estimate.
    pub target: TargetEstimate,
    /// Per-step log.
    pub steps: Vec<StepLog>,
    /// Transition samples obtained, per camera.
    pub samples: [usize; 2],
    /// Whether the stop rule ended the approach before all N steps.
    pub stopped_early: bool,
    /// Predicted uncertainty of the final target from the final fits' covariance (noise-free
    /// target pixels; for a frame target, as if its point were triangulated directly). `None`
    /// when it cannot be computed (e.g. a camera never fitted).
    pub predicted: Option<TargetUncertainty>,
    /// The estimator that ran.
    pub estimator: EstimatorKind,
}
