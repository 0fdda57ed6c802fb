//! Running the study: the preplan and the calibrations, then for every target the methods,
//! scored against the truth. Everything moves, observes and fits through the HIPS loop a rig
//! runs ([`crate::rig`]); the measurements come from its cameras and tracker: the oracle of
//! the protocol (truth projection + Gaussian noise) or rendered images and the AprilTag
//! tracker ([`crate::realistic`]).

use hips::hardware::FiducialTracker;
use serde::Serialize;

use crate::error::StudyError;
use crate::methods::{Calibrations, Method};
use crate::preplan::study_preplan;
use crate::rig::{StudyCameras, StudyLoop};
use crate::setup::StudySetup;
use crate::stats::ErrorStats;
use crate::targets::{paper_target_grid, reachable, truth_cues};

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
    /// Per transition sample seen, the newest sample's residual |observed − predicted| with
    /// the models refitted to it (px), left camera.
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

/// Run the study for one seed on `l`, the loop over the simulated hardware built from
/// `setup` ([`crate::rig::oracle_loop`], [`crate::realistic::realistic_loop`]): the preplan,
/// its Static fit and (for the methods that use it) its bundle fit, as `hips calibrate` does;
/// then per kept target each method from its calibration, the cameras' noise restarted from
/// [`noise_stream`] of (seed, target).
pub fn run_study<C: StudyCameras, T: FiducialTracker>(
    setup: &StudySetup,
    seed: u64,
    l: &mut StudyLoop<C, T>,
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
        if !reachable(setup, t) {
            unreachable.push(i);
        } else {
            match truth_cues(setup, t) {
                Some(cue_px) => targets.push((i, *t, cue_px)),
                None => not_visible.push(i),
            }
        }
    }

    // The calibration: preplan, Static fit, bundle fit.
    let preplan = study_preplan(setup, options.preplan_candidates)?;
    let observations = l.run_preplan(&preplan)?;
    let observed = observations
        .iter()
        .filter(|o| o.pixels.iter().all(Option::is_some))
        .count();
    let fits = l.static_fit()?;
    let static_models = [fits[0].model.clone(), fits[1].model.clone()];
    let bundle = if options.methods.iter().any(Method::uses_bundle) {
        l.bundle_fit()?;
        Calibrations::bundle_of(l)
    } else {
        None
    };
    let calibrations = Calibrations {
        nominal: setup.nominal_cameras.clone(),
        static_models,
        bundle,
    };
    let preplan_summary = PreplanSummary {
        poses: preplan.len(),
        observed,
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
    for (grid_index, target, cue_px) in &targets {
        for (method, outcome) in options.methods.iter().zip(methods.iter_mut()) {
            l.cameras.reseed(noise_stream(seed, *grid_index));
            let run = method.run(l, &calibrations, cue_px);
            let (failure, missed, residuals) = match run {
                Ok(r) => (None, r.missed, r.residuals),
                Err(e) => (Some(e.to_string()), 0, None),
            };
            let tool = l.arm.truth_tool_position()?;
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
            .map(|(i, t, _)| StudyTarget {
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

#[cfg(test)]
#[path = "run_tests.rs"]
mod tests;
