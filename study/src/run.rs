//! Running the study: preplan, then for every target the methods, scored against the truth.
//!
//! The measurements come from a [`FiducialSensor`]: the oracle of the protocol (truth
//! projection + Gaussian noise) or, in `bin`, rendered images and a real detector.

use std::time::Duration;

use hips::camera::CameraModel;
use hips::estimate::{
    bundle_fit, static_fit, BundleOptions, BundleResult, Corrections, FitOptions, Sample,
};
use hips::hardware::Arm;
use hips::hips_loop::Observation;
use nalgebra::{Vector2, Vector3};
use serde::Serialize;

use crate::approach::MethodContext;
use crate::error::StudyError;
use crate::methods::Method;
use crate::nominal::{NominalArm, StudyKinematics};
use crate::setup::{PreplanFamily, StudySetup};
use crate::stats::ErrorStats;
use crate::targets::paper_target_grid;
use hips::planner::take_up_waypoint;
use hips::preplan::{generate_preplan, PreplanOptions};
use mock_hw::oracle::{inside_image, OracleStereo};
use mock_hw::paper_arm::PaperArm;
use mock_hw::render::RayModel;
use mock_hw::sim_arm::SimArm;
use mock_hw::MockError;

/// Stereo pixels (left, right) of one point.
pub type StereoPx = [Vector2<f64>; 2];

/// The study's arm.
pub type StudyArm = SimArm<PaperArm>;

/// Time allowed for one arm move (simulated).
pub(super) const MOVE_TIMEOUT: Duration = Duration::from_secs(60);

/// Where the fiducial is seen now.
pub trait FiducialSensor {
    /// Observe the fiducial in both images. `truth_fiducial_m` is where it really is (the
    /// oracle uses it; a rendering sensor follows the arm itself), `predicted_px` where the
    /// current models expect it. `Ok(None)`: not seen in both images.
    fn observe(
        &mut self,
        truth_fiducial_m: &Vector3<f64>,
        predicted_px: Option<StereoPx>,
    ) -> Result<Option<StereoPx>, StudyError>;

    /// Restart the sensor's noise from `stream`. The study calls it before every method on
    /// every target with a stream of (seed, target) only, so all methods meet the same noise
    /// draws there (common random numbers: a difference between two methods is the methods',
    /// and adding a method changes no other's numbers). A sensor without drawn noise (rendered
    /// images) ignores it.
    fn reseed(&mut self, _stream: u64) {}
}

impl<M: RayModel> FiducialSensor for OracleStereo<M> {
    fn observe(
        &mut self,
        truth_fiducial_m: &Vector3<f64>,
        _predicted_px: Option<StereoPx>,
    ) -> Result<Option<StereoPx>, StudyError> {
        Ok(OracleStereo::observe(self, truth_fiducial_m))
    }

    fn reseed(&mut self, stream: u64) {
        OracleStereo::reseed(self, stream);
    }
}

/// The noise stream of `grid_index` in the study of `seed` (distinct for every pair; the
/// preplan keeps the sensor's own stream).
pub fn noise_stream(seed: u64, grid_index: usize) -> u64 {
    (seed ^ 0x6a09_e667_f3bc_c908).wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ (grid_index as u64 + 1)
}

/// One target of the grid that was kept.
#[derive(Debug, Clone, Serialize)]
pub struct StudyTarget {
    /// Index in the 60-point grid.
    pub grid_index: usize,
    /// Position (m, world).
    pub position_m: [f64; 3],
}

/// One method's outcome over the kept targets.
#[derive(Debug, Clone, Serialize)]
pub struct MethodOutcome {
    /// Method name (`standard`, `static`, `online`, or an added method's name).
    pub name: String,
    /// Terminal error per kept target (mm), target order.
    pub errors_mm: Vec<f64>,
    /// Count, mean, 3σ, max (mm).
    pub stats: ErrorStats,
    /// Targets (grid index) where the method failed to finish, and why; their error is where
    /// the tool ended up.
    pub failures: Vec<(usize, String)>,
    /// Transition samples not seen by the sensor.
    pub missed_samples: usize,
}

