//! The HIPS loop, written once over the hardware traits ([`Arm`], [`StereoCamera`],
//! [`FiducialTracker`]) and a nominal [`Kinematics`]: the preplanned trajectory, the Static
//! HIPS fit, and the On-Line HIPS approach to a target (paper §2).
//!
//! A fiducial that the tracker does not see, or reports as ambiguous, gives no sample (the
//! reason is logged); an arm or camera error stops the loop with
//! [`HipsError::Hardware`] saying what was being done.

use nalgebra::Vector2;

use crate::camera::CameraModel;
use crate::error::{HipsError, Result};
pub use crate::estimate::Observation;
use crate::estimate::{
    bundle_fit, static_fit, BundleEstimator, BundleResult, CameraEstimator, Estimator,
    EstimatorKind, FitResult, Sample,
};
use crate::hardware::{Arm, Detection, FiducialTracker, StereoCamera};
use crate::planner::{take_up_waypoint, Kinematics};
use crate::target::Target;

pub use crate::loop_report::{
    ApproachReport, EventKind, ObservationEvent, Observer, ObserverError, StepLog,
};
pub use crate::loop_settings::{LoopSettings, TagCentre};

#[path = "loop_calibration.rs"]
mod calibration;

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
    bundle: Option<BundleResult>,
    corrected: Option<K>,
    /// The models and corrected kinematics of the calibration (the last fit, model load or
    /// corrected kinematics given), which an approach does not change.
    calibrated: (Option<[CameraModel; 2]>, Option<K>),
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
            bundle: None,
            corrected: None,
            calibrated: (None, None),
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
        let p = self.active_kinematics().fiducial_position(&joints)?;
        let mut pixels = [None, None];
        let mut misses = [None, None];
        let mut detections = [None, None];
        let mut corners = [None, None];
        let predicted = [0, 1].map(|k| self.models.as_ref().and_then(|m| m[k].project(&p).ok()));
        let found = self
            .tracker
            .find_pair([&frame.left.image, &frame.right.image], predicted);
        for (k, found) in found.into_iter().enumerate() {
            match found {
                Ok(Some(d)) if d.center.iter().all(|x| x.is_finite()) => {
                    pixels[k] = Some(self.centre_of(k, &d));
                    corners[k] = d
                        .corners
                        .filter(|c| c.iter().all(|q| q.iter().all(|x| x.is_finite())));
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
                corners,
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

    /// Per-camera samples (FK point of [`HipsLoop::active_kinematics`], pixel) of observations.
    pub fn samples_of(&self, observations: &[Observation]) -> Result<[Vec<Sample>; 2]> {
        let mut out = [Vec::new(), Vec::new()];
        for o in observations {
            let p = self.active_kinematics().fiducial_position(&o.joints)?;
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
        self.calibrated.0 = self.models.clone();
        self.fits = Some(fits.clone());
        Ok(fits)
    }

    /// The bundle fit of the preplan (beyond the paper): both cameras and the kinematic
    /// corrections of [`LoopSettings::corrections`] fitted together to the preplan
    /// observations, from the Static models (run [`HipsLoop::static_fit`] first) or else the
    /// nominal ones, corrections from zero on the nominal chain. Afterwards the loop's models
    /// are the bundle's and its kinematics the corrected chain (Static moves use both).
    /// Errors: kinematics that are not a chain, no models to start from, degenerate data.
    pub fn bundle_fit(&mut self) -> Result<&BundleResult>
    where
        K: Clone,
    {
        let chain = self
            .kinematics
            .chain()
            .ok_or_else(|| HipsError::InvalidSetting {
                what: "bundle fit".into(),
                reason: "the loop's kinematics are not a chain that can be corrected".into(),
            })?;
        let start = self
            .fits
            .as_ref()
            .map(|f| [f[0].model.clone(), f[1].model.clone()])
            .or_else(|| self.nominal.clone())
            .ok_or_else(|| HipsError::InvalidSetting {
                what: "bundle fit".into(),
                reason: "no camera models to start from: give nominal models or run the \
                         static fit first"
                    .into(),
            })?;
        let options = self.settings.bundle_options(chain)?;
        let fit = bundle_fit(chain, &self.preplan, [&start[0], &start[1]], &options)?;
        let corrected = self
            .kinematics
            .with_chain(fit.chain.clone())
            .ok_or_else(|| HipsError::InvalidSetting {
                what: "bundle fit".into(),
                reason: "the loop's kinematics cannot take a corrected chain".into(),
            })?;
        for d in &fit.dropped {
            tracing::info!("bundle fit: `{}` not estimated: {}", d.name, d.reason);
        }
        self.models = Some(fit.models.clone());
        self.calibrated = (self.models.clone(), Some(corrected.clone()));
        self.corrected = Some(corrected);
        Ok(self.bundle.insert(fit))
    }

    /// The estimator of [`LoopSettings::estimator`], started from the calibration: the
    /// camera estimator from the Static fits, the bundle estimator from the preplan's bundle
    /// fit (computed now if [`HipsLoop::bundle_fit`] did not run).
    pub fn start_estimator(&mut self) -> Result<Box<dyn Estimator<K>>>
    where
        K: Clone + 'static,
    {
        match self.settings.estimator {
            EstimatorKind::Camera => {
                let fits = self.fits.clone().ok_or_else(|| HipsError::InvalidSetting {
                    what: "approach".into(),
                    reason: "run the preplan and the static fit first".into(),
                })?;
                // The paper's fit computes with the kinematics the Static fits were made with.
                Ok(Box::new(CameraEstimator::new(
                    self.active_kinematics().clone(),
                    &self.preplan,
                    fits,
                    self.settings.policy,
                    self.settings.fit.clone(),
                )?))
            }
            EstimatorKind::Bundle => {
                if self.bundle.is_none() {
                    self.bundle_fit()?;
                }
                let chain = self
                    .kinematics
                    .chain()
                    .ok_or_else(|| HipsError::InvalidSetting {
                        what: "bundle estimator".into(),
                        reason: "the loop's kinematics are not a chain that can be corrected"
                            .into(),
                    })?;
                let options = self.settings.bundle_options(chain)?;
                let fit = self
                    .bundle
                    .clone()
                    .ok_or_else(|| HipsError::InvalidSetting {
                        what: "bundle estimator".into(),
                        reason: "no bundle fit of the preplan".into(),
                    })?;
                Ok(Box::new(
                    BundleEstimator::from_fit(
                        self.kinematics.clone(),
                        self.preplan.clone(),
                        fit,
                        options,
                    )?
                    .with_local_correction(self.settings.local_correction),
                ))
            }
        }
    }

    /// On-Line HIPS approach to `target` with the estimator of [`LoopSettings::estimator`]
    /// ([`HipsLoop::start_estimator`], then [`HipsLoop::approach_with`]).
    pub fn approach(&mut self, target: &Target) -> Result<ApproachReport>
    where
        K: Clone + 'static,
    {
        let mut est = self.start_estimator()?;
        self.approach_with(target, est.as_mut())
    }

    /// On-Line HIPS approach to `target` with estimator `est`: move to the start T̂ + d·s (no
    /// sample), then N goals from the standoff to the target estimate; at each, move
    /// (subdivided, IK of the estimator's kinematics), observe, add the observation and refit,
    /// re-target, re-plan the next goal from the new estimate. Finally re-triangulate and
    /// command the IK solution of the final estimate. The loop keeps the final models.
    pub fn approach_with<E: Estimator<K> + ?Sized>(
        &mut self,
        target: &Target,
        est: &mut E,
    ) -> Result<ApproachReport> {
        self.settings.planner.validate()?;
        let planner = self.settings.planner;
        let axis = self.settings.tool_axis;
        let lower = self.kinematics.lower_limits_rad();
        let mut current = self.read_now("before the approach")?;
        let resolve = |est: &E| {
            let m = est.models();
            target.resolve([&m[0], &m[1]])
        };
        let mut estimate = resolve(est)?;
        let standoff = planner.standoff(estimate.frame.as_ref())?;
        // Go to the start of the approach, T̂ + d·s, without sampling.
        let start = planner.start(&estimate.point, &standoff);
        let q_start = est.kinematics().inverse(&start, axis.as_ref(), &current)?;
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
            let q_goal = est.kinematics().inverse(&goal, axis.as_ref(), &current)?;
            let moves = planner.moves(&current, &q_goal, lower.as_deref())?;
            for (m, q) in moves.iter().enumerate() {
                current = self.move_to(q, &format!("on approach step {j} (move {m})"))?;
            }
            let obs = self.observe(current.clone(), &format!("at approach step {j}"))?;
            self.notify(EventKind::Transition { step: j }, &q_goal, &obs)?;
            let sampled = [obs.pixels[0].is_some(), obs.pixels[1].is_some()];
            for k in 0..2 {
                got[k] += usize::from(sampled[k]);
            }
            let refit = if sampled.iter().any(|s| *s) {
                est.add(&obs)?;
                est.refit()?
            } else {
                Default::default()
            };
            let new_estimate = resolve(est)?;
            let change = (new_estimate.point - estimate.point).norm();
            estimate = new_estimate;
            let newest = refit.newest_residual_px;
            let worst_newest = match (newest[0], newest[1]) {
                (Some(a), Some(b)) => Some(a.max(b)),
                _ => None,
            };
            let predicted = est.predict_placement(&estimate.point, &current);
            steps.push(StepLog {
                predicted,
                step: j,
                goal_m: goal,
                joints: current.clone(),
                moves: moves.len(),
                sampled,
                newest_residual_px: newest,
                rms_px: refit.rms_px,
                target: estimate.clone(),
                target_change_m: change,
            });
            if j < planner.steps && planner.should_stop(worst_newest, Some(change)) {
                stopped_early = true;
                break;
            }
        }
        let q_final = est
            .kinematics()
            .inverse(&estimate.point, axis.as_ref(), &current)?;
        for (m, q) in planner
            .moves(&current, &q_final, lower.as_deref())?
            .iter()
            .enumerate()
        {
            current = self.move_to(q, &format!("to the final target (move {m})"))?;
        }
        self.models = Some(est.models().clone());
        // Keep the estimator's final kinematics too (the bundle refits its corrections on the
        // way): what the final IK used is what later FK (the reported tool position) uses.
        let final_chain = est.kinematics().chain();
        if final_chain.is_some() && final_chain != self.active_kinematics().chain() {
            if let Some(k) = final_chain.and_then(|c| self.kinematics.with_chain(c.clone())) {
                self.corrected = Some(k);
            }
        }
        let predicted = est.predict_placement(&estimate.point, &current);
        Ok(ApproachReport {
            predicted,
            final_joints: current,
            target: estimate,
            steps,
            samples: got,
            stopped_early,
            estimator: est.kind(),
        })
    }
}
