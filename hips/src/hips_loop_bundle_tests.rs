//! The pluggable estimators: the bundle estimator's warm start, its rank checks, and the HIPS
//! loop running it on a chain arm (the paper arm with the study's link-length errors, noise-free
//! cameras), against the camera-only estimator on the same data.

use std::cell::RefCell;
use std::rc::Rc;
use std::time::Duration;

use image::GrayImage;
use nalgebra::{Vector2, Vector3};

use crate::camera::CameraModel;
use crate::camera::FitSet;
use crate::chain_kinematics::ChainKinematics;
use crate::estimate::{
    bundle_fit, bundle_refit, BundleEstimator, BundleOptions, CameraEstimator, Corrections,
    Estimator, EstimatorKind, FitOptions, Observation, WeightPolicy,
};
use crate::hardware::{Arm, Detection, FiducialTracker, Frame, StereoCamera, StereoFrame};
use crate::hips_loop::{HipsLoop, LoopSettings};
use crate::kinematics::{Chain, IkOptions, PAPER_ARM_TRUTH_LENGTHS_M};
use crate::planner::Kinematics;
use crate::target::Target;
use crate::testutil::{inside, left_truth, right_truth};

#[derive(Debug, thiserror::Error)]
#[error("mock hardware: {0}")]
struct MockError(String);

fn truth_chain() -> Chain {
    Chain::paper_arm_with_lengths(PAPER_ARM_TRUTH_LENGTHS_M).unwrap()
}

fn nominal() -> ChainKinematics {
    ChainKinematics::new(
        Chain::paper_arm(),
        IkOptions::tool_pitch(std::f64::consts::FRAC_PI_4),
    )
}

/// Paper-arm poses whose true fiducial both true cameras see.
fn visible_poses(n: usize, seed: u64) -> Vec<Vec<f64>> {
    crate::testutil::visible_poses(&truth_chain(), n, seed)
}

fn observe(poses: &[Vec<f64>]) -> Vec<Observation> {
    let truth = truth_chain();
    let cams = [left_truth(), right_truth()];
    poses
        .iter()
        .map(|q| {
            let p = truth.fiducial_position(q).unwrap();
            Observation::stereo(
                q.clone(),
                cams[0].project(&p).unwrap(),
                cams[1].project(&p).unwrap(),
            )
        })
        .collect()
}

#[test]
fn bundle_refit_warm_starts_from_the_previous_corrections() {
    let chain = Chain::paper_arm();
    let mut obs = observe(&visible_poses(40, 11));
    let (l, r) = (left_truth(), right_truth());
    let options = BundleOptions::with_corrections(&chain, &Corrections::default()).unwrap();
    let first = bundle_fit(&chain, &obs, [&l, &r], &options).unwrap();
    // The link lengths are found (the gauge leaves a common scale to the cameras, so compare
    // ratios), and the yaw zero offset is dropped, saying why.
    assert!(first.rms_px[0] < 1e-6, "{:?}", first.rms_px);
    let d = first
        .dropped
        .iter()
        .find(|d| d.name == "yaw.zero_offset")
        .expect("yaw offset dropped");
    assert!(d.reason.contains("not identifiable"), "{}", d.reason);
    // A common scale of all three lengths is the cameras' to absorb: two are kept.
    assert!(first
        .kinematic_names
        .contains(&"elbow.origin.x".to_string()));
    assert!(first.dropped.iter().any(|d| d.name == "tip.origin.x"));
    obs.extend(observe(&visible_poses(5, 12)));
    let warm = bundle_refit(
        &chain,
        &obs,
        [&first.models[0], &first.models[1]],
        &first,
        &options,
    )
    .unwrap();
    let cold = bundle_fit(&chain, &obs, [&l, &r], &options).unwrap();
    assert_eq!(warm.kinematic_indices, cold.kinematic_indices);
    let (dw, dc) = (warm.perturbation.to_vector(), cold.perturbation.to_vector());
    assert!((&dw - &dc).norm() < 1e-7, "warm {dw} vs cold {dc}");
    // Consistent data: the warm start is already at the optimum.
    assert!(warm.fits[0].evaluations < cold.fits[0].evaluations);
    assert!(warm.fits[0].covariance.nrows() == warm.fits[0].param_names.len());
}

