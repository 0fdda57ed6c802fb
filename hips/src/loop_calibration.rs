//! The HIPS loop's calibration: the models and kinematics it computes with, those an approach
//! starts from, and the fits of the preplan. Part of [`crate::hips_loop::HipsLoop`].

use super::*;

impl<A: Arm, C: StereoCamera, T: FiducialTracker, K: Kinematics> HipsLoop<A, C, T, K> {
    /// Nominal models `[left, right]`: used to predict the fiducial and to start the fit.
    pub fn with_nominal_models(mut self, models: [CameraModel; 2]) -> Self {
        self.models = Some(models.clone());
        self.calibrated.0 = Some(models.clone());
        self.nominal = Some(models);
        self
    }

    /// The current models `[left, right]` (fitted, else nominal).
    pub fn models(&self) -> Option<&[CameraModel; 2]> {
        self.models.as_ref()
    }

    /// Compute with corrected kinematics (e.g. a calibration's `kinematics.urdf`) instead of
    /// the nominal ones: FK of the samples, IK of moves, the bundle's start stays nominal.
    pub fn with_corrected_kinematics(mut self, kinematics: K) -> Self
    where
        K: Clone,
    {
        self.calibrated.1 = Some(kinematics.clone());
        self.corrected = Some(kinematics);
        self
    }

    /// Back to the calibration: the models and kinematics of the last fit ([`Self::static_fit`]
    /// or [`Self::bundle_fit`]) or of [`Self::with_nominal_models`] /
    /// [`Self::with_corrected_kinematics`], undoing what approaches since have refitted. The
    /// next move to a target then starts from the calibration as `hips move` does, not from the
    /// last approach's models.
    pub fn restore_calibration(&mut self)
    where
        K: Clone,
    {
        self.models = self.calibrated.0.clone();
        self.corrected = self.calibrated.1.clone();
    }

    /// Take `models` and `corrected` kinematics (`None`: the nominal ones) as the calibration
    /// and start from it now, as after a fit: e.g. the study placing one target with the
    /// nominal models, the Static models and the bundle's in turn, from one preplan. The fits
    /// and the bundle of the preplan stay (the estimators start from them).
    pub fn set_calibration(&mut self, models: [CameraModel; 2], corrected: Option<K>)
    where
        K: Clone,
    {
        self.calibrated = (Some(models), corrected);
        self.restore_calibration();
    }

    /// The kinematics moves and samples use: the corrected ones when set (by
    /// [`HipsLoop::bundle_fit`] or [`HipsLoop::with_corrected_kinematics`]), else the nominal.
    pub fn active_kinematics(&self) -> &K {
        self.corrected.as_ref().unwrap_or(&self.kinematics)
    }

    /// The corrected kinematics, if any.
    pub fn corrected_kinematics(&self) -> Option<&K> {
        self.corrected.as_ref()
    }

    /// The bundle fit of the preplan, after [`HipsLoop::bundle_fit`].
    pub fn bundle(&self) -> Option<&BundleResult> {
        self.bundle.as_ref()
    }

    /// The fits a Static move predicts its precision from: the bundle's camera parts after
    /// [`HipsLoop::bundle_fit`], else the static fits.
    pub fn calibration_fits(&self) -> Option<[&FitResult; 2]> {
        match (&self.bundle, &self.fits) {
            (Some(b), _) => Some([&b.fits[0], &b.fits[1]]),
            (None, Some(f)) => Some([&f[0], &f[1]]),
            _ => None,
        }
    }

    /// The static fits, after [`HipsLoop::static_fit`].
    pub fn fits(&self) -> Option<&[FitResult; 2]> {
        self.fits.as_ref()
    }

    /// The preplan observations so far.
    pub fn preplan(&self) -> &[Observation] {
        &self.preplan
    }
}
