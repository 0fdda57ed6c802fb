//! One run of the HIPS method on the (mock) rig: flight standard placement, preplan + Static
//! fit, then the On-Line approach to one target, recording every sample as it is captured.

use std::time::Duration;

use anyhow::{anyhow, Context, Result};
use hips::camera::CameraModel;
use hips::dataset::{DatasetWriter, Phase, SampleRecord};
use hips::estimate::{static_fit, FitOptions, FitResult, OnlineEstimator, Sample, WeightPolicy};
use hips::hardware::Arm;
use hips::target::triangulate_pixel;
use hips::uncertainty::predict_target_uncertainty;
use indicatif::ProgressBar;
use mock_hw::render::RayModel;
use mock_hw::study::run::{study_ik, study_preplan};
use mock_hw::study::{FiducialSensor, StereoPx, StudyArm, StudySetup};
use nalgebra::{Vector2, Vector3};

/// Time allowed for one simulated move.
const MOVE_TIMEOUT: Duration = Duration::from_secs(60);

/// What a run achieved.
#[derive(Debug, Clone)]
pub struct SessionResult {
    /// Terminal error of On-Line HIPS: truth tool position against the truth target (mm).
    pub final_error_mm: f64,
    /// Terminal error of the flight standard (nominal cameras, nominal arm) (mm).
    pub flight_standard_error_mm: f64,
    /// Terminal error of Static HIPS (mm).
    pub static_error_mm: f64,
    /// Static fit RMS residual, left and right (px).
    pub static_rms_px: [f64; 2],
    /// Last On-Line refit RMS residual, left and right (px).
    pub online_rms_px: [f64; 2],
    /// Preplan samples seen in both images.
    pub preplan_samples: usize,
    /// Preplan poses commanded.
    pub preplan_poses: usize,
    /// Transition samples seen in both images.
    pub transition_samples: usize,
    /// Predicted RSS standard deviation of the final target estimate (mm).
    pub predicted_sigma_mm: f64,
    /// The truth target (m, world).
    pub target_m: Vector3<f64>,
    /// The final On-Line estimate of the target (m, world).
    pub estimate_m: Vector3<f64>,
    /// Static HIPS models (left, right).
    pub static_models: [CameraModel; 2],
    /// On-Line HIPS models at the end of the approach (left, right).
    pub online_models: [CameraModel; 2],
}

/// The running session: hardware, set-up and the dataset being written.
pub struct Session<'a> {
    /// The set-up (nominal and truth arms and cameras).
    pub setup: &'a StudySetup,
    /// The simulated arm.
    pub arm: &'a mut StudyArm,
    /// The fiducial sensor.
    pub sensor: &'a mut dyn FiducialSensor,
    /// Where samples are recorded.
    pub writer: &'a mut DatasetWriter,
    /// Progress, one tick per sample.
    pub progress: &'a ProgressBar,
    index: usize,
}

fn px(v: &Vector2<f64>) -> [f64; 2] {
    [v.x, v.y]
}

impl<'a> Session<'a> {
    /// A session writing into `writer`.
    pub fn new(
        setup: &'a StudySetup,
        arm: &'a mut StudyArm,
        sensor: &'a mut dyn FiducialSensor,
        writer: &'a mut DatasetWriter,
        progress: &'a ProgressBar,
    ) -> Self {
        Self {
            setup,
            arm,
            sensor,
            writer,
            progress,
            index: 0,
        }
    }

    /// Move to `goal`, read back, observe, record; returns the nominal fiducial point and the
    /// pixels when seen in both images.
    fn sample(
        &mut self,
        phase: Phase,
        goal: &[f64],
        models: &[CameraModel; 2],
        note: String,
    ) -> Result<(Vector3<f64>, Option<StereoPx>)> {
        let reading = self.arm.move_to(goal, MOVE_TIMEOUT)?;
        let nominal_p = self.setup.nominal_arm.fk(&reading)?;
        let truth_p = self.arm.truth_fiducial_position()?;
        let predicted = match (models[0].pixel(&nominal_p), models[1].pixel(&nominal_p)) {
            (Some(l), Some(r)) => Some([l, r]),
            _ => None,
        };
        let seen = self.sensor.observe(&truth_p, predicted)?;
        let record = SampleRecord {
            index: self.index,
            phase,
            goal_rad: goal.to_vec(),
            joints_rad: reading,
            left_px: seen.map(|s| px(&s[0])),
            right_px: seen.map(|s| px(&s[1])),
            time_s: self.arm.clock().now().as_secs_f64(),
            note: if seen.is_none() {
                format!("{note}; fiducial not seen in both images")
            } else {
                note
            },
        };
        self.writer.write(&record)?;
        self.index += 1;
        self.progress.inc(1);
        Ok((nominal_p, seen))
    }

