//! Running the HIPS method on an opened rig through [`RigLoop`], recording every sample as it
//! is captured: the dataset observer shared by `hips calibrate` and `hips demo`, and the demo's
//! whole run on a mock rig (flight standard, the calibration, Static HIPS and On-Line HIPS to
//! one or more targets by the code of `hips calibrate` and `hips move`, each placement scored
//! against the simulator's truth).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::{anyhow, Context, Result};
use hips::camera::CameraModel;
use hips::dataset::{DatasetWriter, Phase, SampleRecord};
use hips::estimate::{EstimatorKind, FitResult};
use hips::hardware::Arm;
use hips::hips_loop::{ApproachReport, EventKind, ObservationEvent, Observer};
use hips::planner::{take_up_waypoint, Kinematics};
use hips::target::Target;
use hips::target_move::{execute_target_move, plan_target_move, MoveMode, MoveReport};
use indicatif::ProgressBar;
use nalgebra::{Vector2, Vector3};

use hips_bin::record::Recorder;

use super::demo_targets::CuedTarget;
use super::fit_report::SIDES;
use super::hardware::{MockTruth, RigLoop};

/// Shared state of a recording observer, read by the command after the loop returns.
#[derive(Debug, Clone, Default)]
pub struct RecordState {
    /// Set by Ctrl-C (or `stop_after`): the observer stops the loop after recording.
    pub interrupted: Arc<AtomicBool>,
    /// Preplan poses recorded so far (the next pose index).
    pub preplan_recorded: Arc<AtomicUsize>,
}

/// An observer that appends each observation to `writer` (flushed) and ticks `progress`:
/// preplan records carry their pose index; transition records continue the numbering after
/// the records already in the file. After `stop_after` new records, or when
/// `state.interrupted` is set, it records the observation and then stops the loop.
pub fn recording_observer(
    mut writer: DatasetWriter,
    progress: ProgressBar,
    state: RecordState,
    stop_after: Option<usize>,
) -> Observer {
    let started = Instant::now();
    let mut new_records = 0usize;
    Box::new(move |e| {
        let o = e.observation;
        let (index, phase, note) = match e.kind {
            EventKind::Preplan { index } => (index, Phase::Preplan, format!("preplan {index}")),
            EventKind::Transition { step } => (
                writer.len(),
                Phase::Transition,
                format!("approach step {step}"),
            ),
        };
        let mut notes = vec![note];
        notes.extend(
            o.misses
                .iter()
                .zip(SIDES)
                .filter_map(|(m, s)| m.as_ref().map(|m| format!("{s}: {m}"))),
        );
        let px = |p: Option<Vector2<f64>>| p.map(|p| [p.x, p.y]);
        let corners = SampleRecord::corners_of(o);
        writer.write(&SampleRecord {
            index,
            phase,
            goal_rad: e.goal_rad.to_vec(),
            joints_rad: o.joints.clone(),
            left_px: px(o.pixels[0]),
            right_px: px(o.pixels[1]),
            time_s: started.elapsed().as_secs_f64(),
            note: notes.join("; "),
            focus: e.focus,
            left_corners_px: corners[0],
            right_corners_px: corners[1],
        })?;
        if let EventKind::Preplan { index } = e.kind {
            state.preplan_recorded.store(index + 1, Ordering::SeqCst);
        }
        progress.inc(1);
        new_records += 1;
        if stop_after.is_some_and(|n| new_records >= n) {
            state.interrupted.store(true, Ordering::SeqCst);
        }
        if state.interrupted.load(Ordering::SeqCst) || super::signals::interrupted() {
            return Err("interrupted".into());
        }
        Ok(())
    })
}

