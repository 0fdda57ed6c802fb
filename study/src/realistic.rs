//! The realistic variant's cameras: both truth cameras render 8-bit images of the AprilTag
//! fiducial on the simulated arm (ray cast through the drifted CAHVOR models, 3 × 3
//! supersampled around the plate, blur, noise) and the `vision` AprilTag tracker finds it,
//! searching around the loop's prediction first, as on a rig; the loop takes its pixel from the
//! tag's corners through the nominal models' distortion ([`TagCentre`]) unless the library's
//! centre is asked for. Every pixel the loop takes is also scored against the truth projection
//! ([`DetectionLog`], through the loop's observer).
//!
//! The fiducial: tag36h11 id 0, a `setup.plate_size_m` (60 mm) black square on a plate at the
//! flange origin facing back along the last link (printed face towards −x of the flange;
//! columns along the flange +y, rows along +z; `mock_hw::PaperArm::tag_scene`). Background: a
//! textured floor 0.80 m below the base, beyond the arm's 0.75 m reach (nearer, preplan poses
//! low in the workspace put the tag under the floor). The target board is not drawn (the tool
//! would sit in its plane and the plate would cut through it); the target cues are the
//! noise-free truth projections of the protocol.

use std::sync::{Arc, Mutex};

use hips::camera::CameraModel;
use hips::hips_loop::{ObservationEvent, TagCentre};
use mock_hw::render::RayModel;
use mock_hw::render::{Background, Exposure, RenderSettings, Renderer};
use mock_hw::{SimArm, SimClock, SimStereo, TruthKinematics};

use crate::rig::{study_loop, StudyLoop};
use crate::{StudyError, StudySetup, REALISTIC_TAG_SIZE_M};
use nalgebra::{Vector2, Vector3};
use vision::apriltag::{AprilTagConfig, AprilTagTracker};

/// Half the side (px) of the crop around the predicted tag the tracker searches first: a rig's
/// default (`[fiducial] search_half_size_px`).
pub const SEARCH_HALF_SIZE_PX: u32 = 100;

/// Depth of the floor below the arm's base (m, +z down): out of the paper arm's reach.
pub const FLOOR_Z_M: f64 = 0.80;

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

/// The realistic variant's loop.
pub type RealisticLoop = StudyLoop<SimStereo<CameraModel>, AprilTagTracker>;

/// What the loop saw of the tag over a run, scored against the truth.
#[derive(Debug, Clone, Default)]
pub struct DetectionLog {
    /// Observations made (preplan and approach steps; one stereo capture each).
    pub captures: usize,
    /// Observations where the tag was not found in both images.
    pub misses: usize,
    /// The pixel the loop took minus the truth projection of the tag's centre (px), of every
    /// image where it was found, per camera.
    pub centre_errors_px: [Vec<Vector2<f64>>; 2],
}

/// The detection log shared with the loop's observer.
pub type SharedLog = Arc<Mutex<DetectionLog>>;

/// The realistic rig on the HIPS loop: the simulated arm of `setup`, the rendering cameras
/// following it and the AprilTag tracker (searching `SEARCH_HALF_SIZE_PX` around the
/// prediction first); `tag_centre` says where a tag's pixel comes from. The loop's observer
/// scores every pixel it takes against the truth projection into the returned log.
pub fn realistic_loop(
    setup: &StudySetup,
    seed: u64,
    tag_centre: TagCentre,
) -> Result<(RealisticLoop, SharedLog), StudyError> {
    let clock = SimClock::new();
    let arm = SimArm::new(setup.truth_arm.clone(), setup.arm.clone(), clock.clone())?;
    let settings = RenderSettings::default();
    let renderers = [
        Renderer::new(setup.truth_cameras[0].clone(), settings),
        Renderer::new(setup.truth_cameras[1].clone(), settings),
    ];
    let handle = arm.truth_handle();
    let cameras = SimStereo::new(
        renderers,
        Exposure::default(),
        handle.clone(),
        setup.truth_arm.tag_scene(
            0,
            setup.plate_size_m.unwrap_or(REALISTIC_TAG_SIZE_M),
            Some(Background {
                point: Vector3::new(0.0, 0.0, FLOOR_Z_M),
                normal: Vector3::z(),
            }),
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
    let mut l = study_loop(setup, arm, cameras, tracker, tag_centre)?;
    let log: SharedLog = Arc::default();
    let (truth, truth_cameras, into) = (
        setup.truth_arm.clone(),
        setup.truth_cameras.clone(),
        log.clone(),
    );
    l.set_observer(Box::new(move |event: &ObservationEvent<'_>| {
        let p = truth.fiducial_position(&handle.link_angles())?;
        let mut log = match into.lock() {
            Ok(g) => g,
            Err(poisoned) => poisoned.into_inner(),
        };
        log.captures += 1;
        let pixels = &event.observation.pixels;
        if pixels.iter().any(Option::is_none) {
            log.misses += 1;
        }
        for (k, px) in pixels.iter().enumerate() {
            if let (Some(px), Some(t)) = (px, truth_cameras[k].pixel(&p)) {
                log.centre_errors_px[k].push(px - t);
            }
        }
        Ok(())
    }));
    Ok((l, log))
}
