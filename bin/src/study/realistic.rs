//! The realistic variant's sensor: both truth cameras render 8-bit images of the AprilTag
//! fiducial on the simulated arm (ray cast through the drifted CAHVOR models, 3 × 3
//! supersampled around the plate, blur, noise) and the `vision` AprilTag tracker finds it.
//!
//! The fiducial: tag36h11 id 0, `setup.plate_size_m` (60 mm) black square, on a plate at the flange origin facing
//! back along the last link (printed face towards −x of the flange; columns along the flange
//! +y, rows along +z). Background: a textured floor 0.80 m below the base, beyond the arm's
//! 0.75 m reach (nearer, preplan poses low in the workspace put the tag under the floor). The target board is
//! not drawn (the tool would sit in its plane and the plate would cut through it); the target
//! cues are the noise-free truth projections of the protocol.

use hips::camera::CameraModel;
use hips::hardware::{FiducialTracker, StereoCamera};
use mock_hw::render::{
    Background, Exposure, FiducialPattern, RenderSettings, Renderer, Scene, TagPattern,
};
use mock_hw::study::{
    FiducialSensor, PaperArm, StereoPx, StudyArm, StudySetup, REALISTIC_TAG_SIZE_M,
};
use mock_hw::{MockError, SceneFn, SimArm, SimClock, SimStereo};
use nalgebra::Vector3;
use vision::apriltag::{AprilTagConfig, AprilTagTracker};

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
}

impl FiducialSensor for ImageSensor {
    fn observe(
        &mut self,
        _truth_fiducial_m: &Vector3<f64>,
        predicted_px: Option<StereoPx>,
    ) -> Result<Option<StereoPx>, MockError> {
        let frames = self.cameras.capture()?;
        self.captures += 1;
        let sensor_err = |e: vision::VisionError| MockError::Sensor(format!("AprilTag: {e}"));
        let l = self
            .tracker
            .find(&frames.left.image, predicted_px.map(|p| p[0]))
            .map_err(sensor_err)?;
        let r = self
            .tracker
            .find(&frames.right.image, predicted_px.map(|p| p[1]))
            .map_err(sensor_err)?;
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
fn scene_of(truth: PaperArm, tag_size_m: f64) -> Result<SceneFn, MockError> {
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
pub fn realistic_rig(setup: &StudySetup, seed: u64) -> Result<(StudyArm, ImageSensor), MockError> {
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
        ..AprilTagConfig::default()
    })
    .map_err(|e| MockError::Sensor(format!("AprilTag tracker: {e}")))?;
    Ok((
        arm,
        ImageSensor {
            cameras,
            tracker,
            captures: 0,
            misses: 0,
        },
    ))
}