/// What a demo run achieved.
#[derive(Debug, Clone)]
pub struct SessionResult {
    /// Terminal error of On-Line HIPS: truth tool position against the truth target (mm).
    pub final_error_mm: f64,
    /// Terminal error of the flight standard (nominal cameras, nominal arm) (mm).
    pub flight_standard_error_mm: f64,
    /// Terminal error of Static HIPS (mm).
    pub static_error_mm: f64,
    /// RMS residual of the calibration fit the Static placement used (the bundle fit's, else
    /// the eq. 1 fit's), left and right (px).
    pub static_rms_px: [f64; 2],
    /// Predicted RSS standard deviation of the Static placement's target (mm).
    pub static_predicted_sigma_mm: f64,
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
    /// RMS length of (fiducial pixel − truth projection of the truth fiducial) over the
    /// preplan and transition samples, left and right (px): how well the tracker found the
    /// fiducial, which only a simulated rig can tell. NaN without samples.
    pub fiducial_error_rms_px: [f64; 2],
}

/// Wraps `inner` so that every sample's pixel is also scored against the truth projection of
/// the truth fiducial; the squared errors go to `sq_errors` (px², per camera).
fn scoring_observer(
    truth: MockTruth,
    sq_errors: Arc<Mutex<[Vec<f64>; 2]>>,
    mut inner: Observer,
) -> Observer {
    Box::new(move |event: &ObservationEvent<'_>| {
        if let Ok(p) = truth.fiducial_position() {
            let mut e = sq_errors
                .lock()
                .unwrap_or_else(|poisoned| poisoned.into_inner());
            for k in 0..2 {
                if let (Some(q), Ok(t)) =
                    (event.observation.pixels[k], truth.cameras[k].project(&p))
                {
                    e[k].push((q - t).norm_squared());
                }
            }
        }
        inner(event)
    })
}

/// Back to `home` (rad) by the planner's moves. A table-top arm goes through its start pose
/// between placements: a straight joint path from a far pose (the preplan's last) to the target
/// can dip below the table, which the guard refuses.
pub fn go_home(l: &mut RigLoop, home: &[f64]) -> Result<()> {
    let current = l.arm.read_joints()?;
    let lower = l.kinematics.lower_limits_rad();
    for step in l.settings.planner.moves(&current, home, lower.as_deref())? {
        l.arm
            .move_to(&step, l.settings.move_timeout)
            .context("moving back to the start pose")?;
    }
    Ok(())
}

/// Place the tool on `target` the way `hips move --static` does ([`plan_target_move`] and
/// [`execute_target_move`] in [`MoveMode::Static`]): triangulate the cue with the loop's present
/// models, solve the IK of its active kinematics (corrected after a bundle fit, else nominal),
/// move there subdivided; through `home` first when given. Returns the truth tool error against
/// `target` (mm) and the move's report.
pub fn place(
    l: &mut RigLoop,
    truth: &MockTruth,
    cue: &[Vector2<f64>; 2],
    target: &Vector3<f64>,
    home: Option<&[f64]>,
) -> Result<(f64, MoveReport)> {
    if let Some(h) = home {
        go_home(l, h)?;
    }
    let target_px = Target::Image(*cue);
    let plan = plan_target_move(l, &target_px, MoveMode::Static)?;
    let t = plan.target.point;
    // The cue is the truth projection: no pixel noise on the target itself.
    let report = execute_target_move(l, &target_px, plan, 0.0).with_context(|| {
        format!(
            "moving to the target triangulated at ({:.4}, {:.4}, {:.4}) m",
            t.x, t.y, t.z
        )
    })?;
    Ok(((truth.tool_position()? - target).norm() * 1000.0, report))
}

