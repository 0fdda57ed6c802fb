//! `hips demo`: the whole method on the mock rig, no hardware and no arguments needed —
//! flight standard, preplan + Static HIPS, On-Line HIPS to one target (or `--targets N` from
//! one calibration); prints what it achieved and writes a run folder (models, dataset,
//! summary). Targets: [`crate::app::demo_targets`].

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args as ClapArgs;
use hips::camera::ModelFile;
use hips::dataset::DatasetWriter;
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;

use crate::app::demo_targets::{
    chosen_targets, demo_targets, is_paper_arm, start_pose_rad, TargetChoice,
};
use crate::app::fit_report::residual_plot;
use crate::app::hardware::{open_rig, OpenOptions, RigCameras};
use crate::app::mock_rig::rig_or_default;
use crate::app::plan::mock_preplan;
use crate::app::recording;
use crate::app::session::{recording_observer, run_demo, RecordState, SessionResult};
use crate::rig::{CameraDriver, LoadedRig};

/// Run the HIPS method end to end on the simulated rig.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Rig file (default: the built-in mock rig, rigs/mock.toml). Must use the mock drivers.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Serial port of the servo bus, overriding the rig's `arm.port` (e.g. the link of
    /// `hips mock-servo`).
    #[arg(long)]
    pub port: Option<PathBuf>,
    /// Run folder (default: runs/demo-<unix time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write the summary as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Target: index into the paper's 60-point grid, or for a chain arm into the 48-point grid
    /// over the rig's work volume (default: a reachable one near the middle). Several, comma
    /// separated (`--target 0,5,10`), run one after the other from one calibration.
    #[arg(long, value_delimiter = ',', conflicts_with = "targets")]
    pub target: Vec<usize>,
    /// Run this many targets from one calibration (spread over the usable ones), reporting
    /// each and their mean and worst errors.
    #[arg(long, default_value_t = 1)]
    pub targets: usize,
    /// Use the oracle (projected points + noise) instead of rendered images, whatever the rig
    /// says.
    #[arg(long)]
    pub oracle: bool,
    /// Preplan candidates drawn from the Halton sequence.
    #[arg(long, default_value_t = 20_000)]
    pub candidates: usize,
    /// Also record the run as MCAP with ROS 2 messages (joint states, images, detections,
    /// camera infos, tf, approach estimates; see docs/ros.md).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
}

