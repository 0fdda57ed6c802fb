//! The approaches of the methods: placing the tool from triangulated targets, and the 20-step
//! On-Line approach, with the paper's camera refits (eq. 2) or with the bundle fit.

use hips::camera::CameraModel;
use hips::estimate::{
    BundleEstimator, Estimator, FitOptions, LocalCorrection, OnlineEstimator, Sample, WeightPolicy,
};
use hips::hips_loop::Observation;
use hips::target::triangulate_pixel;
use nalgebra::Vector3;

use crate::error::StudyError;
use crate::nominal::{NominalArm, StudyIk};
use crate::run::{
    move_arm, sample_at, study_ik, FiducialSensor, Sampled, StereoPx, StudyArm, StudyBundle,
};
use crate::setup::StudySetup;
use mock_hw::render::RayModel;

/// What a method needs besides the hardware.
pub struct MethodContext<'a> {
    /// The set-up.
    pub setup: &'a StudySetup,
    /// Static HIPS models (left, right).
    pub static_models: &'a [CameraModel; 2],
    /// Preplan samples per camera (nominal FK point, observed pixel), unit weights.
    pub preplan_samples: &'a [Vec<Sample>; 2],
    /// The same preplan data as stereo observations (joints read back, both pixels).
    pub preplan_observations: &'a [Observation],
    /// The bundle fit of the preplan, when a method needs it.
    pub bundle: Option<&'a StudyBundle>,
    /// The target's cue pixels (noise-free truth projection).
    pub cue_px: &'a StereoPx,
}

/// What a method run returns besides the final arm position.
pub struct MethodRun {
    /// Transition samples the sensor missed.
    pub missed: usize,
    /// Newest-sample residuals per camera (px), for methods with a transition.
    pub residuals: Option<[Vec<f64>; 2]>,
}

