//! The protocol's simulated rig on the HIPS loop a real rig runs ([`hips::hips_loop::HipsLoop`]):
//! the simulated paper arm ([`StudyArm`]), a stereo camera and tracker (the oracle of the
//! protocol as [`OracleCameras`] + [`OracleTracker`], or rendered images and the AprilTag
//! tracker, [`crate::realistic`]), and the nominal kinematics as a rig states them
//! ([`StudySetup::nominal_kinematics`]). The loop's settings are the protocol's: 40 preplan
//! poses, 20 approach steps over 0.10 m from above, the bundle of the rigs' default
//! corrections, the paper's weights.

use std::time::Duration;

use hips::camera::CameraModel;
use hips::chain_kinematics::ChainKinematics;
use hips::estimate::FitOptions;
use hips::hardware::{FiducialTracker, StereoCamera};
use hips::hips_loop::{HipsLoop, LoopSettings, TagCentre};
use hips::planner::{ApproachDirection, PlannerSettings};
use mock_hw::oracle_camera::{OracleCameras, OracleTracker};
use mock_hw::paper_arm::PaperArm;
use mock_hw::sim_arm::SimArm;
use mock_hw::{OracleStereo, SimClock, SimStereo, TruthKinematics};

use crate::error::StudyError;
use crate::setup::StudySetup;

/// The study's arm.
pub type StudyArm = SimArm<PaperArm>;

/// The HIPS loop of the study: the simulated paper arm, cameras `C` and tracker `T`, the
/// nominal chain.
pub type StudyLoop<C, T> = HipsLoop<StudyArm, C, T, ChainKinematics>;

/// Time allowed for one arm move (simulated).
const MOVE_TIMEOUT: Duration = Duration::from_secs(60);

/// Cameras the study can run on: any [`StereoCamera`] whose drawn noise the study can restart.
pub trait StudyCameras: StereoCamera {
    /// Restart the noise from `stream`. The study calls it before every method on every target
    /// with a stream of (seed, target) only, so all methods meet the same noise draws there
    /// (common random numbers: a difference between two methods is the methods', and adding a
    /// method changes no other's numbers). Cameras without drawn pixel noise of their own
    /// (rendered images, whose image noise follows the capture count) ignore it.
    fn reseed(&mut self, _stream: u64) {}
}

impl StudyCameras for OracleCameras {
    fn reseed(&mut self, stream: u64) {
        OracleCameras::reseed(self, stream);
    }
}

impl StudyCameras for SimStereo<CameraModel> {}

/// The loop settings of the protocol (`paper-study.md`): the approach of `setup` (steps,
/// height, from above), backlash take-up as set, the camera parameters of
/// `setup.camera_fit`, the paper's weights, the bundle estimator with the corrections of
/// `setup.corrections`; `tag_centre` for a tag's pixel.
pub fn loop_settings(setup: &StudySetup, tag_centre: TagCentre) -> LoopSettings {
    LoopSettings {
        move_timeout: MOVE_TIMEOUT,
        planner: PlannerSettings {
            steps: setup.transition_steps,
            approach_distance_m: setup.approach_height_m,
            direction: ApproachDirection::Standoff(setup.approach_offset()),
            backlash_takeup_rad: setup.backlash_takeup_rad,
            ..PlannerSettings::default()
        },
        tag_centre,
        fit: FitOptions::default().with_fit_set(setup.camera_fit),
        corrections: setup.corrections.clone(),
        ..LoopSettings::default()
    }
}

/// A loop over `arm`, `cameras` and `tracker` with the protocol's settings and nominal models.
pub fn study_loop<C: StudyCameras, T: FiducialTracker>(
    setup: &StudySetup,
    arm: StudyArm,
    cameras: C,
    tracker: T,
    tag_centre: TagCentre,
) -> Result<StudyLoop<C, T>, StudyError> {
    Ok(HipsLoop::new(
        arm,
        cameras,
        tracker,
        setup.nominal_kinematics()?,
        loop_settings(setup, tag_centre),
    )
    .with_nominal_models(setup.nominal_cameras.clone()))
}