fn write_models(dir: &Path, prefix: &str, r: &[hips::camera::CameraModel; 2]) -> Result<()> {
    for (model, side) in r.iter().zip(["left", "right"]) {
        let path = dir.join(format!("{prefix}-{side}.cahvor"));
        let mut file = ModelFile::new(model.clone());
        file.comment = vec![format!(
            "hips demo: {prefix} HIPS model, {side} camera, metres"
        )];
        file.write(&path)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

fn summary(
    r: &SessionResult,
    rig_name: &str,
    grid_index: usize,
    sensor: &str,
) -> serde_json::Value {
    json!({
        "rig": rig_name,
        "sensor": sensor,
        "grid_index": grid_index,
        "target_m": [r.target_m.x, r.target_m.y, r.target_m.z],
        "estimate_m": [r.estimate_m.x, r.estimate_m.y, r.estimate_m.z],
        "final_error_mm": r.final_error_mm,
        "static_error_mm": r.static_error_mm,
        "flight_standard_error_mm": r.flight_standard_error_mm,
        "static_rms_px": r.static_rms_px,
        "online_rms_px": r.online_rms_px,
        "preplan_poses": r.preplan_poses,
        "preplan_samples": r.preplan_samples,
        "transition_samples": r.transition_samples,
        "predicted_sigma_mm": r.predicted_sigma_mm,
        "static_predicted_sigma_mm": r.static_predicted_sigma_mm,
        "fiducial_error_rms_px": r.fiducial_error_rms_px,
    })
}

/// Run the command.
pub fn run(args: Args) -> Result<()> {
    let loaded: LoadedRig = rig_or_default(args.rig.as_deref())?;
    let rig = &loaded.rig;
    if rig.cameras.driver != CameraDriver::Mock {
        bail!(
            "rig '{}': the demo needs the simulated cameras (cameras.driver = \"mock\"; the arm \
             may be mock or dynamixel); use `hips calibrate` and `hips move` on real cameras",
            rig.name
        );
    }
    let mut hw = open_rig(
        &loaded,
        &OpenOptions {
            force_oracle: args.oracle,
            port: args.port.clone(),
        },
    )?;
    let oracle = matches!(hw.cameras, RigCameras::Oracle(_));
    let truth = hw
        .truth
        .clone()
        .context("a mock rig without simulator truth")?;
    // The targets: grid points both arms reach and both truth cameras see.
    let kind = demo_targets(rig).kind;
    let seed = start_pose_rad(rig, hw.kinematics.chain.dof());
    let choice = if args.target.is_empty() {
        TargetChoice::Count(args.targets)
    } else {
        TargetChoice::Indices(args.target.clone())
    };
    let (indices, targets) = chosen_targets(rig, &hw.kinematics, &truth, &seed, &choice)?;

    let out = match &args.out {
        Some(d) => d.clone(),
        None => {
            let secs = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            PathBuf::from(format!("runs/demo-{secs}"))
        }
    };
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let writer = DatasetWriter::create(&out.join("samples.jsonl"))?;

    // The simulated fiducial is the tag plate with the oracle too: the same poses either way.
    // Poses the arm reaches from where it stands (its configuration family).
    let poses = mock_preplan(rig, &mut hw, args.candidates)?;
    let progress =
        ProgressBar::new((poses.len() + targets.len() * rig.hips.transition_steps) as u64);
    if let Ok(style) = ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} samples") {
        progress.set_style(style.progress_chars("=> "));
    }
    progress.set_message(if oracle { "oracle" } else { "rendering" });
    let started = std::time::Instant::now();
    let observer = recording_observer(writer, progress.clone(), RecordState::default(), None);
    let (hw, recorder) = recording::attach_if(hw, args.record.as_deref())?;
    let (mut hips_loop, _) = hw.into_loop();
    let results = match run_demo(
        &mut hips_loop,
        &truth,
        &poses,
        &targets,
        (!is_paper_arm(rig)).then_some(seed.as_slice()),
        observer,
        recorder.as_ref(),
    ) {
        Ok(r) => r,
        Err(_) if crate::app::signals::interrupted() => {
            // Dropping the recorder finishes the MCAP up to here.
            drop(recorder);
            return Err(crate::app::signals::stopped(
                &mut hips_loop.arm,
                &format!("The samples so far are in {}.", out.display()),
            ));
        }
        Err(e) => return Err(e),
    };
    recording::finish(recorder)?;
    progress.finish_and_clear();
    let elapsed_s = started.elapsed().as_secs_f64();

    let Some(result) = results.last() else {
        bail!("the demo ran no target");
    };
    write_models(&out, "static", &result.static_models)?;
    write_models(&out, "online", &result.online_models)?;
    if let Some(fits) = hips_loop.fits() {
        let samples = hips_loop.samples_of(hips_loop.preplan())?;
        for (k, side) in ["left", "right"].into_iter().enumerate() {
            residual_plot(
                &out.join(format!("static-residuals-{side}.png")),
                &format!("hips demo: Static HIPS, {side} camera, observed vs predicted"),
                &samples[k],
                &fits[k],
            )?;
        }
    }
    let sensor_name = if oracle {
        "oracle"
    } else {
        "rendered+apriltag"
    };
    let mut doc = if results.len() == 1 {
        summary(result, &rig.name, indices[0], sensor_name)
    } else {
        multi_summary(&results, &indices, &rig.name, sensor_name)
    };
    doc["target_kind"] = json!(kind);
    doc["rig_file"] = json!(loaded
        .path
        .as_ref()
        .map_or("built-in rigs/mock.toml".to_string(), |p| p
            .display()
            .to_string()));
    doc["run_dir"] = json!(out.display().to_string());
    doc["elapsed_s"] = json!(elapsed_s);
    let text = serde_json::to_string_pretty(&doc)?;
    let summary_path = out.join("summary.json");
    std::fs::write(&summary_path, &text)
        .with_context(|| format!("writing {}", summary_path.display()))?;
    if let Some(p) = &args.json {
        std::fs::write(p, &text).with_context(|| format!("writing {}", p.display()))?;
    }

    if results.len() == 1 {
        let target = result.target_m;
        println!(
            "hips demo on '{}' ({sensor_name}), {kind} {} at ({:.3}, {:.3}, {:.3}) m",
            rig.name, indices[0], target.x, target.y, target.z
        );
    } else {
        println!(
            "hips demo on '{}' ({sensor_name}), {} {kind}s from one calibration",
            rig.name,
            results.len()
        );
    }
    println!(
        "  preplan: {}/{} poses seen; static RMS {:.3} / {:.3} px",
        result.preplan_samples,
        result.preplan_poses,
        result.static_rms_px[0],
        result.static_rms_px[1]
    );
    if results.len() == 1 {
        println!(
            "  on-line: {} transition samples; RMS {:.3} / {:.3} px",
            result.transition_samples, result.online_rms_px[0], result.online_rms_px[1]
        );
        println!(
            "  fiducial found {:.3} / {:.3} px RMS from its truth projection (known to the mock only)",
            result.fiducial_error_rms_px[0], result.fiducial_error_rms_px[1]
        );
        println!(
            "  terminal error: flight standard {:.2} mm, static {:.2} mm, on-line {:.2} mm",
            result.flight_standard_error_mm, result.static_error_mm, result.final_error_mm
        );
        println!(
            "  predicted precision (RSS 1σ): {:.2} mm",
            result.predicted_sigma_mm
        );
    } else {
        println!(
            "  terminal error (mm):   flight standard   static   on-line   (transition samples)"
        );
        for (r, i) in results.iter().zip(&indices) {
            println!(
                "    {kind} {i:>2} ({:.3}, {:.3}, {:.3}) m: {:>8.2} {:>8.2} {:>8.2}   ({})",
                r.target_m.x,
                r.target_m.y,
                r.target_m.z,
                r.flight_standard_error_mm,
                r.static_error_mm,
                r.final_error_mm,
                r.transition_samples
            );
        }
        let s = |f: fn(&SessionResult) -> f64| Stats::of(results.iter().map(f));
        let (fs, st, on) = (
            s(|r| r.flight_standard_error_mm),
            s(|r| r.static_error_mm),
            s(|r| r.final_error_mm),
        );
        println!(
            "  mean (worst): flight standard {:.2} ({:.2}) mm, static {:.2} ({:.2}) mm, on-line \
             {:.2} ({:.2}) mm",
            fs.mean, fs.worst, st.mean, st.worst, on.mean, on.worst
        );
        let rms = |f: fn(&SessionResult) -> f64| rms_of(results.iter().map(f));
        println!(
            "  RMS over the targets (mm): on-line error {:.2}, its predicted RSS 1σ {:.2}; \
             static error {:.2}, its predicted RSS 1σ {:.2}",
            rms(|r| r.final_error_mm),
            rms(|r| r.predicted_sigma_mm),
            rms(|r| r.static_error_mm),
            rms(|r| r.static_predicted_sigma_mm),
        );
    }
    println!("  wrote {} ({elapsed_s:.1} s)", out.display());
    Ok(())
}

