//! The HIPS loop, written once over the hardware traits ([`Arm`], [`StereoCamera`],
//! [`FiducialTracker`]) and a nominal [`Kinematics`]: the preplanned trajectory, the Static
//! HIPS fit, and the On-Line HIPS approach to a target (paper §2).
//!
//! A fiducial that the tracker does not see, or reports as ambiguous, gives no sample (the
//! reason is logged); an arm or camera error stops the loop with
//! [`HipsError::Hardware`] saying what was being done.

use std::time::Duration;

use nalgebra::{Vector2, Vector3};

use crate::camera::CameraModel;
use crate::error::{HipsError, Result};
use crate::estimate::{static_fit, FitOptions, FitResult, OnlineEstimator, Sample, WeightPolicy};
use crate::hardware::{Arm, Detection, FiducialTracker, StereoCamera};
use crate::planner::{take_up_waypoint, Kinematics, PlannerSettings};
use crate::target::{Target, TargetEstimate};
use crate::uncertainty::{predict_target_uncertainty, TargetUncertainty};

/// One stop of the arm: the joints read back at rest and the fiducial pixel in each camera,
/// `None` where it was not seen.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Joint angles read at rest after the move (rad).
    pub joints: Vec<f64>,
    /// Fiducial pixel per camera `[left, right]` (px), `None` when not seen.
    pub pixels: [Option<Vector2<f64>>; 2],
    /// Why a camera gave no pixel (tracker error text), per camera.
    pub misses: [Option<String>; 2],
}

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
    /// The cameras' locked focus `[left, right]` at this stop ([`StereoCamera::focus`]).
    pub focus: [Option<i64>; 2],
}

/// The error an observer returns to stop the loop (e.g. the dataset cannot be written, or the
/// user pressed Ctrl-C).
pub type ObserverError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// A callback told about every preplan and transition observation as soon as it is made
/// (e.g. to append it to a flushed dataset). An error stops the loop with
/// [`HipsError::Hardware`] naming the stop.
pub type Observer =
    Box<dyn FnMut(&ObservationEvent<'_>) -> std::result::Result<(), ObserverError> + Send>;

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
        }
    }
}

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
}

/// The HIPS loop over one arm, one stereo pair, one tracker and the nominal kinematics.
pub struct HipsLoop<A, C, T, K> {
    /// The arm.
    pub arm: A,
    /// The stereo cameras.
    pub cameras: C,
    /// The fiducial tracker.
    pub tracker: T,
    /// The nominal kinematics.
    pub kinematics: K,
    /// Settings.
    pub settings: LoopSettings,
    nominal: Option<[CameraModel; 2]>,
    models: Option<[CameraModel; 2]>,
    preplan: Vec<Observation>,
    fits: Option<[FitResult; 2]>,
    observer: Option<Observer>,
    /// The focus of the samples so far (set by the first observation or a resume).
    sample_focus: Option<[Option<i64>; 2]>,
}

/// Refuse a joint reading with a NaN or infinite value (a driver or encoder fault), naming the
/// joint and when it was read.
fn finite_reading(joints: Vec<f64>, when: &str) -> Result<Vec<f64>> {
    match joints.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        Some((i, x)) => Err(HipsError::NotFinite {
            what: format!("joint {i} read back {when}"),
            value: *x,
        }),
        None => Ok(joints),
    }
}

fn hw<E: std::error::Error + Send + Sync + 'static>(what: String) -> impl FnOnce(E) -> HipsError {
    move |e| HipsError::Hardware {
        what,
        source: Box::new(e),
    }
}

impl<A: Arm, C: StereoCamera, T: FiducialTracker, K: Kinematics> HipsLoop<A, C, T, K> {
    /// A loop with no camera models yet (the static fit then starts from the DLT).
    pub fn new(arm: A, cameras: C, tracker: T, kinematics: K, settings: LoopSettings) -> Self {
        Self {
            arm,
            cameras,
            tracker,
            kinematics,
            settings,
            nominal: None,
            models: None,
            preplan: Vec::new(),
            fits: None,
            sample_focus: None,
            observer: None,
        }
    }

    /// Report every preplan and transition observation to `observer` as it is made, before
    /// the loop goes on. Replaces any earlier observer.
    pub fn set_observer(&mut self, observer: Observer) {
        self.observer = Some(observer);
    }

    /// Remove the observer.
    pub fn clear_observer(&mut self) {
        self.observer = None;
    }