/// The newest-sample residual trace of one target (the paper's Fig. 9).
#[derive(Debug, Clone, Serialize)]
pub struct ResidualTrace {
    /// Method traced.
    pub method: String,
    /// Grid index of the traced target.
    pub grid_index: usize,
    /// Per transition sample j = 1…m, the newest sample's residual |observed − predicted by the
    /// models before refitting| (px), left camera.
    pub left_px: Vec<f64>,
    /// The same for the right camera.
    pub right_px: Vec<f64>,
}

/// How the preplan came out.
#[derive(Debug, Clone, Serialize)]
pub struct PreplanSummary {
    /// Poses commanded.
    pub poses: usize,
    /// Poses observed in both images (samples per camera).
    pub observed: usize,
    /// Static fit RMS residual (px), left and right.
    pub static_rms_px: [f64; 2],
}

/// Everything one seed of the study produced.
#[derive(Debug, Clone, Serialize)]
pub struct StudyReport {
    /// Variant name.
    pub variant: String,
    /// Seed.
    pub seed: u64,
    /// Kept targets.
    pub targets: Vec<StudyTarget>,
    /// Grid indices dropped as unreachable (nominal or truth IK, joint limits).
    pub unreachable: Vec<usize>,
    /// Grid indices dropped because the target is not in both truth images.
    pub not_visible: Vec<usize>,
    /// The preplan.
    pub preplan: PreplanSummary,
    /// Per method, in the order run.
    pub methods: Vec<MethodOutcome>,
    /// Residual trace of one target.
    pub trace: Option<ResidualTrace>,
}

/// Options of a run beyond the fixed set-up.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Methods to run, in order.
    pub methods: Vec<Method>,
    /// Only these grid indices (None: all 60).
    pub grid_subset: Option<Vec<usize>>,
    /// Grid index whose residuals are traced (None: the first kept target of the middle range).
    pub trace_grid_index: Option<usize>,
    /// Preplan candidates drawn from the Halton sequence.
    pub preplan_candidates: usize,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            methods: Method::paper_methods(),
            grid_subset: None,
            trace_grid_index: None,
            preplan_candidates: 20_000,
        }
    }
}

/// IK of `arm` (nominal or truth) at the study's tool pitch, elbow up, inside the limits.
pub fn study_ik<K: StudyKinematics>(
    setup: &StudySetup,
    arm: &K,
    goal_m: &Vector3<f64>,
) -> Result<Vec<f64>, StudyError> {
    let q = arm.ik_at(goal_m, setup.tool_pitch_rad, true)?.to_vec();
    for (j, (v, (lo, hi))) in q.iter().zip(arm.joint_limits_rad()).enumerate() {
        if *v < lo || *v > hi {
            return Err(StudyError::Mock(MockError::JointLimit {
                joint: j,
                goal_rad: *v,
                min_rad: lo,
                max_rad: hi,
            }));
        }
    }
    Ok(q)
}

fn project_pair(models: &[CameraModel; 2], p: &Vector3<f64>, margin_px: f64) -> Option<StereoPx> {
    let l = models[0].pixel(p)?;
    let r = models[1].pixel(p)?;
    (inside_image(&l, models[0].image_size(), margin_px)
        && inside_image(&r, models[1].image_size(), margin_px))
    .then_some([l, r])
}

/// Whether the plate's printed face (−x of the flange of the nominal chain at `q`) is within
/// `max_angle_rad` of the direction to both nominal cameras.
fn plate_faces_cameras(setup: &StudySetup, q: &[f64], max_angle_rad: f64) -> bool {
    let (Ok(rot), Ok(p)) = (
        setup.nominal_arm.flange_rotation(q),
        setup.nominal_arm.fk(q),
    ) else {
        return false;
    };
    let face = -(rot * Vector3::x());
    setup
        .nominal_cameras
        .iter()
        .all(|c| face.dot(&(c.c - p).normalize()) >= max_angle_rad.cos())
}