#[test]
fn bundle_estimator_moves_with_the_corrected_chain() {
    let preplan = observe(&visible_poses(40, 21));
    let (l, r) = (left_truth(), right_truth());
    let options =
        BundleOptions::with_corrections(&Chain::paper_arm(), &Corrections::default()).unwrap();
    let mut est =
        BundleEstimator::fit_preplan(nominal(), preplan.clone(), [&l, &r], options).unwrap();
    assert_eq!(est.kind(), EstimatorKind::Bundle);
    let before = est.fit().perturbation.to_vector();
    assert!(before.norm() > 1e-3, "corrections found: {before}");
    est.add(&observe(&visible_poses(1, 22))[0]).unwrap();
    let refit = est.refit().unwrap();
    assert!(refit.newest_residual_px.iter().all(|r| r.unwrap() < 1e-6));
    // The corrected IK puts the true tool on a target triangulated by the fitted models.
    let target = Vector3::new(0.5, 0.05, 0.2);
    let px = [l.project(&target).unwrap(), r.project(&target).unwrap()];
    let m = est.models();
    let t = Target::Image(px).resolve([&m[0], &m[1]]).unwrap().point;
    let q = est
        .kinematics()
        .inverse(&t, None, &[0.0, 0.3, 0.8, 0.3])
        .unwrap();
    let err = (truth_chain().tool_position(&q).unwrap() - target).norm();
    assert!(err < 1e-6, "{err} m");
    // A non-finite observation is refused, naming it.
    let mut bad = preplan[0].clone();
    bad.joints[2] = f64::NAN;
    assert!(est.add(&bad).unwrap_err().to_string().contains("joint 2"));
    // The camera estimator on the same preplan keeps the nominal kinematics.
    let obs_fits = {
        let k = nominal();
        let samples: Vec<Vec<crate::estimate::Sample>> = (0..2)
            .map(|c| {
                preplan
                    .iter()
                    .map(|o| {
                        crate::estimate::Sample::new(
                            k.fiducial_position(&o.joints).unwrap(),
                            o.pixels[c].unwrap(),
                        )
                    })
                    .collect()
            })
            .collect();
        let f = |c: usize, m: &CameraModel| {
            crate::estimate::static_fit(&samples[c], Some(m), &Default::default()).unwrap()
        };
        [f(0, &l), f(1, &r)]
    };
    let mut cam = CameraEstimator::new(
        nominal(),
        &preplan,
        obs_fits,
        WeightPolicy::paper(),
        Default::default(),
    )
    .unwrap();
    cam.add(&observe(&visible_poses(1, 23))[0]).unwrap();
    let refit = cam.refit().unwrap();
    assert!(
        refit.rms_px[0].unwrap() > 0.01,
        "nominal FK cannot explain the pixels"
    );
    assert_eq!(cam.kinematics().chain, Chain::paper_arm());
}

/// The arm: the truth chain, exact joints.
struct ChainArm(Rc<RefCell<Vec<f64>>>);
impl Arm for ChainArm {
    type Error = MockError;
    fn joint_count(&self) -> usize {
        4
    }
    fn read_joints(&mut self) -> std::result::Result<Vec<f64>, MockError> {
        Ok(self.0.borrow().clone())
    }
    fn move_to(
        &mut self,
        goal: &[f64],
        _timeout: Duration,
    ) -> std::result::Result<Vec<f64>, MockError> {
        *self.0.borrow_mut() = goal.to_vec();
        Ok(goal.to_vec())
    }
    fn stop(&mut self) -> std::result::Result<(), MockError> {
        Ok(())
    }
    fn torque_off(&mut self) -> std::result::Result<(), MockError> {
        Ok(())
    }
    fn set_stop_token(&mut self, _token: crate::hardware::StopToken) {}
}