impl MethodContext<'_> {
    /// Triangulate the target with `models`, solve the nominal IK, command it.
    pub fn place(
        &self,
        models: &[CameraModel; 2],
        arm: &mut StudyArm,
    ) -> Result<Vector3<f64>, StudyError> {
        self.place_with(models, &self.setup.nominal_arm, arm)
    }

    /// Triangulate the target with `models`, solve the IK of `kinematics`, command it.
    pub fn place_with(
        &self,
        models: &[CameraModel; 2],
        kinematics: &NominalArm,
        arm: &mut StudyArm,
    ) -> Result<Vector3<f64>, StudyError> {
        let t = triangulate_pixel([&models[0], &models[1]], self.cue_px)?;
        let q = study_ik(self.setup, kinematics, &t)?;
        move_arm(self.setup, arm, &q)?;
        Ok(t)
    }

    /// On-Line HIPS with the bundle estimator the rigs run (`hips::estimate::BundleEstimator`,
    /// the default of `hips move`): starts from the preplan's bundle (corrected chain + both
    /// models); at each of the 20 steps triangulates with the current models, solves the
    /// corrected chain's IK, samples, and refits the bundle warm-started (kinematic
    /// corrections and both cameras, every sample weighted 1) on preplan + transition
    /// observations, its models shifted by the `local` camera correction; ends by placing the
    /// tool with the corrected chain.
    pub fn online_bundle(
        &self,
        arm: &mut StudyArm,
        sensor: &mut dyn FiducialSensor,
        local: LocalCorrection,
    ) -> Result<MethodRun, StudyError> {
        let setup = self.setup;
        let Some(start) = self.bundle else {
            return Err(StudyError::Config(
                "online bundle without a preplan bundle fit".into(),
            ));
        };
        let nominal = StudyIk {
            arm: setup.nominal_arm.clone(),
            tool_pitch_rad: setup.tool_pitch_rad,
        };
        let mut est = BundleEstimator::from_fit(
            nominal,
            self.preplan_observations.to_vec(),
            start.fit.clone(),
            start.options.clone(),
        )?
        .with_local_correction(local);
        let offset = setup.approach_offset();
        let models = |e: &BundleEstimator<StudyIk>| e.models().clone();
        let t0 = triangulate_pixel([&start.models[0], &start.models[1]], self.cue_px)?;
        let q0 = study_ik(setup, &est.kinematics().arm, &(t0 + offset))?;
        move_arm(setup, arm, &q0)?;
        let m = setup.transition_steps;
        let mut residuals = [Vec::with_capacity(m), Vec::with_capacity(m)];
        let mut missed = 0;
        for j in 1..=m {
            let current = models(&est);
            let t = triangulate_pixel([&current[0], &current[1]], self.cue_px)?;
            let goal = t + offset * (1.0 - j as f64 / m as f64);
            let q = study_ik(setup, &est.kinematics().arm, &goal)?;
            let kin = est.kinematics().arm.clone();
            let s = sample_at(setup, &kin, arm, &mut SensorRef(sensor), &current, &q)?;
            let Some(px) = s.seen else {
                missed += 1;
                continue;
            };
            for k in 0..2 {
                if let Some(pred) = current[k].pixel(&s.point) {
                    residuals[k].push((px[k] - pred).norm());
                }
            }
            est.add(&Observation::stereo(s.reading, px[0], px[1]))?;
            est.refit()?;
        }
        let kin = est.kinematics().arm.clone();
        self.place_with(&models(&est), &kin, arm)?;
        Ok(MethodRun {
            missed,
            residuals: Some(residuals),
        })
    }

    /// The On-Line HIPS approach with `policy` weights and refits by `fit_options`, from the
    /// static models; ends by placing the tool.
    pub fn online(
        &self,
        arm: &mut StudyArm,
        sensor: &mut dyn FiducialSensor,
        policy: WeightPolicy,
        fit_options: &FitOptions,
    ) -> Result<MethodRun, StudyError> {
        let setup = self.setup;
        let mut est = [
            OnlineEstimator::new(
                self.preplan_samples[0].clone(),
                self.static_models[0].clone(),
                policy,
                fit_options.clone(),
            )?,
            OnlineEstimator::new(
                self.preplan_samples[1].clone(),
                self.static_models[1].clone(),
                policy,
                fit_options.clone(),
            )?,
        ];
        let models = |e: &[OnlineEstimator; 2]| [e[0].model().clone(), e[1].model().clone()];
        let offset = setup.approach_offset();
        let t0 = triangulate_pixel(
            [&self.static_models[0], &self.static_models[1]],
            self.cue_px,
        )?;
        let q0 = study_ik(setup, &setup.nominal_arm, &(t0 + offset))?;
        move_arm(setup, arm, &q0)?;
        let m = setup.transition_steps;
        let mut residuals = [Vec::with_capacity(m), Vec::with_capacity(m)];
        let mut missed = 0;
        for j in 1..=m {
            let current = models(&est);
            let t = triangulate_pixel([&current[0], &current[1]], self.cue_px)?;
            let goal = t + offset * (1.0 - j as f64 / m as f64);
            let q = study_ik(setup, &setup.nominal_arm, &goal)?;
            let Sampled { point: p, seen, .. } = sample_at(
                setup,
                &setup.nominal_arm,
                arm,
                &mut SensorRef(sensor),
                &current,
                &q,
            )?;
            let Some(px) = seen else {
                missed += 1;
                continue;
            };
            for k in 0..2 {
                if let Some(pred) = current[k].pixel(&p) {
                    residuals[k].push((px[k] - pred).norm());
                }
                est[k].add(Sample::new(p, px[k]).with_weight(1.0))?;
                est[k].refit()?;
            }
        }
        self.place(&models(&est), arm)?;
        Ok(MethodRun {
            missed,
            residuals: Some(residuals),
        })
    }
}

/// Lets a `&mut dyn FiducialSensor` be passed where a generic sensor is expected.
struct SensorRef<'a>(&'a mut dyn FiducialSensor);

impl FiducialSensor for SensorRef<'_> {
    fn observe(
        &mut self,
        truth_fiducial_m: &Vector3<f64>,
        predicted_px: Option<StereoPx>,
    ) -> Result<Option<StereoPx>, StudyError> {
        self.0.observe(truth_fiducial_m, predicted_px)
    }

    fn reseed(&mut self, stream: u64) {
        self.0.reseed(stream);
    }
}
