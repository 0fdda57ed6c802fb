//! The soak test: many On-Line HIPS approaches in a row on the mock rig (the paper arm with
//! link-length errors as a [`SimArm`], drifted truth cameras seen through the oracle), with
//! faults injected at random from a fixed seed:
//! * arm (a [`FaultPlan`] on the simulated arm): move refused, joint stall → move timeout, servo
//!   error after arrival, failed joint read;
//! * arm readings: a NaN joint angle read back;
//! * cameras: a stalled capture (timeout error);
//! * tracker: fiducial missed or low-confidence (no detection), ambiguous (tracker error), a
//!   non-finite centre.
//!
//! Checked: every approach ends in a defined state — `Ok`, or one of the named errors the
//! faults can cause (never a panic or a hang: everything runs on the simulated clock); a
//! failed approach leaves the loop's models as they were (a failed refit never replaces
//! them); every successful approach puts the tool within a few mm of the target; and the arm
//! never receives a goal outside its joint limits (a recording adapter checks every command).
//!
//! `HIPS_SOAK_MOVES=N` runs N approaches instead of the default 24 (`HIPS_SOAK_SEED` changes
//! the seed): `HIPS_SOAK_MOVES=500 cargo test -p hips-integration-tests --test reliability soak -- --nocapture`.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::rc::Rc;
use std::time::Duration;

