//! The realistic variant's sensor: both truth cameras render 8-bit images of the AprilTag
//! fiducial on the simulated arm (ray cast through the drifted CAHVOR models, 3 × 3
//! supersampled around the plate, blur, noise) and the `vision` AprilTag tracker finds it; its
//! pixel is taken from the tag's corners through the nominal models' distortion, as the HIPS
//! loop does on a rig ([`TagCentre`]), unless the library's centre is asked for. Every
//! detection is also scored against the truth projection ([`DetectionErrorStats`]).
//!
//! The fiducial: tag36h11 id 0, `setup.plate_size_m` (60 mm) black square, on a plate at the flange origin facing
//! back along the last link (printed face towards −x of the flange; columns along the flange
//! +y, rows along +z). Background: a textured floor 0.80 m below the base, beyond the arm's
//! 0.75 m reach (nearer, preplan poses low in the workspace put the tag under the floor). The target board is
//! not drawn (the tool would sit in its plane and the plate would cut through it); the target
//! cues are the noise-free truth projections of the protocol.

use hips::camera::CameraModel;
use hips::hardware::{Detection, FiducialTracker, StereoCamera};
use hips::hips_loop::TagCentre;
use mock_hw::render::RayModel;
use mock_hw::render::{
    Background, Exposure, FiducialPattern, RenderSettings, Renderer, Scene, TagPattern,
};
use mock_hw::{PaperArm, SceneFn, SimArm, SimClock, SimStereo};

use crate::{FiducialSensor, StereoPx, StudyArm, StudyError, StudySetup, REALISTIC_TAG_SIZE_M};
use nalgebra::{Vector2, Vector3};
use vision::apriltag::{AprilTagConfig, AprilTagTracker};

/// Half the side (px) of the crop around the predicted tag the tracker searches first: a rig's
/// default (`[fiducial] search_half_size_px`).
pub const SEARCH_HALF_SIZE_PX: u32 = 100;

/// Depth of the floor below the arm's base (m, +z down): out of the paper arm's reach.
pub const FLOOR_Z_M: f64 = 0.80;

/// Rendered frames + AprilTag detection.
pub struct ImageSensor {
    cameras: SimStereo<CameraModel>,
    tracker: AprilTagTracker,
    /// Captures taken.
    pub captures: usize,
    /// Captures where the tag was not found in both images.
    pub misses: usize,
    /// The truth cameras, to score the detections against the truth projection.
    truth_cameras: [CameraModel; 2],
    /// The nominal models, for [`TagCentre::UndistortedCorners`].
    nominal_cameras: [CameraModel; 2],
    /// Where a tag's pixel comes from.
    tag_centre: TagCentre,
    /// Detected minus truth-projected tag centre (px) of every detection, per camera.
    pub centre_errors_px: [Vec<Vector2<f64>>; 2],
}

/// Mean, per-axis standard deviation and largest length of detection errors (px).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectionErrorStats {
    /// Detections scored.
    pub count: usize,
    /// Mean error (px): the detector's bias.
    pub mean_px: Vector2<f64>,
    /// Standard deviation of u and of v about the mean (px).
    pub sigma_px: Vector2<f64>,
    /// Largest error length (px).
    pub max_px: f64,
}

impl DetectionErrorStats {
    /// Statistics of `errors` (`None` when empty).
    pub fn of(errors: &[Vector2<f64>]) -> Option<Self> {
        if errors.is_empty() {
            return None;
        }
        let n = errors.len() as f64;
        let mean = errors.iter().sum::<Vector2<f64>>() / n;
        let var = errors
            .iter()
            .map(|e| (e - mean).component_mul(&(e - mean)))
            .sum::<Vector2<f64>>()
            / n;
        Some(Self {
            count: errors.len(),
            mean_px: mean,
            sigma_px: var.map(f64::sqrt),
            max_px: errors.iter().map(|e| e.norm()).fold(0.0, f64::max),
        })
    }
}

