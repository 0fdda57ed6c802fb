//! The HIPS loop's settings and where it takes a tag's pixel from. Re-exported by
//! [`crate::hips_loop`].

use std::time::Duration;

use nalgebra::{Vector2, Vector3};

use crate::camera::CameraModel;
use crate::error::Result;
use crate::estimate::{
    BundleOptions, Corrections, EstimatorKind, FitOptions, LocalCorrection, WeightPolicy,
};
use crate::hardware::Detection;
use crate::kinematics::Chain;
use crate::planner::PlannerSettings;

/// Where the loop takes a fiducial's pixel from, for a detection that has corners (a tag).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TagCentre {
    /// The detector's centre: the intersection of the quad's diagonals in the distorted image.
    Detector,
    /// The centre recomputed from the four corners through the nominal camera models'
    /// distortion ([`CameraModel::square_centre_px`]); the detector's centre without nominal
    /// models or where that fails. The default: through a distorting lens the diagonals of a
    /// large tag miss its centre by pixels.
    #[default]
    UndistortedCorners,
}

impl TagCentre {
    /// The pixel of detection `d` by this rule; `model` is the camera's nominal model (none:
    /// the detector's centre).
    pub fn pixel(self, d: &Detection, model: Option<&CameraModel>) -> Vector2<f64> {
        if self == TagCentre::Detector {
            return d.center;
        }
        match (&d.corners, model) {
            (Some(corners), Some(model)) => match model.square_centre_px(corners) {
                Ok(q) if q.iter().all(|x| x.is_finite()) => q,
                Ok(_) => d.center,
                Err(e) => {
                    tracing::debug!("keeping the detector's tag centre: {e}");
                    d.center
                }
            },
            _ => d.center,
        }
    }
}

/// Settings of the loop.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopSettings {
    /// Time allowed for each arm move.
    pub move_timeout: Duration,
    /// Options of the camera fits (static and on-line).
    pub fit: FitOptions,
    /// Weights of eq. 2.
    pub policy: WeightPolicy,
    /// The transition trajectory.
    pub planner: PlannerSettings,
    /// Tool axis to ask the IK for (world, unit), if any.
    pub tool_axis: Option<Vector3<f64>>,
    /// Where a tag's pixel comes from.
    pub tag_centre: TagCentre,
    /// The estimator of [`crate::hips_loop::HipsLoop::approach`].
    pub estimator: EstimatorKind,
    /// The kinematic corrections [`crate::hips_loop::HipsLoop::bundle_fit`] and the bundle estimator may
    /// estimate (those the data cannot carry are dropped by the rank test).
    pub corrections: Corrections,
    /// Whether the bundle estimator shifts its models by the local bias of the transition
    /// samples ([`LocalCorrection::Shrunk`], the default) or keeps the global fit.
    pub local_correction: LocalCorrection,
}

impl LoopSettings {
    /// The bundle's options from these settings: the corrections of
    /// [`LoopSettings::corrections`] (of `chain`) and the camera parameters of
    /// [`LoopSettings::fit`] (a rig's `[hips] fit`, as the Static fit and the camera estimator
    /// fit them). What the loop's bundle fits and the preplan design
    /// ([`crate::preplan_design`]) predict with. Errors naming a correction `chain` lacks.
    pub fn bundle_options(&self, chain: &Chain) -> Result<BundleOptions> {
        Ok(BundleOptions {
            spec: self.fit.spec,
            ..BundleOptions::with_corrections(chain, &self.corrections)?
        })
    }
}

impl Default for LoopSettings {
    fn default() -> Self {
        Self {
            move_timeout: Duration::from_secs(10),
            fit: FitOptions::default(),
            policy: WeightPolicy::paper(),
            planner: PlannerSettings::default(),
            tool_axis: None,
            tag_centre: TagCentre::default(),
            estimator: EstimatorKind::default(),
            corrections: Corrections::default(),
            local_correction: LocalCorrection::default(),
        }
    }
}
