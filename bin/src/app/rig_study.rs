//! The study (`paper-study.md`, issue 9) on a mock rig (`hips sim-study --rig RIG`): the
//! study's five methods, each a configuration of the rig's own [`RigLoop`] — the HIPS loop,
//! estimators, preplan and safety guard a real rig runs — scored against the simulator's truth,
//! as the paper study scores its arm.
//!
//! One seed is one mock rig with its `[mock] seed` replaced by the study's: what the rig file
//! draws from that seed is drawn anew (a chain arm's link-origin error directions, the arm's
//! rest noise, the oracle's pixel noise or the rendered images' noise); what it states as values
//! (joint-zero errors, camera drift, backlash) stays the rig's. Per seed, in this order:
//!
//! 1. `standard`: each target placed with the nominal cameras and the nominal IK (the demo's
//!    flight standard, before any calibration);
//! 2. one preplan and its Static fit (eq. 1), back to the start pose;
//! 3. `static_paper` and `online_paper`: the camera estimator (eq. 1 models, nominal IK) with
//!    the paper's transition weights W_j = j (`linear`): per target the Static placement, then
//!    the On-Line approach (eq. 2), each from the calibration;
//! 4. what `hips calibrate` fits with the rig's `[hips] estimator` (with `bundle`: cameras and
//!    kinematic corrections), then `static` and `online`: per target what `hips move --static`
//!    and `hips move` do from that calibration, with the rig's estimator and weight policy.
//!
//! Each method is the paper study's own definition, [`hips_study::Method::run`] (a calibration
//! set on the loop, then `hips::target_move`'s Static placement or `HipsLoop::approach`), here
//! on the rig's loop: `static` / `online` are `Method::Static` / `Method::Online` with the bundle
//! estimator, `static_paper` / the rig's weights with the camera estimator. Every method places
//! the same targets (the demo's work-volume grid, [`chosen_targets`]) from the same preplan,
//! each from its calibration. A placement that fails is scored where the tool ended up and
//! listed with its reason. Errors are the truth tool point's distance to the truth target (mm).

use anyhow::{bail, Context, Result};
use hips::estimate::EstimatorKind;
use hips_study::run::{PreplanSummary, StudyTarget};
use hips_study::{Calibrations, ErrorStats, Method, MethodOutcome, StudyReport};
use nalgebra::Vector3;

use super::demo_targets::{chosen_targets, is_paper_arm, start_pose_rad, CuedTarget, TargetChoice};
use super::hardware::{open_rig, MockTruth, OpenOptions, RigLoop};
use super::plan::mock_preplan;
use super::session::{go_home, retrace_preplan, rig_calibration_fit};
use crate::rig::{ArmDriver, CameraDriver, LoadedRig};

/// How a rig study runs, beyond the rig file.
#[derive(Debug, Clone)]
pub struct RigStudyOptions {
    /// The targets (the demo's work-volume grid or, for the paper arm, the paper's grid).
    pub targets: TargetChoice,
    /// Use the oracle (truth projection + `[hips] pixel_sigma_px` noise) whatever the rig says.
    pub oracle: bool,
    /// Halton candidates of the preplan.
    pub candidates: usize,
}

/// The study's `variant` of a rig study: `rig:<rig name>`.
pub fn variant_name(loaded: &LoadedRig) -> String {
    format!("rig:{}", loaded.rig.name)
}

/// One method's errors as they come in.
#[derive(Debug, Default)]
struct Scores {
    errors_mm: Vec<f64>,
    failures: Vec<(usize, String)>,
    missed_samples: usize,
}

impl Scores {
    fn outcome(self, name: &str) -> MethodOutcome {
        MethodOutcome {
            name: name.into(),
            stats: ErrorStats::of(&self.errors_mm),
            errors_mm: self.errors_mm,
            failures: self.failures,
            missed_samples: self.missed_samples,
        }
    }

    /// Score a placement on `target` (m, world): its error, or on failure where the tool is
    /// now and why (candidate index `index`). A placement stopped by SIGINT/SIGTERM stops the
    /// study instead.
    fn add(
        &mut self,
        placed: Result<f64>,
        truth: &MockTruth,
        target: &Vector3<f64>,
        index: usize,
    ) -> Result<()> {
        match placed {
            Ok(e) => self.errors_mm.push(e),
            Err(e) if super::signals::interrupted() => return Err(e),
            Err(e) => {
                tracing::warn!("target {index}: {e:#}");
                self.failures.push((index, format!("{e:#}")));
                self.errors_mm
                    .push((truth.tool_position()? - target).norm() * 1000.0);
            }
        }
        Ok(())
    }
}

/// `method` ([`hips_study::Method::run`], the paper study's own definition) on the target cued
/// at `cue` from `calibrations`, through `home` first when given; the truth tool error (mm) and
/// the approach samples missed.
fn run_method(
    l: &mut RigLoop,
    truth: &MockTruth,
    method: &Method,
    calibrations: &Calibrations,
    (target, cue): &CuedTarget,
    home: Option<&[f64]>,
) -> Result<(f64, usize)> {
    if let Some(h) = home {
        go_home(l, h)?;
    }
    let run = method.run(l, calibrations, cue)?;
    Ok((
        (truth.tool_position()? - target).norm() * 1000.0,
        run.missed,
    ))
}