/// Mean and worst of a set of errors.
struct Stats {
    mean: f64,
    worst: f64,
}

impl Stats {
    fn of(v: impl Iterator<Item = f64>) -> Self {
        let v: Vec<f64> = v.collect();
        Self {
            mean: v.iter().sum::<f64>() / v.len().max(1) as f64,
            worst: v.iter().copied().fold(f64::NAN, f64::max),
        }
    }
}

/// √(mean of squares): the RMS of 3-D errors is what an RSS 1σ predicts (for unbiased
/// errors E|e|² = trace Σ).
fn rms_of(v: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = v.collect();
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

/// The summary of a multi-target run: the preplan's figures, each target's, and the mean
/// and worst of each error.
fn multi_summary(
    results: &[SessionResult],
    indices: &[usize],
    rig_name: &str,
    sensor: &str,
) -> serde_json::Value {
    let per: Vec<serde_json::Value> = results
        .iter()
        .zip(indices)
        .map(|(r, i)| summary(r, rig_name, *i, sensor))
        .collect();
    let stats = |f: fn(&SessionResult) -> f64| {
        let s = Stats::of(results.iter().map(f));
        json!({"mean": s.mean, "worst": s.worst})
    };
    let first = &results[0];
    json!({
        "rig": rig_name,
        "sensor": sensor,
        "targets": results.len(),
        "grid_indices": indices,
        "static_rms_px": first.static_rms_px,
        "preplan_poses": first.preplan_poses,
        "preplan_samples": first.preplan_samples,
        "final_error_mm": stats(|r| r.final_error_mm),
        "static_error_mm": stats(|r| r.static_error_mm),
        "flight_standard_error_mm": stats(|r| r.flight_standard_error_mm),
        // The observed spread (RMS of the 3-D errors) beside the RMS of the predicted RSS 1σ.
        "final_error_rms_mm": rms_of(results.iter().map(|r| r.final_error_mm)),
        "predicted_sigma_rms_mm": rms_of(results.iter().map(|r| r.predicted_sigma_mm)),
        "static_error_rms_mm": rms_of(results.iter().map(|r| r.static_error_mm)),
        "static_predicted_sigma_rms_mm": rms_of(results.iter().map(|r| r.static_predicted_sigma_mm)),
        "per_target": per,
    })
}