    fn notify(&mut self, kind: EventKind, goal: &[f64], obs: &Observation) -> Result<()> {
        if let Some(f) = self.observer.as_mut() {
            let event = ObservationEvent {
                kind,
                goal_rad: goal,
                observation: obs,
                focus: self.cameras.focus(),
            };
            f(&event).map_err(|source| HipsError::Hardware {
                what: match kind {
                    EventKind::Preplan { index } => {
                        format!("recording the observation at preplan pose {index}")
                    }
                    EventKind::Transition { step } => {
                        format!("recording the observation at approach step {step}")
                    }
                },
                source,
            })?;
        }
        Ok(())
    }

    /// Nominal models `[left, right]`: used to predict the fiducial and to start the fit.
    pub fn with_nominal_models(mut self, models: [CameraModel; 2]) -> Self {
        self.models = Some(models.clone());
        self.nominal = Some(models);
        self
    }

    /// The current models `[left, right]` (fitted, else nominal).
    pub fn models(&self) -> Option<&[CameraModel; 2]> {
        self.models.as_ref()
    }

    /// The static fits, after [`HipsLoop::static_fit`].
    pub fn fits(&self) -> Option<&[FitResult; 2]> {
        self.fits.as_ref()
    }

    /// The preplan observations so far.
    pub fn preplan(&self) -> &[Observation] {
        &self.preplan
    }

    /// Declare the focus of samples taken earlier (a resumed run's records,
    /// [`crate::dataset::single_focus`]): a later observation at another focus is refused.
    pub fn set_sample_focus(&mut self, focus: [Option<i64>; 2]) {
        self.sample_focus = Some(focus);
    }

    /// The focus the samples so far were taken at.
    pub fn sample_focus(&self) -> Option<[Option<i64>; 2]> {
        self.sample_focus
    }

    /// Refuse an observation at another focus than the earlier samples'.
    fn check_focus(&mut self, what: &str) -> Result<()> {
        let now = self.cameras.focus();
        let first = *self.sample_focus.get_or_insert(now);
        match (0..2).find(|&k| first[k] != now[k]) {
            None => Ok(()),
            Some(k) => Err(HipsError::MixedFocus {
                what: format!("capturing images {what}"),
                camera: ["left", "right"][k].into(),
                first: first[k],
                now: now[k],
            }),
        }
    }

    /// Capture a pair and look for the fiducial near where the current models put the nominal
    /// FK of `joints`. Refuses a pair taken at another focus than the earlier samples.
    pub fn observe(&mut self, joints: Vec<f64>, what: &str) -> Result<Observation> {
        Ok(self.observe_detections(joints, what)?.0)
    }

    /// [`Self::observe`], also returning each camera's whole detection (corners included, for
    /// a tag), `None` where the fiducial was not seen.
    pub fn observe_detections(
        &mut self,
        joints: Vec<f64>,
        what: &str,
    ) -> Result<(Observation, [Option<Detection>; 2])> {
        let frame = self
            .cameras
            .capture()
            .map_err(hw(format!("capturing images {what}")))?;
        self.check_focus(what)?;
        let p = self.kinematics.fiducial_position(&joints)?;
        let mut pixels = [None, None];
        let mut misses = [None, None];
        let mut detections = [None, None];
        for (k, image) in [&frame.left.image, &frame.right.image]
            .into_iter()
            .enumerate()
        {
            let predicted = self.models.as_ref().and_then(|m| m[k].project(&p).ok());
            match self.tracker.find(image, predicted) {
                Ok(Some(d)) if d.center.iter().all(|x| x.is_finite()) => {
                    pixels[k] = Some(self.centre_of(k, &d));
                    detections[k] = Some(d);
                }
                Ok(Some(_)) => misses[k] = Some("detection centre is not finite".into()),
                Ok(None) => misses[k] = Some("fiducial not seen".into()),
                Err(e) => misses[k] = Some(format!("tracker: {e}")),
            }
        }
        Ok((
            Observation {
                joints,
                pixels,
                misses,
            },
            detections,
        ))
    }

    /// The pixel of detection `d` in camera `k` by [`LoopSettings::tag_centre`].
    fn centre_of(&self, k: usize, d: &Detection) -> Vector2<f64> {
        self.settings
            .tag_centre
            .pixel(d, self.nominal.as_ref().map(|m| &m[k]))
    }