/// Maps the preplan generator's coordinates to joint angles (rad).
type ToJoints = Box<dyn Fn(&[f64]) -> Vec<f64>>;

/// The study's preplan: 40 poses from the generator over the set-up's [`PreplanFamily`],
/// visibility judged with the nominal chain and cameras, 20 px inside the image border (and,
/// for a flat fiducial, facing both cameras within `max_view_angle_rad`).
pub fn study_preplan(setup: &StudySetup, candidates: usize) -> Result<Vec<Vec<f64>>, StudyError> {
    let limits = setup.arm.limits_rad.clone();
    // Generator coordinates → joints.
    let (coord_limits, to_joints): (Vec<(f64, f64)>, ToJoints) = match setup.preplan_family {
        PreplanFamily::FullJointSpace => (limits.clone(), Box::new(|u: &[f64]| u.to_vec())),
        PreplanFamily::WorkingBranch {
            pitch_min_rad,
            pitch_max_rad,
        } => {
            let mut l = limits.clone();
            if l.len() != 4 {
                return Err(StudyError::Config(format!(
                    "working-branch preplan needs the 4-joint paper arm, got {} joints",
                    l.len()
                )));
            }
            l[2] = (l[2].0.max(0.0), l[2].1);
            l[3] = (pitch_min_rad, pitch_max_rad);
            (
                l,
                Box::new(|u: &[f64]| {
                    vec![
                        u[0],
                        u[1],
                        u[2],
                        hips::kinematics::wrap_angle(u[3] - u[1] - u[2]),
                    ]
                }),
            )
        }
    };
    let options = PreplanOptions {
        poses: setup.preplan_poses,
        candidates,
        limits_rad: coord_limits,
        limit_margin_rad: 0.0,
        joint_weight: 0.5,
    };
    let size = setup.nominal_cameras[0].image_size();
    let within = |q: &[f64]| {
        q.iter()
            .zip(&limits)
            .all(|(v, (lo, hi))| v >= lo && v <= hi)
    };
    let poses = generate_preplan(&options, size, |u| {
        let q = to_joints(u);
        if !within(&q) {
            return None;
        }
        if let Some(max) = setup.max_view_angle_rad {
            if !plate_faces_cameras(setup, &q, max) {
                return None;
            }
        }
        let p = setup.nominal_arm.fk(&q).ok()?;
        if let Some(size) = setup.plate_size_m {
            // The whole plate (its corners, a quarter of the side beyond the tag) in view.
            let rot = setup.nominal_arm.flange_rotation(&q).ok()?;
            let half = 0.5 * size * 1.25;
            for (a, b) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                let corner = p + rot * Vector3::new(0.0, a * half, b * half);
                project_pair(&setup.nominal_cameras, &corner, 10.0)?;
            }
        }
        project_pair(&setup.nominal_cameras, &p, 20.0)
    })?;
    Ok(poses.into_iter().map(|p| to_joints(&p.q_rad)).collect())
}

/// One observation at a pose.
pub(super) struct Sampled {
    /// Joints read back (rad).
    pub(super) reading: Vec<f64>,
    /// Fiducial by the kinematics used for the prediction (m, world).
    pub(super) point: Vector3<f64>,
    /// What the sensor saw.
    pub(super) seen: Option<StereoPx>,
}

/// Move the arm to `q_goal` (rad) and return the joints read back; with the set-up's backlash
/// take-up, first through [`take_up_waypoint`] from the joints read now.
pub(super) fn move_arm(
    setup: &StudySetup,
    arm: &mut StudyArm,
    q_goal: &[f64],
) -> Result<Vec<f64>, StudyError> {
    if setup.backlash_takeup_rad > 0.0 {
        let now = arm.read_joints()?;
        let lower: Vec<f64> = setup.arm.limits_rad.iter().map(|l| l.0).collect();
        if let Some(w) = take_up_waypoint(&now, q_goal, setup.backlash_takeup_rad, Some(&lower)) {
            arm.move_to(&w, MOVE_TIMEOUT)?;
        }
    }
    Ok(arm.move_to(q_goal, MOVE_TIMEOUT)?)
}