use hips::camera::CameraModel;
use hips::estimate::FitOptions;
use hips::hardware::{Arm, Detection, FiducialTracker, Frame, StereoCamera, StereoFrame};
use hips::hips_loop::{HipsLoop, LoopSettings};
use hips::planner::PlannerSettings;
use hips::target::Target;
use hips::HipsError;
use hips_study::{study_preplan, StudySetup, Variant};
use image::GrayImage;
use mock_hw::paper_arm::PaperArm;
use mock_hw::{Fault, FaultPlan, MockError, OracleStereo, SimArm, SimClock, TruthHandle};
use nalgebra::{Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Joint limits of the soak's arm (rad): tighter than the paper arm's ±π on the base yaw and
/// the wrist, so that the limits are something the loop could actually cross.
const LIMITS_RAD: [(f64, f64); 4] = [(-0.7, 0.7), (-1.6, 1.6), (-0.2, 2.9), (-2.0, 2.0)];

/// Everything the fault injectors share.
struct Faults {
    rng: ChaCha8Rng,
    /// Whether faults are injected (off during the preplan and static fit).
    on: bool,
    /// Injected so far, by kind.
    injected: BTreeMap<&'static str, usize>,
    /// The fiducial pixels of the last capture, per camera (the oracle's, with noise).
    last_pixels: [Option<Vector2<f64>>; 2],
}

impl Faults {
    fn roll(&mut self, p: f64, kind: &'static str) -> bool {
        if self.on && self.rng.gen_bool(p) {
            *self.injected.entry(kind).or_default() += 1;
            true
        } else {
            false
        }
    }
}

type Shared = Rc<RefCell<Faults>>;

/// The arm as the loop sees it: records every goal, checks it against the limits, and
/// sometimes reads a joint back as NaN.
struct CheckingArm {
    inner: SimArm<PaperArm>,
    faults: Shared,
    commands: usize,
    outside_limits: Vec<Vec<f64>>,
}

impl Arm for CheckingArm {
    type Error = MockError;
    fn joint_count(&self) -> usize {
        self.inner.joint_count()
    }
    fn read_joints(&mut self) -> Result<Vec<f64>, MockError> {
        self.inner.read_joints()
    }
    fn move_to(&mut self, goal: &[f64], timeout: Duration) -> Result<Vec<f64>, MockError> {
        self.commands += 1;
        let inside = goal.len() == LIMITS_RAD.len()
            && goal
                .iter()
                .zip(LIMITS_RAD)
                .all(|(g, (lo, hi))| g.is_finite() && *g >= lo && *g <= hi);
        if !inside {
            self.outside_limits.push(goal.to_vec());
        }
        let mut q = self.inner.move_to(goal, timeout)?;
        if self
            .faults
            .borrow_mut()
            .roll(0.01, "arm: NaN joint reading")
        {
            q[1] = f64::NAN;
        }
        Ok(q)
    }
    fn stop(&mut self) -> Result<(), MockError> {
        self.inner.stop()
    }
    fn torque_off(&mut self) -> Result<(), MockError> {
        self.inner.torque_off()
    }
    fn set_stop_token(&mut self, token: hips::hardware::StopToken) {
        self.inner.set_stop_token(token);
    }
}

/// Cameras: each capture looks where the simulated arm really is (through its truth handle)
/// with the oracle and leaves the pixels for the tracker; the frames carry the camera index.
struct OracleCameras {
    oracle: OracleStereo<CameraModel>,
    truth: TruthHandle,
    truth_arm: PaperArm,
    faults: Shared,
    clock: SimClock,
    sequence: u64,
}

impl StereoCamera for OracleCameras {
    type Error = MockError;
    fn capture(&mut self) -> Result<StereoFrame, MockError> {
        let mut f = self.faults.borrow_mut();
        if f.roll(0.02, "camera: stalled capture") {
            self.clock.advance(Duration::from_secs(1));
            return Err(MockError::CameraStall {
                capture: self.sequence as usize,
                timeout_s: 1.0,
            });
        }
        self.clock.advance(Duration::from_millis(33));
        let p = self.truth_arm.fk(&self.truth.link_angles())?;
        f.last_pixels = match self.oracle.observe(&p) {
            Some([l, r]) => [Some(l), Some(r)],
            None => [None, None],
        };
        self.sequence += 1;
        let frame = |k: u8| Frame {
            image: GrayImage::from_pixel(1, 1, image::Luma([k])),
            timestamp: self.clock.now(),
            sequence: self.sequence,
        };
        Ok(StereoFrame {
            left: frame(0),
            right: frame(1),
        })
    }
}

/// The tracker: reports the oracle's pixel, except when a fault says otherwise.
struct FaultyTracker(Shared);

impl FiducialTracker for FaultyTracker {
    type Error = MockError;
    fn find(
        &mut self,
        image: &GrayImage,
        _predicted: Option<Vector2<f64>>,
    ) -> Result<Option<Detection>, MockError> {
        let camera = usize::from(image.get_pixel(0, 0)[0]).min(1);
        let mut f = self.0.borrow_mut();
        if f.roll(0.05, "tracker: fiducial missed or low confidence") {
            return Ok(None);
        }
        if f.roll(0.02, "tracker: ambiguous detection") {
            return Err(MockError::Injected("two copies of the followed tag".into()));
        }
        let nan = f.roll(0.01, "tracker: non-finite centre");
        Ok(f.last_pixels[camera].map(|q| Detection {
            id: Some(0),
            center: if nan { Vector2::new(f64::NAN, q.y) } else { q },
            corners: None,
            margin: 60.0,
        }))
    }
}

/// The defined end states of a failed approach under the injected faults.
fn kind_of(e: &HipsError) -> Option<&'static str> {
    match e {
        HipsError::Hardware { what, .. } if what.contains("moving") => Some("hardware: arm"),
        HipsError::Hardware { what, .. } if what.contains("capturing") => Some("hardware: camera"),
        HipsError::Hardware { what, .. } if what.contains("reading") => Some("hardware: arm read"),
        HipsError::NotFinite { what, .. } if what.contains("read back") => {
            Some("refused: NaN joint reading")
        }
        HipsError::JointLimit { .. }
        | HipsError::Unreachable { .. }
        | HipsError::NearSingular { .. } => Some("refused: target"),
        HipsError::DegenerateData { .. } | HipsError::FitFailed { .. } => Some("refused: refit"),
        HipsError::Triangulation { .. } => Some("refused: triangulation"),
        _ => None,
    }
}