impl ImageSensor {
    /// Detection `d` of camera `k` with its centre taken by `self.tag_centre`.
    fn centre(&self, k: usize, d: Option<Detection>) -> Option<Detection> {
        let mut d = d?;
        d.center = self.tag_centre.pixel(&d, Some(&self.nominal_cameras[k]));
        Some(d)
    }
}

impl FiducialSensor for ImageSensor {
    fn observe(
        &mut self,
        truth_fiducial_m: &Vector3<f64>,
        predicted_px: Option<StereoPx>,
    ) -> Result<Option<StereoPx>, StudyError> {
        let frames = self.cameras.capture()?;
        self.captures += 1;
        let sensor_err = |e: vision::VisionError| StudyError::Sensor(format!("AprilTag: {e}"));
        let l = self
            .tracker
            .find(&frames.left.image, predicted_px.map(|p| p[0]))
            .map_err(sensor_err)?;
        let r = self
            .tracker
            .find(&frames.right.image, predicted_px.map(|p| p[1]))
            .map_err(sensor_err)?;
        let (l, r) = (self.centre(0, l), self.centre(1, r));
        for (k, d) in [&l, &r].into_iter().enumerate() {
            if let (Some(d), Some(truth)) = (d, self.truth_cameras[k].pixel(truth_fiducial_m)) {
                self.centre_errors_px[k].push(d.center - truth);
            }
        }
        match (l, r) {
            (Some(l), Some(r)) => Ok(Some([l.center, r.center])),
            _ => {
                self.misses += 1;
                Ok(None)
            }
        }
    }
}

/// The scene for the truth arm at link angles `q`.
fn scene_of(truth: PaperArm, tag_size_m: f64) -> Result<SceneFn, StudyError> {
    let tag = TagPattern::tag36h11(0)?;
    Ok(Box::new(move |q: &[f64]| {
        let fiducial = truth.flange_fiducial(
            q,
            Vector3::zeros(),
            tag_size_m,
            FiducialPattern::Tag(tag.clone()),
        );
        Scene {
            fiducial,
            board: None,
            background: Some(Background {
                point: Vector3::new(0.0, 0.0, FLOOR_Z_M),
                normal: Vector3::z(),
            }),
            sky: 0.7,
        }
    }))
}

/// The realistic rig: the simulated arm of `setup` and the image sensor following it.
/// `tag_centre` says where a tag's pixel comes from (the detector's centre, or its corners
/// through the nominal models' distortion, as `hips::hips_loop` does on a rig).
pub fn realistic_rig(
    setup: &StudySetup,
    seed: u64,
    tag_centre: TagCentre,
) -> Result<(StudyArm, ImageSensor), StudyError> {
    let clock = SimClock::new();
    let arm = SimArm::new(setup.truth_arm.clone(), setup.arm.clone(), clock.clone())?;
    let settings = RenderSettings::default();
    let renderers = [
        Renderer::new(setup.truth_cameras[0].clone(), settings),
        Renderer::new(setup.truth_cameras[1].clone(), settings),
    ];
    let cameras = SimStereo::new(
        renderers,
        Exposure::default(),
        arm.truth_handle(),
        scene_of(
            setup.truth_arm.clone(),
            setup.plate_size_m.unwrap_or(REALISTIC_TAG_SIZE_M),
        )?,
        clock,
        seed ^ 0x00ca_3e5a,
    );
    let tracker = AprilTagTracker::new(AprilTagConfig {
        follow_id: 0,
        roi_half_size_px: SEARCH_HALF_SIZE_PX,
        ..AprilTagConfig::default()
    })
    .map_err(|e| StudyError::Sensor(format!("AprilTag tracker: {e}")))?;
    Ok((
        arm,
        ImageSensor {
            cameras,
            tracker,
            captures: 0,
            misses: 0,
            truth_cameras: setup.truth_cameras.clone(),
            nominal_cameras: setup.nominal_cameras.clone(),
            tag_centre,
            centre_errors_px: [Vec::new(), Vec::new()],
        },
    ))
}