/// One observation: move, read the joints, observe; the prediction handed to the sensor uses
/// `kinematics` (the nominal arm, or a corrected one) and `models`.
pub(super) fn sample_at<S: FiducialSensor>(
    setup: &StudySetup,
    kinematics: &NominalArm,
    arm: &mut StudyArm,
    sensor: &mut S,
    models: &[CameraModel; 2],
    q_goal: &[f64],
) -> Result<Sampled, StudyError> {
    let reading = move_arm(setup, arm, q_goal)?;
    let point = kinematics.fk(&reading)?;
    let truth_p = arm.truth_fiducial_position()?;
    let predicted = project_pair(models, &point, -1e9);
    let seen = sensor.observe(&truth_p, predicted)?;
    Ok(Sampled {
        reading,
        point,
        seen,
    })
}

/// Run the study for one seed: `arm` and `sensor` are the simulated hardware built from
/// `setup`.
pub fn run_study<S: FiducialSensor>(
    setup: &StudySetup,
    seed: u64,
    arm: &mut StudyArm,
    sensor: &mut S,
    options: &RunOptions,
) -> Result<StudyReport, StudyError> {
    // Targets.
    let grid = paper_target_grid();
    let indices: Vec<usize> = options
        .grid_subset
        .clone()
        .unwrap_or_else(|| (0..grid.len()).collect());
    let mut targets = Vec::new();
    let mut unreachable = Vec::new();
    let mut not_visible = Vec::new();
    for i in indices {
        let Some(t) = grid.get(i) else {
            return Err(StudyError::Config(format!(
                "grid index {i} is not in 0..60"
            )));
        };
        let nominal = study_ik(setup, &setup.nominal_arm, t);
        let truth = study_ik(setup, &setup.truth_arm, t);
        if nominal.is_err() || truth.is_err() {
            unreachable.push(i);
        } else if project_pair(&setup.truth_cameras, t, 0.0).is_none() {
            not_visible.push(i);
        } else {
            targets.push((i, *t));
        }
    }

    // Preplan and static fits.
    let preplan = study_preplan(setup, options.preplan_candidates)?;
    let mut samples: [Vec<Sample>; 2] = [Vec::new(), Vec::new()];
    let mut observations = Vec::new();
    for q in &preplan {
        let s = sample_at(
            setup,
            &setup.nominal_arm,
            arm,
            sensor,
            &setup.nominal_cameras,
            q,
        )?;
        if let Some(px) = s.seen {
            for k in 0..2 {
                samples[k].push(Sample::new(s.point, px[k]));
            }
            observations.push(Observation {
                joints: s.reading,
                pixels: [Some(px[0]), Some(px[1])],
                misses: [None, None],
                corners: [None, None],
            });
        }
    }
    let fit_options = FitOptions::default();
    let fits = [
        static_fit(&samples[0], Some(&setup.nominal_cameras[0]), &fit_options)?,
        static_fit(&samples[1], Some(&setup.nominal_cameras[1]), &fit_options)?,
    ];
    let static_models = [fits[0].model.clone(), fits[1].model.clone()];
    // The bundle fit of the preplan (kinematic corrections + both cameras), for the methods
    // that use it.
    let bundle = if options.methods.iter().any(Method::uses_bundle) {
        Some(preplan_bundle(setup, &observations, &static_models)?)
    } else {
        None
    };
    let preplan_summary = PreplanSummary {
        poses: preplan.len(),
        observed: samples[0].len(),
        static_rms_px: [fits[0].rms_px, fits[1].rms_px],
    };

    let trace_index = options
        .trace_grid_index
        .or_else(|| targets.get(targets.len() / 2).map(|t| t.0));
    let mut methods: Vec<MethodOutcome> = options
        .methods
        .iter()
        .map(|m| MethodOutcome {
            name: m.name(),
            errors_mm: Vec::new(),
            stats: ErrorStats::of(&[]),
            failures: Vec::new(),
            missed_samples: 0,
        })
        .collect();
    let mut trace = None;
    for (grid_index, target) in &targets {
        let cue_px = project_pair(&setup.truth_cameras, target, -1e9)
            .ok_or_else(|| StudyError::Config(format!("target {grid_index} does not project")))?;
        for (method, outcome) in options.methods.iter().zip(methods.iter_mut()) {
            sensor.reseed(noise_stream(seed, *grid_index));
            let ctx = MethodContext {
                setup,
                static_models: &static_models,
                preplan_samples: &samples,
                preplan_observations: &observations,
                bundle: bundle.as_ref(),
                cue_px: &cue_px,
            };
            let run = method.run(&ctx, arm, sensor);
            let (failure, missed, residuals) = match run {
                Ok(r) => (None, r.missed, r.residuals),
                Err(e) => (Some(e.to_string()), 0, None),
            };
            let tool = arm.truth_tool_position()?;
            outcome.errors_mm.push((tool - target).norm() * 1000.0);
            outcome.missed_samples += missed;
            if let Some(f) = failure {
                outcome.failures.push((*grid_index, f));
            }
            if Some(*grid_index) == trace_index && trace.is_none() {
                if let Some([l, r]) = residuals {
                    trace = Some(ResidualTrace {
                        method: outcome.name.clone(),
                        grid_index: *grid_index,
                        left_px: l,
                        right_px: r,
                    });
                }
            }
        }
    }
    for m in methods.iter_mut() {
        m.stats = ErrorStats::of(&m.errors_mm);
    }
    Ok(StudyReport {
        variant: setup.variant.name().into(),
        seed,
        targets: targets
            .iter()
            .map(|(i, t)| StudyTarget {
                grid_index: *i,
                position_m: [t.x, t.y, t.z],
            })
            .collect(),
        unreachable,
        not_visible,
        preplan: preplan_summary,
        methods,
        trace,
    })
}

