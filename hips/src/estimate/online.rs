//! On-Line HIPS (eq. 2): the preplan samples plus the transition samples gathered during the
//! approach, weighted by a [`WeightPolicy`], refitted warm-started from the current model.

use crate::camera::CameraModel;
use crate::error::{HipsError, Result};
use crate::estimate::sample::Sample;
use crate::estimate::static_fit::{static_fit, FitOptions, FitResult, Solver};
use crate::estimate::weights::WeightPolicy;

/// The On-Line HIPS estimator of one camera.
#[derive(Debug, Clone)]
pub struct OnlineEstimator {
    preplan: Vec<Sample>,
    transition: Vec<Sample>,
    policy: WeightPolicy,
    options: FitOptions,
    model: CameraModel,
    last: Option<FitResult>,
}

impl OnlineEstimator {
    /// Start from the preplan samples and the current (Static HIPS) model.
    pub fn new(
        preplan: Vec<Sample>,
        model: CameraModel,
        policy: WeightPolicy,
        options: FitOptions,
    ) -> Result<Self> {
        policy.validate()?;
        for (i, s) in preplan.iter().enumerate() {
            s.validate(i)?;
        }
        Ok(Self {
            preplan,
            transition: Vec::new(),
            policy,
            options,
            model,
            last: None,
        })
    }

    /// Start from a finished static fit (its model and the samples it was fitted to).
    pub fn from_static(
        preplan: Vec<Sample>,
        fit: FitResult,
        policy: WeightPolicy,
        options: FitOptions,
    ) -> Result<Self> {
        let mut e = Self::new(preplan, fit.model.clone(), policy, options)?;
        e.last = Some(fit);
        Ok(e)
    }

    /// Add one transition sample (the newest). NaN/inf and negative weights are refused.
    pub fn add(&mut self, sample: Sample) -> Result<()> {
        sample
            .validate(self.preplan.len() + self.transition.len())
            .map_err(|e| match e {
                HipsError::NotFinite { what, value } => HipsError::NotFinite {
                    what: format!("transition {what}"),
                    value,
                },
                other => other,
            })?;
        self.transition.push(sample);
        Ok(())
    }

    /// The samples of eq. 2 with their effective weights (own weight × policy): preplan first,
    /// then the transition samples oldest first.
    pub fn weighted_samples(&self) -> Vec<Sample> {
        let m = self.transition.len();
        let wt = self.policy.transition_weights(m);
        self.preplan
            .iter()
            .map(|s| s.with_weight(s.weight * self.policy.preplan))
            .chain(
                self.transition
                    .iter()
                    .zip(wt)
                    .map(|(s, w)| s.with_weight(s.weight * w)),
            )
            .collect()
    }

    /// Refit eq. 2 warm-started from the current model; the model is replaced only when the
    /// fit succeeds.
    ///
    /// The solve uses [`Solver::NormalEquations`] (the start is next to the optimum); should
    /// that fail, the same fit is run with the solver of the options (by default the
    /// `levenberg-marquardt` crate) before an error is returned.
    pub fn refit(&mut self) -> Result<&FitResult> {
        let samples = self.weighted_samples();
        let warm = FitOptions {
            solver: Solver::NormalEquations,
            ..self.options.clone()
        };
        let fit = match static_fit(&samples, Some(&self.model), &warm) {
            Ok(fit) => fit,
            Err(_) if self.options.solver != Solver::NormalEquations => {
                static_fit(&samples, Some(&self.model), &self.options)?
            }
            Err(e) => return Err(e),
        };
        self.model = fit.model.clone();
        Ok(self.last.insert(fit))
    }

    /// The current model.
    pub fn model(&self) -> &CameraModel {
        &self.model
    }

    /// The last fit, if any.
    pub fn last_fit(&self) -> Option<&FitResult> {
        self.last.as_ref()
    }

    /// Number of preplan samples.
    pub fn preplan_len(&self) -> usize {
        self.preplan.len()
    }

    /// Number of transition samples added so far.
    pub fn transition_len(&self) -> usize {
        self.transition.len()
    }

    /// The transition samples (as added, own weights), oldest first.
    pub fn transition(&self) -> &[Sample] {
        &self.transition
    }

    /// The weight policy.
    pub fn policy(&self) -> &WeightPolicy {
        &self.policy
    }
}