    /// Triangulate `cue` with `models`, IK with the nominal arm, move; the truth error (mm).
    fn place(
        &mut self,
        models: &[CameraModel; 2],
        cue: &StereoPx,
        target: &Vector3<f64>,
    ) -> Result<f64> {
        let t = triangulate_pixel([&models[0], &models[1]], cue)?;
        let q = study_ik(self.setup, &self.setup.nominal_arm, &t)?;
        self.arm.move_to(&q, MOVE_TIMEOUT)?;
        Ok((self.arm.truth_tool_position()? - target).norm() * 1000.0)
    }

    /// Run the whole method to `target` (m, world), whose cue pixels `cue` are what a person
    /// clicking the target in both images would give.
    pub fn run(
        &mut self,
        target: &Vector3<f64>,
        cue: &StereoPx,
        preplan_candidates: usize,
        fit_options: &FitOptions,
        policy: WeightPolicy,
    ) -> Result<SessionResult> {
        let setup = self.setup;
        let flight_standard_error_mm = self
            .place(&setup.nominal_cameras, cue, target)
            .context("flight standard placement")?;

        let preplan = study_preplan(setup, preplan_candidates)?;
        let mut samples: [Vec<Sample>; 2] = [Vec::new(), Vec::new()];
        for (k, q) in preplan.iter().enumerate() {
            let (p, seen) = self.sample(
                Phase::Preplan,
                q,
                &setup.nominal_cameras,
                format!("preplan {k}"),
            )?;
            if let Some(s) = seen {
                samples[0].push(Sample::new(p, s[0]));
                samples[1].push(Sample::new(p, s[1]));
            }
        }
        let fit = |k: usize| -> Result<FitResult> {
            static_fit(&samples[k], Some(&setup.nominal_cameras[k]), fit_options)
                .with_context(|| format!("static fit of camera {k} ({} samples)", samples[k].len()))
        };
        let fits = [fit(0)?, fit(1)?];
        let static_models = [fits[0].model.clone(), fits[1].model.clone()];
        let static_error_mm = self
            .place(&static_models, cue, target)
            .context("Static HIPS placement")?;

        let mut est = [
            OnlineEstimator::new(
                samples[0].clone(),
                static_models[0].clone(),
                policy,
                fit_options.clone(),
            )?,
            OnlineEstimator::new(
                samples[1].clone(),
                static_models[1].clone(),
                policy,
                fit_options.clone(),
            )?,
        ];
        let models = |e: &[OnlineEstimator; 2]| [e[0].model().clone(), e[1].model().clone()];
        let offset = setup.approach_offset();
        let t0 = triangulate_pixel([&static_models[0], &static_models[1]], cue)?;
        let q0 = study_ik(setup, &setup.nominal_arm, &(t0 + offset))
            .context("approach start is out of reach")?;
        self.arm.move_to(&q0, MOVE_TIMEOUT)?;
        let m = setup.transition_steps;
        let mut transition_samples = 0;
        for j in 1..=m {
            let current = models(&est);
            let t = triangulate_pixel([&current[0], &current[1]], cue)?;
            let goal = t + offset * (1.0 - j as f64 / m as f64);
            let q = study_ik(setup, &setup.nominal_arm, &goal)?;
            let (p, seen) =
                self.sample(Phase::Transition, &q, &current, format!("approach {j}/{m}"))?;
            let Some(s) = seen else { continue };
            transition_samples += 1;
            for k in 0..2 {
                est[k].add(Sample::new(p, s[k]).with_weight(1.0))?;
                est[k].refit()?;
            }
        }
        let online_models = models(&est);
        let estimate_m = triangulate_pixel([&online_models[0], &online_models[1]], cue)?;
        let final_error_mm = self
            .place(&online_models, cue, target)
            .context("On-Line HIPS placement")?;
        let last = |k: usize| est[k].last_fit().unwrap_or(&fits[k]);
        let online_rms_px = [last(0).rms_px, last(1).rms_px];
        let predicted_sigma_mm =
            predict_target_uncertainty(&estimate_m, [last(0), last(1)], setup.sigma_px)
                .map(|u| u.precision_rss_mm)
                .map_err(|e| anyhow!("predicting the target precision: {e}"))?;
        Ok(SessionResult {
            final_error_mm,
            flight_standard_error_mm,
            static_error_mm,
            static_rms_px: [fits[0].rms_px, fits[1].rms_px],
            online_rms_px,
            preplan_samples: samples[0].len(),
            preplan_poses: preplan.len(),
            transition_samples,
            predicted_sigma_mm,
            target_m: *target,
            estimate_m,
            static_models,
            online_models,
        })
    }
}