/// The bundle fit of the preplan: corrected chain and both models.
#[derive(Debug, Clone)]
pub struct StudyBundle {
    /// The nominal arm with the fitted kinematic corrections.
    pub arm: NominalArm,
    /// The fitted models (left, right).
    pub models: [CameraModel; 2],
    /// Names of the estimated kinematic corrections.
    pub kinematic_names: Vec<String>,
    /// The options used (reused by the on-line refits).
    pub options: BundleOptions,
    /// The whole fit (the warm start of the on-line bundle estimator).
    pub fit: BundleResult,
}

/// Bundle fit of the preplan observations, from the Static HIPS models and the nominal chain,
/// with the corrections a rig's calibration estimates (`hips::estimate::Corrections`'s
/// default: link lengths and joint zero offsets; those the cameras' freedom absorbs are
/// dropped by the fit's rank test). What `hips calibrate` does (`HipsLoop::bundle_fit`).
pub fn preplan_bundle(
    setup: &StudySetup,
    observations: &[Observation],
    start: &[CameraModel; 2],
) -> Result<StudyBundle, StudyError> {
    let chain = setup.nominal_arm.chain();
    let options = BundleOptions::with_corrections(chain, &Corrections::default())?;
    let fit = bundle_fit(chain, observations, [&start[0], &start[1]], &options)?;
    Ok(StudyBundle {
        arm: setup.nominal_arm.corrected(fit.chain.clone()),
        models: fit.models.clone(),
        kinematic_names: fit.kinematic_names.clone(),
        options,
        fit,
    })
}

#[cfg(test)]
#[path = "run_tests.rs"]
mod tests;