/// Images that only say which camera they come from.
struct TwoCameras;
impl StereoCamera for TwoCameras {
    type Error = MockError;
    fn capture(&mut self) -> std::result::Result<StereoFrame, MockError> {
        let f = |v: u8| Frame {
            image: GrayImage::from_pixel(1, 1, image::Luma([v])),
            timestamp: Duration::ZERO,
            sequence: 0,
        };
        Ok(StereoFrame {
            left: f(0),
            right: f(1),
        })
    }
}

/// Projects the truth chain's fiducial with the truth cameras.
struct TruthTracker(Rc<RefCell<Vec<f64>>>);
impl FiducialTracker for TruthTracker {
    type Error = MockError;
    fn find(
        &mut self,
        image: &GrayImage,
        _predicted: Option<Vector2<f64>>,
    ) -> std::result::Result<Option<Detection>, MockError> {
        let cam = [left_truth(), right_truth()][image.get_pixel(0, 0)[0] as usize].clone();
        let p = truth_chain()
            .fiducial_position(&self.0.borrow())
            .map_err(|e| MockError(e.to_string()))?;
        Ok(cam.project(&p).ok().filter(inside).map(|q| Detection {
            id: Some(0),
            center: q,
            corners: None,
            margin: 50.0,
        }))
    }
}

/// A loop with `settings` over the simulated chain arm, the noise-free cameras and tracker,
/// after a 40-pose preplan and its Static fit.
fn calibrated_chain_loop(
    settings: LoopSettings,
) -> HipsLoop<ChainArm, TwoCameras, TruthTracker, ChainKinematics> {
    let joints = Rc::new(RefCell::new(vec![0.0, 0.2, 1.0, 0.3]));
    let mut hips = HipsLoop::new(
        ChainArm(joints.clone()),
        TwoCameras,
        TruthTracker(joints),
        nominal(),
        settings,
    )
    .with_nominal_models([left_truth(), right_truth()]);
    hips.run_preplan(&visible_poses(40, 31)).unwrap();
    hips.static_fit().unwrap();
    hips
}

#[test]
fn the_loop_runs_either_estimator_on_a_chain_arm() {
    let target = Vector3::new(0.52, 0.04, 0.22);
    let px = [
        left_truth().project(&target).unwrap(),
        right_truth().project(&target).unwrap(),
    ];
    let mut errors = Vec::new();
    for kind in [EstimatorKind::Camera, EstimatorKind::Bundle] {
        let mut hips = calibrated_chain_loop(LoopSettings {
            estimator: kind,
            ..LoopSettings::default()
        });
        let report = hips.approach(&Target::Image(px)).unwrap();
        assert_eq!(report.estimator, kind);
        assert_eq!(report.samples, [20, 20]);
        let tool = truth_chain().tool_position(&report.final_joints).unwrap();
        errors.push((tool - target).norm());
        if kind == EstimatorKind::Bundle {
            let b = hips.bundle().expect("bundle fitted for the approach");
            assert!(b.rms_px[0] < 1e-6);
            assert!(hips.corrected_kinematics().is_some());
        }
    }
    // Noise-free: the bundle's corrected chain is exact; the camera-only local fit nearly so.
    assert!(errors[1] < 1e-6, "bundle {} m", errors[1]);
    assert!(errors[0] < 1e-3, "camera {} m", errors[0]);
}

#[test]
fn the_bundle_fits_the_camera_parameters_the_loop_settings_name() {
    // A rig's `[hips] fit = "extrinsics"` holds for the bundle too, not only for eq. 1.
    let mut names = Vec::new();
    for fit in [FitSet::All, FitSet::Extrinsics] {
        let mut hips = calibrated_chain_loop(LoopSettings {
            fit: FitOptions::default().with_fit_set(fit),
            ..LoopSettings::default()
        });
        let b = hips.bundle_fit().unwrap();
        assert_eq!(b.fits[0].spec.fit, fit);
        names.push(b.fits[0].param_names.clone());
    }
    assert_eq!(names[1].len(), 6, "{:?}", names[1]);
    assert!(names[0].len() > names[1].len(), "{:?}", names[0]);
}