fn env_or(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

#[test]
fn soak_many_online_moves_with_seeded_faults() {
    let approaches = env_or("HIPS_SOAK_MOVES", 24) as usize;
    let seed = env_or("HIPS_SOAK_SEED", 8);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);

    let mut setup = StudySetup::new(Variant::Drift, seed).unwrap();
    setup.arm.limits_rad = LIMITS_RAD.to_vec();
    let preplan = study_preplan(&setup, 4000).unwrap();
    assert_eq!(preplan.len(), setup.preplan_poses);
    // Arm faults from a seeded plan over the move indices after the preplan.
    let mut plan = FaultPlan::none();
    let mut planned = 0;
    for m in preplan.len()..preplan.len() + 40 * approaches {
        if rng.gen_bool(0.015) {
            let fault = match rng.gen_range(0..4) {
                0 => Fault::FailMove,
                1 => Fault::Stall {
                    joint: rng.gen_range(0..4),
                    fraction: rng.gen_range(0.0..1.0),
                },
                2 => Fault::ReportError("servo 3 overload (alert bit)".into()),
                _ => Fault::ReadError,
            };
            plan = plan.on_move(m, fault);
            planned += 1;
        }
    }
    let mut config = setup.arm.clone();
    config.faults = plan;
    let clock = SimClock::new();
    let sim = SimArm::new(setup.truth_arm.clone(), config, clock.clone()).unwrap();
    let truth = sim.truth_handle();
    let faults: Shared = Rc::new(RefCell::new(Faults {
        rng: ChaCha8Rng::seed_from_u64(seed ^ 0xfa17),
        on: false,
        injected: BTreeMap::new(),
        last_pixels: [None, None],
    }));
    let arm = CheckingArm {
        inner: sim,
        faults: faults.clone(),
        commands: 0,
        outside_limits: Vec::new(),
    };
    let cameras = OracleCameras {
        oracle: OracleStereo::new(setup.truth_cameras.clone(), setup.sigma_px, seed).unwrap(),
        truth,
        truth_arm: setup.truth_arm.clone(),
        faults: faults.clone(),
        clock: clock.clone(),
        sequence: 0,
    };
    let settings = LoopSettings {
        move_timeout: Duration::from_secs(10),
        fit: FitOptions::default(),
        planner: PlannerSettings {
            steps: 10,
            ..PlannerSettings::default()
        },
        ..LoopSettings::default()
    };
    let nominal = setup.nominal_cameras.clone();
    let truth_cameras = setup.truth_cameras.clone();
    let mut hips = HipsLoop::new(
        arm,
        cameras,
        FaultyTracker(faults.clone()),
        setup.nominal_kinematics().unwrap(),
        settings,
    )
    .with_nominal_models(nominal);
    hips.run_preplan(&preplan).unwrap();
    hips.static_fit().unwrap();

    faults.borrow_mut().on = true;
    let mut outcomes: BTreeMap<&'static str, usize> = BTreeMap::new();
    let mut errors_mm = Vec::new();
    let target_oracle = OracleStereo::new(truth_cameras, 0.0, 0).unwrap();
    for i in 0..approaches {
        // A target point of the true world in the paper study's box, seen by both cameras.
        let p = Vector3::new(
            rng.gen_range(0.42..0.58),
            rng.gen_range(-0.15..0.15),
            rng.gen_range(0.16..0.28),
        );
        let Some(px) = target_oracle.project(&p) else {
            continue;
        };
        let before = hips.models().cloned();
        match hips.approach(&Target::Image(px)) {
            Ok(report) => {
                *outcomes.entry("ok").or_default() += 1;
                assert!(report.final_joints.iter().all(|x| x.is_finite()));
                let tool = setup
                    .truth_arm
                    .fk(&hips.arm.inner.truth_link_angles())
                    .unwrap();
                let e = (tool - p).norm() * 1e3;
                assert!(e < 6.0, "approach {i}: {e:.2} mm from the target");
                errors_mm.push(e);
            }
            Err(e) => {
                let kind = kind_of(&e)
                    .unwrap_or_else(|| panic!("approach {i}: undefined end state: {e:?}"));
                *outcomes.entry(kind).or_default() += 1;
                assert_eq!(
                    hips.models().cloned(),
                    before,
                    "approach {i}: a failed approach ({e}) changed the models"
                );
            }
        }
    }
    let f = faults.borrow();
    let arm = &hips.arm;
    errors_mm.sort_by(f64::total_cmp);
    eprintln!(
        "soak: seed {seed}, {approaches} approaches, {} arm commands, {planned} arm faults planned, \
         injected {:?}; outcomes {outcomes:?}; tool error of the successful ones: median {:.2} mm, \
         max {:.2} mm; simulated time {:.0} s",
        arm.commands,
        f.injected,
        errors_mm.get(errors_mm.len() / 2).copied().unwrap_or(f64::NAN),
        errors_mm.last().copied().unwrap_or(f64::NAN),
        clock.now().as_secs_f64()
    );
    assert!(
        arm.outside_limits.is_empty(),
        "goals outside the joint limits reached the arm: {:?}",
        arm.outside_limits
    );
    // The soak must have exercised both outcomes and several kinds of fault.
    assert!(
        outcomes.get("ok").copied().unwrap_or(0) >= approaches / 4,
        "{outcomes:?}"
    );
    assert!(outcomes.len() >= 3, "{outcomes:?}");
    assert!(f.injected.len() >= 3, "{:?}", f.injected);
}
