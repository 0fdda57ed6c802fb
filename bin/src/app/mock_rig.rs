//! The mock rig of a rig file: nominal paper arm and cameras, a truth arm and truth cameras
//! perturbed as the `[mock]` section says, and the sensor (rendered images + the AprilTag
//! tracker, or the oracle when `mock.oracle = true`).

use anyhow::{bail, Context, Result};
use mock_hw::study::cameras::drifted;
use mock_hw::study::paper_arm::NOMINAL_LENGTHS_M;
use mock_hw::study::{FiducialSensor, PaperArm, StudyArm, StudySetup, Variant};
use mock_hw::{OracleStereo, SimArm, SimClock};

use crate::rig::{ArmDriver, CameraDriver, LoadedRig, Rig};
use crate::study::realistic;

/// The built-in mock rig file (`rigs/mock.toml`).
pub const MOCK_RIG_TOML: &str = include_str!("../../../rigs/mock.toml");

/// The built-in mock rig, parsed and validated.
pub fn default_mock_rig() -> Result<LoadedRig> {
    let rig = crate::rig::parse(MOCK_RIG_TOML, "rigs/mock.toml (built in)")?;
    Ok(LoadedRig { rig, path: None })
}

/// The study set-up described by the rig's `[mock]` and `[hips]` sections.
pub fn setup_from_rig(rig: &Rig) -> Result<StudySetup> {
    if rig.arm.driver != ArmDriver::Mock || rig.cameras.driver != CameraDriver::Mock {
        bail!(
            "rig '{}': only the mock arm and cameras can be simulated (arm.driver and \
             cameras.driver must be \"mock\")",
            rig.name
        );
    }
    let m = &rig.mock;
    let variant = if m.oracle {
        Variant::Drift
    } else {
        Variant::Realistic
    };
    let mut setup = StudySetup::new(variant, m.seed).context("building the mock set-up")?;
    let mut truth = NOMINAL_LENGTHS_M;
    for (k, t) in truth.iter_mut().enumerate() {
        *t += m.link_error_mm.get(k).copied().unwrap_or(0.0) / 1000.0;
    }
    setup.truth_arm = PaperArm::new(truth).context("truth arm from mock.link_error_mm")?;
    let angle = m.camera_drift_deg.to_radians();
    let shift = m.camera_drift_mm / 1000.0;
    setup.truth_cameras = [
        drifted(&setup.nominal_cameras[0], angle, shift),
        drifted(&setup.nominal_cameras[1], angle, shift),
    ];
    let n = setup.arm.limits_rad.len();
    setup.arm.backlash_rad = (0..n)
        .map(|k| m.backlash_deg.get(k).copied().unwrap_or(0.0).to_radians())
        .collect();
    setup.arm.joint_offset_rad = (0..n)
        .map(|k| {
            m.joint_offset_error_deg
                .get(k)
                .copied()
                .unwrap_or(0.0)
                .to_radians()
        })
        .collect();
    setup.arm.counts_per_turn = (m.encoder_counts > 0).then_some(m.encoder_counts);
    setup.sigma_px = rig.hips.pixel_sigma_px;
    setup.preplan_poses = rig.hips.preplan_poses;
    setup.transition_steps = rig.hips.transition_steps;
    setup.approach_height_m = rig.hips.approach_distance_mm / 1000.0;
    Ok(setup)
}

/// The simulated arm and the sensor of `setup`: rendered images + AprilTag unless `oracle`.
pub fn build_hardware(
    setup: &StudySetup,
    seed: u64,
    oracle: bool,
) -> Result<(StudyArm, Box<dyn FiducialSensor>)> {
    if oracle {
        let arm = SimArm::new(setup.truth_arm.clone(), setup.arm.clone(), SimClock::new())?;
        let sensor = OracleStereo::new(setup.truth_cameras.clone(), setup.sigma_px, seed)?;
        Ok((arm, Box::new(sensor)))
    } else {
        let (arm, sensor) = realistic::realistic_rig(setup, seed)?;
        Ok((arm, Box::new(sensor)))
    }
}