/// The demo on a mock rig, with one or more targets from one calibration, each step by the
/// code a rig runs: the flight standard placement on each target (`(target m, cue pixels)`;
/// nominal models and IK), then what `hips calibrate` does once (the preplan, the eq. 1 fit,
/// the bundle fit and its corrected chain), then for each target in turn what `hips move
/// --static` and `hips move` do from that calibration (the Static placement with the
/// calibration's models and corrected IK, the On-Line approach with the rig's estimator; each
/// starts from the calibration, not from the approach before). Every preplan and transition
/// observation goes to `observer` as it is made; with `recorder`, the fitted models, the
/// corrected chain and the approaches' steps go to the recording. The cue pixels of a target are
/// what a person clicking it in both images would give. With `home` (a chain arm's start pose,
/// rad) every placement goes through it. One [`SessionResult`] per target; the preplan's
/// figures are the same in all.
pub fn run_demo(
    l: &mut RigLoop,
    truth: &MockTruth,
    poses: &[Vec<f64>],
    targets: &[CuedTarget],
    home: Option<&[f64]>,
    observer: Observer,
    recorder: Option<&Recorder>,
) -> Result<Vec<SessionResult>> {
    if l.models().is_none() {
        return Err(anyhow!("the loop has no nominal camera models"));
    }
    let mut flight_standard_mm = Vec::with_capacity(targets.len());
    for (k, (target, cue)) in targets.iter().enumerate() {
        // No fit yet: the nominal models and the nominal IK.
        flight_standard_mm.push(
            place(l, truth, cue, target, home)
                .with_context(|| format!("flight standard placement (target {k})"))?
                .0,
        );
        tracing::info!(
            "target {k}: flight standard {:.2} mm",
            flight_standard_mm[k]
        );
    }

    let sq_errors = Arc::new(Mutex::new([Vec::new(), Vec::new()]));
    let observer = match recorder {
        Some(r) => r.observer(observer),
        None => observer,
    };
    l.set_observer(scoring_observer(truth.clone(), sq_errors.clone(), observer));
    let preplan = l.run_preplan(poses).context("the preplan")?;
    let preplan_scored = {
        let e = sq_errors
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        [e[0].len(), e[1].len()]
    };
    let fits = l.static_fit().context("the Static fit")?;
    let static_rms_px = rig_calibration_fit(l, &fits, recorder);
    let static_models = l
        .models()
        .cloned()
        .ok_or_else(|| anyhow!("no models after the calibration"))?;
    if let Some(r) = recorder {
        r.camera_models(&static_models);
    }
    if let Some(h) = home {
        retrace_preplan(l, poses, h)?;
    }
    let preplan_samples = preplan
        .iter()
        .filter(|o| o.pixels.iter().all(Option::is_some))
        .count();

    let mut results = Vec::with_capacity(targets.len());
    for (k, ((target, cue), flight_standard_error_mm)) in
        targets.iter().zip(flight_standard_mm).enumerate()
    {
        // Each target from the calibration, as a `hips move` after `hips calibrate`: not from
        // the models and corrections the approach before refitted.
        l.restore_calibration();
        let (static_error_mm, static_move) = place(l, truth, cue, target, home)
            .with_context(|| format!("Static HIPS placement (target {k})"))?;
        tracing::info!("target {k}: Static HIPS {static_error_mm:.2} mm");
        let before = {
            let e = sq_errors
                .lock()
                .unwrap_or_else(|poisoned| poisoned.into_inner());
            [e[0].len(), e[1].len()]
        };
        let (final_error_mm, report) = online_placement(l, truth, cue, target, recorder)
            .with_context(|| format!("the On-Line approach (target {k})"))?;
        let online_models = l
            .models()
            .cloned()
            .ok_or_else(|| anyhow!("no models after the approach"))?;
        let last_rms = |c: usize| {
            report
                .steps
                .iter()
                .rev()
                .find_map(|s| s.rms_px[c])
                .unwrap_or(static_rms_px[c])
        };
        // Over the preplan and this target's approach.
        let fiducial_error_rms_px = {
            let e = sq_errors
                .lock()
                .unwrap_or_else(|poisoned| poisoned.into_inner());
            let rms = |c: usize| {
                let v: Vec<f64> = e[c][..preplan_scored[c]]
                    .iter()
                    .chain(&e[c][before[c]..])
                    .copied()
                    .collect();
                (v.iter().sum::<f64>() / v.len() as f64).sqrt()
            };
            [rms(0), rms(1)]
        };
        results.push(SessionResult {
            fiducial_error_rms_px,
            final_error_mm,
            flight_standard_error_mm,
            static_error_mm,
            static_rms_px,
            static_predicted_sigma_mm: static_move
                .predicted
                .as_ref()
                .map_or(f64::NAN, |p| p.precision_rss_mm),
            online_rms_px: [last_rms(0), last_rms(1)],
            preplan_samples,
            preplan_poses: poses.len(),
            transition_samples: report
                .steps
                .iter()
                .filter(|s| s.sampled.iter().all(|x| *x))
                .count(),
            predicted_sigma_mm: report
                .predicted
                .as_ref()
                .map_or(f64::NAN, |p| p.precision_rss_mm),
            target_m: *target,
            estimate_m: report.target.point,
            static_models: static_models.clone(),
            online_models,
        });
    }
    l.clear_observer();
    Ok(results)
}