/// The protocol's rig with the oracle: the simulated arm of `setup`, the truth cameras
/// projecting where its fiducial truly is plus `setup.sigma_px` of noise (seeded by `seed`).
pub fn oracle_loop(
    setup: &StudySetup,
    seed: u64,
) -> Result<StudyLoop<OracleCameras, OracleTracker>, StudyError> {
    let clock = SimClock::new();
    let arm = SimArm::new(setup.truth_arm.clone(), setup.arm.clone(), clock.clone())?;
    let handle = arm.truth_handle();
    let truth = setup.truth_arm.clone();
    let fiducial = Box::new(move || truth.fiducial_position(&handle.link_angles()));
    let oracle = OracleStereo::new(setup.truth_cameras.clone(), setup.sigma_px, seed)?;
    let (cameras, tracker) = OracleCameras::new(oracle, fiducial, clock);
    study_loop(setup, arm, cameras, tracker, TagCentre::default())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setup::Variant;
    use hips::kinematics::{paper_arm_ik, Chain, Perturbation};
    use hips::planner::Kinematics;
    use mock_hw::paper_arm::{NOMINAL_LENGTHS_M, TRUTH_LENGTHS_M};
    use nalgebra::Vector3;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::FRAC_PI_4;

    /// Unperturbed, `hips::kinematics` and the simulator's closed form agree (to rounding)
    /// in FK, flange orientation and IK, for the nominal and the truth lengths: the study's
    /// nominal kinematics are the truth's but for the lengths.
    #[test]
    fn chain_and_simulator_closed_form_agree() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for lengths in [NOMINAL_LENGTHS_M, TRUTH_LENGTHS_M] {
            let sim = PaperArm::new(lengths).unwrap();
            let chain = Chain::paper_arm_with_lengths(lengths).unwrap();
            let limits: Vec<(f64, f64)> = chain
                .joints()
                .iter()
                .map(|j| (j.limits().lower, j.limits().upper))
                .collect();
            assert_eq!(limits, sim.limits_rad());
            for _ in 0..500 {
                let q: Vec<f64> = (0..4).map(|_| rng.gen_range(-3.1..3.1)).collect();
                let (a, b) = (chain.fiducial_position(&q).unwrap(), sim.fk(&q).unwrap());
                assert!((a - b).norm() < 1e-14, "{q:?}: {a} vs {b}");
                let ra = chain
                    .world_from_flange(&q)
                    .unwrap()
                    .rotation
                    .to_rotation_matrix();
                let rb = sim.flange_rotation(&q).unwrap();
                assert!((ra.matrix() - rb.matrix()).norm() < 1e-14);
                let t = Vector3::new(
                    rng.gen_range(0.3..0.7),
                    rng.gen_range(-0.25..0.25),
                    rng.gen_range(0.0..0.35),
                );
                for up in [true, false] {
                    match (
                        paper_arm_ik(lengths, &t, FRAC_PI_4, up),
                        sim.ik(&t, FRAC_PI_4, up),
                    ) {
                        (Ok(a), Ok(b)) => {
                            for k in 0..4 {
                                assert!((a[k] - b[k]).abs() < 1e-12, "{t}: {a:?} vs {b:?}");
                            }
                        }
                        (Err(_), Err(_)) => {}
                        (a, b) => panic!("{t}: reachability differs: {a:?} vs {b:?}"),
                    }
                }
            }
        }
    }

    /// The study's nominal kinematics solve a reachable target as the closed form does
    /// (elbow up, the study's tool pitch), from the loop's seed (the joints now); a corrected
    /// chain is solved to its own FK, on the same branch.
    #[test]
    fn the_nominal_kinematics_reach_targets_on_the_working_branch() {
        let setup = StudySetup::new(Variant::Paper, 1).unwrap();
        let k = setup.nominal_kinematics().unwrap();
        let seed = setup.arm.start_rad.clone();
        let t = Vector3::new(0.52, 0.1, 0.15);
        let q = k.inverse(&t, None, &seed).unwrap();
        let closed = paper_arm_ik(NOMINAL_LENGTHS_M, &t, FRAC_PI_4, true).unwrap();
        for j in 0..4 {
            assert!((q[j] - closed[j]).abs() < 1e-6, "{q:?} vs {closed:?}");
        }
        let mut p = Perturbation::zero(4);
        p.origin_xyz[2].x += 0.01;
        p.tip_xyz.x += 0.005;
        p.joint_offset[2] += 0.002;
        let c = k
            .with_chain(k.chain.with_perturbation(&p).unwrap())
            .unwrap();
        let q = c.inverse(&t, None, &seed).unwrap();
        assert!(q[2] > 0.0);
        assert!((c.fiducial_position(&q).unwrap() - t).norm() < 1e-6);
        assert!((k.fiducial_position(&q).unwrap() - t).norm() > 1e-3);
    }
}