/// Per target, from `calibrations`: `placement` (a Static method), then `approach` (an
/// On-Line one).
fn static_then_online(
    l: &mut RigLoop,
    truth: &MockTruth,
    (placement, approach): (&Method, &Method),
    calibrations: &Calibrations,
    targets: &[CuedTarget],
    indices: &[usize],
    home: Option<&[f64]>,
) -> Result<(Scores, Scores)> {
    let (mut fixed, mut online) = (Scores::default(), Scores::default());
    for (cued, &i) in targets.iter().zip(indices) {
        let placed = run_method(l, truth, placement, calibrations, cued, home).map(|(e, _)| e);
        fixed.add(placed, truth, &cued.0, i)?;
        let approached = run_method(l, truth, approach, calibrations, cued, None).map(|(e, m)| {
            online.missed_samples += m;
            e
        });
        online.add(approached, truth, &cued.0, i)?;
    }
    Ok((fixed, online))
}

/// One seed of the study on the mock rig `loaded` (module docs).
pub fn run_rig_study(
    loaded: &LoadedRig,
    seed: u64,
    options: &RigStudyOptions,
) -> Result<StudyReport> {
    let mut loaded = loaded.clone();
    loaded.rig.mock.seed = seed;
    let rig = &loaded.rig;
    if rig.arm.driver != ArmDriver::Mock || rig.cameras.driver != CameraDriver::Mock {
        bail!(
            "rig '{}': the study scores against the simulator's truth; it needs arm.driver = \
             \"mock\" and cameras.driver = \"mock\"",
            rig.name
        );
    }
    let mut hw = open_rig(
        &loaded,
        &OpenOptions {
            force_oracle: options.oracle,
            port: None,
        },
    )?;
    let truth = hw
        .truth
        .clone()
        .context("a mock rig without simulator truth")?;
    let start = start_pose_rad(rig, hw.kinematics.chain.dof());
    let (indices, targets) = chosen_targets(rig, &hw.kinematics, &truth, &start, &options.targets)?;
    let poses = mock_preplan(rig, &mut hw, options.candidates)?;
    let (mut l, _) = hw.into_loop();
    // A chain arm goes through its start pose between placements (a straight joint path from
    // one far pose to the next can dip below the table, which the guard refuses).
    let home = (!is_paper_arm(rig)).then_some(start.as_slice());

    let nominal = l
        .models()
        .cloned()
        .context("a mock rig without nominal camera models")?;
    let mut calibrations = Calibrations {
        static_models: nominal.clone(),
        nominal,
        bundle: None,
    };
    let mut standard = Scores::default();
    for (cued, &i) in targets.iter().zip(&indices) {
        let placed = run_method(&mut l, &truth, &Method::Standard, &calibrations, cued, home)
            .map(|(e, _)| e);
        standard.add(placed, &truth, &cued.0, i)?;
    }

    let preplan = l.run_preplan(&poses).context("the preplan")?;
    let fits = l.static_fit().context("the Static fit")?;
    if let Some(h) = home {
        retrace_preplan(&mut l, &poses, h)?;
    }
    let observed = preplan
        .iter()
        .filter(|o| o.pixels.iter().all(Option::is_some))
        .count();
    calibrations.static_models = [fits[0].model.clone(), fits[1].model.clone()];

    // The paper's methods: eq. 1 and eq. 2 with W_j = j, the nominal IK.
    let (static_paper, online_paper) = static_then_online(
        &mut l,
        &truth,
        (&Method::StaticPaper, &Method::OnlinePaper),
        &calibrations,
        &targets,
        &indices,
        home,
    )
    .context("the paper's methods")?;

    // What the rig calibrates and moves with: with the bundle estimator the bundle fit's
    // models and corrected chain (a failed bundle fit leaves eq. 1, as `hips calibrate` does).
    rig_calibration_fit(&mut l, &fits, None);
    calibrations.bundle = Calibrations::bundle_of(&l);
    let rig_methods = match (l.settings.estimator, &calibrations.bundle) {
        (EstimatorKind::Bundle, Some(_)) => (Method::Static, Method::Online),
        _ => (
            Method::StaticPaper,
            Method::OnlineWeighted {
                transition: l.settings.policy.transition,
            },
        ),
    };
    let (fixed, online) = static_then_online(
        &mut l,
        &truth,
        (&rig_methods.0, &rig_methods.1),
        &calibrations,
        &targets,
        &indices,
        home,
    )
    .context("the rig's methods")?;

    // In the order of the paper study's table.
    let methods = vec![
        standard.outcome("standard"),
        fixed.outcome("static"),
        static_paper.outcome("static_paper"),
        online.outcome("online"),
        online_paper.outcome("online_paper"),
    ];
    Ok(StudyReport {
        variant: variant_name(&loaded),
        seed,
        targets: targets
            .iter()
            .zip(&indices)
            .map(|((t, _), &i)| StudyTarget {
                grid_index: i,
                position_m: [t.x, t.y, t.z],
            })
            .collect(),
        unreachable: Vec::new(),
        not_visible: Vec::new(),
        preplan: PreplanSummary {
            poses: poses.len(),
            observed,
            static_rms_px: [fits[0].rms_px, fits[1].rms_px],
        },
        methods,
        trace: None,
    })
}