/// What `hips calibrate` fits after the Static fit `fits` (eq. 1): with the bundle estimator
/// the bundle fit of both cameras and the arm's kinematic corrections, whose corrected chain
/// `hips move --models DIR` computes with (its Static moves and its On-Line start; on the
/// recording with `recorder`). With the camera estimator, or a bundle fit that fails, Static
/// stays eq. 1 with the nominal IK, as `hips move` without a `kinematics.urdf`. Returns the
/// RMS residual of the fit Static uses, left and right (px).
pub fn rig_calibration_fit(
    l: &mut RigLoop,
    fits: &[FitResult; 2],
    recorder: Option<&Recorder>,
) -> [f64; 2] {
    let bundle = match l.settings.estimator {
        EstimatorKind::Bundle => Some(l.bundle_fit()),
        EstimatorKind::Camera => None,
    };
    match bundle {
        None => [fits[0].rms_px, fits[1].rms_px],
        Some(Ok(b)) => {
            if let Some(r) = recorder {
                r.set_chain(hips_bin::record::CORRECTED, &b.chain);
            }
            b.rms_px
        }
        Some(Err(e)) => {
            tracing::warn!("bundle fit: {e}; Static HIPS uses the eq. 1 models and nominal IK");
            [fits[0].rms_px, fits[1].rms_px]
        }
    }
}

/// Back from the end of the preplan `poses` (rad) to `home` (rad) the way the preplan came
/// (each of its legs was checked inside the box, each through its backlash take-up
/// waypoint), so that the placements after a calibration start from there.
pub fn retrace_preplan(l: &mut RigLoop, poses: &[Vec<f64>], home: &[f64]) -> Result<()> {
    let takeup = l.settings.planner.backlash_takeup_rad;
    let lower = l.kinematics.lower_limits_rad();
    for k in (0..poses.len()).rev() {
        // Leg k−1 → k went through its take-up waypoint: come back the same way.
        let (from, to) = match k.checked_sub(1) {
            Some(j) => (&poses[j][..], &poses[k]),
            None => (home, &poses[k]),
        };
        let back = take_up_waypoint(from, to, takeup, lower.as_deref())
            .into_iter()
            .chain([from.to_vec()]);
        for q in back {
            l.arm
                .move_to(&q, l.settings.move_timeout)
                .with_context(|| format!("retracing the preplan to its start (pose {k})"))?;
        }
    }
    Ok(())
}

/// On-Line HIPS to the target cued at `cue` (pixels, left and right) the way `hips move`
/// does: the approach with the loop's estimator ([`hips::hips_loop::LoopSettings::estimator`],
/// started from the calibration), each step on the recording with `recorder`. Returns the
/// truth tool error against `target` (m, world) at the end (mm) and the approach's report.
pub fn online_placement(
    l: &mut RigLoop,
    truth: &MockTruth,
    cue: &[Vector2<f64>; 2],
    target: &Vector3<f64>,
    recorder: Option<&Recorder>,
) -> Result<(f64, ApproachReport)> {
    let report = hips_bin::record::estimator::approach(l, &Target::Image(*cue), recorder)?;
    if let Some(r) = recorder {
        // The models and kinematics of each refit are on the recording already.
        r.approach(&report.steps);
    }
    Ok(((truth.tool_position()? - target).norm() * 1000.0, report))
}