    fn move_to(&mut self, goal: &[f64], what: &str) -> Result<Vec<f64>> {
        if goal.len() != self.arm.joint_count() {
            return Err(HipsError::InvalidSetting {
                what: format!("joint goal {what}"),
                reason: format!(
                    "{} joints given, the arm has {}",
                    goal.len(),
                    self.arm.joint_count()
                ),
            });
        }
        if let Some((i, x)) = goal.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(HipsError::NotFinite {
                what: format!("joint {i} of the goal {what}"),
                value: *x,
            });
        }
        let timeout = self.settings.move_timeout;
        let joints = self
            .arm
            .move_to(goal, timeout)
            .map_err(hw(format!("moving {what}")))?;
        finite_reading(joints, &format!("after moving {what}"))
    }

    /// Read the joints now (rad); `when` names the moment in an error.
    fn read_now(&mut self, when: &str) -> Result<Vec<f64>> {
        let joints = self
            .arm
            .read_joints()
            .map_err(hw(format!("reading the joints {when}")))?;
        finite_reading(joints, when)
    }

    /// Run the preplanned trajectory: move to each pose, read the joints back, observe.
    /// Returns all observations (also kept for [`HipsLoop::static_fit`]).
    pub fn run_preplan(&mut self, poses: &[Vec<f64>]) -> Result<Vec<Observation>> {
        self.resume_preplan(poses, Vec::new())
    }

    /// Go on with a preplan of which the first `done.len()` poses were already observed (e.g.
    /// read back from a dataset after an interruption): keep `done`, then move to and observe
    /// `poses[done.len()..]`, reporting each to the observer with its index in `poses`.
    /// Returns all observations, `done` first.
    pub fn resume_preplan(
        &mut self,
        poses: &[Vec<f64>],
        done: Vec<Observation>,
    ) -> Result<Vec<Observation>> {
        if done.len() > poses.len() {
            return Err(HipsError::InvalidSetting {
                what: "preplan resume".into(),
                reason: format!(
                    "{} poses already observed but the preplan has only {}",
                    done.len(),
                    poses.len()
                ),
            });
        }
        self.preplan = done;
        let takeup = self.settings.planner.backlash_takeup_rad;
        let lower = self.kinematics.lower_limits_rad();
        let mut current = None;
        for (i, pose) in poses.iter().enumerate().skip(self.preplan.len()) {
            let what = format!("to preplan pose {i}");
            if takeup > 0.0 {
                let from = match current.take() {
                    Some(q) => q,
                    None => self.read_now("before the preplan")?,
                };
                if let Some(w) = take_up_waypoint(&from, pose, takeup, lower.as_deref()) {
                    self.move_to(&w, &format!("{what} (backlash take-up)"))?;
                }
            }
            let joints = self.move_to(pose, &what)?;
            if takeup > 0.0 {
                current = Some(joints.clone());
            }
            let obs = self.observe(joints, &what)?;
            self.notify(EventKind::Preplan { index: i }, pose, &obs)?;
            self.preplan.push(obs);
        }
        Ok(self.preplan.clone())
    }

    /// Per-camera samples (nominal FK point, pixel) of observations.
    pub fn samples_of(&self, observations: &[Observation]) -> Result<[Vec<Sample>; 2]> {
        let mut out = [Vec::new(), Vec::new()];
        for o in observations {
            let p = self.kinematics.fiducial_position(&o.joints)?;
            for (k, px) in o.pixels.iter().enumerate() {
                if let Some(q) = px {
                    out[k].push(Sample::new(p, *q));
                }
            }
        }
        Ok(out)
    }

    /// Static HIPS: fit both cameras to the preplan samples (eq. 1), from the nominal models
    /// when given, else from the DLT.
    pub fn static_fit(&mut self) -> Result<[FitResult; 2]> {
        let samples = self.samples_of(&self.preplan)?;
        let mut fits = Vec::with_capacity(2);
        for (k, s) in samples.iter().enumerate() {
            let start = self.nominal.as_ref().map(|m| &m[k]);
            let fit = static_fit(s, start, &self.settings.fit).map_err(|e| match e {
                HipsError::DegenerateData { reason } => HipsError::DegenerateData {
                    reason: format!("camera {k}: {reason}"),
                },
                other => other,
            })?;
            fits.push(fit);
        }
        let fits: [FitResult; 2] = [fits[0].clone(), fits[1].clone()];
        self.models = Some([fits[0].model.clone(), fits[1].model.clone()]);
        self.fits = Some(fits.clone());
        Ok(fits)
    }

    /// On-Line HIPS approach to `target`: move to the start T̂ + d·s (no sample), then N goals
    /// from the standoff to the target estimate; at each, move (subdivided), sample where the
    /// fiducial is seen, refit eq. 2, re-target, re-plan the next goal from the new estimate.
    /// Finally re-triangulate and command the IK solution of the final estimate.
    pub fn approach(&mut self, target: &Target) -> Result<ApproachReport> {
        self.settings.planner.validate()?;
        let fits = self.fits.clone().ok_or_else(|| HipsError::InvalidSetting {
            what: "approach".into(),
            reason: "run the preplan and the static fit first".into(),
        })?;
        let samples = self.samples_of(&self.preplan)?;
        let mut est: Vec<OnlineEstimator> = Vec::with_capacity(2);
        for (k, fit) in fits.iter().enumerate() {
            est.push(OnlineEstimator::from_static(
                samples[k].clone(),
                fit.clone(),
                self.settings.policy,
                self.settings.fit.clone(),
            )?);
        }
        let planner = self.settings.planner;
        let axis = self.settings.tool_axis;
        let lower = self.kinematics.lower_limits_rad();
        let mut current = self.read_now("before the approach")?;
        let mut estimate = target.resolve([est[0].model(), est[1].model()])?;
        let standoff = planner.standoff(estimate.frame.as_ref())?;
        // Go to the start of the approach, T̂ + d·s, without sampling.
        let start = planner.start(&estimate.point, &standoff);
        let q_start = self.kinematics.inverse(&start, axis.as_ref(), &current)?;
        for (m, q) in planner
            .moves(&current, &q_start, lower.as_deref())?
            .iter()
            .enumerate()
        {
            current = self.move_to(q, &format!("to the approach start (move {m})"))?;
        }
        let mut steps = Vec::new();
        let mut got = [0usize; 2];
        let mut stopped_early = false;
        for j in 1..=planner.steps {
            let goal = planner.goal(j, &estimate.point, &standoff);
            let q_goal = self.kinematics.inverse(&goal, axis.as_ref(), &current)?;
            let moves = planner.moves(&current, &q_goal, lower.as_deref())?;
            for (m, q) in moves.iter().enumerate() {
                current = self.move_to(q, &format!("on approach step {j} (move {m})"))?;
            }
            let obs = self.observe(current.clone(), &format!("at approach step {j}"))?;
            self.notify(EventKind::Transition { step: j }, &q_goal, &obs)?;
            let p = self.kinematics.fiducial_position(&obs.joints)?;
            let mut sampled = [false; 2];
            let mut newest = [None, None];
            let mut rms = [None, None];
            for k in 0..2 {
                if let Some(q) = obs.pixels[k] {
                    est[k].add(Sample::new(p, q))?;
                    sampled[k] = true;
                    got[k] += 1;
                    let fit = est[k].refit()?;
                    rms[k] = Some(fit.rms_px);
                    newest[k] = fit.residuals_px.last().copied().flatten().map(|r| r.norm());
                }
            }
            let new_estimate = target.resolve([est[0].model(), est[1].model()])?;
            let change = (new_estimate.point - estimate.point).norm();
            estimate = new_estimate;
            let worst_newest = match (newest[0], newest[1]) {
                (Some(a), Some(b)) => Some(a.max(b)),
                _ => None,
            };
            let predicted = match (est[0].last_fit(), est[1].last_fit()) {
                (Some(a), Some(b)) => predict_target_uncertainty(&estimate.point, [a, b], 0.0).ok(),
                _ => None,
            };
            steps.push(StepLog {
                predicted,
                step: j,
                goal_m: goal,
                joints: current.clone(),
                moves: moves.len(),
                sampled,
                newest_residual_px: newest,
                rms_px: rms,
                target: estimate.clone(),
                target_change_m: change,
            });
            if j < planner.steps && planner.should_stop(worst_newest, Some(change)) {
                stopped_early = true;
                break;
            }
        }
        let q_final = self
            .kinematics
            .inverse(&estimate.point, axis.as_ref(), &current)?;
        for (m, q) in planner
            .moves(&current, &q_final, lower.as_deref())?
            .iter()
            .enumerate()
        {
            current = self.move_to(q, &format!("to the final target (move {m})"))?;
        }
        self.models = Some([est[0].model().clone(), est[1].model().clone()]);
        let predicted = match (est[0].last_fit(), est[1].last_fit()) {
            (Some(a), Some(b)) => predict_target_uncertainty(&estimate.point, [a, b], 0.0).ok(),
            _ => None,
        };
        Ok(ApproachReport {
            predicted,
            final_joints: current,
            target: estimate,
            steps,
            samples: got,
            stopped_early,
        })
    }
}
